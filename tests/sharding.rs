//! Sharded sweeps end to end: the shards partition a recipe's trials, a killed shard resumes,
//! `usn prepare` fills the cache the shards then only read, and `usn merge` gives the report
//! of a single-machine run byte for byte (refusing conflicting records, listing missing ones).

mod common;

use common::{
    journal_lines, run_until_recorded, small_recipe, sorted_records as records, write_recipe,
};
use proptest::prelude::*;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use usn_experiment::recipe::Recipe;
use usn_experiment::record::TrialRecord;
use usn_experiment::runner::shard::Shard;
use usn_experiment::runner::{merge, run, trial, RunOptions};

fn usn() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_usn"));
    for v in usn_experiment::runner::shard::ENV_VARS {
        c.env_remove(v);
    }
    c
}

/// A recipe with `seeds` seeds, `rates` rates per noise entry and `methods` methods.
fn recipe_text(seeds: usize, rates: usize, methods: usize) -> String {
    let seeds: Vec<String> = (0..seeds).map(|s| s.to_string()).collect();
    let rates: Vec<String> = (0..rates)
        .map(|r| format!("{:.2}", 0.05 * r as f64))
        .collect();
    let mut t = format!(
        "[experiment]\nname = \"p\"\nseeds = [{}]\noutput = \"target/usn-sharding-unused\"\n\
         [env]\nid = \"CartPole-v1\"\n[expert]\nkind = \"heuristic\"\n\
         [demonstrations]\nsteps = 100\n\
         [[noise]]\nkind = \"symmetric\"\nrates = [{r}]\n\
         [[noise]]\nkind = \"pair-flip\"\nrates = [{r}]\n",
        seeds.join(", "),
        r = rates.join(", ")
    );
    for m in 0..methods {
        t.push_str(&format!(
            "[[methods]]\nname = \"M{m}\"\nlearner = \"bc\"\nloss = \"{}\"\n",
            ["ce", "usn", "gce"][m % 3]
        ));
    }
    t
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(40))]
    /// For N = 1…7 the shards hold every trial of the recipe exactly once, their sizes differ
    /// by at most one, and a second reading of the recipe assigns the same trials.
    #[test]
    fn shards_partition_the_recipes_trials(
        seeds in 1usize..6, rates in 1usize..5, methods in 1usize..4,
    ) {
        let text = recipe_text(seeds, rates, methods);
        let registry = usn::registry();
        let recipe = Recipe::parse(Path::new("p.toml"), &text, &registry).unwrap();
        let again = Recipe::parse(Path::new("p.toml"), &text, &registry).unwrap();
        let trials = trial::expand(&recipe);
        let all: BTreeSet<&str> = trials.iter().map(|t| t.key.as_str()).collect();
        prop_assert_eq!(all.len(), seeds * rates * 2 * methods);
        for n in 1..=7 {
            let mut seen = BTreeSet::new();
            let mut sizes = Vec::new();
            for k in 1..=n {
                let s = Shard::new(k, n).unwrap();
                let mine = s.select(&trials);
                sizes.push(mine.len());
                for t in &mine {
                    prop_assert!(seen.insert(t.key.as_str()), "trial in two shards (N = {})", n);
                }
                let other = trial::expand(&again);
                let keys: Vec<&str> = s.select(&other).iter().map(|t| t.key.as_str()).collect();
                prop_assert_eq!(keys, mine.iter().map(|t| t.key.as_str()).collect::<Vec<_>>());
            }
            prop_assert_eq!(&seen, &all, "N = {}", n);
            let (lo, hi) = (sizes.iter().min().unwrap(), sizes.iter().max().unwrap());
            prop_assert!(hi - lo <= 1, "N = {}: sizes {:?}", n, sizes);
        }
    }
}

fn load(path: &Path) -> Recipe {
    Recipe::load(path, &usn::registry()).unwrap()
}

fn run_to(recipe: &Recipe, out: &Path, shard: Option<Shard>) -> usn_experiment::runner::RunReport {
    let mut r = recipe.clone();
    r.output = out.to_path_buf();
    run(
        &r,
        &RunOptions {
            threads: Some(2),
            shard,
            ..Default::default()
        },
    )
    .unwrap()
}

/// Every file of a report: summary.md, the CSVs and the figures.
fn report_files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut names = vec![
        "summary.md".to_string(),
        "summary.csv".into(),
        "significance.csv".into(),
    ];
    let mut figures: Vec<String> = std::fs::read_dir(dir.join("figures"))
        .unwrap()
        .map(|e| format!("figures/{}", e.unwrap().file_name().to_string_lossy()))
        .collect();
    figures.sort();
    names.extend(figures);
    names
        .into_iter()
        .map(|n| {
            let bytes = std::fs::read(dir.join(&n)).unwrap();
            (n, bytes)
        })
        .collect()
}

#[test]
fn merged_shards_report_exactly_what_a_single_run_does() {
    let dir = tempfile::tempdir().unwrap();
    let recipe = load(&write_recipe(dir.path(), &small_recipe(dir.path(), "")));
    let single = dir.path().join("single");
    run_to(&recipe, &single, None);
    let shards: Vec<PathBuf> = (1..=3)
        .map(|k| {
            let out = dir.path().join(format!("shard{k}"));
            let report = run_to(&recipe, &out, Some(Shard::new(k, 3).unwrap()));
            assert_eq!(report.trials, [6, 5, 5][k - 1], "shard {k}");
            assert!(
                report.demos_cached,
                "the single run cached the demonstrations"
            );
            let s: Shard =
                serde_json::from_str(&std::fs::read_to_string(out.join("shard.json")).unwrap())
                    .unwrap();
            assert_eq!(s, Shard::new(k, 3).unwrap());
            out
        })
        .collect();
    let merged = dir.path().join("merged");
    let m = merge::merge(&merged, &shards, &recipe).unwrap();
    assert_eq!(
        (m.trials, m.merged, m.duplicates, m.foreign),
        (16, 16, 0, 0)
    );
    assert!(m.missing.is_empty());
    assert_eq!(report_files(&merged), report_files(&single));
    // Every report draws the learning curves of each noise entry.
    let summary = std::fs::read_to_string(single.join("summary.md")).unwrap();
    for noise in ["symmetric", "state-dependent"] {
        let figure = format!("figures/curves_{noise}.svg");
        assert!(
            summary.contains(&format!("]({figure})")),
            "{figure} not in summary.md"
        );
        let svg = std::fs::read_to_string(single.join(&figure)).unwrap();
        assert!(svg.contains("selection precision") && svg.contains("BC-USN"));
    }
    assert_eq!(records(&merged), records(&single));
    assert_eq!(
        std::fs::read(merged.join("demonstrations.json")).unwrap(),
        std::fs::read(single.join("demonstrations.json")).unwrap()
    );

    // Merging again with the single run and a shard twice: repeats are one trial each, and the
    // merged folder's own journal is read too.
    let mut again = shards.clone();
    again.push(single.clone());
    again.push(shards[0].clone());
    let m = merge::merge(&merged, &again, &recipe).unwrap();
    assert_eq!((m.merged, m.duplicates), (16, 32));
    assert_eq!(report_files(&merged), report_files(&single));
}

#[test]
fn conflicting_records_are_refused_naming_both_files() {
    let dir = tempfile::tempdir().unwrap();
    let recipe = load(&write_recipe(dir.path(), &small_recipe(dir.path(), "")));
    let a = dir.path().join("a");
    run_to(&recipe, &a, Some(Shard::new(1, 2).unwrap()));
    // A copy of shard 1 whose third trial scored differently.
    let b = dir.path().join("b");
    std::fs::create_dir_all(&b).unwrap();
    let text = std::fs::read_to_string(a.join("trials.jsonl")).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let mut r: TrialRecord = serde_json::from_str(&lines[2]).unwrap();
    r.score = Some(r.score.unwrap() + 1.0);
    r.scores.insert("return".into(), r.score.unwrap());
    lines[2] = serde_json::to_string(&r).unwrap();
    std::fs::write(b.join("trials.jsonl"), lines.join("\n") + "\n").unwrap();
    let out = dir.path().join("merged");
    let err = format!(
        "{:#}",
        merge::merge(&out, &[a.clone(), b.clone()], &recipe).unwrap_err()
    );
    for part in [
        format!("{}:3", a.join("trials.jsonl").display()),
        format!("{}:3", b.join("trials.jsonl").display()),
        format!("seed {}", r.seed),
        "conflicting records".into(),
    ] {
        assert!(err.contains(&part), "`{part}` not in: {err}");
    }
    assert!(!out.join("summary.md").exists(), "wrote a report anyway");
}

#[test]
fn a_merge_with_a_shard_missing_names_the_shard_to_rerun() {
    let dir = tempfile::tempdir().unwrap();
    let path = write_recipe(dir.path(), &small_recipe(dir.path(), ""));
    let recipe = load(&path);
    let out = recipe.output.clone();
    for k in ["1/3", "3/3"] {
        let o = usn()
            .args(["run", "--no-progress", "--shard", k])
            .arg(&path)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let shard_dir = |k: usize| out.join("shards").join(format!("shard-{k}-of-3"));
    let o = usn()
        .arg("merge")
        .arg(&out)
        .arg(shard_dir(1))
        .arg(shard_dir(3))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains("5 trial(s) missing"), "{err}");
    assert!(err.contains("--shard K/N` for K/N in: 2/3"), "{err}");
    assert!(err.contains("5 of 16 trials are missing"), "{err}");
    // The merged report holds the 11 trials there are.
    let m = merge::merge(&out, &[shard_dir(1), shard_dir(3)], &recipe).unwrap();
    assert_eq!(m.merged, 11);
    assert!(m
        .missing
        .iter()
        .all(|t| t.shard == Some(Shard::new(2, 3).unwrap())));
    let o = usn()
        .args(["merge", "--allow-missing"])
        .arg(&out)
        .arg(shard_dir(1))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn prepare_fills_the_cache_and_scheduler_shards_only_read_it() {
    let dir = tempfile::tempdir().unwrap();
    let path = write_recipe(dir.path(), &small_recipe(dir.path(), ""));
    let o = usn().arg("prepare").arg(&path).output().unwrap();
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success() && said.contains("collected into"),
        "{said}"
    );
    let o = usn().arg("prepare").arg(&path).output().unwrap();
    assert!(String::from_utf8_lossy(&o.stdout).contains("already in"));
    let out = dir.path().join("out/shards");
    for (var, value, shard) in [
        ("JOB_COMPLETION_INDEX", "1", "shard-2-of-2"),
        ("SLURM_ARRAY_TASK_ID", "1", "shard-1-of-2"),
    ] {
        let mut c = usn();
        c.args(["run", "--no-progress", "--shards", "2"])
            .arg(&path)
            .env(var, value);
        if var.starts_with("SLURM") {
            c.env("SLURM_ARRAY_TASK_MIN", "1")
                .env("SLURM_ARRAY_TASK_COUNT", "2");
        }
        let o = c.output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{err}");
        assert!(err.contains("demonstrations from the cache"), "{err}");
        assert!(err.contains("8 of the recipe's 16 trials"), "{err}");
        assert_eq!(
            std::fs::read_to_string(out.join(shard).join("trials.jsonl"))
                .unwrap()
                .lines()
                .count(),
            8
        );
    }
}

#[test]
fn bad_shards_are_refused_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let path = write_recipe(dir.path(), &small_recipe(dir.path(), ""));
    let fails = |args: &[&str], env: &[(&str, &str)], says: &str| {
        let mut c = usn();
        c.arg("run").args(args).arg(&path);
        for (k, v) in env {
            c.env(k, v);
        }
        let o = c.output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(says), "{args:?}: {err}");
    };
    fails(&["--shard", "0/2"], &[], "shards are numbered from 1");
    fails(&["--shard", "3/2"], &[], "expected a shard K in 1..=2");
    fails(&["--shard", "2"], &[], "expected K/N");
    fails(&["--shard", "17/17"], &[], "at most 16 shards");
    fails(&["--shards", "2"], &[], "neither $JOB_COMPLETION_INDEX");
    fails(
        &["--shards", "2"],
        &[("JOB_COMPLETION_INDEX", "2")],
        "gives shard 3",
    );
    fails(
        &["--shard", "1/2", "--shards", "2"],
        &[],
        "cannot be used with",
    );
    assert!(
        !dir.path().join("out").exists(),
        "a refused run wrote output"
    );
    assert!(
        !dir.path().join("cache").exists(),
        "a refused run collected"
    );
}

#[test]
fn a_killed_shard_resumes_with_exactly_its_missing_trials() {
    let dir = tempfile::tempdir().unwrap();
    let path = write_recipe(
        dir.path(),
        &small_recipe(dir.path(), "").replace("epochs = 2", "epochs = 150"),
    );
    let journal = dir.path().join("out/shards/shard-2-of-2/trials.jsonl");
    let mut child = run_until_recorded(&path, &["--shard", "2/2"], &journal, 2, Stdio::null());
    child.kill().unwrap();
    child.wait().unwrap();
    let recorded = journal_lines(&journal);
    assert!(
        (2..8).contains(&recorded),
        "{recorded} recorded before the kill"
    );
    let recipe = load(&path);
    let mut r = recipe.clone();
    r.output = journal.parent().unwrap().to_path_buf();
    let shard = Shard::new(2, 2).unwrap();
    let report = run(
        &r,
        &RunOptions {
            shard: Some(shard),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(
        (report.executed, report.skipped, report.trials),
        (8 - recorded, recorded, 8)
    );
    let keys: BTreeSet<String> = records(&r.output).into_iter().map(|r| r.key).collect();
    let expected: BTreeSet<String> = shard
        .select(&trial::expand(&recipe))
        .into_iter()
        .map(|t| t.key.clone())
        .collect();
    assert_eq!(keys, expected);
}

/// The Slurm array script runs the array task's shard (here task 1 of `--array=0-1`).
#[test]
fn the_slurm_script_runs_the_array_tasks_shard() {
    let dir = tempfile::tempdir().unwrap();
    let path = write_recipe(dir.path(), &small_recipe(dir.path(), ""));
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/cluster/slurm_array.sh");
    let o = Command::new("bash")
        .arg(&script)
        .arg(&path)
        .arg("2")
        .env("USN", env!("CARGO_BIN_EXE_usn"))
        .env("SLURM_ARRAY_TASK_ID", "1")
        .env("SLURM_ARRAY_TASK_MIN", "0")
        .env("SLURM_ARRAY_TASK_STEP", "1")
        .env("SLURM_ARRAY_TASK_COUNT", "2")
        .env("SLURM_CPUS_PER_TASK", "2")
        .env_remove("JOB_COMPLETION_INDEX")
        .stdout(Stdio::null())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let shard = dir.path().join("out/shards/shard-2-of-2");
    let s: Shard =
        serde_json::from_str(&std::fs::read_to_string(shard.join("shard.json")).unwrap()).unwrap();
    assert_eq!(s, Shard::new(2, 2).unwrap());
    let expected: BTreeSet<String> = s
        .select(&trial::expand(&load(&path)))
        .into_iter()
        .map(|t| t.key.clone())
        .collect();
    let got: BTreeSet<String> = records(&shard).into_iter().map(|r| r.key).collect();
    assert_eq!(got, expected);
}

/// The Kubernetes manifest is an Indexed Job whose completions equal the shards it asks for.
#[test]
fn the_kubernetes_job_has_one_completion_per_shard() {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/cluster/k8s-indexed-job.yaml"),
    )
    .unwrap();
    let value = |key: &str| -> String {
        let line = text
            .lines()
            .find(|l| l.trim_start().starts_with(key))
            .unwrap_or_else(|| panic!("no `{key}` in the manifest"));
        line.trim_start()[key.len()..]
            .split('#')
            .next()
            .unwrap()
            .trim()
            .to_string()
    };
    assert_eq!(value("completionMode:"), "Indexed");
    let n = value("completions:");
    assert!(
        text.contains(&format!("\"--shards\", \"{n}\"")),
        "the pods' --shards is not {n}"
    );
    assert!(text.contains(&format!("shard-*-of-{n}")));
}

/// Shards that start together on an empty shared cache all collect and store the same
/// demonstrations: every one succeeds, one entry is left and no temporary folder.
#[test]
fn processes_racing_to_fill_one_cache_leave_one_whole_entry() {
    let dir = tempfile::tempdir().unwrap();
    let path = write_recipe(
        dir.path(),
        &small_recipe(dir.path(), "").replace("steps = 600", "steps = 20000"),
    );
    let children: Vec<_> = (0..4)
        .map(|_| {
            usn()
                .arg("prepare")
                .arg(&path)
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for c in children {
        let o = c.wait_with_output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let entries: Vec<String> = std::fs::read_dir(dir.path().join("cache/demos"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(entries.len(), 1, "{entries:?}");
    let o = usn().arg("prepare").arg(&path).output().unwrap();
    assert!(String::from_utf8_lossy(&o.stdout).contains("already in"));
}
