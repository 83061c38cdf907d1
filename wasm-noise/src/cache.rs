//! The compiled-module cache: `Module::serialize` output stored under a key made of the SHA-256
//! of the wasm bytes, the engine's `precompile_compatibility_hash` (the wasmtime version and
//! every engine setting that affects compiled code) and the host's own settings string, so a
//! second load skips compilation.
//!
//! A cache entry is native code, and wasmtime runs whatever native code it deserialises: the
//! file's header is checked, its code is not. So an entry is only ever deserialised when it
//! carries a valid HMAC-SHA256 tag computed with a secret that never leaves the user's
//! configuration folder (see [`default_key_file`]): a cache folder that arrives with a
//! repository (`.usn-cache/`), or any file this installation did not write itself, fails the
//! check and the module is compiled again from its `.wasm` (and the entry rewritten). The tag
//! covers the entry's identity (its key) and every byte after the header, and is checked on
//! the bytes in memory that are then deserialised, so nothing can change in between.
//!
//! File layout: `MAGIC` (8 bytes), the tag (32 bytes), the serialized module.
//!
//! Cost: one HMAC-SHA256 pass over the entry and a copy, instead of mapping the file. On a
//! 2 GHz Xeon without SHA extensions (≈ 145 MB/s) a cached load of the Rust SDK example
//! (a 350 KB entry) takes ≈ 3.9 ms instead of ≈ 1 ms, the WAT example's (15 KB) ≈ 0.27 ms;
//! CPUs with SHA extensions hash ≈ 10× faster. Still far below a cold compile (≈ 100–400 ms).

use hmac::{Hmac, Mac};
use sha2::{Digest, Sha256};
use std::ffi::OsString;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use wasmtime::{Engine, Module};

const MAGIC: &[u8; 8] = b"USNCWSM1";
const TAG_LEN: usize = 32;
const HEADER_LEN: usize = MAGIC.len() + TAG_LEN;
/// Domain separation of the MAC input (the key may one day sign other things).
const DOMAIN: &[u8] = b"usn-wasm-noise compiled-module cache v1\0";
/// Entries larger than this are not read (a planted huge file costs no memory).
const MAX_ENTRY_BYTES: u64 = 1 << 30;
/// Length of the per-user secret.
pub const KEY_LEN: usize = 32;

/// Where compiled modules are cached and which secret proves an entry was written by this
/// installation. Pass it to [`crate::WasmNoise::load`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ModuleCache {
    dir: PathBuf,
    key_file: Option<PathBuf>,
}

impl ModuleCache {
    /// Cache compiled modules in `dir` (e.g. `<experiment.cache_dir>/wasm`), signed with the
    /// user's key ([`default_key_file`], created on first use). Without a key file location
    /// (no `$USN_KEY_FILE`, `$XDG_CONFIG_HOME` or `$HOME`) nothing is cached.
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        Self {
            dir: dir.into(),
            key_file: default_key_file(),
        }
    }

    /// Cache compiled modules in `dir`, signed with the secret in `key_file` (created with 32
    /// random bytes, mode 0600, when it does not exist).
    pub fn with_key_file(dir: impl Into<PathBuf>, key_file: impl Into<PathBuf>) -> Self {
        Self {
            dir: dir.into(),
            key_file: Some(key_file.into()),
        }
    }

    /// The cache folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The key file, if there is one.
    pub fn key_file(&self) -> Option<&Path> {
        self.key_file.as_deref()
    }

    /// The secret, read from (or first created in) the key file; `None` when there is no key
    /// file or it cannot be read or created — then the cache is neither read nor written.
    fn key(&self) -> Option<[u8; KEY_LEN]> {
        read_or_create_key(self.key_file.as_deref()?).ok()
    }
}

/// Where the per-user cache key lives: `$USN_KEY_FILE` if set, else
/// `$XDG_CONFIG_HOME/usn/cache.key`, else `$HOME/.config/usn/cache.key` — outside any working
/// tree, so a repository cannot ship it. Relative `XDG_CONFIG_HOME`/`HOME` values are ignored
/// (as the XDG specification says), since they would resolve inside the current folder.
pub fn default_key_file() -> Option<PathBuf> {
    key_file_from(|name| std::env::var_os(name))
}

fn key_file_from(var: impl Fn(&str) -> Option<OsString>) -> Option<PathBuf> {
    let set = |name: &str| var(name).filter(|v| !v.is_empty()).map(PathBuf::from);
    if let Some(p) = set("USN_KEY_FILE") {
        return Some(p);
    }
    let absolute = |p: PathBuf| Some(p).filter(|p| p.is_absolute());
    set("XDG_CONFIG_HOME")
        .and_then(absolute)
        .or_else(|| set("HOME").and_then(absolute).map(|h| h.join(".config")))
        .map(|c| c.join("usn").join("cache.key"))
}

/// Read the 32-byte secret in `path`, creating it first (32 bytes from the OS's generator,
/// mode 0600) when it does not exist. Creation is atomic: the secret is written completely
/// under a temporary name and then hard-linked to `path`, which fails if another process got
/// there first — then its secret is the one read, so racing processes agree.
pub(crate) fn read_or_create_key(path: &Path) -> std::io::Result<[u8; KEY_LEN]> {
    match read_key(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        other => return other,
    }
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    create_private_dir(dir)?;
    let mut key = [0u8; KEY_LEN];
    getrandom::getrandom(&mut key).map_err(std::io::Error::other)?;
    let (tmp, mut f) = create_temp(dir, path, 0o600)?;
    let linked = f
        .write_all(&key)
        .and_then(|()| f.sync_all())
        .and_then(|()| std::fs::hard_link(&tmp, path));
    drop(f);
    let _ = std::fs::remove_file(&tmp);
    match linked {
        Ok(()) => Ok(key),
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => read_key(path),
        Err(e) => Err(e),
    }
}

fn read_key(path: &Path) -> std::io::Result<[u8; KEY_LEN]> {
    let mut bytes = Vec::with_capacity(KEY_LEN + 1);
    std::fs::File::open(path)?
        .take(KEY_LEN as u64 + 1)
        .read_to_end(&mut bytes)?;
    bytes.try_into().map_err(|b: Vec<u8>| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!(
                "{}: a cache key must be {KEY_LEN} bytes, this one has {}{}",
                path.display(),
                b.len().min(KEY_LEN),
                if b.len() > KEY_LEN { "+" } else { "" }
            ),
        )
    })
}

fn create_private_dir(dir: &Path) -> std::io::Result<()> {
    let mut b = std::fs::DirBuilder::new();
    b.recursive(true);
    #[cfg(unix)]
    std::os::unix::fs::DirBuilderExt::mode(&mut b, 0o700);
    b.create(dir)
}

/// A new file in `dir` named after `target` (`.<name>.<pid>.<n>.tmp`), created exclusively
/// (never following or reusing an existing path) with `mode` on Unix.
fn create_temp(dir: &Path, target: &Path, mode: u32) -> std::io::Result<(PathBuf, std::fs::File)> {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let name = target
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    loop {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let tmp = dir.join(format!(".{name}.{}.{n}.tmp", std::process::id()));
        let mut o = std::fs::OpenOptions::new();
        o.write(true).create_new(true);
        #[cfg(unix)]
        std::os::unix::fs::OpenOptionsExt::mode(&mut o, mode);
        #[cfg(not(unix))]
        let _ = mode;
        match o.open(&tmp) {
            Ok(f) => return Ok((tmp, f)),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e),
        }
    }
}

/// One module's entry in a cache.
pub(crate) struct Entry {
    /// The cache file.
    pub file: PathBuf,
    /// The full key (hex), bound into the tag so an entry cannot be moved to another name.
    id: String,
    key: [u8; KEY_LEN],
}

/// The entry of a module, or `None` when the cache has no usable key (then it is not used).
pub(crate) fn entry(
    cache: &ModuleCache,
    engine: &Engine,
    wasm_hash: &str,
    engine_settings: &str,
) -> Option<Entry> {
    let key = cache.key()?;
    let id = hex(&Sha256::digest(
        format!(
            "{wasm_hash}/wasmtime-{:016x}/{engine_settings}",
            engine_hash(engine)
        )
        .as_bytes(),
    ));
    Some(Entry {
        file: cache.dir.join(format!("{}.cwasm", &id[..32])),
        id,
        key,
    })
}

fn engine_hash(engine: &Engine) -> u64 {
    use std::hash::{Hash, Hasher};
    let mut h = std::collections::hash_map::DefaultHasher::new();
    engine.precompile_compatibility_hash().hash(&mut h);
    h.finish()
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn mac(entry: &Entry, payload: &[u8]) -> Hmac<Sha256> {
    let mut m =
        <Hmac<Sha256> as Mac>::new_from_slice(&entry.key).expect("HMAC takes a key of any length");
    m.update(DOMAIN);
    m.update(entry.id.as_bytes());
    m.update(b"\0");
    m.update(payload);
    m
}

/// Why a cache entry was not used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Miss {
    /// No file (or it could not be read).
    Absent,
    /// A file without a valid tag under this installation's key: never deserialised.
    Rejected,
    /// A valid tag, but wasmtime refused the module (e.g. another wasmtime build).
    Incompatible,
}

/// The module of a cache entry, if the entry's file carries a valid tag.
pub(crate) fn load(engine: &Engine, entry: &Entry) -> Result<Module, Miss> {
    let mut bytes = Vec::new();
    // A regular file only (a pipe would block the open, a device never end).
    let read = std::fs::metadata(&entry.file).and_then(|m| {
        if !m.is_file() {
            return Err(std::io::Error::other("not a regular file"));
        }
        let f = std::fs::File::open(&entry.file)?;
        if f.metadata()?.len() > MAX_ENTRY_BYTES || !f.metadata()?.is_file() {
            return Err(std::io::Error::other("too large"));
        }
        f.take(MAX_ENTRY_BYTES).read_to_end(&mut bytes)
    });
    match read {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Err(Miss::Absent),
        Err(_) => return Err(Miss::Rejected),
        Ok(_) => {}
    }
    if bytes.len() < HEADER_LEN || &bytes[..MAGIC.len()] != MAGIC {
        return Err(Miss::Rejected);
    }
    let (tag, payload) = bytes[MAGIC.len()..].split_at(TAG_LEN);
    if mac(entry, payload).verify_slice(tag).is_err() {
        return Err(Miss::Rejected);
    }
    // SAFETY: `payload` is exactly the bytes whose tag was just verified with this user's
    // secret (which never leaves their configuration folder) for this entry's key, so it is
    // `Module::serialize` output that this installation wrote itself in `store` for this engine
    // configuration; wasmtime checks its version and settings header as well.
    unsafe { Module::deserialize(engine, payload) }.map_err(|_| Miss::Incompatible)
}

/// Store a compiled (and already validated) module: written under a temporary name, then
/// renamed over the entry (best effort: a cache that cannot be written only costs the next
/// load a compilation).
pub(crate) fn store(entry: &Entry, module: &Module) {
    let Some(dir) = entry.file.parent() else {
        return;
    };
    let Ok(payload) = module.serialize() else {
        return;
    };
    let tag = mac(entry, &payload).finalize().into_bytes();
    if std::fs::create_dir_all(dir).is_err() {
        return;
    }
    let Ok((tmp, mut f)) = create_temp(dir, &entry.file, 0o644) else {
        return;
    };
    let written = f
        .write_all(MAGIC)
        .and_then(|()| f.write_all(&tag))
        .and_then(|()| f.write_all(&payload));
    drop(f);
    if written.is_err() || std::fs::rename(&tmp, &entry.file).is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_key_file_is_outside_the_working_tree() {
        let env = |pairs: &'static [(&'static str, &'static str)]| {
            move |name: &str| {
                pairs
                    .iter()
                    .find(|(k, _)| *k == name)
                    .map(|(_, v)| OsString::from(v))
            }
        };
        assert_eq!(
            key_file_from(env(&[("USN_KEY_FILE", "/k"), ("HOME", "/home/u")])),
            Some(PathBuf::from("/k"))
        );
        assert_eq!(
            key_file_from(env(&[("XDG_CONFIG_HOME", "/cfg"), ("HOME", "/home/u")])),
            Some(PathBuf::from("/cfg/usn/cache.key"))
        );
        assert_eq!(
            key_file_from(env(&[("XDG_CONFIG_HOME", "rel"), ("HOME", "/home/u")])),
            Some(PathBuf::from("/home/u/.config/usn/cache.key"))
        );
        assert_eq!(key_file_from(env(&[("HOME", "relative")])), None);
        assert_eq!(key_file_from(env(&[("USN_KEY_FILE", "")])), None);
    }

    #[test]
    fn racing_creators_agree_on_one_private_key() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cfg/usn/cache.key");
        let keys: Vec<_> = std::thread::scope(|s| {
            let handles: Vec<_> = (0..8)
                .map(|_| s.spawn(|| read_or_create_key(&path).unwrap()))
                .collect();
            handles.into_iter().map(|h| h.join().unwrap()).collect()
        });
        assert!(keys.iter().all(|k| *k == keys[0]), "{keys:?}");
        assert_ne!(keys[0], [0; KEY_LEN]);
        assert_eq!(std::fs::read(&path).unwrap(), keys[0]);
        assert_eq!(read_or_create_key(&path).unwrap(), keys[0]);
        // No temporary file is left behind.
        let names: Vec<_> = std::fs::read_dir(path.parent().unwrap())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, ["cache.key"]);
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(&path).unwrap().permissions().mode();
            assert_eq!(mode & 0o777, 0o600, "{mode:o}");
        }
    }

    #[test]
    fn a_key_of_the_wrong_length_is_unusable() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cache.key");
        std::fs::write(&path, b"short").unwrap();
        assert!(read_or_create_key(&path).is_err());
        assert_eq!(std::fs::read(&path).unwrap(), b"short", "never overwritten");
        let cache = ModuleCache::with_key_file(dir.path().join("wasm"), &path);
        assert!(cache.key().is_none());
        // A folder where the key should be is unusable too.
        let cache = ModuleCache::with_key_file(dir.path().join("wasm"), dir.path());
        assert!(cache.key().is_none());
    }

    #[test]
    fn engine_settings_are_part_of_the_entry_key() {
        let dir = tempfile::tempdir().unwrap();
        let cache = ModuleCache::with_key_file(dir.path(), dir.path().join("k"));
        let a = Engine::new(wasmtime::Config::new().cranelift_nan_canonicalization(true)).unwrap();
        let b = Engine::new(wasmtime::Config::new().cranelift_nan_canonicalization(false)).unwrap();
        let c = Engine::new(wasmtime::Config::new().relaxed_simd_deterministic(false)).unwrap();
        let d = Engine::new(wasmtime::Config::new().relaxed_simd_deterministic(true)).unwrap();
        let file = |e: &Engine, s: &str| entry(&cache, e, "h", s).unwrap().file;
        assert_ne!(file(&a, "x"), file(&b, "x"));
        assert_ne!(file(&c, "x"), file(&d, "x"));
        assert_ne!(file(&a, "x"), file(&a, "y"));
        assert_eq!(file(&a, "x"), file(&a, "x"));
    }
}
