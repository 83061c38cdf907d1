//! Tukey's honestly significant difference test (method §7: every pair of methods), with the
//! Tukey–Kramer standard error for unequal group sizes, matching `scipy.stats.tukey_hsd`.

use super::centred::{empty_note, summarise};
use super::distributions::studentized_range_sf;

/// One pair `i < j` of Tukey's HSD (method §7).
///
/// Degenerate input is reported, never a panic or NaN: an undefined quantity is `None` with a
/// `note` saying why; `note` is also set when the result is defined but special (an infinite
/// `q` from zero within-group variance, or empty groups left out of the family). `note` is
/// `None` for an ordinary pair.
#[derive(Clone, Debug, PartialEq)]
pub struct TukeyPair {
    /// Index of the first group (into the slice passed to [`hsd`]).
    pub i: usize,
    /// Index of the second group, `j > i`.
    pub j: usize,
    /// `mean_i − mean_j`; `None` when either group is empty (or holds a non-finite value);
    /// `Some(±∞)` (noted) when the difference exceeds the f64 range, which data near
    /// `±f64::MAX` can reach (`q` and `p` are still computed).
    pub mean_diff: Option<f64>,
    /// Studentized range statistic `|mean_diff| / √(MSE/2 · (1/n_i + 1/n_j))`, MSE the pooled
    /// within-group variance over all non-empty groups; `Some(+∞)` when `MSE = 0` (every
    /// group constant) and the means differ, or when `q` exceeds the f64 range (noted); `None`
    /// when undefined.
    pub q: Option<f64>,
    /// `P(Q > q)` for the studentized range with `k` (non-empty) groups and `N − k` degrees of
    /// freedom, computed directly so tiny values keep relative accuracy; `Some(0.0)` when `q`
    /// is infinite (for a `q` beyond the f64 range the true value is below about 1e-300);
    /// `None` when `q` is.
    pub p: Option<f64>,
    /// `p < alpha`; `false` when `p` is `None`.
    pub reject: bool,
    /// Why something is undefined or special; `None` for an ordinary pair.
    pub note: Option<String>,
}

/// Tukey's HSD for every pair `i < j` of `groups` (method §7), in the order (0,1), (0,2), …,
/// (1,2), …: mean difference, studentized range `q`, p-value and `reject = p < alpha`; agrees
/// with `scipy.stats.tukey_hsd` (Tukey–Kramer for unequal sizes).
///
/// Always returns all `k(k−1)/2` pairs of the groups passed (none for fewer than two groups).
/// Degenerate input (documented in [`TukeyPair`]):
/// - a group holding NaN or ±∞: every pair undefined;
/// - an empty group: its pairs undefined; it is left out of the family (`k`, `N`), noted on
///   the other pairs;
/// - `N − k = 0` (every group a single value): `q` and `p` undefined;
/// - zero pooled variance (every group constant): `q = +∞`, `p = 0` for pairs whose means
///   differ, undefined (0/0) for pairs with equal means;
/// - a pooled variance so small next to a squared mean difference that `q` exceeds the f64
///   range: `q = +∞`, `p = 0`, noted.
///
/// The result does not depend on the offset or the scale of the data: `q` and `p` for `x` and
/// for `a·x + b` agree to rounding wherever `a·x + b` represents `x`, and `mean_diff` scales
/// by `a` (the sums of squares are of centred, rescaled values), so values near 1e±200 neither
/// overflow nor underflow and a common offset like 1e12 costs no digits.
pub fn hsd(groups: &[&[f64]], alpha: f64) -> Vec<TukeyPair> {
    let pairs = (0..groups.len()).flat_map(|i| (i + 1..groups.len()).map(move |j| (i, j)));
    let blank = |i, j, why: String| TukeyPair {
        i,
        j,
        mean_diff: None,
        q: None,
        p: None,
        reject: false,
        note: Some(why),
    };
    let summaries = match summarise(groups) {
        Ok(s) => s,
        Err(gi) => {
            return pairs
                .map(|(i, j)| blank(i, j, format!("group {gi} holds a non-finite value")))
                .collect()
        }
    };
    let gs = &summaries.groups;
    let empty = empty_note(gs);
    let k = gs.iter().filter(|g| g.n > 0).count();
    let n: usize = gs.iter().map(|g| g.n).sum();
    let df = n - k;
    let all_constant = gs.iter().all(|g| g.constant);
    // In the centred, scaled units of `summarise`: q is scale-free.
    let mse = gs.iter().map(|g| g.ss).sum::<f64>() / df as f64;
    pairs
        .map(|(i, j)| {
            let (gi, gj) = (gs[i], gs[j]);
            if gi.n == 0 || gj.n == 0 {
                let which = if gi.n == 0 { i } else { j };
                return blank(i, j, format!("group {which} is empty"));
            }
            let dw = gi.mean - gj.mean;
            let diff = summaries.to_data_units(dw);
            let mut notes = Vec::new();
            if diff.is_infinite() {
                notes.push("the mean difference exceeds the f64 range".to_string());
            }
            let mut pair = TukeyPair {
                mean_diff: Some(diff),
                ..blank(i, j, String::new())
            };
            let mut finish = |mut pair: TukeyPair, why: Option<&str>| {
                notes.extend(why.map(str::to_string));
                notes.extend(empty.clone());
                pair.note = (!notes.is_empty()).then(|| notes.join("; "));
                pair
            };
            if df == 0 {
                return finish(
                    pair,
                    Some("no within-group degrees of freedom: every group holds a single value"),
                );
            }
            if all_constant {
                if dw == 0.0 {
                    return finish(
                        pair,
                        Some("zero within-group variance and equal means: q = 0/0 is undefined"),
                    );
                }
                pair.q = Some(f64::INFINITY);
                pair.p = Some(0.0);
                pair.reject = 0.0 < alpha;
                return finish(
                    pair,
                    Some("zero within-group variance with differing means: q is infinite"),
                );
            }
            let se = (0.5 * mse * (1.0 / gi.n as f64 + 1.0 / gj.n as f64)).sqrt();
            let q = if dw == 0.0 { 0.0 } else { dw.abs() / se };
            if q.is_infinite() {
                pair.q = Some(f64::INFINITY);
                pair.p = Some(0.0);
                pair.reject = 0.0 < alpha;
                return finish(
                    pair,
                    Some(
                        "the pooled variance is negligible next to the mean difference: \
                         q exceeds the f64 range",
                    ),
                );
            }
            let p = studentized_range_sf(q, k, df as f64);
            pair.q = Some(q);
            pair.p = Some(p);
            pair.reject = p < alpha;
            finish(pair, None)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, rel: f64) -> bool {
        (a - b).abs() <= rel * b.abs()
    }

    #[test]
    fn two_groups_is_a_t_test() {
        // With k = 2, q = √2·|t| and P(Q > q) is the two-sided t-test p-value. Groups
        // [1, 2, 3] and [3, 4, 5]: diff −2, MSE = (2 + 2)/4 = 1, se = √(½·⅔) = 1/√3, q = 2√3,
        // t = q/√2 = √6 with 4 df, whose two-sided p-value is 1 − c(3 − c²)/2, c = t/√(t² + 4)
        // (= 0.0704839969…).
        let r = hsd(&[&[1.0, 2.0, 3.0], &[3.0, 4.0, 5.0]], 0.05);
        assert_eq!(r.len(), 1);
        let p = &r[0];
        assert_eq!((p.i, p.j), (0, 1));
        assert!(close(p.mean_diff.unwrap(), -2.0, 1e-15));
        assert!(close(p.q.unwrap(), 2.0 * 3f64.sqrt(), 1e-14));
        let t = 6f64.sqrt();
        let c = t / (t * t + 4.0).sqrt();
        let exact = 1.0 - c * (3.0 - c * c) / 2.0;
        assert!(
            close(p.p.unwrap(), exact, 1e-10),
            "{} vs {exact}",
            p.p.unwrap()
        );
        assert!(!p.reject);
        assert!(hsd(&[&[1.0, 2.0, 3.0], &[3.0, 4.0, 5.0]], 0.1)[0].reject);
        assert_eq!(p.note, None);
    }

    #[test]
    fn pair_order_and_kramer_se() {
        let r = hsd(
            &[&[0.0, 2.0], &[1.0, 2.0, 3.0], &[10.0, 12.0, 14.0, 16.0]],
            0.05,
        );
        let ij: Vec<(usize, usize)> = r.iter().map(|p| (p.i, p.j)).collect();
        assert_eq!(ij, vec![(0, 1), (0, 2), (1, 2)]);
        // SSW = 2 + 2 + 20 = 24, df = 9 − 3 = 6, MSE = 4; pair (0, 2): diff −12,
        // se = √(2·(½ + ¼)) = √1.5.
        assert!(close(r[1].q.unwrap(), 12.0 / 1.5f64.sqrt(), 1e-14));
        assert!(r[1].reject && !r[0].reject);
    }

    #[test]
    fn degenerate_inputs() {
        assert!(hsd(&[&[1.0, 2.0]], 0.05).is_empty());
        assert!(hsd(&[], 0.05).is_empty());

        let r = hsd(&[&[1.0, 1.0], &[2.0, 2.0], &[1.0, 1.0]], 0.05);
        assert_eq!(
            (r[0].q, r[0].p, r[0].reject),
            (Some(f64::INFINITY), Some(0.0), true)
        );
        assert_eq!((r[1].q, r[1].p, r[1].reject), (None, None, false));
        assert_eq!(r[1].mean_diff, Some(0.0));
        assert!(r[1].note.as_ref().unwrap().contains("0/0"));

        let r = hsd(&[&[1.0], &[2.0]], 0.05);
        assert_eq!((r[0].mean_diff, r[0].q, r[0].p), (Some(-1.0), None, None));

        let r = hsd(&[&[1.0, 2.0], &[], &[3.0, 5.0]], 0.05);
        assert_eq!(r.len(), 3);
        assert_eq!((r[0].mean_diff, r[0].q), (None, None));
        assert!(r[0].note.as_ref().unwrap().contains("group 1 is empty"));
        assert!(r[1].p.is_some());
        assert!(r[1].note.as_ref().unwrap().contains("k = 2"));
        // Same as the test without the empty group.
        let direct = hsd(&[&[1.0, 2.0], &[3.0, 5.0]], 0.05);
        assert_eq!((r[1].q, r[1].p), (direct[0].q, direct[0].p));

        let r = hsd(&[&[1.0, f64::INFINITY], &[3.0, 5.0]], 0.05);
        assert_eq!((r[0].mean_diff, r[0].q, r[0].p), (None, None, None));
    }
}
