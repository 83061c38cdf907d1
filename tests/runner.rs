//! The runner end to end: determinism (parallel == serial), resume after an interruption or
//! a crash, failed trials recorded without losing the others.

mod common;

use common::{comparable, journal_lines, records, run_until_recorded, small_recipe, write_recipe};
use std::path::Path;
use std::sync::Arc;
use usn_core::noise::{NoiseInput, NoiseModel, Symmetric};
use usn_core::registry::Registry;
use usn_experiment::recipe::Recipe;
use usn_experiment::record::{Status, TrialRecord};
use usn_experiment::runner::{run, RunOptions};

fn load(dir: &Path, extra: &str, registry: &Registry) -> Recipe {
    Recipe::load(&write_recipe(dir, &small_recipe(dir, extra)), registry).unwrap()
}

#[test]
fn parallel_and_serial_runs_give_identical_numbers() {
    let registry = usn::registry();
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let serial = load(a.path(), "", &registry);
    let parallel = load(b.path(), "", &registry);
    let ra = run(
        &serial,
        &RunOptions {
            threads: Some(1),
            ..Default::default()
        },
    )
    .unwrap();
    let rb = run(
        &parallel,
        &RunOptions {
            threads: Some(3),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!((ra.executed, rb.executed, ra.failed), (16, 16, 0));
    let (x, y) = (
        comparable(records(&serial.output)),
        comparable(records(&parallel.output)),
    );
    assert_eq!(x, y);
    // Not trivially equal: the trials differ from each other.
    assert!(x
        .iter()
        .any(|r| r.return_mean != x[0].return_mean || r.epochs != x[0].epochs));
    assert_eq!(
        std::fs::read_to_string(serial.output.join("summary.csv")).unwrap(),
        std::fs::read_to_string(parallel.output.join("summary.csv")).unwrap()
    );
    // The report is rebuilt from trials.jsonl alone, identically.
    let summary = std::fs::read_to_string(serial.output.join("summary.md")).unwrap();
    std::fs::remove_file(serial.output.join("summary.md")).unwrap();
    std::fs::remove_dir_all(serial.output.join("figures")).unwrap();
    assert_eq!(
        usn_experiment::runner::report(&serial.output, Some(&serial)).unwrap(),
        summary
    );
    assert_eq!(
        std::fs::read_to_string(serial.output.join("summary.md")).unwrap(),
        summary
    );
    for f in [
        "box_symmetric.svg",
        "bars_symmetric.svg",
        "box_state-dependent.svg",
        "bars_state-dependent.svg",
    ] {
        let svg = std::fs::read_to_string(serial.output.join("figures").join(f)).unwrap();
        assert!(
            svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"),
            "{f}"
        );
        for text in ["small", "noise rate ε", "BC-USN", "ε = 0.3"] {
            assert!(
                svg.contains(text) || f.contains("state") && text == "ε = 0.3",
                "{f} lacks `{text}`"
            );
        }
    }
    // A re-run finds everything recorded and the demonstrations cached.
    let again = run(&serial, &RunOptions::default()).unwrap();
    assert_eq!((again.executed, again.skipped), (0, 16));
    assert!(again.demos_cached);
}

#[test]
fn an_interrupted_run_resumes_with_exactly_the_missing_trials() {
    let registry = usn::registry();
    let dir = tempfile::tempdir().unwrap();
    let recipe = load(dir.path(), "", &registry);
    let first = run(
        &recipe,
        &RunOptions {
            max_trials: Some(5),
            threads: Some(2),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!((first.executed, first.remaining), (5, 11));
    let before = std::fs::read_to_string(recipe.output.join("trials.jsonl")).unwrap();
    assert_eq!(before.lines().count(), 5);
    // A crash in the middle of a write leaves half a line: it is dropped on resume.
    let mut text = before.clone();
    text.push_str("{\"key\":\"deadbeef\",\"noise\":\"sym");
    std::fs::write(recipe.output.join("trials.jsonl"), &text).unwrap();

    let second = run(&recipe, &RunOptions::default()).unwrap();
    assert_eq!(
        (second.executed, second.skipped, second.remaining),
        (11, 5, 0)
    );
    let after = std::fs::read_to_string(recipe.output.join("trials.jsonl")).unwrap();
    assert!(after.starts_with(&before), "recorded trials were rewritten");
    let rs = records(&recipe.output);
    assert_eq!(rs.len(), 16);
    let keys: std::collections::BTreeSet<_> = rs.iter().map(|r| r.key.clone()).collect();
    assert_eq!(keys.len(), 16, "a trial ran twice");

    // The resumed results equal an uninterrupted run's.
    let fresh_dir = tempfile::tempdir().unwrap();
    let fresh = load(fresh_dir.path(), "", &registry);
    run(&fresh, &RunOptions::default()).unwrap();
    assert_eq!(comparable(rs), comparable(records(&fresh.output)));
}

#[test]
fn a_killed_process_keeps_its_finished_trials_and_the_rerun_does_the_rest() {
    let dir = tempfile::tempdir().unwrap();
    let path = write_recipe(
        dir.path(),
        &small_recipe(dir.path(), "").replace("epochs = 2", "epochs = 150"),
    );
    let journal = dir.path().join("out/trials.jsonl");
    let mut child = run_until_recorded(&path, &[], &journal, 3, std::process::Stdio::null());
    child.kill().unwrap();
    child.wait().unwrap();
    // Complete lines only: the kill may land in the middle of writing one (the resume drops it).
    let recorded = journal_lines(&journal);
    assert!(
        (3..16).contains(&recorded),
        "{recorded} trials recorded before the kill"
    );
    let recipe = Recipe::load(&path, &usn::registry()).unwrap();
    let report = run(&recipe, &RunOptions::default()).unwrap();
    assert_eq!((report.executed, report.skipped), (16 - recorded, recorded));
    assert_eq!(records(&recipe.output).len(), 16);
}

/// Symmetric noise that refuses ε = 0.3 (stands in for a faulty plugin).
struct Faulty;
impl NoiseModel for Faulty {
    fn name(&self) -> &str {
        "faulty"
    }
    fn corrupt(&self, input: &NoiseInput<'_>) -> anyhow::Result<Vec<u32>> {
        anyhow::ensure!(input.epsilon != 0.3, "faulty plugin: cannot do ε = 0.3");
        Symmetric.corrupt(input)
    }
}

#[test]
fn failing_trials_are_recorded_and_the_others_still_run() {
    let mut registry = usn::registry();
    registry.register_noise("faulty", "fails at ε = 0.3", |_| Ok(Arc::new(Faulty)));
    let dir = tempfile::tempdir().unwrap();
    let recipe = load(
        dir.path(),
        "\n[[noise]]\nkind = \"faulty\"\nrates = [0.2, 0.3]\n",
        &registry,
    );
    let report = run(&recipe, &RunOptions::default()).unwrap();
    assert_eq!((report.executed, report.failed), (24, 4));
    let rs = records(&recipe.output);
    let failed: Vec<_> = rs.iter().filter(|r| r.status == Status::Failed).collect();
    assert_eq!(failed.len(), 4);
    assert!(failed
        .iter()
        .all(|r| r.epsilon == 0.3 && r.error.as_deref().unwrap().contains("cannot do ε = 0.3")));
    assert!(
        report.summary.contains("—"),
        "a cell with no finished trial shows a dash"
    );
    // Failed trials are retried on the next run; the finished ones are not.
    let again = run(&recipe, &RunOptions::default()).unwrap();
    assert_eq!((again.executed, again.skipped, again.failed), (4, 20, 4));
}

/// `threads` bounds how many trials run at once: with one thread the trials' own durations
/// add up to no more than the run's wall time (they ran one after another); with two, to no
/// more than twice it. (Trials started from the workers of a rayon pool once all ran at
/// once, because a rayon worker waiting on another pool takes more work from its own.)
#[test]
fn the_thread_count_bounds_the_trials_running_at_once() {
    let registry = usn::registry();
    for threads in [1usize, 2] {
        let dir = tempfile::tempdir().unwrap();
        // Trials long enough (≈ 20 ms) that start-up costs do not matter.
        let text = small_recipe(dir.path(), "").replace("epochs = 2", "epochs = 25");
        let recipe = Recipe::load(&write_recipe(dir.path(), &text), &registry).unwrap();
        // Demonstrations first, so the timed run is trials only.
        usn_experiment::runner::demonstrations(&recipe).unwrap();
        let start = std::time::Instant::now();
        let report = run(
            &recipe,
            &RunOptions {
                threads: Some(threads),
                ..Default::default()
            },
        )
        .unwrap();
        let wall = start.elapsed().as_secs_f64();
        assert_eq!(report.executed, 16);
        let busy: f64 = records(&recipe.output).iter().map(|r| r.seconds).sum();
        assert!(
            busy <= threads as f64 * wall,
            "{threads} thread(s): trials took {busy:.2} s in all within {wall:.2} s"
        );
    }
}

/// Two runs on one output folder: the second fails at once naming the holder, and writes
/// nothing (issue 10: both used to run every trial, 40 duplicate lines).
#[test]
fn a_second_run_on_a_locked_folder_fails_at_once() {
    let registry = usn::registry();
    let dir = tempfile::tempdir().unwrap();
    let recipe = load(dir.path(), "", &registry);
    std::fs::create_dir_all(&recipe.output).unwrap();
    let held = usn_experiment::files::DirLock::acquire(&recipe.output).unwrap();
    let err = format!("{:#}", run(&recipe, &RunOptions::default()).unwrap_err());
    assert!(err.contains("in use by another `usn run`"), "{err}");
    assert!(
        err.contains(&format!("pid {}", std::process::id())),
        "{err}"
    );
    assert!(!recipe.output.join("trials.jsonl").exists());
    drop(held);
    assert_eq!(run(&recipe, &RunOptions::default()).unwrap().executed, 16);
}

/// A journal with repeated lines (two runs that raced before the lock existed), a pasted line
/// from another experiment and records of an older configuration: resume and the report use
/// exactly the recipe's trials, each once.
#[test]
fn the_report_holds_exactly_the_recipes_trials_each_once() {
    let registry = usn::registry();
    let dir = tempfile::tempdir().unwrap();
    let recipe = load(dir.path(), "", &registry);
    run(&recipe, &RunOptions::default()).unwrap();
    let journal = recipe.output.join("trials.jsonl");
    let summary = std::fs::read_to_string(recipe.output.join("summary.md")).unwrap();
    let text = std::fs::read_to_string(&journal).unwrap();
    // Every line twice (with another wall-clock time), and a foreign record.
    let mut doubled = String::new();
    for line in text.lines() {
        doubled.push_str(line);
        doubled.push('\n');
        let mut r: TrialRecord = serde_json::from_str(line).unwrap();
        r.seconds += 1.0;
        doubled.push_str(&serde_json::to_string(&r).unwrap());
        doubled.push('\n');
    }
    let mut foreign: TrialRecord = serde_json::from_str(text.lines().next().unwrap()).unwrap();
    foreign.key = "0123456789abcdef01234567".into();
    foreign.score = Some(1e6);
    foreign.return_mean = 1e6;
    doubled.push_str(&serde_json::to_string(&foreign).unwrap());
    doubled.push('\n');
    std::fs::write(&journal, doubled).unwrap();
    assert_eq!(
        usn_experiment::runner::report(&recipe.output, Some(&recipe)).unwrap(),
        summary,
        "duplicates or the foreign record changed the report"
    );
    let again = run(&recipe, &RunOptions::default()).unwrap();
    assert_eq!((again.executed, again.skipped), (0, 16));
    assert_eq!(again.summary, summary);
    // The recipe with another `epochs`: its trials are new; the old ones stay out of its report.
    let edited = load(dir.path(), "", &registry);
    let edited_text = std::fs::read_to_string(&edited.file)
        .unwrap()
        .replace("epochs = 2", "epochs = 1");
    std::fs::write(&edited.file, edited_text).unwrap();
    let edited = Recipe::load(&edited.file, &registry).unwrap();
    let third = run(&edited, &RunOptions::default()).unwrap();
    assert_eq!((third.executed, third.skipped), (16, 0));
    let md = usn_experiment::runner::report(&edited.output, Some(&edited)).unwrap();
    assert!(md.contains("(n=2)") && !md.contains("(n=4)"), "{md}");
}

/// SIGTERM (or Ctrl-C) during a run: it says what was kept and how to resume, exits 130, and
/// the rerun does the rest (issue 10: it used to end without a word).
#[test]
fn a_terminated_run_says_what_was_kept_and_how_to_resume() {
    let dir = tempfile::tempdir().unwrap();
    let path = write_recipe(
        dir.path(),
        &small_recipe(dir.path(), "").replace("epochs = 2", "epochs = 150"),
    );
    let journal = dir.path().join("out/trials.jsonl");
    let child = run_until_recorded(&path, &[], &journal, 2, std::process::Stdio::piped());
    let killed = std::process::Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let output = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(130), "{stderr}");
    assert!(
        stderr.contains("interrupted: every finished trial is kept in")
            && stderr.contains("again to resume"),
        "{stderr}"
    );
    let recipe = Recipe::load(&path, &usn::registry()).unwrap();
    let report = run(&recipe, &RunOptions::default()).unwrap();
    assert_eq!(report.executed + report.skipped, 16);
    assert!(report.skipped >= 2);
}

/// A full disk: the run stops at the first trial it cannot record, with an error naming the
/// file, and keeps every complete line (issue 10). Needs a small tmpfs, so root; skipped
/// (with a note) where it cannot be mounted.
#[test]
fn a_full_disk_stops_the_run_naming_the_file_and_keeps_finished_trials() {
    struct Mount(std::path::PathBuf);
    impl Drop for Mount {
        fn drop(&mut self) {
            let _ = std::process::Command::new("umount").arg(&self.0).status();
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let full = dir.path().join("full");
    std::fs::create_dir_all(&full).unwrap();
    let mounted = std::process::Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=16k", "tmpfs"])
        .arg(&full)
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !mounted {
        eprintln!("skipped: cannot mount a tmpfs here (needs root)");
        return;
    }
    let _guard = Mount(full.clone());
    let text = small_recipe(dir.path(), "").replace(
        &format!("output = \"{}\"", dir.path().join("out").display()),
        &format!("output = \"{}\"", full.join("out").display()),
    );
    let recipe = Recipe::load(&write_recipe(dir.path(), &text), &usn::registry()).unwrap();
    let err = format!("{:#}", run(&recipe, &RunOptions::default()).unwrap_err());
    assert!(
        err.contains("No space left on device") && err.contains("trials.jsonl"),
        "{err}"
    );
    let journal = std::fs::read(full.join("out/trials.jsonl")).unwrap_or_default();
    let complete = journal.iter().filter(|&&b| b == b'\n').count();
    assert!(complete < 16, "{complete} trials recorded on a 16 KiB disk");
}

/// With standard error not a terminal (a cluster job's log), a run prints plain progress
/// lines (done/total, failed, rate, time left) instead of a bar that draws nothing; a clean
/// exit leaves no lock file.
#[test]
fn a_run_logged_to_a_file_shows_progress_and_leaves_no_lock() {
    let dir = tempfile::tempdir().unwrap();
    let path = common::write_recipe(dir.path(), &common::small_recipe(dir.path(), ""));
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_usn"))
        .args(["run", "--threads", "2", path.to_str().unwrap()])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let lines: Vec<&str> = stderr
        .lines()
        .filter(|l| l.starts_with("progress: "))
        .collect();
    assert!(lines.len() >= 2, "{stderr}");
    assert!(
        lines
            .iter()
            .any(|l| l.starts_with("progress: 8/16 trials (0 failed), ")),
        "{stderr}"
    );
    assert!(
        lines
            .last()
            .unwrap()
            .starts_with("progress: 16/16 trials (0 failed), ")
            && lines.last().unwrap().ends_with(", done"),
        "{stderr}"
    );
    assert!(
        !dir.path().join("out/.usn-lock").exists(),
        "the lock file was left"
    );
}
