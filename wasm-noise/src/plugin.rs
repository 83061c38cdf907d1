//! The host side of ABI v1 (`wasm-noise/ABI.md`): load and check a plugin, run it in a fresh
//! sandboxed instance per noise instance, and explain every fault.

use crate::cache::ModuleCache;
use crate::text::{sanitize, sanitize_prefix, MAX_RAW_BYTES};
use anyhow::{anyhow, bail, Context};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use usn_core::noise::{NoiseInput, NoiseModel};
use wasmtime::{
    Config, Engine, ExternType, Instance, Memory, Module, Store, StoreLimits, StoreLimitsBuilder,
    Trap, TypedFunc,
};

/// The ABI version this host supports.
pub const ABI_VERSION: i32 = 1;

/// The wasm stack limit (fixed: part of the engine settings that compiled modules depend on).
const MAX_WASM_STACK: usize = 512 * 1024;
/// The host's engine settings, part of every compiled-module cache key (wasmtime's own
/// `precompile_compatibility_hash`, also part of it, covers the same settings and more).
const ENGINE_SETTINGS: &str = "fuel=1;max_wasm_stack=524288;opt=none;nan_canonicalization=1;\
     relaxed_simd_deterministic=1;memory_reservation=16777216;memory_guard=65536";

/// The address space reserved for a plugin's linear memory: the default sandbox cap (16 MiB).
/// wasmtime's default reserves 4 GiB (plus a 2 GiB guard) per memory so that it can elide
/// bounds checks, which fails under an address-space limit (`ulimit -v`, common on batch
/// nodes). With this reservation the compiled code checks bounds explicitly, and a memory
/// that a raised `sandbox.memory_mib` lets grow past it is moved to a larger mapping.
const MEMORY_RESERVATION: u64 = 16 << 20;

/// The guard region after a linear memory: small accesses near the end trap in it without a
/// check of their own.
const MEMORY_GUARD: u64 = 64 << 10;

/// The largest plugin file read (64 MiB; the examples are 20–200 KiB).
pub const MAX_PLUGIN_BYTES: u64 = 64 << 20;

/// The sandbox's limits (a recipe entry's `sandbox` table).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Memory cap in bytes (`memory_mib`, default 16).
    pub memory_bytes: usize,
    /// Fuel per call, plus `fuel_per_sample` per sample of a batch (`fuel_base`).
    pub fuel_base: u64,
    /// Fuel per sample of a batch (`fuel_per_sample`, default 100 000).
    pub fuel_per_sample: u64,
    /// Samples per `usn_noise_batch` call (`chunk`, default 4096).
    pub chunk: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            memory_bytes: 16 << 20,
            fuel_base: 10_000_000,
            fuel_per_sample: 100_000,
            chunk: 4096,
        }
    }
}

impl Limits {
    /// Read a `sandbox` table: `memory_mib`, `fuel_base`, `fuel_per_sample`, `chunk`.
    pub fn from_table(t: &toml::Table) -> Result<Self, String> {
        let mut l = Limits::default();
        for (k, v) in t {
            let n = v
                .as_integer()
                .filter(|&n| n > 0)
                .ok_or_else(|| format!("`sandbox.{k}` must be a positive integer, got {v}"))?
                as u64;
            match k.as_str() {
                "memory_mib" if n <= 4096 => l.memory_bytes = (n as usize) << 20,
                "memory_mib" => return Err(format!("`sandbox.memory_mib` must be at most 4096, got {n}")),
                "fuel_base" => l.fuel_base = n,
                "fuel_per_sample" => l.fuel_per_sample = n,
                "chunk" => l.chunk = n as usize,
                other => return Err(format!("unknown key `sandbox.{other}`; expected `memory_mib`, `fuel_base`, `fuel_per_sample` or `chunk`")),
            }
        }
        Ok(l)
    }
}

/// The engine every plugin runs on: fuel metering and a fixed stack limit. Cranelift runs
/// without its optimiser: measured on the Rust SDK example (`benches/wasm_noise.rs`), that
/// cuts a cold load from ≈ 185 ms to ≈ 75 ms while 50K samples take ≈ 1.6 ms instead of
/// ≈ 1.4 ms (native: ≈ 0.6 ms) — noise models are cheap, compilation is the larger cost.
///
/// Everything a plugin computes is the same on every machine: NaNs are canonicalised (a NaN's
/// sign and payload otherwise differ between x86 and ARM, and a plugin can read them through
/// `reinterpret`), and relaxed-SIMD instructions take their deterministic semantics (those of
/// the corresponding non-relaxed instructions) instead of the host CPU's. Measured (min of 40
/// runs, 50K samples, same machine): the WAT symmetric plugin 2.58 → 2.69 ms (1.04×), the
/// Rust SDK symmetric example 3.12 → 3.39 ms (1.09×), the float-heavy `boundary` example
/// 5.7 → 13.5 ms (2.4×, every float result gets a NaN check).
fn engine() -> &'static Engine {
    static ENGINE: OnceLock<Engine> = OnceLock::new();
    ENGINE.get_or_init(|| {
        let mut c = Config::new();
        c.consume_fuel(true)
            .max_wasm_stack(MAX_WASM_STACK)
            .cranelift_opt_level(wasmtime::OptLevel::None)
            .cranelift_nan_canonicalization(true)
            .relaxed_simd_deterministic(true)
            .memory_reservation(MEMORY_RESERVATION)
            .memory_guard_size(MEMORY_GUARD)
            .memory_reservation_for_growth(0);
        Engine::new(&c).expect("the wasmtime engine configuration is valid")
    })
}

/// A loaded, checked noise-model plugin.
pub struct WasmNoise {
    path: PathBuf,
    name: String,
    module: Module,
    params: Vec<u8>,
    limits: Limits,
    hash: String,
    has_last_error: bool,
    from_cache: bool,
}

/// The exports of an instance.
struct Exports {
    memory: Memory,
    alloc: TypedFunc<i32, i32>,
    init: TypedFunc<(i32, i32, f32, i64, i32, i32), i32>,
    batch: TypedFunc<(i32, i32, i32, i32, i32, i64), i32>,
    last_error: Option<TypedFunc<(), i64>>,
}

const REQUIRED: [(&str, &[&str], &[&str]); 4] = [
    ("usn_abi_version", &[], &["i32"]),
    ("usn_alloc", &["i32"], &["i32"]),
    (
        "usn_init",
        &["i32", "i32", "f32", "i64", "i32", "i32"],
        &["i32"],
    ),
    (
        "usn_noise_batch",
        &["i32", "i32", "i32", "i32", "i32", "i64"],
        &["i32"],
    ),
];

fn signature(params: &[&str], results: &[&str]) -> String {
    format!("({}) -> ({})", params.join(", "), results.join(", "))
}

impl WasmNoise {
    /// Load the plugin at `path` (compiling it, or reusing a compiled module from `cache`
    /// whose tag proves this installation wrote it), check its imports, exports and ABI
    /// version. `params` is the JSON given to `usn_init`. A compiled module is written to
    /// `cache` only once the plugin has passed every check.
    pub fn load(
        path: &Path,
        params: Vec<u8>,
        limits: Limits,
        cache: Option<&ModuleCache>,
    ) -> anyhow::Result<Self> {
        let file = path.display().to_string();
        let bytes = usn_core::files::read_bounded(path, MAX_PLUGIN_BYTES, "a WebAssembly plugin")
            .with_context(|| format!("{file}: cannot read the plugin"))?;
        if !bytes.starts_with(b"\0asm") && !file.ends_with(".wat") {
            bail!("{file}: not a WebAssembly module (no `\\0asm` header); build the plugin with `cargo build --release --target wasm32-unknown-unknown` and point `path` at target/wasm32-unknown-unknown/release/<name>.wasm");
        }
        let hash: String = Sha256::digest(&bytes)
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        let entry = cache.and_then(|c| crate::cache::entry(c, engine(), &hash, ENGINE_SETTINGS));
        let cached = entry
            .as_ref()
            .and_then(|e| crate::cache::load(engine(), e).ok());
        let from_cache = cached.is_some();
        let module = match cached {
            Some(m) => m,
            None => Module::new(engine(), &bytes).map_err(|e| {
                anyhow!(
                    "{file}: not a valid WebAssembly module: {}",
                    sanitize(format!("{e:#}").as_bytes())
                )
            })?,
        };
        if let Some(import) = module.imports().next() {
            bail!(
                "{file}: the plugin imports `{}.{}`; usn plugins may import nothing (no WASI: no files, clock or network). Build for wasm32-unknown-unknown with usn-noise-sdk and do not use I/O",
                sanitize(import.module().as_bytes()),
                sanitize(import.name().as_bytes())
            );
        }
        match module.get_export("memory") {
            Some(ExternType::Memory(m)) => {
                if m.is_64() {
                    bail!("{file}: exports a 64-bit memory; ABI v1 needs a 32-bit memory (target wasm32)");
                }
                let initial = m.minimum().saturating_mul(65536);
                if initial > limits.memory_bytes as u64 {
                    bail!(
                        "{file}: declares {} MiB of initial memory, more than the sandbox cap of {} MiB; shrink the plugin's memory or raise `sandbox.memory_mib`",
                        initial >> 20,
                        limits.memory_bytes >> 20
                    );
                }
            }
            _ => bail!("{file}: does not export `memory`; ABI v1 (wasm-noise/ABI.md) requires it"),
        }
        for (name, p, r) in REQUIRED {
            match module.get_export(name) {
                Some(ExternType::Func(f)) => {
                    let got_p: Vec<String> = f.params().map(|t| t.to_string()).collect();
                    let got_r: Vec<String> = f.results().map(|t| t.to_string()).collect();
                    if got_p != p || got_r != r {
                        bail!(
                            "{file}: export `{name}` has signature {}, ABI v1 expects {}; rebuild against usn-noise-sdk (see wasm-noise/ABI.md)",
                            signature(&got_p.iter().map(String::as_str).collect::<Vec<_>>(), &got_r.iter().map(String::as_str).collect::<Vec<_>>()),
                            signature(p, r)
                        );
                    }
                }
                Some(_) => bail!("{file}: export `{name}` is not a function"),
                None => bail!("{file}: missing export `{name}`; ABI v1 (wasm-noise/ABI.md) requires `usn_abi_version`, `usn_alloc`, `usn_init`, `usn_noise_batch` and `memory` — use `export_noise_model!` from usn-noise-sdk"),
            }
        }
        let has_last_error = matches!(module.get_export("usn_last_error"), Some(ExternType::Func(f)) if f.params().len() == 0 && f.results().map(|t| t.to_string()).collect::<Vec<_>>() == ["i64"]);
        let name = format!(
            "wasm:{}",
            path.file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default()
        );
        let plugin = Self {
            path: path.to_path_buf(),
            name,
            module,
            params,
            limits,
            hash,
            has_last_error,
            from_cache,
        };
        // Instantiate once now, so a wrong ABI version or a trapping start is reported at load.
        plugin.instantiate()?;
        // Only a plugin that passed every check is cached.
        if let (Some(entry), false) = (&entry, from_cache) {
            crate::cache::store(entry, &plugin.module);
        }
        Ok(plugin)
    }

    /// Whether the compiled module came from the cache.
    pub fn from_cache(&self) -> bool {
        self.from_cache
    }

    /// SHA-256 of the module's bytes.
    pub fn hash(&self) -> &str {
        &self.hash
    }

    /// The plugin file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn file(&self) -> String {
        self.path.display().to_string()
    }

    /// A fresh, limited instance with its exports, its ABI version checked.
    fn instantiate(&self) -> anyhow::Result<(Store<StoreLimits>, Exports)> {
        let file = self.file();
        let limits = StoreLimitsBuilder::new()
            .memory_size(self.limits.memory_bytes)
            .instances(1)
            .tables(4)
            .table_elements(1 << 20)
            .memories(1)
            .trap_on_grow_failure(true)
            .build();
        let mut store = Store::new(engine(), limits);
        store.limiter(|l| l);
        store.set_fuel(self.limits.fuel_base)?;
        let instance = Instance::new(&mut store, &self.module, &[])
            .map_err(|e| self.explain("instantiation", e, None, &mut store))?;
        let exports = Exports {
            memory: instance
                .get_memory(&mut store, "memory")
                .context("memory")?,
            alloc: instance.get_typed_func(&mut store, "usn_alloc")?,
            init: instance.get_typed_func(&mut store, "usn_init")?,
            batch: instance.get_typed_func(&mut store, "usn_noise_batch")?,
            last_error: if self.has_last_error {
                Some(instance.get_typed_func(&mut store, "usn_last_error")?)
            } else {
                None
            },
        };
        let version: TypedFunc<(), i32> = instance.get_typed_func(&mut store, "usn_abi_version")?;
        store.set_fuel(self.limits.fuel_base)?;
        let v = version
            .call(&mut store, ())
            .map_err(|e| self.explain("usn_abi_version", e, Some(&exports), &mut store))?;
        if v != ABI_VERSION {
            bail!("{file}: built for ABI v{v}; this usn supports ABI v{ABI_VERSION} only; rebuild the plugin against usn-noise-sdk {}", env!("CARGO_PKG_VERSION"));
        }
        Ok((store, exports))
    }

    /// The plugin's last error message, if it exports `usn_last_error` and set one: at most
    /// [`MAX_MESSAGE_BYTES`](crate::MAX_MESSAGE_BYTES) bytes of it, made safe to print
    /// ([`crate::sanitize`]).
    fn last_error(&self, exports: &Exports, store: &mut Store<StoreLimits>) -> Option<String> {
        let f = exports.last_error.as_ref()?;
        store.set_fuel(self.limits.fuel_base).ok()?;
        let packed = f.call(&mut *store, ()).ok()?;
        let (ptr, len) = (
            (packed as u64 >> 32) as usize,
            (packed as u64 & 0xffff_ffff) as usize,
        );
        if len == 0 {
            return None;
        }
        let data = exports.memory.data(&*store);
        // Only the part that can be shown is read (the full range must still be in bounds).
        match ptr.checked_add(len).filter(|&end| end <= data.len()) {
            Some(_) => Some(sanitize_prefix(
                &data[ptr..ptr + len.min(MAX_RAW_BYTES)],
                len,
            )),
            None => Some(format!(
                "(`usn_last_error` gave a message of {len} bytes at {ptr}, outside the plugin's {} bytes of memory)",
                data.len()
            )),
        }
    }

    /// Turn a failed call into an error naming the file, the call and what to do.
    fn explain(
        &self,
        call: &str,
        err: wasmtime::Error,
        exports: Option<&Exports>,
        store: &mut Store<StoreLimits>,
    ) -> anyhow::Error {
        let file = self.file();
        let message = exports.and_then(|x| self.last_error(x, store));
        let detail = message.map(|m| format!(": {m}")).unwrap_or_default();
        let what = match err.downcast_ref::<Trap>() {
            Some(Trap::OutOfFuel) => format!(
                "ran out of fuel (its deterministic instruction budget) — an infinite loop, or a model more expensive than the budget allows; raise `sandbox.fuel_per_sample` (now {}) if it is legitimately expensive",
                self.limits.fuel_per_sample
            ),
            Some(Trap::StackOverflow) => format!("overflowed its {} KiB wasm stack — unbounded recursion?", MAX_WASM_STACK >> 10),
            Some(Trap::MemoryOutOfBounds) => "accessed memory out of bounds — a bug in the plugin (a bad pointer or index)".to_string(),
            Some(Trap::UnreachableCodeReached) if !detail.is_empty() => format!("aborted{detail}"),
            Some(Trap::UnreachableCodeReached) => "hit `unreachable` (a panic or abort in the plugin; export `usn_last_error` via usn-noise-sdk to see its message)".to_string(),
            Some(t) => format!("trapped: {t}{detail}"),
            None => {
                // wasmtime's text can quote the module (names from its name section).
                let text = sanitize(format!("{err:#}").as_bytes());
                if text.contains("grow") || text.contains("memory") && text.contains("limit") {
                    format!("tried to grow its memory past the sandbox cap of {} MiB; raise `sandbox.memory_mib` if it needs more", self.limits.memory_bytes >> 20)
                } else {
                    format!("failed: {text}{detail}")
                }
            }
        };
        anyhow!("{file}: `{call}` {what}")
    }

    fn error_code(
        &self,
        call: &str,
        code: i32,
        exports: &Exports,
        store: &mut Store<StoreLimits>,
    ) -> anyhow::Error {
        let meaning = match code {
            -1 => " (the plugin rejected its configuration or parameters)",
            -2 => " (batch before a successful init)",
            -3 => " (arguments that do not fit)",
            _ => "",
        };
        let message = self
            .last_error(exports, store)
            .map(|m| format!(": {m}"))
            .unwrap_or_default();
        anyhow!(
            "{}: `{call}` returned error code {code}{meaning}{message}",
            self.file()
        )
    }

    /// Copy `bytes` into a fresh block of guest memory from `usn_alloc`.
    fn put(
        &self,
        exports: &Exports,
        store: &mut Store<StoreLimits>,
        bytes: &[u8],
    ) -> anyhow::Result<i32> {
        let ptr = self.alloc(exports, store, bytes.len())?;
        exports
            .memory
            .write(&mut *store, ptr as u32 as usize, bytes)
            .map_err(|_| {
                anyhow!(
                    "{}: `usn_alloc` returned {ptr}, outside the plugin's memory",
                    self.file()
                )
            })?;
        Ok(ptr)
    }

    fn alloc(
        &self,
        exports: &Exports,
        store: &mut Store<StoreLimits>,
        len: usize,
    ) -> anyhow::Result<i32> {
        store.set_fuel(self.limits.fuel_base)?;
        let len = i32::try_from(len).map_err(|_| {
            anyhow!(
                "{}: a block of {len} bytes is too large for a 32-bit plugin",
                self.file()
            )
        })?;
        exports
            .alloc
            .call(&mut *store, len)
            .map_err(|e| self.explain("usn_alloc", e, Some(exports), store))
    }

    /// Run the plugin over `input` in calls of `chunk` samples.
    pub fn run(&self, input: &NoiseInput<'_>, chunk: usize) -> anyhow::Result<Vec<u32>> {
        let (n, d) = (input.samples.len(), input.samples.state_dim());
        if n.checked_mul(d) != Some(input.samples.states.num_values()) {
            bail!(
                "{}: {} states of dimension {d} for {n} actions (the host's input is inconsistent)",
                self.file(),
                input.samples.states.num_values()
            );
        }
        let (num_actions, state_dim) =
            match (i32::try_from(input.samples.num_classes), i32::try_from(d)) {
                (Ok(k), Ok(d)) => (k, d),
                _ => bail!(
                    "{}: |A| = {} or |S| = {d} does not fit ABI v1's 32-bit arguments",
                    self.file(),
                    input.samples.num_classes
                ),
            };
        let (mut store, x) = self.instantiate()?;
        let store = &mut store;
        let cfg_ptr = self.put(&x, store, &self.params)?;
        store.set_fuel(self.limits.fuel_base)?;
        let code = x
            .init
            .call(
                &mut *store,
                (
                    num_actions,
                    state_dim,
                    input.epsilon as f32,
                    input.seed as i64,
                    cfg_ptr,
                    self.params.len() as i32,
                ),
            )
            .map_err(|e| self.explain("usn_init", e, Some(&x), store))?;
        if code != 0 {
            return Err(self.error_code("usn_init", code, &x, store));
        }
        let chunk = chunk.clamp(1, n.max(1));
        let states_len = chunk.saturating_mul(d).saturating_mul(4);
        let states_ptr = self.alloc(&x, store, states_len)?;
        let actions_ptr = self.alloc(&x, store, chunk.saturating_mul(4))?;
        let out_ptr = self.alloc(&x, store, chunk.saturating_mul(4))?;
        let mut noisy = Vec::with_capacity(n);
        for start in (0..n).step_by(chunk) {
            let end = (start + chunk).min(n);
            let m = end - start;
            // The ABI takes f32 states: frames held as bytes are decoded chunk by chunk.
            let states = input.samples.states.rows(start..end);
            let memory = x.memory.data_mut(&mut *store);
            write_le(memory, states_ptr, states.iter().map(|v| v.to_bits()))
                .map_err(|()| self.bad_block())?;
            write_le(
                memory,
                actions_ptr,
                input.samples.labels[start..end].iter().copied(),
            )
            .map_err(|()| self.bad_block())?;
            store.set_fuel(
                self.limits
                    .fuel_base
                    .saturating_add(self.limits.fuel_per_sample.saturating_mul(m as u64)),
            )?;
            let code = x
                .batch
                .call(
                    &mut *store,
                    (
                        states_ptr,
                        m as i32,
                        state_dim,
                        actions_ptr,
                        out_ptr,
                        start as i64,
                    ),
                )
                .map_err(|e| self.explain("usn_noise_batch", e, Some(&x), store))?;
            if code != 0 {
                return Err(self.error_code("usn_noise_batch", code, &x, store));
            }
            let out = block(x.memory.data(&*store), out_ptr, m).ok_or_else(|| self.bad_block())?;
            for (j, c) in out.chunks_exact(4).enumerate() {
                let a = u32::from_le_bytes([c[0], c[1], c[2], c[3]]);
                if a as usize >= input.samples.num_classes {
                    bail!(
                        "{}: `usn_noise_batch` returned action {a} for sample {}, outside 0..{} (|A| = {}); a plugin must return a valid action index",
                        self.file(),
                        start + j,
                        input.samples.num_classes,
                        input.samples.num_classes
                    );
                }
                noisy.push(a);
            }
        }
        Ok(noisy)
    }
}

impl WasmNoise {
    fn bad_block(&self) -> anyhow::Error {
        anyhow!(
            "{}: `usn_alloc` returned a block outside the plugin's memory",
            self.file()
        )
    }
}

/// The `words` 32-bit words at guest address `ptr` (an `i32` holding a 32-bit address), or
/// `None` if they are not all inside `memory`.
fn block(memory: &[u8], ptr: i32, words: usize) -> Option<&[u8]> {
    let start = ptr as u32 as usize;
    memory.get(start..start.checked_add(words.checked_mul(4)?)?)
}

/// Write 32-bit words little-endian into `memory` at `ptr` (Err if out of bounds).
fn write_le(
    memory: &mut [u8],
    ptr: i32,
    words: impl ExactSizeIterator<Item = u32>,
) -> Result<(), ()> {
    let start = ptr as u32 as usize;
    let end = words
        .len()
        .checked_mul(4)
        .and_then(|l| start.checked_add(l))
        .ok_or(())?;
    let dst = memory.get_mut(start..end).ok_or(())?;
    for (d, w) in dst.chunks_exact_mut(4).zip(words) {
        d.copy_from_slice(&w.to_le_bytes());
    }
    Ok(())
}

impl NoiseModel for WasmNoise {
    fn name(&self) -> &str {
        &self.name
    }

    fn corrupt(&self, input: &NoiseInput<'_>) -> anyhow::Result<Vec<u32>> {
        self.run(input, self.limits.chunk)
    }

    fn fingerprint(&self) -> String {
        format!(
            "wasm:{}:{:?}:{}",
            self.hash,
            self.limits,
            String::from_utf8_lossy(&self.params)
        )
    }
}
