//! Learners: train a policy from a demonstration set with a chosen action loss (SPEC §6).
//! Each learner is a plugin crate under `plugins/` that registers a [`LearnerPlugin`].

use crate::expert::Policy;
use crate::loss::{ActionLoss, StepDiagnostics};
use crate::model::TargetModel;

/// The data a learner trains on: states with noisy labels (and the clean labels when known,
/// only for diagnostics — a learner must never train on them).
#[derive(Debug, Clone, Copy)]
pub struct TrainingSet<'a> {
    /// States, row-major `n × state_dim`.
    pub states: &'a [f32],
    /// Next states, row-major `n × state_dim` (for learners that use transitions).
    pub next_states: &'a [f32],
    /// Episode-end flags.
    pub dones: &'a [bool],
    /// Length of a state.
    pub state_dim: usize,
    /// The state's shape (`[state_dim]`, or `[c, h, w]` for images; its product is
    /// `state_dim`).
    pub state_shape: &'a [usize],
    /// Number of actions.
    pub num_actions: usize,
    /// The (noisy) action labels.
    pub labels: &'a [u32],
    /// The clean labels, for USN's selection precision only.
    pub clean_labels: Option<&'a [u32]>,
}

impl TrainingSet<'_> {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.labels.len()
    }

    /// Whether the set is empty.
    pub fn is_empty(&self) -> bool {
        self.labels.is_empty()
    }
}

/// Metrics of one training epoch (means over its steps).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EpochMetrics {
    /// 1-based epoch number.
    pub epoch: usize,
    /// Mean loss.
    pub loss: f64,
    /// Mean positive loss `L_pos`.
    pub l_pos: f64,
    /// USN: mean `U`.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub u: Option<f64>,
    /// USN: mean `B_N / B`.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub selected_frac: Option<f64>,
    /// USN: mean `L_neg` over the selected samples.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub l_neg: Option<f64>,
    /// USN: mean selection precision (steps where it is defined).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub precision: Option<f64>,
}

/// Averages [`StepDiagnostics`] over an epoch.
#[derive(Debug, Default)]
pub struct EpochAccumulator {
    steps: usize,
    loss: f64,
    l_pos: f64,
    usn_steps: usize,
    u: f64,
    selected_frac: f64,
    l_neg: f64,
    precision_steps: usize,
    precision: f64,
}

impl EpochAccumulator {
    /// Add one step.
    pub fn add(&mut self, d: &StepDiagnostics) {
        self.steps += 1;
        self.loss += d.loss;
        self.l_pos += d.mean_l_pos;
        if let Some(u) = &d.usn {
            self.usn_steps += 1;
            self.u += u.u;
            self.selected_frac += u.selected as f64 / u.batch as f64;
            self.l_neg += u.mean_l_neg;
            if let Some(p) = u.precision {
                self.precision_steps += 1;
                self.precision += p;
            }
        }
    }

    /// The epoch's means.
    pub fn finish(&self, epoch: usize) -> EpochMetrics {
        let per = |x: f64, n: usize| (n > 0).then(|| x / n as f64);
        EpochMetrics {
            epoch,
            loss: self.loss / self.steps.max(1) as f64,
            l_pos: self.l_pos / self.steps.max(1) as f64,
            u: per(self.u, self.usn_steps),
            selected_frac: per(self.selected_frac, self.usn_steps),
            l_neg: per(self.l_neg, self.usn_steps),
            precision: per(self.precision, self.precision_steps),
        }
    }
}

/// A trained policy and how training went.
pub struct Trained {
    /// The greedy policy to evaluate.
    pub policy: Box<dyn Policy>,
    /// One entry per epoch.
    pub epochs: Vec<EpochMetrics>,
}

/// A configured learner, ready to train.
pub trait Learner: Send + Sync {
    /// Whether its target model has dropout (MC dropout needs it).
    fn target_has_dropout(&self) -> bool;
    /// Train on `data` with `loss`; every random choice is derived from `seed`.
    fn train(
        &self,
        data: &TrainingSet<'_>,
        loss: &ActionLoss,
        seed: u64,
    ) -> anyhow::Result<Trained>;
    /// Train and return the target model itself (for the correlation study, SPEC §8).
    fn train_target(
        &self,
        _data: &TrainingSet<'_>,
        _loss: &ActionLoss,
        _seed: u64,
    ) -> anyhow::Result<Box<dyn TargetModel>> {
        anyhow::bail!("this learner does not expose its target model")
    }
}

/// A learner plugin: builds a [`Learner`] from the recipe's `params` table, rejecting
/// unknown keys and out-of-range values before any work.
pub trait LearnerPlugin: Send + Sync {
    /// The name recipes use (`learner = "bc"`).
    fn name(&self) -> &str;
    /// One line for `usn list`.
    fn summary(&self) -> &str;
    /// Check `params` and build the learner; the error says which key is wrong and why.
    fn build(&self, params: &toml::Table) -> Result<Box<dyn Learner>, String>;
}
