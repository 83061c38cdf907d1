//! MC dropout (Gal & Ghahramani 2016; method §3): `T` stochastic forward passes with dropout
//! active; `U` = 4 × the mean over batch and actions of the variance across passes of
//! `p_t(a|s)` (a probability's variance is at most 1/4), then clamped.

use super::{EstimatorBatch, UncertaintyEstimator};
use crate::model::TargetModel;

/// MC-dropout variance with `passes` stochastic forward passes (10 by default).
#[derive(Debug, Clone, Copy, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct McDropout {
    /// Number of stochastic passes `T` (≥ 2).
    #[serde(default = "default_passes")]
    pub passes: usize,
}

fn default_passes() -> usize {
    10
}

impl Default for McDropout {
    fn default() -> Self {
        Self {
            passes: default_passes(),
        }
    }
}

impl UncertaintyEstimator for McDropout {
    fn name(&self) -> &str {
        "mc-dropout"
    }

    fn needs_dropout(&self) -> bool {
        true
    }

    fn raw_estimate(&self, batch: &EstimatorBatch<'_>, model: &dyn TargetModel) -> f64 {
        let n = batch.samples.len();
        let cells = n * batch.samples.num_classes;
        let mut sum = vec![0f64; cells];
        let mut sum_sq = vec![0f64; cells];
        for _ in 0..self.passes {
            let p = model
                .stochastic_probs(&batch.samples.states.rows(0..batch.samples.states.len()), n);
            for ((s, q), &v) in sum.iter_mut().zip(&mut sum_sq).zip(&p) {
                *s += f64::from(v);
                *q += f64::from(v) * f64::from(v);
            }
        }
        let t = self.passes as f64;
        // Population variance across passes (divide by T), as torch.var(unbiased=False).
        let var_total: f64 = sum
            .iter()
            .zip(&sum_sq)
            .map(|(s, q)| (q / t - (s / t).powi(2)).max(0.0))
            .sum();
        4.0 * var_total / cells as f64
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_support::FixedModel;
    use super::*;
    use crate::batch::Labelled;

    #[test]
    fn known_answer_from_fixed_passes() {
        // One sample, two actions, passes [1,0] and [0,1]: variance 1/4 per cell → U = 1
        // before clamping. A second sample constant across passes adds variance 0.
        let model = FixedModel {
            num_actions: 2,
            passes: vec![vec![1.0, 0.0, 0.5, 0.5], vec![0.0, 1.0, 0.5, 0.5]],
            calls: Default::default(),
        };
        let batch = EstimatorBatch {
            samples: Labelled {
                states: crate::obs::ObsSlice::f32(&[0.0, 0.0], 1),
                labels: &[0, 0],
                num_classes: 2,
            },
            probs: &[0.5, 0.5, 0.5, 0.5],
        };
        let est = McDropout { passes: 2 };
        assert!((est.raw_estimate(&batch, &model) - 0.5).abs() < 1e-12);
        assert_eq!(model.calls.get(), 2);
    }
}
