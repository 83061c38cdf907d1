//! The content fingerprint of a dataset's files: SHA-256 over each file's name and the hash
//! of its length and bytes, in the order given. It enters the demonstration cache key and the
//! trial keys, so an edited file is read again (and its trials re-run), while the same content
//! gives the same keys on every machine (a cluster's nodes with their own copies of the files).
//!
//! Hashing reads every byte, so the hash of each file is remembered under
//! `<cache_dir>/datasets/fingerprints/`, keyed by the file's absolute path, length and
//! modification time: a file is read again only when one of those changes. [`of_files`] (what
//! validation calls) only reads that memo and writes nothing; [`Fingerprint::remember`] (what
//! a run calls) writes the hashes it computed, without reading the files again.

use anyhow::Context;
use sha2::{Digest, Sha256};
use std::io::Read;
use std::path::{Path, PathBuf};

/// The fingerprint of a set of files, and the file hashes not yet remembered.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Fingerprint {
    /// The fingerprint, hex SHA-256.
    pub hex: String,
    /// `(memo entry, file hash)` of the files hashed now (not found in the memo).
    unremembered: Vec<(PathBuf, String)>,
}

impl Fingerprint {
    /// Write the file hashes computed by [`of_files`] into the memo (best effort: a memo that
    /// cannot be written only costs a later re-read). Each entry is written under a temporary
    /// name and renamed, so a reader never sees a partial one.
    pub fn remember(&self) {
        for (entry, hash) in &self.unremembered {
            let Some(dir) = entry.parent() else { continue };
            if std::fs::create_dir_all(dir).is_err() {
                continue;
            }
            let tmp = dir.join(format!(".tmp-{}", crate::demos::cache::unique_suffix()));
            if std::fs::write(&tmp, hash).is_err() || std::fs::rename(&tmp, entry).is_err() {
                std::fs::remove_file(&tmp).ok();
            }
        }
    }
}

/// The fingerprint of `files`, using the hashes remembered under `cache_dir` (writes nothing).
pub fn of_files(files: &[PathBuf], cache_dir: &Path) -> anyhow::Result<Fingerprint> {
    let mut h = Sha256::new();
    let mut unremembered = Vec::new();
    for f in files {
        let (entry, remembered) = memo_entry(f, cache_dir)?;
        let content = match remembered {
            Some(hash) => hash,
            None => {
                let hash = file_hash(f)?;
                unremembered.push((entry, hash.clone()));
                hash
            }
        };
        h.update(f.file_name().unwrap_or_default().as_encoded_bytes());
        h.update(content.as_bytes());
    }
    Ok(Fingerprint {
        hex: hex(&h.finalize()),
        unremembered,
    })
}

/// Lower-case hex of `bytes` (a digest).
pub(crate) fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// Where the hash of `path` as it is now (absolute path, length, modification time) is
/// remembered, and the hash if it is.
fn memo_entry(path: &Path, cache_dir: &Path) -> anyhow::Result<(PathBuf, Option<String>)> {
    let meta = std::fs::metadata(path).with_context(|| format!("reading {}", path.display()))?;
    let abs = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
    let mtime = meta
        .modified()
        .ok()
        .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
        .map_or(0, |d| d.as_nanos());
    let id = hex(&Sha256::digest(
        format!("{}\0{}\0{mtime}", abs.display(), meta.len()).as_bytes(),
    ));
    let entry = cache_dir
        .join("datasets")
        .join("fingerprints")
        .join(&id[..32]);
    let remembered = std::fs::read_to_string(&entry)
        .ok()
        .map(|t| t.trim().to_string())
        .filter(|t| t.len() == 64 && t.bytes().all(|b| b.is_ascii_hexdigit()));
    Ok((entry, remembered))
}

/// SHA-256 of a file's length and bytes.
fn file_hash(path: &Path) -> anyhow::Result<String> {
    let mut h = Sha256::new();
    hash_file_into(&mut h, path)?;
    Ok(hex(&h.finalize()))
}

/// Feeds `h` the length of the file at `path` (8 bytes, little-endian), then its bytes, read
/// in pieces of 1 MiB: a large file (a demonstration set's frames) is never in memory whole.
/// Only a regular file is read ([`crate::files::open_regular`]), and no more than the length it
/// had when opened.
pub(crate) fn hash_file_into(h: &mut Sha256, path: &Path) -> anyhow::Result<()> {
    // A regular file only: a link to a device (`/dev/zero`) would be hashed forever.
    let (file, len) = crate::files::open_regular(path, "a dataset's or demonstration set's file")?;
    h.update(len.to_le_bytes());
    let mut buf = vec![0u8; 1 << 20];
    let mut file = file.take(len);
    loop {
        let n = file
            .read(&mut buf)
            .with_context(|| format!("reading {}", path.display()))?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fingerprint_follows_the_content_and_is_remembered() {
        let dir = tempfile::tempdir().unwrap();
        let cache = dir.path().join("cache");
        let (a, b) = (dir.path().join("a.bin"), dir.path().join("b.bin"));
        std::fs::write(&a, b"hello").unwrap();
        std::fs::write(&b, b"world").unwrap();
        let files = vec![a.clone(), b.clone()];
        let first = of_files(&files, &cache).unwrap();
        assert!(!cache.exists(), "of_files wrote something");
        first.remember();
        let memo = cache.join("datasets/fingerprints");
        assert_eq!(std::fs::read_dir(&memo).unwrap().count(), 2);
        let again = of_files(&files, &cache).unwrap();
        assert_eq!(again.hex, first.hex);
        assert!(again.unremembered.is_empty(), "the memo was not used");
        // The order of the files matters, and so does every byte.
        assert_ne!(
            first.hex,
            of_files(&[b.clone(), a.clone()], &cache).unwrap().hex
        );
        std::fs::write(&b, b"worle").unwrap();
        // Same length; make sure the modification time differs too (a file system's clock
        // may not have moved on).
        let later = std::time::SystemTime::now() + std::time::Duration::from_secs(5);
        std::fs::File::options()
            .write(true)
            .open(&b)
            .unwrap()
            .set_modified(later)
            .unwrap();
        let edited = of_files(&files, &cache).unwrap();
        assert_ne!(first.hex, edited.hex);
        assert_eq!(edited.unremembered.len(), 1, "only the edited file is read");
        // A remembered hash is used instead of the content: a forged entry shows it.
        edited.remember();
        for e in std::fs::read_dir(&memo).unwrap() {
            std::fs::write(e.unwrap().path(), "0".repeat(64)).unwrap();
        }
        assert_ne!(edited.hex, of_files(&files, &cache).unwrap().hex);
        assert!(of_files(&[dir.path().join("missing")], &cache).is_err());
    }
}
