//! The statistics of method §7 against an independent implementation: scipy.stats `f_oneway`,
//! `tukey_hsd`, `spearmanr` and `studentized_range` (`tests/fixtures/make_stats_fixture.py`
//! writes `tests/fixtures/stats_scipy.json`).
//!
//! Statistics (F, q, mean differences, rho) must agree to 1e-6 relative; p-values to 1e-6
//! absolute or relative, whichever is looser (method §7). scipy's studentized range p-values are
//! `1 − cdf` with an absolute quadrature tolerance near 1e-11, so tiny Tukey p-values are
//! checked in relative terms against the fixture's separate high-accuracy tail values
//! (`studentized_range_tail`, exact for k = 2), and ANOVA p-values (scipy's `fdtrc`, accurate
//! in relative terms) in relative terms too.

use serde_json::Value;
use usn_experiment::stats::{anova, distributions, spearman, tukey};

fn fixture() -> Value {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/stats_scipy.json"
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

fn df_of(v: &Value) -> f64 {
    match v {
        Value::String(s) if s == "inf" => f64::INFINITY,
        _ => v.as_f64().unwrap(),
    }
}

fn rel_err(got: f64, want: f64) -> f64 {
    if got == want {
        0.0
    } else {
        (got - want).abs() / want.abs()
    }
}

/// Worst errors seen, for the report printed at the end of each test.
#[derive(Default)]
struct Worst {
    abs: f64,
    rel: f64,
}

impl Worst {
    fn see(&mut self, got: f64, want: f64) {
        self.abs = self.abs.max((got - want).abs());
        self.rel = self.rel.max(rel_err(got, want));
    }
}

fn assert_stat(what: &str, got: f64, want: f64) {
    assert!(
        rel_err(got, want) <= 1e-6,
        "{what}: got {got:e}, scipy {want:e} (relative error {:e})",
        rel_err(got, want)
    );
}

fn assert_p(what: &str, got: f64, want: f64) {
    let (abs, rel) = ((got - want).abs(), rel_err(got, want));
    assert!(
        abs <= 1e-6 || rel <= 1e-6,
        "{what}: got {got:e}, scipy {want:e} (abs {abs:e}, rel {rel:e})"
    );
}

#[test]
fn anova_and_tukey_match_scipy() {
    let fx = fixture();
    let cases = fx["anova_tukey"].as_array().unwrap();
    assert!(cases.len() >= 20);
    let (mut f_worst, mut p_worst, mut q_worst, mut d_worst, mut tp_worst) = (
        Worst::default(),
        Worst::default(),
        Worst::default(),
        Worst::default(),
        Worst::default(),
    );
    let mut smallest_p = 1.0f64;
    let (mut tail_worst, mut smallest_tail) = (Worst::default(), 1.0f64);
    for (c, case) in cases.iter().enumerate() {
        let groups: Vec<Vec<f64>> = case["groups"]
            .as_array()
            .unwrap()
            .iter()
            .map(floats)
            .collect();
        let slices: Vec<&[f64]> = groups.iter().map(Vec::as_slice).collect();

        let a = anova::one_way(&slices);
        assert_eq!(a.note, None, "case {c}");
        assert_eq!(a.df_between as u64, case["df_between"].as_u64().unwrap());
        assert_eq!(a.df_within as u64, case["df_within"].as_u64().unwrap());
        let (f, p) = (a.f.unwrap(), a.p.unwrap());
        let (want_f, want_p) = (case["f"].as_f64().unwrap(), case["p"].as_f64().unwrap());
        assert_stat(&format!("case {c} F"), f, want_f);
        assert_p(&format!("case {c} ANOVA p"), p, want_p);
        // scipy's F survival function is accurate in relative terms: hold ours to that too.
        assert!(
            rel_err(p, want_p) <= 1e-8,
            "case {c} ANOVA p {p:e} vs {want_p:e}"
        );
        f_worst.see(f, want_f);
        p_worst.see(p, want_p);
        smallest_p = smallest_p.min(want_p);

        let pairs = tukey::hsd(&slices, 0.05);
        let want = case["pairs"].as_array().unwrap();
        assert_eq!(pairs.len(), want.len(), "case {c}");
        for (got, w) in pairs.iter().zip(want) {
            let what = format!("case {c} pair ({}, {})", got.i, got.j);
            assert_eq!(got.i as u64, w["i"].as_u64().unwrap(), "{what}");
            assert_eq!(got.j as u64, w["j"].as_u64().unwrap(), "{what}");
            assert_eq!(got.note, None, "{what}");
            let (d, q, p) = (got.mean_diff.unwrap(), got.q.unwrap(), got.p.unwrap());
            let (wd, wq, wp) = (
                w["mean_diff"].as_f64().unwrap(),
                w["q"].as_f64().unwrap(),
                w["p"].as_f64().unwrap(),
            );
            assert_stat(&format!("{what} mean_diff"), d, wd);
            assert_stat(&format!("{what} q"), q, wq);
            assert_p(&format!("{what} p"), p, wp);
            assert_eq!(got.reject, p < 0.05);
            if let Some(tail) = w.get("p_tail").and_then(Value::as_f64) {
                assert!(
                    rel_err(p, tail) <= 1e-8,
                    "{what} p {p:e} vs accurate tail {tail:e}"
                );
                tail_worst.see(p, tail);
                smallest_tail = smallest_tail.min(tail);
            }
            d_worst.see(d, wd);
            q_worst.see(q, wq);
            tp_worst.see(p, wp);
        }
    }
    println!(
        "ANOVA F: worst rel {:e}; ANOVA p: worst abs {:e}, rel {:e} (smallest p {smallest_p:e})",
        f_worst.rel, p_worst.abs, p_worst.rel
    );
    println!(
        "Tukey mean_diff worst rel {:e}; q worst rel {:e}; p worst abs {:e} (vs scipy's 1 − cdf)",
        d_worst.rel, q_worst.rel, tp_worst.abs
    );
    println!(
        "Tukey p vs accurate tail values (down to {smallest_tail:e}): worst rel {:e}",
        tail_worst.rel
    );
    assert!(
        smallest_tail < 1e-12,
        "the fixture should reach p-values below 1e-12"
    );
}

/// The scipy cases with the data scaled by `a` (issue 10): F, q and both p-values are scipy's
/// for the unscaled data, and the mean differences scipy's times `a`, to the same tolerances.
/// Without centring and rescaling, ×1e200 overflowed the sums of squares (NaN) and ×1e-170
/// underflowed them (F = +∞).
#[test]
fn anova_and_tukey_match_scipy_at_any_scale() {
    let fx = fixture();
    let scales = [
        1e200,
        1e-170,
        -1e150,
        1e-150,
        2f64.powi(1010),
        2f64.powi(-1000),
    ];
    for (c, case) in fx["anova_tukey"].as_array().unwrap().iter().enumerate() {
        for a in scales {
            let what = format!("case {c} ×{a:e}");
            let groups: Vec<Vec<f64>> = case["groups"]
                .as_array()
                .unwrap()
                .iter()
                .map(|g| floats(g).into_iter().map(|x| a * x).collect())
                .collect();
            let slices: Vec<&[f64]> = groups.iter().map(Vec::as_slice).collect();
            let r = anova::one_way(&slices);
            assert_eq!(r.note, None, "{what}");
            let (f, p) = (r.f.unwrap(), r.p.unwrap());
            let want_p = case["p"].as_f64().unwrap();
            assert_stat(&format!("{what} F"), f, case["f"].as_f64().unwrap());
            assert!(
                rel_err(p, want_p) <= 1e-8,
                "{what} ANOVA p {p:e} vs {want_p:e}"
            );
            let want = case["pairs"].as_array().unwrap();
            for (got, w) in tukey::hsd(&slices, 0.05).iter().zip(want) {
                let what = format!("{what} pair ({}, {})", got.i, got.j);
                assert_eq!(got.note, None, "{what}");
                let (d, q, p) = (got.mean_diff.unwrap(), got.q.unwrap(), got.p.unwrap());
                let wd = a * w["mean_diff"].as_f64().unwrap();
                assert_stat(&format!("{what} mean_diff"), d, wd);
                assert_stat(&format!("{what} q"), q, w["q"].as_f64().unwrap());
                assert_p(&format!("{what} p"), p, w["p"].as_f64().unwrap());
            }
        }
    }
}

#[test]
fn spearman_matches_scipy() {
    let fx = fixture();
    let cases = fx["spearman"].as_array().unwrap();
    assert!(cases.len() >= 20);
    let mut worst = Worst::default();
    for (c, case) in cases.iter().enumerate() {
        let (x, y) = (floats(&case["x"]), floats(&case["y"]));
        let got = spearman::rho(&x, &y);
        match case["rho"].as_f64() {
            None => assert_eq!(got, None, "case {c}: scipy says undefined"),
            Some(want) => {
                let got = got.unwrap_or_else(|| panic!("case {c}: undefined, scipy {want}"));
                // rho can be 0 (or near it): relative 1e-6, with an absolute floor of 1e-12.
                assert!(
                    rel_err(got, want) <= 1e-6 || (got - want).abs() <= 1e-12,
                    "case {c}: rho {got} vs scipy {want}"
                );
                worst.see(got, want);
            }
        }
    }
    println!(
        "Spearman rho: worst abs {:e}, rel {:e}",
        worst.abs, worst.rel
    );
}

#[test]
fn studentized_range_matches_scipy_grid() {
    let fx = fixture();
    let grid = fx["studentized_range_sf"].as_array().unwrap();
    let mut worst = Worst::default();
    let (mut rel_above_1e_6, mut rel_above_1e_3) = (0.0f64, 0.0f64);
    for v in grid {
        let (q, k, df) = (
            v["q"].as_f64().unwrap(),
            v["k"].as_u64().unwrap() as usize,
            df_of(&v["df"]),
        );
        let want = v["sf"].as_f64().unwrap();
        let got = distributions::studentized_range_sf(q, k, df);
        assert_p(&format!("sf(q={q}, k={k}, df={df})"), got, want);
        // scipy's value is 1 − cdf with an absolute tolerance near 1e-11.
        assert!(
            (got - want).abs() <= 1e-9,
            "sf(q={q}, k={k}, df={df}): {got:e} vs scipy {want:e}"
        );
        let cdf = distributions::studentized_range_cdf(q, k, df);
        assert!(
            (cdf + got - 1.0).abs() <= 1e-12,
            "cdf + sf at q={q}, k={k}, df={df}"
        );
        worst.see(got, want);
        if want > 1e-6 {
            rel_above_1e_6 = rel_above_1e_6.max(rel_err(got, want));
        }
        if want > 1e-3 {
            rel_above_1e_3 = rel_above_1e_3.max(rel_err(got, want));
        }
    }
    println!(
        "studentized range sf vs scipy ({} points): worst abs {:e}; worst rel {:e} where \
         sf > 1e-6, {:e} where sf > 1e-3",
        grid.len(),
        worst.abs,
        rel_above_1e_6,
        rel_above_1e_3
    );
}

#[test]
fn studentized_range_tail_keeps_relative_accuracy() {
    let fx = fixture();
    let tail = fx["studentized_range_tail"].as_array().unwrap();
    let (mut exact_k2, mut quad) = (Worst::default(), Worst::default());
    let mut smallest = 1.0f64;
    for v in tail {
        let (q, k, df) = (
            v["q"].as_f64().unwrap(),
            v["k"].as_u64().unwrap() as usize,
            df_of(&v["df"]),
        );
        let want = v["sf"].as_f64().unwrap();
        let got = distributions::studentized_range_sf(q, k, df);
        assert!(
            rel_err(got, want) <= 1e-8,
            "tail sf(q={q}, k={k}, df={df}) = {got:e} vs reference {want:e} ({})",
            v["method"]
        );
        if v["method"] == "t" {
            exact_k2.see(got, want);
        } else {
            quad.see(got, want);
        }
        smallest = smallest.min(want);
    }
    println!(
        "studentized range tail ({} points, down to {smallest:e}): worst rel {:e} (k = 2, exact \
         via t), {:e} (k > 2, min/max quadrature)",
        tail.len(),
        exact_k2.rel,
        quad.rel
    );
}
