//! The paired t-test (method §9): `t = d̄ / (s_d / √n)` on the paired differences
//! `d_s = a_s − b_s`, `n − 1` degrees of freedom, two-sided, as `scipy.stats.ttest_rel`.

use super::student::t_two_sided;

/// The mean, standard deviation (`n − 1`) and count of paired differences (method §9).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Differences {
    /// Number of pairs `n`.
    pub n: usize,
    /// Mean difference `d̄`; `None` for `n = 0`.
    pub mean: Option<f64>,
    /// Sample standard deviation `s_d` (divisor `n − 1`); `None` for `n < 2`.
    pub sd: Option<f64>,
}

/// `d̄`, `s_d` and `n` of `d` (two passes: the mean, then the centred sum of squares, as
/// numpy's `mean` and `var(ddof=1)`). Every value must be finite.
///
/// The sums are formed on `d` divided by a power of two near its largest magnitude and scaled
/// back, so values near 1e±200 neither overflow nor underflow the sum of squares; for any other
/// data this gives the same bits as the plain sums (scaling by a power of two is exact).
pub fn differences(d: &[f64]) -> Differences {
    let n = d.len();
    if n == 0 {
        return Differences {
            n,
            mean: None,
            sd: None,
        };
    }
    let scale = pow2_scale(d);
    let mean_s = d.iter().map(|x| x / scale).sum::<f64>() / n as f64;
    let sd = (n >= 2).then(|| {
        let ss: f64 = d
            .iter()
            .map(|x| (x / scale - mean_s) * (x / scale - mean_s))
            .sum();
        (ss / (n - 1) as f64).sqrt() * scale
    });
    Differences {
        n,
        mean: Some(mean_s * scale),
        sd,
    }
}

/// The power of two `2^⌊log₂ max|d|⌋` (1 when every value is 0 or one is not finite).
pub(crate) fn pow2_scale(d: &[f64]) -> f64 {
    let max = d.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    if max > 0.0 && max.is_finite() {
        2f64.powi(max.log2().floor() as i32)
    } else {
        1.0
    }
}

/// A paired t-test (method §9).
#[derive(Clone, Debug, PartialEq)]
pub struct PairedT {
    /// The differences it was computed from.
    pub diff: Differences,
    /// `t = d̄ / (s_d / √n)`; `None` when undefined (`n < 2` or `s_d = 0`).
    pub t: Option<f64>,
    /// Degrees of freedom `n − 1`.
    pub df: usize,
    /// Two-sided p-value `P(|T_{n−1}| > |t|)`; `None` when `t` is.
    pub p: Option<f64>,
    /// Why the test is undefined; `None` when it is defined.
    pub note: Option<String>,
}

/// The two-sided paired t-test on the differences `d` (method §9), as
/// `scipy.stats.ttest_rel(a, b)` with `d = a − b`. Undefined (with a note, never NaN) for fewer
/// than two pairs and for differences without spread (`s_d = 0`: every pair differs by the
/// same amount, zero or not).
pub fn paired_t(d: &[f64]) -> PairedT {
    let diff = differences(d);
    let df = diff.n.saturating_sub(1);
    let undefined = |why: String| PairedT {
        diff,
        t: None,
        df,
        p: None,
        note: Some(why),
    };
    if d.iter().any(|x| !x.is_finite()) {
        return undefined("a paired difference is not finite".into());
    }
    let (Some(mean), Some(sd)) = (diff.mean, diff.sd) else {
        return undefined(format!(
            "{} pair{}: the paired t-test needs at least 2",
            diff.n,
            if diff.n == 1 { "" } else { "s" }
        ));
    };
    if sd == 0.0 {
        return undefined(if mean == 0.0 {
            "every paired difference is 0: the paired t-test is undefined".into()
        } else {
            format!("every paired difference is {mean}: no spread, the paired t-test is undefined")
        });
    }
    // t from the scaled mean and deviation: no overflow or underflow in sd / √n either.
    let scale = pow2_scale(d);
    let t = (mean / scale) / ((sd / scale) / (diff.n as f64).sqrt());
    PairedT {
        diff,
        t: Some(t),
        df,
        p: Some(t_two_sided(t, df as f64)),
        note: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// By hand: d = (1, 2, 3, 4, 5): d̄ = 3, s_d = √2.5, t = 3 / (√2.5 / √5) = 3√2 = 4.2426…,
    /// df = 4; P(|T₄| > 3√2) = 0.0132356… (for df 4 the tail has a closed form,
    /// `P(T > t) = 1/2 − (3/4)·u·(1 − u²/3)` with `u = t/√(t² + 4)`).
    #[test]
    fn known_answer() {
        let r = paired_t(&[1.0, 2.0, 3.0, 4.0, 5.0]);
        let t = r.t.unwrap();
        assert!((t - 3.0 * 2f64.sqrt()).abs() < 1e-14);
        assert_eq!(r.df, 4);
        let u = t / (t * t + 4.0).sqrt();
        let p = 2.0 * (0.5 - 0.75 * u * (1.0 - u * u / 3.0));
        assert!(
            (r.p.unwrap() - p).abs() < 1e-15 * 10.0,
            "{} vs {p}",
            r.p.unwrap()
        );
        // scipy.stats.ttest_rel([1, 2, 3, 4, 5], [0] * 5).pvalue = 0.01323559956368269.
        assert!((r.p.unwrap() - 0.013_235_599_563_682_69).abs() < 1e-15);
    }

    /// The test does not depend on the scale of the data: at ×1e200 and ×1e-200 (whose
    /// squares overflow and underflow) t and p are those of the unscaled data.
    #[test]
    fn scale_does_not_matter() {
        let d = [3.0, -1.0, 4.0, 1.5, 9.0, 2.6];
        let r = paired_t(&d);
        for a in [1e200, 1e-200, -1e150, 2f64.powi(1000), 1e-300] {
            let scaled: Vec<f64> = d.iter().map(|x| a * x).collect();
            let s = paired_t(&scaled);
            let t = s.t.unwrap();
            let what = format!("×{a:e}");
            assert!(
                (t - r.t.unwrap() * a.signum()).abs() <= 1e-14 * t.abs(),
                "{what}"
            );
            assert!((s.p.unwrap() - r.p.unwrap()).abs() <= 1e-14, "{what}");
            let mean = s.diff.mean.unwrap();
            assert!((mean / a - r.diff.mean.unwrap()).abs() <= 1e-12, "{what}");
        }
    }

    #[test]
    fn undefined_cases_say_why() {
        let one = paired_t(&[2.0]);
        assert_eq!((one.t, one.p), (None, None));
        assert!(one.note.unwrap().contains("at least 2"));
        let zero = paired_t(&[0.0, 0.0, 0.0]);
        assert!(zero.p.is_none() && zero.note.unwrap().contains("every paired difference is 0"));
        let constant = paired_t(&[1.5, 1.5]);
        assert!(constant.p.is_none() && constant.note.unwrap().contains("no spread"));
        assert_eq!(constant.diff.mean, Some(1.5));
        let empty = paired_t(&[]);
        assert_eq!(empty.diff.mean, None);
    }
}
