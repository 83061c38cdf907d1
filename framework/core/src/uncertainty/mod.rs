//! Uncertainty estimators (method §3): a batch of the target model's probabilities (and for
//! MC dropout, stochastic forward passes) → one scalar `U`, clamped into `[1e-6, 1 − 1e-6]`.
//! Beyond method §3, the ECE family: ECE with equal-mass bins ([`EceMass`]), ECE_sweep
//! ([`EceSweep`]) and the debiased squared calibration error ([`EceDebiased`]), each (and
//! [`Ece`]) computable on a mini-batch, a running window of mini-batches or the whole training
//! set once per epoch ([`Scope`]).

pub mod ece;
pub mod ece_debiased;
pub mod ece_mass;
pub mod ece_sweep;
pub mod entropy;
pub mod max_prob;
pub mod mc_dropout;
pub mod scope;

pub use ece::Ece;
pub use ece_debiased::EceDebiased;
pub use ece_mass::EceMass;
pub use ece_sweep::EceSweep;
pub use entropy::Entropy;
pub use max_prob::MaxProb;
pub use mc_dropout::McDropout;
pub use scope::{EceParams, Scope};

use crate::batch::Labelled;
use crate::model::TargetModel;

/// The lower and upper clamp of every estimate (method §3).
pub const U_MIN: f64 = 1e-6;
/// See [`U_MIN`].
pub const U_MAX: f64 = 1.0 - 1e-6;

/// One mini-batch as an estimator sees it.
#[derive(Debug, Clone, Copy)]
pub struct EstimatorBatch<'a> {
    /// The batch's states (for estimators that run the model again) and (noisy) labels.
    pub samples: Labelled<'a>,
    /// The target model's softmax output, row-major `B × |A|`.
    pub probs: &'a [f32],
}

impl EstimatorBatch<'_> {
    /// Row `i` of the probabilities.
    pub fn row(&self, i: usize) -> &[f32] {
        let k = self.samples.num_classes;
        &self.probs[i * k..(i + 1) * k]
    }
}

/// Estimates the target model's uncertainty on a batch.
pub trait UncertaintyEstimator: Send + Sync {
    /// The estimator's name (as in recipes).
    fn name(&self) -> &str;
    /// Whether it needs a model with dropout (MC dropout).
    fn needs_dropout(&self) -> bool {
        false
    }
    /// Where the estimate is computed ([`Scope::Batch`] unless the estimator says otherwise):
    /// the loss session ([`crate::loss::LossSession`]) pools a window of batches or computes
    /// the estimate once per epoch on the whole training set and hands it to
    /// [`UncertaintyEstimator::estimate`] as one batch.
    fn scope(&self) -> Scope {
        Scope::Batch
    }
    /// The estimate before clamping.
    fn raw_estimate(&self, batch: &EstimatorBatch<'_>, model: &dyn TargetModel) -> f64;
    /// `U`, clamped into `[U_MIN, U_MAX]`.
    fn estimate(&self, batch: &EstimatorBatch<'_>, model: &dyn TargetModel) -> f64 {
        let u = self.raw_estimate(batch, model);
        if u.is_nan() {
            U_MAX
        } else {
            u.clamp(U_MIN, U_MAX)
        }
    }
}

#[cfg(test)]
mod calibrated_tests;

#[cfg(test)]
pub(crate) mod test_support {
    //! A fixed "model" that returns given probabilities, for estimator tests.
    use crate::model::TargetModel;

    /// Returns `passes[t]` on the t-th stochastic call (cycling) and `mean` otherwise.
    pub struct FixedModel {
        pub num_actions: usize,
        pub passes: Vec<Vec<f32>>,
        pub calls: std::cell::Cell<usize>,
    }

    impl TargetModel for FixedModel {
        fn num_actions(&self) -> usize {
            self.num_actions
        }
        fn has_dropout(&self) -> bool {
            true
        }
        fn batch_logits(&self, _: &[f32], _: usize) -> Vec<f32> {
            self.passes[0].iter().map(|p| p.ln()).collect()
        }
        fn stochastic_probs(&self, _: &[f32], _: usize) -> Vec<f32> {
            let t = self.calls.get();
            self.calls.set(t + 1);
            self.passes[t % self.passes.len()].clone()
        }
    }

    /// A batch of given probabilities and labels (no states).
    pub fn batch<'a>(
        probs: &'a [f32],
        labels: &'a [u32],
        num_classes: usize,
    ) -> super::EstimatorBatch<'a> {
        super::EstimatorBatch {
            samples: crate::batch::Labelled {
                states: crate::obs::ObsSlice::empty(0),
                labels,
                num_classes,
            },
            probs,
        }
    }

    /// ece.rs's six-sample known answer: conf (argmax, label) 0.9 (0, 0), 0.95 (0, 1),
    /// 0.58 (1, 1), 0.62 (1, 0), 0.64 (0, 0), 0.5 (0 by the tie, 0).
    pub fn six_samples() -> (Vec<f32>, Vec<u32>) {
        (
            vec![
                0.9, 0.1, 0.95, 0.05, 0.42, 0.58, 0.38, 0.62, 0.64, 0.36, 0.5, 0.5,
            ],
            vec![0, 1, 1, 0, 0, 0],
        )
    }

    /// A model that must not be called.
    pub fn unused(num_actions: usize) -> FixedModel {
        FixedModel {
            num_actions,
            passes: vec![vec![]],
            calls: Default::default(),
        }
    }
}
