//! Distribution functions behind the significance tests of method §7: the F distribution (for
//! one-way ANOVA) and the studentized range distribution (for Tukey's HSD).
//!
//! Both upper tails are computed *directly*, never as `1 − cdf`, so small p-values keep their
//! relative accuracy (method §7 asks for a p-value "from the studentized range distribution, not
//! an approximation that breaks at small p").
//!
//! Special functions: `erfc` and `lgamma` come from the `libm` crate (a port of the freely
//! redistributable FreeBSD/musl implementations, accurate to about one ulp); everything else
//! here is written from the mathematics.
//!
//! Invalid parameters (`k < 2`, `df` not positive, a NaN argument) give NaN, as scipy does; the
//! tests of [`super::anova`] and [`super::tukey`] never pass such parameters.

use std::cell::RefCell;
use std::f64::consts::{LN_2, SQRT_2};

/// `ln √(2π)`.
const LN_SQRT_2PI: f64 = 0.918_938_533_204_672_8;
/// `1 / √(2π)`.
const FRAC_1_SQRT_2PI: f64 = 0.398_942_280_401_432_7;

// ---------------------------------------------------------------------------------------------
// Normal distribution
// ---------------------------------------------------------------------------------------------

/// Standard normal CDF `Φ(x)`, accurate in relative terms in both tails (via `erfc`).
/// Used by the studentized range distribution (method §7).
pub fn normal_cdf(x: f64) -> f64 {
    0.5 * libm::erfc(-x / SQRT_2)
}

/// Standard normal survival function `1 − Φ(x) = Φ(−x)`, computed directly (method §7).
pub fn normal_sf(x: f64) -> f64 {
    0.5 * libm::erfc(x / SQRT_2)
}

/// Standard normal density `φ(x)`.
fn normal_pdf(x: f64) -> f64 {
    FRAC_1_SQRT_2PI * (-0.5 * x * x).exp()
}

/// `Φ(hi) − Φ(lo)` for `hi ≥ lo`, from whichever tails avoid cancellation.
fn normal_mass(lo: f64, hi: f64) -> f64 {
    if lo >= 0.0 {
        normal_sf(lo) - normal_sf(hi)
    } else if hi <= 0.0 {
        normal_cdf(hi) - normal_cdf(lo)
    } else {
        1.0 - normal_sf(hi) - normal_cdf(lo)
    }
}

// ---------------------------------------------------------------------------------------------
// F distribution (regularized incomplete beta)
// ---------------------------------------------------------------------------------------------

/// Survival function `P(F > f)` of the F distribution with `d1` (numerator) and `d2`
/// (denominator) degrees of freedom — the one-way ANOVA p-value of method §7.
///
/// Computed directly as `I_y(d2/2, d1/2)` with `y = d2 / (d2 + d1·f)` (regularized incomplete
/// beta, continued fraction), so tiny p-values keep full relative accuracy. `f ≤ 0` gives 1,
/// `f = +∞` gives 0; NaN arguments or non-positive degrees of freedom give NaN.
pub fn f_sf(f: f64, d1: f64, d2: f64) -> f64 {
    f_tails(f, d1, d2).1
}

/// CDF `P(F ≤ f)` of the F distribution (method §7), computed directly as
/// `I_x(d1/2, d2/2)` with `x = d1·f / (d1·f + d2)`; see [`f_sf`].
pub fn f_cdf(f: f64, d1: f64, d2: f64) -> f64 {
    f_tails(f, d1, d2).0
}

/// `(cdf, sf)` of the F distribution.
fn f_tails(f: f64, d1: f64, d2: f64) -> (f64, f64) {
    if f.is_nan() || d1.is_nan() || d2.is_nan() || d1 <= 0.0 || d2 <= 0.0 {
        return (f64::NAN, f64::NAN);
    }
    if f <= 0.0 {
        return (0.0, 1.0);
    }
    if f == f64::INFINITY {
        return (1.0, 0.0);
    }
    if d1.is_infinite() || d2.is_infinite() {
        // Limits: not needed by ANOVA (finite df); keep them well defined anyway.
        return f_tails_infinite(f, d1, d2);
    }
    // x = d1·f/(d1·f + d2) and 1 − x, each computed directly.
    let num = d1 * f;
    let den = num + d2;
    beta_inc_pair(0.5 * d1, 0.5 * d2, num / den, d2 / den)
}

/// F tails when a degree of freedom is infinite: `d1·F → χ²_{d1}` (d2 = ∞) or
/// `d2/F → χ²_{d2}` (d1 = ∞); both infinite: a point mass at 1.
fn f_tails_infinite(f: f64, d1: f64, d2: f64) -> (f64, f64) {
    match (d1.is_infinite(), d2.is_infinite()) {
        (true, true) => {
            if f < 1.0 {
                (0.0, 1.0)
            } else {
                (1.0, 0.0)
            }
        }
        // P(χ²_{d1} ≤ d1·f) = P(a, x) with a = d1/2, x = d1·f/2.
        (false, true) => gamma_inc_pair(0.5 * d1, 0.5 * d1 * f),
        _ => {
            // F ≤ f ⇔ χ²_{d2}/d2 ≥ 1/f.
            let (p, q) = gamma_inc_pair(0.5 * d2, 0.5 * d2 / f);
            (q, p)
        }
    }
}

/// `(I_x(a, b), 1 − I_x(a, b))` given `x` and `y = 1 − x` (computed separately by the caller
/// to avoid cancellation). Continued fraction of DLMF 8.17.22, evaluated with the modified
/// Lentz method on whichever side converges fast; the other value is its complement.
pub(crate) fn beta_inc_pair(a: f64, b: f64, x: f64, y: f64) -> (f64, f64) {
    if x <= 0.0 {
        return (0.0, 1.0);
    }
    if y <= 0.0 {
        return (1.0, 0.0);
    }
    if x < (a + 1.0) / (a + b + 2.0) {
        let i = beta_cf_term(a, b, x, y);
        (i, 1.0 - i)
    } else {
        let j = beta_cf_term(b, a, y, x);
        (1.0 - j, j)
    }
}

/// `I_x(a, b)` by its continued fraction; accurate where `x < (a+1)/(a+b+2)`.
fn beta_cf_term(a: f64, b: f64, x: f64, y: f64) -> f64 {
    let ln_front = a * x.ln() + b * y.ln() - ln_beta(a, b) - a.ln();
    if ln_front < -745.2 {
        return 0.0;
    }
    // K = 1/(1 + d1/(1 + d2/(1 + …))), with
    // d_{2m+1} = −(a+m)(a+b+m)x / ((a+2m)(a+2m+1)),  d_{2m} = m(b−m)x / ((a+2m−1)(a+2m)).
    const TINY: f64 = 1e-300;
    let mut f = TINY;
    let mut c = f;
    let mut d = 0.0;
    for n in 1..20_000u32 {
        // Partial numerator a_n of b0 + a1/(b1 + a2/(b2 + …)) with b0 = 0, b_n = 1.
        let an = if n == 1 {
            1.0
        } else {
            let i = n - 1; // d_i
            let m = f64::from(i / 2);
            if i % 2 == 1 {
                -(a + m) * (a + b + m) * x / ((a + 2.0 * m) * (a + 2.0 * m + 1.0))
            } else {
                m * (b - m) * x / ((a + 2.0 * m - 1.0) * (a + 2.0 * m))
            }
        };
        d = 1.0 + an * d;
        if d.abs() < TINY {
            d = TINY;
        }
        c = 1.0 + an / c;
        if c.abs() < TINY {
            c = TINY;
        }
        d = 1.0 / d;
        let delta = c * d;
        f *= delta;
        if (delta - 1.0).abs() < 1e-16 {
            break;
        }
    }
    (ln_front.exp() * f).clamp(0.0, 1.0)
}

/// `ln B(a, b)`.
fn ln_beta(a: f64, b: f64) -> f64 {
    libm::lgamma(a) + libm::lgamma(b) - libm::lgamma(a + b)
}

/// `(P(a, x), Q(a, x))`, the regularized lower and upper incomplete gamma functions (series
/// below `x < a + 1`, Legendre's continued fraction above).
fn gamma_inc_pair(a: f64, x: f64) -> (f64, f64) {
    if x <= 0.0 {
        return (0.0, 1.0);
    }
    if x.is_infinite() {
        return (1.0, 0.0);
    }
    let ln_front = a * x.ln() - x - libm::lgamma(a);
    if x < a + 1.0 {
        // P = x^a e^{−x} / Γ(a+1) · Σ x^n / ((a+1)…(a+n)).
        let mut term = 1.0;
        let mut sum = 1.0;
        let mut ap = a;
        for _ in 0..100_000 {
            ap += 1.0;
            term *= x / ap;
            sum += term;
            if term < sum * 1e-17 {
                break;
            }
        }
        let p = ((ln_front - a.ln()).exp() * sum).clamp(0.0, 1.0);
        (p, 1.0 - p)
    } else {
        // Q = x^a e^{−x} / Γ(a) · 1/(x+1−a− 1(1−a)/(x+3−a− 2(2−a)/(x+5−a− …))).
        const TINY: f64 = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / TINY;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..100_000u32 {
            let fi = f64::from(i);
            let an = -fi * (fi - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < TINY {
                d = TINY;
            }
            c = b + an / c;
            if c.abs() < TINY {
                c = TINY;
            }
            d = 1.0 / d;
            let delta = d * c;
            h *= delta;
            if (delta - 1.0).abs() < 1e-16 {
                break;
            }
        }
        let q = (ln_front.exp() * h).clamp(0.0, 1.0);
        (1.0 - q, q)
    }
}

// ---------------------------------------------------------------------------------------------
// Studentized range distribution
// ---------------------------------------------------------------------------------------------

/// CDF `P(Q ≤ q)` of the studentized range distribution with `k` groups and `df` degrees of
/// freedom (method §7): `Q = R / S`, `R` the range of `k` independent standard normals and
/// `S = √(χ²_df / df)` independent of it.
///
/// `P(Q ≤ q) = ∫₀^∞ f_S(s) · W(q·s) ds` with `W(w) = k ∫ φ(z) [Φ(z) − Φ(z−w)]^{k−1} dz`.
/// Where the CDF is at most ½ it is integrated directly (so it keeps relative accuracy for
/// small `q`); otherwise it is `1 − `[`studentized_range_sf`]. `df = +∞` is allowed (then
/// `S = 1`). `q ≤ 0` gives 0, `q = +∞` gives 1; `k < 2`, `df ≤ 0` or a NaN argument gives NaN.
/// See [`studentized_range_sf`] for the numerical method.
pub fn studentized_range_cdf(q: f64, k: usize, df: f64) -> f64 {
    if invalid(q, k, df) {
        return f64::NAN;
    }
    if q <= 0.0 {
        return 0.0;
    }
    if q == f64::INFINITY {
        return 1.0;
    }
    let sf = studentized_range_sf(q, k, df);
    if sf <= 0.5 {
        return 1.0 - sf;
    }
    if df == f64::INFINITY {
        return range_cdf(q, k).clamp(0.0, 1.0);
    }
    let a = 0.5 * df;
    // Rough peak of f_S(s)·s·W(qs) in u = ln s (W(qs) grows like s^{k−1} for small q).
    let u0 = 0.5 * ((df + (k as f64 - 1.0)) / df).ln();
    let range = RefCell::new(Range::new(k));
    let ln = ln_hump_integral(
        |u| ln_chi_part(u, a) + range.borrow_mut().cdf(q * u.exp()).ln(),
        u0,
        df,
    );
    ln.exp().clamp(0.0, 1.0)
}

/// Survival function `P(Q > q)` of the studentized range distribution with `k` groups and `df`
/// degrees of freedom — the Tukey HSD p-value of method §7. Computed directly, never as
/// `1 − cdf`, so p-values far below 1e-12 keep their relative accuracy (until they underflow
/// below about 1e-300, where 0 is returned).
///
/// Method (written from the definition, see [`studentized_range_cdf`]):
/// - inner: `P(R > w) = k ∫ φ(z) [Φ(z)^{k−1} − (Φ(z) − Φ(z−w))^{k−1}] dz` (`z` is the largest of
///   the `k` normals), with the bracket evaluated without cancellation as
///   `Φ(z)^{k−1}·r·Σ_{i<k−1} (1 − r)^i`, `r = Φ(z−w)/Φ(z)` (all terms positive; for large `k`
///   `−expm1((k−1)·log1p(−r))`), and `Φ` from `erfc` so both tails are relatively accurate.
///   The integrand is analytic and decays like a Gaussian, so the trapezoid rule on a fine
///   uniform grid over `w/2 ± 9` (and past the typical maximum `√(2 ln k)`) converges
///   geometrically; the step shrinks like `1/√k`.
/// - outer: `∫₀^∞ f_S(s) P(R > q·s) ds`, with `u = ln s` and the whole integrand handled in log
///   space (`ln f_S` uses Stirling's series, so `df` up to 1e7 and beyond is fine): the peak
///   of the log-integrand is located by a hill climb from its analytic estimate
///   `e^{2u} ≈ df/(df + q²/2)` (width `≈ 1/√(2·df)`), the range is extended until the
///   integrand is `e^{-46}` below the peak, and the trapezoid rule (from 16 intervals) is
///   refined by halving until two successive estimates agree to 1e-7 relative: the rule
///   converges geometrically for this smooth, negligible-at-the-ends integrand, so the error
///   of the finer estimate is about the square of that difference.
/// - `df = +∞`: the inner integral alone (`S = 1`).
///
/// `q ≤ 0` gives 1, `q = +∞` gives 0; `k < 2`, `df ≤ 0` or a NaN argument gives NaN.
pub fn studentized_range_sf(q: f64, k: usize, df: f64) -> f64 {
    if invalid(q, k, df) {
        return f64::NAN;
    }
    if q <= 0.0 {
        return 1.0;
    }
    if q == f64::INFINITY {
        return 0.0;
    }
    if df == f64::INFINITY {
        return range_sf(q, k).clamp(0.0, 1.0);
    }
    let a = 0.5 * df;
    let u0 = 0.5 * (df / (df + 0.5 * q * q)).ln();
    let range = RefCell::new(Range::new(k));
    let ln = ln_hump_integral(
        |u| ln_chi_part(u, a) + range.borrow_mut().sf(q * u.exp()).ln(),
        u0,
        df,
    );
    ln.exp().clamp(0.0, 1.0)
}

fn invalid(q: f64, k: usize, df: f64) -> bool {
    q.is_nan() || df.is_nan() || k < 2 || df <= 0.0
}

/// `ln(f_S(s) · s)` at `s = e^u`, `S = √(χ²_ν/ν)`, `a = ν/2`:
/// `ln 2 + ½ ln a − ln √(2π) − δ(a) + a·(2u − expm1(2u))`, with `δ` the Stirling remainder of
/// `ln Γ(a)` (so nothing large cancels for large `ν`).
fn ln_chi_part(u: f64, a: f64) -> f64 {
    LN_2 + 0.5 * a.ln() - LN_SQRT_2PI - stirling_delta(a) + a * x_minus_expm1(2.0 * u)
}

/// `x − expm1(x)`, accurate near 0 (series `−Σ_{n≥2} xⁿ/n!`).
fn x_minus_expm1(x: f64) -> f64 {
    if x.abs() < 0.5 {
        let mut term = x;
        let mut sum = 0.0;
        let mut n = 1.0;
        loop {
            n += 1.0;
            term *= x / n;
            sum += term;
            if term.abs() <= 1e-17 * sum.abs() {
                break;
            }
        }
        -sum
    } else {
        x - x.exp_m1()
    }
}

/// `δ(a) = ln Γ(a) − ((a − ½) ln a − a + ln √(2π))`.
fn stirling_delta(a: f64) -> f64 {
    if a >= 10.0 {
        let r = 1.0 / a;
        let r2 = r * r;
        r * (1.0 / 12.0
            - r2 * (1.0 / 360.0 - r2 * (1.0 / 1260.0 - r2 * (1.0 / 1680.0 - r2 * (1.0 / 1188.0)))))
    } else {
        libm::lgamma(a) - ((a - 0.5) * a.ln() - a + LN_SQRT_2PI)
    }
}

/// `ln ∫ exp(h(u)) du` for a unimodal log-integrand `h` whose peak is near `u0` with width
/// about `1/√(2·df)`: hill climb, bracket the mass down to `e^{-46}` of the peak, then
/// trapezoid with halving. Returns −∞ when the integrand underflows everywhere explored.
fn ln_hump_integral(h: impl Fn(f64) -> f64, u0: f64, df: f64) -> f64 {
    let sigma = (1.0 / (2.0 * df).sqrt()).min(2.0);
    // A finite starting point.
    let (mut u, mut hu) = (u0, h(u0));
    if !hu.is_finite() {
        let mut found = false;
        let mut step = sigma;
        for _ in 0..200 {
            for cand in [u0 - step, u0 + step] {
                let hc = h(cand);
                if hc.is_finite() {
                    (u, hu, found) = (cand, hc, true);
                    break;
                }
            }
            if found {
                break;
            }
            step *= 1.5;
        }
        if !found {
            return f64::NEG_INFINITY;
        }
    }
    // Hill climb, first step σ/2, growing while the log-integrand rises.
    let step = 0.5 * sigma;
    let (hr, hl) = (h(u + step), h(u - step));
    let dir = if hr > hu && hr >= hl {
        (u, hu) = (u + step, hr);
        1.0
    } else if hl > hu {
        (u, hu) = (u - step, hl);
        -1.0
    } else {
        0.0
    };
    if dir != 0.0 {
        let mut s = step;
        for _ in 0..10_000 {
            let c = u + dir * s;
            let hc = h(c);
            if hc > hu {
                (u, hu) = (c, hc);
                s *= 1.25;
            } else {
                break;
            }
        }
    }
    let mut peak = hu;
    // Extend both ways until the integrand is negligible.
    const DROP: f64 = 46.0;
    let mut extend = |dir: f64| {
        let mut s = sigma;
        let mut x = u;
        for _ in 0..10_000 {
            x += dir * s;
            let hx = h(x);
            if hx > peak {
                peak = hx;
            }
            if hx.is_nan() || hx <= peak - DROP {
                break;
            }
            s *= 1.5;
        }
        x
    };
    let lo = extend(-1.0);
    let hi = extend(1.0);
    // Trapezoid rule with halving; the end points carry negligible mass.
    let g = |x: f64| {
        let v = h(x) - peak;
        if v.is_nan() {
            0.0
        } else {
            v.exp()
        }
    };
    let mut n = 16usize;
    let mut width = (hi - lo) / n as f64;
    let mut sum: f64 =
        (1..n).map(|i| g(lo + i as f64 * width)).sum::<f64>() + 0.5 * (g(lo) + g(hi));
    let mut est = sum * width;
    for _ in 0..12 {
        let mid: f64 = (0..n).map(|i| g(lo + (i as f64 + 0.5) * width)).sum();
        sum += mid;
        n *= 2;
        width *= 0.5;
        let next = sum * width;
        let done = (next - est).abs() <= 1e-7 * next.abs();
        est = next;
        if done {
            break;
        }
    }
    if est > 0.0 {
        peak + est.ln()
    } else {
        f64::NEG_INFINITY
    }
}

/// The inner integrals over `z`, the largest of the `k` normals, for the range `R` of `k`
/// standard normals (the studentized range with infinite degrees of freedom).
///
/// Trapezoid rule on the absolute grid `z_j = j·step`: the integrands are analytic and decay
/// like Gaussians, so the rule converges geometrically (the step shrinks like `1/√k` because
/// `Φ(z)^{k−1}` grows off the real axis; at this step the result agrees with a 12 times finer
/// grid to about 1e-14). The upper-tail integrand lives around `z ≈ w/2` for large `w` (largest
/// value near `w/2`, smallest near `−w/2`), the lower-tail one where the largest of `k`
/// normals usually is (around `√(2 ln k)`); 9 on either side leaves out less than `e^{-40}`
/// of the mass. `Φ(z_j)`, `φ(z_j)` and `φ(z_j)·Φ(z_j)^{k−1}` are cached across the many `w`
/// of one outer integral.
struct Range {
    k: usize,
    step: f64,
    /// `√(2 ln k)`, about where the largest of `k` normals lies.
    typical: f64,
    /// Index of the first cached node (`z ≥ −9` always: `w ≥ 0`).
    j0: i64,
    /// Per node from `j0`: `(Φ(z), φ(z), φ(z)·Φ(z)^{k−1})`.
    nodes: Vec<(f64, f64, f64)>,
}

impl Range {
    const HALF: f64 = 9.0;

    fn new(k: usize) -> Self {
        let kf = k as f64;
        let step = (0.6 / kf.sqrt()).min(0.3);
        Range {
            k,
            step,
            typical: (2.0 * kf.ln()).sqrt(),
            j0: (-Self::HALF / step).floor() as i64,
            nodes: Vec::new(),
        }
    }

    fn node(&mut self, j: i64) -> (f64, f64, f64) {
        let i = (j - self.j0) as usize;
        while self.nodes.len() <= i {
            let z = (self.j0 + self.nodes.len() as i64) as f64 * self.step;
            let (a, phi) = (normal_cdf(z), normal_pdf(z));
            self.nodes.push((a, phi, phi * a.powi(self.k as i32 - 1)));
        }
        self.nodes[i]
    }

    /// `P(R > w) = k ∫ φ(z)·Φ(z)^{k−1}·[1 − (1 − Φ(z−w)/Φ(z))^{k−1}] dz`, the bracket without
    /// cancellation (see [`one_minus_pow`]).
    fn sf(&mut self, w: f64) -> f64 {
        if w <= 0.0 {
            return 1.0;
        }
        if !w.is_finite() {
            return 0.0;
        }
        let m = self.k - 1;
        let j_lo = ((0.5 * w - Self::HALF) / self.step).floor() as i64;
        let j_hi = (((0.5 * w).max(self.typical) + Self::HALF) / self.step).ceil() as i64;
        let mut sum = 0.0;
        for j in j_lo.max(self.j0)..=j_hi {
            let z = j as f64 * self.step;
            let b = normal_cdf(z - w);
            if b == 0.0 {
                continue;
            }
            let (a, _, phi_am) = self.node(j);
            sum += phi_am * one_minus_pow(b / a, m);
        }
        (self.k as f64 * self.step * sum).min(1.0)
    }

    /// `P(R ≤ w) = k ∫ φ(z) [Φ(z) − Φ(z−w)]^{k−1} dz`, integrated directly (relative accuracy
    /// for small `w`).
    fn cdf(&mut self, w: f64) -> f64 {
        if w <= 0.0 {
            return 0.0;
        }
        if !w.is_finite() {
            return 1.0;
        }
        let m = self.k as i32 - 1;
        let j_hi = ((self.typical + Self::HALF) / self.step).ceil() as i64;
        let mut sum = 0.0;
        for j in self.j0..=j_hi {
            let z = j as f64 * self.step;
            let (_, phi, _) = self.node(j);
            sum += phi * normal_mass(z - w, z).powi(m);
        }
        (self.k as f64 * self.step * sum).min(1.0)
    }
}

/// `1 − (1 − r)^m` for `0 ≤ r ≤ 1` without cancellation: `r·Σ_{i<m} (1 − r)^i` (all terms
/// positive) for moderate `m`, `−expm1(m·log1p(−r))` for large `m`.
fn one_minus_pow(r: f64, m: usize) -> f64 {
    if m <= 48 {
        let x = 1.0 - r;
        let mut s = 1.0;
        for _ in 1..m {
            s = 1.0 + x * s;
        }
        r * s
    } else {
        -(m as f64 * (-r).ln_1p()).exp_m1()
    }
}

/// `P(R > w)` for the range of `k` standard normals (see [`Range`]).
fn range_sf(w: f64, k: usize) -> f64 {
    Range::new(k).sf(w)
}

/// `P(R ≤ w)` for the range of `k` standard normals (see [`Range`]).
fn range_cdf(w: f64, k: usize) -> f64 {
    Range::new(k).cdf(w)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, rel: f64) -> bool {
        (a - b).abs() <= rel * b.abs()
    }

    #[test]
    fn normal_tails() {
        assert!(close(normal_cdf(0.0), 0.5, 1e-15));
        // Φ(−10) = 7.619853024160527e-24.
        assert!(close(normal_cdf(-10.0), 7.619_853_024_160_527e-24, 1e-13));
        assert!(close(normal_sf(10.0), 7.619_853_024_160_527e-24, 1e-13));
        assert!(close(
            normal_mass(-1.0, 1.0),
            0.682_689_492_137_085_9,
            1e-14
        ));
    }

    #[test]
    fn f_distribution_known_values() {
        // d1 = 2: sf(f) = (1 + 2f/d2)^(−d2/2) exactly.
        for &(f, d2) in &[(0.5, 3.0), (3.0, 10.0), (50.0, 7.0), (1e6, 20.0)] {
            let exact = (1.0f64 + 2.0 * f / d2).powf(-d2 / 2.0);
            assert!(close(f_sf(f, 2.0, d2), exact, 1e-12), "{f} {d2}");
            assert!(close(f_cdf(f, 2.0, d2), 1.0 - exact, 1e-12));
        }
        // F(1, d) = t_d²: sf(t², 1, 1) = 2·(½ − atan(t)/π) for the Cauchy (t with 1 df).
        let t: f64 = 3.0;
        let exact = 1.0 - 2.0 * t.atan() / std::f64::consts::PI;
        assert!(close(f_sf(t * t, 1.0, 1.0), exact, 1e-12));
        assert_eq!(f_sf(0.0, 3.0, 4.0), 1.0);
        assert_eq!(f_sf(f64::INFINITY, 3.0, 4.0), 0.0);
        assert!(f_sf(1.0, 0.0, 4.0).is_nan());
        // d2 = ∞: d1·F ~ χ²_{d1}; χ²_2 sf(x) = e^{−x/2}.
        assert!(close(f_sf(3.0, 2.0, f64::INFINITY), (-3.0f64).exp(), 1e-13));
    }

    #[test]
    fn chi_density_normalised() {
        for &df in &[0.7, 2.0, 5.0, 37.0, 1000.0, 1e6] {
            let total = ln_hump_integral(|u| ln_chi_part(u, 0.5 * df), 0.0, df).exp();
            assert!(close(total, 1.0, 1e-12), "df {df}: {total}");
        }
    }

    #[test]
    fn k2_matches_closed_form() {
        // Range of 2 normals: |Z1 − Z2| = √2·|N|, so P(R > w) = 2Φ(−w/√2).
        for &w in &[0.01, 0.5, 2.0, 5.0, 12.0, 30.0] {
            let exact = 2.0 * normal_sf(w / SQRT_2);
            assert!(close(range_sf(w, 2), exact, 1e-13), "w {w}");
            assert!(close(
                studentized_range_sf(w, 2, f64::INFINITY),
                exact,
                1e-13
            ));
            assert!(close(range_cdf(w, 2), 1.0 - exact, 1e-12));
        }
        // With 1 df: Q/√2 = |t_1| (Cauchy): P(Q > q) = 1 − (2/π)·atan(q/√2).
        for &q in &[0.3, 2.0, 10.0, 1e4] {
            let x: f64 = q / SQRT_2;
            let exact = 1.0 - 2.0 * x.atan() / std::f64::consts::PI;
            let exact = if x > 1e3 {
                2.0 / (std::f64::consts::PI * x) * (1.0 - 1.0 / (3.0 * x * x))
            } else {
                exact
            };
            assert!(
                close(studentized_range_sf(q, 2, 1.0), exact, 1e-11),
                "q {q}"
            );
        }
        // With 2 df: |t_2| sf(x) = 1 − x/√(2+x²).
        for &q in &[1.0, 5.0, 100.0] {
            let x: f64 = q / SQRT_2;
            let exact = 1.0 - x / (2.0 + x * x).sqrt();
            assert!(
                close(studentized_range_sf(q, 2, 2.0), exact, 1e-11),
                "q {q}"
            );
            assert!(close(studentized_range_cdf(q, 2, 2.0), 1.0 - exact, 1e-11));
        }
    }

    #[test]
    fn table_quantiles() {
        // Upper 5 % points of the studentized range from published tables (3 decimals):
        // q(0.05; k, df) = 2.772 (2, ∞), 3.314 (3, ∞), 3.877 (3, 10), 3.958 (4, 20), 3.977 (5, 60).
        for &(q, k, df) in &[
            (2.772, 2, f64::INFINITY),
            (3.314, 3, f64::INFINITY),
            (3.877, 3, 10.0),
            (3.958, 4, 20.0),
            (3.977, 5, 60.0),
        ] {
            let p = studentized_range_sf(q, k, df);
            assert!((p - 0.05).abs() < 2e-4, "q {q}, k {k}, df {df}: {p}");
        }
    }

    #[test]
    fn cdf_and_sf_are_complementary_and_monotone() {
        for &(k, df) in &[(3usize, f64::INFINITY), (3, 4.0), (7, 30.0), (12, 250.0)] {
            let mut prev = 1.0;
            for i in 1..30 {
                let q = 0.4 * f64::from(i);
                let (s, c) = (
                    studentized_range_sf(q, k, df),
                    studentized_range_cdf(q, k, df),
                );
                assert!(s < prev, "k {k}, df {df}, q {q}");
                assert!((s + c - 1.0).abs() < 1e-13, "k {k}, df {df}, q {q}");
                prev = s;
            }
        }
        // For small q the CDF is integrated directly: P(Q ≤ q) ~ c·q^{k−1} keeps its digits.
        let (a, b) = (
            studentized_range_cdf(1e-3, 4, 10.0),
            studentized_range_cdf(2e-3, 4, 10.0),
        );
        assert!(a > 0.0 && (b / a - 8.0).abs() < 1e-4, "{a:e} {b:e}");
    }

    #[test]
    fn large_df_tends_to_infinite_df() {
        // sf(q; k, df) = sf(q; k, ∞)·(1 + c/df + O(1/df²)): the relative excess falls 100-fold
        // from df = 1e6 to df = 1e8 (which needs far better than 1e-6 relative accuracy).
        for &(q, k) in &[(3.0, 3usize), (5.0, 6), (8.0, 10)] {
            let inf = studentized_range_sf(q, k, f64::INFINITY);
            let excess = |df: f64| studentized_range_sf(q, k, df) / inf - 1.0;
            let (e4, e6, e8) = (excess(1e4), excess(1e6), excess(1e8));
            assert!(e4 > 0.0 && e4 < 0.1, "q {q}, k {k}: {e4:e}");
            assert!((e6 / e8 - 100.0).abs() < 1.0, "q {q}, k {k}: {e6:e} {e8:e}");
        }
    }

    #[test]
    fn edge_arguments() {
        assert_eq!(studentized_range_sf(0.0, 3, 10.0), 1.0);
        assert_eq!(studentized_range_sf(-1.0, 3, 10.0), 1.0);
        assert_eq!(studentized_range_cdf(0.0, 3, 10.0), 0.0);
        assert_eq!(studentized_range_sf(f64::INFINITY, 3, 10.0), 0.0);
        assert!(studentized_range_sf(1.0, 1, 10.0).is_nan());
        assert!(studentized_range_sf(1.0, 3, 0.0).is_nan());
        assert!(studentized_range_sf(f64::NAN, 3, 5.0).is_nan());
        // Far tail underflows to 0 instead of NaN.
        assert_eq!(studentized_range_sf(200.0, 4, f64::INFINITY), 0.0);
        let tiny = studentized_range_sf(60.0, 4, 50.0);
        assert!(tiny > 0.0 && tiny < 1e-30, "{tiny}");
    }
}
