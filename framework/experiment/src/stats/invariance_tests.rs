//! ANOVA and Tukey's HSD are invariant to the offset and scale of the data (issue 10): for data
//! `x` and `y = a·x + b`, `F`, `q` and both p-values agree to 1e-12 relative, mean differences
//! scale by `a`, and degenerate input stays degenerate in the same way (`None` or `+∞` with
//! the same note) — never NaN, never a spurious infinity, never a panic. (Spearman's rho, a
//! function of ranks only, is checked too: `a·x + b` keeps the ranks for `a > 0` and reverses
//! them for `a < 0`.)
//!
//! The invariance can only hold where `a·x + b` is the data `x` moved and stretched, not data
//! rounded into something else: `1e12 + x` keeps only the bits of `x` above `ulp(1e12) =
//! 2⁻¹³`. So the data here lie on a grid of `2⁻¹⁰` with `|x| < 8`, the offsets are integers
//! below 2⁴⁰ and the scales that come with an offset are powers of two: `(x + B)·2^e` is then
//! exact. Scales that are not powers of two (`1e150`, `1e-170`, …) round every value by at most
//! half an ulp, which moves the statistics by ~1e-16 times their condition number, inside the
//! tolerance for the data here (worst seen 1.6e-13, a mean difference of 8e-4 between groups of
//! values ~5 scaled by 1e-150: a cancellation of the rounded values, not of the method).

use super::anova::{one_way, Anova};
use super::spearman::rho;
use super::tukey::{hsd, TukeyPair};

/// splitmix64: a small, seedable generator for the data sets.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform integer in `lo..=hi`.
    fn int(&mut self, lo: i64, hi: i64) -> i64 {
        lo + (self.next() % (hi - lo + 1) as u64) as i64
    }
}

/// A random data set on the grid `2⁻¹⁰`, `|x| < 8`: 2–6 groups of 2–15 values around
/// well-separated means (so the statistics are well conditioned).
fn data_set(rng: &mut Rng) -> Vec<Vec<f64>> {
    let k = rng.int(2, 6);
    let grid = 2f64.powi(-10);
    (0..k)
        .map(|_| {
            let n = rng.int(2, 15);
            let centre = rng.int(-3 << 10, 3 << 10);
            let spread = rng.int(1 << 6, 1 << 10);
            (0..n)
                .map(|_| (centre + rng.int(-spread, spread)) as f64 * grid)
                .collect()
        })
        .collect()
}

fn slices(groups: &[Vec<f64>]) -> Vec<&[f64]> {
    groups.iter().map(Vec::as_slice).collect()
}

fn map(groups: &[Vec<f64>], f: impl Fn(f64) -> f64) -> Vec<Vec<f64>> {
    groups
        .iter()
        .map(|g| g.iter().map(|&x| f(x)).collect())
        .collect()
}

fn rel(got: f64, want: f64) -> f64 {
    if got == want {
        0.0
    } else {
        (got - want).abs() / want.abs()
    }
}

const TOL: f64 = 1e-12;

fn same_opt(what: &str, got: Option<f64>, want: Option<f64>, scale: f64) {
    match (got, want) {
        (Some(g), Some(w)) => {
            assert!(g.is_finite() == w.is_finite(), "{what}: {g:e} vs {w:e}");
            assert!(
                !g.is_nan() && (g == w * scale || rel(g, w * scale) <= TOL),
                "{what}: {g:e} vs {:e} (relative {:e})",
                w * scale,
                rel(g, w * scale)
            );
        }
        (None, None) => {}
        _ => panic!("{what}: {got:?} vs {want:?}"),
    }
}

/// `got` (for `a·x + b`) is `want` (for `x`) with its mean differences times `a`.
fn same_anova(what: &str, got: &Anova, want: &Anova) {
    same_opt(&format!("{what}: F"), got.f, want.f, 1.0);
    same_opt(&format!("{what}: ANOVA p"), got.p, want.p, 1.0);
    assert_eq!(
        (got.df_between, got.df_within, &got.note),
        (want.df_between, want.df_within, &want.note),
        "{what}"
    );
}

fn same_pairs(what: &str, got: &[TukeyPair], want: &[TukeyPair], a: f64) {
    assert_eq!(got.len(), want.len(), "{what}");
    for (g, w) in got.iter().zip(want) {
        let what = format!("{what}: pair ({}, {})", w.i, w.j);
        assert_eq!((g.i, g.j), (w.i, w.j), "{what}");
        same_opt(&format!("{what} mean_diff"), g.mean_diff, w.mean_diff, a);
        same_opt(&format!("{what} q"), g.q, w.q, 1.0);
        same_opt(&format!("{what} p"), g.p, w.p, 1.0);
        assert_eq!((g.reject, &g.note), (w.reject, &w.note), "{what}");
    }
}

/// ANOVA and Tukey's HSD of some data `x`, to compare those of transformed data with.
struct Reference<'a> {
    x: &'a [Vec<f64>],
    anova: Anova,
    pairs: Vec<TukeyPair>,
}

impl<'a> Reference<'a> {
    fn of(x: &'a [Vec<f64>]) -> Self {
        Reference {
            x,
            anova: one_way(&slices(x)),
            pairs: hsd(&slices(x), 0.05),
        }
    }

    /// ANOVA and Tukey's HSD of `y = f(x)` against those of `x`, `a` the scale of `f`.
    fn check(&self, what: &str, a: f64, f: impl Fn(f64) -> f64) {
        let y = map(self.x, f);
        same_anova(what, &one_way(&slices(&y)), &self.anova);
        same_pairs(what, &hsd(&slices(&y), 0.05), &self.pairs, a);
    }
}

fn check(what: &str, x: &[Vec<f64>], a: f64, f: impl Fn(f64) -> f64) {
    Reference::of(x).check(what, a, f);
}

/// Fixed, ordinary data: three groups on the `2⁻¹⁰` grid.
fn plain() -> Vec<Vec<f64>> {
    vec![
        vec![1.0, 2.5, 3.0, 2.0],
        vec![3.0, 4.25, 5.0],
        vec![5.5, 6.0, 7.0, 6.125, 5.0],
    ]
}

#[test]
fn values_near_1e200_do_not_overflow() {
    // The squares of deviations ~1e200 are ~1e400: they overflowed to ∞ and F was ∞/∞ = NaN.
    let x = plain();
    let y = map(&x, |v| v * 1e200);
    let a = one_way(&slices(&y));
    assert!(a.f.is_some_and(f64::is_finite), "F = {:?}", a.f);
    check("×1e200", &x, 1e200, |v| v * 1e200);
    // And right up against the largest f64: the plain sums overflow too.
    check("×2^1020", &x, 2f64.powi(1020), |v| v * 2f64.powi(1020));
}

#[test]
fn values_near_1e_minus_170_do_not_underflow() {
    // The squares of deviations ~1e-170 are ~1e-340, below the smallest subnormal: the
    // within-group variance came out exactly 0 and F = +∞.
    let x = plain();
    let y = map(&x, |v| v * 1e-170);
    let a = one_way(&slices(&y));
    assert!(a.f.is_some_and(f64::is_finite), "F = {:?}", a.f);
    assert_eq!(a.note, None);
    check("×1e-170", &x, 1e-170, |v| v * 1e-170);
    // Subnormal data: integers times 2⁻¹⁰⁷⁰ are exact.
    let ints = vec![
        vec![1.0, 3.0, 2.0],
        vec![5.0, 7.0, 6.0, 7.0],
        vec![3.0, 4.0],
    ];
    let tiny = 2f64.powi(-1070);
    check("subnormal", &ints, tiny, |v| v * tiny);
}

#[test]
fn large_common_offset_does_not_shift_f() {
    // 1e12 + x is exact for x on the 2⁻¹³ grid; the group means near 1e12 carried an error of
    // up to ulp(1e12)/2 ≈ 6e-5, which moved F and q in the fifth digit.
    let x = plain();
    check("+1e12", &x, 1.0, |v| v + 1e12);
    check("-7.5e11", &x, 1.0, |v| v - 7.5e11);
    check("2^-600·(x + 1e12)", &x, 2f64.powi(-600), |v| {
        (v + 1e12) * 2f64.powi(-600)
    });
}

#[test]
fn affine_invariance_over_random_data() {
    // Exact maps y = a·(x + B), a = ±2^e (2⁶⁶⁴ ≈ 1e200, 2⁻⁵⁶⁵ ≈ 1e-170), both signs.
    let exact: Vec<(f64, f64)> = [0, 500, -500, 664, -565, 980, -980]
        .into_iter()
        .enumerate()
        .flat_map(|(i, e)| {
            let a = if i % 2 == 0 { 1.0 } else { -1.0 } * 2f64.powi(e);
            [0.0f64, 1e12, -7.5e11].map(|b| (a, b))
        })
        // Keep a·(|B| + 8) finite.
        .filter(|&(a, b)| (a.abs() * (b.abs() + 8.0)).is_finite())
        .collect();
    // Rounding maps y = a·x + b (b vanishes next to a·x for the first one).
    let rounded = [
        (1e150, 1e12),
        (1e-150, 0.0),
        (-1e150, 0.0),
        (1e200, 0.0),
        (1e-170, 0.0),
        (3.3e-7, 0.0),
        (1e300, 0.0),
    ];
    let mut rng = Rng(10);
    for set in 0..24 {
        let mut x = data_set(&mut rng);
        // Some sets with a singleton and an empty group, or one constant group.
        match set % 4 {
            1 => {
                x.push(vec![0.5]);
                x.insert(1, vec![]);
            }
            2 => x[0] = vec![x[0][0]; x[0].len()],
            _ => {}
        }
        let reference = Reference::of(&x);
        for &(a, b) in &exact {
            reference.check(&format!("set {set}, {a:e}·(x + {b:e})"), a, |v| {
                (v + b) * a
            });
        }
        for &(a, b) in &rounded {
            reference.check(&format!("set {set}, {a:e}·x + {b:e}"), a, |v| a * v + b);
        }
    }
}

#[test]
fn degenerate_input_stays_degenerate_under_any_scale() {
    let cases: Vec<Vec<Vec<f64>>> = vec![
        // Constant groups, different means: F = +∞, p = 0.
        vec![vec![1.0, 1.0], vec![2.0, 2.0, 2.0]],
        // All values identical: undefined.
        vec![vec![3.0, 3.0], vec![3.0, 3.0, 3.0]],
        // One value per group: no within-group degrees of freedom.
        vec![vec![1.0], vec![2.0], vec![5.0]],
        // Equal means: F = 0, p = 1.
        vec![vec![1.0, 3.0], vec![0.0, 4.0]],
        // A constant pair of groups among others.
        vec![vec![1.0, 1.0], vec![1.0, 1.0], vec![2.0, 3.0]],
    ];
    for (c, x) in cases.iter().enumerate() {
        let reference = Reference::of(x);
        // Exact maps, and (for all but the equal means of case 3, which rounding can part)
        // rounding ones: a constant group stays constant, identical values stay identical.
        let rounding: &[(f64, f64)] = if c == 3 {
            &[]
        } else {
            &[(1e200, 0.0), (1e-170, 0.0)]
        };
        for &(a, b) in [
            (2f64.powi(664), 0.0),
            (2f64.powi(-565), 0.0),
            (1.0, 1e12),
            (2f64.powi(1000), 0.0),
            (-2f64.powi(-1000), 0.0),
            (2f64.powi(-600), 2f64.powi(-600) * 1e12),
        ]
        .iter()
        .chain(rounding)
        {
            reference.check(&format!("case {c}, {a:e}·x + {b:e}"), a, |v| a * v + b);
        }
    }
}

#[test]
fn out_of_range_statistics_are_reported_not_nan() {
    // Groups whose within-group spread is ~2⁻⁶⁰⁰ of the between-group spread: F ≈ 2¹²⁰⁰
    // exceeds the f64 range. F = +∞ with a note, p = 0, and no NaN anywhere.
    let t = 2f64.powi(-600);
    let x = vec![vec![0.0, t, 0.0], vec![1.0, 1.0, 1.0]];
    let a = one_way(&slices(&x));
    assert_eq!((a.f, a.p), (Some(f64::INFINITY), Some(0.0)));
    assert!(a.note.unwrap().contains("exceeds"));
    // q ≈ 2⁶⁰⁰ is still in range (its p underflows).
    let r = hsd(&slices(&x), 0.05);
    assert!(r[0].q.is_some_and(|q| q.is_finite() && q > 1e180));
    assert_eq!((r[0].p, r[0].reject, &r[0].note), (Some(0.0), true, &None));
    // A spread of 2⁻¹⁰⁷⁰ (subnormal) puts q ≈ 2¹⁰⁷⁰ out of range: q = +∞ with a note.
    let x = vec![vec![0.0, 2f64.powi(-1070), 0.0], vec![1.0, 1.0, 1.0]];
    let r = hsd(&slices(&x), 0.05);
    assert_eq!((r[0].q, r[0].p), (Some(f64::INFINITY), Some(0.0)));
    assert!(r[0].reject);
    assert!(r[0].note.as_ref().unwrap().contains("exceeds"));
    let a = one_way(&slices(&x));
    assert_eq!((a.f, a.p), (Some(f64::INFINITY), Some(0.0)));

    // Means ±1.5e308 apart: the difference of the means exceeds the f64 range (±∞ with a
    // note); q and p are still defined and finite.
    let big = 1.5e308;
    let x = vec![vec![-big, -0.5 * big], vec![big, 0.5 * big]];
    let a = one_way(&slices(&x));
    assert!(a.f.is_some_and(f64::is_finite) && a.p.is_some_and(f64::is_finite));
    let same = one_way(&slices(&map(&x, |v| v / big)));
    assert!(rel(a.f.unwrap(), same.f.unwrap()) <= TOL);
    let r = hsd(&slices(&x), 0.05);
    assert_eq!(r[0].mean_diff, Some(f64::NEG_INFINITY));
    assert!(r[0].q.is_some_and(f64::is_finite) && r[0].p.is_some_and(f64::is_finite));
    assert!(r[0].note.as_ref().unwrap().contains("mean difference"));
}

#[test]
fn spearman_is_invariant_too() {
    let mut rng = Rng(7);
    for set in 0..20 {
        let n = rng.int(3, 30) as usize;
        let grid = 2f64.powi(-10);
        // Small integer ranges: plenty of ties.
        let x: Vec<f64> = (0..n).map(|_| rng.int(-40, 40) as f64 * grid).collect();
        let y: Vec<f64> = (0..n).map(|_| rng.int(-5, 5) as f64).collect();
        let want = rho(&x, &y);
        for (a, b) in [
            (1e200, 0.0),
            (-1e-170, 0.0),
            (1.0, 1e12),
            (-2f64.powi(-600), 2f64.powi(-600) * 1e12),
        ] {
            let ax: Vec<f64> = x.iter().map(|&v| a * v + b).collect();
            let got = rho(&ax, &y);
            assert_eq!(
                got,
                want.map(|r| r * a.signum()),
                "set {set}, {a:e}·x + {b:e}"
            );
        }
    }
}
