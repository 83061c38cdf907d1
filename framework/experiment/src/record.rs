//! What is recorded about one trial (one line of `trials.jsonl`).

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use usn_core::learner::{EpochMetrics, RETURN};

fn default_metric() -> String {
    RETURN.to_string()
}

/// Whether a trial finished.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// Trained and evaluated.
    Ok,
    /// Failed with `error`; it is run again when the recipe is re-run.
    Failed,
}

/// One trial: a (noise, ε, method, seed) cell of the recipe and its outcome.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialRecord {
    /// Hash of everything that determines the trial's result (resume matches on it).
    pub key: String,
    /// The recipe's `experiment.name`.
    #[serde(default)]
    pub experiment: String,
    /// The noise entry's label.
    pub noise: String,
    /// Position of the noise entry in the recipe (orders reports).
    #[serde(default)]
    pub noise_index: usize,
    /// The noise rate ε.
    pub epsilon: f64,
    /// The method's name.
    pub method: String,
    /// Position of the method in the recipe (orders reports).
    #[serde(default)]
    pub method_index: usize,
    /// The method's loss: `ce`, `gce`, `usn` or a noisy-label baseline (`sce`, `bootstrap`,
    /// `label-smoothing`, `forward`); reports compare USN methods with the others.
    #[serde(default)]
    pub loss: String,
    /// The labels the method trained on when they are a reference's (`clean`,
    /// `oracle-drop`); absent for the noisy labels.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub labels: Option<String>,
    /// The trial seed.
    pub seed: u64,
    /// Outcome.
    pub status: Status,
    /// The error of a failed trial.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub error: Option<String>,
    /// Realised flip rate of the noisy labels.
    #[serde(default)]
    pub flip_rate: f64,
    /// The noise instance's realised counts, `noise_counts[p][q]`: samples with clean label
    /// `p` and noisy label `q` (absent in records from before it was recorded).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub noise_counts: Vec<Vec<u64>>,
    /// The argmax-corrupted share of the noise instance (method §9): the fraction of samples
    /// whose noisy-label distribution's mode is a wrong action; absent where not computed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub argmax_corrupted: Option<f64>,
    /// Its standard error when estimated from draws (a plugin); absent when exact.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub argmax_corrupted_se: Option<f64>,
    /// Mean evaluation return.
    #[serde(default)]
    pub return_mean: f64,
    /// Standard deviation (n − 1) of the evaluation returns.
    #[serde(default)]
    pub return_std: f64,
    /// Return of each evaluation episode.
    #[serde(default)]
    pub returns: Vec<f64>,
    /// The metric the recipe scores methods by (`[evaluation] metric`; `return` in records
    /// written before metrics were named).
    #[serde(default = "default_metric")]
    pub metric: String,
    /// The trial's value of `metric` (`None` for a failed trial; filled from `return_mean` by
    /// [`TrialRecord::upgrade`] in records written before metrics were named).
    #[serde(default)]
    pub score: Option<f64>,
    /// Every score the trial has, by metric name (`return` when its learner has a policy, and
    /// the learner's own).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub scores: BTreeMap<String, f64>,
    /// Per-epoch training metrics.
    #[serde(default)]
    pub epochs: Vec<EpochMetrics>,
    /// Wall-clock seconds the trial took (the only field that varies between identical runs).
    #[serde(default)]
    pub seconds: f64,
}

impl TrialRecord {
    /// Bring a record written by an older version to the current form: a finished trial from
    /// before metrics were named is scored by its mean return.
    pub fn upgrade(&mut self) {
        if self.status == Status::Ok && self.score.is_none() && self.metric == RETURN {
            self.score = Some(self.return_mean);
            self.scores.insert(RETURN.to_string(), self.return_mean);
        }
    }
}
