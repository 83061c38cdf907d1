//! One paired comparison of two methods of a cell (method §9): the paired differences over the
//! seeds both finished, the paired t-test, the Wilcoxon signed-rank test, the bootstrap
//! interval of the mean difference and the minimum detectable difference.

use super::bootstrap::{Interval, Resamples, RESAMPLES};
use super::paired_t::{paired_t, PairedT};
use super::power::Effects;
use super::wilcoxon::{wilcoxon, Wilcoxon};

/// Confidence level of the bootstrap interval (method §9).
pub const LEVEL: f64 = 0.95;

/// The scores of one method in one cell: `values[k]` is the score of seed `seeds[k]`.
#[derive(Clone, Copy, Debug)]
pub struct Scores<'a> {
    /// The seeds that finished.
    pub seeds: &'a [u64],
    /// Their scores, in the same order.
    pub values: &'a [f64],
}

/// `d_s = a_s − b_s` over the seeds both `a` and `b` finished with a finite score, in the
/// order of `a`'s seeds (method §9). A seed listed twice counts once (its first score).
pub fn paired_differences(a: Scores, b: Scores) -> Vec<f64> {
    let mut of_b = std::collections::BTreeMap::new();
    for (s, &y) in b.seeds.iter().zip(b.values) {
        of_b.entry(*s).or_insert(y);
    }
    let mut seen = std::collections::BTreeSet::new();
    let mut out = Vec::new();
    for (s, &x) in a.seeds.iter().zip(a.values) {
        if !seen.insert(*s) {
            continue;
        }
        if let Some(&y) = of_b.get(s) {
            if x.is_finite() && y.is_finite() {
                out.push(x - y);
            }
        }
    }
    out
}

/// The paired statistics of one comparison `A − B` (method §9).
#[derive(Clone, Debug, PartialEq)]
pub struct Comparison {
    /// The paired t-test (with `n`, `d̄`, `s_d`).
    pub t: PairedT,
    /// The Wilcoxon signed-rank test.
    pub wilcoxon: Wilcoxon,
    /// The 95 % percentile bootstrap interval of `d̄`; `None` without pairs.
    pub interval: Option<Interval>,
    /// The minimum detectable difference of the paired t-test at α = 0.05 and power 0.8 at
    /// the observed `s_d`; `None` for `n < 2`.
    pub mdd: Option<f64>,
}

/// Everything one comparison needs from its cell: the bootstrap seed and the memo of minimum
/// detectable effects. Resamples are drawn once per `n` and reused by every comparison of
/// the cell (the same seed draws the same resamples).
#[derive(Debug)]
pub struct CellContext {
    seed: u64,
    resamples: std::collections::BTreeMap<usize, Resamples>,
    /// Minimum detectable effects per `n`.
    pub effects: Effects,
}

impl CellContext {
    /// A cell whose bootstrap is seeded by `seed` (derived from the recipe's seed and the
    /// cell, see the report).
    pub fn new(seed: u64, effects: Effects) -> Self {
        Self {
            seed,
            resamples: Default::default(),
            effects,
        }
    }

    /// The comparison of the differences `d` (see [`paired_differences`]).
    pub fn compare(&mut self, d: &[f64]) -> Comparison {
        let t = paired_t(d);
        let interval = (!d.is_empty()).then(|| {
            let seed = self.seed;
            self.resamples
                .entry(d.len())
                .or_insert_with(|| Resamples::draw(seed, d.len(), RESAMPLES))
                .mean_interval(d, LEVEL)
        });
        let mdd = t
            .diff
            .sd
            .and_then(|sd| self.effects.difference(t.diff.n, sd));
        Comparison {
            wilcoxon: wilcoxon(d),
            t,
            interval,
            mdd,
        }
    }

    /// Give the memo of effects back (to carry it to the next cell).
    pub fn into_effects(self) -> Effects {
        self.effects
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pairs_only_the_seeds_both_finished() {
        let a = Scores {
            seeds: &[0, 1, 2, 4],
            values: &[10.0, 11.0, 12.0, 14.0],
        };
        let b = Scores {
            seeds: &[1, 2, 3, 4],
            values: &[1.0, f64::NAN, 3.0, 4.0],
        };
        assert_eq!(paired_differences(a, b), vec![10.0, 10.0]);
        // A seed listed twice counts once, with its first score.
        let twice = Scores {
            seeds: &[1, 1],
            values: &[5.0, 9.0],
        };
        assert_eq!(paired_differences(twice, b), vec![4.0]);
        assert_eq!(paired_differences(b, twice), vec![-4.0]);
        let mut cell = CellContext::new(3, Effects::default());
        let c = cell.compare(&[1.0, 2.0, 4.0]);
        assert_eq!(c.t.diff.n, 3);
        let sd = c.t.diff.sd.unwrap();
        let mdd = c.mdd.unwrap();
        // statsmodels: TTestPower().solve_power(nobs=3, alpha=0.05, power=0.8) = 3.26404…
        // (to its root finder's precision; tests/paired_fixture.rs checks the exact root).
        assert!(
            (mdd / sd / 3.264_043_552_819_638 - 1.0).abs() < 1e-5,
            "{}",
            mdd / sd
        );
        let i = c.interval.unwrap();
        assert!(i.lo >= 1.0 && i.hi <= 4.0 && i.lo < i.hi);
    }
}
