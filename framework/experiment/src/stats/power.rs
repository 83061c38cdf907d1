//! Power of the two-sided paired t-test, its minimum detectable difference and the seeds a
//! difference needs (method §9), as statsmodels' `TTestPower`.
//!
//! With `n` pairs, `ν = n − 1` and the critical value `c = t_{1−α/2, ν}`, the power at the
//! standardised effect `d` is
//! `P(T' > c) + P(T' < −c)` for `T'` noncentral t with `ν` degrees of freedom and
//! noncentrality `d·√n` (both tails, as statsmodels' `ttest_power`). The minimum detectable
//! effect is the `d` where that power reaches the target (bisection to the last bits; the
//! power grows with `d`), and the minimum detectable difference `δ = d · s_d`.

use super::student::{nct_cdf, nct_sf, t_isf};

/// Two-sided significance level of the report's power figures (method §9).
pub const ALPHA: f64 = 0.05;
/// Target power of the report's minimum detectable differences (method §9).
pub const POWER: f64 = 0.8;
/// The largest number of seeds [`seeds_needed`] looks at.
pub const MAX_SEEDS: usize = 1_000_000;

/// Power of the two-sided paired t-test with `n ≥ 2` pairs at level `alpha` for the
/// standardised effect `d = δ / σ_d` (statsmodels' `TTestPower().power`).
pub fn power(d: f64, n: usize, alpha: f64) -> f64 {
    let df = (n - 1) as f64;
    power_at(d, n, df, t_isf(0.5 * alpha, df))
}

fn power_at(d: f64, n: usize, df: f64, crit: f64) -> f64 {
    let nc = d * (n as f64).sqrt();
    nct_sf(crit, df, nc) + nct_cdf(-crit, df, nc)
}

/// The standardised minimum detectable effect `d ≥ 0` of the two-sided paired t-test with
/// `n` pairs at level `alpha` and power `target` (statsmodels'
/// `TTestPower().solve_power(nobs=n, alpha=alpha, power=target)`); `None` for `n < 2`.
pub fn min_detectable_effect(n: usize, alpha: f64, target: f64) -> Option<f64> {
    if n < 2 {
        return None;
    }
    let df = (n - 1) as f64;
    let crit = t_isf(0.5 * alpha, df);
    let f = |d: f64| power_at(d, n, df, crit);
    // Bracket: the power at d = 0 is alpha < target; double until it reaches the target.
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    while f(hi) < target {
        lo = hi;
        hi *= 2.0;
        if hi > 1e6 {
            return None;
        }
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if f(mid) < target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(0.5 * (lo + hi))
}

/// The minimum detectable difference `δ = d · s_d` of the paired t-test at the report's
/// α = 0.05 and power 0.8 (method §9), for `n` pairs whose differences have standard
/// deviation `sd`; `None` for `n < 2`.
pub fn min_detectable_difference(n: usize, sd: f64) -> Option<f64> {
    Effects::default().effect(n).map(|d| d * sd)
}

/// The seeds needed: the smallest `n ≥ 2` whose minimum detectable difference at the observed
/// `sd` is at most `delta` (method §9), at α = 0.05 and power 0.8. `Ok(n)`, or
/// `Err(MAX_SEEDS)` when even [`MAX_SEEDS`] seeds would not do (or `delta ≤ 0`). `sd = 0`
/// needs 2.
pub fn seeds_needed(delta: f64, sd: f64) -> Result<usize, usize> {
    Effects::default().seeds_needed(delta, sd)
}

/// The minimum detectable effects at α = 0.05 and power 0.8 (method §9), remembered per `n`:
/// a report asks for the same few `n` for every comparison.
#[derive(Debug, Default, Clone)]
pub struct Effects {
    memo: std::collections::BTreeMap<usize, Option<f64>>,
}

impl Effects {
    /// The standardised minimum detectable effect with `n` pairs (see
    /// [`min_detectable_effect`]); `None` for `n < 2`.
    pub fn effect(&mut self, n: usize) -> Option<f64> {
        *self
            .memo
            .entry(n)
            .or_insert_with(|| min_detectable_effect(n, ALPHA, POWER))
    }

    /// The minimum detectable difference with `n` pairs at standard deviation `sd`.
    pub fn difference(&mut self, n: usize, sd: f64) -> Option<f64> {
        self.effect(n).map(|d| d * sd)
    }

    /// See [`seeds_needed`].
    pub fn seeds_needed(&mut self, delta: f64, sd: f64) -> Result<usize, usize> {
        if sd == 0.0 {
            return Ok(2);
        }
        if delta.is_nan() || delta <= 0.0 || sd.is_nan() {
            return Err(MAX_SEEDS);
        }
        let target = delta / sd;
        let mut ok = |n: usize| self.effect(n).is_some_and(|d| d <= target);
        // d_n·√n falls towards z_{1−α/2} + z_{power} = 2.8016… from above, so no n below
        // (2.8016 / target)² is enough: start there and gallop up.
        let floor = (2.801_585_218_112_968 / target).powi(2);
        if floor.is_nan() || floor >= MAX_SEEDS as f64 {
            return Err(MAX_SEEDS);
        }
        let mut lo = (floor.ceil() as usize).saturating_sub(1).max(1);
        let mut step = 1usize;
        let mut hi = lo + 1;
        while !ok(hi) {
            lo = hi;
            if hi >= MAX_SEEDS {
                return Err(MAX_SEEDS);
            }
            hi = (hi + step).min(MAX_SEEDS);
            step *= 2;
        }
        // ok(hi), and lo is either 1 or not ok: bisect.
        while hi - lo > 1 {
            let mid = lo + (hi - lo) / 2;
            if ok(mid) {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        Ok(hi.max(2))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// At the minimum detectable effect the power is the target; with a huge n the effect
    /// approaches the normal-theory value (z_{0.975} + z_{0.8}) / √n = 2.8016 / √n.
    #[test]
    fn power_at_the_solution_is_the_target() {
        for n in [2, 3, 5, 10, 40, 1000] {
            let d = min_detectable_effect(n, ALPHA, POWER).unwrap();
            assert!((power(d, n, ALPHA) - POWER).abs() < 1e-12, "n {n}");
        }
        let n = 1_000_000;
        let d = min_detectable_effect(n, ALPHA, POWER).unwrap();
        let normal = (1.959_963_984_540_054 + 0.841_621_233_572_914_3) / (n as f64).sqrt();
        assert!((d - normal).abs() / normal < 1e-4);
        // At d = 0 the power of a two-sided test is its level.
        assert!((power(0.0, 7, ALPHA) - ALPHA).abs() < 1e-14);
        assert_eq!(min_detectable_effect(1, ALPHA, POWER), None);
    }

    #[test]
    fn seeds_needed_is_the_smallest_sufficient_n() {
        let sd = 10.0;
        for delta in [2.0, 5.0, 10.0, 30.0] {
            let n = seeds_needed(delta, sd).unwrap();
            assert!(min_detectable_difference(n, sd).unwrap() <= delta);
            if n > 2 {
                assert!(min_detectable_difference(n - 1, sd).unwrap() > delta);
            }
        }
        assert_eq!(seeds_needed(1.0, 0.0), Ok(2));
        assert_eq!(seeds_needed(0.0, 1.0), Err(MAX_SEEDS));
        assert_eq!(seeds_needed(1e-6, 1.0), Err(MAX_SEEDS));
    }
}
