//! Minimal `.npy` (NumPy format 1.0) reading and writing for the dtypes demonstrations use:
//! little-endian `f32`, `u32`, `u8` and `bool`, C order. `numpy.load` reads these files.
//! Observations ([`write_observations`], [`read_observations`]) are `f32` or `u8` files: a
//! `u8` file holds the bytes `k` of values `k / 255` ([`crate::obs`]).

use crate::obs::{Encoding, NextSlice, NextStates, ObsSlice, Observations};
use anyhow::{bail, ensure, Context};
use std::io::{Read, Write};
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
        None => {
            let view = obs.view();
            write_rows(path, shape, Encoding::F32, |i, row| view.row_into(i, row))
        }
    }
}

/// Write next states in full (`rows × dim`, one row per transition, as
/// [`write_observations`] would write them all): a `u8` file when every one is held as bytes.
pub fn write_next_states(path: &Path, next: NextSlice<'_>) -> anyhow::Result<()> {
    write_rows(path, [next.len(), next.dim()], next.encoding(), |i, row| {
        next.row_into(i, row)
    })
}

/// Write `shape[0]` rows of `shape[1]` values, row `i` filled by `row(i, buffer)`, as `u8`
/// bytes (every value must then be exactly `k / 255`) or `f32`, streaming.
fn write_rows(
    path: &Path,
    shape: [usize; 2],
    encoding: Encoding,
    row: impl Fn(usize, &mut [f32]),
) -> anyhow::Result<()> {
    let descr = match encoding {
        Encoding::U8 => "|u1",
        Encoding::F32 => "<f4",
    };
    let mut f = std::io::BufWriter::new(
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?,
    );
    f.write_all(&header(descr, &shape))?;
    let (mut values, mut bytes) = (vec![0.0f32; shape[1]], Vec::with_capacity(4 * shape[1]));
    for i in 0..shape[0] {
        row(i, &mut values);
        bytes.clear();
        match encoding {
            Encoding::U8 => {
                bytes.extend(values.iter().map(|&v| {
                    crate::obs::encode_u8(v).expect("rows held as bytes decode to k / 255")
                }))
            }
            Encoding::F32 => bytes.extend(values.iter().flat_map(|v| v.to_le_bytes())),
        }
        f.write_all(&bytes)?;
    }
    f.flush()
        .with_context(|| format!("writing {}", path.display()))
}

/// Read observation rows of `shape` (`[rows, dim]`) from an `f32` file (held as bytes when
/// every value is exactly `k / 255`, see [`Observations::from_f32`]) or a `u8` file (the bytes
/// `k` of `k / 255`), streaming: an `f32` file of frames is never in memory whole.
pub fn read_observations(path: &Path, shape: [usize; 2]) -> anyhow::Result<Observations> {
    let (mut file, encoding) = open_rows(path, shape)?;
    if encoding == Encoding::U8 {
        let mut bytes = vec![0u8; shape[0] * shape[1]];
        file.read_exact(&mut bytes)
            .with_context(|| format!("reading {}", path.display()))?;
        return Ok(Observations::from_u8(bytes, shape[1]));
    }
    let mut obs = Observations::with_capacity(shape[1], shape[0]);
    read_f32_rows(&mut file, path, shape, |row| obs.push(row))?;
    Ok(obs)
}

/// Read the next states of `states`' transitions from a file written by
/// [`write_next_states`] (or any `f32`/`u8` file of `shape`), streaming, storing only those
/// that are not bit for bit the following state ([`NextStates::push_row`]).
pub fn read_next_states(
    path: &Path,
    shape: [usize; 2],
    states: ObsSlice<'_>,
) -> anyhow::Result<NextStates> {
    let (mut file, encoding) = open_rows(path, shape)?;
    let mut next = NextStates::new(shape[1]);
    match encoding {
        Encoding::F32 => read_f32_rows(&mut file, path, shape, |row| next.push_row(states, row))?,
        Encoding::U8 => {
            let (mut bytes, mut row) = (vec![0u8; shape[1]], vec![0.0f32; shape[1]]);
            for _ in 0..shape[0] {
                file.read_exact(&mut bytes)
                    .with_context(|| format!("reading {}", path.display()))?;
                for (v, &k) in row.iter_mut().zip(&bytes) {
                    *v = crate::obs::decode_u8(k);
                }
                next.push_row(states, &row);
            }
        }
    }
    Ok(next)
}

/// Open a file of `shape` rows, `f32` or `u8`, checking its header and length: the reader
/// is at the first value.
fn open_rows(
    path: &Path,
    shape: [usize; 2],
) -> anyhow::Result<(std::io::BufReader<std::fs::File>, Encoding)> {
    let (file, dict, payload) = open(path)?;
    let (descr, encoding) = if dict.contains("'|u1'") {
        ("|u1", Encoding::U8)
    } else {
        ("<f4", Encoding::F32)
    };
    check_payload(path, &dict, payload, descr, &shape)?;
    Ok((file, encoding))
}

/// The longest header dictionary read, in bytes (64 KiB). NumPy writes a few hundred bytes
/// and reads at most 10 000 by default; a longer claimed length is refused before anything is
/// allocated for it.
pub const MAX_HEADER_BYTES: usize = 1 << 16;

/// Open a `.npy` file and read its header: the reader at the first value, the header
/// dictionary, and the payload's length in bytes. Only a regular file is opened
/// ([`crate::files::open_regular`]); every error names the file.
fn open(path: &Path) -> anyhow::Result<(std::io::BufReader<std::fs::File>, String, usize)> {
    let (file, total) = crate::files::open_regular(path, "a .npy array")?;
    let mut file = std::io::BufReader::new(file);
    let mut start = [0u8; 12];
    file.read_exact(&mut start[..10])
        .with_context(|| format!("{}: not a .npy file", path.display()))?;
    ensure!(&start[..6] == MAGIC, "{}: not a .npy file", path.display());
    let truncated = || format!("{}: truncated header", path.display());
    let (len, at) = match start[6] {
        1 => (u16::from_le_bytes([start[8], start[9]]) as usize, 10),
        2 | 3 => {
            file.read_exact(&mut start[10..12])
                .with_context(truncated)?;
            (
                u32::from_le_bytes([start[8], start[9], start[10], start[11]]) as usize,
                12,
            )
        }
        v => bail!("{}: unsupported .npy version {v}", path.display()),
    };
    ensure!(
        len <= MAX_HEADER_BYTES,
        "{}: the header claims {len} bytes, more than the {MAX_HEADER_BYTES} a .npy header may \
         have here (NumPy writes a few hundred): a damaged file",
        path.display()
    );
    ensure!(
        (at + len) as u64 <= total,
        "{}: truncated header (it claims {len} bytes, the file has {} after the preamble)",
        path.display(),
        total.saturating_sub(at as u64)
    );
    let mut dict = vec![0u8; len];
    file.read_exact(&mut dict).with_context(truncated)?;
    let dict = String::from_utf8(dict).map_err(|e| {
        anyhow::anyhow!(
            "{}: the header is not text (invalid UTF-8 at byte {})",
            path.display(),
            e.utf8_error().valid_up_to()
        )
    })?;
    let payload = usize::try_from(total - (at + len) as u64)
        .with_context(|| format!("{}: too large for this machine", path.display()))?;
    Ok((file, dict, payload))
}

/// Call `each` with every row of an `f32` file's payload (the reader at its first value).
fn read_f32_rows(
    file: &mut impl Read,
    path: &Path,
    shape: [usize; 2],
    mut each: impl FnMut(&[f32]),
) -> anyhow::Result<()> {
    let (mut bytes, mut row) = (vec![0u8; 4 * shape[1]], vec![0.0f32; shape[1]]);
    for _ in 0..shape[0] {
        file.read_exact(&mut bytes)
            .with_context(|| format!("reading {}", path.display()))?;
        for (v, c) in row.iter_mut().zip(bytes.chunks_exact(4)) {
            *v = f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
        }
        each(&row);
    }
    Ok(())
}

/// Fail unless the header dictionary `dict` is that of `descr` values of `shape`.
fn check_dict(path: &Path, dict: &str, descr: &str, shape: &[usize]) -> anyhow::Result<()> {
    let expected = String::from_utf8(header(descr, shape)[10..].to_vec())?;
    let norm = |s: &str| s.replace(' ', "").trim().to_string();
    ensure!(
        norm(dict) == norm(&expected),
        "{}: header {} does not match the expected {}",
        path.display(),
        dict.trim(),
        expected.trim()
    );
    Ok(())
}

/// Fail unless the header dictionary `dict` is that of `descr` values of `shape` and the
/// payload is `payload` bytes long, as many as those values take.
fn check_payload(
    path: &Path,
    dict: &str,
    payload: usize,
    descr: &str,
    shape: &[usize],
) -> anyhow::Result<()> {
    check_dict(path, dict, descr, shape)?;
    let item: usize = if descr.starts_with('|') { 1 } else { 4 };
    let expected = shape
        .iter()
        .try_fold(item, |n, &d| n.checked_mul(d))
        .with_context(|| format!("{}: the shape {shape:?} is too large", path.display()))?;
    ensure!(
        payload == expected,
        "{}: {payload} bytes of data for shape {shape:?}",
        path.display()
    );
    Ok(())
}

/// Read a file's payload, checking its dtype and shape.
fn read(path: &Path, descr: &str, shape: &[usize]) -> anyhow::Result<Vec<u8>> {
    let (mut file, dict, payload) = open(path)?;
    check_payload(path, &dict, payload, descr, shape)?;
    let mut bytes = Vec::with_capacity(payload);
    file.read_to_end(&mut bytes)
        .with_context(|| format!("reading {}", path.display()))?;
    Ok(bytes)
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

    /// Whole-file and row-streaming reads share one header parser: the same errors for a file
    /// that is not `.npy`, a cut header (also a version-2 one cut inside its length, which
    /// used to index past the end of the whole-file read's bytes), a wrong shape and a cut
    /// payload.
    #[test]
    fn broken_files_are_errors_naming_the_problem() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.npy");
        let error = |bytes: &[u8]| {
            std::fs::write(&p, bytes).unwrap();
            let whole = format!("{:#}", read_f32(&p, &[3, 2]).unwrap_err());
            let rows = format!("{:#}", read_observations(&p, [3, 2]).unwrap_err());
            (whole, rows)
        };
        for (bytes, want) in [
            (b"not numpy at all".to_vec(), "not a .npy file"),
            (
                b"\x93NUMPY\x02\x00\x10\x00\x00".to_vec(),
                "truncated header",
            ),
            (header("<f4", &[3, 2])[..30].to_vec(), "truncated header"),
            (header("<f4", &[2, 3]), "does not match the expected"),
            (
                [header("<f4", &[3, 2]), vec![0u8; 20]].concat(),
                "20 bytes of data for shape",
            ),
        ] {
            let (whole, rows) = error(&bytes);
            assert!(whole.contains(want), "{whole}");
            assert!(rows.contains(want), "{rows}");
        }
    }
}
