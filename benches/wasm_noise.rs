//! Native symmetric noise vs the same model in the WebAssembly sandbox (the WAT example, so no
//! wasm32 toolchain is needed), 50K samples, |S| = 8, |A| = 4: the plugin in one batch, in
//! chunks of 1024 and one call per sample; and loading a plugin cold (compiling) and from the
//! compiled-module cache. Targets: batched plugin ≤ 3× native; cold load ≤ 50 ms; cached
//! load ≤ 1 ms. With the Rust example plugins built (`cargo test --test wasm_plugins`), also
//! their loads and runs.
//!
//!     cargo bench --bench wasm_noise

use criterion::{criterion_group, criterion_main, Criterion};
use rand::{Rng, SeedableRng};
use std::path::Path;
use usn_core::batch::Labelled;
use usn_core::noise::{NoiseInput, NoiseModel, Symmetric};
use usn_core::obs::ObsSlice;
use usn_wasm_noise::native_reference::CounterSymmetric;
use usn_wasm_noise::{Limits, ModuleCache, WasmNoise};

fn bench(c: &mut Criterion) {
    let (n, d, k) = (50_000, 8, 4);
    let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    let states: Vec<f32> = (0..n * d).map(|_| rng.gen_range(-1.0..1.0)).collect();
    let actions: Vec<u32> = (0..n).map(|_| rng.gen_range(0..k as u32)).collect();
    let input = NoiseInput {
        samples: Labelled {
            states: ObsSlice::f32(&states, d),
            labels: &actions,
            num_classes: k,
        },
        epsilon: 0.3,
        seed: 7,
    };
    let wat = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/noise-plugins/symmetric.wat");
    let plugin = WasmNoise::load(&wat, vec![], Limits::default(), None).unwrap();

    let mut g = c.benchmark_group("noise_50k");
    g.sample_size(20);
    g.bench_function("native_symmetric", |b| {
        b.iter(|| Symmetric.corrupt(&input).unwrap())
    });
    g.bench_function("native_reference_counter_symmetric", |b| {
        b.iter(|| CounterSymmetric.corrupt(&input).unwrap())
    });
    g.bench_function("plugin_one_batch", |b| {
        b.iter(|| plugin.run(&input, n).unwrap())
    });
    g.bench_function("plugin_chunks_1024", |b| {
        b.iter(|| plugin.run(&input, 1024).unwrap())
    });
    g.bench_function("plugin_corrupt_default_chunks_4096", |b| {
        b.iter(|| plugin.corrupt(&input).unwrap())
    });
    g.bench_function("plugin_per_sample", |b| {
        b.iter(|| plugin.run(&input, 1).unwrap())
    });
    g.finish();

    let mut g = c.benchmark_group("plugin_load");
    g.sample_size(10);
    g.bench_function("cold", |b| {
        b.iter(|| WasmNoise::load(&wat, vec![], Limits::default(), None).unwrap())
    });
    // A cached load reads the entry, checks its HMAC tag and deserialises it.
    let dir = tempfile::tempdir().unwrap();
    let cache = ModuleCache::with_key_file(dir.path().join("wasm"), dir.path().join("key"));
    WasmNoise::load(&wat, vec![], Limits::default(), Some(&cache)).unwrap();
    g.bench_function("cached", |b| {
        b.iter(|| WasmNoise::load(&wat, vec![], Limits::default(), Some(&cache)).unwrap())
    });
    // The Rust example plugin (SDK + serde_json), when `cargo test --test wasm_plugins` has
    // built it.
    let rust = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("target/wasm-plugins/wasm32-unknown-unknown/release/symmetric_noise.wasm");
    if rust.exists() {
        let load = |cache: Option<&ModuleCache>| {
            WasmNoise::load(&rust, b"{}".to_vec(), Limits::default(), cache).unwrap()
        };
        g.bench_function("rust_sdk_plugin_cold", |b| b.iter(|| load(None)));
        load(Some(&cache));
        g.bench_function("rust_sdk_plugin_cached", |b| b.iter(|| load(Some(&cache))));
        let plugin = load(None);
        g.bench_function("rust_sdk_plugin_corrupt_50k", |b| {
            b.iter(|| plugin.corrupt(&input).unwrap())
        });
    }
    // The boundary example (float-heavy: a dot product and an `exp` per sample), on the first
    // four state components, when built: what NaN canonicalisation costs.
    let boundary = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("target/wasm-plugins/wasm32-unknown-unknown/release/boundary_noise.wasm");
    if boundary.exists() {
        let states4: Vec<f32> = states.chunks(d).flat_map(|s| s[..4].to_vec()).collect();
        let input4 = NoiseInput {
            samples: Labelled {
                states: ObsSlice::f32(&states4, 4),
                ..input.samples
            },
            ..input
        };
        let plugin = WasmNoise::load(&boundary, b"{}".to_vec(), Limits::default(), None).unwrap();
        g.bench_function("rust_sdk_boundary_corrupt_50k", |b| {
            b.iter(|| plugin.corrupt(&input4).unwrap())
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
