//! Debiased (squared) calibration error (Kumar, Liang & Ma, "Verified uncertainty
//! calibration", NeurIPS 2019, §5; the reliability-term correction of Bröcker 2012,
//! "Estimating reliability and resolution of probability forecasts through decomposition of
//! the empirical score"). Exactly:
//!
//! ```text
//! bins: M equal-mass bins of the samples sorted by conf_i = max_k p_ik (super::ece_mass),
//!       M = min(bins, ⌊n/2⌋) so that every bin holds n_b ≥ 2 samples (bins = 15 by default);
//! U   = Σ_b (n_b/n) · [ (acc_b − conf_b)² − acc_b·(1 − acc_b)/(n_b − 1) ]
//! ```
//!
//! with `acc_b` the fraction of bin `b` whose argmax is the label and `conf_b` its mean
//! confidence. The plug-in `(acc_b − conf_b)²` overestimates the squared gap by the variance
//! of `acc_b`, `a_b(1 − a_b)/n_b` (`a_b` its expectation); `acc_b(1 − acc_b)/(n_b − 1)` is an
//! unbiased estimate of that variance, so given the bins `U` is an unbiased estimate of the
//! binned squared calibration error `Σ_b (n_b/n)(a_b − conf_b)²`: about 0 for a calibrated
//! model at any batch size, where the plug-in ECE of a mini-batch of 64 is ≈ 0.1.
//!
//! **Units.** `U` is a *squared* gap (a model over-confident by 0.1 everywhere scores ≈ 0.01),
//! not the L1 ECE of method §3. It can be negative (a calibrated model, by chance); the trait
//! clamps it into `[1e-6, 1 − 1e-6]` like every estimate. With `n < 2` it is 0.

use super::ece_mass::{bin_stats, equal_mass_bins, sorted_top_labels, TopLabel};
use super::{EstimatorBatch, Scope, UncertaintyEstimator};
use crate::model::TargetModel;

/// The debiased squared calibration error over equal-mass bins, on the given [`Scope`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EceDebiased {
    /// The number of bins `M` asked for (at most `⌊n/2⌋` are used).
    pub bins: usize,
    /// Where it is computed.
    pub scope: Scope,
}

impl Default for EceDebiased {
    fn default() -> Self {
        Self {
            bins: 15,
            scope: Scope::Batch,
        }
    }
}

/// The formula of the module documentation on samples sorted by confidence.
pub fn debiased_squared_ce(samples: &[TopLabel], bins: usize) -> f64 {
    let n = samples.len();
    equal_mass_bins(n, bins.min(n / 2))
        .iter()
        .map(|r| {
            let (nb, acc, conf) = bin_stats(&samples[r.clone()]);
            nb / n as f64 * ((acc - conf).powi(2) - acc * (1.0 - acc) / (nb - 1.0))
        })
        .sum()
}

impl UncertaintyEstimator for EceDebiased {
    fn name(&self) -> &str {
        "ece-debiased"
    }

    fn scope(&self) -> Scope {
        self.scope
    }

    fn raw_estimate(&self, batch: &EstimatorBatch<'_>, _model: &dyn TargetModel) -> f64 {
        debiased_squared_ce(&sorted_top_labels(batch), self.bins)
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_support::{batch, six_samples, unused};
    use super::*;

    #[test]
    fn six_sample_known_answer() {
        // Sorted conf (correct): 0.5 (1), 0.58 (1), 0.62 (0), 0.64 (1), 0.9 (1), 0.95 (0).
        // 3 bins of 2 (⌊6/2⌋ = 3 even if 15 are asked for):
        //   {0.5, 0.58}: acc 1, conf 0.54: 0.46² − 0 = 0.2116
        //   {0.62, 0.64}: acc 0.5, conf 0.63: 0.13² − 0.25/1 = −0.2331
        //   {0.9, 0.95}: acc 0.5, conf 0.925: 0.425² − 0.25 = −0.069375
        let want = (0.2116 - 0.2331 - 0.069375) / 3.0;
        let (probs, labels) = six_samples();
        let b = batch(&probs, &labels, 2);
        let got = EceDebiased::default().raw_estimate(&b, &unused(2));
        assert!((got - want).abs() < 1e-6, "{got} vs {want}");
        // Negative: clamped to the minimum.
        assert_eq!(
            EceDebiased::default().estimate(&b, &unused(2)),
            super::super::U_MIN
        );
        // 2 bins of 3: {0.5, 0.58, 0.62}: acc 2/3, conf 1.7/3: (0.1)² − (2/9)/2;
        // {0.64, 0.9, 0.95}: acc 2/3, conf 0.83: (0.16333…)² − (2/9)/2.
        let d2 = 2.49 / 3.0 - 2.0 / 3.0;
        let want = 0.5 * (0.01 - 1.0 / 9.0) + 0.5 * (d2 * d2 - 1.0 / 9.0);
        let got = EceDebiased {
            bins: 2,
            scope: Scope::Batch,
        }
        .raw_estimate(&b, &unused(2));
        assert!((got - want).abs() < 1e-6, "{got} vs {want}");
    }

    #[test]
    fn a_confidently_wrong_model_scores_its_squared_gap() {
        // conf 0.9 everywhere, every label wrong: acc 0 in each bin, no variance: 0.81.
        let probs = [0.9f32, 0.1].repeat(8);
        let labels = [1u32; 8];
        let b = batch(&probs, &labels, 2);
        let got = EceDebiased::default().estimate(&b, &unused(2));
        assert!((got - 0.81).abs() < 1e-6, "{got}");
    }
}
