//! MaxProb (method §3): the batch mean of `1 − max_k p_ik`.

use super::{EstimatorBatch, UncertaintyEstimator};
use crate::model::TargetModel;

/// One minus the mean top-class probability.
#[derive(Debug, Clone, Copy, Default)]
pub struct MaxProb;

impl UncertaintyEstimator for MaxProb {
    fn name(&self) -> &str {
        "max-prob"
    }

    fn raw_estimate(&self, batch: &EstimatorBatch<'_>, _model: &dyn TargetModel) -> f64 {
        let total: f64 = (0..batch.samples.len())
            .map(|i| 1.0 - f64::from(batch.row(i).iter().copied().fold(f32::MIN, f32::max)))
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
        let probs = [0.7, 0.2, 0.1, 0.3, 0.3, 0.4];
        let batch = EstimatorBatch {
            samples: Labelled {
                states: ObsSlice::f32(&[], 0),
                labels: &[0, 0],
                num_classes: 3,
            },
            probs: &probs,
        };
        let got = MaxProb.estimate(&batch, &unused(3));
        assert!((got - (0.3 + 0.6) / 2.0).abs() < 1e-6, "{got}");
    }
}
