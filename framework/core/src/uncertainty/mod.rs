//! Uncertainty estimators (SPEC §3): a batch of the target model's probabilities (and for
//! MC dropout, stochastic forward passes) → one scalar `U`, clamped into `[1e-6, 1 − 1e-6]`.

pub mod ece;
pub mod entropy;
pub mod max_prob;
pub mod mc_dropout;

pub use ece::Ece;
pub use entropy::Entropy;
pub use max_prob::MaxProb;
pub use mc_dropout::McDropout;

use crate::batch::Labelled;
use crate::model::TargetModel;

/// The lower and upper clamp of every estimate (SPEC §3).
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

    /// A model that must not be called.
    pub fn unused(num_actions: usize) -> FixedModel {
        FixedModel {
            num_actions,
            passes: vec![vec![]],
            calls: Default::default(),
        }
    }
}
