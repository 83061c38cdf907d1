//! Fuzzing the host's side of the plugin boundary: a generated plugin returns arbitrary values
//! from every export — ABI versions, `usn_alloc` pointers (negative, past the end of memory,
//! unaligned), error codes, actions (also out of range), `usn_last_error` pointers and lengths
//! and message bytes (escapes, invalid UTF-8, longer than the cap), traps — and the host must
//! answer with its output or a clean error, never a panic: an error names the file, is short
//! and printable; an output has one valid action per sample and is exactly what the plugin
//! wrote.

use proptest::prelude::*;
use usn_core::batch::Labelled;
use usn_core::noise::NoiseInput;
use usn_core::obs::ObsSlice;
use usn_wasm_noise::{Limits, WasmNoise, MAX_MESSAGE_BYTES};

/// Where the generated plugin keeps its data.
const ALLOC_TABLE: u32 = 0;
const WORDS_AT: u32 = 1024;
const MESSAGE_AT: u32 = 4096;
const PAGE: i64 = 65536;
/// The valid blocks `usn_alloc` hands out (config, states, actions, output), 8 KiB each.
const BLOCKS: [i32; 4] = [16384, 24576, 32768, 40960];
const MAX_SAMPLES: usize = 64;

#[derive(Debug, Clone)]
enum Ptr {
    Valid,
    Raw(i32),
    /// Relative to the end of the memory.
    FromEnd(i32),
}

#[derive(Debug, Clone)]
enum LastError {
    Absent,
    /// The message bytes at `MESSAGE_AT`.
    Message,
    /// Any packed `ptr << 32 | len`.
    Raw(i64),
}

#[derive(Debug, Clone)]
struct Guest {
    pages: u32,
    abi: i32,
    allocs: [Ptr; 4],
    init_code: i32,
    batch_code: i32,
    batch_traps: bool,
    words: Vec<u32>,
    message: Vec<u8>,
    last_error: LastError,
}

#[derive(Debug, Clone)]
struct Host {
    n: usize,
    state_dim: usize,
    num_actions: usize,
    chunk: usize,
}

fn ptr() -> impl Strategy<Value = Ptr> {
    prop_oneof![
        8 => Just(Ptr::Valid),
        1 => any::<i32>().prop_map(Ptr::Raw),
        1 => (-64i32..64).prop_map(Ptr::FromEnd),
    ]
}

fn code() -> impl Strategy<Value = i32> {
    prop_oneof![8 => Just(0), 1 => -8i32..8, 1 => any::<i32>()]
}

fn case() -> impl Strategy<Value = (Guest, Host)> {
    (
        0..=MAX_SAMPLES,
        0usize..4,
        1usize..6,
        1usize..(MAX_SAMPLES + 8),
    )
        .prop_flat_map(|(n, state_dim, num_actions, chunk)| {
            let word = prop_oneof![
                9 => 0..num_actions as u32,
                1 => any::<u32>(),
            ];
            let message = prop_oneof![
                2 => proptest::collection::vec(any::<u8>(), 0..64),
                1 => proptest::collection::vec(any::<u8>(), 0..6000),
                1 => proptest::collection::vec(
                    prop_oneof![Just(0x1bu8), Just(b'['), Just(b']'), Just(7), Just(b'\r'), 0x20u8..0x7f, 0x80u8..=0xff],
                    0..3000,
                ),
            ];
            let last_error = prop_oneof![
                1 => Just(LastError::Absent),
                3 => Just(LastError::Message),
                1 => any::<i64>().prop_map(LastError::Raw),
            ];
            let guest = (
                1u32..=3,
                prop_oneof![9 => Just(1), 1 => any::<i32>()],
                [ptr(), ptr(), ptr(), ptr()],
                code(),
                code(),
                proptest::bool::weighted(0.1),
                proptest::collection::vec(word, n),
                message,
                last_error,
            )
                .prop_map(
                    |(pages, abi, allocs, init_code, batch_code, batch_traps, words, message, last_error)| Guest {
                        pages,
                        abi,
                        allocs,
                        init_code,
                        batch_code,
                        batch_traps,
                        words,
                        message,
                        last_error,
                    },
                );
            (
                guest,
                Just(Host {
                    n,
                    state_dim,
                    num_actions,
                    chunk,
                }),
            )
        })
}

fn bytes_as_wat(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("\\{b:02x}")).collect()
}

impl Guest {
    fn alloc(&self, i: usize) -> i32 {
        match self.allocs[i] {
            Ptr::Valid => BLOCKS[i],
            Ptr::Raw(p) => p,
            Ptr::FromEnd(d) => (i64::from(self.pages) * PAGE + i64::from(d)) as i32,
        }
    }

    fn well_behaved(&self) -> bool {
        self.abi == 1
            && self.allocs.iter().all(|p| matches!(p, Ptr::Valid))
            && self.init_code == 0
            && self.batch_code == 0
            && !self.batch_traps
    }

    fn wat(&self) -> String {
        let table: Vec<u8> = (0..4).flat_map(|i| self.alloc(i).to_le_bytes()).collect();
        let words: Vec<u8> = self.words.iter().flat_map(|w| w.to_le_bytes()).collect();
        let last_error = match &self.last_error {
            LastError::Absent => String::new(),
            LastError::Message => format!(
                r#"(func (export "usn_last_error") (result i64) (i64.const {}))"#,
                (i64::from(MESSAGE_AT) << 32) | self.message.len() as i64
            ),
            LastError::Raw(v) => {
                format!(r#"(func (export "usn_last_error") (result i64) (i64.const {v}))"#)
            }
        };
        let batch_body = if self.batch_traps {
            "unreachable".to_string()
        } else {
            format!(
                "(memory.copy (local.get $o)
                   (i32.add (i32.const {WORDS_AT}) (i32.shl (i32.wrap_i64 (local.get $f)) (i32.const 2)))
                   (i32.shl (local.get $n) (i32.const 2)))
                 (i32.const {})",
                self.batch_code
            )
        };
        format!(
            r#"(module
  (memory (export "memory") {pages})
  (data (i32.const {ALLOC_TABLE}) "{table}")
  (data (i32.const {WORDS_AT}) "{words}")
  (data (i32.const {MESSAGE_AT}) "{message}")
  (global $calls (mut i32) (i32.const 0))
  (func (export "usn_abi_version") (result i32) (i32.const {abi}))
  (func (export "usn_alloc") (param $len i32) (result i32) (local $p i32)
    (local.set $p (i32.load (i32.add (i32.const {ALLOC_TABLE}) (i32.shl (i32.and (global.get $calls) (i32.const 3)) (i32.const 2)))))
    (global.set $calls (i32.add (global.get $calls) (i32.const 1)))
    (local.get $p))
  (func (export "usn_init") (param i32 i32 f32 i64 i32 i32) (result i32) (i32.const {init}))
  (func (export "usn_noise_batch") (param $s i32) (param $n i32) (param $d i32) (param $a i32) (param $o i32) (param $f i64) (result i32)
    {batch_body})
  {last_error})"#,
            pages = self.pages,
            table = bytes_as_wat(&table),
            words = bytes_as_wat(&words),
            message = bytes_as_wat(&self.message),
            abi = self.abi,
            init = self.init_code,
        )
    }
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 256,
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    /// Whatever the plugin returns, the host answers with a valid output or a clean error.
    #[test]
    fn arbitrary_guest_outputs_give_a_result_or_a_clean_error((guest, host) in case()) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("fuzz.wat");
        std::fs::write(&path, guest.wat()).unwrap();
        let states: Vec<f32> = (0..host.n * host.state_dim).map(|i| i as f32 * 0.25 - 3.0).collect();
        let actions: Vec<u32> = (0..host.n).map(|i| (i % host.num_actions) as u32).collect();
        let input = NoiseInput {
 samples: Labelled { states: ObsSlice::f32(&states, host.state_dim), labels: &actions, num_classes: host.num_actions },
 epsilon: 0.2,
 seed: 5,
 };
        let result = WasmNoise::load(&path, b"{}".to_vec(), Limits::default(), None)
            .and_then(|p| p.run(&input, host.chunk));
        match result {
            Ok(out) => {
                prop_assert_eq!(&out, &guest.words, "the output is what the plugin wrote");
                prop_assert!(out.iter().all(|&a| (a as usize) < host.num_actions));
            }
            Err(e) => {
                let text = format!("{e:#}");
                let valid_words = guest.words.iter().all(|&a| (a as usize) < host.num_actions);
                prop_assert!(
                    !(guest.well_behaved() && valid_words),
                    "a well-behaved plugin failed: {}", text
                );
                prop_assert!(text.contains("fuzz.wat"), "no file named: {}", text);
                prop_assert!(
                    text.len() <= path.display().to_string().len() + MAX_MESSAGE_BYTES + 400,
                    "{} bytes: {}", text.len(), text
                );
                prop_assert!(
                    !text.chars().any(|c| c.is_control()),
                    "control character in {:?}", text
                );
            }
        }
    }
}
