//! One-way ANOVA across groups (method §7: across methods at each noise type and ε), matching
//! `scipy.stats.f_oneway`.

use super::centred::{empty_note, summarise, Group};
use super::distributions::{beta_inc_pair, f_sf};

/// The result of a one-way ANOVA (method §7).
///
/// Degenerate input is reported, never a panic or NaN: an undefined statistic is `None` with a
/// `note` saying why; `note` is also set when the result is defined but special (an infinite
/// `F` from zero within-group variance or beyond the f64 range, or empty groups left out).
/// `note` is `None` for an ordinary result.
#[derive(Clone, Debug, PartialEq)]
pub struct Anova {
    /// `F = (SSB / df_between) / (SSW / df_within)`; `Some(+∞)` when every group is constant
    /// but the means differ, or when `F` exceeds the f64 range (noted); `None` when undefined
    /// (see `note`).
    pub f: Option<f64>,
    /// `k − 1`, `k` the number of non-empty groups (0 when there are none).
    pub df_between: usize,
    /// `N − k`, `N` the number of values.
    pub df_within: usize,
    /// `P(F_{df_between, df_within} > f)` (survival function, computed directly so tiny values
    /// keep relative accuracy); `Some(0.0)` when every group is constant, from the sums of
    /// squares directly when `f` exceeds the f64 range; `None` when `f` is.
    pub p: Option<f64>,
    /// Why `f`/`p` are undefined or special; `None` for an ordinary result.
    pub note: Option<String>,
}

/// One-way ANOVA across `groups` (method §7): the F statistic, its degrees of freedom and the
/// p-value from the F distribution's survival function; agrees with `scipy.stats.f_oneway`.
///
/// Degenerate input (documented in [`Anova`]):
/// - a group holding NaN or ±∞: `f` and `p` `None`;
/// - empty groups are left out (noted), the rest is tested;
/// - fewer than two non-empty groups: `None` — no test possible;
/// - `N − k = 0` (every group a single value): `None` — no within-group variance estimate;
/// - zero within-group variance (every group constant): `F = +∞`, `p = 0` when the means
///   differ; `None` (0/0) when all values are identical;
/// - a within-group variance so small next to the between-group one that `F` exceeds the f64
///   range (about 1.8e308): `F = +∞` (noted) and `p` computed from the sums of squares
///   themselves, `I_{SSW/SST}(df_within/2, df_between/2)`.
///
/// A group with a single value is fine as long as another group has two or more.
///
/// The result does not depend on the offset or the scale of the data: `F` and `p` for `x` and
/// for `a·x + b` agree to rounding wherever `a·x + b` represents `x` (the sums of squares are
/// of centred, rescaled values), so values near 1e±200 neither overflow nor underflow and a
/// common offset like 1e12 costs no digits.
pub fn one_way(groups: &[&[f64]]) -> Anova {
    let undefined = |df_between, df_within, why: String| Anova {
        f: None,
        df_between,
        df_within,
        p: None,
        note: Some(why),
    };
    let gs = match summarise(groups) {
        Ok(s) => s.groups,
        Err(gi) => return undefined(0, 0, format!("group {gi} holds a non-finite value")),
    };
    let empty = empty_note(&gs);
    let join = |why: &str| match &empty {
        Some(e) => format!("{why}; {e}"),
        None => why.to_string(),
    };
    let live: Vec<Group> = gs.into_iter().filter(|g| g.n > 0).collect();
    let k = live.len();
    let n: usize = live.iter().map(|g| g.n).sum();
    if k < 2 {
        return undefined(
            k.saturating_sub(1),
            n.saturating_sub(k),
            join(&format!(
                "a one-way ANOVA needs at least two non-empty groups (got {k})"
            )),
        );
    }
    let (dfb, dfw) = (k - 1, n - k);
    if dfw == 0 {
        return undefined(
            dfb,
            dfw,
            join("no within-group degrees of freedom: every group holds a single value"),
        );
    }
    // Sums of squares of the centred, scaled values (see `centred`): F is a ratio of them.
    let grand = live.iter().map(|g| g.n as f64 * g.mean).sum::<f64>() / n as f64;
    let ssb: f64 = live
        .iter()
        .map(|g| g.n as f64 * (g.mean - grand) * (g.mean - grand))
        .sum();
    let ssw: f64 = live.iter().map(|g| g.ss).sum();
    let all_means_equal = live.iter().all(|g| g.mean == live[0].mean);
    if live.iter().all(|g| g.constant) {
        if all_means_equal {
            return undefined(
                dfb,
                dfw,
                join("all values are identical: F = 0/0 is undefined"),
            );
        }
        return Anova {
            f: Some(f64::INFINITY),
            df_between: dfb,
            df_within: dfw,
            p: Some(0.0),
            note: Some(join(
                "zero within-group variance with differing means: F is infinite",
            )),
        };
    }
    let ssb = if all_means_equal { 0.0 } else { ssb };
    // SSW + SSB ≥ 2^509 (see `centred`), so at most one of them can underflow.
    let f = if ssb == 0.0 {
        0.0
    } else {
        (ssb / dfb as f64) / (ssw / dfw as f64)
    };
    if f.is_infinite() {
        // P(F > f) = I_y(dfw/2, dfb/2) with y = dfw/(dfw + dfb·f) = SSW/(SSW + SSB).
        let total = ssb + ssw;
        let (_, p) = beta_inc_pair(0.5 * dfb as f64, 0.5 * dfw as f64, ssb / total, ssw / total);
        return Anova {
            f: Some(f64::INFINITY),
            df_between: dfb,
            df_within: dfw,
            p: Some(p),
            note: Some(join(
                "the within-group variance is negligible next to the between-group \
                 variance: F exceeds the f64 range",
            )),
        };
    }
    Anova {
        f: Some(f),
        df_between: dfb,
        df_within: dfw,
        p: Some(f_sf(f, dfb as f64, dfw as f64)),
        note: empty,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, rel: f64) -> bool {
        (a - b).abs() <= rel * b.abs()
    }

    #[test]
    fn hand_computed_example() {
        // Means 2, 4, 6 (n = 3 each), grand mean 4: SSB = 3·(4 + 0 + 4) = 24, SSW = 3·2 = 6.
        // F = (24/2)/(6/6) = 12; with 2 and 6 df, sf(12) = (1 + 2·12/6)^(−3) = 5^(−3) = 0.008.
        let r = one_way(&[&[1.0, 2.0, 3.0], &[3.0, 4.0, 5.0], &[5.0, 6.0, 7.0]]);
        assert_eq!((r.df_between, r.df_within), (2, 6));
        assert!(close(r.f.unwrap(), 12.0, 1e-14));
        assert!(close(r.p.unwrap(), 0.008, 1e-12));
        assert_eq!(r.note, None);
    }

    #[test]
    fn unequal_sizes_and_singleton_group() {
        // Groups [0, 2] (mean 1, ss 2) and [4] (mean 4): grand 2, SSB = 2·1 + 1·4 = 6, SSW = 2,
        // F = (6/1)/(2/1) = 3; F(1, 1) sf(3) = 1 − (2/π)·atan(√3) = 1/3.
        let r = one_way(&[&[0.0, 2.0], &[4.0]]);
        assert!(close(r.f.unwrap(), 3.0, 1e-14));
        assert!(close(r.p.unwrap(), 1.0 / 3.0, 1e-12));
    }

    #[test]
    fn equal_means_give_f_zero() {
        let r = one_way(&[&[1.0, 3.0], &[0.0, 4.0]]);
        assert_eq!(r.f, Some(0.0));
        assert_eq!(r.p, Some(1.0));
    }

    #[test]
    fn degenerate_inputs() {
        let r = one_way(&[&[1.0, 1.0], &[2.0, 2.0, 2.0]]);
        assert_eq!(r.f, Some(f64::INFINITY));
        assert_eq!(r.p, Some(0.0));
        assert!(r.note.unwrap().contains("infinite"));

        let r = one_way(&[&[1.0, 1.0], &[1.0, 1.0, 1.0]]);
        assert_eq!((r.f, r.p), (None, None));
        assert!(r.note.unwrap().contains("identical"));

        let r = one_way(&[&[1.0, 2.0, 3.0]]);
        assert_eq!((r.f, r.p, r.df_between, r.df_within), (None, None, 0, 2));
        assert!(r.note.unwrap().contains("at least two"));

        let r = one_way(&[]);
        assert_eq!((r.f, r.p), (None, None));

        let r = one_way(&[&[1.0], &[2.0], &[5.0]]);
        assert_eq!((r.f, r.p, r.df_within), (None, None, 0));
        assert!(r.note.unwrap().contains("single value"));

        let r = one_way(&[&[1.0, f64::NAN], &[2.0, 3.0]]);
        assert_eq!((r.f, r.p), (None, None));
        assert!(r.note.unwrap().contains("group 0"));

        let r = one_way(&[&[], &[]]);
        assert_eq!((r.f, r.p), (None, None));
    }

    #[test]
    fn empty_groups_are_left_out() {
        let full = one_way(&[&[1.0, 2.0, 3.0], &[3.0, 4.0, 5.0], &[5.0, 6.0, 7.0]]);
        let r = one_way(&[&[1.0, 2.0, 3.0], &[], &[3.0, 4.0, 5.0], &[5.0, 6.0, 7.0]]);
        assert_eq!((r.f, r.p), (full.f, full.p));
        assert!(r.note.unwrap().contains("empty group(s) 1"));
    }
}
