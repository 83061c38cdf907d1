//! Files the experiment machinery writes: every one is written whole or not at all (a
//! temporary name in the same folder, then a rename), with errors that name the path, and the
//! exclusive lock that keeps two runs out of one output folder.

use anyhow::Context;
use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

/// The temporary name `path` is written under before the rename.
pub fn temporary_name(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp-{}", std::process::id()))
}

/// Write `bytes` to `path` atomically: a reader (or a crash, or a full disk) sees the old
/// file or the new one, never a cut one.
pub fn write_atomic(path: &Path, bytes: impl AsRef<[u8]>) -> anyhow::Result<()> {
    let tmp = temporary_name(path);
    let result = (|| {
        let mut f = File::create(&tmp)?;
        f.write_all(bytes.as_ref())?;
        f.sync_data()
    })();
    if let Err(e) = result {
        std::fs::remove_file(&tmp).ok();
        return Err(e).with_context(|| format!("writing {}", path.display()));
    }
    rename_into_place(&tmp, path)
}

/// Rename a finished temporary file onto `path` (removing the temporary file on failure).
pub fn rename_into_place(tmp: &Path, path: &Path) -> anyhow::Result<()> {
    std::fs::rename(tmp, path).map_err(|e| {
        std::fs::remove_file(tmp).ok();
        anyhow::Error::new(e).context(format!("writing {}", path.display()))
    })
}

/// `path` with each `..` that follows a folder that does not exist (yet) resolved by
/// dropping both: `a b/../x` is `x` when `a b` does not exist, so creating it makes no stray,
/// empty `a b/`. A `..` after a folder that exists is kept (that folder may be a link, and the
/// system resolves it as it does anywhere else).
pub fn without_missing_parents(path: &Path) -> PathBuf {
    use std::path::Component;
    let mut out = PathBuf::new();
    for c in path.components() {
        let last_is_missing = matches!(out.components().next_back(), Some(Component::Normal(_)))
            && std::fs::symlink_metadata(&out).is_err();
        match c {
            Component::ParentDir if last_is_missing => {
                out.pop();
            }
            c => out.push(c),
        }
    }
    if out.as_os_str().is_empty() {
        out.push(".");
    }
    out
}

/// Create the output folder `path` (and its parents), after [`without_missing_parents`]; the
/// folder as created.
pub fn create_output_dir(path: &Path) -> anyhow::Result<PathBuf> {
    let dir = without_missing_parents(path);
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    Ok(dir)
}

/// An exclusive lock on an output folder (`<dir>/.usn-lock`), held while the value lives.
/// The operating system releases it when the process ends, however it ends; a holder that
/// ends normally (the value dropped) also removes the file, so a finished run leaves none.
#[derive(Debug)]
pub struct DirLock {
    file: File,
    path: PathBuf,
}

impl DirLock {
    /// Take the lock on `dir`, or fail at once naming the process that holds it.
    pub fn acquire(dir: &Path) -> anyhow::Result<Self> {
        let path = dir.join(".usn-lock");
        // A holder that is finishing removes the file: a lock taken on a file that was
        // removed meanwhile is no lock (a third process would create and lock a new one), so
        // the lock must be on the file the path names, checked after locking.
        for _ in 0..100 {
            let mut file = OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(&path)
                .with_context(|| format!("opening the lock file {}", path.display()))?;
            match file.try_lock() {
                Ok(()) => {}
                Err(TryLockError::WouldBlock) => {
                    let mut holder = String::new();
                    file.read_to_string(&mut holder).ok();
                    let holder = holder.trim();
                    anyhow::bail!(
                        "{} is in use by another `usn run`{}: wait for it to finish, or stop \
                         it, then run this again (finished trials are kept and resumed)",
                        dir.display(),
                        if holder.is_empty() {
                            String::new()
                        } else {
                            format!(" (pid {holder})")
                        }
                    );
                }
                Err(TryLockError::Error(e)) => {
                    return Err(e).with_context(|| format!("locking {}", path.display()))
                }
            }
            if !same_file(&file, &path) {
                continue;
            }
            file.set_len(0)?;
            write!(file, "{}", std::process::id())?;
            file.sync_data().ok();
            return Ok(Self { file, path });
        }
        anyhow::bail!(
            "{}: the lock file keeps being replaced; is another program removing it?",
            path.display()
        )
    }
}

/// Whether the open `file` is the file `path` names now.
fn same_file(file: &File, path: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        match (file.metadata(), std::fs::metadata(path)) {
            (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
            _ => false,
        }
    }
    #[cfg(not(unix))]
    {
        let _ = (file, path);
        true
    }
}

impl Drop for DirLock {
    fn drop(&mut self) {
        // Removed while still locked, so that no process locks it in between.
        std::fs::remove_file(&self.path).ok();
        self.file.unlock().ok();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_writes_replace_whole_files_and_leave_no_temporaries() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("summary.md");
        write_atomic(&p, "one").unwrap();
        write_atomic(&p, "two").unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "two");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        let err = write_atomic(&dir.path().join("missing/x.md"), "x").unwrap_err();
        assert!(format!("{err:#}").contains("missing/x.md"), "{err:#}");
    }

    #[test]
    fn a_parent_step_after_a_missing_folder_leaves_no_stray_folder() {
        let dir = tempfile::tempdir().unwrap();
        let made = create_output_dir(&dir.path().join("a b/../x")).unwrap();
        assert_eq!(made, dir.path().join("x"));
        let mut names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        names.sort();
        assert_eq!(names, ["x"], "a stray folder was made");
        // After a folder that exists, `..` is the system's to resolve.
        std::fs::create_dir(dir.path().join("real")).unwrap();
        let kept = without_missing_parents(&dir.path().join("real/../y"));
        assert_eq!(kept, dir.path().join("real/../y"));
        assert_eq!(without_missing_parents(Path::new("a/..")), Path::new("."));
        assert_eq!(
            without_missing_parents(Path::new("../a/../b")),
            Path::new("../b")
        );
    }

    #[test]
    fn a_second_lock_on_a_folder_fails_naming_the_holder() {
        let dir = tempfile::tempdir().unwrap();
        let first = DirLock::acquire(dir.path()).unwrap();
        let err = DirLock::acquire(dir.path()).unwrap_err().to_string();
        assert!(
            err.contains(&format!("pid {}", std::process::id())),
            "{err}"
        );
        drop(first);
        // A holder that ends normally removes the file.
        assert!(!dir.path().join(".usn-lock").exists());
        let again = DirLock::acquire(dir.path()).unwrap();
        assert!(dir.path().join(".usn-lock").exists());
        drop(again);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }
}
