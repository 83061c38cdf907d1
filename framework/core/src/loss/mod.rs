//! Action losses (method §4–§5): CE, GCE and USN, as one [`ActionLoss`] a learner applies to
//! its target model's logits without knowing how the loss is made.

mod exclude;
pub mod positive;
pub mod selection;
mod session;
pub mod usn;

pub use crate::nn::PositiveKind;
pub use selection::{NegativeLabel, Selection};
pub use session::LossSession;
pub use usn::UsnConfig;

use crate::batch::Labelled;
use crate::model::TargetModel;
use crate::nn::{Logits, Loss, LossGraph};
use crate::rng::Rng;
use crate::uncertainty::UncertaintyEstimator;
use std::sync::Arc;

/// The losses a recipe's method can name (`loss = "ce" | "gce" | "usn"`): the one place that
/// owns their names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum LossKind {
    /// Softmax cross-entropy (method §5).
    Ce,
    /// Generalised cross-entropy (method §5).
    Gce,
    /// USN (method §4): a positive loss plus soft negative learning.
    Usn,
}

impl LossKind {
    /// Every kind, in the order `usn list` shows them.
    pub const ALL: [LossKind; 3] = [Self::Ce, Self::Gce, Self::Usn];
    /// The positive losses USN can be built on (`positive = ...`).
    pub const POSITIVE: [LossKind; 2] = [Self::Ce, Self::Gce];

    /// The name recipes and trial records use.
    pub fn name(self) -> &'static str {
        match self {
            Self::Ce => "ce",
            Self::Gce => "gce",
            Self::Usn => "usn",
        }
    }

    /// The kind called `name`.
    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == name)
    }

    /// One line for `usn list`.
    pub fn summary(self) -> &'static str {
        match self {
            Self::Ce => "softmax cross-entropy (method §5)",
            Self::Gce => "generalised cross-entropy (1 − p_a^q)/q, q = 0.7 (method §5)",
            Self::Usn => {
                "USN: positive loss + soft negative learning on the B·(1−U) largest losses (method §4)"
            }
        }
    }

    /// `` `a`, `b` or `c` `` for messages.
    pub fn list(kinds: &[LossKind]) -> String {
        let names: Vec<String> = kinds.iter().map(|k| format!("`{}`", k.name())).collect();
        match names.split_last() {
            None => String::new(),
            Some((last, [])) => last.clone(),
            Some((last, rest)) => format!("{} or {last}", rest.join(", ")),
        }
    }
}

impl std::fmt::Display for LossKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The loss a learner trains its target model with.
#[derive(Clone)]
pub enum ActionLoss {
    /// A plain positive loss (CE or GCE) on the noisy labels.
    Positive(PositiveKind),
    /// USN (method §4): positive loss + soft negative learning on the `B·(1 − U)`
    /// largest-loss samples, `U` from the estimator (or as `config.selection` says,
    /// [`selection`]).
    Usn {
        /// λ_neg, α, the positive loss, the selection rule and the complementary label.
        config: UsnConfig,
        /// The uncertainty estimator giving `U`.
        estimator: Arc<dyn UncertaintyEstimator>,
    },
}

impl std::fmt::Debug for ActionLoss {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Positive(k) => write!(f, "Positive({k:?})"),
            Self::Usn { config, estimator } => write!(f, "Usn({config:?}, {})", estimator.name()),
        }
    }
}

/// One mini-batch as the loss sees it.
#[derive(Debug, Clone, Copy)]
pub struct LossBatch<'a> {
    /// States (for estimators that run the model again) and the (noisy) labels the model is
    /// trained on.
    pub samples: Labelled<'a>,
    /// The clean labels, when known (synthetic benchmarks), for USN's selection precision.
    pub clean_labels: Option<&'a [u32]>,
}

/// What one step's loss reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepDiagnostics {
    /// The loss value.
    pub loss: f64,
    /// Mean positive loss over the batch.
    pub mean_l_pos: f64,
    /// USN's extra diagnostics (absent for CE and GCE).
    pub usn: Option<usn::UsnDiagnostics>,
}

impl ActionLoss {
    /// The positive loss part.
    pub fn positive(&self) -> PositiveKind {
        match self {
            Self::Positive(k) => *k,
            Self::Usn { config, .. } => config.positive,
        }
    }

    /// The estimator, for USN.
    pub fn estimator(&self) -> Option<&dyn UncertaintyEstimator> {
        match self {
            Self::Positive(_) => None,
            Self::Usn { estimator, .. } => Some(estimator.as_ref()),
        }
    }

    /// The loss of one mini-batch from the target model's logits, and its diagnostics.
    /// `rng` draws USN's complementary actions (fresh at every step, method §4.6).
    ///
    /// Stateless: a loss that [needs a session](ActionLoss::needs_session) gets the fallbacks
    /// of a throw-away [`LossSession`] (see its module documentation); learners that keep a
    /// session call [`LossSession::batch_loss`] instead.
    pub fn batch_loss(
        &self,
        logits: Logits,
        batch: &LossBatch<'_>,
        model: &dyn TargetModel,
        rng: &mut Rng,
    ) -> (Loss, StepDiagnostics) {
        self.transient().batch_loss(logits, batch, model, rng)
    }

    /// CE or GCE alone.
    fn positive_step(&self, logits: Logits, batch: &LossBatch<'_>) -> (Loss, StepDiagnostics) {
        let graph = LossGraph::new(logits, batch.samples.labels, self.positive());
        let mean_l_pos = mean(graph.per_sample_positive());
        let loss = graph.finish(None);
        let diag = loss_with(&loss, mean_l_pos, None);
        (loss, diag)
    }

    /// The positive term's graph, and a second handle on the logits when selected samples
    /// are to leave the positive term.
    fn positive_graph(
        &self,
        logits: Logits,
        batch: &LossBatch<'_>,
        excludes: bool,
    ) -> (LossGraph, Option<Logits>) {
        let (logits, fork) = if excludes {
            let (a, b) = logits.fork();
            (a, Some(b))
        } else {
            (logits, None)
        };
        (
            LossGraph::new(logits, batch.samples.labels, self.positive()),
            fork,
        )
    }

    /// USN's step once `U` and `B_N` are known (method §4.5–§4.8, with the selection rule and
    /// the choice of complementary label of `config`).
    #[allow(clippy::too_many_arguments)]
    fn usn_step(
        &self,
        config: &UsnConfig,
        graph: LossGraph,
        fork: Option<Logits>,
        batch: &LossBatch<'_>,
        u: f64,
        count: usize,
        rng: &mut Rng,
    ) -> (Loss, StepDiagnostics) {
        let mean_l_pos = mean(graph.per_sample_positive());
        let (selected, targets, mut diag) =
            usn::negative_targets(config, u, count, &graph, batch, rng);
        let correction = fork.map(|logits| {
            exclude::positive_correction(
                logits,
                graph.probs(),
                graph.per_sample_positive(),
                batch.samples.labels,
                &selected,
                config.positive,
            )
        });
        let loss = graph.finish(Some((&targets, config.lambda_neg)));
        if diag.selected > 0 {
            diag.mean_l_neg = loss.negative_sum() / diag.selected as f64;
        }
        let loss = match correction {
            Some(c) => loss + c,
            None => loss,
        };
        let diag = loss_with(&loss, mean_l_pos, Some(diag));
        (loss, diag)
    }
}

fn loss_with(loss: &Loss, mean_l_pos: f64, usn: Option<usn::UsnDiagnostics>) -> StepDiagnostics {
    StepDiagnostics {
        loss: loss.value(),
        mean_l_pos,
        usn,
    }
}

fn mean(v: &[f32]) -> f64 {
    v.iter().map(|&x| f64::from(x)).sum::<f64>() / v.len().max(1) as f64
}
