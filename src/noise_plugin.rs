//! `usn noise new` (scaffold a plugin crate) and `usn noise inspect` (run a plugin on
//! synthetic data and show what it does): the plugin author's first tools.

use anyhow::{bail, Context};
use rand::{Rng, SeedableRng};
use std::fmt::Write;
use std::path::{Path, PathBuf};
use usn_core::batch::Labelled;
use usn_core::noise::{corrupt, NoiseInput};
use usn_core::obs::ObsSlice;
use usn_wasm_noise::{Limits, WasmNoise};

/// The folder inside a scaffolded plugin crate that holds the guest SDK's source.
const SDK_DIR: &str = "usn-noise-sdk";

/// The guest SDK's source, compiled into this binary so that `usn noise new` works from the
/// binary alone, on any machine (a scaffold must not point at the folder usn was built in).
const SDK_SOURCE: &str = include_str!("../wasm-noise/sdk/src/lib.rs");

/// Write the guest SDK (`usn-noise-sdk`, this build's version) as a crate at `dir`.
fn write_sdk(dir: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir.join("src"))
        .with_context(|| format!("creating {}", dir.display()))?;
    std::fs::write(
        dir.join("Cargo.toml"),
        format!(
            r#"[package]
name = "usn-noise-sdk"
description = "Guest SDK for usn noise-model plugins compiled to WebAssembly (ABI v1), as usn {version} ships it"
version = "{version}"
edition = "2021"
license = "MIT OR Apache-2.0"

[dependencies]
serde = {{ version = "1", default-features = false, features = ["derive", "std"] }}
serde_json = "1"
"#,
            version = env!("CARGO_PKG_VERSION")
        ),
    )?;
    std::fs::write(dir.join("src/lib.rs"), SDK_SOURCE)?;
    Ok(())
}

/// Create the crate `dir/<name>` for a new noise plugin, with the guest SDK's source in
/// `dir/<name>/usn-noise-sdk/` (so it builds on any machine with the wasm32 target, from the
/// `usn` binary alone); returns its folder.
pub fn scaffold(parent: &Path, name: &str) -> anyhow::Result<PathBuf> {
    if name.is_empty()
        || !name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
        || name.starts_with(|c: char| c.is_ascii_digit())
    {
        bail!("`{name}` is not a valid crate name (letters, digits, `-`, `_`; not starting with a digit)");
    }
    let dir = parent.join(name);
    if dir.exists() {
        bail!("{} already exists", dir.display());
    }
    let lib = name.replace('-', "_");
    std::fs::create_dir_all(dir.join("src"))
        .with_context(|| format!("creating {}", dir.display()))?;
    write_sdk(&dir.join(SDK_DIR))?;
    std::fs::write(
        dir.join("Cargo.toml"),
        format!(
            r#"[package]
name = "{name}"
version = "0.1.0"
edition = "2021"

[lib]
crate-type = ["cdylib"]

[dependencies]
# The guest SDK of this usn, written beside the plugin by `usn noise new` (no checkout needed).
usn-noise-sdk = {{ path = "{SDK_DIR}" }}
serde = {{ version = "1", features = ["derive"] }}

[profile.release]
opt-level = 3
lto = true
panic = "abort"

# A standalone crate, not part of an enclosing workspace.
[workspace]
"#
        ),
    )?;
    std::fs::write(
        dir.join("src/lib.rs"),
        r#"//! A usn noise model. Edit `noise`; see usn-noise-sdk's docs and wasm-noise/ABI.md.
use usn_noise_sdk::{export_noise_model, Config, NoiseModel, SampleRng};

/// Parameters from the recipe's `params = { ... }` (JSON), checked by serde.
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {}

pub struct MyNoise;

impl NoiseModel for MyNoise {
    fn new(cfg: &Config) -> Result<Self, String> {
        let _params: Params = cfg.params()?;
        Ok(MyNoise)
    }

    fn noise(&self, cfg: &Config, _state: &[f32], action: u32, rng: &mut SampleRng) -> u32 {
        // Symmetric noise: flip with probability ε to a uniformly drawn other action.
        if rng.next_f64() < f64::from(cfg.epsilon) { rng.other_than(action, cfg.num_actions) } else { action }
    }
}

export_noise_model!(MyNoise);
"#,
    )?;
    std::fs::write(
        dir.join("README.md"),
        format!(
            "# {name}\n\nA usn noise-model plugin. `usn-noise-sdk/` is the guest SDK of the usn that wrote this crate (its source, so that the crate builds anywhere). Build it:\n\n    rustup target add wasm32-unknown-unknown\n    cargo build --release --target wasm32-unknown-unknown\n\nCheck it:\n\n    usn noise inspect target/wasm32-unknown-unknown/release/{lib}.wasm --actions 4 --state-dim 8 --epsilon 0.3\n\nUse it in a recipe:\n\n    [[noise]]\n    kind = \"wasm\"\n    path = \"{name}/target/wasm32-unknown-unknown/release/{lib}.wasm\"\n    rates = [0.2, 0.4]\n    params = {{}}\n"
        ),
    )?;
    std::fs::write(dir.join(".gitignore"), "target/\nCargo.lock\n")?;
    Ok(dir)
}

/// Options of `usn noise inspect`.
#[derive(Debug, Clone)]
pub struct Inspect {
    /// The plugin.
    pub path: PathBuf,
    /// |A|.
    pub actions: usize,
    /// |S|.
    pub state_dim: usize,
    /// ε.
    pub epsilon: f64,
    /// Synthetic samples.
    pub samples: usize,
    /// Seed of the data and of the noise instance.
    pub seed: u64,
    /// Params as JSON.
    pub params: String,
}

/// The most synthetic samples `usn noise inspect` draws.
pub const MAX_INSPECT_SAMPLES: usize = 10_000_000;

/// The most synthetic state values (samples × state size) it holds: 2²⁷, half a GiB of `f32`.
pub const MAX_INSPECT_VALUES: usize = 1 << 27;

impl Inspect {
    /// Fail, naming the flag, unless every option is in range (before anything is allocated).
    pub fn check(&self) -> anyhow::Result<()> {
        use usn_core::demos::{MAX_CLASSES, MAX_STATE_DIM};
        if !(2..=MAX_CLASSES).contains(&self.actions) {
            bail!(
                "--actions: expected a number of actions in 2..={MAX_CLASSES}, got {}",
                self.actions
            );
        }
        if !(1..=MAX_STATE_DIM).contains(&self.state_dim) {
            bail!(
                "--state-dim: expected a state size in 1..={MAX_STATE_DIM}, got {}",
                self.state_dim
            );
        }
        if !(1..=MAX_INSPECT_SAMPLES).contains(&self.samples) {
            bail!(
                "--samples: expected a number of samples in 1..={MAX_INSPECT_SAMPLES}, got {}",
                self.samples
            );
        }
        if self.samples.saturating_mul(self.state_dim) > MAX_INSPECT_VALUES {
            bail!(
                "--samples × --state-dim = {} × {} is more than the {MAX_INSPECT_VALUES} \
                 synthetic state values `usn noise inspect` draws; lower one of them",
                self.samples,
                self.state_dim
            );
        }
        if !(self.epsilon.is_finite() && (0.0..=1.0).contains(&self.epsilon)) {
            bail!(
                "--epsilon: expected a noise rate in [0, 1], got {}",
                self.epsilon
            );
        }
        Ok(())
    }
}

/// Load the plugin, run it on synthetic states (uniform in [−1, 1]) with uniform actions, and
/// describe what it did.
pub fn inspect(o: &Inspect) -> anyhow::Result<String> {
    o.check()?;
    let params: serde_json::Value = serde_json::from_str(&o.params)
        .context("--params must be JSON (e.g. '{\"width\": 0.1}')")?;
    let start = std::time::Instant::now();
    let plugin = WasmNoise::load(
        &o.path,
        serde_json::to_vec(&params)?,
        Limits::default(),
        Some(&usn_wasm_noise::ModuleCache::new(
            usn_wasm_noise::default_cache_dir(),
        )),
    )?;
    let load = start.elapsed();
    let mut rng = rand::rngs::StdRng::seed_from_u64(o.seed);
    let states: Vec<f32> = (0..o.samples * o.state_dim)
        .map(|_| rng.gen_range(-1.0..1.0))
        .collect();
    let actions: Vec<u32> = (0..o.samples)
        .map(|_| rng.gen_range(0..o.actions as u32))
        .collect();
    let input = NoiseInput {
        samples: Labelled {
            states: ObsSlice::f32(&states, o.state_dim),
            labels: &actions,
            num_classes: o.actions,
        },
        epsilon: o.epsilon,
        seed: o.seed,
    };
    let start = std::time::Instant::now();
    let (_, report) = corrupt(&plugin, &input)?;
    let run = start.elapsed();
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{}: ABI v{} ok, no imports, sha256 {}",
        o.path.display(),
        usn_wasm_noise::ABI_VERSION,
        &plugin.hash()[..16]
    );
    let _ = writeln!(
        s,
        "loaded in {:.1} ms ({}), {} samples in {:.1} ms",
        load.as_secs_f64() * 1e3,
        if plugin.from_cache() {
            "compiled module from the cache"
        } else {
            "compiled"
        },
        o.samples,
        run.as_secs_f64() * 1e3
    );
    // The standard error of the realised rate itself: a model need not flip at rate ε
    // (symmetric noise drawn over all |A| actions flips at ε·(1 − 1/|A|)), so a σ computed from
    // ε would call a correct model many σ off.
    let p = report.flip_rate;
    let sigma = (p * (1.0 - p) / o.samples as f64).sqrt();
    let _ = writeln!(
        s,
        "realised flip rate: {p:.4} ± {sigma:.4} (binomial standard error of the realised rate \
         over {} samples; ε = {})",
        o.samples, o.epsilon
    );
    let _ = writeln!(
        s,
        "empirical transition matrix M[a][ã] (rows: clean action, columns: noisy action):"
    );
    let _ = write!(s, "       ");
    for q in 0..o.actions {
        let _ = write!(s, " {q:>7}");
    }
    s.push('\n');
    for (p, row) in report.transition.iter().enumerate() {
        let _ = write!(s, "  {p:>4} ");
        for v in row {
            let _ = write!(s, " {v:>7.4}");
        }
        let _ = writeln!(s, "   (n = {})", report.counts[p].iter().sum::<u64>());
    }
    Ok(s)
}
