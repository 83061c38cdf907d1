//! Reliability, round three: files and flags as a careless user or an attacker leaves them.
//! Each test is the reproducer of one defect (numbered as in the issue) and checks that it
//! now gives a clear error naming the file, key or flag — never a panic, an abort or a hang —
//! and that nothing on disk is lost or overwritten.
//!
//! This binary runs under an address-space limit (`common::limit_memory`, 8 GiB): a defect that
//! allocated what a file claims (8·10¹⁸ bytes for a shape, |A|² counts for millions of
//! classes) aborts it. The CLI runs as a child under `ulimit -v` of 4 GiB (3 GB for the
//! plugin test) where the defect was the CLI's.

mod common;

use common::{limit_memory, small_recipe, write_recipe, LIMIT_KIB};
use std::path::{Path, PathBuf};
use std::process::Command;
use usn_core::demos::{npy, Budget, Demonstrations};
use usn_core::env::CartPole;
use usn_core::expert::CartPoleHeuristic;
use usn_experiment::recipe::Recipe;
use usn_experiment::runner::{self, RunOptions};

/// Run the CLI with `args` in `dir` under `ulimit -v` of `kib` KiB, killed after `secs`:
/// (success, stdout, stderr).
fn usn_limited(dir: &Path, kib: u64, secs: u64, args: &[&str]) -> (bool, String, String) {
    let mut cmd = Command::new("timeout");
    cmd.arg(secs.to_string())
        .arg("sh")
        .arg("-c")
        .arg(format!("ulimit -v {kib} && exec \"$0\" \"$@\""))
        .arg(env!("CARGO_BIN_EXE_usn"))
        .args(args)
        .current_dir(dir);
    let out = cmd.output().unwrap();
    assert_ne!(
        out.status.code(),
        Some(124),
        "`usn {}` still ran after {secs} s",
        args.join(" ")
    );
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// The CLI under the 4 GiB limit, 120 s at most.
fn usn(dir: &Path, args: &[&str]) -> (bool, String, String) {
    usn_limited(dir, LIMIT_KIB, 120, args)
}

/// 300 steps of the CartPole heuristic.
fn small_set() -> Demonstrations {
    Demonstrations::collect(
        &mut CartPole::new(),
        &mut CartPoleHeuristic,
        "heuristic",
        Budget::Steps(300),
        0,
    )
    .unwrap()
}

/// `small_recipe` reading the `npy` dataset at `dir/set` instead of collecting.
fn dataset_recipe(dir: &Path) -> String {
    small_recipe(dir, "").replacen(
        "[expert]\nkind = \"heuristic\"\n\n[demonstrations]\nsteps = 600\n",
        "[demonstrations]\ndataset = \"npy\"\nparams = { path = \"set\" }\n",
        1,
    )
}

/// The validation error of the recipe `text` written into `dir`.
fn rejected(dir: &Path, text: &str) -> String {
    match Recipe::load(&write_recipe(dir, text), &usn::registry()) {
        Ok(_) => panic!("accepted:\n{text}"),
        Err(e) => format!("{e:#}"),
    }
}

/// Rewrite `dir/set/meta.json` through `edit` (the checksum is then stale, which validation
/// does not look at: it reads the metadata only).
fn edit_meta(dir: &Path, edit: impl FnOnce(&mut serde_json::Value)) {
    let p = dir.join("set/meta.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    edit(&mut v);
    std::fs::write(&p, serde_json::to_string(&v).unwrap()).unwrap();
}

fn quiet() -> RunOptions {
    RunOptions {
        threads: Some(2),
        ..RunOptions::default()
    }
}

/// 1 and 11: a header claiming 4 GiB is refused before anything is allocated; a cut header
/// and one that is not text name the file.
#[test]
fn npy_headers_are_bounded_and_their_errors_name_the_file() {
    limit_memory();
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("states.npy");
    std::fs::write(&p, b"\x93NUMPY\x02\x00\xff\xff\xff\xff{}").unwrap();
    for e in [
        format!("{:#}", npy::read_observations(&p, [3, 4]).unwrap_err()),
        format!("{:#}", npy::read_f32(&p, &[3, 4]).unwrap_err()),
    ] {
        assert!(
            e.contains("states.npy: the header claims 4294967295 bytes"),
            "{e}"
        );
    }
    std::fs::write(&p, b"\x93NUMPY\x01\x00\x40\x00{'descr'").unwrap();
    let e = format!("{:#}", npy::read_f32(&p, &[3]).unwrap_err());
    assert!(e.contains("states.npy: truncated header"), "{e}");
    std::fs::write(
        &p,
        [b"\x93NUMPY\x01\x00\x04\x00".as_slice(), &[0xff; 4]].concat(),
    )
    .unwrap();
    let e = format!("{:#}", npy::read_f32(&p, &[3]).unwrap_err());
    assert!(
        e.contains("states.npy: the header is not text (invalid UTF-8"),
        "{e}"
    );
}

/// 2 and 3: a shape whose product wraps, and a command set with millions of classes, are
/// refused at validation, naming the key and the file.
#[test]
fn meta_json_sizes_must_agree_and_be_bounded() {
    limit_memory();
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    small_set().save(&d.join("set")).unwrap();
    let text = dataset_recipe(d);
    Recipe::load(&write_recipe(d, &text), &usn::registry()).unwrap();
    edit_meta(d, |m| {
        m["state_shape"] = serde_json::json!([4u64, 37u64, 1495681951922396077u64])
    });
    let e = rejected(d, &text);
    assert!(
        e.contains(
            "meta.json: `state_shape` [4, 37, 1495681951922396077] does not match `state_dim` 4"
        ),
        "{e}"
    );
    small_set().save(&d.join("set")).unwrap();
    edit_meta(d, |m| {
        m["labels"] = "command".into();
        m["num_actions"] = 3_000_000.into();
    });
    let e = rejected(d, &text);
    assert!(
        e.contains("meta.json: `num_actions` is 3000000, expected 1..=1024"),
        "{e}"
    );
    // The same checks guard a direct load (a program of the user's reading the folder).
    let e = format!("{:#}", Demonstrations::load(&d.join("set")).unwrap_err());
    assert!(e.contains("`num_actions` is 3000000"), "{e}");
}

/// 12: rewards that are NaN or infinite are refused when the set is loaded.
#[test]
fn non_finite_rewards_are_refused() {
    limit_memory();
    let dir = tempfile::tempdir().unwrap();
    let mut set = small_set();
    set.rewards[7] = f32::NAN;
    set.save(dir.path()).unwrap();
    let e = format!("{:#}", Demonstrations::load(dir.path()).unwrap_err());
    assert!(
        e.contains("`rewards` holds a non-finite value (NaN) at index 7"),
        "{e}"
    );
}

/// 4: files that are pipes or devices, or too large, are refused without being read:
/// `meta.json` as a FIFO (which hung `usn validate`), `meta.json`, a plugin and a journal
/// that point at `/dev/zero`, a 3 GB sparse journal.
#[test]
fn pipes_devices_and_huge_files_are_refused_at_once() {
    limit_memory();
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    small_set().save(&d.join("set")).unwrap();
    let recipe = write_recipe(d, &dataset_recipe(d));
    let meta = d.join("set/meta.json");
    std::fs::remove_file(&meta).unwrap();
    let c = std::ffi::CString::new(meta.as_os_str().as_encoded_bytes()).unwrap();
    // SAFETY: a valid NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    let (ok, _, err) = usn_limited(d, LIMIT_KIB, 10, &["validate", recipe.to_str().unwrap()]);
    assert!(!ok && err.contains("meta.json: is a pipe (FIFO)"), "{err}");
    std::fs::remove_file(&meta).unwrap();
    std::os::unix::fs::symlink("/dev/zero", &meta).unwrap();
    let (ok, _, err) = usn_limited(d, LIMIT_KIB, 10, &["validate", recipe.to_str().unwrap()]);
    assert!(!ok && err.contains("meta.json: is a device"), "{err}");

    // A plugin path at /dev/zero.
    let wasm =
        small_recipe(d, "") + "\n[[noise]]\nkind = \"wasm\"\npath = \"/dev/zero\"\nrates = [0.1]\n";
    let wasm = write_recipe(d, &wasm);
    let (ok, _, err) = usn_limited(d, LIMIT_KIB, 10, &["validate", wasm.to_str().unwrap()]);
    assert!(!ok && err.contains("/dev/zero: is a device"), "{err}");

    // A journal at /dev/zero, and a 3 GB sparse one.
    let out = d.join("out");
    std::fs::create_dir_all(&out).unwrap();
    let journal = out.join("trials.jsonl");
    std::os::unix::fs::symlink("/dev/zero", &journal).unwrap();
    let (ok, _, err) = usn_limited(d, LIMIT_KIB, 10, &["report", out.to_str().unwrap()]);
    assert!(!ok && err.contains("trials.jsonl: is a device"), "{err}");
    std::fs::remove_file(&journal).unwrap();
    std::fs::File::create(&journal)
        .unwrap()
        .set_len(3_000_000_000)
        .unwrap();
    let (ok, _, err) = usn_limited(d, 1 << 20, 60, &["report", out.to_str().unwrap()]);
    assert!(
        !ok && err.contains("bytes without a line end, more than any record has"),
        "{err}"
    );
    assert_eq!(
        std::fs::metadata(&journal).unwrap().len(),
        3_000_000_000,
        "the file was changed"
    );
}

/// 4: a cached `states.npy` made a link to `/dev/zero` is not hashed forever: the entry is
/// refused and the demonstrations are collected again.
#[test]
fn a_cache_entry_linked_to_a_device_is_collected_again() {
    limit_memory();
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let text = small_recipe(d, "").replace("rates = [0.0, 0.3]", "rates = [0.3]");
    let recipe = Recipe::load(&write_recipe(d, &text), &usn::registry()).unwrap();
    let opts = RunOptions {
        max_trials: Some(1),
        ..quiet()
    };
    runner::run(&recipe, &opts).unwrap();
    let entries: Vec<PathBuf> = std::fs::read_dir(d.join("cache/demos"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.join("states.npy").exists())
        .collect();
    assert_eq!(entries.len(), 1, "{entries:?}");
    let states = entries[0].join("states.npy");
    std::fs::remove_file(&states).unwrap();
    std::os::unix::fs::symlink("/dev/zero", &states).unwrap();
    let r = runner::run(&recipe, &opts).unwrap();
    assert!(!r.demos_cached, "the damaged entry was used");
}

/// 5: `usn noise inspect` refuses out-of-range flags by name before allocating anything.
#[test]
fn noise_inspect_flags_are_range_checked() {
    limit_memory();
    let dir = tempfile::tempdir().unwrap();
    let wat = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/noise-plugins/symmetric.wat");
    let wat = wat.to_str().unwrap();
    for (flag, value, want) in [
        (
            "--actions",
            "4294967296",
            "--actions: expected a number of actions in 2..=1024",
        ),
        (
            "--state-dim",
            "1000000000",
            "--state-dim: expected a state size in 1..=",
        ),
        (
            "--samples",
            "18446744073709551615",
            "--samples: expected a number of samples",
        ),
        (
            "--epsilon",
            "NaN",
            "--epsilon: expected a noise rate in [0, 1], got NaN",
        ),
        (
            "--epsilon",
            "-1",
            "--epsilon: expected a noise rate in [0, 1], got -1",
        ),
        (
            "--epsilon",
            "5",
            "--epsilon: expected a noise rate in [0, 1], got 5",
        ),
    ] {
        let arg = format!("{flag}={value}");
        let (ok, _, err) = usn(dir.path(), &["noise", "inspect", wat, &arg]);
        assert!(!ok && err.contains(want), "{flag} {value}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}

/// 13: under `ulimit -v 3 GB` a WebAssembly plugin loads and runs (wasmtime reserved 4 GiB of
/// address space per linear memory; the reservation now follows the sandbox's cap).
#[test]
fn plugins_run_under_an_address_space_limit() {
    limit_memory();
    let dir = tempfile::tempdir().unwrap();
    let wat = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/noise-plugins/symmetric.wat");
    let (ok, out, err) = usn_limited(
        dir.path(),
        3_000_000,
        60,
        &[
            "noise",
            "inspect",
            wat.to_str().unwrap(),
            "--samples",
            "5000",
        ],
    );
    assert!(ok, "{err}");
    assert!(out.contains("realised flip rate"), "{out}");
}

/// 6: an expert cache entry is used only when it is the network its key promises: another
/// environment's network copied over the key (which panicked `usn prepare`) and a truncated
/// file are trained again and replaced.
#[test]
fn foreign_or_damaged_dqn_cache_entries_are_trained_again() {
    use usn_core::env::{Acrobot, Env};
    use usn_core::expert::dqn::{load_or_train, DqnOrigin, DqnParams};
    limit_memory();
    let dir = tempfile::tempdir().unwrap();
    let params = DqnParams {
        hidden: vec![8],
        batch_size: 8,
        buffer: 200,
        learning_starts: 50,
        train_steps: 200,
        eval_episodes: 1,
        ..DqnParams::default()
    };
    let none = toml::Table::new();
    let cartpole = || Ok(Box::new(CartPole::new()) as Box<dyn Env>);
    let acrobot = || Ok(Box::new(Acrobot::new()) as Box<dyn Env>);
    let first = load_or_train(dir.path(), "CartPole-v1", &none, &params, cartpole).unwrap();
    assert_eq!(first.source, DqnOrigin::Trained);
    let again = load_or_train(dir.path(), "CartPole-v1", &none, &params, cartpole).unwrap();
    assert_eq!(again.source, DqnOrigin::Cached);
    let other = tempfile::tempdir().unwrap();
    load_or_train(other.path(), "Acrobot-v1", &none, &params, acrobot).unwrap();
    let file = |d: &Path, ext: &str| -> PathBuf {
        std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().path())
            .find(|p| p.extension().is_some_and(|e| e == ext))
            .unwrap()
    };
    // Acrobot's weights over CartPole's key.
    let weights = file(dir.path(), "safetensors");
    std::fs::copy(file(other.path(), "safetensors"), &weights).unwrap();
    let retrained = load_or_train(dir.path(), "CartPole-v1", &none, &params, cartpole).unwrap();
    assert_eq!(retrained.source, DqnOrigin::Trained);
    assert_eq!(retrained.q.architecture(), first.q.architecture());
    // Replaced: the next load is a cache hit again.
    let hit = load_or_train(dir.path(), "CartPole-v1", &none, &params, cartpole).unwrap();
    assert_eq!(hit.source, DqnOrigin::Cached);
    // A truncated file.
    let bytes = std::fs::read(&weights).unwrap();
    std::fs::write(&weights, &bytes[..bytes.len() / 2]).unwrap();
    let retrained = load_or_train(dir.path(), "CartPole-v1", &none, &params, cartpole).unwrap();
    assert_eq!(retrained.source, DqnOrigin::Trained);
    // Its JSON edited to another environment's.
    let json = file(dir.path(), "json");
    let text = std::fs::read_to_string(&json).unwrap();
    std::fs::write(&json, text.replace("CartPole-v1", "Acrobot-v1")).unwrap();
    let retrained = load_or_train(dir.path(), "CartPole-v1", &none, &params, cartpole).unwrap();
    assert_eq!(retrained.source, DqnOrigin::Trained);
}

/// The report's rows, from summary.csv: (noise, ε, method, n) for each line.
fn csv_rows(out: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    text.lines().skip(1).map(str::to_string).collect()
}

/// 7 and 12: reordering `[[noise]]` and `[[methods]]` between an interrupted run and its
/// resume (which panicked every later run and report of the folder, and added phantom rows)
/// resumes and reports as a fresh run of the reordered recipe does; a record whose `method`
/// was edited by hand is reported under its trial's name.
#[test]
fn reordered_entries_resume_and_report_by_identity() {
    limit_memory();
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let text = small_recipe(d, "");
    let recipe = Recipe::load(&write_recipe(d, &text), &usn::registry()).unwrap();
    let partial = RunOptions {
        max_trials: Some(5),
        ..quiet()
    };
    runner::run(&recipe, &partial).unwrap();
    // Swap the two noise entries and the two methods.
    let (head, rest) = text.split_at(text.find("[[noise]]").unwrap());
    let (noise, rest) = rest.split_at(rest.find("[[methods]]").unwrap());
    let (methods, tail) = rest.split_at(rest.find("[evaluation]").unwrap());
    let second = |s: &str, tag: &str| {
        let at = s[tag.len()..].find(tag).unwrap() + tag.len();
        format!("{}{}", &s[at..], &s[..at])
    };
    let swapped = format!(
        "{head}{}\n{}\n{tail}",
        second(noise, "[[noise]]"),
        second(methods, "[[methods]]")
    );
    assert_ne!(swapped, text);
    let reordered = Recipe::load(&write_recipe(d, &swapped), &usn::registry()).unwrap();
    let report = runner::run(&reordered, &quiet()).unwrap();
    assert_eq!(
        (report.skipped, report.failed),
        (5, 0),
        "{}",
        report.summary
    );
    let rows = csv_rows(&d.join("out"));
    assert_eq!(rows.len(), 8, "{rows:#?}");
    assert!(rows.iter().all(|r| !r.contains("NaN")), "{rows:#?}");
    // The same report as a fresh run of the reordered recipe.
    let fresh_dir = tempfile::tempdir().unwrap();
    let fresh_text = swapped.replace(
        &d.display().to_string(),
        &fresh_dir.path().display().to_string(),
    );
    let fresh = Recipe::load(
        &write_recipe(fresh_dir.path(), &fresh_text),
        &usn::registry(),
    )
    .unwrap();
    runner::run(&fresh, &quiet()).unwrap();
    assert_eq!(rows, csv_rows(&fresh_dir.path().join("out")));
    // `usn report` of the folder agrees, also with a record's method edited by hand.
    let journal = d.join("out/trials.jsonl");
    let edited = std::fs::read_to_string(&journal).unwrap().replacen(
        "\"method\":\"BC-USN\"",
        "\"method\":\"Edited\"",
        1,
    );
    std::fs::write(&journal, edited).unwrap();
    let (ok, out, err) = usn(d, &["report", d.join("out").to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(!out.contains("Edited"), "{out}");
    assert_eq!(rows, csv_rows(&d.join("out")));
}

/// The SHA-256 of every file directly in `dir` but the lock (which holds the pid of its
/// last holder), by name.
fn snapshot(dir: &Path) -> std::collections::BTreeMap<String, String> {
    use sha2::{Digest, Sha256};
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file() && !p.ends_with(".usn-lock"))
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                format!("{:x}", Sha256::digest(std::fs::read(&p).unwrap())),
            )
        })
        .collect()
}

/// 8 and 9: `usn merge` never removes a record it does not rewrite (OUT's records of an
/// earlier version of the recipe stay in its journal), and a shard with a malformed
/// `demonstrations.json` fails the merge before anything in OUT is written.
#[test]
fn merges_keep_foreign_records_and_check_before_writing() {
    limit_memory();
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let text = small_recipe(d, "").replace("rates = [0.1, 0.4]", "rates = [0.4]");
    let path = write_recipe(d, &text);
    let p = path.to_str().unwrap();
    for k in ["1/2", "2/2"] {
        let (ok, _, err) = usn(d, &["run", "--no-progress", p, "--shard", k]);
        assert!(ok, "{err}");
    }
    // OUT holds a record of another version of the recipe.
    let out = d.join("merged");
    std::fs::create_dir_all(&out).unwrap();
    let foreign = std::fs::read_to_string(d.join("out/shards/shard-1-of-2/trials.jsonl"))
        .unwrap()
        .lines()
        .next()
        .unwrap()
        .replacen("\"key\":\"", "\"key\":\"0ld", 1);
    std::fs::write(out.join("trials.jsonl"), format!("{foreign}\n")).unwrap();
    let shards = [
        d.join("out/shards/shard-1-of-2"),
        d.join("out/shards/shard-2-of-2"),
    ];
    let shard_args: Vec<&str> = shards.iter().map(|s| s.to_str().unwrap()).collect();
    let merge = |extra: &[&str]| {
        let mut args = vec!["merge", out.to_str().unwrap()];
        args.extend(extra);
        usn(d, &args)
    };
    let (ok, _, err) = merge(&shard_args);
    assert!(ok, "{err}");
    let journal = std::fs::read_to_string(out.join("trials.jsonl")).unwrap();
    assert_eq!(journal.lines().count(), 12 + 1, "{journal}");
    assert!(journal.contains(&foreign), "the foreign record was removed");
    // Merging again keeps it again.
    let (ok, _, err) = merge(&shard_args);
    assert!(ok, "{err}");
    assert!(std::fs::read_to_string(out.join("trials.jsonl"))
        .unwrap()
        .contains(&foreign));

    // A malformed demonstrations.json in a shard: refused, OUT untouched.
    let before = snapshot(&out);
    std::fs::write(shards[1].join("demonstrations.json"), "{ not json").unwrap();
    let (ok, _, err) = merge(&shard_args);
    assert!(
        !ok && err.contains("shard-2-of-2/demonstrations.json: not usn's demonstrations.json"),
        "{err}"
    );
    assert_eq!(snapshot(&out), before, "a failed merge changed OUT");
    // …and so is a malformed shard.json.
    std::fs::write(shards[1].join("demonstrations.json"), "").unwrap();
    std::fs::remove_file(shards[1].join("demonstrations.json")).unwrap();
    std::fs::write(shards[1].join("shard.json"), "{\"index\": 9, \"count\": 2}").unwrap();
    let (ok, _, err) = merge(&shard_args);
    assert!(!ok && err.contains("shard-2-of-2/shard.json"), "{err}");
    assert_eq!(snapshot(&out), before, "a failed merge changed OUT");
}

/// 12: two shards into one `--output` are refused (the second used to overwrite `shard.json`
/// and mix its trials in), as is a shard into a whole run's folder; an output of
/// `a b/../x` leaves no stray `a b/`; a scheduler index that overflows is an error.
#[test]
fn shards_keep_to_their_folders() {
    limit_memory();
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let text = small_recipe(d, "").replace("rates = [0.1, 0.4]", "rates = [0.4]");
    let path = write_recipe(d, &text);
    let p = path.to_str().unwrap();
    let shared = d.join("one").display().to_string();
    let run = |extra: &[&str]| {
        let mut args = vec!["run", "--no-progress", "--max-trials", "1", p];
        args.extend(extra);
        usn(d, &args)
    };
    let (ok, _, err) = run(&["--shard", "1/2", "--output", &shared]);
    assert!(ok, "{err}");
    let shard_json = std::fs::read(d.join("one/shard.json")).unwrap();
    let (ok, _, err) = run(&["--shard", "2/2", "--output", &shared]);
    assert!(
        !ok && err.contains("holds the run of shard 1/2") && err.contains("usn merge"),
        "{err}"
    );
    let (ok, _, err) = run(&["--output", &shared]);
    assert!(!ok && err.contains("holds the run of shard 1/2"), "{err}");
    assert_eq!(std::fs::read(d.join("one/shard.json")).unwrap(), shard_json);
    // The same shard resumes.
    let (ok, _, err) = run(&["--shard", "1/2", "--output", &shared]);
    assert!(ok, "{err}");
    // A shard into a whole run's folder (all of it, so that it holds trials of both shards
    // whatever the keys are).
    let whole = d.join("whole").display().to_string();
    let (ok, _, err) = usn(d, &["run", "--no-progress", p, "--output", &whole]);
    assert!(ok, "{err}");
    let (ok, _, err) = run(&["--shard", "1/2", "--output", &whole]);
    assert!(
        !ok && err.contains("record(s) of trials that are not shard 1/2's"),
        "{err}"
    );
    // A shard's own journal shipped back without its shard.json (as cluster launchers do)
    // resumes.
    let own = d.join("own");
    std::fs::create_dir_all(&own).unwrap();
    std::fs::copy(d.join("one/trials.jsonl"), own.join("trials.jsonl")).unwrap();
    let (ok, _, err) = run(&["--shard", "1/2", "--output", &own.display().to_string()]);
    assert!(ok, "{err}");

    let (ok, _, err) = run(&["--output", "a b/../x"]);
    assert!(ok, "{err}");
    assert!(d.join("x/trials.jsonl").is_file());
    assert!(!d.join("a b").exists(), "a stray folder was made");

    let out = Command::new(env!("CARGO_BIN_EXE_usn"))
        .args(["run", "--no-progress", p, "--shards", "4"])
        .env("JOB_COMPLETION_INDEX", "18446744073709551615")
        .current_dir(d)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success()
            && err.contains("$JOB_COMPLETION_INDEX = 18446744073709551615 is out of range"),
        "{err}"
    );
}

/// 10: a dataset's `env_id` / `expert_id` with terminal escapes and newlines reach neither
/// the terminal nor `summary.md` raw; a journal line with escapes is warned about escaped.
#[test]
fn untrusted_text_is_shown_escaped() {
    limit_memory();
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let hostile = "\u{1b}]0;owned\u{7}\n# heading\r";
    // Saved through usn (a valid checksum), so that the run reads it.
    let mut set = small_set();
    set.meta.env_id = format!("CartPole{hostile}");
    set.meta.expert_id = format!("x{hostile}");
    set.save(&d.join("set")).unwrap();
    let text = dataset_recipe(d).replace("rates = [0.1, 0.4]", "rates = [0.4]");
    let path = write_recipe(d, &text);
    let (ok, out, err) = usn(
        d,
        &[
            "run",
            "--no-progress",
            "--max-trials",
            "2",
            path.to_str().unwrap(),
        ],
    );
    assert!(ok, "{err}");
    let summary = std::fs::read_to_string(d.join("out/summary.md")).unwrap();
    for (what, text) in [("stdout", &out), ("stderr", &err), ("summary.md", &summary)] {
        assert!(
            !text.contains('\u{1b}') && !text.contains('\u{7}'),
            "{what}: {text}"
        );
        assert!(
            !text.lines().any(|l| l.starts_with("# heading")),
            "{what}: {text}"
        );
    }
    assert!(
        summary.contains("CartPole\\u{1b}]0;owned\\u{7}\\n# heading\\r"),
        "{summary}"
    );
    // A journal line with escapes in `status`.
    let journal = d.join("out/trials.jsonl");
    let mut lines = std::fs::read_to_string(&journal).unwrap();
    lines.push_str("{\"key\":\"k\",\"status\":\"\\u001b[2J\\u0007\"}\n");
    std::fs::write(&journal, lines).unwrap();
    let (ok, _, err) = usn(d, &["report", d.join("out").to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(err.contains("ignoring an unreadable record"), "{err}");
    assert!(!err.contains('\u{1b}') && !err.contains('\u{7}'), "{err}");
}
