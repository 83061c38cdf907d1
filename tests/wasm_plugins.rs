//! WebAssembly noise plugins end to end through the CLI: the Rust example plugins are built
//! for wasm32-unknown-unknown (`rustup target add wasm32-unknown-unknown`), inspected, compared
//! with their native reference, used in recipes — a faulty one fails only its own trials — and
//! `usn noise new` scaffolds a crate that builds.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;
use usn_core::batch::Labelled;
use usn_core::noise::{NoiseInput, NoiseModel};
use usn_core::obs::ObsSlice;
use usn_wasm_noise::native_reference::CounterSymmetric;
use usn_wasm_noise::{Limits, WasmNoise};

/// One cargo build at a time (they share a target folder).
static BUILD: Mutex<()> = Mutex::new(());

/// Build the plugin crate at `dir` for wasm32 and return its `.wasm`.
fn build(dir: &Path, lib: &str) -> PathBuf {
    let _guard = BUILD.lock().unwrap_or_else(|e| e.into_inner());
    let target = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/wasm-plugins");
    let out = Command::new(env!("CARGO"))
        .args([
            "build",
            "--release",
            "--target",
            "wasm32-unknown-unknown",
            "--manifest-path",
        ])
        .arg(dir.join("Cargo.toml"))
        .env("CARGO_TARGET_DIR", &target)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "building {} failed (is the target installed? `rustup target add wasm32-unknown-unknown`):\n{}",
        dir.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    target.join(format!("wasm32-unknown-unknown/release/{lib}.wasm"))
}

fn example(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("examples/noise-plugins")
        .join(name)
}

fn usn(args: &[&str]) -> (bool, String, String) {
    usn_with(args, &[])
}

/// Run the CLI with extra environment variables; its compiled-module cache key lives in the
/// tests' scratch folder, not the user's configuration.
fn usn_with(args: &[&str], env: &[(&str, &Path)]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_usn"))
        .args(args)
        .env(
            "USN_KEY_FILE",
            Path::new(env!("CARGO_TARGET_TMPDIR")).join("wasm-plugins-cache.key"),
        )
        .envs(env.iter().copied())
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn rust_symmetric_plugin_equals_its_native_reference_and_the_wat_version() {
    let wasm = build(&example("symmetric"), "symmetric_noise");
    let rust = WasmNoise::load(&wasm, b"{}".to_vec(), Limits::default(), None).unwrap();
    let wat = WasmNoise::load(
        &example("symmetric.wat"),
        b"{}".to_vec(),
        Limits::default(),
        None,
    )
    .unwrap();
    let n = 50_000;
    let states: Vec<f32> = (0..n * 8)
        .map(|i| ((i * 7919) % 1000) as f32 / 500.0 - 1.0)
        .collect();
    let actions: Vec<u32> = (0..n as u32).map(|i| (i * 31 + 7) % 4).collect();
    let input = NoiseInput {
        samples: Labelled {
            states: ObsSlice::f32(&states, 8),
            labels: &actions,
            num_classes: 4,
        },
        epsilon: 0.35,
        seed: 2024,
    };
    let reference = CounterSymmetric.corrupt(&input).unwrap();
    assert_eq!(rust.corrupt(&input).unwrap(), reference);
    assert_eq!(
        rust.run(&input, 999).unwrap(),
        reference,
        "chunking changed the result"
    );
    assert_eq!(wat.corrupt(&input).unwrap(), reference);
    assert!(reference.iter().zip(&actions).any(|(a, b)| a != b));

    let (ok, stdout, stderr) = usn(&[
        "noise",
        "inspect",
        wasm.to_str().unwrap(),
        "--actions",
        "4",
        "--state-dim",
        "8",
        "--epsilon",
        "0.3",
    ]);
    assert!(ok, "{stderr}");
    assert!(
        stdout.contains("ABI v1 ok") && stdout.contains("realised flip rate: 0.30"),
        "{stdout}"
    );
    assert!(stdout.contains("empirical transition matrix"), "{stdout}");
}

/// A plugin that fails on every sample (here: it panics) is refused by `usn validate` and
/// `usn run` before any work, naming the entry; one that fails only in the run fails its own
/// trials, each error is printed once with its count, and the others still run.
#[test]
fn a_panicking_plugin_fails_its_own_trials_and_the_others_still_run() {
    let wasm = build(&example("symmetric"), "symmetric_noise");
    let boundary = build(&example("boundary"), "boundary_noise");
    let dir = tempfile::tempdir().unwrap();
    let entries = |faulty_params: &str| {
        format!(
            "\n[[noise]]\nkind = \"wasm\"\nname = \"faulty\"\npath = \"{}\"\nrates = [0.2]\nparams = {faulty_params}\n\n[[noise]]\nkind = \"wasm\"\nname = \"boundary\"\npath = \"{}\"\nrates = [0.3]\nparams = {{ width = 0.05 }}\n",
            wasm.display(),
            boundary.display()
        )
    };
    let faulty = common::write_recipe(
        dir.path(),
        &common::small_recipe(dir.path(), &entries("{ panic = true }")),
    );
    for cmd in ["validate", "run"] {
        let (ok, _, stderr) = usn(&[cmd, "--no-progress", faulty.to_str().unwrap()]
            .into_iter()
            .filter(|a| cmd == "run" || *a != "--no-progress")
            .collect::<Vec<_>>());
        assert!(!ok, "{stderr}");
        assert!(
            stderr.contains("`noise[2].params`")
                && stderr.contains("the plugin fails on 32 synthetic samples of this recipe's sizes (|A| = 2, 4 state values) at ε = 0.2")
                && stderr.contains("injected fault"),
            "{stderr}"
        );
    }
    assert!(!dir.path().join("out").exists(), "work started");

    // A fault that shows only in the run: the validated recipe's plugin swapped for one that
    // panics (what a plugin failing on real states only does).
    let path = common::write_recipe(
        dir.path(),
        &common::small_recipe(dir.path(), &entries("{}")),
    );
    let mut recipe = usn_experiment::recipe::Recipe::load(&path, &usn::registry()).unwrap();
    recipe.noise[2].model = std::sync::Arc::new(
        WasmNoise::load(
            &wasm,
            br#"{"panic": true}"#.to_vec(),
            Limits::default(),
            None,
        )
        .unwrap(),
    );
    let report = usn_experiment::runner::run(
        &recipe,
        &usn_experiment::runner::RunOptions {
            threads: Some(2),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!((report.executed, report.failed), (24, 4));
    assert_eq!(report.errors.len(), 1, "{:?}", report.errors);
    assert_eq!(report.errors[0].1, 4);
    let summary = std::fs::read_to_string(dir.path().join("out/summary.md")).unwrap();
    assert!(
        summary.contains("**4 trials failed**, with 1 distinct error:")
            && summary.contains("- 4 trials: `")
            && summary.contains("repeats these errors unless what caused them"),
        "{summary}"
    );
    assert!(
        summary.contains("## Noise: boundary") && summary.contains("## Noise: faulty"),
        "{summary}"
    );
    let journal = std::fs::read_to_string(dir.path().join("out/trials.jsonl")).unwrap();
    let records: Vec<serde_json::Value> = journal
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(records.len(), 24);
    let failed: Vec<_> = records.iter().filter(|r| r["status"] == "failed").collect();
    assert_eq!(failed.len(), 4);
    for r in &failed {
        assert_eq!(r["noise"], "faulty");
        let e = r["error"].as_str().unwrap();
        assert!(
            e.contains("symmetric_noise.wasm")
                && e.contains("`usn_noise_batch` aborted: the plugin panicked")
                && e.contains("injected fault"),
            "{e}"
        );
    }
    // The boundary plugin flips labels near CartPole's decision boundary only: fewer than ε.
    let flips: Vec<f64> = records
        .iter()
        .filter(|r| r["noise"] == "boundary")
        .map(|r| r["flip_rate"].as_f64().unwrap())
        .collect();
    assert!(flips.iter().all(|&f| f > 0.0 && f < 0.3), "{flips:?}");
    // A report rebuilt from the journal alone lists them again.
    let md = usn_experiment::runner::report(&dir.path().join("out"), Some(&recipe)).unwrap();
    assert!(
        md.contains("**4 trials failed**, with 1 distinct error:"),
        "{md}"
    );
}

#[test]
fn bad_plugin_settings_are_rejected_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.wasm");
    std::fs::write(&bad, "nope").unwrap();
    let extra = format!(
        "\n[[noise]]\nkind = \"wasm\"\npath = \"{}\"\nrates = [0.2]\n",
        bad.display()
    );
    let path = common::write_recipe(dir.path(), &common::small_recipe(dir.path(), &extra));
    let (ok, _, stderr) = usn(&["validate", path.to_str().unwrap()]);
    assert!(
        !ok && stderr.contains("`noise[2].path`") && stderr.contains("not a WebAssembly module"),
        "{stderr}"
    );
    let extra = format!("\n[[noise]]\nkind = \"wasm\"\npath = \"{}\"\nrates = [0.2]\nsandbox = {{ memory_mb = 4 }}\n", example("symmetric.wat").display());
    let path = common::write_recipe(dir.path(), &common::small_recipe(dir.path(), &extra));
    let (ok, _, stderr) = usn(&["validate", path.to_str().unwrap()]);
    assert!(
        !ok && stderr.contains("unknown key `sandbox.memory_mb`"),
        "{stderr}"
    );
    let path = common::write_recipe(
        dir.path(),
        &common::small_recipe(dir.path(), "").replacen(
            "kind = \"symmetric\"",
            "kind = \"symmetric\"\npath = \"x.wasm\"",
            1,
        ),
    );
    let (ok, _, stderr) = usn(&["validate", path.to_str().unwrap()]);
    assert!(
        !ok && stderr.contains("symmetric noise takes no `path`"),
        "{stderr}"
    );
}

/// A plugin's `path` is taken from the recipe's folder, as dataset paths are, whatever the
/// working directory; a missing one is named as resolved; a run's copy of the recipe
/// (`<output>/recipe.toml`, with `recipe-dir.txt` beside it) resolves it as the original did.
#[test]
fn a_plugins_path_is_relative_to_the_recipe() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for sub in ["plugins", "recipes"] {
        std::fs::create_dir(d.join(sub)).unwrap();
    }
    std::fs::copy(example("symmetric.wat"), d.join("plugins/sym.wat")).unwrap();
    let extra = "\n[[noise]]\nkind = \"wasm\"\nname = \"mine\"\npath = \"../plugins/sym.wat\"\nrates = [0.2]\n";
    let text = common::small_recipe(d, extra).replace("seeds = [0, 1]", "seeds = [0]");
    let recipe = d.join("recipes/mine.toml");
    std::fs::write(&recipe, &text).unwrap();
    let cli = |args: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_usn"))
            .args(args)
            // Not the recipe's folder: from here `../plugins/sym.wat` does not exist.
            .current_dir(d)
            .env(
                "USN_KEY_FILE",
                Path::new(env!("CARGO_TARGET_TMPDIR")).join("wasm-plugins-cache.key"),
            )
            .output()
            .unwrap();
        (
            out.status.success(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    let (ok, err) = cli(&["run", "--no-progress", recipe.to_str().unwrap()]);
    assert!(ok, "{err}");
    let output = d.join("out");
    let copy = output.join("recipe.toml");
    assert!(output.join("recipe-dir.txt").is_file());
    let (ok, err) = cli(&["validate", copy.to_str().unwrap()]);
    assert!(ok, "the run's copy: {err}");
    // Missing: the error names the path as resolved from the recipe's folder.
    std::fs::write(
        &recipe,
        text.replace("../plugins/sym.wat", "../plugins/gone.wat"),
    )
    .unwrap();
    let (ok, err) = cli(&["validate", recipe.to_str().unwrap()]);
    let resolved = d.join("recipes/../plugins/gone.wat");
    assert!(
        !ok && err.contains("`noise[2].path`") && err.contains(&resolved.display().to_string()),
        "{err}"
    );
}

#[test]
fn a_scaffolded_plugin_builds_and_runs() {
    let dir = tempfile::tempdir().unwrap();
    let (ok, stdout, stderr) = usn(&[
        "noise",
        "new",
        "my-noise",
        "--dir",
        dir.path().to_str().unwrap(),
    ]);
    assert!(ok, "{stderr}");
    assert!(
        stdout.contains("cargo build --release --target wasm32-unknown-unknown"),
        "{stdout}"
    );
    let lib = std::fs::read_to_string(dir.path().join("my-noise/src/lib.rs")).unwrap();
    assert!(lib.lines().count() <= 30, "the scaffold should stay short");
    // It names nothing of the machine usn was built on: the SDK is written beside it.
    let manifest = std::fs::read_to_string(dir.path().join("my-noise/Cargo.toml")).unwrap();
    assert!(
        !manifest.contains(env!("CARGO_MANIFEST_DIR"))
            && manifest.contains("path = \"usn-noise-sdk\""),
        "{manifest}"
    );
    assert_eq!(
        std::fs::read_to_string(dir.path().join("my-noise/usn-noise-sdk/src/lib.rs")).unwrap(),
        std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("wasm-noise/sdk/src/lib.rs")
        )
        .unwrap()
    );
    let wasm = build(&dir.path().join("my-noise"), "my_noise");
    let (ok, stdout, stderr) = usn(&[
        "noise",
        "inspect",
        wasm.to_str().unwrap(),
        "--actions",
        "3",
        "--state-dim",
        "2",
        "--epsilon",
        "0.2",
    ]);
    assert!(ok, "{stderr}");
    assert!(
        stdout.contains("realised flip rate: 0.2") || stdout.contains("realised flip rate: 0.19"),
        "{stdout}"
    );
    let (ok, _, stderr) = usn(&[
        "noise",
        "new",
        "my-noise",
        "--dir",
        dir.path().to_str().unwrap(),
    ]);
    assert!(!ok && stderr.contains("already exists"), "{stderr}");
}

/// The shipped plugins keep no state across calls, so how the host chunks the data never
/// changes their output (ABI.md, "Determinism").
#[test]
fn the_shipped_plugins_give_the_same_output_for_any_chunking() {
    let n = 10_000;
    let states: Vec<f32> = (0..n * 4)
        .map(|i| ((i * 7919 + 13) % 2001) as f32 / 1000.0 - 1.0)
        .collect();
    let actions: Vec<u32> = (0..n as u32).map(|i| (i * 31 + 7) % 3).collect();
    let input = NoiseInput {
        samples: Labelled {
            states: ObsSlice::f32(&states, 4),
            labels: &actions,
            num_classes: 3,
        },
        epsilon: 0.3,
        seed: 99,
    };
    // Frames of k / 255 values, held as bytes and as f32: the host decodes the bytes chunk by
    // chunk into the ABI's f32 states.
    let frames: Vec<f32> = (0..n * 4)
        .map(|i| usn_core::obs::decode_u8(((i * 7919 + 13) % 256) as u8))
        .collect();
    let bytes = usn_core::obs::Observations::from_f32(frames.clone(), 4);
    assert_eq!(bytes.encoding(), usn_core::obs::Encoding::U8);
    let frame_input = |states| NoiseInput {
        samples: Labelled {
            states,
            labels: &actions,
            num_classes: 3,
        },
        epsilon: 0.3,
        seed: 99,
    };
    let plugins = [
        (build(&example("symmetric"), "symmetric_noise"), "{}"),
        (
            build(&example("boundary"), "boundary_noise"),
            r#"{"width": 0.05}"#,
        ),
        (example("symmetric.wat"), "{}"),
    ];
    for (path, params) in plugins {
        let p = WasmNoise::load(&path, params.into(), Limits::default(), None).unwrap();
        let as_f32 = p.run(&frame_input(ObsSlice::f32(&frames, 4)), 999).unwrap();
        assert_eq!(
            p.run(&frame_input(bytes.view()), 999).unwrap(),
            as_f32,
            "{}: byte-held frames",
            path.display()
        );
        let whole = p.run(&input, n).unwrap();
        assert!(
            whole.iter().zip(&actions).any(|(a, b)| a != b),
            "{}: no label flipped",
            path.display()
        );
        for chunk in [1, 2, 7, 999, 4096, n - 1] {
            assert_eq!(
                p.run(&input, chunk).unwrap(),
                whole,
                "{} in chunks of {chunk}",
                path.display()
            );
        }
    }
}

/// A recipe's plugins are compiled into its `experiment.cache_dir` (`wasm/`), not
/// `$USN_CACHE_DIR` nor `.usn-cache` under the current folder.
#[test]
fn compiled_plugins_are_cached_under_the_recipes_cache_dir() {
    let dir = tempfile::tempdir().unwrap();
    let elsewhere = dir.path().join("env-cache");
    let extra = format!(
        "\n[[noise]]\nkind = \"wasm\"\npath = \"{}\"\nrates = [0.2]\n",
        example("symmetric.wat").display()
    );
    let path = common::write_recipe(dir.path(), &common::small_recipe(dir.path(), &extra));
    let (ok, _, stderr) = usn_with(
        &["validate", path.to_str().unwrap()],
        &[("USN_CACHE_DIR", &elsewhere)],
    );
    assert!(ok, "{stderr}");
    let entries: Vec<_> = std::fs::read_dir(dir.path().join("cache/wasm"))
        .expect("no cache/wasm under the recipe's cache_dir")
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(
        entries.len() == 1 && entries[0].ends_with(".cwasm"),
        "{entries:?}"
    );
    assert!(!elsewhere.exists(), "$USN_CACHE_DIR was used");
}
