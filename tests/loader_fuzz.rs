//! Fuzzing the readers of files usn did not write itself, under an 8 GiB address-space limit
//! (`common::limit_memory`): a reader that allocates what a file claims aborts the test.
//!
//! - `.npy` arrays: valid files of small shapes with bytes overwritten, cut at any length, and
//!   their header length, version and dictionary replaced by arbitrary values, read by every
//!   reader a dataset load uses;
//! - `meta.json`: a real set's metadata with fields replaced by arbitrary JSON (huge, negative
//!   and fractional numbers, arrays of huge numbers, strings, nulls), read by
//!   [`DemoMeta::read`] (what validation and loading call);
//! - `trials.jsonl`: journals of real record lines mutated byte by byte, arbitrary bytes
//!   (NUL, escapes, invalid UTF-8), long lines and cut last lines, read by the journal reader.
//!
//! The properties: no reader panics or aborts; what a reader accepts is consistent (an array
//! of the shape asked for, metadata whose sizes agree, records that parse back). The case
//! counts are fixed and printed, and the seed is fixed unless `PROPTEST_RNG_SEED` is set
//! (`PROPTEST_CASES` raises the counts), so the suite is deterministic.

mod common;

use proptest::prelude::*;
use proptest::test_runner::TestRunner;
use std::sync::atomic::{AtomicUsize, Ordering};
use usn_core::demos::{npy, Budget, DemoMeta, Demonstrations};

/// Cases per reader.
const NPY_CASES: u32 = 3000;
const META_CASES: u32 = 1500;
const JOURNAL_CASES: u32 = 600;

fn runner(cases: u32) -> TestRunner {
    TestRunner::new(common::fuzz_config(cases, 23, 500))
}

/// A mutation of a file's bytes.
#[derive(Debug, Clone)]
enum Mutation {
    /// Overwrite the byte at (index mod length).
    Set(usize, u8),
    /// Cut the file at (length mod its length + 1).
    Cut(usize),
    /// Replace the version byte and the header length (version 1: 2 bytes, else 4).
    Header(u8, u32),
    /// Replace the header dictionary's text from (index mod length) on.
    Dict(usize, String),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        4 => (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Mutation::Set(i, b)),
        1 => any::<usize>().prop_map(Mutation::Cut),
        2 => (0u8..5, prop_oneof![any::<u32>(), 0u32..200, Just(u32::MAX)])
            .prop_map(|(v, n)| Mutation::Header(v, n)),
        2 => (
            any::<usize>(),
            prop_oneof![
                "\\PC{0,40}",
                Just("(18446744073709551615, 18446744073709551615), }".to_string()),
                Just("'descr': '<f4', 'fortran_order': False, 'shape': (3,".to_string()),
            ]
        )
            .prop_map(|(i, s)| Mutation::Dict(i, s)),
    ]
}

fn apply(bytes: &mut Vec<u8>, m: &Mutation) {
    match m {
        Mutation::Set(i, b) if !bytes.is_empty() => {
            let n = bytes.len();
            bytes[i % n] = *b;
        }
        Mutation::Set(..) => {}
        Mutation::Cut(at) => {
            let n = bytes.len();
            bytes.truncate(at % (n + 1));
        }
        Mutation::Header(v, len) => {
            if bytes.len() >= 12 {
                bytes[6] = *v;
                if *v == 1 {
                    bytes[8..10].copy_from_slice(&(*len as u16).to_le_bytes());
                } else {
                    bytes[8..12].copy_from_slice(&len.to_le_bytes());
                }
            }
        }
        Mutation::Dict(i, text) => {
            if bytes.len() > 10 {
                let at = 10 + i % (bytes.len() - 10);
                let end = (at + text.len()).min(bytes.len());
                bytes[at..end].copy_from_slice(&text.as_bytes()[..end - at]);
            }
        }
    }
}

#[test]
fn npy_readers_never_panic_nor_allocate_what_a_file_claims() {
    common::limit_memory();
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("x.npy");
    let count = AtomicUsize::new(0);
    let strategy = (
        0usize..6,
        1usize..5,
        0u8..4,
        proptest::collection::vec(mutation(), 0..4),
    );
    runner(NPY_CASES)
        .run(&strategy, |(n, d, dtype, mutations)| {
            count.fetch_add(1, Ordering::Relaxed);
            let values: Vec<f32> = (0..n * d).map(|i| i as f32 / 255.0).collect();
            match dtype {
                0 => npy::write_f32(&p, &values, &[n, d]).unwrap(),
                1 => npy::write_u8(&p, &vec![3u8; n * d], &[n, d]).unwrap(),
                2 => npy::write_u32(&p, &vec![1u32; n], &[n]).unwrap(),
                _ => npy::write_bool(&p, &vec![true; n], &[n]).unwrap(),
            }
            let mut bytes = std::fs::read(&p).unwrap();
            for m in &mutations {
                apply(&mut bytes, m);
            }
            std::fs::write(&p, &bytes).unwrap();
            if let Ok(v) = npy::read_f32(&p, &[n, d]) {
                prop_assert_eq!(v.len(), n * d);
            }
            if let Ok(obs) = npy::read_observations(&p, [n, d]) {
                prop_assert_eq!((obs.len(), obs.dim()), (n, d));
                let states = obs.view();
                if let Ok(next) = npy::read_next_states(&p, [n, d], states) {
                    prop_assert_eq!(next.len(), n);
                }
            }
            if let Ok(v) = npy::read_u32(&p, &[n]) {
                prop_assert_eq!(v.len(), n);
            }
            if let Ok(v) = npy::read_bool(&p, &[n]) {
                prop_assert_eq!(v.len(), n);
            }
            if let Ok(v) = npy::read_u8(&p, &[n, d]) {
                prop_assert_eq!(v.len(), n * d);
            }
            Ok(())
        })
        .unwrap();
    println!(
        "npy fuzz: {} cases, none panicked",
        count.load(Ordering::Relaxed)
    );
}

/// Arbitrary JSON for a field: sizes that overflow, negative and fractional numbers,
/// strings, arrays of huge numbers.
fn json_value() -> impl Strategy<Value = serde_json::Value> {
    use serde_json::json;
    prop_oneof![
        any::<u64>().prop_map(|n| json!(n)),
        prop_oneof![
            Just(0u64),
            Just(1),
            Just(4),
            Just(1024),
            Just(1025),
            Just(u64::MAX)
        ]
        .prop_map(|n| json!(n)),
        any::<i64>().prop_map(|n| json!(n)),
        any::<f64>().prop_map(|x| json!(x)),
        "\\PC{0,12}".prop_map(|s| json!(s)),
        proptest::collection::vec(any::<u64>(), 0..5).prop_map(|v| json!(v)),
        proptest::collection::vec(0u64..50, 0..5).prop_map(|v| json!(v)),
        Just(json!(null)),
        Just(json!("command")),
    ]
}

#[test]
fn meta_json_is_read_or_refused_never_trusted() {
    common::limit_memory();
    let dir = tempfile::tempdir().unwrap();
    let set = Demonstrations::collect(
        &mut usn_core::env::CartPole::new(),
        &mut usn_core::expert::CartPoleHeuristic,
        "heuristic",
        Budget::Steps(20),
        0,
    )
    .unwrap();
    set.save(dir.path()).unwrap();
    let p = dir.path().join("meta.json");
    let valid: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    const FIELDS: [&str; 9] = [
        "state_dim",
        "state_shape",
        "num_actions",
        "labels",
        "steps",
        "episodes",
        "side_columns",
        "episode_returns",
        "env_id",
    ];
    let count = AtomicUsize::new(0);
    let strategy = proptest::collection::vec((0..FIELDS.len(), json_value()), 1..4);
    runner(META_CASES)
        .run(&strategy, |edits| {
            count.fetch_add(1, Ordering::Relaxed);
            let mut meta = valid.clone();
            for (field, value) in &edits {
                meta[FIELDS[*field]] = value.clone();
            }
            std::fs::write(&p, serde_json::to_string(&meta).unwrap()).unwrap();
            if let Ok(m) = DemoMeta::read(&p) {
                prop_assert!(m.check().is_ok());
                prop_assert!(m.num_actions <= usn_core::demos::MAX_CLASSES);
                let product = m.shape().iter().try_fold(1usize, |n, &d| n.checked_mul(d));
                prop_assert_eq!(product, Some(m.state_dim));
            }
            // Loading the whole folder (checksum, arrays) never panics either.
            let _ = Demonstrations::load(dir.path());
            Ok(())
        })
        .unwrap();
    println!(
        "meta.json fuzz: {} cases, none panicked",
        count.load(Ordering::Relaxed)
    );
}

/// A journal line: a real record mutated, arbitrary bytes, or a long line.
fn journal_line(real: Vec<Vec<u8>>) -> impl Strategy<Value = Vec<u8>> {
    let n = real.len();
    prop_oneof![
        3 => (0..n, proptest::collection::vec((any::<usize>(), any::<u8>()), 0..4)).prop_map(
            move |(i, flips)| {
                let mut line = real[i].clone();
                for (at, b) in flips {
                    let len = line.len();
                    line[at % len] = if b == b'\n' { b' ' } else { b };
                }
                line
            }
        ),
        2 => proptest::collection::vec(any::<u8>().prop_filter("no newline", |b| *b != b'\n'), 0..200),
        1 => (1usize..200_000).prop_map(|n| vec![b'{'; n]),
        1 => Just(b"{\"key\":\"k\",\"status\":\"\x1b[2J\x07\"}".to_vec()),
    ]
}

#[test]
fn journals_are_read_line_by_line_never_trusted() {
    common::limit_memory();
    let dir = tempfile::tempdir().unwrap();
    let recipe = common::write_recipe(
        dir.path(),
        &common::small_recipe(dir.path(), "")
            .replace("rates = [0.0, 0.3]", "rates = [0.3]")
            .replace("rates = [0.1, 0.4]", "rates = [0.4]"),
    );
    let recipe = usn_experiment::recipe::Recipe::load(&recipe, &usn::registry()).unwrap();
    usn_experiment::runner::run(
        &recipe,
        &usn_experiment::runner::RunOptions {
            threads: Some(2),
            ..Default::default()
        },
    )
    .unwrap();
    let journal = dir.path().join("out/trials.jsonl");
    let real: Vec<Vec<u8>> = std::fs::read_to_string(&journal)
        .unwrap()
        .lines()
        .map(|l| l.as_bytes().to_vec())
        .collect();
    let p = dir.path().join("fuzzed.jsonl");
    let count = AtomicUsize::new(0);
    let strategy = (
        proptest::collection::vec(journal_line(real), 0..12),
        any::<bool>(),
    );
    runner(JOURNAL_CASES)
        .run(&strategy, |(lines, cut_last)| {
            count.fetch_add(1, Ordering::Relaxed);
            let mut bytes = lines.join(&b'\n');
            if !cut_last && !lines.is_empty() {
                bytes.push(b'\n');
            }
            std::fs::write(&p, &bytes).unwrap();
            if let Ok(records) = usn_experiment::runner::journal::read(&p) {
                for r in records {
                    let line = serde_json::to_string(&r).unwrap();
                    prop_assert!(serde_json::from_str::<usn_experiment::record::TrialRecord>(
                        &line
                    )
                    .is_ok());
                }
            }
            Ok(())
        })
        .unwrap();
    println!(
        "journal fuzz: {} cases, none panicked",
        count.load(Ordering::Relaxed)
    );
}
