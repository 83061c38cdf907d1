//! Every fault of a plugin gets a clear error naming the file, the call and what to do; the
//! host survives. Plugins are WAT fixtures, so no wasm32 toolchain is needed.

use std::path::PathBuf;
use usn_core::batch::Labelled;
use usn_core::noise::{NoiseInput, NoiseModel};
use usn_core::obs::ObsSlice;
use usn_wasm_noise::{Limits, WasmNoise};

/// A minimal valid plugin (identity noise) with pieces replaceable by name.
fn plugin(overrides: &[(&str, &str)]) -> String {
    let mut parts = vec![
        ("imports", String::new()),
        ("memory", r#"(memory (export "memory") 1)"#.to_string()),
        ("version", r#"(func (export "usn_abi_version") (result i32) (i32.const 1))"#.to_string()),
        ("alloc", r#"(global $heap (mut i32) (i32.const 1024))
          (func (export "usn_alloc") (param $len i32) (result i32) (local $p i32)
            (local.set $p (global.get $heap))
            (global.set $heap (i32.and (i32.add (i32.add (local.get $p) (local.get $len)) (i32.const 7)) (i32.const -8)))
            (if (i32.gt_u (global.get $heap) (i32.mul (memory.size) (i32.const 65536)))
              (then (drop (memory.grow (i32.add (i32.div_u (i32.sub (global.get $heap) (i32.mul (memory.size) (i32.const 65536))) (i32.const 65536)) (i32.const 1))))))
            (local.get $p))"#
            .to_string()),
        ("init", r#"(func (export "usn_init") (param i32 i32 f32 i64 i32 i32) (result i32) (i32.const 0))"#.to_string()),
        ("batch", r#"(func (export "usn_noise_batch") (param $s i32) (param $n i32) (param $d i32) (param $a i32) (param $o i32) (param $f i64) (result i32)
            (memory.copy (local.get $o) (local.get $a) (i32.shl (local.get $n) (i32.const 2)))
            (i32.const 0))"#
            .to_string()),
        ("extra", String::new()),
    ];
    for (name, text) in overrides {
        parts
            .iter_mut()
            .find(|(n, _)| n == name)
            .unwrap_or_else(|| panic!("no part {name}"))
            .1 = text.to_string();
    }
    format!(
        "(module\n{}\n)",
        parts
            .into_iter()
            .map(|(_, t)| t)
            .collect::<Vec<_>>()
            .join("\n")
    )
}

struct Fixture {
    _dir: tempfile::TempDir,
    path: PathBuf,
}

fn write(name: &str, text: &str) -> Fixture {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(name);
    std::fs::write(&path, text).unwrap();
    Fixture { _dir: dir, path }
}

const LIMITS: Limits = Limits {
    memory_bytes: 16 << 20,
    fuel_base: 10_000_000,
    fuel_per_sample: 10_000,
    chunk: 4096,
};

fn load(text: &str) -> Result<(WasmNoise, Fixture), String> {
    load_with(text, LIMITS)
}

fn load_with(text: &str, limits: Limits) -> Result<(WasmNoise, Fixture), String> {
    let f = write("plugin.wat", text);
    WasmNoise::load(&f.path, b"{}".to_vec(), limits, None)
        .map(|p| (p, f))
        .map_err(|e| format!("{e:#}"))
}

fn run(text: &str) -> String {
    run_with(text, LIMITS)
}

fn run_with(text: &str, limits: Limits) -> String {
    let (p, _f) = load_with(text, limits).unwrap_or_else(|e| panic!("load failed: {e}"));
    let states = vec![0.5f32; 64 * 3];
    let actions: Vec<u32> = (0..64).map(|i| i % 4).collect();
    let input = NoiseInput {
        samples: Labelled {
            states: ObsSlice::f32(&states, 3),
            labels: &actions,
            num_classes: 4,
        },
        epsilon: 0.3,
        seed: 1,
    };
    match p.corrupt(&input) {
        Ok(_) => panic!("the faulty plugin ran without an error"),
        Err(e) => format!("{e:#}"),
    }
}

fn expect(err: &str, parts: &[&str]) {
    assert!(err.contains("plugin.wat"), "no file named: {err}");
    for p in parts {
        assert!(err.contains(p), "`{p}` missing from: {err}");
    }
}

#[test]
fn a_valid_plugin_runs() {
    let (p, _f) = load(&plugin(&[])).unwrap();
    let actions: Vec<u32> = (0..10_000).map(|i| i % 4).collect();
    let states = vec![0.0f32; 10_000 * 2];
    let input = NoiseInput {
        samples: Labelled {
            states: ObsSlice::f32(&states, 2),
            labels: &actions,
            num_classes: 4,
        },
        epsilon: 0.1,
        seed: 0,
    };
    assert_eq!(p.corrupt(&input).unwrap(), actions);
}

#[test]
fn infinite_loop_runs_out_of_fuel() {
    let e = run(&plugin(&[(
        "batch",
        r#"(func (export "usn_noise_batch") (param i32 i32 i32 i32 i32 i64) (result i32) (loop $l (br $l)) (i32.const 0))"#,
    )]));
    expect(
        &e,
        &[
            "`usn_noise_batch`",
            "ran out of fuel",
            "infinite loop",
            "sandbox.fuel_per_sample",
        ],
    );
}

#[test]
fn memory_growth_past_the_cap_is_stopped() {
    let e = run(&plugin(&[(
        "batch",
        r#"(func (export "usn_noise_batch") (param i32 i32 i32 i32 i32 i64) (result i32) (drop (memory.grow (i32.const 1000))) (i32.const 0))"#,
    )]));
    expect(
        &e,
        &[
            "`usn_noise_batch`",
            "grow its memory past the sandbox cap of 16 MiB",
            "sandbox.memory_mib",
        ],
    );
}

#[test]
fn huge_initial_memory_is_rejected_at_load() {
    let e = load(&plugin(&[("memory", r#"(memory (export "memory") 2048)"#)]))
        .err()
        .unwrap();
    expect(
        &e,
        &[
            "128 MiB of initial memory",
            "cap of 16 MiB",
            "sandbox.memory_mib",
        ],
    );
}

#[test]
fn unreachable_is_reported() {
    let e = run(&plugin(&[(
        "batch",
        r#"(func (export "usn_noise_batch") (param i32 i32 i32 i32 i32 i64) (result i32) unreachable)"#,
    )]));
    expect(&e, &["`usn_noise_batch`", "unreachable"]);
}

#[test]
fn a_panic_message_reaches_the_user() {
    // What a Rust panic compiles to: the SDK's hook stores the message, then `unreachable`.
    let e = run(&plugin(&[
        (
            "batch",
            r#"(func (export "usn_noise_batch") (param i32 i32 i32 i32 i32 i64) (result i32) unreachable)"#,
        ),
        (
            "extra",
            r#"(data (i32.const 16) "the plugin panicked: index out of bounds")
                     (func (export "usn_last_error") (result i64) (i64.or (i64.shl (i64.const 16) (i64.const 32)) (i64.const 40)))"#,
        ),
    ]));
    expect(
        &e,
        &["`usn_noise_batch` aborted: the plugin panicked: index out of bounds"],
    );
}

#[test]
fn out_of_bounds_memory_access_is_reported() {
    let e = run(&plugin(&[(
        "batch",
        r#"(func (export "usn_noise_batch") (param i32 i32 i32 i32 i32 i64) (result i32) (i32.load (i32.const 0x7ffffff0)))"#,
    )]));
    expect(&e, &["`usn_noise_batch`", "out of bounds"]);
}

#[test]
fn stack_overflow_is_reported() {
    let e = run(&plugin(&[
        (
            "batch",
            r#"(func (export "usn_noise_batch") (param i32 i32 i32 i32 i32 i64) (result i32) (call $r (i32.const 0)))"#,
        ),
        (
            "extra",
            r#"(func $r (param i32) (result i32) (i32.add (call $r (i32.add (local.get 0) (i32.const 1))) (i32.const 1)))"#,
        ),
    ]));
    expect(
        &e,
        &["`usn_noise_batch`", "overflowed its 512 KiB wasm stack"],
    );
}

#[test]
fn any_import_is_rejected() {
    let e = load(&plugin(&[("imports", r#"(import "wasi_snapshot_preview1" "fd_write" (func (param i32 i32 i32 i32) (result i32)))"#)])).err().unwrap();
    expect(
        &e,
        &[
            "imports `wasi_snapshot_preview1.fd_write`",
            "may import nothing",
        ],
    );
}

#[test]
fn wrong_abi_version_is_rejected() {
    let e = load(&plugin(&[(
        "version",
        r#"(func (export "usn_abi_version") (result i32) (i32.const 2))"#,
    )]))
    .err()
    .unwrap();
    expect(
        &e,
        &["built for ABI v2", "supports ABI v1", "rebuild the plugin"],
    );
}

#[test]
fn missing_export_is_rejected() {
    let e = load(&plugin(&[("batch", "")])).err().unwrap();
    expect(
        &e,
        &["missing export `usn_noise_batch`", "export_noise_model!"],
    );
    let e = load(&plugin(&[("memory", "(memory 1)")])).err().unwrap();
    expect(&e, &["does not export `memory`"]);
}

#[test]
fn wrong_signature_is_rejected() {
    let e = load(&plugin(&[(
        "init",
        r#"(func (export "usn_init") (param i32 i32 f64 i64 i32 i32) (result i32) (i32.const 0))"#,
    )]))
    .err()
    .unwrap();
    expect(
        &e,
        &[
            "export `usn_init` has signature (i32, i32, f64, i64, i32, i32) -> (i32)",
            "expects (i32, i32, f32, i64, i32, i32) -> (i32)",
        ],
    );
}

#[test]
fn negative_codes_from_init_and_batch_are_reported_with_the_message() {
    let message = r#"(data (i32.const 16) "width must be > 0")
        (func (export "usn_last_error") (result i64) (i64.or (i64.shl (i64.const 16) (i64.const 32)) (i64.const 17)))"#;
    let e = run(&plugin(&[
        (
            "init",
            r#"(func (export "usn_init") (param i32 i32 f32 i64 i32 i32) (result i32) (i32.const -1))"#,
        ),
        ("extra", message),
    ]));
    expect(
        &e,
        &[
            "`usn_init` returned error code -1",
            "rejected its configuration",
            "width must be > 0",
        ],
    );
    let e = run(&plugin(&[(
        "batch",
        r#"(func (export "usn_noise_batch") (param i32 i32 i32 i32 i32 i64) (result i32) (i32.const -7))"#,
    )]));
    expect(&e, &["`usn_noise_batch` returned error code -7"]);
}

#[test]
fn out_of_range_actions_are_rejected() {
    let e = run(&plugin(&[(
        "batch",
        r#"(func (export "usn_noise_batch") (param $s i32) (param $n i32) (param i32 i32) (param $o i32) (param i64) (result i32)
        (i32.store (i32.add (local.get $o) (i32.const 8)) (i32.const 9)) (i32.const 0))"#,
    )]));
    expect(&e, &["returned action 9 for sample 2, outside 0..4"]);
}

#[test]
fn a_file_that_is_not_wasm_is_rejected() {
    let f = write("plugin.wasm", "this is not a module");
    let e = format!(
        "{:#}",
        WasmNoise::load(&f.path, vec![], Limits::default(), None)
            .err()
            .unwrap()
    );
    assert!(
        e.contains("plugin.wasm") && e.contains("not a WebAssembly module"),
        "{e}"
    );
    let f = write("plugin.wasm", "\0asm\x01\0\0\0garbage");
    let e = format!(
        "{:#}",
        WasmNoise::load(&f.path, vec![], Limits::default(), None)
            .err()
            .unwrap()
    );
    assert!(e.contains("not a valid WebAssembly module"), "{e}");
}

#[test]
fn the_host_survives_a_fault_and_runs_the_next_plugin() {
    let _ = run(&plugin(&[(
        "batch",
        r#"(func (export "usn_noise_batch") (param i32 i32 i32 i32 i32 i64) (result i32) unreachable)"#,
    )]));
    a_valid_plugin_runs();
}

/// `usn_last_error` pointing at `len` bytes at 16 (a data segment `text` there, if given).
fn message_plugin(memory_pages: u32, text: &str, len: u64, init: &str) -> String {
    plugin(&[
        (
            "memory",
            &format!(r#"(memory (export "memory") {memory_pages})"#),
        ),
        ("init", init),
        (
            "extra",
            &format!(
                r#"(data (i32.const 16) "{text}")
                (func (export "usn_last_error") (result i64) (i64.or (i64.shl (i64.const 16) (i64.const 32)) (i64.const {len})))"#
            ),
        ),
    ])
}

const INIT_FAILS: &str =
    r#"(func (export "usn_init") (param i32 i32 f32 i64 i32 i32) (result i32) (i32.const -5))"#;

#[test]
fn a_huge_message_is_cut() {
    // 16 MiB of message (it made each failed trial's journal line ~100 MB).
    let len = (16u64 << 20) - 16;
    // Filling 16 MiB costs fuel per byte.
    let limits = Limits {
        fuel_base: 1 << 30,
        ..LIMITS
    };
    let e = run_with(
        &message_plugin(
            256,
            "",
            len,
            &format!(
                r#"(func (export "usn_init") (param i32 i32 f32 i64 i32 i32) (result i32)
                (memory.fill (i32.const 16) (i32.const 0x41) (i32.const {len})) (i32.const -5))"#
            ),
        ),
        limits,
    );
    let kept = usn_wasm_noise::MAX_MESSAGE_BYTES;
    expect(
        &e,
        &[
            "`usn_init` returned error code -5: AAAA",
            &format!("{}… ({} bytes cut)", "A".repeat(kept), len as usize - kept),
        ],
    );
    assert!(e.len() < kept + 300, "{} bytes", e.len());
}

#[test]
fn escape_sequences_and_control_characters_are_stripped_from_messages() {
    let text = r"\1b[2J\1b[31merror\1b[0m:\0d fake prompt $ \07\1b]0;title\07\0abad \ff\fe width\00\7f\c2\9b31m";
    let e = run(&message_plugin(1, text, 66, INIT_FAILS));
    expect(
        &e,
        &["error code -5: error: fake prompt $  bad \u{fffd}\u{fffd} width"],
    );
    for c in ['\u{1b}', '\r', '\u{7}', '\n', '\0', '\u{7f}', '\u{9b}'] {
        assert!(!e.contains(c), "{c:?} in {e:?}");
    }
    assert!(!e.contains("[31m") && !e.contains("title"), "{e:?}");
}

#[test]
fn a_message_outside_memory_is_reported_not_read() {
    for (ptr, len) in [(65530u64, 100u64), (0xffff_fff0, 0xffff_ffff)] {
        let e = run(&plugin(&[
            ("init", INIT_FAILS),
            (
                "extra",
                &format!(
                    r#"(func (export "usn_last_error") (result i64) (i64.or (i64.shl (i64.const {ptr}) (i64.const 32)) (i64.const {len})))"#
                ),
            ),
        ]));
        expect(
            &e,
            &[
                "error code -5",
                &format!("a message of {len} bytes at {ptr}, outside the plugin's 65536 bytes"),
            ],
        );
    }
}

#[test]
fn names_from_the_module_are_sanitised() {
    let e = load(&plugin(&[(
        "imports",
        r#"(import "\1b[2Jwasi" "fd_write\0d\07" (func))"#,
    )]))
    .err()
    .unwrap();
    expect(&e, &["imports `wasi.fd_write`"]);
    assert!(!e.contains('\u{1b}') && !e.contains('\r'), "{e:?}");
}

#[test]
fn blocks_outside_memory_from_usn_alloc_are_reported() {
    // Each of the four blocks (config, states, actions, output) in turn is a bad pointer.
    for bad in 0..4 {
        for ptr in ["-8", "-1", "65535", "0x7ffffff8"] {
            let e = run(&plugin(&[
                (
                    "batch",
                    r#"(func (export "usn_noise_batch") (param i32 i32 i32 i32 i32 i64) (result i32) (i32.const 0))"#,
                ),
                (
                    "alloc",
                    &format!(
                        r#"(global $calls (mut i32) (i32.const 0))
                    (func (export "usn_alloc") (param $len i32) (result i32)
                      (global.set $calls (i32.add (global.get $calls) (i32.const 1)))
                      (if (result i32) (i32.eq (global.get $calls) (i32.const {})) (then (i32.const {ptr}))
                        (else (i32.mul (global.get $calls) (i32.const 4096)))))"#,
                        bad + 1
                    ),
                ),
            ]));
            expect(&e, &["outside the plugin's memory"]);
        }
    }
}

#[test]
fn host_input_that_does_not_fit_is_an_error_not_a_panic() {
    let (p, _f) = load(&plugin(&[])).unwrap();
    let actions = [0u32, 1, 2, 3];
    static STATES: [f32; 7] = [0.0; 7];
    let input = |states: &'static [f32], num_actions| NoiseInput {
        samples: Labelled {
            states: ObsSlice::f32(states, 2),
            labels: &actions,
            num_classes: num_actions,
        },
        epsilon: 0.1,
        seed: 0,
    };
    let e = format!("{:#}", p.corrupt(&input(&STATES, 4)).unwrap_err());
    expect(&e, &["7 states of dimension 2 for 4 actions"]);
    let e = format!("{:#}", p.corrupt(&input(&[0.0; 8], 1 << 31)).unwrap_err());
    expect(&e, &["does not fit ABI v1's 32-bit arguments"]);
    assert_eq!(p.corrupt(&input(&[0.0; 8], 4)).unwrap(), actions);
}

/// The engine reserves 16 MiB of address space per linear memory (so plugins run under
/// `ulimit -v`): a memory that a raised cap lets grow past that is moved with its contents,
/// and accesses past its end still trap (explicit bounds checks).
#[test]
fn memory_grows_past_the_reservation_and_bounds_still_hold() {
    let limits = Limits {
        memory_bytes: 64 << 20,
        ..LIMITS
    };
    // Grow to 41 MiB, write near its end, copy the labels through, read the value back.
    let grow = plugin(&[(
        "batch",
        r#"(func (export "usn_noise_batch") (param $s i32) (param $n i32) (param $d i32) (param $a i32) (param $o i32) (param $f i64) (result i32)
            (drop (memory.grow (i32.const 640)))
            (i32.store (i32.const 41000000) (i32.const 7))
            (memory.copy (local.get $o) (local.get $a) (i32.shl (local.get $n) (i32.const 2)))
            (if (i32.ne (i32.load (i32.const 41000000)) (i32.const 7)) (then unreachable))
            (i32.const 0))"#,
    )]);
    let (p, _f) = load_with(&grow, limits).unwrap();
    let actions: Vec<u32> = (0..1000).map(|i| i % 4).collect();
    let states = vec![0.0f32; 1000 * 2];
    let input = NoiseInput {
        samples: Labelled {
            states: ObsSlice::f32(&states, 2),
            labels: &actions,
            num_classes: 4,
        },
        epsilon: 0.1,
        seed: 0,
    };
    assert_eq!(p.corrupt(&input).unwrap(), actions);
    // One byte past the end of a 1-page memory.
    let e = run(&plugin(&[(
        "batch",
        r#"(func (export "usn_noise_batch") (param i32 i32 i32 i32 i32 i64) (result i32) (i32.load (i32.mul (memory.size) (i32.const 65536))))"#,
    )]));
    expect(&e, &["`usn_noise_batch`", "out of bounds"]);
}
