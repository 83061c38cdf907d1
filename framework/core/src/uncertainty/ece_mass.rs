//! ECE with **equal-mass** bins (Nixon et al. 2019; Roelofs et al. 2022): the samples, sorted
//! by confidence `conf_i = max_k p_ik` (ties in batch order), are split into `M` contiguous
//! bins of sizes as equal as possible — the first `n mod M` bins hold `⌊n/M⌋ + 1`, the rest
//! `⌊n/M⌋`, as numpy's `array_split` — and `ECE = Σ_b (n_b/n)·|acc_b − conf_b|` as in method §3
//! (`acc_b` the fraction of the bin whose argmax is the label, `conf_b` its mean confidence).
//! With `n < M` each sample is its own bin. Equal-width bins leave most bins empty when the
//! model is confident; equal-mass bins spend every bin on data.

use super::{EstimatorBatch, Scope, UncertaintyEstimator};
use crate::model::TargetModel;
use std::ops::Range;

/// One sample's top-label confidence and whether its argmax is the label.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TopLabel {
    /// `max_k p_ik`.
    pub conf: f64,
    /// `1` when `argmax_k p_ik` is the label, else `0`.
    pub correct: f64,
}

/// Every sample's [`TopLabel`], sorted by confidence (a stable sort: ties keep batch order).
pub fn sorted_top_labels(batch: &EstimatorBatch<'_>) -> Vec<TopLabel> {
    let mut out: Vec<TopLabel> = (0..batch.samples.len())
        .map(|i| {
            let row = batch.row(i);
            let pred = crate::nn::argmax(row);
            TopLabel {
                conf: f64::from(row[pred]),
                correct: f64::from(u8::from(pred == batch.samples.labels[i] as usize)),
            }
        })
        .collect();
    out.sort_by(|a, b| a.conf.total_cmp(&b.conf));
    out
}

/// The index ranges of `min(bins, n)` equal-mass bins over `n` sorted samples (numpy's
/// `array_split` sizes).
pub fn equal_mass_bins(n: usize, bins: usize) -> Vec<Range<usize>> {
    let m = bins.min(n);
    if m == 0 {
        return Vec::new();
    }
    let (q, r) = (n / m, n % m);
    let mut start = 0;
    (0..m)
        .map(|b| {
            let end = start + q + usize::from(b < r);
            let range = start..end;
            start = end;
            range
        })
        .collect()
}

/// `(n_b, acc_b, conf_b)` of one bin of sorted samples.
pub fn bin_stats(samples: &[TopLabel]) -> (f64, f64, f64) {
    let n = samples.len() as f64;
    let acc = samples.iter().map(|s| s.correct).sum::<f64>() / n;
    let conf = samples.iter().map(|s| s.conf).sum::<f64>() / n;
    (n, acc, conf)
}

/// `Σ_b (n_b/n)·|acc_b − conf_b|` over the given bins of sorted samples.
pub fn binned_ece(samples: &[TopLabel], bins: &[Range<usize>]) -> f64 {
    let n = samples.len() as f64;
    bins.iter()
        .map(|r| {
            let (nb, acc, conf) = bin_stats(&samples[r.clone()]);
            nb / n * (acc - conf).abs()
        })
        .sum()
}

/// ECE over `bins` equal-mass bins (15 by default), on the given [`Scope`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EceMass {
    /// Number of bins `M`.
    pub bins: usize,
    /// Where it is computed.
    pub scope: Scope,
}

impl Default for EceMass {
    fn default() -> Self {
        Self {
            bins: 15,
            scope: Scope::Batch,
        }
    }
}

impl UncertaintyEstimator for EceMass {
    fn name(&self) -> &str {
        "ece-mass"
    }

    fn scope(&self) -> Scope {
        self.scope
    }

    fn raw_estimate(&self, batch: &EstimatorBatch<'_>, _model: &dyn TargetModel) -> f64 {
        let samples = sorted_top_labels(batch);
        binned_ece(&samples, &equal_mass_bins(samples.len(), self.bins))
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_support::{batch, unused};
    use super::*;

    #[test]
    fn bins_have_array_split_sizes() {
        let sizes = |n, m| {
            equal_mass_bins(n, m)
                .iter()
                .map(|r| r.len())
                .collect::<Vec<_>>()
        };
        assert_eq!(sizes(10, 3), vec![4, 3, 3]);
        assert_eq!(sizes(6, 3), vec![2, 2, 2]);
        assert_eq!(sizes(2, 5), vec![1, 1]);
        assert_eq!(sizes(0, 5), Vec::<usize>::new());
        assert_eq!(equal_mass_bins(5, 2), vec![0..3, 3..5]);
    }

    #[test]
    fn six_sample_known_answer() {
        // The batch of ece.rs's known answer: conf (correct) sorted:
        // 0.5 (1), 0.58 (1), 0.62 (0), 0.64 (1), 0.9 (1), 0.95 (0).
        let (probs, labels) = super::super::test_support::six_samples();
        let b = batch(&probs, &labels, 2);
        // 3 bins of 2: {0.5, 0.58}: acc 1, conf 0.54 → 0.46; {0.62, 0.64}: acc 0.5, conf 0.63
        // → 0.13; {0.9, 0.95}: acc 0.5, conf 0.925 → 0.425. Each weighs 2/6.
        let want = (0.46 + 0.13 + 0.425) / 3.0;
        let got = EceMass {
            bins: 3,
            scope: Scope::Batch,
        }
        .estimate(&b, &unused(2));
        assert!((got - want).abs() < 1e-6, "{got} vs {want}");
        // 4 bins: sizes 2, 2, 1, 1: {0.5, 0.58} 0.46; {0.62, 0.64} 0.13; {0.9} 0.1; {0.95} 0.95.
        let want = (2.0 * 0.46 + 2.0 * 0.13 + 0.1 + 0.95) / 6.0;
        let got = EceMass {
            bins: 4,
            scope: Scope::Batch,
        }
        .estimate(&b, &unused(2));
        assert!((got - want).abs() < 1e-6, "{got} vs {want}");
        // One bin: acc 4/6, conf mean 0.698333… → |0.666… − 0.698…| = 0.031666…
        let got = EceMass {
            bins: 1,
            scope: Scope::Batch,
        }
        .estimate(&b, &unused(2));
        assert!((got - (4.19 / 6.0 - 4.0 / 6.0)).abs() < 1e-6, "{got}");
    }
}
