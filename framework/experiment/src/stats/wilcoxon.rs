//! The Wilcoxon signed-rank test (method §9), as `scipy.stats.wilcoxon` computes it by default
//! in scipy 1.17 (`zero_method = "wilcox"`, `correction = False`, `method = "auto"`):
//!
//! - zero differences are dropped; `|d|` is ranked with mid-ranks for ties; `R⁺` and `R⁻` are
//!   the sums of the ranks of the positive and of the negative differences; the statistic is
//!   `min(R⁺, R⁻)`;
//! - without ties or zeros and for `n ≤ 50` (n counting every pair): the exact null
//!   distribution of `R⁺` (every subset of the ranks `1..=n'` equally likely),
//!   `p = min(1, 2 · min(P(R⁺ ≥ ⌊r⁺⌋), P(R⁺ ≤ ⌈r⁺⌉)))`;
//! - with ties or zeros and `n ≤ 13`: the exact distribution over all `2ⁿ` sign assignments of
//!   the mid-ranks (scipy's permutation test, deterministic at that size),
//!   `p = min(1, 2 · min(P(R⁺ ≤ r⁺), P(R⁺ ≥ r⁺)))`;
//! - otherwise the normal approximation `z = (r⁺ − n'(n'+1)/4) / σ`,
//!   `σ² = (n'(n'+1)(2n'+1) − Σ(t³ − t)/2) / 24` over the tie groups `t`, no continuity
//!   correction, `p = 2 Φ(−|z|)`;
//!
//! where `n'` is the number of non-zero differences. Both exact distributions are counted
//! with integers held exactly in f64 (at most `2⁵⁰`), so their p-values are correctly rounded.

use super::distributions::normal_sf;

/// How a Wilcoxon p-value was computed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WilcoxonMethod {
    /// The exact null distribution (no ties, no zeros, `n ≤ 50`).
    Exact,
    /// The exact distribution over every sign assignment of the mid-ranks (ties or zeros,
    /// `n ≤ 13`).
    ExactSigns,
    /// The normal approximation with the tie correction.
    Normal,
}

impl WilcoxonMethod {
    /// A short name for tables and CSV files: `exact`, `exact-signs`, `normal`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Exact => "exact",
            Self::ExactSigns => "exact-signs",
            Self::Normal => "normal",
        }
    }
}

/// A Wilcoxon signed-rank test (method §9).
#[derive(Clone, Debug, PartialEq)]
pub struct Wilcoxon {
    /// Pairs given, zeros included.
    pub n: usize,
    /// Zero differences (dropped).
    pub zeros: usize,
    /// `min(R⁺, R⁻)`; `None` when undefined.
    pub statistic: Option<f64>,
    /// Two-sided p-value; `None` when undefined.
    pub p: Option<f64>,
    /// How `p` was computed; `None` when undefined.
    pub method: Option<WilcoxonMethod>,
    /// Why the test is undefined; `None` when it is defined.
    pub note: Option<String>,
}

/// Pairs above which the exact distributions are not used (scipy's `auto`).
const EXACT_MAX: usize = 50;
/// Pairs up to which ties or zeros still get an exact (sign-assignment) distribution.
const SIGNS_MAX: usize = 13;

/// The two-sided Wilcoxon signed-rank test on the paired differences `d` (method §9), as
/// `scipy.stats.wilcoxon(d)` with its defaults. Undefined (with a note, never NaN) when `d` is
/// empty, holds a non-finite value, or every difference is zero.
pub fn wilcoxon(d: &[f64]) -> Wilcoxon {
    let n = d.len();
    let zeros = d.iter().filter(|&&x| x == 0.0).count();
    let undefined = |why: &str| Wilcoxon {
        n,
        zeros,
        statistic: None,
        p: None,
        method: None,
        note: Some(why.to_string()),
    };
    if d.iter().any(|x| !x.is_finite()) {
        return undefined("a paired difference is not finite");
    }
    if n == zeros {
        return undefined(if n == 0 {
            "no pairs"
        } else {
            "every paired difference is 0: the signed-rank test is undefined"
        });
    }
    let nonzero: Vec<f64> = d.iter().copied().filter(|&x| x != 0.0).collect();
    let (ranks, ties) = mid_ranks(&nonzero);
    let r_plus: f64 = nonzero
        .iter()
        .zip(&ranks)
        .filter(|(x, _)| **x > 0.0)
        .map(|(_, r)| r)
        .sum();
    let r_minus: f64 = nonzero
        .iter()
        .zip(&ranks)
        .filter(|(x, _)| **x < 0.0)
        .map(|(_, r)| r)
        .sum();
    let has_ties = ties.iter().any(|&t| t > 1);
    let method = if n > EXACT_MAX {
        WilcoxonMethod::Normal
    } else if !has_ties && zeros == 0 {
        WilcoxonMethod::Exact
    } else if n <= SIGNS_MAX {
        WilcoxonMethod::ExactSigns
    } else {
        WilcoxonMethod::Normal
    };
    let m = nonzero.len();
    let p = match method {
        WilcoxonMethod::Exact => {
            let counts = subset_sum_counts(m);
            let total = 2f64.powi(m as i32);
            // r⁺ is an integer here (no ties): floor and ceil are r⁺ itself.
            let k = r_plus.round() as usize;
            let lower: f64 = counts[..=k].iter().sum();
            let upper: f64 = counts[k..].iter().sum();
            (2.0 * lower.min(upper) / total).min(1.0)
        }
        WilcoxonMethod::ExactSigns => {
            // Doubled mid-ranks are integers; count the sums of every sign assignment.
            let doubled: Vec<usize> = ranks.iter().map(|r| (2.0 * r).round() as usize).collect();
            let counts = weighted_subset_sum_counts(&doubled);
            let total = 2f64.powi(m as i32);
            let k = (2.0 * r_plus).round() as usize;
            let lower: f64 = counts[..=k].iter().sum();
            let upper: f64 = counts[k..].iter().sum();
            (2.0 * lower.min(upper) / total).min(1.0)
        }
        WilcoxonMethod::Normal => {
            let nf = m as f64;
            let mean = nf * (nf + 1.0) * 0.25;
            let tie_term: f64 = ties
                .iter()
                .map(|&t| {
                    let t = t as f64;
                    t * t * t - t
                })
                .sum();
            let var = (nf * (nf + 1.0) * (2.0 * nf + 1.0) - tie_term / 2.0) / 24.0;
            let z = (r_plus - mean) / var.sqrt();
            2.0 * normal_sf(z.abs())
        }
    };
    Wilcoxon {
        n,
        zeros,
        statistic: Some(r_plus.min(r_minus)),
        p: Some(p),
        method: Some(method),
        note: None,
    }
}

/// Mid-ranks of `|x|` (1-based, ties averaged) and the sizes of the tie groups.
fn mid_ranks(x: &[f64]) -> (Vec<f64>, Vec<usize>) {
    let abs: Vec<f64> = x.iter().map(|v| v.abs()).collect();
    let mut order: Vec<usize> = (0..x.len()).collect();
    order.sort_by(|&i, &j| abs[i].total_cmp(&abs[j]));
    let mut ranks = vec![0.0; x.len()];
    let mut ties = Vec::new();
    let mut start = 0;
    while start < order.len() {
        let mut end = start + 1;
        while end < order.len() && abs[order[end]] == abs[order[start]] {
            end += 1;
        }
        // Ranks start+1 ..= end, averaged.
        let r = (start + 1 + end) as f64 / 2.0;
        for &i in &order[start..end] {
            ranks[i] = r;
        }
        ties.push(end - start);
        start = end;
    }
    (ranks, ties)
}

/// `counts[k]`: the number of subsets of `{1, …, n}` whose sum is `k` (the exact null
/// distribution of `R⁺` times `2ⁿ`).
fn subset_sum_counts(n: usize) -> Vec<f64> {
    weighted_subset_sum_counts(&(1..=n).collect::<Vec<_>>())
}

/// `counts[k]`: the number of subsets of the multiset `w` whose sum is `k`.
fn weighted_subset_sum_counts(w: &[usize]) -> Vec<f64> {
    let max: usize = w.iter().sum();
    let mut counts = vec![0.0; max + 1];
    counts[0] = 1.0;
    let mut reach = 0;
    for &x in w {
        reach += x;
        for k in (x..=reach).rev() {
            counts[k] += counts[k - x];
        }
    }
    counts
}

#[cfg(test)]
mod tests {
    use super::*;

    /// By hand, n = 5 without ties: d = (1, 2, −3, 4, 5), R⁻ = 3, R⁺ = 12. Of the 32 subsets
    /// of {1..5}, those with sum ≤ 3 are {}, {1}, {2}, {3}, {1,2}: P(R⁺ ≤ 3) = 5/32, so
    /// p = 10/32.
    #[test]
    fn exact_known_answer() {
        let w = wilcoxon(&[1.0, 2.0, -3.0, 4.0, 5.0]);
        assert_eq!(w.statistic, Some(3.0));
        assert_eq!(w.method, Some(WilcoxonMethod::Exact));
        assert_eq!(w.p, Some(10.0 / 32.0));
        // All positive: p = 2/2⁵.
        let all = wilcoxon(&[1.0, 2.0, 3.0, 4.0, 5.0]);
        assert_eq!((all.statistic, all.p), (Some(0.0), Some(2.0 / 32.0)));
        // The distribution is symmetric: a balanced sample gives p = 1 (capped).
        assert_eq!(wilcoxon(&[1.0, -2.0, -3.0, 4.0]).p, Some(1.0));
    }

    /// By hand, with a zero and a tie: d = (0, 1, −1, 2, 3). The zero is dropped; |d| =
    /// (1, 1, 2, 3) has mid-ranks (1.5, 1.5, 3, 4); R⁺ = 1.5 + 3 + 4 = 8.5, R⁻ = 1.5. Doubled
    /// ranks (3, 3, 6, 8): of the 16 sign assignments, those with doubled R⁺ ≥ 17 are
    /// {3,6,8} (twice) and {3,3,6,8}: 3/16, so p = 6/16.
    #[test]
    fn sign_assignments_known_answer() {
        let w = wilcoxon(&[0.0, 1.0, -1.0, 2.0, 3.0]);
        assert_eq!(w.method, Some(WilcoxonMethod::ExactSigns));
        assert_eq!(w.statistic, Some(1.5));
        assert_eq!(w.zeros, 1);
        assert_eq!(w.p, Some(6.0 / 16.0));
    }

    /// The normal approximation by hand: 14 differences 1..=14 with one tie pair replaced,
    /// i.e. |d| = (1, 1, 3, 4, …, 14) all positive but the first: ranks (1.5, 1.5, 3..14),
    /// R⁺ = 105 − 1.5, n' = 14, mean 52.5, σ² = (14·15·29 − 6/2)/24 = 253.625.
    #[test]
    fn normal_known_answer() {
        let mut d: Vec<f64> = (1..=14).map(f64::from).collect();
        d[1] = 1.0;
        d[0] = -1.0;
        let w = wilcoxon(&d);
        assert_eq!(w.method, Some(WilcoxonMethod::Normal));
        let z = (103.5 - 52.5) / 253.625f64.sqrt();
        assert_eq!(w.p, Some(2.0 * normal_sf(z)));
        assert_eq!(w.statistic, Some(1.5));
    }

    #[test]
    fn undefined_cases_say_why() {
        assert!(wilcoxon(&[]).note.unwrap().contains("no pairs"));
        let z = wilcoxon(&[0.0, 0.0]);
        assert!(z.p.is_none() && z.note.unwrap().contains("every paired difference is 0"));
        assert!(wilcoxon(&[1.0, f64::NAN]).p.is_none());
    }

    #[test]
    fn subset_counts_are_the_known_distribution() {
        // n = 3: sums 0..6 with counts 1 1 1 2 1 1 1.
        assert_eq!(
            subset_sum_counts(3),
            vec![1.0, 1.0, 1.0, 2.0, 1.0, 1.0, 1.0]
        );
        assert_eq!(subset_sum_counts(50).iter().sum::<f64>(), 2f64.powi(50));
    }
}
