//! ECE_sweep (Roelofs et al., "Mitigating bias in calibration error estimation", AISTATS
//! 2022): the equal-mass ECE ([`super::ece_mass`]) with the **largest number of bins `b*` that
//! keeps the binned accuracy monotone** in confidence. The sweep tries `b = 1, 2, …, n` equal-mass
//! bins in turn and stops at the first `b` whose bin accuracies `acc_1, …, acc_b` (bins in
//! increasing confidence) are not non-decreasing (`acc_{j+1} ≥ acc_j`, ties allowed); `b*` is
//! the last monotone `b` (as in the authors' sweep, which stops at the first violation rather
//! than searching every `b`). Then `ECE_sweep = Σ_{b ≤ b*} (n_b/n)·|acc_b − conf_b|` (the L1
//! form, comparable with method §3's ECE). A true calibration curve is monotone, so more bins
//! than monotonicity allows fit noise; fewer bins under-resolve it.
//!
//! Cost: with prefix sums each `b` costs `O(b)`, so `O(b*²)`; `b*` is small unless the
//! accuracy is constant over the whole sample (every label right or every label wrong), where
//! it reaches `n` (≈ 1 s for `n` = 50 000 under `scope = "epoch"`).

use super::ece_mass::{equal_mass_bins, sorted_top_labels};
use super::{EstimatorBatch, Scope, UncertaintyEstimator};
use crate::model::TargetModel;

/// ECE_sweep on the given [`Scope`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EceSweep {
    /// Where it is computed.
    pub scope: Scope,
}

/// `b*` and the ECE with `b*` equal-mass bins, from the confidences and 0/1 correctness sorted
/// by confidence.
pub fn sweep(conf: &[f64], correct: &[f64]) -> (usize, f64) {
    let n = conf.len();
    if n == 0 {
        return (0, 0.0);
    }
    let prefix = |v: &[f64]| {
        let mut p = Vec::with_capacity(v.len() + 1);
        p.push(0.0);
        for x in v {
            p.push(p.last().copied().unwrap_or(0.0) + x);
        }
        p
    };
    let (pc, pa) = (prefix(conf), prefix(correct));
    let ece = |b: usize| {
        equal_mass_bins(n, b)
            .iter()
            .map(|r| (pa[r.end] - pa[r.start] - (pc[r.end] - pc[r.start])).abs())
            .sum::<f64>()
            / n as f64
    };
    let monotone = |b: usize| {
        let bins = equal_mass_bins(n, b);
        let acc: Vec<f64> = bins
            .iter()
            .map(|r| (pa[r.end] - pa[r.start]) / r.len() as f64)
            .collect();
        acc.windows(2).all(|w| w[1] >= w[0])
    };
    let mut best = 1;
    for b in 2..=n {
        if !monotone(b) {
            break;
        }
        best = b;
    }
    (best, ece(best))
}

impl UncertaintyEstimator for EceSweep {
    fn name(&self) -> &str {
        "ece-sweep"
    }

    fn scope(&self) -> Scope {
        self.scope
    }

    fn raw_estimate(&self, batch: &EstimatorBatch<'_>, _model: &dyn TargetModel) -> f64 {
        let samples = sorted_top_labels(batch);
        let conf: Vec<f64> = samples.iter().map(|s| s.conf).collect();
        let correct: Vec<f64> = samples.iter().map(|s| s.correct).collect();
        sweep(&conf, &correct).1
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_support::{batch, six_samples, unused};
    use super::*;

    #[test]
    fn six_sample_known_answer() {
        // Sorted conf (correct): 0.5 (1), 0.58 (1), 0.62 (0), 0.64 (1), 0.9 (1), 0.95 (0).
        // b = 2: [1, 1, 0] | [1, 1, 0] → acc 2/3, 2/3: monotone.
        // b = 3: [1, 1] [0, 1] [1, 0] → 1, 0.5, 0.5: not monotone → b* = 2.
        let (probs, labels) = six_samples();
        let b = batch(&probs, &labels, 2);
        let conf = [0.5, 0.58, 0.62, 0.64, 0.9, 0.95];
        let correct = [1.0, 1.0, 0.0, 1.0, 1.0, 0.0];
        let (bstar, _) = sweep(&conf, &correct);
        assert_eq!(bstar, 2);
        // Bins {0.5, 0.58, 0.62}: acc 2/3, conf 0.566… → 0.1; {0.64, 0.9, 0.95}: acc 2/3,
        // conf 0.83 → 0.16333…; each weighs 1/2.
        let want = 0.5 * (1.7 / 3.0 - 2.0 / 3.0f64).abs() + 0.5 * (2.49 / 3.0 - 2.0 / 3.0);
        let got = EceSweep::default().estimate(&b, &unused(2));
        assert!((got - want).abs() < 1e-6, "{got} vs {want}");
    }

    #[test]
    fn the_sweep_stops_at_the_first_violation() {
        // Accuracy increasing with confidence: every split is monotone → b* = n, each sample
        // its own bin: ECE = mean |correct − conf|.
        let conf = [0.3, 0.4, 0.6, 0.9];
        let (bstar, e) = sweep(&conf, &[0.0, 0.0, 1.0, 1.0]);
        assert_eq!(bstar, 4);
        assert!((e - (0.3 + 0.4 + 0.4 + 0.1) / 4.0).abs() < 1e-12);
        // b = 2 breaks ([1, 1] then [0, 0]); b = 4 alone would too: b* = 1.
        let (bstar, e) = sweep(&conf, &[1.0, 1.0, 0.0, 0.0]);
        assert_eq!(bstar, 1);
        assert!((e - (0.5 - 0.55f64).abs()).abs() < 1e-12);
        assert_eq!(sweep(&[], &[]), (0, 0.0));
    }
}
