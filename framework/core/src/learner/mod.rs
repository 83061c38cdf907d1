//! The learner contract (method §6). A learner is a plugin crate under `plugins/` that registers
//! a [`LearnerPlugin`]; the plugin checks a method's `params` and builds a [`Learner`].
//!
//! A learner
//! - **declares what it needs** ([`Learner::needs`]: an environment of its own to step,
//!   transitions, side columns, a kind of label) and what it can be scored by
//!   ([`Learner::metrics`]), so that validation rejects a recipe that cannot serve it before any
//!   work;
//! - **trains from one context** ([`TrainContext`]: the data, the loss, the seed, the
//!   environment when it asked for one, a progress sink);
//! - **returns** ([`Trained`]) its policy (where it has one: the runner evaluates it by return),
//!   its **target model** (the network USN trains, which `usn study` inspects), per-epoch
//!   metrics with fields of its own, and scores of its own (e.g. CIL's command accuracy).

mod epoch;
mod training_set;

pub use epoch::{EpochAccumulator, EpochMetrics};
pub use training_set::{LabelKind, SideTable, TrainingSet};

use crate::env::EnvBuilder;
use crate::loss::ActionLoss;
use crate::model::TargetModel;
use crate::params::ParamError;
use crate::policy::Policy;
use std::collections::BTreeMap;

/// The metric every learner with a policy can be scored by: the mean return of its policy over
/// the recipe's evaluation episodes (computed by the runner, method §6).
pub const RETURN: &str = "return";

/// What a learner needs from a recipe, checked at validation.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Needs {
    /// It steps environments of its own while training (online imitation: GAIL's rollouts);
    /// it then receives [`TrainContext::env`].
    pub environment: bool,
    /// It reads transitions ([`TrainingSet::next_states`], [`TrainingSet::terminated`]):
    /// offline RL's TD targets.
    pub transitions: bool,
    /// Side columns it reads by name ([`TrainingSet::side`]): measurements, continuous
    /// action targets.
    pub side_columns: Vec<String>,
    /// The kind of label it trains on; `None`: either.
    pub labels: Option<LabelKind>,
}

/// What a demonstration source offers, matched against a learner's [`Needs`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Offer {
    /// Whether an environment can be built for the learner.
    pub environment: bool,
    /// Whether the data has transitions.
    pub transitions: bool,
    /// The side columns it has.
    pub side_columns: Vec<String>,
    /// What its labels are.
    pub labels: LabelKind,
}

impl Needs {
    /// Every need that `offer` does not meet, as a sentence each (empty: all met).
    pub fn unmet(&self, offer: &Offer) -> Vec<String> {
        let mut out = Vec::new();
        if self.environment && !offer.environment {
            out.push("it steps an environment of its own, and this recipe has none".to_string());
        }
        if self.transitions && !offer.transitions {
            out.push(
                "it needs transitions (next states and termination flags), which these \
                 demonstrations do not have"
                    .to_string(),
            );
        }
        let missing: Vec<&String> = self
            .side_columns
            .iter()
            .filter(|c| !offer.side_columns.contains(c))
            .collect();
        if !missing.is_empty() {
            out.push(format!(
                "it reads the side columns {missing:?}; the demonstrations have {:?}",
                offer.side_columns
            ));
        }
        if let Some(kind) = self.labels {
            if kind != offer.labels {
                out.push(format!(
                    "it trains on {} labels; the demonstrations' labels are {}",
                    kind.name(),
                    offer.labels.name()
                ));
            }
        }
        out
    }
}

/// Where a learner reports how far training has come (the runner shows it with the trial).
pub trait Progress: Sync {
    /// `done` of `total` units (epochs, updates, environment steps) of the current trial.
    fn update(&self, done: u64, total: u64);
}

/// A [`Progress`] that shows nothing.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoProgress;

impl Progress for NoProgress {
    fn update(&self, _done: u64, _total: u64) {}
}

/// Everything one training run receives.
#[derive(Clone, Copy)]
pub struct TrainContext<'a> {
    /// The demonstrations with their (noisy) labels.
    pub data: &'a TrainingSet<'a>,
    /// The loss the target model is trained with (CE, GCE or USN).
    pub loss: &'a ActionLoss,
    /// Every random choice of the run is derived from it.
    pub seed: u64,
    /// Builds fresh instances of the recipe's environment; `Some` when the learner's
    /// [`Needs::environment`] is set. A learner must never read its rewards into anything it
    /// trains on unless its method says so (method §1: imitation learners use no reward).
    pub env: Option<&'a EnvBuilder>,
    /// Where to report progress.
    pub progress: &'a dyn Progress,
}

impl<'a> TrainContext<'a> {
    /// A context without environment or progress (offline learners, tests).
    pub fn new(data: &'a TrainingSet<'a>, loss: &'a ActionLoss, seed: u64) -> Self {
        Self {
            data,
            loss,
            seed,
            env: None,
            progress: &NoProgress,
        }
    }

    /// The environment, for a learner that declared [`Needs::environment`].
    pub fn env(&self) -> anyhow::Result<&'a EnvBuilder> {
        self.env.ok_or_else(|| {
            anyhow::anyhow!("this learner needs an environment, and none was given to it")
        })
    }
}

/// What training produced.
#[derive(Default)]
pub struct Trained {
    /// The policy to evaluate by return (greedy, method §6), where the learner has one.
    pub policy: Option<Box<dyn Policy>>,
    /// The target model USN trained (what `usn study` inspects).
    pub target: Option<Box<dyn TargetModel>>,
    /// One entry per epoch (or per logging interval).
    pub epochs: Vec<EpochMetrics>,
    /// Scores of the learner's own, by metric name (e.g. `accuracy`); the runner adds
    /// [`RETURN`] when there is a policy.
    pub scores: BTreeMap<String, f64>,
}

/// A configured learner, ready to train.
pub trait Learner: Send + Sync {
    /// What it needs from a recipe (default: nothing beyond labelled states).
    fn needs(&self) -> Needs {
        Needs::default()
    }
    /// Whether its target model has dropout (MC dropout needs it).
    fn target_has_dropout(&self) -> bool;
    /// The key of its `params` that sets the target model's dropout, for hints (default
    /// `dropout`; GAIL's target is its discriminator: `disc_dropout`).
    fn dropout_key(&self) -> &'static str {
        "dropout"
    }
    /// The metrics it can be scored by: [`RETURN`] (the default) when it returns a policy,
    /// and the names of the scores it reports itself.
    fn metrics(&self) -> Vec<String> {
        vec![RETURN.to_string()]
    }
    /// Whether it trains through a [`crate::loss::LossSession`] (from
    /// `ctx.loss.session(ctx.data)`, calling `start_epoch` at every epoch): losses that need
    /// one ([`ActionLoss::needs_session`]: a windowed or per-epoch estimator, the small-loss
    /// or oracle selection) are refused at validation for learners that do not (default
    /// `false`).
    fn uses_loss_session(&self) -> bool {
        false
    }
    /// Whether the recipe's loss trains one of its networks (default `true`). A learner whose
    /// networks have objectives of their own only (e.g. RIL_CO's classifiers) says `false`,
    /// and validation then accepts only `loss = "ce"` for it (the loss is not used).
    fn trains_with_loss(&self) -> bool {
        true
    }
    /// Train; every random choice is derived from `ctx.seed`.
    fn train(&self, ctx: &TrainContext<'_>) -> anyhow::Result<Trained>;
}

/// A learner plugin: builds a [`Learner`] from the recipe's `params` table, rejecting
/// unknown keys and out-of-range values before any work.
pub trait LearnerPlugin: Send + Sync {
    /// The name recipes use (`learner = "bc"`).
    fn name(&self) -> &str;
    /// One line for `usn list`.
    fn summary(&self) -> &str;
    /// Check `params` and build the learner; the error names the key at fault.
    fn build(&self, params: &toml::Table) -> Result<Box<dyn Learner>, ParamError>;
}
