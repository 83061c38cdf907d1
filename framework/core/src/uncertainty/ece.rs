//! Expected calibration error (Guo et al. 2017), the default estimator (method §3): 15
//! equal-width bins on `conf_i = max_k p_ik`, bin `b` holding `conf ∈ ((b−1)/15, b/15]`;
//! `ECE = Σ_b (n_b/B)·|acc_b − conf_b|` with `acc_b` the fraction of the bin whose argmax is
//! the label and `conf_b` its mean confidence. Computable on a [`Scope`] other than the batch.

use super::{EstimatorBatch, Scope, UncertaintyEstimator};
use crate::model::TargetModel;

/// ECE with a number of equal-width bins (15 by default).
#[derive(Debug, Clone, Copy)]
pub struct Ece {
    /// Number of bins.
    pub bins: usize,
    /// Where it is computed ([`Scope::Batch`], method §3, by default).
    pub scope: Scope,
}

impl Default for Ece {
    fn default() -> Self {
        Self {
            bins: 15,
            scope: Scope::Batch,
        }
    }
}

impl Ece {
    /// The 0-based bin of a confidence: `b` such that `conf ∈ (b/bins, (b+1)/bins]`.
    pub fn bin_of(&self, conf: f64) -> usize {
        let b = (conf * self.bins as f64).ceil() as usize;
        b.clamp(1, self.bins) - 1
    }
}

impl UncertaintyEstimator for Ece {
    fn name(&self) -> &str {
        "ece"
    }

    fn scope(&self) -> Scope {
        self.scope
    }

    fn raw_estimate(&self, batch: &EstimatorBatch<'_>, _model: &dyn TargetModel) -> f64 {
        let mut count = vec![0usize; self.bins];
        let mut correct = vec![0usize; self.bins];
        let mut conf_sum = vec![0f64; self.bins];
        for i in 0..batch.samples.len() {
            let row = batch.row(i);
            let pred = crate::nn::argmax(row);
            let conf = f64::from(row[pred]);
            let b = self.bin_of(conf);
            count[b] += 1;
            correct[b] += usize::from(pred == batch.samples.labels[i] as usize);
            conf_sum[b] += conf;
        }
        let n = batch.samples.len() as f64;
        (0..self.bins)
            .filter(|&b| count[b] > 0)
            .map(|b| {
                let nb = count[b] as f64;
                (nb / n) * (correct[b] as f64 / nb - conf_sum[b] / nb).abs()
            })
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_support::unused;
    use super::*;
    use crate::batch::Labelled;
    use crate::obs::ObsSlice;

    #[test]
    fn six_sample_known_answer() {
        // conf (argmax):  0.9 (0) 0.95 (0) | 0.58 (1) 0.62 (1) 0.64 (0) | 0.5 (0, a tie → 0)
        let probs = [
            0.9, 0.1, //
            0.95, 0.05, //
            0.42, 0.58, //
            0.38, 0.62, //
            0.64, 0.36, //
            0.5, 0.5,
        ];
        let labels = [0, 1, 1, 0, 0, 0];
        // Bins (of 15): 0.9 → 14th, 0.95 → 15th, 0.58 → 9th, 0.62/0.64 → 10th, 0.5 → 8th.
        let e = Ece::default();
        assert_eq!(
            [0.9, 0.95, 0.58, 0.62, 0.64, 0.5].map(|c| e.bin_of(c)),
            [13, 14, 8, 9, 9, 7]
        );
        // bin 13: acc 1, conf 0.9 → 0.1;  bin 14: acc 0, conf 0.95 → 0.95;
        // bin 8: acc 1, conf 0.58 → 0.42;   bin 9: acc 1/2, conf 0.63 → 0.13 (×2);
        // bin 7: acc 1, conf 0.5 → 0.5.
        let expected = (0.1 + 0.95 + 0.42 + 2.0 * 0.13 + 0.5) / 6.0;
        let batch = EstimatorBatch {
            samples: Labelled {
                states: ObsSlice::f32(&[], 0),
                labels: &labels,
                num_classes: 2,
            },
            probs: &probs,
        };
        let got = e.estimate(&batch, &unused(2));
        assert!((got - expected).abs() < 1e-6, "{got} vs {expected}");
    }

    #[test]
    fn bins_are_closed_on_the_right() {
        let e = Ece {
            bins: 4,
            ..Ece::default()
        };
        assert_eq!(e.bin_of(0.25), 0);
        assert_eq!(e.bin_of(0.2500001), 1);
        assert_eq!(e.bin_of(1.0), 3);
    }

    #[test]
    fn perfectly_calibrated_confident_batch_is_clamped_to_the_minimum() {
        let probs = [1.0, 0.0, 0.0, 1.0];
        let batch = EstimatorBatch {
            samples: Labelled {
                states: ObsSlice::f32(&[], 0),
                labels: &[0, 1],
                num_classes: 2,
            },
            probs: &probs,
        };
        assert_eq!(
            Ece::default().estimate(&batch, &unused(2)),
            super::super::U_MIN
        );
    }
}
