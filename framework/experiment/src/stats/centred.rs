//! Group summaries for ANOVA and Tukey's HSD (method §7), centred and scaled so that the sums of
//! squares neither overflow, underflow nor cancel (issue 10).
//!
//! The data are moved and stretched before anything is summed: `w = (x·2^-e₁ − c)·2^s`, with
//! `2^e₁` the binade of the largest `|x|`, `c` one of the (scaled) values and `2^s` putting the
//! largest `|w|` in `[2^255, 2^256)`. Powers of two scale exactly, and subtracting `c` — a value
//! of the data — is exact for values near it (Sterbenz) and otherwise rounds to half an ulp of
//! the difference, as good as the data allow. So:
//!
//! - a common offset does not cost digits: the means are of deviations from `c`, not of
//!   `1e12 + …` (whose rounding, ulp(1e12)/2 ≈ 6e-5, was an error in every mean difference);
//! - the scale of the data does not matter: `w` is the same for `x` and `2^k·x`, and near it for
//!   any `a·x`, so `F` and `q` (ratios of sums of squares of `w`) are scale-free, and values near
//!   1e200 or 1e-170 no longer overflow or underflow when squared;
//! - the squares keep clear of the f64 limits: the total sum of squares is at least
//!   `2^(2·255)/2` (the range is at least the largest `|w|`, `c` being a value) and at most
//!   `N·2^514`, so a within- or between-group sum of squares underflows only when it is below
//!   `2^-1530` of the total — when `F` or `q` is beyond the f64 range anyway.
//!
//! Values below `2^-1074` of the largest `|x|` are flushed to zero by the first scaling; that
//! is far below the rounding of the larger values, so nothing observable is lost.

/// Summary of one group, in the centred and scaled units `w` (see the module docs).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Group {
    /// Number of values.
    pub n: usize,
    /// Mean of `w` (0 for an empty group).
    pub mean: f64,
    /// Sum of squared deviations of `w` from `mean`; exactly 0 for a constant group.
    pub ss: f64,
    /// Every value is the same (true for an empty group): `ss` is exactly 0 because the group
    /// has no spread, not because the squares underflowed.
    pub constant: bool,
}

/// The summaries of every group and the scale that maps `w` back to the data's units.
#[derive(Clone, Debug)]
pub(crate) struct Summaries {
    /// One summary per group, in the order given.
    pub groups: Vec<Group>,
    /// `x − x' = (w − w')·2^unscale` for two values `x`, `x'` of the data.
    unscale: i32,
}

impl Summaries {
    /// A difference of `w` (e.g. of two group means) in the data's units; ±∞ if it exceeds
    /// the f64 range (a difference of two finite values can: up to `2·f64::MAX`).
    pub fn to_data_units(&self, dw: f64) -> f64 {
        libm::scalbn(dw, self.unscale)
    }
}

/// The exponent `e` with `|x|·2^-e` in `[0.5, 1)`, for finite non-zero `x`.
fn binade(x: f64) -> i32 {
    libm::frexp(x).1
}

/// The largest `|w|` lies in `[2^(TOP−1), 2^TOP)` (see the module docs).
const TOP: i32 = 256;

/// Summaries of every group (method §7), or the index of the first group holding a non-finite
/// value. A constant group gets its (centred, scaled) value as mean and exactly zero `ss`.
pub(crate) fn summarise(groups: &[&[f64]]) -> Result<Summaries, usize> {
    if let Some(gi) = groups.iter().position(|g| g.iter().any(|x| !x.is_finite())) {
        return Err(gi);
    }
    let values = || groups.iter().flat_map(|g| g.iter().copied());
    let largest = values().fold(0.0f64, |m, x| m.max(x.abs()));
    // Scale into [-1, 1], then centre on a value of the data: |u − c| ≤ 2, no overflow.
    let e1 = if largest > 0.0 { binade(largest) } else { 0 };
    let first = values().next().map_or(0.0, |x| libm::scalbn(x, -e1));
    let centred = |x: f64| libm::scalbn(x, -e1) - first;
    let spread = values().fold(0.0f64, |m, x| m.max(centred(x).abs()));
    // Then stretch the deviations to the middle of the exponent range (exact: a power of two).
    let s = if spread > 0.0 {
        TOP - binade(spread)
    } else {
        0
    };
    let w = |x: f64| libm::scalbn(centred(x), s);
    let summaries = groups
        .iter()
        .map(|g| {
            let n = g.len();
            let Some(&x0) = g.first() else {
                return Group {
                    n,
                    mean: 0.0,
                    ss: 0.0,
                    constant: true,
                };
            };
            // Decided on the data, not on `w`: a value flushed to zero by the scaling must not
            // make a group look constant.
            if g.iter().all(|&x| x == x0) {
                return Group {
                    n,
                    mean: w(x0),
                    ss: 0.0,
                    constant: true,
                };
            }
            let ws: Vec<f64> = g.iter().map(|&x| w(x)).collect();
            let nf = n as f64;
            let rough = ws.iter().sum::<f64>() / nf;
            // One correction pass makes the mean accurate to rounding.
            let mean = rough + ws.iter().map(|&v| v - rough).sum::<f64>() / nf;
            let ss = ws.iter().map(|&v| (v - mean) * (v - mean)).sum();
            Group {
                n,
                mean,
                ss,
                constant: false,
            }
        })
        .collect();
    Ok(Summaries {
        groups: summaries,
        unscale: e1 - s,
    })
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centred_values_are_exact_and_scale_free() {
        // Values 1e12 + {0, 1, 5}·2⁻¹³ are exact; their deviations from the first value, and
        // so their mean deviation 2·2⁻¹³, are recovered exactly, whatever the power-of-two
        // scale.
        let d = 2f64.powi(-13);
        for scale in [1.0, 2f64.powi(900), 2f64.powi(-900)] {
            let g = [1e12 * scale, (1e12 + d) * scale, (1e12 + 5.0 * d) * scale];
            let s = summarise(&[&g]).unwrap();
            let m = s.groups[0].mean;
            assert_eq!(s.to_data_units(m), 2.0 * d * scale);
            assert!(m.abs() >= 2f64.powi(TOP - 2) && m.abs() < 2f64.powi(TOP));
        }
    }

    #[test]
    fn constant_and_empty_groups() {
        let s = summarise(&[&[], &[0.1, 0.1, 0.1], &[0.1, 0.3]]).unwrap();
        let g = &s.groups;
        assert!(g[0].constant && g[0].n == 0);
        assert!(g[1].constant && g[1].ss == 0.0 && g[1].mean == 0.0);
        assert!(!g[2].constant && g[2].ss > 0.0);
        let s = summarise(&[&[0.0, 0.0], &[]]).unwrap();
        assert!(s.groups[0].constant && s.groups[0].mean == 0.0);
        assert_eq!(summarise(&[&[1.0], &[f64::NAN]]).unwrap_err(), 1);
        assert!(summarise(&[]).unwrap().groups.is_empty());
    }
}
