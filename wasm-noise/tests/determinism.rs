//! The sandbox changes nothing: the WAT symmetric plugin equals its native reference exactly, and
//! chunking never changes a plugin's output (the Rust example plugins are checked the same way
//! in `tests/wasm_plugins.rs`). Floating point and relaxed SIMD give the same bits on every
//! CPU. The compiled-module cache is used on reload.

use rand::{Rng, SeedableRng};
use usn_core::batch::Labelled;
use usn_core::noise::{corrupt, NoiseInput, NoiseModel};
use usn_core::obs::ObsSlice;
use usn_wasm_noise::native_reference::CounterSymmetric;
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
fn wat_symmetric_equals_the_native_reference_in_any_chunking() {
    let (states, actions) = data(20_000, 8, 4);
    let plugin = WasmNoise::load(&wat_plugin(), vec![], Limits::default(), None).unwrap();
    for eps in [0.0, 0.2, 0.45] {
        let input = NoiseInput {
            samples: Labelled {
                states: ObsSlice::f32(&states, 8),
                labels: &actions,
                num_classes: 4,
            },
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

/// A plugin whose `usn_noise_batch` writes, for each sample, `$value` (a WAT expression of the
/// sample's first state component `$x`), to show what the engine computes.
fn probe(value: &str) -> String {
    format!(
        r#"(module
  (memory (export "memory") 1)
  (global $heap (mut i32) (i32.const 1024))
  (func (export "usn_abi_version") (result i32) (i32.const 1))
  (func (export "usn_alloc") (param $len i32) (result i32) (local $p i32)
    (local.set $p (global.get $heap))
    (global.set $heap (i32.and (i32.add (i32.add (local.get $p) (local.get $len)) (i32.const 7)) (i32.const -8)))
    (local.get $p))
  (func (export "usn_init") (param i32 i32 f32 i64 i32 i32) (result i32) (i32.const 0))
  (func $value (param $x f32) (result i32) {value})
  (func (export "usn_noise_batch") (param $s i32) (param $n i32) (param $d i32) (param $a i32) (param $o i32) (param $f i64) (result i32)
    (local $j i32)
    (block $done (loop $each
      (br_if $done (i32.ge_u (local.get $j) (local.get $n)))
      (i32.store (i32.add (local.get $o) (i32.shl (local.get $j) (i32.const 2)))
        (call $value (f32.load (i32.add (local.get $s) (i32.shl (i32.mul (local.get $j) (local.get $d)) (i32.const 2))))))
      (local.set $j (i32.add (local.get $j) (i32.const 1)))
      (br $each)))
    (i32.const 0)))"#
    )
}

/// Run `probe(value)` on states `xs` (|S| = 1) and return its outputs (values below 2³¹).
fn run_probe(value: &str, xs: &[f32]) -> Vec<u32> {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("probe.wat");
    std::fs::write(&path, probe(value)).unwrap();
    let plugin = WasmNoise::load(&path, vec![], Limits::default(), None).unwrap();
    let actions = vec![0; xs.len()];
    let input = NoiseInput {
        samples: Labelled {
            states: ObsSlice::f32(xs, 1),
            labels: &actions,
            // Any value a probe writes below 2³¹ passes the host's range check (a NaN with
            // the sign bit set fails it, with its bits in the message).
            num_classes: i32::MAX as usize,
        },
        epsilon: 0.1,
        seed: 0,
    };
    plugin.run(&input, xs.len()).unwrap()
}

/// A NaN's bits differ between CPUs (x86 makes 0/0 negative, ARM positive, and payloads
/// propagate differently); the engine canonicalises every NaN a float operation produces, so
/// a plugin that looks at the bits sees the same value everywhere.
#[test]
fn nans_are_canonical_whatever_the_cpu() {
    let xs = [0.0f32, 1.5, -2.0, f32::INFINITY];
    // 0/0 and ∞ − ∞ at run time (x − x is 0, or NaN for ∞).
    let zero_by_zero = run_probe(
        "(local $z f32) (local.set $z (f32.sub (local.get $x) (local.get $x)))
         (i32.reinterpret_f32 (f32.div (local.get $z) (local.get $z)))",
        &xs,
    );
    assert_eq!(zero_by_zero, [0x7fc0_0000; 4], "{zero_by_zero:08x?}");
    // A NaN with a payload and the sign bit, through arithmetic: the payload does not leak.
    let payload = run_probe(
        "(i32.reinterpret_f32 (f32.add (f32.reinterpret_i32 (i32.const 0xffa0_0001)) (local.get $x)))",
        &xs,
    );
    assert_eq!(payload, [0x7fc0_0000; 4], "{payload:08x?}");
    let f64_nan = run_probe(
        "(local $z f64) (local.set $z (f64.promote_f32 (f32.sub (local.get $x) (local.get $x))))
         (i32.wrap_i64 (i64.shr_u (i64.reinterpret_f64 (f64.div (local.get $z) (local.get $z))) (i64.const 32)))",
        &xs[..3],
    );
    assert_eq!(f64_nan, [0x7ff8_0000; 3], "{f64_nan:08x?}");
}

/// Relaxed-SIMD instructions may differ between CPUs; the engine gives them their
/// deterministic semantics (those of the strict instructions).
#[test]
fn relaxed_simd_is_deterministic() {
    let xs = [0.0f32, 3.7, -1e10, 1e10];
    // relaxed_trunc: NaN → 0 and saturation (x86's cvttps2dq would give 0x8000_0000).
    let trunc = run_probe(
        "(local $z f32) (local.set $z (f32.sub (local.get $x) (local.get $x)))
         (i32x4.extract_lane 0 (i32x4.relaxed_trunc_f32x4_s
            (f32x4.replace_lane 1 (f32x4.splat (f32.div (local.get $z) (local.get $z))) (local.get $x))))",
        &xs,
    );
    assert_eq!(trunc, [0; 4]);
    let trunc = run_probe(
        "(i32.shr_u (i32x4.extract_lane 1 (i32x4.relaxed_trunc_f32x4_s (f32x4.splat (local.get $x)))) (i32.const 1))",
        &xs,
    );
    assert_eq!(trunc, [0, 1, 0x4000_0000, 0x3fff_ffff]);
    // relaxed_swizzle with an index ≥ 16 gives 0 (x86's pshufb would read lane index & 15).
    let swizzle = run_probe(
        "(i8x16.extract_lane_u 0 (i8x16.relaxed_swizzle
            (v128.const i8x16 7 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15)
            (i8x16.splat (i32.add (i32.const 0x20) (i32.trunc_sat_f32_u (local.get $x))))))",
        &[0.0, 1.0],
    );
    assert_eq!(swizzle, [0, 0]);
}
