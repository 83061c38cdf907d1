//! The sandbox changes nothing: the WAT symmetric plugin equals its native twin exactly, and
//! chunking never changes a plugin's output. The compiled-module cache is used on reload.

use rand::{Rng, SeedableRng};
use usn_framework::noise::{corrupt, NoiseInput, NoiseModel};
use usn_wasm_noise::twin::CounterSymmetric;
use usn_wasm_noise::{Limits, ModuleCache, WasmNoise};

fn wat_plugin() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/noise-plugins/symmetric.wat")
}

fn data(n: usize, d: usize, k: u32) -> (Vec<f32>, Vec<u32>) {
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    (
        (0..n * d).map(|_| rng.gen_range(-1.0..1.0)).collect(),
        (0..n).map(|_| rng.gen_range(0..k)).collect(),
    )
}

#[test]
fn wat_symmetric_equals_the_native_twin_in_any_chunking() {
    let (states, actions) = data(20_000, 8, 4);
    let plugin = WasmNoise::load(&wat_plugin(), vec![], Limits::default(), None).unwrap();
    for eps in [0.0, 0.2, 0.45] {
        let input = NoiseInput {
            states: &states,
            state_dim: 8,
            actions: &actions,
            num_actions: 4,
            epsilon: eps,
            seed: 77,
        };
        let native = CounterSymmetric.corrupt(&input).unwrap();
        let whole = plugin.run(&input, 20_000).unwrap();
        assert_eq!(whole, native, "ε = {eps}");
        assert_eq!(plugin.run(&input, 1024).unwrap(), native);
        assert_eq!(
            plugin.run(&input, 1).unwrap(),
            native,
            "one call per sample"
        );
        let (_, report) = corrupt(&plugin, &input).unwrap();
        let sigma = (eps * (1.0 - eps) / 20_000.0).sqrt();
        assert!(
            (report.flip_rate - eps).abs() <= 3.0 * sigma + 1e-12,
            "ε = {eps}: {}",
            report.flip_rate
        );
    }
}

#[test]
fn a_reload_uses_the_compiled_module_cache() {
    let dir = tempfile::tempdir().unwrap();
    let cache = ModuleCache::with_key_file(dir.path().join("wasm"), dir.path().join("key"));
    let a = WasmNoise::load(&wat_plugin(), vec![], Limits::default(), Some(&cache)).unwrap();
    assert!(!a.from_cache());
    let b = WasmNoise::load(&wat_plugin(), vec![], Limits::default(), Some(&cache)).unwrap();
    assert!(b.from_cache());
    assert_eq!(a.fingerprint(), b.fingerprint());
}
