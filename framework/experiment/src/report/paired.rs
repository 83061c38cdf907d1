//! Paired statistics, power and the "Can this table tell?" section (method §9).
//!
//! Every method of a seed trains on the same noisy labels, so at each (noise entry, rate) every
//! pair of methods is compared seed by seed over the seeds both finished: the mean paired
//! difference with its seeded 95 % bootstrap interval, the paired t-test and the Wilcoxon
//! signed-rank test, Holm–Bonferroni over the comparisons of the cell, the minimum detectable
//! difference of the paired t-test and a verdict in words. Tukey's HSD (method §7) is
//! unchanged; this is reported beside it.
//!
//! Report-only: nothing here changes a trial, its key or its numbers. The bootstrap of a cell
//! is seeded by `derive_seed(master seed, ["report", "bootstrap", noise label, ε])`, so the same
//! records give the same bits; every comparison of a cell with the same number of pairs
//! resamples the same seeds.

use super::significance::Improvement as SettingImprovement;
use super::ResultSet;
use crate::stats::compare::{paired_differences, CellContext, Comparison, Scores};
use crate::stats::holm::holm;
use crate::stats::power::Effects;
use crate::stats::verdict::{needed_words, num, signed, verdict, Headroom, Verdict, ALPHA};
use std::fmt::Write;
use usn_core::rng::derive_seed;

/// One pair `i < j` of methods of a cell (`d = score_i − score_j`, the sign of Tukey's
/// `mean_i − mean_j`).
#[derive(Clone, Debug, PartialEq)]
pub struct PairTests {
    /// Index of the first method (into `ResultSet::methods`).
    pub i: usize,
    /// Index of the second method, `j > i`.
    pub j: usize,
    /// The paired statistics.
    pub cmp: Comparison,
    /// Holm-adjusted paired t p-value over the cell's comparisons.
    pub t_holm: Option<f64>,
    /// Holm-adjusted Wilcoxon p-value over the cell's comparisons.
    pub w_holm: Option<f64>,
    /// The verdict (method §9).
    pub verdict: Verdict,
}

/// The paired statistics of one (noise entry, rate).
#[derive(Clone, Debug, PartialEq)]
pub struct CellTests {
    /// Index of the noise entry.
    pub noise: usize,
    /// Index of the rate.
    pub rate: usize,
    /// Every pair of methods but the reference, in the order (0,1), (0,2), …, (1,2), ….
    pub pairs: Vec<PairTests>,
    /// The cell's headroom, when the recipe has a clean-label reference and a baseline.
    pub headroom: Option<Headroom>,
    /// The (reference, baseline) methods of the headroom, when it is defined.
    pub headroom_of: Option<(usize, usize)>,
}

/// The baseline of the headroom (method §9: CE): the first method with loss `ce` that is not
/// the reference.
fn baseline(r: &ResultSet, reference: Option<usize>) -> Option<usize> {
    (0..r.methods.len()).find(|&m| {
        Some(m) != reference && r.methods[m].loss == "ce" && !r.methods[m].is_reference()
    })
}

fn scores(r: &ResultSet, noise: usize, rate: usize, m: usize) -> Scores<'_> {
    let n = &r.noise[noise];
    Scores {
        seeds: n
            .seeds
            .get(rate)
            .and_then(|s| s.get(m))
            .map_or(&[], Vec::as_slice),
        values: &n.returns[rate][m],
    }
}

/// The bootstrap seed of a cell.
pub fn cell_seed(r: &ResultSet, noise: usize, rate: usize) -> u64 {
    let n = &r.noise[noise];
    derive_seed(
        r.master_seed.unwrap_or(0),
        &["report", "bootstrap", &n.label, &n.rates[rate].to_string()],
    )
}

/// The paired statistics of every cell (method §9). `reference` is the clean-label reference
/// method, when the recipe has one: it is left out of the comparisons and gives each cell its
/// headroom over the baseline (the first CE method).
pub fn tests(r: &ResultSet, reference: Option<usize>) -> Vec<CellTests> {
    let methods: Vec<usize> = (0..r.methods.len())
        .filter(|&m| Some(m) != reference)
        .collect();
    let base = baseline(r, reference);
    let mut effects = Effects::default();
    let mut out = Vec::new();
    for (ni, n) in r.noise.iter().enumerate() {
        for ri in 0..n.rates.len() {
            let headroom = reference
                .zip(base)
                .map(|(c, b)| Headroom::of(scores(r, ni, ri, c), scores(r, ni, ri, b)));
            let mut cell = CellContext::new(cell_seed(r, ni, ri), std::mem::take(&mut effects));
            let mut raw = Vec::new();
            for (k, &i) in methods.iter().enumerate() {
                for &j in &methods[k + 1..] {
                    let d = paired_differences(scores(r, ni, ri, i), scores(r, ni, ri, j));
                    raw.push((i, j, cell.compare(&d)));
                }
            }
            let t_holm = holm(&raw.iter().map(|(_, _, c)| c.t.p).collect::<Vec<_>>());
            let w_holm = holm(&raw.iter().map(|(_, _, c)| c.wilcoxon.p).collect::<Vec<_>>());
            let pairs = raw
                .into_iter()
                .zip(t_holm.into_iter().zip(w_holm))
                .map(|((i, j, cmp), (t_holm, w_holm))| PairTests {
                    verdict: verdict(&cmp, t_holm, headroom.as_ref(), &mut cell.effects),
                    i,
                    j,
                    cmp,
                    t_holm,
                    w_holm,
                })
                .collect();
            effects = cell.into_effects();
            out.push(CellTests {
                noise: ni,
                rate: ri,
                pairs,
                headroom,
                headroom_of: reference.zip(base),
            });
        }
    }
    out
}

/// The ratio of significant improvements under the paired test (method §9 beside §7's): of
/// the settings where a USN method and a baseline were compared (at least 2 seeds both
/// finished), those where the mean paired difference favours the USN method and the
/// Holm-adjusted paired t p-value is below 0.05. As with Tukey's ratio, a setting where the
/// two scored the same in every seed is a tie, and one where they differ by the same amount
/// in every seed (no spread) is a certain difference.
pub fn improvements(
    r: &ResultSet,
    cells: &[CellTests],
    noise: Option<usize>,
) -> Vec<SettingImprovement> {
    let mut out = Vec::new();
    // References (clean labels, the exact oracle) are never contenders.
    let contenders = || (0..r.methods.len()).filter(|&m| !r.methods[m].is_reference());
    for u in contenders().filter(|&m| r.methods[m].is_usn()) {
        for b in contenders().filter(|&m| !r.methods[m].is_usn()) {
            let mut imp = SettingImprovement {
                usn: u,
                baseline: b,
                significant: 0,
                settings: 0,
                ties: 0,
            };
            for c in cells.iter().filter(|c| noise.is_none_or(|n| n == c.noise)) {
                let Some(pair) = c.pairs.iter().find(|p| (p.i, p.j) == (u.min(b), u.max(b))) else {
                    continue;
                };
                let diff = pair.cmp.t.diff;
                let (Some(mean), Some(sd)) = (diff.mean, diff.sd) else {
                    continue;
                };
                let usn_better = if u == pair.i { mean > 0.0 } else { mean < 0.0 };
                match pair.t_holm {
                    Some(p) => imp.significant += usize::from(usn_better && p < ALPHA),
                    None if sd == 0.0 && mean == 0.0 => imp.ties += 1,
                    None if sd == 0.0 => imp.significant += usize::from(usn_better),
                    None => continue,
                }
                imp.settings += 1;
            }
            out.push(imp);
        }
    }
    out
}

/// The Markdown table of the ratios of significant improvements under the paired test, laid
/// out as Tukey's (one column per noise entry and one over all); empty without USN methods
/// and baselines.
pub fn markdown_improvements(r: &ResultSet, cells: &[CellTests]) -> String {
    let all = improvements(r, cells, None);
    if all.is_empty() {
        return String::new();
    }
    let per: Vec<Vec<SettingImprovement>> = (0..r.noise.len())
        .map(|ni| improvements(r, cells, Some(ni)))
        .collect();
    let mut s = format!(
        "### The same ratio under the paired t-test (method §9)\n\nShare of settings where the \
         USN method's mean paired difference in {} over the seeds both finished favours it and \
         the paired t-test, Holm-adjusted over the comparisons of the setting, rejects equality \
         at α = 0.05 (ties and differences without spread as above).\n\n| USN method | baseline |",
        r.metric_name()
    );
    for n in &r.noise {
        let _ = write!(s, " {} |", n.label);
    }
    s.push_str(" all |\n|---|---|");
    for _ in 0..=r.noise.len() {
        s.push_str("---|");
    }
    s.push('\n');
    for (k, imp) in all.iter().enumerate() {
        let _ = write!(
            s,
            "| {} | {} |",
            r.methods[imp.usn].name, r.methods[imp.baseline].name
        );
        for p in &per {
            let _ = write!(s, " {} |", super::significance::ratio_cell(&p[k]));
        }
        let _ = writeln!(s, " {} |", super::significance::ratio_cell(imp));
    }
    s.push('\n');
    s
}

/// The median of `v` (the lower middle value for an even count); `None` when empty.
fn median<T: Copy + Ord>(v: &mut [T]) -> Option<T> {
    if v.is_empty() {
        return None;
    }
    v.sort_unstable();
    Some(v[(v.len() - 1) / 2])
}

/// The median of finite `v`; `None` when empty.
fn median_f(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let k = v.len() / 2;
    Some(if v.len() % 2 == 1 {
        v[k]
    } else {
        0.5 * (v[k - 1] + v[k])
    })
}

/// Seeds needed as a sortable number (`Err(max)` above every `Ok`).
fn needed_key(n: Result<usize, usize>) -> (usize, usize) {
    match n {
        Ok(n) => (0, n),
        Err(m) => (1, m),
    }
}

fn needed_from_key((over, n): (usize, usize)) -> Result<usize, usize> {
    if over == 1 {
        Err(n)
    } else {
        Ok(n)
    }
}

/// The verdict of a cell in words: what its comparisons can tell, and what to do.
pub fn cell_words(cell: &CellTests) -> String {
    let m = cell.pairs.len();
    if m == 0 {
        return "nothing to compare".into();
    }
    let count = |f: &dyn Fn(&Verdict) -> bool| cell.pairs.iter().filter(|p| f(&p.verdict)).count();
    let resolved = count(&|v| matches!(v, Verdict::Resolved { .. }));
    if resolved == m {
        return "differences resolved".into();
    }
    let mut parts = Vec::new();
    if let Some(h) = &cell.headroom {
        if !h.resolved {
            parts.push(format!(
                "no headroom (the noise does not measurably hurt the baseline here{}): \
                 no method can show a gain",
                h.value.map_or(String::new(), |v| format!(
                    "; clean − baseline = {}",
                    signed(v)
                ))
            ));
        }
    }
    let mut needed: Vec<(usize, usize)> = cell
        .pairs
        .iter()
        .filter_map(|p| match &p.verdict {
            Verdict::TooFewSeeds { needed, .. } => Some(needed_key(*needed)),
            Verdict::NotResolved {
                needed: Some(n), ..
            } => Some(needed_key(*n)),
            _ => None,
        })
        .collect();
    let too_few = count(&|v| matches!(v, Verdict::TooFewSeeds { .. }));
    let not_resolved = count(&|v| matches!(v, Verdict::NotResolved { .. }));
    if let Some(n) = median(&mut needed) {
        let n = needed_words(needed_from_key(n));
        if too_few > 0 {
            parts.push(format!(
                "too few seeds (need {n} to detect half the headroom; median over {too_few} \
                 comparison{})",
                if too_few == 1 { "" } else { "s" }
            ));
        } else if not_resolved > 0 {
            parts.push(format!(
                "not resolved: {n} would resolve differences as large as those observed \
                 (median over {not_resolved} comparison{})",
                if not_resolved == 1 { "" } else { "s" }
            ));
        }
    }
    let flat = count(&|v| matches!(v, Verdict::NoDifferenceAboveMdd { .. }));
    if flat + resolved == m {
        let mut mdds: Vec<f64> = cell.pairs.iter().filter_map(|p| p.cmp.mdd).collect();
        return format!(
            "no difference larger than the MDD{} (the test could see half the headroom)",
            median_f(&mut mdds).map_or(String::new(), |x| format!(" ({})", num(x)))
        );
    }
    if flat > 0 {
        parts.push(format!(
            "{flat} comparison{} with no difference larger than the MDD",
            if flat == 1 { "" } else { "s" }
        ));
    }
    let same = count(&|v| matches!(v, Verdict::Identical | Verdict::ConstantDifference { .. }));
    if same > 0 {
        parts.push(format!(
            "{same} comparison{} without spread (identical, or the same difference in every seed)",
            if same == 1 { "" } else { "s" }
        ));
    }
    let untestable = count(&|v| matches!(v, Verdict::TooFewPairs { .. }));
    if untestable > 0 {
        parts.push(format!(
            "{untestable} comparison{} with fewer than 2 seeds both finished: run more seeds",
            if untestable == 1 { "" } else { "s" }
        ));
    }
    if parts.is_empty() {
        "not resolved".into()
    } else {
        parts.join("; ")
    }
}

/// How many resolved comparisons a cell's row lists by name.
const LISTED: usize = 3;

/// The section "Can this table tell?" (method §9): one table per noise entry, one row per
/// rate, with what the paired comparisons of that cell resolve (the most significant few by
/// name, the better method first), their typical minimum
/// detectable difference and the verdict in words; every comparison is in
/// `significance.csv`. Empty with fewer than two methods.
pub fn markdown(r: &ResultSet, cells: &[CellTests]) -> String {
    if cells.iter().all(|c| c.pairs.is_empty()) {
        return String::new();
    }
    let with_reference = cells.iter().any(|c| c.headroom.is_some());
    let mut s = format!(
        "## Can this table tell? (method §9)\n\nEvery method of a seed trains on the same noisy \
         labels, so each pair of methods is compared seed by seed over the seeds both finished: \
         the paired t-test, Holm-adjusted over the comparisons of each setting (α = {ALPHA}). \
         *MDD* is the smallest difference in {} the paired t-test detects with power 0.8 at the \
         observed spread of the paired differences; the median over the setting's comparisons \
         is shown. Every comparison, with its mean paired difference, bootstrap 95 % interval, \
         Wilcoxon p-value and verdict, is in `significance.csv`.\n\n",
        r.metric_name()
    );
    if let Some((c, b)) = cells.iter().find_map(|c| c.headroom_of) {
        let _ = writeln!(
            s,
            "*Headroom*: the clean-label reference `{}` minus the baseline `{}` (its mean over \
             seeds); a comparison is worth resolving when it exceeds half the headroom. *No \
             headroom*: the reference is not resolved above the baseline, so the noise does not \
             measurably hurt it and no method can show a gain.\n",
            r.methods[c].name, r.methods[b].name
        );
    }
    if !with_reference {
        s.push_str(
            "This recipe has no clean-label reference, so the report cannot tell *no headroom* \
             (the noise does not hurt the baseline) from *too few seeds*; the seeds quoted \
             would resolve differences as large as those observed.\n\n",
        );
    }
    for (ni, n) in r.noise.iter().enumerate() {
        let mine: Vec<&CellTests> = cells.iter().filter(|c| c.noise == ni).collect();
        if mine.iter().all(|c| c.pairs.is_empty()) {
            continue;
        }
        let _ = write!(s, "### {}\n\n| ε | seeds |", n.label);
        if with_reference {
            s.push_str(" headroom |");
        }
        s.push_str(" resolved | MDD | verdict |\n|---|---|");
        if with_reference {
            s.push_str("---|");
        }
        s.push_str("---|---|---|\n");
        for c in mine {
            let mut ns: Vec<usize> = c.pairs.iter().map(|p| p.cmp.t.diff.n).collect();
            ns.sort_unstable();
            let seeds = match (ns.first(), ns.last()) {
                (Some(a), Some(b)) if a == b => a.to_string(),
                (Some(a), Some(b)) => format!("{a}–{b}"),
                _ => "—".into(),
            };
            let _ = write!(s, "| {} | {seeds} |", n.rates[c.rate]);
            if with_reference {
                let h = c.headroom.as_ref().map_or("—".to_string(), |h| {
                    match (h.value, h.resolved) {
                        (Some(v), true) => signed(v),
                        (Some(v), false) => format!("{} (not resolved)", signed(v)),
                        (None, _) => "—".into(),
                    }
                });
                let _ = write!(s, " {h} |");
            }
            // The most significant first (ties in recipe order).
            let mut resolved: Vec<&PairTests> = c
                .pairs
                .iter()
                .filter(|p| matches!(p.verdict, Verdict::Resolved { .. }))
                .collect();
            resolved.sort_by(|a, b| {
                let key = |p: &PairTests| p.t_holm.unwrap_or(0.0);
                key(a).total_cmp(&key(b))
            });
            let mut listed = format!("{} of {}", resolved.len(), c.pairs.len());
            for (k, p) in resolved.iter().enumerate() {
                if k == LISTED {
                    let _ = write!(listed, "; {} more", resolved.len() - LISTED);
                    break;
                }
                if let Verdict::Resolved { diff, lo, hi, .. } = p.verdict {
                    // Name the better method first.
                    let (a, b, d, lo, hi) = if diff >= 0.0 {
                        (p.i, p.j, diff, lo, hi)
                    } else {
                        (p.j, p.i, -diff, -hi, -lo)
                    };
                    let _ = write!(
                        listed,
                        "; {} > {} by {} (95 % CI {} to {})",
                        r.methods[a].name,
                        r.methods[b].name,
                        num(d),
                        num(lo),
                        num(hi)
                    );
                }
            }
            let mut mdds: Vec<f64> = c.pairs.iter().filter_map(|p| p.cmp.mdd).collect();
            let mdd = median_f(&mut mdds).map_or("—".to_string(), num);
            let _ = writeln!(s, " {listed} | {mdd} | {} |", cell_words(c));
        }
        s.push('\n');
    }
    s
}

/// The CSV columns this module adds to each row of `significance.csv`, after Tukey's.
pub const CSV_COLUMNS: &str = "paired_n,paired_mean_diff,paired_ci_lo,paired_ci_hi,paired_t,\
paired_p,paired_p_holm,wilcoxon_w,wilcoxon_p,wilcoxon_p_holm,wilcoxon_method,mdd,verdict,\
verdict_text";

/// The CSV fields of pair `(i, j)` of cell `(noise, rate)` (see [`CSV_COLUMNS`]); empty fields
/// when the pair was not compared (the reference) or a value is undefined.
pub fn csv_fields(cells: &[CellTests], noise: usize, rate: usize, i: usize, j: usize) -> String {
    let Some(p) = cells
        .iter()
        .find(|c| (c.noise, c.rate) == (noise, rate))
        .and_then(|c| c.pairs.iter().find(|p| (p.i, p.j) == (i, j)))
    else {
        return ",".repeat(CSV_COLUMNS.matches(',').count());
    };
    let f = |v: Option<f64>| v.map_or(String::new(), |x| x.to_string());
    let c = &p.cmp;
    [
        c.t.diff.n.to_string(),
        f(c.t.diff.mean),
        f(c.interval.map(|i| i.lo)),
        f(c.interval.map(|i| i.hi)),
        f(c.t.t),
        f(c.t.p),
        f(p.t_holm),
        f(c.wilcoxon.statistic),
        f(c.wilcoxon.p),
        f(p.w_holm),
        c.wilcoxon
            .method
            .map_or(String::new(), |m| m.name().to_string()),
        f(c.mdd),
        p.verdict.name().to_string(),
        super::table::quote(&p.verdict.words()),
    ]
    .join(",")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::{MethodInfo, NoiseResults};

    /// Three methods (BC, BC-USN, a clean reference "clean") at two rates, seeds 0..n.
    fn results(returns: Vec<Vec<Vec<f64>>>) -> ResultSet {
        let rates = (0..returns.len()).map(|i| (i + 1) as f64 / 10.0).collect();
        let m = returns[0].len();
        let names = [("BC", "ce"), ("BC-USN", "usn"), ("clean", "ce")];
        ResultSet {
            title: "t".into(),
            metric: "return".into(),
            methods: names[..m]
                .iter()
                .map(|(n, l)| MethodInfo::new(*n, *l))
                .collect(),
            noise: vec![NoiseResults::for_test("symmetric", rates, returns)],
            failed: 0,
            errors: Vec::new(),
            master_seed: Some(7),
        }
    }

    fn base() -> Vec<f64> {
        vec![100.0, 80.0, 120.0, 90.0, 110.0, 95.0, 105.0, 85.0]
    }

    /// USN is BC + 20 ± 1 at ε = 0.1 (resolved) and BC plus a little noise at ε = 0.2 (not
    /// resolved).
    fn two_methods() -> ResultSet {
        let b = base();
        let up: Vec<f64> = b
            .iter()
            .enumerate()
            .map(|(k, x)| x + 20.0 + if k % 2 == 0 { 1.0 } else { -1.0 })
            .collect();
        let noisy: Vec<f64> = b
            .iter()
            .enumerate()
            .map(|(k, x)| x + [3.0, -4.0, 5.0, -2.0, 1.0, -6.0, 2.0, 0.5][k])
            .collect();
        results(vec![vec![b.clone(), up], vec![b, noisy]])
    }

    #[test]
    fn resolved_and_not_resolved_without_a_reference() {
        let r = two_methods();
        let cells = tests(&r, None);
        assert_eq!(cells.len(), 2);
        let p = &cells[0].pairs[0];
        assert_eq!((p.i, p.j), (0, 1));
        // d = BC − USN = −20 ∓ 1.
        assert!((p.cmp.t.diff.mean.unwrap() + 20.0).abs() < 1e-12);
        assert!(
            matches!(p.verdict, Verdict::Resolved { .. }),
            "{:?}",
            p.verdict
        );
        assert_eq!(p.cmp.wilcoxon.p, Some(2.0 / 256.0));
        let q = &cells[1].pairs[0];
        assert!(
            matches!(q.verdict, Verdict::NotResolved { .. }),
            "{:?}",
            q.verdict
        );
        assert_eq!(cell_words(&cells[0]), "differences resolved");
        assert!(cell_words(&cells[1]).starts_with("not resolved: ≈ "));

        let md = markdown(&r, &cells);
        assert!(md.contains("## Can this table tell? (method §9)"), "{md}");
        assert!(md.contains("no clean-label reference"), "{md}");
        assert!(
            md.contains("| 0.1 | 8 | 1 of 1; BC-USN > BC by 20.0 (95 % CI "),
            "{md}"
        );
        assert!(md.contains("| differences resolved |"), "{md}");
        assert!(!md.contains("NaN"), "{md}");

        let imp = improvements(&r, &cells, None);
        assert_eq!(
            (imp[0].significant, imp[0].settings, imp[0].ties),
            (1, 2, 0)
        );
        let t = markdown_improvements(&r, &cells);
        assert!(
            t.contains("| BC-USN | BC | 1/2 (0.50) | 1/2 (0.50) |"),
            "{t}"
        );
    }

    /// With a clean reference (method 2) supplied by the test: at ε = 0.1 the reference is
    /// level with BC (no headroom); at ε = 0.2 it is 30 above (headroom resolved), and the
    /// noisy USN − BC comparison gets "too few seeds" or "no difference above the MDD".
    #[test]
    fn headroom_verdicts_with_a_reference() {
        let b = base();
        let level: Vec<f64> = b
            .iter()
            .enumerate()
            .map(|(k, x)| x + [0.5, -0.5][k % 2])
            .collect();
        let above: Vec<f64> = b.iter().map(|x| x + 30.0).collect();
        let wide: Vec<f64> = b
            .iter()
            .enumerate()
            .map(|(k, x)| x + [30.0, -40.0, 50.0, -20.0, 10.0, -60.0, 20.0, 5.0][k])
            .collect();
        let noisy: Vec<f64> = b
            .iter()
            .enumerate()
            .map(|(k, x)| x + [3.0, -4.0, 5.0, -2.0, 1.0, -6.0, 2.0, 0.5][k])
            .collect();
        let r = results(vec![
            vec![b.clone(), noisy.clone(), level],
            vec![b.clone(), wide, above.clone()],
            vec![b, noisy, above],
        ]);
        let cells = tests(&r, Some(2));
        // The reference is left out of the comparisons.
        assert!(cells.iter().all(|c| c.pairs.len() == 1));
        let h0 = cells[0].headroom.as_ref().unwrap();
        assert!(!h0.resolved);
        assert!(matches!(
            cells[0].pairs[0].verdict,
            Verdict::NoHeadroom { .. }
        ));
        assert!(cell_words(&cells[0]).starts_with("no headroom"));
        let h1 = cells[1].headroom.as_ref().unwrap();
        assert!(h1.resolved && h1.value == Some(30.0));
        let v = &cells[1].pairs[0].verdict;
        let Verdict::TooFewSeeds { needed, target, .. } = v else {
            panic!("{v:?}")
        };
        assert_eq!(*target, 15.0);
        assert!(needed.unwrap() > 8);
        assert!(cell_words(&cells[1]).starts_with("too few seeds (need ≈ "));
        assert!(matches!(
            cells[2].pairs[0].verdict,
            Verdict::NoDifferenceAboveMdd { .. }
        ));
        assert!(
            cell_words(&cells[2]).starts_with("no difference larger than the MDD ("),
            "{}",
            cell_words(&cells[2])
        );
        let md = markdown(&r, &cells);
        assert!(
            md.contains("| ε | seeds | headroom | resolved | MDD | verdict |"),
            "{md}"
        );
        assert!(
            md.contains("| 0.1 | 8 | 0 (not resolved) | 0 of 1 |"),
            "{md}"
        );
        assert!(!md.contains("no clean-label reference"), "{md}");
        assert!(
            md.contains("the clean-label reference `clean` minus the baseline `BC`"),
            "{md}"
        );
    }

    /// Only the seeds both methods finished are paired; too few of them is said in words;
    /// the CSV fields are empty, never NaN, where a value is undefined.
    #[test]
    fn pairs_by_seed_and_says_when_it_cannot_test() {
        let mut r = results(vec![vec![vec![1.0, 2.0, 3.0], vec![5.0]]]);
        r.noise[0].seeds = vec![vec![vec![0, 1, 2], vec![2]]];
        let cells = tests(&r, None);
        let p = &cells[0].pairs[0];
        assert_eq!(p.cmp.t.diff.n, 1);
        assert_eq!(p.cmp.t.diff.mean, Some(-2.0));
        assert_eq!(p.verdict, Verdict::TooFewPairs { n: 1 });
        assert!(cell_words(&cells[0]).contains("fewer than 2 seeds both finished"));
        let f = csv_fields(&cells, 0, 0, 0, 1);
        assert_eq!(f.split(',').count(), CSV_COLUMNS.split(',').count(), "{f}");
        assert!(f.starts_with("1,-2,-2,-2,,,,"), "{f}");
        assert!(!f.contains("NaN"));
        assert_eq!(
            csv_fields(&cells, 0, 0, 0, 2),
            ",".repeat(CSV_COLUMNS.matches(',').count())
        );
    }

    /// The same records give the same bits; another master seed another interval.
    #[test]
    fn bootstrap_is_seeded_by_the_recipe_and_the_cell() {
        let r = two_methods();
        let a = tests(&r, None);
        assert_eq!(a, tests(&r, None));
        let mut other = r.clone();
        other.master_seed = Some(8);
        let b = tests(&other, None);
        assert_ne!(a[1].pairs[0].cmp.interval, b[1].pairs[0].cmp.interval);
        assert_eq!(a[1].pairs[0].cmp.t, b[1].pairs[0].cmp.t);
        assert_ne!(cell_seed(&r, 0, 0), cell_seed(&r, 0, 1));
    }
}
