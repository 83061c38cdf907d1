//! Action losses (method §4–§5, §10): CE, GCE, USN and the noisy-label baselines (SCE,
//! bootstrapping, label smoothing, forward correction), as one [`ActionLoss`] a learner
//! applies to its target model's logits without knowing how the loss is made.

pub mod baseline;
pub mod bootstrap;
mod exclude;
pub mod forward;
pub mod label_smoothing;
pub mod positive;
pub mod sce;
pub mod selection;
mod session;
pub mod usn;

pub use crate::nn::PositiveKind;
pub use baseline::BaselineLoss;
pub use bootstrap::{Bootstrap, BootstrapMode};
pub use forward::{Forward, Transition, TransitionMatrix};
pub use label_smoothing::LabelSmoothing;
pub use sce::Sce;
pub use selection::{NegativeLabel, Selection};
pub use session::LossSession;
pub use usn::UsnConfig;

use crate::batch::Labelled;
use crate::model::TargetModel;
use crate::nn::{Logits, Loss, LossGraph};
use crate::noise::NoiseModel;
use crate::rng::Rng;
use crate::uncertainty::UncertaintyEstimator;
use std::sync::Arc;

/// The losses a recipe's method can name (`loss = "ce" | "gce" | "usn" | "sce" | "bootstrap" |
/// "label-smoothing" | "forward"`): the one place that owns their names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum LossKind {
    /// Softmax cross-entropy (method §5).
    Ce,
    /// Generalised cross-entropy (method §5).
    Gce,
    /// USN (method §4): a positive loss plus soft negative learning.
    Usn,
    /// Symmetric cross-entropy (method §10).
    Sce,
    /// Soft or hard bootstrapping (method §10).
    Bootstrap,
    /// Label smoothing (method §10).
    LabelSmoothing,
    /// Forward loss correction (method §10).
    Forward,
}

impl LossKind {
    /// Every kind, in the order `usn list` shows them.
    pub const ALL: [LossKind; 7] = [
        Self::Ce,
        Self::Gce,
        Self::Usn,
        Self::Sce,
        Self::Bootstrap,
        Self::LabelSmoothing,
        Self::Forward,
    ];
    /// The noisy-label baselines of method §10 ([`ActionLoss::Baseline`]).
    pub const BASELINES: [LossKind; 4] = [
        Self::Sce,
        Self::Bootstrap,
        Self::LabelSmoothing,
        Self::Forward,
    ];
    /// The positive losses USN can be built on (`positive = ...`).
    pub const POSITIVE: [LossKind; 2] = [Self::Ce, Self::Gce];

    /// The name recipes and trial records use.
    pub fn name(self) -> &'static str {
        match self {
            Self::Ce => "ce",
            Self::Gce => "gce",
            Self::Usn => "usn",
            Self::Sce => "sce",
            Self::Bootstrap => "bootstrap",
            Self::LabelSmoothing => "label-smoothing",
            Self::Forward => "forward",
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
            Self::Sce => "symmetric cross-entropy α·CE + β·RCE, ln 0 clipped to A (method §10)",
            Self::Bootstrap => {
                "bootstrapping: CE against β·label + (1−β)·prediction, soft or hard (method §10)"
            }
            Self::LabelSmoothing => "CE against (1 − ε_ls)·label + ε_ls/|A| (method §10)",
            Self::Forward => {
                "forward correction: CE of Tᵀp against the noisy label, T the noise model's (method §10)"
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
    /// A noisy-label baseline (method §10): SCE, bootstrapping, label smoothing or forward
    /// correction, on the noisy labels.
    Baseline(BaselineLoss),
}

impl std::fmt::Debug for ActionLoss {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Positive(k) => write!(f, "Positive({k:?})"),
            Self::Usn { config, estimator } => write!(f, "Usn({config:?}, {})", estimator.name()),
            Self::Baseline(b) => write!(f, "Baseline({b:?})"),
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
    /// The positive loss part: CE or GCE, USN's positive loss, and CE for a noisy-label
    /// baseline (which has no positive part of its own; CE is what it departs from).
    pub fn positive(&self) -> PositiveKind {
        match self {
            Self::Positive(k) => *k,
            Self::Usn { config, .. } => config.positive,
            Self::Baseline(_) => PositiveKind::Ce,
        }
    }

    /// The estimator, for USN.
    pub fn estimator(&self) -> Option<&dyn UncertaintyEstimator> {
        match self {
            Self::Positive(_) | Self::Baseline(_) => None,
            Self::Usn { estimator, .. } => Some(estimator.as_ref()),
        }
    }

    /// Whether the loss needs the trial's noise model to be complete: forward correction
    /// with `transition = "noise-model"` ([`ActionLoss::with_noise_model`]).
    pub fn needs_noise_model(&self) -> bool {
        matches!(
            self,
            Self::Baseline(BaselineLoss::Forward(Forward {
                transition: Transition::NoiseModel
            }))
        )
    }

    /// The loss for labels known to be clean, such as GAIL's agent pairs (labelled by the
    /// agent's own actions, method §6): forward correction models the demonstrations' label
    /// noise, so on clean labels it is CE (`T = I`); every other loss is itself.
    pub fn on_clean_labels(&self) -> std::borrow::Cow<'_, ActionLoss> {
        match self {
            Self::Baseline(BaselineLoss::Forward(_)) => {
                std::borrow::Cow::Owned(Self::Positive(PositiveKind::Ce))
            }
            _ => std::borrow::Cow::Borrowed(self),
        }
    }

    /// The loss one trial trains with, given the trial's noise model, its ε and `|A|`: forward
    /// correction with `transition = "noise-model"` gets the model's own matrix
    /// ([`NoiseModel::expected_transition`]); every other loss is returned as it is.
    ///
    /// # Errors
    /// If the loss needs the matrix and the model states none (state-dependent noise,
    /// WebAssembly plugins, inverse-dynamics commands), or states an invalid one.
    pub fn with_noise_model(
        &self,
        model: &dyn NoiseModel,
        epsilon: f64,
        num_classes: usize,
    ) -> anyhow::Result<ActionLoss> {
        if !self.needs_noise_model() {
            return Ok(self.clone());
        }
        let rows = model
            .expected_transition(num_classes, epsilon)
            .ok_or_else(|| {
                anyhow::anyhow!(
                    "forward correction with `transition = \"noise-model\"` needs the noise \
                     model's transition matrix, and noise model `{}` states none (its flips \
                     are not one state-independent matrix)",
                    model.name()
                )
            })?;
        let t = TransitionMatrix::new(&rows).map_err(|e| {
            e.context(format!(
                "noise model `{}`'s transition matrix at ε = {epsilon}",
                model.name()
            ))
        })?;
        Ok(Self::Baseline(BaselineLoss::Forward(Forward::known(t))))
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

    /// A noisy-label baseline's step (method §10): `mean_l_pos` is the mean of its own
    /// per-sample loss.
    fn baseline_step(
        &self,
        loss: &BaselineLoss,
        logits: Logits,
        batch: &LossBatch<'_>,
    ) -> (Loss, StepDiagnostics) {
        let (loss, per_sample) = loss.batch(logits, batch.samples.labels);
        let mean_l_pos = per_sample.iter().sum::<f64>() / per_sample.len().max(1) as f64;
        let diag = loss_with(&loss, mean_l_pos, None);
        (loss, diag)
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
