//! The paired statistics of method §9 against independent implementations: scipy.stats
//! `ttest_rel`, `wilcoxon` (its defaults) and `bootstrap`, statsmodels' `multipletests(…,
//! "holm")` and `TTestPower` (`tests/fixtures/make_paired_fixture.py` writes
//! `tests/fixtures/paired_scipy.json`; its versions are recorded in the file).
//!
//! p-values agree to 1e-9 relative (the bound) wherever scipy gives them; t and the
//! Wilcoxon statistic to 1e-12 relative; Holm's adjusted values to 1e-15 relative; the power to
//! 1e-9 relative; the minimum detectable effect to 1e-9 relative of the fixture's full-precision
//! root and to 5e-5 of statsmodels' `solve_power` itself (its root finder stops early: the
//! fixture's values are up to 2.2e-5 off the root of its own power function). The
//! bootstrap is Monte Carlo: its intervals agree with scipy's within five combined Monte-Carlo
//! standard errors, and its coverage on known distributions with scipy's within four.
//!
//! Where scipy returns a number for a test method §9 calls undefined (`s_d = 0`: scipy's
//! `t = ±∞`, `p = 0`; every difference zero: scipy's Wilcoxon `p = 1`), ours is `None`.

use serde_json::Value;
use usn_experiment::stats::bootstrap::{mean_interval, Resamples, RESAMPLES};
use usn_experiment::stats::holm::holm;
use usn_experiment::stats::paired_t::paired_t;
use usn_experiment::stats::power::{min_detectable_effect, power};
use usn_experiment::stats::wilcoxon::{wilcoxon, WilcoxonMethod};

fn fixture() -> Value {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/paired_scipy.json"
    ))
    .unwrap();
    serde_json::from_str(&text).unwrap()
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn rel_err(got: f64, want: f64) -> f64 {
    if got == want {
        0.0
    } else {
        (got - want).abs() / want.abs()
    }
}

fn assert_rel(what: &str, got: f64, want: f64, tol: f64) -> f64 {
    let e = rel_err(got, want);
    assert!(
        e <= tol,
        "{what}: got {got:e}, reference {want:e} (relative error {e:e})"
    );
    e
}

#[test]
fn fixture_records_its_versions() {
    let fx = fixture();
    let v = &fx["versions"];
    assert!(v["scipy"].as_str().unwrap().starts_with("1.17"), "{v}");
    assert!(v["statsmodels"].as_str().is_some());
}

#[test]
fn paired_t_matches_scipy_ttest_rel() {
    let fx = fixture();
    let (mut worst_t, mut worst_p, mut smallest) = (0.0f64, 0.0f64, 1.0f64);
    let mut checked = 0;
    for (c, case) in fx["paired"].as_array().unwrap().iter().enumerate() {
        let (a, b) = (floats(&case["a"]), floats(&case["b"]));
        let d: Vec<f64> = a.iter().zip(&b).map(|(x, y)| x - y).collect();
        let r = paired_t(&d);
        let what = format!("case {c} ({})", case["kind"]);
        if r.diff.sd == Some(0.0) {
            assert!(r.t.is_none() && r.p.is_none() && r.note.is_some(), "{what}");
            continue;
        }
        let (t, p) = (r.t.unwrap(), r.p.unwrap());
        worst_t = worst_t.max(assert_rel(&what, t, case["t"].as_f64().unwrap(), 1e-12));
        let want = case["t_p"].as_f64().unwrap();
        worst_p = worst_p.max(assert_rel(&format!("{what} p"), p, want, 1e-9));
        smallest = smallest.min(want);
        checked += 1;
    }
    println!(
        "paired t: {checked} cases, t worst rel {worst_t:e}, p worst rel {worst_p:e} \
         (smallest p {smallest:e})"
    );
    assert!(checked >= 70 && smallest < 1e-20);
}

#[test]
fn wilcoxon_matches_scipy_defaults() {
    let fx = fixture();
    let mut seen = [0usize; 3];
    let (mut worst_p, mut smallest) = (0.0f64, 1.0f64);
    for (c, case) in fx["paired"].as_array().unwrap().iter().enumerate() {
        let (a, b) = (floats(&case["a"]), floats(&case["b"]));
        let d: Vec<f64> = a.iter().zip(&b).map(|(x, y)| x - y).collect();
        let w = wilcoxon(&d);
        let what = format!("case {c} ({}, n {})", case["kind"], d.len());
        let (n, zeros) = (
            case["n"].as_u64().unwrap() as usize,
            case["zeros"].as_u64().unwrap() as usize,
        );
        assert_eq!((w.n, w.zeros), (n, zeros), "{what}");
        if zeros == n {
            assert!(w.p.is_none() && w.note.is_some(), "{what}");
            continue;
        }
        let ties = case["ties"].as_bool().unwrap();
        let method = w.method.unwrap();
        let want_method = if n > 50 {
            WilcoxonMethod::Normal
        } else if !ties && zeros == 0 {
            WilcoxonMethod::Exact
        } else if n <= 13 {
            WilcoxonMethod::ExactSigns
        } else {
            WilcoxonMethod::Normal
        };
        assert_eq!(method, want_method, "{what}");
        seen[method as usize] += 1;
        assert_rel(
            &format!("{what} statistic"),
            w.statistic.unwrap(),
            case["w"].as_f64().unwrap(),
            1e-12,
        );
        let want = case["w_p"].as_f64().unwrap();
        worst_p = worst_p.max(assert_rel(
            &format!("{what} p ({})", method.name()),
            w.p.unwrap(),
            want,
            1e-9,
        ));
        smallest = smallest.min(want);
    }
    println!(
        "Wilcoxon: {} exact, {} exact over sign assignments, {} normal; p worst rel \
         {worst_p:e} (smallest p {smallest:e})",
        seen[0], seen[1], seen[2]
    );
    assert!(
        seen.iter().all(|&k| k >= 8),
        "every branch checked: {seen:?}"
    );
}

#[test]
fn holm_matches_statsmodels() {
    let fx = fixture();
    let mut worst = 0.0f64;
    for (c, case) in fx["holm"].as_array().unwrap().iter().enumerate() {
        let p: Vec<Option<f64>> = floats(&case["p"]).into_iter().map(Some).collect();
        let want = floats(&case["holm"]);
        let got = holm(&p);
        for (k, (g, w)) in got.iter().zip(&want).enumerate() {
            worst = worst.max(assert_rel(
                &format!("family {c}, p {k}"),
                g.unwrap(),
                *w,
                1e-15,
            ));
        }
    }
    println!("Holm: worst rel {worst:e}");
}

#[test]
fn power_and_minimum_detectable_effect_match_statsmodels() {
    let fx = fixture();
    let mut worst = 0.0f64;
    for g in fx["power"].as_array().unwrap() {
        let (d, n) = (g["d"].as_f64().unwrap(), g["n"].as_u64().unwrap() as usize);
        let want = g["power"].as_f64().unwrap();
        worst = worst.max(assert_rel(
            &format!("power d {d} n {n}"),
            power(d, n, 0.05),
            want,
            1e-9,
        ));
    }
    println!("power: worst rel {worst:e}");
    let (mut worst_precise, mut worst_sp) = (0.0f64, 0.0f64);
    for m in fx["mde"].as_array().unwrap() {
        let n = m["n"].as_u64().unwrap() as usize;
        let got = min_detectable_effect(n, 0.05, 0.8).unwrap();
        let what = format!("MDE n {n}");
        worst_precise =
            worst_precise.max(assert_rel(&what, got, m["precise"].as_f64().unwrap(), 1e-9));
        worst_sp = worst_sp.max(assert_rel(
            &what,
            got,
            m["solve_power"].as_f64().unwrap(),
            5e-5,
        ));
    }
    println!(
        "minimum detectable effect: worst rel {worst_precise:e} (full-precision root), \
         {worst_sp:e} (statsmodels solve_power)"
    );
}

#[test]
fn bootstrap_intervals_agree_with_scipy_within_monte_carlo_error() {
    let fx = fixture();
    for (c, case) in fx["bootstrap_intervals"]
        .as_array()
        .unwrap()
        .iter()
        .enumerate()
    {
        let d = floats(&case["d"]);
        let got = mean_interval(&d, 1000 + c as u64, RESAMPLES, 0.95).unwrap();
        // Standard error of a 2.5 % quantile of B resample means ≈ √(q(1−q)/B) / φ(z_q)
        // × SE(mean) = 0.0267 × SE(mean); two independent estimates, five standard errors.
        let tol = 5.0 * 2f64.sqrt() * 0.0267 * case["se_mean"].as_f64().unwrap();
        for (end, g, w) in [("lo", got.lo, &case["lo"]), ("hi", got.hi, &case["hi"])] {
            let w = w.as_f64().unwrap();
            assert!(
                (g - w).abs() <= tol,
                "case {c} {end}: ours {g}, scipy {w}, tolerance {tol}"
            );
        }
    }
}

#[test]
fn bootstrap_coverage_matches_scipy_on_known_distributions() {
    use rand::SeedableRng;
    use rand_distr::{Distribution, Exp1, StandardNormal};
    let fx = fixture();
    for case in fx["bootstrap_coverage"].as_array().unwrap() {
        let dist = case["distribution"].as_str().unwrap();
        let n = case["n"].as_u64().unwrap() as usize;
        let mean = case["mean"].as_f64().unwrap();
        let reps = case["replications"].as_u64().unwrap() as usize;
        let resamples = case["resamples"].as_u64().unwrap() as usize;
        let scipy = case["covered"].as_f64().unwrap() / reps as f64;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(99);
        let rows = Resamples::draw(5, n, resamples);
        let mut covered = 0;
        for _ in 0..reps {
            let d: Vec<f64> = (0..n)
                .map(|_| match dist {
                    "normal" => StandardNormal.sample(&mut rng),
                    _ => Exp1.sample(&mut rng),
                })
                .collect();
            let i = rows.mean_interval(&d, 0.95);
            covered += usize::from(i.lo <= mean && mean <= i.hi);
        }
        let ours = covered as f64 / reps as f64;
        let se = (2.0 * scipy * (1.0 - scipy) / reps as f64).sqrt();
        println!("coverage {dist} n={n}: ours {ours:.4}, scipy {scipy:.4} (±{se:.4})");
        assert!(
            (ours - scipy).abs() <= 4.0 * se,
            "{dist}: coverage {ours} vs scipy's {scipy}"
        );
        // The percentile interval under-covers a little at these sizes, never badly.
        assert!(ours > 0.88 && ours < 0.98, "{dist}: coverage {ours}");
    }
}
