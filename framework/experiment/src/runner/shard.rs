//! Deterministic sharding of a recipe's trials over N processes (`usn run --shard K/N`).
//!
//! Shards are numbered **1 … N**. A trial's shard depends only on its stable key (the content
//! hash of [`super::trial`]) and on the set of the recipe's keys: the keys are sorted, and the
//! trial whose key has rank `r` (0-based) goes to shard `r mod N + 1`. Every machine that reads
//! the same recipe computes the same assignment, the shards partition the trials exactly, and
//! their sizes differ by at most one (a random-looking mix of methods and noise rates, since the
//! keys are hashes). A shard re-run on the same recipe gets the same trials, so a killed shard
//! resumes like any run.
//!
//! Under a scheduler, `--shards N` reads the shard from the environment ([`Shard::from_env`]):
//! a Kubernetes Indexed Job's `JOB_COMPLETION_INDEX` (0-based, so shard = index + 1) or a Slurm
//! job array's `SLURM_ARRAY_TASK_ID` (shard = (id − `SLURM_ARRAY_TASK_MIN`) /
//! `SLURM_ARRAY_TASK_STEP` + 1, so `--array=0-3` and `--array=1-4` both give shards 1 … 4).

use super::trial::Trial;
use serde::{Deserialize, Serialize};

/// The largest shard count accepted (a sweep has far fewer trials than this).
pub const MAX_SHARDS: usize = 1_000_000;

/// One shard of a sweep: shard `index` (1-based) of `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// Which shard, 1 … `count`.
    pub index: usize,
    /// How many shards.
    pub count: usize,
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// The largest `shard.json` read (it holds two numbers).
const MAX_SHARD_FILE_BYTES: u64 = 4096;

/// The shard an output folder's `shard.json` at `path` names, or `None` when there is none; a
/// file that is not a shard's (unreadable, malformed, out of range) is an error naming it.
pub fn read_file(path: &std::path::Path) -> anyhow::Result<Option<Shard>> {
    if !path.exists() {
        return Ok(None);
    }
    let text =
        usn_core::files::read_text_bounded(path, MAX_SHARD_FILE_BYTES, "a run's shard.json")?;
    let s: Shard = serde_json::from_str(&text)
        .map_err(|e| e.to_string())
        .and_then(|s: Shard| Shard::new(s.index, s.count))
        .map_err(|e| anyhow::anyhow!("reading {}: {e}", path.display()))?;
    Ok(Some(s))
}

/// Refuse a run of `shard` (`None`: the whole recipe) into the output folder `out` when `out`
/// holds another shard's run (its `shard.json` names another shard, or none for a whole run),
/// or when a shard's folder without `shard.json` holds records of the recipe's trials that are
/// not the shard's (`foreign`: a whole run's journal, or another shard's). A journal of the
/// shard's own trials (a resumed shard, as cluster launchers ship it back) is fine. Each
/// shard has a folder of its own, and `usn merge` combines them.
pub fn check_output(
    out: &std::path::Path,
    shard: Option<Shard>,
    foreign: usize,
) -> anyhow::Result<()> {
    let file = out.join(super::merge::SHARD_FILE);
    let found = read_file(&file)?;
    let journal = out.join("trials.jsonl");
    let name = |s: Option<Shard>| match s {
        Some(s) => format!("shard {s}"),
        None => "the whole recipe (no --shard)".to_string(),
    };
    match (found, shard) {
        (Some(f), _) if Some(f) != shard => anyhow::bail!(
            "{} holds the run of shard {f} ({}), so a run of {} cannot write there: give each \
             shard an output folder of its own (the default, <output>/shards/{}) and combine \
             them with `usn merge`",
            out.display(),
            file.display(),
            name(shard),
            shard.map_or_else(|| "shard-K-of-N".to_string(), |s| s.dir_name())
        ),
        (None, Some(s)) if foreign > 0 => anyhow::bail!(
            "{} holds {foreign} record(s) of trials that are not shard {s}'s ({}: a run of the \
             whole recipe, or of another shard), so shard {s} cannot write there: give the \
             shard an output folder of its own (the default, <output>/shards/{}) and combine \
             them with `usn merge`",
            out.display(),
            journal.display(),
            s.dir_name()
        ),
        _ => Ok(()),
    }
}

/// The environment variables [`Shard::from_env`] reads.
pub const ENV_VARS: [&str; 5] = [
    "JOB_COMPLETION_INDEX",
    "SLURM_ARRAY_TASK_ID",
    "SLURM_ARRAY_TASK_MIN",
    "SLURM_ARRAY_TASK_STEP",
    "SLURM_ARRAY_TASK_COUNT",
];

impl Shard {
    /// A shard from its index (1-based) and count, both checked.
    pub fn new(index: usize, count: usize) -> Result<Self, String> {
        if count == 0 || count > MAX_SHARDS {
            return Err(format!(
                "expected a shard count N in 1..={MAX_SHARDS}, got {count}"
            ));
        }
        if index == 0 || index > count {
            return Err(format!(
                "expected a shard K in 1..={count} (shards are numbered from 1), got {index}"
            ));
        }
        Ok(Self { index, count })
    }

    /// Parse `K/N` (`--shard 2/4`: the second of four shards).
    pub fn parse(text: &str) -> Result<Self, String> {
        let (k, n) = text.split_once('/').ok_or_else(|| {
            format!("expected K/N (e.g. 1/4, shards numbered from 1), got `{text}`")
        })?;
        let number = |s: &str, what: &str| {
            s.trim().parse::<usize>().map_err(|_| {
                format!("expected K/N with whole numbers (e.g. 1/4), got `{text}` ({what} `{s}`)")
            })
        };
        Self::new(number(k, "K")?, number(n, "N")?)
    }

    /// The shard of this process among `count` under a scheduler: Kubernetes' Indexed Job
    /// (`JOB_COMPLETION_INDEX`, 0-based) or a Slurm job array (`SLURM_ARRAY_TASK_ID`, offset by
    /// `SLURM_ARRAY_TASK_MIN` and divided by `SLURM_ARRAY_TASK_STEP`; `SLURM_ARRAY_TASK_COUNT`,
    /// when set, must equal `count`). `var` looks a variable up (`std::env::var(..).ok()` in
    /// the CLI; a map in tests).
    pub fn from_env(count: usize, var: impl Fn(&str) -> Option<String>) -> Result<Self, String> {
        Self::new(1, count).map_err(|e| format!("--shards {count}: {e}"))?;
        let number = |name: &str| -> Result<Option<usize>, String> {
            match var(name) {
                None => Ok(None),
                Some(v) => v.trim().parse::<usize>().map(Some).map_err(|_| {
                    format!("--shards {count}: expected a whole number in ${name}, got `{v}`")
                }),
            }
        };
        let k8s = number("JOB_COMPLETION_INDEX")?;
        let slurm = number("SLURM_ARRAY_TASK_ID")?;
        let index = match (k8s, slurm) {
            (Some(_), Some(_)) => {
                return Err(format!(
                    "--shards {count}: both $JOB_COMPLETION_INDEX (Kubernetes) and \
                     $SLURM_ARRAY_TASK_ID (Slurm) are set; unset one, or pick the shard with \
                     --shard K/N"
                ))
            }
            (Some(i), None) => i.checked_add(1).ok_or_else(|| {
                format!(
                    "--shards {count}: $JOB_COMPLETION_INDEX = {i} is out of range; expected \
                     0..={}",
                    count - 1
                )
            })?,
            (None, Some(id)) => {
                let min = number("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
                let step = number("SLURM_ARRAY_TASK_STEP")?.unwrap_or(1).max(1);
                if let Some(n) = number("SLURM_ARRAY_TASK_COUNT")? {
                    if n != count {
                        return Err(format!(
                            "--shards {count}: the Slurm array has {n} tasks \
                             ($SLURM_ARRAY_TASK_COUNT); --shards must equal it"
                        ));
                    }
                }
                if id < min || (id - min) % step != 0 {
                    return Err(format!(
                        "--shards {count}: $SLURM_ARRAY_TASK_ID = {id} is not min + j·step \
                         (min {min}, step {step}); use a contiguous array such as \
                         --array=0-{}",
                        count - 1
                    ));
                }
                ((id - min) / step).checked_add(1).ok_or_else(|| {
                    format!(
                        "--shards {count}: $SLURM_ARRAY_TASK_ID = {id} is out of range for an \
                         array of {count} tasks"
                    )
                })?
            }
            (None, None) => {
                return Err(format!(
                    "--shards {count}: neither $JOB_COMPLETION_INDEX (a Kubernetes Indexed Job) \
                     nor $SLURM_ARRAY_TASK_ID (a Slurm job array) is set; outside a scheduler, \
                     pick the shard with --shard K/N"
                ))
            }
        };
        Self::new(index, count).map_err(|e| {
            format!(
                "--shards {count}: the scheduler's task index gives shard {index}, but {e} \
                 (does the array or Job have exactly {count} tasks?)"
            )
        })
    }

    /// The folder name of this shard's output (`shard-2-of-4`).
    pub fn dir_name(&self) -> String {
        format!("shard-{}-of-{}", self.index, self.count)
    }

    /// The trials of this shard, in recipe order.
    pub fn select<'a>(&self, trials: &'a [Trial]) -> Vec<&'a Trial> {
        let shards = assign(trials.iter().map(|t| t.key.as_str()), self.count);
        trials
            .iter()
            .zip(shards)
            .filter(|(_, s)| *s == self.index)
            .map(|(t, _)| t)
            .collect()
    }
}

/// The shard (1-based) of each key among `count` shards: the rank of the key among the
/// distinct keys, sorted, modulo `count`, plus one. Equal keys get the same shard.
pub fn assign<'a>(keys: impl IntoIterator<Item = &'a str>, count: usize) -> Vec<usize> {
    assert!(count > 0, "a shard count is at least 1");
    let keys: Vec<&str> = keys.into_iter().collect();
    let mut sorted = keys.clone();
    sorted.sort_unstable();
    sorted.dedup();
    keys.iter()
        .map(|k| sorted.binary_search(k).expect("the key is in the list") % count + 1)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn env(pairs: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let map: HashMap<String, String> = pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        move |name| map.get(name).cloned()
    }

    #[test]
    fn parses_k_of_n_and_rejects_what_is_out_of_range() {
        assert_eq!(Shard::parse("2/4"), Ok(Shard { index: 2, count: 4 }));
        assert_eq!(Shard::parse("1/1").unwrap().to_string(), "1/1");
        for (bad, says) in [
            ("0/4", "shards are numbered from 1"),
            ("5/4", "expected a shard K in 1..=4"),
            ("1/0", "expected a shard count N"),
            ("2", "expected K/N"),
            ("a/4", "K `a`"),
            ("1/-3", "N `-3`"),
            ("1/2000000", "expected a shard count N in 1..=1000000"),
        ] {
            let err = Shard::parse(bad).unwrap_err();
            assert!(err.contains(says), "{bad}: {err}");
        }
    }

    #[test]
    fn kubernetes_index_is_zero_based() {
        let s = |i: &str| Shard::from_env(3, env(&[("JOB_COMPLETION_INDEX", i)]));
        assert_eq!(s("0"), Ok(Shard { index: 1, count: 3 }));
        assert_eq!(s("2"), Ok(Shard { index: 3, count: 3 }));
        let err = s("3").unwrap_err();
        assert!(
            err.contains("gives shard 4") && err.contains("1..=3"),
            "{err}"
        );
        assert!(s("x")
            .unwrap_err()
            .contains("$JOB_COMPLETION_INDEX, got `x`"));
    }

    #[test]
    fn slurm_task_ids_are_offset_by_the_arrays_minimum_and_step() {
        let slurm = |id: &str, min: &str, step: &str, n: &str| {
            Shard::from_env(
                4,
                env(&[
                    ("SLURM_ARRAY_TASK_ID", id),
                    ("SLURM_ARRAY_TASK_MIN", min),
                    ("SLURM_ARRAY_TASK_STEP", step),
                    ("SLURM_ARRAY_TASK_COUNT", n),
                ]),
            )
        };
        // --array=0-3 and --array=1-4 both give shards 1..=4.
        for id in 0..4 {
            assert_eq!(slurm(&id.to_string(), "0", "1", "4").unwrap().index, id + 1);
            assert_eq!(
                slurm(&(id + 1).to_string(), "1", "1", "4").unwrap().index,
                id + 1
            );
            // --array=10-16:2
            assert_eq!(
                slurm(&(10 + 2 * id).to_string(), "10", "2", "4")
                    .unwrap()
                    .index,
                id + 1
            );
        }
        assert!(slurm("2", "0", "1", "3")
            .unwrap_err()
            .contains("the Slurm array has 3 tasks"));
        assert!(slurm("11", "10", "2", "4")
            .unwrap_err()
            .contains("not min + j·step"));
        assert!(slurm("4", "0", "1", "4")
            .unwrap_err()
            .contains("gives shard 5"));
        // Without MIN and STEP (not set by hand-made environments): the id is 0-based.
        assert_eq!(
            Shard::from_env(2, env(&[("SLURM_ARRAY_TASK_ID", "1")])),
            Ok(Shard { index: 2, count: 2 })
        );
    }

    #[test]
    fn no_scheduler_or_two_is_an_error() {
        assert!(Shard::from_env(0, env(&[("JOB_COMPLETION_INDEX", "0")]))
            .unwrap_err()
            .starts_with("--shards 0: expected a shard count N in 1..="));
        assert!(Shard::from_env(2, env(&[]))
            .unwrap_err()
            .contains("neither $JOB_COMPLETION_INDEX"));
        assert!(Shard::from_env(
            2,
            env(&[("JOB_COMPLETION_INDEX", "0"), ("SLURM_ARRAY_TASK_ID", "0")])
        )
        .unwrap_err()
        .contains("both"));
    }

    #[test]
    fn assignment_is_by_sorted_key_rank() {
        // Ranks: a=0, b=1, c=2, d=3.
        assert_eq!(assign(["d", "a", "c", "b", "a"], 2), [2, 1, 1, 2, 1]);
        assert_eq!(assign(["d", "a", "c", "b"], 3), [1, 1, 3, 2]);
        assert_eq!(assign(["x", "y"], 1), [1, 1]);
    }
}
