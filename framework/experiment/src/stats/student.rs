//! Student's t distribution and the noncentral t distribution, behind the paired t-test and
//! its power (method §9).
//!
//! - [`t_sf`], [`t_two_sided`]: upper and two-sided tails of Student's t, computed directly
//!   from the regularized incomplete beta function (`P(|T| > t) = I_{ν/(ν+t²)}(ν/2, 1/2)`), so
//!   small p-values keep their relative accuracy.
//! - [`t_isf`]: the upper quantile (`t` with `P(T > t) = p`), by bisection refined with Newton
//!   steps on [`t_sf`].
//! - [`nct_cdf`], [`nct_sf`]: the noncentral t distribution by Lenth's series (Applied
//!   Statistics algorithm AS 243, 1989): a Poisson mixture of incomplete beta functions
//!   summed until its error bound falls below 1e-15.
//!
//! Invalid parameters (`df` not positive, a NaN argument) give NaN; the callers in this crate
//! never pass them.

use super::distributions::{beta_inc_pair, normal_sf};

/// `P(T > t)` for Student's t with `df` degrees of freedom (method §9), computed directly
/// (never as `1 − cdf` in the upper tail).
pub fn t_sf(t: f64, df: f64) -> f64 {
    if t.is_nan() || df.is_nan() || df <= 0.0 {
        return f64::NAN;
    }
    if t == f64::INFINITY {
        return 0.0;
    }
    if t == f64::NEG_INFINITY {
        return 1.0;
    }
    let half = 0.5 * two_sided_from_abs(t.abs(), df);
    if t >= 0.0 {
        half
    } else {
        1.0 - half
    }
}

/// The two-sided tail `P(|T| > |t|)` of Student's t with `df` degrees of freedom: the p-value
/// of a two-sided t-test (method §9), `min(1, 2 · P(T > |t|))` as scipy computes it.
pub fn t_two_sided(t: f64, df: f64) -> f64 {
    if t.is_nan() || df.is_nan() || df <= 0.0 {
        return f64::NAN;
    }
    if t.is_infinite() {
        return 0.0;
    }
    two_sided_from_abs(t.abs(), df).min(1.0)
}

/// `P(|T| > a)` for `a ≥ 0`: `I_x(ν/2, 1/2)` with `x = ν/(ν + a²)`, `1 − x = a²/(ν + a²)`
/// each formed directly.
fn two_sided_from_abs(a: f64, df: f64) -> f64 {
    if a == 0.0 {
        return 1.0;
    }
    if df.is_infinite() {
        return 2.0 * normal_sf(a);
    }
    let a2 = a * a;
    let (x, y) = if a2.is_finite() {
        let den = df + a2;
        (df / den, a2 / den)
    } else {
        // a² beyond the f64 range: x = ν/a² underflows gracefully via (ν/a)/a.
        ((df / a) / a, 1.0)
    };
    beta_inc_pair(0.5 * df, 0.5, x, y).0
}

/// Density of Student's t at `t`.
fn t_pdf(t: f64, df: f64) -> f64 {
    let ln_c = libm::lgamma(0.5 * (df + 1.0))
        - libm::lgamma(0.5 * df)
        - 0.5 * (df * std::f64::consts::PI).ln();
    (ln_c - 0.5 * (df + 1.0) * (t * t / df).ln_1p()).exp()
}

/// The upper quantile of Student's t: the `t` with `P(T > t) = p` (scipy's `t.isf`), for
/// `0 < p < 1` and `df > 0` (method §9: the critical value of the paired t-test). NaN
/// outside that domain; `+∞` for `p = 0`, `−∞` for `p = 1`.
pub fn t_isf(p: f64, df: f64) -> f64 {
    if p.is_nan() || df.is_nan() || df <= 0.0 || !(0.0..=1.0).contains(&p) {
        return f64::NAN;
    }
    if p == 0.0 {
        return f64::INFINITY;
    }
    if p == 1.0 {
        return f64::NEG_INFINITY;
    }
    if p > 0.5 {
        return -t_isf(1.0 - p, df);
    }
    if p == 0.5 {
        return 0.0;
    }
    // Bracket [lo, hi] with sf(lo) ≥ p > sf(hi), then bisect.
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    while t_sf(hi, df) >= p {
        lo = hi;
        hi *= 2.0;
        if !hi.is_finite() {
            return f64::INFINITY;
        }
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if t_sf(mid, df) >= p {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-15 * hi {
            break;
        }
    }
    // Two Newton steps on the (smooth, monotone) survival function polish the last bits.
    let mut t = 0.5 * (lo + hi);
    for _ in 0..2 {
        let step = (t_sf(t, df) - p) / t_pdf(t, df);
        let next = t + step;
        if next.is_finite() && next >= lo && next <= hi {
            t = next;
        }
    }
    t
}

/// `P(T ≤ t)` for the noncentral t distribution with `df` degrees of freedom and
/// noncentrality `delta` (method §9: the power of the paired t-test), by Lenth's algorithm
/// AS 243.
///
/// Accurate to about 1e-14 absolute for the noncentralities a power calculation needs
/// (`|δ| ≲ 37`; beyond that the Poisson weights underflow and the value returned is the
/// normal limit `Φ(t − δ)` of a very large noncentrality, used only far from any power of
/// interest).
pub fn nct_cdf(t: f64, df: f64, delta: f64) -> f64 {
    if t.is_nan() || df.is_nan() || delta.is_nan() || df <= 0.0 {
        return f64::NAN;
    }
    if t == f64::INFINITY {
        return 1.0;
    }
    if t == f64::NEG_INFINITY {
        return 0.0;
    }
    if t >= 0.0 {
        lenth(t, df, delta)
    } else {
        // P(T ≤ t) = 1 − P(T' ≤ −t) for T' with noncentrality −δ.
        (1.0 - lenth(-t, df, -delta)).clamp(0.0, 1.0)
    }
}

/// `P(T > t)` for the noncentral t distribution (see [`nct_cdf`]).
pub fn nct_sf(t: f64, df: f64, delta: f64) -> f64 {
    if t.is_nan() || df.is_nan() || delta.is_nan() || df <= 0.0 {
        return f64::NAN;
    }
    if t >= 0.0 {
        (1.0 - lenth(t, df, delta)).clamp(0.0, 1.0)
    } else {
        lenth(-t, df, -delta).clamp(0.0, 1.0)
    }
}

/// AS 243 for `t ≥ 0`: `P(T ≤ t) = Φ(−δ) + Σ_j [p_j I_x(j + 1/2, ν/2) + q_j I_x(j + 1, ν/2)]`
/// with `x = t²/(t² + ν)` and Poisson weights `p_j = e^{−δ²/2} (δ²/2)^j / (2 j!)`,
/// `q_j = δ e^{−δ²/2} (δ²/2)^j / (√2 Γ(j + 3/2))`; the incomplete beta functions by their
/// downward recurrences from one evaluation each.
fn lenth(t: f64, df: f64, delta: f64) -> f64 {
    const ERRMAX: f64 = 1e-15;
    const ITRMAX: u32 = 100_000;
    let lambda = delta * delta;
    if 0.5 * lambda > 700.0 {
        return 1.0 - normal_sf(t - delta);
    }
    let tail = normal_sf(delta); // Φ(−δ)
    if t <= 0.0 {
        return tail;
    }
    let t2 = t * t;
    let (x, y) = if t2.is_finite() {
        (t2 / (t2 + df), df / (t2 + df))
    } else {
        (1.0, 0.0)
    };
    if y <= 0.0 {
        return 1.0;
    }
    let mut p = 0.5 * (-0.5 * lambda).exp();
    let mut q = (2.0 / std::f64::consts::PI).sqrt() * p * delta;
    let mut s = 0.5 - p;
    let mut a = 0.5;
    let b = 0.5 * df;
    let rxb = y.powf(b);
    let albeta = libm::lgamma(a) + libm::lgamma(b) - libm::lgamma(a + b);
    let mut xodd = beta_inc_pair(a, b, x, y).0;
    let mut godd = 2.0 * rxb * (a * x.ln() - albeta).exp();
    let mut xeven = 1.0 - rxb;
    let mut geven = b * x * rxb;
    let mut total = p * xodd + q * xeven;
    let mut en = 1.0;
    for _ in 0..ITRMAX {
        a += 1.0;
        xodd -= godd;
        xeven -= geven;
        godd *= x * (a + b - 1.0) / a;
        geven *= x * (a + b - 0.5) / (a + 0.5);
        p *= lambda / (2.0 * en);
        q *= lambda / (2.0 * en + 1.0);
        s -= p;
        en += 1.0;
        total += p * xodd + q * xeven;
        let errbd = 2.0 * s * (xodd - godd);
        if errbd.abs() <= ERRMAX && en > 0.5 * lambda {
            break;
        }
    }
    (total + tail).clamp(0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(got: f64, want: f64, rel: f64) -> bool {
        (got - want).abs() <= rel * want.abs()
    }

    /// Closed forms: with 1 degree of freedom t is Cauchy, `P(T > t) = 1/2 − atan(t)/π`; with
    /// 2, `P(T > t) = (1 − t/√(t² + 2))/2`.
    #[test]
    fn central_t_matches_closed_forms() {
        for t in [0.1f64, 0.5, 1.0, 2.0, 5.0, 30.0, 1e4] {
            let cauchy = 0.5 - t.atan() / std::f64::consts::PI;
            assert!(close(t_sf(t, 1.0), cauchy, 1e-12), "df 1, t {t}");
            // 1 − t/√(t² + 2) = 2 / (√(t² + 2) · (√(t² + 2) + t)), without cancellation.
            let r = (t * t + 2.0).sqrt();
            let two = 1.0 / (r * (r + t));
            assert!(close(t_sf(t, 2.0), two, 1e-10), "df 2, t {t}");
            assert!(close(t_two_sided(-t, 1.0), 2.0 * cauchy, 1e-12));
        }
        assert_eq!(t_two_sided(0.0, 5.0), 1.0);
        assert!(close(t_sf(-1.0, 1.0), 0.75, 1e-14));
    }

    /// Known quantiles: t_{0.975, 1} = tan(0.475π) = 12.7062…; t_{0.975, 2} = 4.30265…
    /// (closed form `√(2/(4p(1−p)) − 2)` for df 2); t_{0.975, ∞} = 1.95996…
    #[test]
    fn quantiles_invert_the_tail() {
        let cauchy = (0.475 * std::f64::consts::PI).tan();
        assert!(close(t_isf(0.025, 1.0), cauchy, 1e-12));
        let p: f64 = 0.025;
        let df2 = (2.0 / (4.0 * p * (1.0 - p)) - 2.0).sqrt();
        assert!(close(t_isf(0.025, 2.0), df2, 1e-12));
        // scipy.stats.t.isf(0.025, 1e6) = 1.9599663568141072.
        assert!(close(t_isf(0.025, 1e6), 1.959_966_356_814_107_2, 1e-9));
        for df in [1.0, 3.0, 9.0, 40.0, 1000.0] {
            for p in [1e-10, 1e-4, 0.025, 0.2, 0.7] {
                let t = t_isf(p, df);
                assert!(close(t_sf(t, df), p, 1e-12), "df {df}, p {p}");
            }
        }
        assert!(t_isf(f64::NAN, 3.0).is_nan());
    }

    /// With δ = 0 the noncentral t is Student's t; the cdf and sf add to 1; a large δ moves the
    /// mass to the right.
    #[test]
    fn noncentral_t_reduces_to_central_and_is_consistent() {
        for df in [1.0, 4.0, 19.0, 200.0] {
            for t in [-3.0, -0.5, 0.0, 0.7, 2.5, 8.0] {
                assert!((nct_cdf(t, df, 0.0) - (1.0 - t_sf(t, df))).abs() < 1e-14);
                for delta in [-2.0, 0.5, 3.0, 10.0] {
                    let s = nct_cdf(t, df, delta) + nct_sf(t, df, delta);
                    assert!((s - 1.0).abs() < 1e-14);
                }
            }
        }
        assert!(nct_sf(2.0, 10.0, 8.0) > 0.999);
    }

    /// With a huge df the noncentral t is N(δ, 1): P(T' ≤ t) → Φ(t − δ).
    #[test]
    fn noncentral_t_tends_to_the_shifted_normal() {
        use super::super::distributions::normal_cdf;
        for (t, delta) in [(0.5, 1.0), (2.0, 2.8), (4.0, 2.0), (-1.0, 0.5)] {
            let want = normal_cdf(t - delta);
            assert!(
                (nct_cdf(t, 1e8, delta) - want).abs() < 1e-6,
                "t {t} δ {delta}"
            );
        }
    }
}
