//! A loss's per-trial state. Some losses need more than one mini-batch: an estimator on a
//! running window of batches or on the whole training set once per epoch
//! ([`crate::uncertainty::Scope`]), the small-loss rule's forget-rate schedule (the epoch) and
//! the oracle rule's flip rate (the training set). A learner that opts in
//! ([`crate::learner::Learner::uses_loss_session`]) gets a [`LossSession`] from
//! [`ActionLoss::session`] once per trial, calls [`LossSession::start_epoch`] at the start of
//! every epoch and [`LossSession::batch_loss`] instead of [`ActionLoss::batch_loss`]:
//!
//! ```ignore
//! let mut session = ctx.loss.session(ctx.data);
//! for epoch in 1..=epochs {
//!     session.start_epoch(epoch, &model);
//!     for batch in batches {
//!         let (loss, diag) = session.batch_loss(model.forward_taped(..), &batch, &model, &mut rng);
//!         // … backward, step, accumulate diag …
//!     }
//! }
//! ```
//!
//! Forward correction with `transition = "anchors"` (method §10) trains with CE for its
//! warm-up epochs, then estimates `T` at the start of the next epoch from the model's
//! probabilities on the whole training set; without a training set (the stateless call) it
//! stays CE.
//!
//! For a loss that needs no session ([`ActionLoss::needs_session`] false: CE, GCE, the
//! noisy-label baselines of method §10 but anchored forward correction, USN with
//! the paper's, or the suspected-noisy, rule and a batch-scoped estimator) the session's
//! `batch_loss` is [`ActionLoss::batch_loss`], bit for bit. [`ActionLoss::batch_loss`] itself
//! runs a throw-away session without a training set or epoch: a window holds the current
//! batch alone and an epoch scope falls back to the batch; the small-loss schedule is taken
//! as finished; the oracle's flip rate is that of the batch. Recipe validation keeps methods
//! whose loss needs a session away from learners that do not keep one.

use super::{ActionLoss, LossBatch, StepDiagnostics};
use crate::batch::Labelled;
use crate::learner::TrainingSet;
use crate::model::TargetModel;
use crate::nn::Logits;
use crate::obs::ObsSlice;
use crate::rng::Rng;
use crate::uncertainty::{EstimatorBatch, Scope};
use std::collections::VecDeque;

/// Samples per forward pass when the whole training set is estimated.
const EPOCH_CHUNK: usize = 4096;

/// A loss's state across one training run (see the module documentation).
pub struct LossSession<'a> {
    loss: &'a ActionLoss,
    data: Option<&'a TrainingSet<'a>>,
    epoch: Option<usize>,
    epoch_u: Option<f64>,
    window: VecDeque<(Vec<f32>, Vec<u32>)>,
    flip_rate: Option<f64>,
    /// Forward correction with `transition = "anchors"`: the loss with the estimated `T`,
    /// once estimated.
    anchored: Option<ActionLoss>,
}

impl ActionLoss {
    /// A session for one training run on `data`.
    pub fn session<'a>(&'a self, data: &'a TrainingSet<'a>) -> LossSession<'a> {
        let flip_rate = data
            .clean_labels
            .map(|clean| flip_fraction(data.samples.labels, clean));
        LossSession {
            loss: self,
            data: Some(data),
            epoch: None,
            epoch_u: None,
            window: VecDeque::new(),
            flip_rate,
            anchored: None,
        }
    }

    /// Whether the loss needs a [`LossSession`]: its estimator's scope is not the batch, or
    /// its selection rule needs the epoch or the training set.
    pub fn needs_session(&self) -> bool {
        match self {
            Self::Baseline(b) => b.anchor_warmup().is_some(),
            Self::Positive(_) => false,
            Self::Usn { config, estimator } => {
                estimator.scope() != Scope::Batch || config.selection.needs_session()
            }
        }
    }

    /// A session without a training set (what [`ActionLoss::batch_loss`] uses).
    pub(crate) fn transient(&self) -> LossSession<'_> {
        LossSession {
            loss: self,
            data: None,
            epoch: None,
            epoch_u: None,
            window: VecDeque::new(),
            flip_rate: None,
            anchored: None,
        }
    }
}

fn flip_fraction(noisy: &[u32], clean: &[u32]) -> f64 {
    let flipped = noisy.iter().zip(clean).filter(|(a, b)| a != b).count();
    flipped as f64 / noisy.len().max(1) as f64
}

impl LossSession<'_> {
    /// The loss this session serves.
    pub fn loss(&self) -> &ActionLoss {
        self.loss
    }

    /// The current 1-based epoch (`None` before the first [`LossSession::start_epoch`]).
    pub fn epoch(&self) -> Option<usize> {
        self.epoch
    }

    /// Start epoch `epoch` (1-based) with the model as it is now: advances the small-loss
    /// schedule and, for an estimator with [`Scope::Epoch`], computes `U` on the whole
    /// training set (dropout off, noisy labels), used by every step of the epoch.
    pub fn start_epoch(&mut self, epoch: usize, model: &dyn TargetModel) {
        self.epoch = Some(epoch);
        self.epoch_u = None;
        if let ActionLoss::Baseline(b) = self.loss {
            if let (Some(warmup), None) = (b.anchor_warmup(), &self.anchored) {
                if epoch > warmup {
                    self.anchored = self.anchor_estimate(model);
                }
            }
        }
        if let ActionLoss::Usn { estimator, .. } = self.loss {
            if estimator.scope() == Scope::Epoch {
                self.epoch_u = self.whole_set_estimate(model);
            }
        }
    }

    /// The transition matrix estimated from anchors with `model` on the whole training set
    /// (dropout off), as forward correction with it; `None` without a training set.
    ///
    /// # Panics
    /// If the model's probabilities give no valid matrix (non-finite values: training
    /// diverged).
    fn anchor_estimate(&self, model: &dyn TargetModel) -> Option<ActionLoss> {
        let data = self.data.filter(|d| !d.is_empty())?;
        let s = data.samples;
        let mut probs = Vec::with_capacity(s.len() * s.num_classes);
        for start in (0..s.len()).step_by(EPOCH_CHUNK) {
            let n = EPOCH_CHUNK.min(s.len() - start);
            probs.extend(model.probs(&s.states.rows(start..start + n), n));
        }
        let t = super::TransitionMatrix::from_anchors(&probs, s.num_classes)
            .unwrap_or_else(|e| panic!("forward correction's anchors: {e:#}"));
        Some(ActionLoss::Baseline(super::BaselineLoss::Forward(
            super::Forward::known(t),
        )))
    }

    /// The transition matrix forward correction with `transition = "anchors"` estimated, once
    /// it has (a diagnostic).
    pub fn estimated_transition(&self) -> Option<&super::TransitionMatrix> {
        match &self.anchored {
            Some(ActionLoss::Baseline(super::BaselineLoss::Forward(super::Forward {
                transition: super::Transition::Known(t),
            }))) => Some(t),
            _ => None,
        }
    }

    /// `U` on the whole training set, if the session has one.
    fn whole_set_estimate(&self, model: &dyn TargetModel) -> Option<f64> {
        let ActionLoss::Usn { estimator, .. } = self.loss else {
            return None;
        };
        let data = self.data.filter(|d| !d.is_empty())?;
        let s = data.samples;
        let mut probs = Vec::with_capacity(s.len() * s.num_classes);
        for start in (0..s.len()).step_by(EPOCH_CHUNK) {
            let n = EPOCH_CHUNK.min(s.len() - start);
            probs.extend(model.probs(&s.states.rows(start..start + n), n));
        }
        Some(estimator.estimate(
            &EstimatorBatch {
                samples: s,
                probs: &probs,
            },
            model,
        ))
    }

    /// The loss of one mini-batch from the target model's logits, and its diagnostics: as
    /// [`ActionLoss::batch_loss`], with `U` on the estimator's scope and the selection rule's
    /// epoch and flip rate from this session.
    pub fn batch_loss(
        &mut self,
        logits: Logits,
        batch: &LossBatch<'_>,
        model: &dyn TargetModel,
        rng: &mut Rng,
    ) -> (crate::nn::Loss, StepDiagnostics) {
        let loss = self.loss;
        let (config, estimator) = match loss {
            ActionLoss::Usn { config, estimator } => (config, estimator),
            ActionLoss::Baseline(b) => {
                return match (b.anchor_warmup(), &self.anchored) {
                    // Before the anchors' estimate (or without a training set): CE.
                    (Some(_), None) => loss.positive_step(logits, batch),
                    (Some(_), Some(anchored @ ActionLoss::Baseline(fwd))) => {
                        anchored.baseline_step(fwd, logits, batch)
                    }
                    _ => loss.baseline_step(b, logits, batch),
                };
            }
            ActionLoss::Positive(_) => return loss.positive_step(logits, batch),
        };
        let (graph, fork) =
            loss.positive_graph(logits, batch, config.selection.excludes_positive());
        let eb = EstimatorBatch {
            samples: batch.samples,
            probs: graph.probs(),
        };
        let u = match estimator.scope() {
            Scope::Batch => estimator.estimate(&eb, model),
            Scope::Window { batches } => {
                self.window
                    .push_back((graph.probs().to_vec(), batch.samples.labels.to_vec()));
                while self.window.len() > batches.max(1) {
                    self.window.pop_front();
                }
                let probs: Vec<f32> = self.window.iter().flat_map(|(p, _)| p.clone()).collect();
                let labels: Vec<u32> = self.window.iter().flat_map(|(_, l)| l.clone()).collect();
                let pooled = EstimatorBatch {
                    samples: Labelled {
                        states: ObsSlice::f32(&[], 0),
                        labels: &labels,
                        num_classes: batch.samples.num_classes,
                    },
                    probs: &probs,
                };
                estimator.estimate(&pooled, model)
            }
            Scope::Epoch => {
                if self.epoch_u.is_none() {
                    self.epoch_u = self.whole_set_estimate(model);
                }
                match self.epoch_u {
                    Some(u) => u,
                    None => estimator.estimate(&eb, model),
                }
            }
        };
        let oracle = self.flip_rate.or_else(|| {
            batch
                .clean_labels
                .map(|clean| flip_fraction(batch.samples.labels, clean))
        });
        let count = config
            .selection
            .count(graph.batch_size(), u, self.epoch, oracle);
        loss.usn_step(config, graph, fork, batch, u, count, rng)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::loss::selection::{NegativeLabel, Selection};
    use crate::loss::{usn, UsnConfig};
    use crate::nn::{Network, PositiveKind};
    use crate::uncertainty::{Ece, EceMass, MaxProb, UncertaintyEstimator};
    use std::sync::Arc;

    const K: usize = 4;

    fn states(n: usize, phase: f32) -> Vec<f32> {
        (0..n * 3)
            .map(|i| (i as f32 * 0.37 + phase).sin())
            .collect()
    }

    fn usn_loss(estimator: Arc<dyn UncertaintyEstimator>, config: UsnConfig) -> ActionLoss {
        ActionLoss::Usn { config, estimator }
    }

    fn loss_batch<'a>(s: &'a [f32], labels: &'a [u32], clean: Option<&'a [u32]>) -> LossBatch<'a> {
        LossBatch {
            samples: Labelled {
                states: ObsSlice::f32(s, 3),
                labels,
                num_classes: K,
            },
            clean_labels: clean,
        }
    }

    fn labels(n: usize, shift: u32) -> Vec<u32> {
        (0..n as u32).map(|i| (i * 7 + shift) % K as u32).collect()
    }

    /// With the paper's rule and a batch-scoped estimator the session is the stateless loss,
    /// bit for bit (same value, diagnostics and generator state).
    #[test]
    fn a_batch_scoped_session_is_the_stateless_loss() {
        let mlp = Network::new(&[3, 8, K], 0.0, 5);
        let (s, l) = (states(16, 0.0), labels(16, 1));
        let clean = labels(16, 2);
        let set = TrainingSet::labelled(&s, &[3], K, &l, Some(&clean));
        let loss = usn_loss(Arc::new(Ece::default()), UsnConfig::default());
        assert!(!loss.needs_session());
        let b = loss_batch(&s, &l, Some(&clean));
        let (mut r1, mut r2) = (crate::rng::rng_from(3), crate::rng::rng_from(3));
        let (_, d1) = loss.batch_loss(mlp.forward_taped(&s, 16, false), &b, &mlp, &mut r1);
        let mut session = loss.session(&set);
        session.start_epoch(1, &mlp);
        let (_, d2) = session.batch_loss(mlp.forward_taped(&s, 16, false), &b, &mlp, &mut r2);
        assert_eq!(d1, d2);
        assert_eq!(
            rand::Rng::gen::<u64>(&mut r1),
            rand::Rng::gen::<u64>(&mut r2)
        );
    }

    /// A window pools the last K batches' probabilities and labels; an epoch scope estimates
    /// on the whole training set at `start_epoch`.
    #[test]
    fn window_and_epoch_scopes_estimate_on_what_they_say() {
        let mlp = Network::new(&[3, 8, K], 0.0, 6);
        let batches: Vec<(Vec<f32>, Vec<u32>)> = (0..3)
            .map(|b| (states(8, b as f32), labels(8, b)))
            .collect();
        let window = EceMass {
            bins: 5,
            scope: Scope::Window { batches: 2 },
        };
        let loss = usn_loss(Arc::new(window), UsnConfig::default());
        assert!(loss.needs_session());
        let all_s: Vec<f32> = batches.iter().flat_map(|(s, _)| s.clone()).collect();
        let all_l: Vec<u32> = batches.iter().flat_map(|(_, l)| l.clone()).collect();
        let set = TrainingSet::labelled(&all_s, &[3], K, &all_l, None);
        let mut session = loss.session(&set);
        session.start_epoch(1, &mlp);
        let mut rng = crate::rng::rng_from(1);
        let mut us = Vec::new();
        for (s, l) in &batches {
            let (_, d) = session.batch_loss(
                mlp.forward_taped(s, 8, false),
                &loss_batch(s, l, None),
                &mlp,
                &mut rng,
            );
            us.push(d.usn.unwrap().u);
        }
        let plain = EceMass {
            bins: 5,
            scope: Scope::Batch,
        };
        let est = |s: &[f32], l: &[u32]| {
            let p = mlp.probs(s, l.len());
            plain.estimate(
                &EstimatorBatch {
                    samples: Labelled {
                        states: ObsSlice::f32(&[], 0),
                        labels: l,
                        num_classes: K,
                    },
                    probs: &p,
                },
                &mlp,
            )
        };
        assert!((us[0] - est(&batches[0].0, &batches[0].1)).abs() < 1e-9);
        // Batches 1 and 2 pooled (batch 0 has left the window).
        assert!(
            (us[2] - est(&all_s[24..], &all_l[8..])).abs() < 1e-9,
            "{us:?}"
        );
        assert!(
            (us[1] - est(&all_s[..48], &all_l[..16])).abs() < 1e-9,
            "{us:?}"
        );
        // The stateless call sees a window of one batch.
        let (s, l) = &batches[2];
        let (_, d) = loss.batch_loss(
            mlp.forward_taped(s, 8, false),
            &loss_batch(s, l, None),
            &mlp,
            &mut rng,
        );
        assert!((d.usn.unwrap().u - est(s, l)).abs() < 1e-9);

        let epoch = usn_loss(
            Arc::new(Ece {
                bins: 15,
                scope: Scope::Epoch,
            }),
            UsnConfig::default(),
        );
        let mut session = epoch.session(&set);
        session.start_epoch(1, &mlp);
        let p = mlp.probs(&all_s, 24);
        let whole = Ece::default().estimate(
            &EstimatorBatch {
                samples: set.samples,
                probs: &p,
            },
            &mlp,
        );
        for (s, l) in &batches {
            let (_, d) = session.batch_loss(
                mlp.forward_taped(s, 8, false),
                &loss_batch(s, l, None),
                &mlp,
                &mut rng,
            );
            assert!((d.usn.unwrap().u - whole).abs() < 1e-9);
        }
    }

    /// Rules that take the selected samples out of the positive term: the loss is
    /// `(Σ_{i∉I_N} L_pos,i + λ Σ_{i∈I_N} L_neg,i)/B`, its gradient agrees with finite
    /// differences, and `observed` pushes the observed label itself down.
    #[test]
    fn excluding_rules_drop_the_selected_samples_from_the_positive_term() {
        let mlp = Network::new(&[3, 6, K], 0.0, 9);
        let s = states(10, 0.3);
        let l = labels(10, 0);
        let mut clean = l.clone();
        for i in [1, 4, 7] {
            clean[i] = (clean[i] + 1) % K as u32;
        }
        for positive in [PositiveKind::Ce, PositiveKind::Gce { q: 0.7 }] {
            let config = UsnConfig {
                positive,
                lambda_neg: 1.5,
                alpha: 0.1,
                selection: Selection::Oracle,
                negative: NegativeLabel::Observed,
            };
            let loss = usn_loss(Arc::new(MaxProb), config);
            let b = loss_batch(&s, &l, Some(&clean));
            let value_at = |m: &Network| {
                let mut rng = crate::rng::rng_from(0);
                loss.batch_loss(m.forward_taped(&s, 10, false), &b, m, &mut rng)
            };
            let (value, diag) = value_at(&mlp);
            let d = diag.usn.unwrap();
            // ε̂ of the batch = 3/10 → B_N = 3.
            assert_eq!(d.selected, 3);
            let logits = mlp.logits(&s, 10, false);
            let probs = crate::nn::softmax_rows(&logits, K);
            let l_pos: Vec<f32> = (0..10)
                .map(|i| match positive {
                    PositiveKind::Ce => {
                        super::super::positive::cross_entropy(&logits[i * K..(i + 1) * K], l[i])
                    }
                    PositiveKind::Gce { q } => super::super::positive::generalized_cross_entropy(
                        &logits[i * K..(i + 1) * K],
                        l[i],
                        f64::from(q),
                    ),
                } as f32)
                .collect();
            let sel = usn::select_largest(&l_pos, 3);
            let kept: f64 = (0..10)
                .filter(|i| !sel.contains(i))
                .map(|i| f64::from(l_pos[i]))
                .sum();
            let neg: f64 = sel
                .iter()
                .map(|&i| usn::negative_loss(&probs[i * K..(i + 1) * K], l[i], 0.1))
                .sum();
            let want = (kept + 1.5 * neg) / 10.0;
            assert!((diag.loss - want).abs() < 1e-5, "{} vs {want}", diag.loss);
            let hits = sel.iter().filter(|&&i| clean[i] != l[i]).count() as f64;
            assert_eq!(d.precision, Some(hits / 3.0));
            assert_eq!(d.recall, Some(hits / 3.0));
            // Gradient against finite differences of the loss value.
            let grads = value.backward();
            let analytic = grads.network(&mlp)[0].clone();
            let base = mlp.named_parameters();
            let h = 1e-2f32;
            for idx in 0..6 {
                let at = |delta: f32| {
                    let mut m = mlp.clone();
                    let mut values: Vec<Vec<f32>> =
                        base.iter().map(|(_, _, v)| v.clone()).collect();
                    values[0][idx] += delta;
                    m.set_parameters(values);
                    value_at(&m).1.loss
                };
                let numeric = (at(h) - at(-h)) / (2.0 * f64::from(h));
                assert!(
                    (numeric - f64::from(analytic[idx])).abs() < 2e-3,
                    "{positive:?} w[{idx}]: {numeric} vs {}",
                    analytic[idx]
                );
            }
        }
    }

    /// The oracle's rate is the training set's realised flip rate; the small-loss schedule
    /// follows the session's epoch.
    #[test]
    fn oracle_and_small_loss_take_their_rates_from_the_session() {
        let mlp = Network::new(&[3, 6, K], 0.0, 2);
        let s = states(20, 0.0);
        let l = labels(20, 0);
        let mut clean = l.clone();
        for c in clean.iter_mut().take(5) {
            *c = (*c + 1) % K as u32; // 5 of 20 flipped: ε̂ = 0.25
        }
        let set = TrainingSet::labelled(&s, &[3], K, &l, Some(&clean));
        let oracle = usn_loss(
            Arc::new(MaxProb),
            UsnConfig {
                selection: Selection::Oracle,
                ..UsnConfig::default()
            },
        );
        let mut rng = crate::rng::rng_from(0);
        // A batch of the 10 last samples has no flipped label: the stateless call (ε̂ of the
        // batch = 0) selects none, the session (ε̂ = 0.25 of the set) ⌊10·0.25⌋ = 2.
        let b = loss_batch(&s[30..], &l[10..], Some(&clean[10..]));
        let (_, d) = oracle.batch_loss(mlp.forward_taped(&s[30..], 10, false), &b, &mlp, &mut rng);
        assert_eq!(d.usn.unwrap().selected, 0);
        let mut session = oracle.session(&set);
        session.start_epoch(1, &mlp);
        let (_, d) = session.batch_loss(mlp.forward_taped(&s[30..], 10, false), &b, &mlp, &mut rng);
        assert_eq!(d.usn.unwrap().selected, 2);
        assert_eq!(d.usn.unwrap().recall, None);

        let small = usn_loss(
            Arc::new(MaxProb),
            UsnConfig {
                selection: Selection::SmallLoss { forget_epochs: 4 },
                lambda_neg: 0.0,
                ..UsnConfig::default()
            },
        );
        let b = loss_batch(&s, &l, Some(&clean));
        let mut session = small.session(&set);
        let mut counts = Vec::new();
        for epoch in [1, 2, 4, 8] {
            session.start_epoch(epoch, &mlp);
            let (_, d) = session.batch_loss(mlp.forward_taped(&s, 20, false), &b, &mlp, &mut rng);
            let d = d.usn.unwrap();
            counts.push((
                d.selected,
                Selection::SmallLoss { forget_epochs: 4 }.count(20, d.u, Some(epoch), None),
            ));
        }
        assert!(counts.iter().all(|(a, b)| a == b), "{counts:?}");
        assert!(
            counts[0].0 < counts[3].0,
            "the forget rate ramps up: {counts:?}"
        );
    }
}
