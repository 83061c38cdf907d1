//! Minimal `.npy` (NumPy format 1.0) reading and writing for the dtypes demonstrations use:
//! little-endian `f32`, `u32`, `u8` and `bool`, C order. `numpy.load` reads these files.
//! Observations ([`write_observations`], [`read_observations`]) are `f32` or `u8` files: a
//! `u8` file holds the bytes `k` of values `k / 255` ([`crate::obs`]).

use crate::obs::{Encoding, Observations};
use anyhow::{bail, ensure, Context};
use std::io::Write;
use std::path::Path;

const MAGIC: &[u8] = b"\x93NUMPY";

fn header(descr: &str, shape: &[usize]) -> Vec<u8> {
    let dims = match shape {
        [n] => format!("({n},)"),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let mut dict = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {dims}, }}");
    // Pad so that magic + version + length + dict + '\n' is a multiple of 64 bytes.
    let unpadded = MAGIC.len() + 2 + 2 + dict.len() + 1;
    dict.push_str(&" ".repeat((64 - unpadded % 64) % 64));
    dict.push('\n');
    let mut out = Vec::with_capacity(MAGIC.len() + 4 + dict.len());
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&[1, 0]);
    out.extend_from_slice(&(dict.len() as u16).to_le_bytes());
    out.extend_from_slice(dict.as_bytes());
    out
}

fn write(path: &Path, descr: &str, shape: &[usize], data: &[u8]) -> anyhow::Result<()> {
    let mut f = std::io::BufWriter::new(
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?,
    );
    f.write_all(&header(descr, shape))?;
    f.write_all(data)?;
    f.flush()
        .with_context(|| format!("writing {}", path.display()))
}

/// Write `f32` values with `shape`.
pub fn write_f32(path: &Path, data: &[f32], shape: &[usize]) -> anyhow::Result<()> {
    write(
        path,
        "<f4",
        shape,
        &data
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect::<Vec<_>>(),
    )
}

/// Write `u32` values with `shape`.
pub fn write_u32(path: &Path, data: &[u32], shape: &[usize]) -> anyhow::Result<()> {
    write(
        path,
        "<u4",
        shape,
        &data
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect::<Vec<_>>(),
    )
}

/// Write `bool` values with `shape`.
pub fn write_bool(path: &Path, data: &[bool], shape: &[usize]) -> anyhow::Result<()> {
    write(
        path,
        "|b1",
        shape,
        &data.iter().map(|&b| u8::from(b)).collect::<Vec<_>>(),
    )
}

/// Write `u8` values with `shape`.
pub fn write_u8(path: &Path, data: &[u8], shape: &[usize]) -> anyhow::Result<()> {
    write(path, "|u1", shape, data)
}

/// Write observation rows (`rows × dim`): a `u8` file of the bytes when they are held as
/// bytes, else an `f32` file.
pub fn write_observations(path: &Path, obs: &Observations) -> anyhow::Result<()> {
    let shape = [obs.len(), obs.dim()];
    match obs.as_u8() {
        Some(bytes) => write_u8(path, bytes, &shape),
        None => write_f32(path, &obs.view().rows(0..obs.len()), &shape),
    }
}

/// Read observation rows of `shape` (`[rows, dim]`) from an `f32` file (stored as bytes when
/// every value is exactly `k / 255`, see [`Observations::from_f32`]) or a `u8` file (the bytes
/// `k` of `k / 255`).
pub fn read_observations(path: &Path, shape: [usize; 2]) -> anyhow::Result<Observations> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let (dict, start) = header_of(path, &bytes)?;
    if dict.contains("'|u1'") {
        let payload = payload(path, &bytes, dict, start, "|u1", &shape)?;
        return Ok(Observations::from_u8(payload.to_vec(), shape[1]));
    }
    let payload = payload(path, &bytes, dict, start, "<f4", &shape)?;
    // Row by row, so that a frame file never holds a second f32 copy next to its bytes.
    let mut obs = Observations::with_capacity(shape[1], shape[0]);
    let mut row = Vec::with_capacity(shape[1]);
    for chunk in payload.chunks_exact(4 * shape[1].max(1)) {
        row.clear();
        row.extend(
            chunk
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])),
        );
        obs.push(&row);
    }
    debug_assert!(obs.encoding() == Encoding::F32 || obs.bytes() == payload.len() / 4);
    Ok(obs)
}

/// The header dictionary of a file's bytes and where its payload starts.
fn header_of<'b>(path: &Path, bytes: &'b [u8]) -> anyhow::Result<(&'b str, usize)> {
    ensure!(
        bytes.len() >= 10 && &bytes[..6] == MAGIC,
        "{}: not a .npy file",
        path.display()
    );
    let (len, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 => (
            u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
            12,
        ),
        v => bail!("{}: unsupported .npy version {v}", path.display()),
    };
    let dict = std::str::from_utf8(bytes.get(start..start + len).context("truncated header")?)?;
    Ok((dict, start + len))
}

/// The payload of a file whose header is `dict`, checking its dtype and shape.
fn payload<'b>(
    path: &Path,
    bytes: &'b [u8],
    dict: &str,
    start: usize,
    descr: &str,
    shape: &[usize],
) -> anyhow::Result<&'b [u8]> {
    let expected = String::from_utf8(header(descr, shape)[10..].to_vec())?;
    let norm = |s: &str| s.replace(' ', "").trim().to_string();
    ensure!(
        norm(dict) == norm(&expected),
        "{}: header {} does not match the expected {}",
        path.display(),
        dict.trim(),
        expected.trim()
    );
    let payload = &bytes[start..];
    let item = if descr.starts_with('|') { 1 } else { 4 };
    ensure!(
        payload.len() == shape.iter().product::<usize>() * item,
        "{}: {} bytes of data for shape {shape:?}",
        path.display(),
        payload.len()
    );
    Ok(payload)
}

/// Read a file's payload, checking its dtype and shape.
fn read(path: &Path, descr: &str, shape: &[usize]) -> anyhow::Result<Vec<u8>> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let (dict, start) = header_of(path, &bytes)?;
    Ok(payload(path, &bytes, dict, start, descr, shape)?.to_vec())
}

/// Read `u8` values, checking the shape.
pub fn read_u8(path: &Path, shape: &[usize]) -> anyhow::Result<Vec<u8>> {
    read(path, "|u1", shape)
}

/// Read `f32` values, checking the shape.
pub fn read_f32(path: &Path, shape: &[usize]) -> anyhow::Result<Vec<f32>> {
    Ok(read(path, "<f4", shape)?
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect())
}

/// Read `u32` values, checking the shape.
pub fn read_u32(path: &Path, shape: &[usize]) -> anyhow::Result<Vec<u32>> {
    Ok(read(path, "<u4", shape)?
        .chunks_exact(4)
        .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect())
}

/// Read `bool` values, checking the shape.
pub fn read_bool(path: &Path, shape: &[usize]) -> anyhow::Result<Vec<bool>> {
    Ok(read(path, "|b1", shape)?
        .into_iter()
        .map(|b| b != 0)
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_is_64_byte_aligned_and_round_trips() {
        let h = header("<f4", &[3, 2]);
        assert_eq!(h.len() % 64, 0);
        assert!(String::from_utf8_lossy(&h).contains("'shape': (3, 2)"));
        assert!(String::from_utf8_lossy(&header("<u4", &[5])).contains("'shape': (5,)"));
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.npy");
        write_f32(&p, &[1.0, -2.5, 3.0, 4.0, 5.0, 6.0], &[3, 2]).unwrap();
        assert_eq!(
            read_f32(&p, &[3, 2]).unwrap(),
            vec![1.0, -2.5, 3.0, 4.0, 5.0, 6.0]
        );
        assert!(read_f32(&p, &[2, 3]).is_err());
        assert!(read_u32(&p, &[3, 2]).is_err());
    }
}
