//! Shared helpers for the end-to-end tests: small, fast recipes in temporary folders.
#![allow(dead_code)]

use std::path::Path;
use usn_experiment::record::TrialRecord;

/// An address-space limit for one CLI process under test (`ulimit -v`), in KiB (4 GiB).
pub const LIMIT_KIB: u64 = 4 << 20;

/// The address-space limit [`limit_memory`] puts a whole test process under, in KiB (8 GiB:
/// its tests run at once on threads of their own, each with its allocator arenas and stacks).
pub const PROCESS_LIMIT_KIB: u64 = 8 << 20;

/// Put this test process under [`PROCESS_LIMIT_KIB`] of address space (once; for the binaries
/// whose every test runs under it): a defect that allocates what a file claims then fails the
/// test (an abort) instead of growing until the OOM killer.
pub fn limit_memory() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let bytes = PROCESS_LIMIT_KIB * 1024;
        let lim = libc::rlimit {
            rlim_cur: bytes,
            rlim_max: bytes,
        };
        // SAFETY: setrlimit with a valid struct.
        assert_eq!(unsafe { libc::setrlimit(libc::RLIMIT_AS, &lim) }, 0);
    });
}

/// A fuzz test's proptest configuration: `cases` cases (`PROPTEST_CASES` raises them) from the
/// fixed seed `seed` (`PROPTEST_RNG_SEED` replaces it), no failure files, at most
/// `max_shrink_iters` shrinking steps: the suite stays deterministic.
pub fn fuzz_config(cases: u32, seed: u64, max_shrink_iters: u32) -> proptest::test_runner::Config {
    use proptest::test_runner::{Config, RngSeed};
    let cases = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|c| c.parse().ok())
        .unwrap_or(cases);
    let rng_seed = std::env::var("PROPTEST_RNG_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .map_or(RngSeed::Fixed(seed), RngSeed::Fixed);
    Config {
        cases,
        rng_seed,
        failure_persistence: None,
        max_shrink_iters,
        ..Config::default()
    }
}

/// `steps` demonstration steps of the CartPole heuristic in `env` (CartPole-v1 or -v0),
/// collected from seed 0.
pub fn heuristic_demos(
    env: &mut dyn usn_core::env::Env,
    steps: usize,
) -> usn_core::demos::Demonstrations {
    usn_core::demos::Demonstrations::collect(
        env,
        &mut usn_core::expert::CartPoleHeuristic,
        "heuristic",
        usn_core::demos::Budget::Steps(steps),
        0,
    )
    .unwrap()
}

/// A small recipe (16 trials of a few epochs each) writing into `dir`.
pub fn small_recipe(dir: &Path, extra_noise: &str) -> String {
    format!(
        r#"
[experiment]
name = "small"
seeds = [0, 1]
output = "{out}"
cache_dir = "{cache}"
seed = 3

[env]
id = "CartPole-v1"

[expert]
kind = "heuristic"

[demonstrations]
steps = 600

[[noise]]
kind = "symmetric"
rates = [0.0, 0.3]

[[noise]]
kind = "state-dependent"
rates = [0.1, 0.4]
{extra_noise}
[[methods]]
name = "BC"
learner = "bc"
loss = "ce"
params = {{ epochs = 2, hidden = [16, 16] }}

[[methods]]
name = "BC-USN"
learner = "bc"
loss = "usn"
estimator = "entropy"
params = {{ epochs = 2, hidden = [16, 16] }}

[evaluation]
episodes = 2
"#,
        out = dir.join("out").display(),
        cache = dir.join("cache").display()
    )
}

/// Write `text` as `dir/recipe.toml` and return its path.
pub fn write_recipe(dir: &Path, text: &str) -> std::path::PathBuf {
    let p = dir.join("recipe.toml");
    std::fs::write(&p, text).unwrap();
    p
}

/// A JSON fixture from `tests/fixtures/` (floats parse exactly: serde_json's float_roundtrip).
pub fn fixture(name: &str) -> serde_json::Value {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

/// A JSON array of numbers as `f64`s.
pub fn floats(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// Every record of `out/trials.jsonl`, in file order (the journal ends with a newline).
pub fn records(out: &Path) -> Vec<TrialRecord> {
    let text = std::fs::read_to_string(out.join("trials.jsonl")).unwrap();
    assert!(text.ends_with('\n'));
    text.lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// Records without their wall-clock time, sorted by key: what two runs of the same trials
/// must agree on.
pub fn comparable(mut rs: Vec<TrialRecord>) -> Vec<TrialRecord> {
    rs.iter_mut().for_each(|r| r.seconds = 0.0);
    rs.sort_by(|a, b| a.key.cmp(&b.key));
    rs
}

/// [`comparable`] of [`records`].
pub fn sorted_records(out: &Path) -> Vec<TrialRecord> {
    comparable(records(out))
}

/// The complete lines of a journal (`trials.jsonl`) so far: 0 before it exists.
pub fn journal_lines(journal: &Path) -> usize {
    std::fs::read_to_string(journal)
        .map(|t| t.matches('\n').count())
        .unwrap_or(0)
}

/// Start `usn run` on `recipe` with `extra` arguments (one thread, stderr to `stderr`) and
/// return once `lines` trials are recorded in `journal`.
pub fn run_until_recorded(
    recipe: &Path,
    extra: &[&str],
    journal: &Path,
    lines: usize,
    stderr: std::process::Stdio,
) -> std::process::Child {
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_usn"))
        .args(["run", "--no-progress", "--threads", "1"])
        .args(extra)
        .arg(recipe)
        .stdout(std::process::Stdio::null())
        .stderr(stderr)
        .spawn()
        .unwrap();
    let start = std::time::Instant::now();
    while journal_lines(journal) < lines {
        assert!(start.elapsed().as_secs() < 120, "no trial finished");
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    child
}

/// Run `serial` in two goes on one thread (`first` trials, then the rest, which must resume
/// rather than redo them) and `parallel` (the same recipe in another folder) at once on two
/// threads; assert that every one of the `total` trials ran without failure and that both
/// give the same records. Returns them, sorted by key.
pub fn assert_resumes_and_matches_parallel(
    serial: &usn_experiment::recipe::Recipe,
    parallel: &usn_experiment::recipe::Recipe,
    first: usize,
    total: usize,
) -> Vec<TrialRecord> {
    use usn_experiment::runner::{run, RunOptions};
    let once = run(
        serial,
        &RunOptions {
            threads: Some(1),
            max_trials: Some(first),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(
        (once.executed, once.remaining, once.failed),
        (first, total - first, 0)
    );
    let rest = run(serial, &RunOptions::default()).unwrap();
    assert_eq!((rest.executed, rest.skipped), (total - first, first));
    let full = run(
        parallel,
        &RunOptions {
            threads: Some(2),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!((full.executed, full.failed), (total, 0));
    let records = sorted_records(&serial.output);
    assert_eq!(records, sorted_records(&parallel.output));
    records
}

/// What [`recipe_resumes_and_matches_parallel`] ran: the records, and the serial run's
/// recipe, whose output folder lives as long as this value.
pub struct CheckedRun {
    /// Every trial's record, sorted by key.
    pub records: Vec<TrialRecord>,
    /// The recipe run serially in two goes (its `output` holds the report).
    pub serial: usn_experiment::recipe::Recipe,
    _dirs: [tempfile::TempDir; 2],
}

/// [`assert_resumes_and_matches_parallel`] on the recipe `text(dir)` for two fresh temporary
/// folders, one for the serial run in two goes and one for the parallel run.
pub fn recipe_resumes_and_matches_parallel(
    text: impl Fn(&Path) -> String,
    first: usize,
    total: usize,
) -> CheckedRun {
    let registry = usn::registry();
    let dirs = [tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap()];
    let load = |dir: &Path| {
        usn_experiment::recipe::Recipe::load(&write_recipe(dir, &text(dir)), &registry).unwrap()
    };
    let (serial, parallel) = (load(dirs[0].path()), load(dirs[1].path()));
    let records = assert_resumes_and_matches_parallel(&serial, &parallel, first, total);
    CheckedRun {
        records,
        serial,
        _dirs: dirs,
    }
}
