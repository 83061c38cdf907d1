//! Fuzzing the recipe parser and validator: the shipped recipes (`examples/recipes/*.toml`)
//! mutated line by line (lines deleted, duplicated, swapped, cut; values replaced by other
//! types, huge and odd numbers, odd UTF-8; random keys and table headers inserted) and
//! arbitrary byte strings, given to `Recipe::parse` (text) and `Recipe::load` (a file). The
//! properties: validation never panics, and every error names the file on each of its lines
//! (one line per problem: no message breaks a line) and stays short.
//!
//! The case counts are fixed ([`MUTATED_CASES`], [`BYTES_CASES`]; `PROPTEST_CASES` raises
//! them for a longer run) and the seed too unless `PROPTEST_RNG_SEED` is set, so that the
//! suite is deterministic. The properties are checked with a registry of this build's
//! built-ins, BC and the WebAssembly noise plugins, with `gym:` ids refused at once (as in a
//! build without the bridge), so that no case starts Python.

mod common;

use proptest::prelude::*;
use proptest::test_runner::Config;
use std::path::Path;
use usn_core::registry::Registry;
use usn_experiment::recipe::{Recipe, MAX_KEY_CHARS};

/// Mutated shipped recipes per run.
const MUTATED_CASES: u32 = 1500;
/// Arbitrary byte strings per run.
const BYTES_CASES: u32 = 1000;

fn config(cases: u32) -> Config {
    common::fuzz_config(cases, 10, 2_000)
}

fn registry() -> Registry {
    let mut r = Registry::builtin();
    r.register_learner(usn_bc::BcPlugin);
    r.register_learner(usn_bcq::BcqPlugin);
    r.register_learner(usn_bcq::UwacPlugin);
    r.register_learner(usn_gail::GailPlugin);
    r.register_learner(usn_gail::RilCoPlugin);
    r.register_learner(usn_gail::SailSoftPlugin);
    r.register_learner(usn_cil::CilPlugin);
    r.register_dataset(usn_driving::DrivingDataset);
    usn_wasm_noise::register(&mut r);
    r.register_env_prefix("gym:", "refused in the fuzz test", |id, _| {
        anyhow::bail!("`{id}` needs the gymnasium bridge")
    });
    r
}

/// The shipped recipes, sorted by name.
fn shipped() -> Vec<String> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/recipes");
    let mut paths: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    paths.sort();
    assert!(paths.len() >= 5, "the shipped recipes are missing");
    paths
        .iter()
        .map(|p| std::fs::read_to_string(p).unwrap())
        .collect()
}

/// A key: the recipe's own (so that mutations reach validation), random ones, odd ones.
fn key() -> impl Strategy<Value = String> {
    let known = [
        "name",
        "seeds",
        "output",
        "seed",
        "threads",
        "cache_dir",
        "id",
        "params",
        "kind",
        "steps",
        "episodes",
        "rates",
        "path",
        "sandbox",
        "learner",
        "loss",
        "q",
        "positive",
        "estimator",
        "estimator_params",
        "lambda_neg",
        "alpha",
        "policy",
        "metric",
        "method",
        "estimators",
        "batch_size",
        "epochs",
        "hidden",
        "dropout",
        "lr",
        "torso",
        "buffer",
        "train_steps",
        "memory_mib",
        "passes",
        "shared_weights",
        "selection",
        "negative",
        "forget_epochs",
        "beta",
        "clip",
        "mode",
        "smoothing",
        "transition",
        "anchor_epochs",
        "scope",
        "window",
        "bins",
    ];
    prop_oneof![
        4 => proptest::sample::select(known.to_vec()).prop_map(str::to_string),
        1 => proptest::collection::vec(proptest::char::range('a', 'z'), 1..12)
            .prop_map(|c| c.into_iter().collect()),
        1 => odd_text().prop_map(|s| quoted(&s)),
        1 => Just("a.b.c".to_string()),
        1 => Just("params.epochs".to_string()),
        1 => Just("\"\"".to_string()),
    ]
}

/// `s` as a TOML string (escaped as TOML escapes, so that it parses).
fn quoted(s: &str) -> String {
    toml::Value::String(s.to_string()).to_string()
}

/// Text with odd characters: NUL, controls, combining marks, right-to-left overrides,
/// surrogates' neighbours, emoji, a long run.
fn odd_text() -> impl Strategy<Value = String> {
    prop_oneof![
        proptest::collection::vec(
            prop_oneof![
                Just('\0'),
                Just('\n'),
                Just('\u{1b}'),
                Just('\u{202e}'),
                Just('\u{301}'),
                Just('\u{feff}'),
                Just('\u{d7ff}'),
                Just('\u{e000}'),
                Just('\u{10ffff}'),
                Just('😀'),
                Just('"'),
                Just('`'),
                Just('\\'),
                any::<char>(),
            ],
            0..24,
        )
        .prop_map(|c| c.into_iter().collect()),
        (1usize..5000).prop_map(|n| "é".repeat(n)),
    ]
}

/// A TOML value of any type, huge and odd numbers included.
fn value() -> impl Strategy<Value = String> {
    let fixed = [
        "0",
        "-1",
        "1",
        "2",
        "1000000000",
        "100000",
        "1e308",
        "-1e308",
        "1e-308",
        "9223372036854775807",
        "-9223372036854775808",
        "18446744073709551615",
        "nan",
        "inf",
        "-inf",
        "-0.0",
        "0.5",
        "1.0",
        "true",
        "false",
        "\"\"",
        "\"bc\"",
        "\"symmetric\"",
        "\"dqn\"",
        "\"usn\"",
        "\"CartPole-v1\"",
        "\"/dev/zero\"",
        "\"/proc/x\"",
        "\".\"",
        "[]",
        "{}",
        "[0, 1, 1]",
        "[0.1, 0.1]",
        "[1, \"a\"]",
        "[[1], [\"a\"]]",
        "{ epochs = 1000000000 }",
        "{ hidden = [100000, 100000] }",
        "{ a = { b = { c = 1 } } }",
        "1979-05-27T07:32:00Z",
        "07:32:00",
        "0x7fffffffffffffff",
        "'''multi\nline'''",
    ];
    prop_oneof![
        4 => proptest::sample::select(fixed.to_vec()).prop_map(str::to_string),
        1 => any::<i64>().prop_map(|i| i.to_string()),
        1 => any::<f64>().prop_map(|f| format!("{f:?}")),
        1 => odd_text().prop_map(|s| quoted(&s)),
        1 => odd_text().prop_map(|s| format!("{s:?}")),
        1 => (1usize..3000).prop_map(|n| format!("[{}]", vec!["0"; n].join(", "))),
    ]
}

/// One edit of a recipe's lines.
#[derive(Debug, Clone)]
enum Edit {
    Delete(usize),
    Duplicate(usize),
    Swap(usize, usize),
    /// Replace what follows the `=` of a `key = value` line.
    SetValue(usize, String),
    /// Insert `key = value` before the line.
    Insert(usize, String, String),
    /// Insert a table header before the line.
    Header(usize, String),
    /// Insert raw text before the line.
    Raw(usize, String),
    /// Cut the text at this fraction of its length.
    Cut(f64),
}

fn edit() -> impl Strategy<Value = Edit> {
    let at = any::<usize>();
    let header = proptest::sample::select(vec![
        "[experiment]",
        "[env]",
        "[env.params]",
        "[expert]",
        "[expert.params]",
        "[demonstrations]",
        "[[noise]]",
        "[noise]",
        "[[methods]]",
        "[methods.params]",
        "[evaluation]",
        "[study]",
        "[x]",
        "[[x]]",
    ]);
    prop_oneof![
        3 => at.prop_map(Edit::Delete),
        2 => at.prop_map(Edit::Duplicate),
        1 => (at, any::<usize>()).prop_map(|(a, b)| Edit::Swap(a, b)),
        6 => (at, value()).prop_map(|(a, v)| Edit::SetValue(a, v)),
        3 => (at, key(), value()).prop_map(|(a, k, v)| Edit::Insert(a, k, v)),
        1 => (at, header).prop_map(|(a, h)| Edit::Header(a, h.to_string())),
        1 => (at, odd_text()).prop_map(|(a, t)| Edit::Raw(a, t)),
        1 => (at, odd_text()).prop_map(|(a, t)| Edit::Raw(a, format!("# {t}"))),
        1 => (0.0f64..1.0).prop_map(Edit::Cut),
    ]
}

fn apply(text: &str, edits: &[Edit]) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    for e in edits {
        let n = lines.len().max(1);
        match e {
            Edit::Delete(i) if !lines.is_empty() => {
                lines.remove(i % n);
            }
            Edit::Duplicate(i) if !lines.is_empty() => {
                let l = lines[i % n].clone();
                lines.insert(i % n, l);
            }
            Edit::Swap(a, b) if !lines.is_empty() => lines.swap(a % n, b % n),
            Edit::SetValue(i, v) => {
                // The value of a `key = value` line (most lines of a recipe are not).
                let with: Vec<usize> = (0..lines.len())
                    .filter(|&j| lines[j].contains('='))
                    .collect();
                if let Some(&j) = with.get(i % with.len().max(1)) {
                    let (k, _) = lines[j].split_once('=').unwrap();
                    lines[j] = format!("{k}= {v}");
                }
            }
            Edit::Insert(i, k, v) => lines.insert(i % (lines.len() + 1), format!("{k} = {v}")),
            Edit::Header(i, h) => lines.insert(i % (lines.len() + 1), h.clone()),
            Edit::Raw(i, t) => lines.insert(i % (lines.len() + 1), t.clone()),
            Edit::Cut(f) => {
                let joined = lines.join("\n");
                let mut at = (joined.len() as f64 * f) as usize;
                while !joined.is_char_boundary(at) {
                    at -= 1;
                }
                lines = joined[..at].lines().map(str::to_string).collect();
            }
            _ => {}
        }
    }
    lines.join("\n")
}

/// The properties of one validation's outcome.
fn check(file: &Path, outcome: anyhow::Result<Recipe>) -> Result<(), TestCaseError> {
    let e = match outcome {
        Ok(recipe) => {
            prop_assert!(recipe.trial_count() <= usn_experiment::recipe::limits::MAX_TRIALS);
            return Ok(());
        }
        Err(e) => e,
    };
    let shown = file.display().to_string();
    let text = format!("{e:#}");
    for line in text.lines() {
        prop_assert!(
            line.trim_start().starts_with(&shown),
            "a line does not name the file: {line:?}\nin\n{text}"
        );
    }
    if let Some(re) = e.downcast_ref::<usn_experiment::recipe::RecipeError>() {
        prop_assert!(!re.issues.is_empty());
        prop_assert_eq!(&re.file, file);
        for i in &re.issues {
            prop_assert!(!i.message.chars().any(char::is_control), "{:?}", i.message);
            prop_assert!(!i.key.chars().any(char::is_control), "{:?}", i.key);
            // Clipped: 1000 characters, of which a few may be escapes.
            prop_assert!(
                i.message.chars().count() <= 4_000,
                "{} chars",
                i.message.len()
            );
            prop_assert!(i.key.chars().count() <= MAX_KEY_CHARS + 1, "{:?}", i.key);
        }
    }
    Ok(())
}

#[test]
fn mutated_shipped_recipes_never_panic_and_errors_name_the_file() {
    let recipes = shipped();
    let registry = registry();
    let file = Path::new("examples/recipes/mutated.toml");
    // The shipped recipes themselves: the native ones validate; those on gymnasium ids fail
    // only for the missing bridge, and the wasm one only for its plugin (built separately).
    for text in &recipes {
        check(
            file,
            Recipe::parse(file, text, &registry).map_err(Into::into),
        )
        .unwrap();
    }
    let n = recipes.len();
    proptest!(config(MUTATED_CASES), |(
        which in 0..n,
        edits in proptest::collection::vec(edit(), 1..6),
    )| {
        let text = apply(&recipes[which], &edits);
        check(file, Recipe::parse(file, &text, &registry).map_err(Into::into))?;
    });
}

#[test]
fn arbitrary_bytes_never_panic_and_errors_name_the_file() {
    let registry = registry();
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("bytes.toml");
    let recipes = shipped();
    let n = recipes.len();
    let originals = recipes.clone();
    proptest!(config(BYTES_CASES), |(
        bytes in prop_oneof![
            3 => proptest::collection::vec(any::<u8>(), 0..512),
            // A shipped recipe with bytes overwritten (invalid UTF-8 in a valid recipe).
            2 => (0..n, proptest::collection::vec((any::<usize>(), any::<u8>()), 1..8))
                .prop_map(move |(w, flips)| {
                    let mut b = originals[w].clone().into_bytes();
                    for (at, byte) in flips {
                        let i = at % b.len();
                        b[i] = byte;
                    }
                    b
                }),
        ],
    )| {
        std::fs::write(&file, &bytes).unwrap();
        check(&file, Recipe::load(&file, &registry))?;
        let text = String::from_utf8_lossy(&bytes);
        check(&file, Recipe::parse(&file, &text, &registry).map_err(Into::into))?;
    });
}
