//! "Can this table tell?" (method §9): the headroom of a cell and the verdict on each paired
//! comparison, in words a reader acts on.
//!
//! The verdict of a comparison, the first that applies (method §9's order, with the cases
//! where the paired t-test is undefined placed where they answer the question):
//! 1. *resolved* when the Holm-adjusted paired t p-value is below 0.05;
//! 2. *identical* (every paired difference 0) or *constant difference* (every seed differs by
//!    the same non-zero amount: no spread, the test is undefined, the difference is certain);
//! 3. with a clean reference: *no headroom* when the reference is not resolved above the
//!    baseline (the noise does not measurably hurt the baseline);
//! 4. *too few pairs* (fewer than 2 seeds both finished);
//! 5. with a clean reference: *too few seeds (≈ N needed)* when the minimum detectable
//!    difference exceeds half the headroom, `N` the seeds whose MDD at the observed `s_d` is
//!    half the headroom; otherwise *no difference larger than the MDD*;
//! 6. without a clean reference: *not resolved (MDD = …)*, with the seeds that would resolve
//!    a difference as large as the one observed.

use super::compare::{paired_differences, Comparison, Scores};
use super::paired_t::{paired_t, PairedT};
use super::power::Effects;
use usn_core::eval::mean_std;

/// Significance level of the verdicts (method §9).
pub const ALPHA: f64 = 0.05;

/// The headroom of a cell (method §9): how far the clean-label reference is above the
/// baseline.
#[derive(Clone, Debug, PartialEq)]
pub struct Headroom {
    /// Mean score of the reference minus the baseline's, each over the seeds it finished;
    /// `None` when either has none.
    pub value: Option<f64>,
    /// The paired t-test of reference − baseline over the seeds both finished.
    pub test: PairedT,
    /// Whether the reference is resolved above the baseline: the paired difference is
    /// positive and its (unadjusted: one comparison) paired t p-value below 0.05, or it is
    /// positive in every seed by the same amount (no spread to test).
    pub resolved: bool,
}

impl Headroom {
    /// The headroom from the clean-label reference's scores and the baseline's (method §9).
    pub fn of(reference: Scores, baseline: Scores) -> Self {
        let mean = |s: &Scores| {
            let v: Vec<f64> = s.values.iter().copied().filter(|x| x.is_finite()).collect();
            (!v.is_empty()).then(|| mean_std(&v).0)
        };
        let value = mean(&reference).zip(mean(&baseline)).map(|(r, b)| r - b);
        let test = paired_t(&paired_differences(reference, baseline));
        let above = test.diff.mean.is_some_and(|m| m > 0.0) && value.is_some_and(|v| v > 0.0);
        let resolved = above
            && match test.p {
                Some(p) => p < ALPHA,
                None => test.diff.sd == Some(0.0),
            };
        Self {
            value,
            test,
            resolved,
        }
    }
}

/// The verdict on one comparison `A − B` of a cell (method §9).
#[derive(Clone, Debug, PartialEq)]
pub enum Verdict {
    /// The Holm-adjusted paired p-value is below 0.05.
    Resolved {
        /// `d̄`.
        diff: f64,
        /// Its 95 % bootstrap interval.
        lo: f64,
        /// Upper end of the interval.
        hi: f64,
        /// The Holm-adjusted p-value.
        p_holm: f64,
    },
    /// Every paired difference is 0.
    Identical,
    /// Every seed differs by the same non-zero amount (no spread: the test is undefined).
    ConstantDifference {
        /// That amount.
        diff: f64,
    },
    /// The clean reference is not resolved above the baseline.
    NoHeadroom {
        /// The headroom (reference − baseline), when defined.
        headroom: Option<f64>,
    },
    /// Fewer than 2 seeds both finished.
    TooFewPairs {
        /// The pairs there are.
        n: usize,
    },
    /// The minimum detectable difference exceeds half the headroom.
    TooFewSeeds {
        /// The minimum detectable difference at the observed `s_d`.
        mdd: f64,
        /// Half the headroom: the difference worth detecting.
        target: f64,
        /// Seeds whose MDD is at most `target` (`Err(max)`: more than `max`).
        needed: Result<usize, usize>,
    },
    /// Not resolved although the test could detect half the headroom.
    NoDifferenceAboveMdd {
        /// The minimum detectable difference.
        mdd: f64,
    },
    /// Not resolved, without a clean reference to say whether it matters.
    NotResolved {
        /// The minimum detectable difference.
        mdd: f64,
        /// Seeds whose MDD is at most the observed `|d̄|` (`None` when `d̄ = 0`).
        needed: Option<Result<usize, usize>>,
    },
}

impl Verdict {
    /// A short name for CSV files: `resolved`, `identical`, `constant-difference`,
    /// `no-headroom`, `too-few-pairs`, `too-few-seeds`, `no-difference-above-mdd`,
    /// `not-resolved`.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Resolved { .. } => "resolved",
            Self::Identical => "identical",
            Self::ConstantDifference { .. } => "constant-difference",
            Self::NoHeadroom { .. } => "no-headroom",
            Self::TooFewPairs { .. } => "too-few-pairs",
            Self::TooFewSeeds { .. } => "too-few-seeds",
            Self::NoDifferenceAboveMdd { .. } => "no-difference-above-mdd",
            Self::NotResolved { .. } => "not-resolved",
        }
    }

    /// The verdict in words (numbers to 3 significant digits).
    pub fn words(&self) -> String {
        match self {
            Self::Resolved { diff, lo, hi, .. } => format!(
                "resolved: {} (95 % CI {} to {})",
                signed(*diff),
                num(*lo),
                num(*hi)
            ),
            Self::Identical => "identical in every seed".into(),
            Self::ConstantDifference { diff } => format!(
                "every seed differs by exactly {} (no spread: the paired test is undefined)",
                signed(*diff)
            ),
            Self::NoHeadroom { headroom } => format!(
                "no headroom (the noise does not measurably hurt the baseline here{})",
                headroom.map_or(String::new(), |h| format!("; clean − baseline = {}", signed(h)))
            ),
            Self::TooFewPairs { n } => format!(
                "too few seeds ({n} finished by both; the paired tests need at least 2)"
            ),
            Self::TooFewSeeds { mdd, target, needed } => format!(
                "too few seeds (need {} to detect half the headroom, {}; MDD now {})",
                needed_words(*needed),
                num(*target),
                num(*mdd)
            ),
            Self::NoDifferenceAboveMdd { mdd } => {
                format!("no difference larger than the MDD ({})", num(*mdd))
            }
            Self::NotResolved { mdd, needed } => match needed {
                Some(n) => format!(
                    "not resolved (MDD = {}; a difference as large as the one observed would need {})",
                    num(*mdd),
                    needed_words(*n)
                ),
                None => format!("not resolved (MDD = {})", num(*mdd)),
            },
        }
    }
}

/// `≈ N seeds` or `more than N seeds`.
pub fn needed_words(needed: Result<usize, usize>) -> String {
    match needed {
        Ok(n) => format!("≈ {n} seeds"),
        Err(max) => format!("more than {max} seeds"),
    }
}

/// A number to 3 significant digits (plain for 0.001 ≤ |x| < 10⁶, scientific otherwise).
pub fn num(x: f64) -> String {
    if x == 0.0 {
        return "0".into();
    }
    if !x.is_finite() {
        return format!("{x}");
    }
    let mag = x.abs().log10().floor();
    if !(-3.0..6.0).contains(&mag) {
        return format!("{x:.2e}");
    }
    let decimals = (2.0 - mag).max(0.0) as usize;
    format!("{x:.decimals$}")
}

/// [`num`] with a sign (`+1.23`, `−0.5` as `-0.5`).
pub fn signed(x: f64) -> String {
    if x > 0.0 {
        format!("+{}", num(x))
    } else {
        num(x)
    }
}

/// The verdict on `cmp` (method §9), given its Holm-adjusted paired t p-value and, when the
/// recipe has a clean-label reference, the cell's headroom. `effects` remembers minimum
/// detectable effects across calls.
pub fn verdict(
    cmp: &Comparison,
    p_holm: Option<f64>,
    headroom: Option<&Headroom>,
    effects: &mut Effects,
) -> Verdict {
    let diff = cmp.t.diff;
    if let (Some(p), Some(d)) = (p_holm, diff.mean) {
        if p < ALPHA {
            let (lo, hi) = cmp.interval.map_or((d, d), |i| (i.lo, i.hi));
            return Verdict::Resolved {
                diff: d,
                lo,
                hi,
                p_holm: p,
            };
        }
    }
    if diff.sd == Some(0.0) {
        let d = diff.mean.unwrap_or(0.0);
        return if d == 0.0 {
            Verdict::Identical
        } else {
            Verdict::ConstantDifference { diff: d }
        };
    }
    if let Some(h) = headroom {
        if !h.resolved {
            return Verdict::NoHeadroom { headroom: h.value };
        }
    }
    let (Some(sd), Some(mdd)) = (diff.sd, cmp.mdd) else {
        return Verdict::TooFewPairs { n: diff.n };
    };
    match headroom.and_then(|h| h.value) {
        Some(h) => {
            let target = 0.5 * h;
            if mdd > target {
                Verdict::TooFewSeeds {
                    mdd,
                    target,
                    needed: effects.seeds_needed(target, sd),
                }
            } else {
                Verdict::NoDifferenceAboveMdd { mdd }
            }
        }
        None => {
            let observed = diff.mean.unwrap_or(0.0).abs();
            Verdict::NotResolved {
                mdd,
                needed: (observed > 0.0).then(|| effects.seeds_needed(observed, sd)),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::compare::CellContext;
    use super::*;

    fn scores<'a>(seeds: &'a [u64], values: &'a [f64]) -> Scores<'a> {
        Scores { seeds, values }
    }

    const SEEDS: [u64; 5] = [0, 1, 2, 3, 4];

    /// Without a reference: a clear difference is resolved, a noisy one is not (with its MDD
    /// and the seeds the observed difference would need), degenerate ones say so.
    #[test]
    fn verdicts_without_a_reference() {
        let mut cell = CellContext::new(1, Effects::default());
        let mut fx = Effects::default();
        let a = [10.0, 12.0, 11.0, 13.0, 12.5];
        let b = [1.0, 2.5, 1.5, 3.0, 2.0];
        let clear = cell.compare(&paired_differences(scores(&SEEDS, &a), scores(&SEEDS, &b)));
        let v = verdict(&clear, clear.t.p, None, &mut fx);
        assert!(matches!(v, Verdict::Resolved { diff, .. } if (diff - 9.7).abs() < 1e-12));
        assert!(
            v.words().starts_with("resolved: +9.70 (95 % CI "),
            "{}",
            v.words()
        );

        let noisy = cell.compare(&[3.0, -4.0, 5.0, -2.0, 1.0]);
        let v = verdict(&noisy, noisy.t.p, None, &mut fx);
        let Verdict::NotResolved { mdd, needed } = v.clone() else {
            panic!("{v:?}")
        };
        let sd = noisy.t.diff.sd.unwrap();
        // statsmodels: solve_power(nobs=5, alpha=0.05, power=0.8) = 1.6819970833 (its root
        // finder stops early; tests/paired_fixture.rs checks the exact root to 1e-9).
        assert!(
            (mdd / sd / 1.681_997_083_323_267_4 - 1.0).abs() < 1e-5,
            "{:.17}",
            mdd / sd
        );
        let n = needed.unwrap().unwrap();
        assert!(fx.difference(n, sd).unwrap() <= 0.6 && fx.difference(n - 1, sd).unwrap() > 0.6);
        assert!(v.words().contains("would need ≈ "), "{}", v.words());

        let same = cell.compare(&[0.0; 5]);
        assert_eq!(verdict(&same, same.t.p, None, &mut fx), Verdict::Identical);
        let constant = cell.compare(&[2.0; 5]);
        assert_eq!(
            verdict(&constant, constant.t.p, None, &mut fx),
            Verdict::ConstantDifference { diff: 2.0 }
        );
        let one = cell.compare(&[2.0]);
        assert_eq!(
            verdict(&one, None, None, &mut fx),
            Verdict::TooFewPairs { n: 1 }
        );
        // Resolved before Holm's adjustment, not after: not resolved.
        let p = clear.t.p.unwrap();
        let v = verdict(&clear, Some((p * 1e6).min(1.0)), None, &mut fx);
        assert!(matches!(v, Verdict::NotResolved { .. }) || p * 1e6 < ALPHA);
    }

    /// With a reference supplied by the test: no headroom when the clean reference is level
    /// with the baseline; too few seeds when the MDD exceeds half a resolved headroom; no
    /// difference above the MDD when the test could see half the headroom.
    #[test]
    fn verdicts_with_a_reference() {
        let mut cell = CellContext::new(1, Effects::default());
        let mut fx = Effects::default();
        let baseline = [100.0, 90.0, 110.0, 95.0, 105.0];
        let level = [101.0, 89.0, 111.0, 94.0, 105.5];
        let flat = Headroom::of(scores(&SEEDS, &level), scores(&SEEDS, &baseline));
        assert!(!flat.resolved);
        let noisy = cell.compare(&[3.0, -4.0, 5.0, -2.0, 1.0]);
        let v = verdict(&noisy, noisy.t.p, Some(&flat), &mut fx);
        assert!(
            matches!(v, Verdict::NoHeadroom { headroom: Some(h) } if (h - 0.1).abs() < 1e-12),
            "{v:?}"
        );
        assert!(v.words().starts_with("no headroom"), "{}", v.words());

        // Clean reference 20 above the baseline in every seed, give or take 1.
        let clean = [120.0, 111.0, 129.0, 115.5, 124.5];
        let room = Headroom::of(scores(&SEEDS, &clean), scores(&SEEDS, &baseline));
        assert!(room.resolved);
        assert!((room.value.unwrap() - 20.0).abs() < 1e-12);
        // s_d ≈ 3.9 with 5 seeds: MDD ≈ 6.6 < 10 = half the headroom.
        let v = verdict(&noisy, noisy.t.p, Some(&room), &mut fx);
        assert!(matches!(v, Verdict::NoDifferenceAboveMdd { .. }), "{v:?}");
        // s_d ≈ 39: MDD ≈ 66 > 10: too few seeds, with the n whose MDD is 10.
        let wide = cell.compare(&[30.0, -40.0, 50.0, -20.0, 10.0]);
        let v = verdict(&wide, wide.t.p, Some(&room), &mut fx);
        let Verdict::TooFewSeeds { needed, target, .. } = v.clone() else {
            panic!("{v:?}")
        };
        assert_eq!(target, 10.0);
        let n = needed.unwrap();
        let sd = wide.t.diff.sd.unwrap();
        assert!(fx.difference(n, sd).unwrap() <= 10.0);
        assert!(fx.difference(n - 1, sd).unwrap() > 10.0);
        assert!(v
            .words()
            .starts_with(&format!("too few seeds (need ≈ {n} seeds")));
        // A resolved comparison stays resolved whatever the headroom.
        let clear = cell.compare(&[9.0, 9.5, 10.0, 10.5, 11.0]);
        let v = verdict(&clear, clear.t.p, Some(&flat), &mut fx);
        assert!(matches!(v, Verdict::Resolved { .. }));
    }

    #[test]
    fn numbers_have_three_significant_digits() {
        assert_eq!(num(29.123), "29.1");
        assert_eq!(num(0.012345), "0.0123");
        assert_eq!(num(1234.6), "1235");
        assert_eq!(num(-3.0), "-3.00");
        assert_eq!(num(1.5e-7), "1.50e-7");
        assert_eq!(signed(2.0), "+2.00");
        assert_eq!(needed_words(Err(10)), "more than 10 seeds");
    }
}
