//! Reading files that come from outside the process (datasets, caches, journals, plugins, the
//! files a run left in its output folder): only **regular** files are opened, and never more
//! than a stated number of bytes is read or allocated for one.
//!
//! A path that names a directory, a device (`/dev/zero`), a pipe or a socket — directly or
//! through a symbolic link — is refused before it is opened (opening a pipe for reading would
//! wait for a writer forever); the file is opened non-blocking and checked again, so one
//! swapped in between is refused too. A file larger than its limit is refused by its length,
//! before anything is read (a 3 GB sparse file costs nothing), and the read itself stops at
//! the limit, so a file that grows while it is read cannot exceed it either.

use anyhow::Context;
use std::fs::File;
use std::io::Read;
use std::path::Path;

/// One mebibyte, for limits.
pub const MIB: u64 = 1 << 20;

/// The error for a path that is not a regular file (`what` names what it should be).
fn not_regular(path: &Path, kind: &str, what: &str) -> anyhow::Error {
    anyhow::anyhow!(
        "{}: is {kind}, not a regular file; {what} is read from a regular file",
        path.display()
    )
}

/// What kind of file `meta` describes, in words, unless it is a regular file.
fn irregular_kind(meta: &std::fs::Metadata) -> Option<&'static str> {
    let t = meta.file_type();
    if t.is_file() {
        return None;
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if t.is_fifo() {
            return Some("a pipe (FIFO)");
        }
        if t.is_char_device() || t.is_block_device() {
            return Some("a device");
        }
        if t.is_socket() {
            return Some("a socket");
        }
    }
    Some(if t.is_dir() {
        "a directory"
    } else {
        "not a file"
    })
}

/// Open `path` for reading if it is a regular file (following symbolic links): the file and
/// its length. `what` names the file in errors (`"a demonstration set's meta.json"`).
pub fn open_regular(path: &Path, what: &str) -> anyhow::Result<(File, u64)> {
    let meta = std::fs::metadata(path).with_context(|| format!("reading {}", path.display()))?;
    if let Some(kind) = irregular_kind(&meta) {
        return Err(not_regular(path, kind, what));
    }
    let mut options = std::fs::OpenOptions::new();
    options.read(true);
    #[cfg(unix)]
    {
        // A pipe swapped in after the check above must not block the open.
        use std::os::unix::fs::OpenOptionsExt;
        options.custom_flags(libc::O_NONBLOCK);
    }
    let file = options
        .open(path)
        .with_context(|| format!("reading {}", path.display()))?;
    let meta = file
        .metadata()
        .with_context(|| format!("reading {}", path.display()))?;
    if let Some(kind) = irregular_kind(&meta) {
        return Err(not_regular(path, kind, what));
    }
    Ok((file, meta.len()))
}

/// The whole content of the regular file at `path`, refused when it is longer than `limit`
/// bytes (`what` names the file and the limit's reason in errors).
pub fn read_bounded(path: &Path, limit: u64, what: &str) -> anyhow::Result<Vec<u8>> {
    let (file, len) = open_regular(path, what)?;
    let too_large = |n: u64| {
        anyhow::anyhow!(
            "{}: {n} bytes, more than the {} a file of this kind may have ({what}); is it the \
             right file?",
            path.display(),
            size(limit)
        )
    };
    if len > limit {
        return Err(too_large(len));
    }
    let mut bytes = Vec::with_capacity(len as usize);
    file.take(limit + 1)
        .read_to_end(&mut bytes)
        .with_context(|| format!("reading {}", path.display()))?;
    if bytes.len() as u64 > limit {
        return Err(too_large(bytes.len() as u64));
    }
    Ok(bytes)
}

/// [`read_bounded`], as UTF-8 text (an error naming the file otherwise).
pub fn read_text_bounded(path: &Path, limit: u64, what: &str) -> anyhow::Result<String> {
    String::from_utf8(read_bounded(path, limit, what)?).map_err(|e| {
        anyhow::anyhow!(
            "{}: not UTF-8 text (invalid bytes at offset {}); {what} is text",
            path.display(),
            e.utf8_error().valid_up_to()
        )
    })
}

/// A byte count in words (`16 MiB`, `300 bytes`).
pub fn size(bytes: u64) -> String {
    if bytes >= MIB && bytes.is_multiple_of(MIB) {
        format!("{} MiB", bytes / MIB)
    } else {
        format!("{bytes} bytes")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_regular_files_within_their_limit_are_read() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("meta.json");
        std::fs::write(&p, "{}").unwrap();
        assert_eq!(read_text_bounded(&p, 2, "x").unwrap(), "{}");
        let err = format!("{:#}", read_bounded(&p, 1, "a small file").unwrap_err());
        assert!(
            err.contains("meta.json: 2 bytes, more than the 1 bytes"),
            "{err}"
        );
        // A directory, a device through a symbolic link, a pipe: refused, never opened.
        let err = format!("{:#}", read_bounded(dir.path(), MIB, "x").unwrap_err());
        assert!(err.contains("is a directory"), "{err}");
        let link = dir.path().join("zero");
        std::os::unix::fs::symlink("/dev/zero", &link).unwrap();
        let err = format!("{:#}", read_bounded(&link, MIB, "x").unwrap_err());
        assert!(err.contains("zero: is a device"), "{err}");
        let fifo = dir.path().join("fifo");
        let c = std::ffi::CString::new(fifo.as_os_str().as_encoded_bytes()).unwrap();
        // SAFETY: a valid NUL-terminated path.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        let err = format!("{:#}", read_bounded(&fifo, MIB, "x").unwrap_err());
        assert!(err.contains("is a pipe"), "{err}");
        // A sparse file far above its limit is refused by its length, without reading it.
        let sparse = dir.path().join("sparse");
        File::create(&sparse).unwrap().set_len(3 << 30).unwrap();
        let err = format!("{:#}", read_bounded(&sparse, MIB, "x").unwrap_err());
        assert!(
            err.contains("3221225472 bytes, more than the 1 MiB"),
            "{err}"
        );
        std::fs::write(&p, [0xff, 0xfe]).unwrap();
        let err = format!("{:#}", read_text_bounded(&p, MIB, "a recipe").unwrap_err());
        assert!(err.contains("not UTF-8 text"), "{err}");
    }
}
