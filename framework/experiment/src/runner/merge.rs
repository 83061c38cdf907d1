//! `usn merge OUT DIR…`: combine the journals of a sweep's shards (or of any runs of one
//! recipe) into one output folder and report it as a single run would.
//!
//! Records are matched by their stable key. Records of one trial that hold the same result
//! (only the wall-clock time may differ) are one trial; two that differ are refused, naming both
//! files and lines, since a trial's result is deterministic and one of the runs is then not of
//! the same build, recipe or plugin. Records of trials the recipe does not have are left out
//! (and counted). Trials without a result are reported as missing, with the shard that holds
//! them when the folders say (`shard.json`). The merged folder gets `trials.jsonl` (in recipe
//! order), `recipe.toml`, `demonstrations.json` and the report, whose `summary.md` is the one
//! a single-machine run of the recipe writes, byte for byte.

use super::shard::{self, Shard};
use super::{header, journal, trial};
use crate::files::{write_atomic, DirLock};
use crate::recipe::Recipe;
use crate::record::{Status, TrialRecord};
use crate::report::ResultSet;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use usn_core::demos::DemoMeta;

/// The file a sharded run writes into its output folder (its [`Shard`], as JSON).
pub const SHARD_FILE: &str = "shard.json";

/// A trial of the recipe that no folder holds a result of.
#[derive(Debug, Clone, PartialEq)]
pub struct MissingTrial {
    /// The noise entry's label.
    pub noise: String,
    /// The noise rate.
    pub epsilon: f64,
    /// The method's name.
    pub method: String,
    /// The trial seed.
    pub seed: u64,
    /// Its key.
    pub key: String,
    /// The error of its last failed record, when it failed rather than never ran.
    pub error: Option<String>,
    /// The shard that holds it, when every folder merged is a shard of the same count.
    pub shard: Option<Shard>,
}

/// What a merge did.
#[derive(Debug, Clone)]
pub struct MergeReport {
    /// Each folder read and how many records it held.
    pub sources: Vec<(PathBuf, usize)>,
    /// The recipe's trials.
    pub trials: usize,
    /// Trials with a result in the merged journal.
    pub merged: usize,
    /// Records dropped as repeats of a trial already merged (same result).
    pub duplicates: usize,
    /// Records of trials the recipe does not have (left out).
    pub foreign: usize,
    /// The recipe's trials without a result.
    pub missing: Vec<MissingTrial>,
    /// The Markdown summary.
    pub summary: String,
}

/// One record and where it came from.
struct Found {
    file: PathBuf,
    line: usize,
    record: TrialRecord,
}

/// Merge the output folders `dirs` (each with a `trials.jsonl`) of runs of `recipe` into
/// `out` (whose own `trials.jsonl`, when it has one, is merged too; its records of trials
/// the recipe does not have are kept after the merged ones). Reads and checks every file
/// (journals, `shard.json`, `demonstrations.json`) before it writes anything, so a failed
/// merge leaves `out` as it was.
pub fn merge(out: &Path, dirs: &[PathBuf], recipe: &Recipe) -> anyhow::Result<MergeReport> {
    let out = &crate::files::without_missing_parents(out);
    anyhow::ensure!(
        !dirs.is_empty(),
        "nothing to merge: name the folders to merge"
    );
    let mut sources: Vec<PathBuf> = Vec::new();
    let same = |a: &Path, b: &Path| match (a.canonicalize(), b.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => a == b,
    };
    if out.join("trials.jsonl").is_file() && !dirs.iter().any(|d| same(d, out)) {
        sources.push(out.to_path_buf());
    }
    for d in dirs {
        if !sources.iter().any(|s| same(s, d)) {
            sources.push(d.clone());
        }
    }

    // Another run or merge into `out` must not change it while it is read and rewritten.
    // (A folder that does not exist yet is made only once everything has been checked.)
    let mut lock = if out.is_dir() {
        Some(DirLock::acquire(out)?)
    } else {
        None
    };
    let trials = trial::expand(recipe);
    let order: BTreeMap<&str, usize> = trials
        .iter()
        .enumerate()
        .map(|(i, t)| (t.key.as_str(), i))
        .collect();
    let mut ok: BTreeMap<usize, Found> = BTreeMap::new();
    let mut failed: BTreeMap<usize, Found> = BTreeMap::new();
    let (mut duplicates, mut foreign) = (0usize, 0usize);
    let mut read = Vec::new();
    let mut shard_counts = BTreeSet::new();
    let mut meta: Option<(PathBuf, String, DemoMeta)> = None;
    // Records of `out`'s own journal that are no trials of this recipe: kept as they are.
    let mut kept: Vec<TrialRecord> = Vec::new();
    for dir in &sources {
        let file = dir.join("trials.jsonl");
        anyhow::ensure!(
            file.is_file(),
            "{} has no trials.jsonl (is it the output folder of a `usn run`?)",
            dir.display()
        );
        let records = journal::read_numbered(&file)?;
        read.push((dir.clone(), records.len()));
        let own = same(dir, out);
        for (line, record) in records {
            let Some(&i) = order.get(record.key.as_str()) else {
                foreign += 1;
                if own {
                    kept.push(record);
                }
                continue;
            };
            let found = Found {
                file: file.clone(),
                line,
                record,
            };
            if found.record.status == Status::Failed {
                failed.insert(i, found);
                continue;
            }
            match ok.get(&i) {
                None => {
                    ok.insert(i, found);
                }
                Some(first) if journal::same_result(&first.record, &found.record) => {
                    duplicates += 1;
                }
                Some(first) => return Err(conflict(first, &found)),
            }
        }
        // The folder merged into is no shard (it may hold an earlier merge).
        let named = dirs.iter().any(|d| same(d, dir));
        let shard_file = dir.join(SHARD_FILE);
        if named {
            shard_counts.insert(shard::read_file(&shard_file)?.map(|s| s.count));
        }
        let demos_file = dir.join("demonstrations.json");
        if demos_file.exists() {
            let (text, parsed) = super::read_demos_meta(&demos_file)?;
            match &meta {
                None => meta = Some((dir.clone(), text, parsed)),
                Some((first, t, _)) if *t != text => eprintln!(
                    "warning: {} and {} describe different demonstrations; the first is \
                     reported",
                    first.join("demonstrations.json").display(),
                    dir.join("demonstrations.json").display()
                ),
                Some(_) => {}
            }
        }
    }

    // The shard of each trial, when every folder is a shard of the same count.
    let shards: Option<Vec<usize>> = match shard_counts.iter().collect::<Vec<_>>()[..] {
        [Some(n)] => Some(shard::assign(trials.iter().map(|t| t.key.as_str()), *n)),
        _ => None,
    };
    let count = shard_counts.iter().next().copied().flatten();
    let missing: Vec<MissingTrial> = trials
        .iter()
        .enumerate()
        .filter(|(i, _)| !ok.contains_key(i))
        .map(|(i, t)| MissingTrial {
            noise: recipe.noise[t.noise].label.clone(),
            epsilon: t.epsilon,
            method: recipe.methods[t.method].name.clone(),
            seed: t.seed,
            key: t.key.clone(),
            error: failed.get(&i).and_then(|f| f.record.error.clone()),
            shard: shards.as_ref().zip(count).map(|(s, n)| Shard {
                index: s[i],
                count: n,
            }),
        })
        .collect();
    anyhow::ensure!(
        !ok.is_empty() || !failed.is_empty(),
        "no records of the trials of {} in {}",
        recipe.file.display(),
        sources
            .iter()
            .map(|s| s.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );

    // In recipe order: a trial's result, else its last failure; then the records of other
    // trials that `out` held, unchanged (a merge never removes a record it does not rewrite).
    let mut merged: Vec<TrialRecord> = Vec::new();
    for i in 0..trials.len() {
        if let Some(f) = ok.get(&i).or_else(|| failed.get(&i)) {
            merged.push(f.record.clone());
        }
    }
    trial::restamp(recipe, &trials, &mut merged);
    let mut text = String::new();
    for r in merged.iter().chain(&kept) {
        text.push_str(&serde_json::to_string(r)?);
        text.push('\n');
    }
    let head = match &meta {
        Some((_, _, meta)) => header(&recipe.name, meta, &recipe.metric, recipe.eval_seeds.len()),
        None => format!("# {}\n\n", usn_core::text::printable(&recipe.name)),
    };
    let mut results = ResultSet::from_records(&merged);
    results.master_seed = Some(recipe.master_seed);

    // Everything is read and checked: only now is anything written.
    if lock.is_none() {
        crate::files::create_output_dir(out)?;
        lock = Some(DirLock::acquire(out)?);
    }
    write_atomic(&out.join("trials.jsonl"), text)?;
    recipe.save_copy(out)?;
    if let Some((_, text, _)) = &meta {
        write_atomic(&out.join("demonstrations.json"), text)?;
    }
    let summary = crate::report::write(out, &results, &head)?;
    drop(lock);
    Ok(MergeReport {
        sources: read,
        trials: trials.len(),
        merged: ok.len(),
        duplicates,
        foreign,
        missing,
        summary,
    })
}

/// The error for two records of one trial with different results.
fn conflict(a: &Found, b: &Found) -> anyhow::Error {
    let r = &a.record;
    let what = match (a.record.score, b.record.score) {
        (Some(x), Some(y)) if x != y => format!("{} {x} and {y}", r.metric),
        _ => format!("`{}`", first_difference(&a.record, &b.record)),
    };
    anyhow::anyhow!(
        "conflicting records of trial {} ε={} {} seed {} (key {}): {}:{} and {}:{} differ in \
         {what}. A trial's result is deterministic, so these come from different builds, \
         recipes or plugins: remove the wrong folder's trials.jsonl (or re-run that shard) and \
         merge again",
        r.noise,
        r.epsilon,
        r.method,
        r.seed,
        r.key,
        a.file.display(),
        a.line,
        b.file.display(),
        b.line
    )
}

/// The first field (alphabetically) where two records differ, the wall-clock time aside.
fn first_difference(a: &TrialRecord, b: &TrialRecord) -> String {
    let (Ok(serde_json::Value::Object(x)), Ok(serde_json::Value::Object(y))) =
        (serde_json::to_value(a), serde_json::to_value(b))
    else {
        return "the record".into();
    };
    x.keys()
        .chain(y.keys())
        .find(|k| *k != "seconds" && x.get(*k) != y.get(*k))
        .cloned()
        .unwrap_or_else(|| "the record".into())
}
