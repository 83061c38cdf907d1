//! Normalised predictive entropy (method §3): the batch mean of `H(p_i) / ln|A|`.

use super::{EstimatorBatch, UncertaintyEstimator};
use crate::model::TargetModel;
use crate::nn::arith::ln;

/// Mean normalised entropy of the predicted distribution.
#[derive(Debug, Clone, Copy, Default)]
pub struct Entropy;

impl UncertaintyEstimator for Entropy {
    fn name(&self) -> &str {
        "entropy"
    }

    fn raw_estimate(&self, batch: &EstimatorBatch<'_>, _model: &dyn TargetModel) -> f64 {
        let norm = ln(batch.samples.num_classes as f64);
        let total: f64 = (0..batch.samples.len())
            .map(|i| {
                let h: f64 = batch
                    .row(i)
                    .iter()
                    .map(|&p| f64::from(p))
                    .filter(|&p| p > 0.0)
                    .map(|p| -p * ln(p))
                    .sum();
                h / norm
            })
            .sum();
        total / batch.samples.len() as f64
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_support::unused;
    use super::*;
    use crate::batch::Labelled;
    use crate::obs::ObsSlice;

    #[test]
    fn known_answer() {
        // Uniform row → 1; one-hot row → 0; [0.5, 0.25, 0.25, 0] → 1.5 ln2 / ln4 = 0.75.
        let probs = [
            0.25, 0.25, 0.25, 0.25, 0.0, 1.0, 0.0, 0.0, 0.5, 0.25, 0.25, 0.0,
        ];
        let batch = EstimatorBatch {
            samples: Labelled {
                states: ObsSlice::f32(&[], 0),
                labels: &[0, 1, 2],
                num_classes: 4,
            },
            probs: &probs,
        };
        let got = Entropy.estimate(&batch, &unused(4));
        assert!((got - (1.0 + 0.0 + 0.75) / 3.0).abs() < 1e-6, "{got}");
    }
}
