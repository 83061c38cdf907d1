//! The compiled-module cache: `Module::serialize` output stored under a key made of the SHA-256
//! of the wasm bytes and the engine's `precompile_compatibility_hash` (the wasmtime version
//! and every engine setting that affects compiled code), so a second load skips compilation.

use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};
use wasmtime::{Engine, Module};

/// The cache file of a module.
pub(crate) fn path(dir: &Path, engine: &Engine, wasm_hash: &str, engine_settings: &str) -> PathBuf {
    use std::hash::{Hash, Hasher};
    let mut h = std::collections::hash_map::DefaultHasher::new();
    engine.precompile_compatibility_hash().hash(&mut h);
    let key = Sha256::digest(
        format!("{wasm_hash}/wasmtime-{:016x}/{engine_settings}", h.finish()).as_bytes(),
    );
    dir.join(format!(
        "{}.cwasm",
        key.iter()
            .take(16)
            .map(|b| format!("{b:02x}"))
            .collect::<String>()
    ))
}

/// Load a cached module, or compile `bytes` and store the result (best effort: a cache that
/// cannot be written only costs the next load a compilation).
pub(crate) fn load_or_compile(
    engine: &Engine,
    bytes: &[u8],
    file: Option<PathBuf>,
) -> anyhow::Result<(Module, bool)> {
    if let Some(f) = &file {
        if f.exists() {
            // SAFETY: the file is one this cache wrote with `Module::serialize` for this engine
            // configuration; wasmtime checks its version and settings header on load.
            if let Ok(m) = unsafe { Module::deserialize_file(engine, f) } {
                return Ok((m, true));
            }
        }
    }
    let module = Module::new(engine, bytes)?;
    if let Some(f) = file {
        if let (Some(dir), Ok(serialized)) = (f.parent(), module.serialize()) {
            let tmp = f.with_extension(format!("tmp{}", std::process::id()));
            if std::fs::create_dir_all(dir).is_ok() && std::fs::write(&tmp, serialized).is_ok() {
                let _ = std::fs::rename(&tmp, &f);
            }
        }
    }
    Ok((module, false))
}
