//! One-way ANOVA across groups (SPEC §7: across methods at each noise type and ε), matching
//! `scipy.stats.f_oneway`.

use super::distributions::f_sf;

/// The result of a one-way ANOVA (SPEC §7).
///
/// Degenerate input is reported, never a panic or NaN: an undefined statistic is `None` with a
/// `note` saying why; `note` is also set when the result is defined but special (an infinite
/// `F` from zero within-group variance, or empty groups left out). `note` is `None` for an
/// ordinary result.
#[derive(Clone, Debug, PartialEq)]
pub struct Anova {
    /// `F = (SSB / df_between) / (SSW / df_within)`; `Some(+∞)` when every group is constant
    /// but the means differ; `None` when undefined (see `note`).
    pub f: Option<f64>,
    /// `k − 1`, `k` the number of non-empty groups (0 when there are none).
    pub df_between: usize,
    /// `N − k`, `N` the number of values.
    pub df_within: usize,
    /// `P(F_{df_between, df_within} > f)` (survival function, computed directly so tiny values
    /// keep relative accuracy); `Some(0.0)` when `f` is infinite; `None` when `f` is.
    pub p: Option<f64>,
    /// Why `f`/`p` are undefined or special; `None` for an ordinary result.
    pub note: Option<String>,
}

/// Summary of one group: size, mean, sum of squared deviations from the mean.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Group {
    pub n: usize,
    pub mean: f64,
    pub ss: f64,
}

/// Summaries of every group (SPEC §7), or the index of the first group holding a non-finite
/// value. A constant group gets its value as mean and exactly zero `ss`.
pub(crate) fn summarise(groups: &[&[f64]]) -> Result<Vec<Group>, usize> {
    groups
        .iter()
        .enumerate()
        .map(|(gi, g)| {
            if g.iter().any(|x| !x.is_finite()) {
                return Err(gi);
            }
            let n = g.len();
            if n == 0 {
                return Ok(Group {
                    n,
                    mean: 0.0,
                    ss: 0.0,
                });
            }
            if g.iter().all(|&x| x == g[0]) {
                return Ok(Group {
                    n,
                    mean: g[0],
                    ss: 0.0,
                });
            }
            let nf = n as f64;
            let rough = g.iter().sum::<f64>() / nf;
            // One correction pass makes the mean accurate to rounding.
            let mean = rough + g.iter().map(|&x| x - rough).sum::<f64>() / nf;
            let ss = g.iter().map(|&x| (x - mean) * (x - mean)).sum();
            Ok(Group { n, mean, ss })
        })
        .collect()
}

/// Note listing empty groups left out, if any.
pub(crate) fn empty_note(groups: &[Group]) -> Option<String> {
    let empty: Vec<String> = groups
        .iter()
        .enumerate()
        .filter(|(_, g)| g.n == 0)
        .map(|(i, _)| i.to_string())
        .collect();
    (!empty.is_empty()).then(|| {
        format!(
            "empty group(s) {} left out (k = {})",
            empty.join(", "),
            groups.len() - empty.len()
        )
    })
}

/// One-way ANOVA across `groups` (SPEC §7): the F statistic, its degrees of freedom and the
/// p-value from the F distribution's survival function; agrees with `scipy.stats.f_oneway`.
///
/// Degenerate input (documented in [`Anova`]):
/// - a group holding NaN or ±∞: `f` and `p` `None`;
/// - empty groups are left out (noted), the rest is tested;
/// - fewer than two non-empty groups: `None` — no test possible;
/// - `N − k = 0` (every group a single value): `None` — no within-group variance estimate;
/// - zero within-group variance: `F = +∞`, `p = 0` when the means differ; `None` (0/0) when
///   all values are identical.
///
/// A group with a single value is fine as long as another group has two or more.
pub fn one_way(groups: &[&[f64]]) -> Anova {
    let undefined = |df_between, df_within, why: String| Anova {
        f: None,
        df_between,
        df_within,
        p: None,
        note: Some(why),
    };
    let gs = match summarise(groups) {
        Ok(gs) => gs,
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
    let grand = live.iter().map(|g| g.n as f64 * g.mean).sum::<f64>() / n as f64;
    let ssb: f64 = live
        .iter()
        .map(|g| g.n as f64 * (g.mean - grand) * (g.mean - grand))
        .sum();
    let ssw: f64 = live.iter().map(|g| g.ss).sum();
    let all_means_equal = live.iter().all(|g| g.mean == live[0].mean);
    if ssw == 0.0 {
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
    let f = (ssb / dfb as f64) / (ssw / dfw as f64);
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
