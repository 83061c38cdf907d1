//! # usn-wasm-noise — noise models as sandboxed WebAssembly plugins
//!
//! Researchers write a noise model against the guest SDK (`usn-noise-sdk`), compile it to
//! `wasm32-unknown-unknown`, and name the `.wasm` in a recipe:
//!
//! ```toml
//! [[noise]]
//! kind = "wasm"
//! path = "plugins/my_noise.wasm"
//! rates = [0.2, 0.4]
//! params = { width = 0.1 }          # reaches the plugin's usn_init as JSON
//! sandbox = { memory_mib = 16 }     # optional limits
//! ```
//!
//! The host ([`WasmNoise`]) runs it under wasmtime with no imports at all (no WASI, so no
//! files, clock or network), deterministic fuel metering, a memory cap and a stack cap, and
//! turns every fault into an error naming the plugin file, the call and what to do. The ABI
//! is specified in `wasm-noise/ABI.md`. Compiled modules are cached ([`ModuleCache`]) and
//! only ever loaded back when their HMAC tag proves this installation wrote them; text from a
//! plugin is capped and stripped of terminal escapes ([`sanitize`]).

mod cache;
pub mod native_reference;
mod plugin;
mod text;

pub use cache::{default_key_file, ModuleCache, KEY_LEN};
pub use plugin::{Limits, WasmNoise, ABI_VERSION};
pub use text::{sanitize, MAX_MESSAGE_BYTES};

use std::path::{Path, PathBuf};
use std::sync::Arc;
use usn_core::params::ParamError;
use usn_core::registry::Registry;

/// Register the `wasm` noise kind. Compiled modules are cached under the recipe's
/// `experiment.cache_dir`, in `wasm/`.
pub fn register(registry: &mut Registry) {
    registry.register_noise(
        "wasm",
        "a sandboxed WebAssembly plugin (path = \"x.wasm\", params = {...} as JSON; sandbox: memory_mib, fuel_per_sample)",
        |args| {
            let path = args.path.ok_or_else(|| {
                ParamError::entry("path", "`kind = \"wasm\"` needs `path = \"plugin.wasm\"`")
            })?;
            let limits =
                Limits::from_table(args.sandbox).map_err(|e| ParamError::entry("sandbox", e))?;
            let params = serde_json::to_vec(args.params).map_err(|e| e.to_string())?;
            let cache = ModuleCache::new(args.cache_dir.join("wasm"));
            let model = WasmNoise::load(path, params, limits, Some(&cache))
                .map_err(|e| ParamError::entry("path", format!("{e:#}")))?;
            Ok(Arc::new(model))
        },
    );
}

/// The compiled-module cache of callers without a recipe (`usn noise inspect`):
/// `$USN_CACHE_DIR/wasm`, else `.usn-cache/wasm`. A recipe's plugins use its
/// `experiment.cache_dir` instead.
pub fn default_cache_dir() -> PathBuf {
    std::env::var_os("USN_CACHE_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(".usn-cache").to_path_buf())
        .join("wasm")
}
