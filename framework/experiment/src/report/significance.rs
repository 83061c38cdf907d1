//! Significance of the differences between methods (method §7; the paper's Tables 7, 8 and
//! 14–16): at each (noise entry, rate), a one-way ANOVA across methods and Tukey's HSD for every
//! pair of methods over the per-seed returns; and the "ratio of significant improvements" of
//! each USN method over each baseline — the share of settings where the USN method's mean is
//! higher and Tukey's HSD rejects equality at α = 0.05.

use super::ResultSet;
use crate::stats::anova::{one_way, Anova};
use crate::stats::tukey::{hsd, TukeyPair};
use std::fmt::Write;
use usn_core::eval::mean_std;

/// The significance level of Tukey's HSD.
pub const ALPHA: f64 = 0.05;

/// The tests at one (noise entry, rate).
#[derive(Debug, Clone, PartialEq)]
pub struct SettingTests {
    /// Index of the noise entry.
    pub noise: usize,
    /// Index of the rate.
    pub rate: usize,
    /// ANOVA across methods.
    pub anova: Anova,
    /// Tukey's HSD for every pair of methods (indices into `ResultSet::methods`).
    pub pairs: Vec<TukeyPair>,
}

/// Run the tests at every setting.
pub fn tests(r: &ResultSet) -> Vec<SettingTests> {
    let mut out = Vec::new();
    for (ni, n) in r.noise.iter().enumerate() {
        for (ri, per_method) in n.returns.iter().enumerate() {
            let groups: Vec<&[f64]> = per_method.iter().map(|v| v.as_slice()).collect();
            out.push(SettingTests {
                noise: ni,
                rate: ri,
                anova: one_way(&groups),
                pairs: hsd(&groups, ALPHA),
            });
        }
    }
    out
}

/// A USN method against one baseline: settings where it is significantly better, of all
/// settings where the test was defined.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Improvement {
    /// Index of the USN method.
    pub usn: usize,
    /// Index of the baseline.
    pub baseline: usize,
    /// Settings with a higher USN mean and `reject`.
    pub significant: usize,
    /// Settings compared: those where Tukey's p-value was defined, and those where both
    /// methods scored the same in every seed (`ties`) or each method scored one value in every
    /// seed (no spread: a difference of means is then certain, and counts as significant).
    pub settings: usize,
    /// Settings where both methods scored exactly the same in every seed.
    pub ties: usize,
}

/// The ratio of significant improvements of every USN method over every other method, over
/// the settings of noise entry `noise` (all entries when `None`).
pub fn improvements(
    r: &ResultSet,
    tests: &[SettingTests],
    noise: Option<usize>,
) -> Vec<Improvement> {
    let mut out = Vec::new();
    // References (clean labels, the exact oracle) are never contenders.
    let contenders = || {
        r.methods
            .iter()
            .enumerate()
            .filter(|(_, m)| !m.is_reference())
    };
    for (u, um) in contenders().filter(|(_, m)| m.is_usn()) {
        for (b, _) in contenders().filter(|(_, m)| !m.is_usn()) {
            let mut imp = Improvement {
                usn: u,
                baseline: b,
                significant: 0,
                settings: 0,
                ties: 0,
            };
            for t in tests.iter().filter(|t| noise.is_none_or(|n| n == t.noise)) {
                let Some(pair) = t.pairs.iter().find(|p| (p.i, p.j) == (u.min(b), u.max(b))) else {
                    continue;
                };
                let Some(diff) = pair.mean_diff else {
                    continue;
                };
                // mean_diff = mean_i − mean_j: USN is better when its side is larger.
                let usn_better = if u == pair.i { diff > 0.0 } else { diff < 0.0 };
                match pair.p {
                    Some(_) => imp.significant += usize::from(usn_better && pair.reject),
                    // No spread within either method (every seed the same value).
                    None if diff == 0.0 => imp.ties += 1,
                    None => imp.significant += usize::from(usn_better),
                }
                imp.settings += 1;
            }
            let _ = um;
            out.push(imp);
        }
    }
    out
}

/// A p-value for a table: 4 decimals, or scientific below 10⁻³.
pub fn format_p(p: f64) -> String {
    if p == 0.0 {
        "0".into()
    } else if p < 1e-3 {
        format!("{p:.2e}")
    } else {
        format!("{p:.4}")
    }
}

fn opt(v: Option<f64>, f: impl Fn(f64) -> String) -> String {
    v.map_or_else(|| "—".to_string(), f)
}

/// The Markdown sections of one noise entry: ANOVA per rate, Tukey's HSD per rate and pair.
pub fn markdown_for_noise(r: &ResultSet, tests: &[SettingTests], ni: usize) -> String {
    let n = &r.noise[ni];
    let mut s = String::new();
    let _ = writeln!(
        s,
        "### {}: one-way ANOVA across methods\n\n| ε | F | df | p | note |\n|---|---|---|---|---|",
        n.label
    );
    for t in tests.iter().filter(|t| t.noise == ni) {
        let a = &t.anova;
        let _ = writeln!(
            s,
            "| {} | {} | ({}, {}) | {} | {} |",
            n.rates[t.rate],
            opt(a.f, |f| format!("{f:.3}")),
            a.df_between,
            a.df_within,
            opt(a.p, format_p),
            a.note.as_deref().unwrap_or("")
        );
    }
    let _ = writeln!(s, "\n### {}: Tukey HSD (α = {ALPHA})\n\n| ε | pair | mean diff | q | p | reject |\n|---|---|---|---|---|---|", n.label);
    for t in tests.iter().filter(|t| t.noise == ni) {
        for p in &t.pairs {
            let _ = writeln!(
                s,
                "| {} | {} − {} | {} | {} | {} | {} |",
                n.rates[t.rate],
                r.methods[p.i].name,
                r.methods[p.j].name,
                opt(p.mean_diff, |d| format!("{d:.1}")),
                opt(p.q, |q| format!("{q:.3}")),
                opt(p.p, format_p),
                if p.p.is_none() {
                    "—".to_string()
                } else if p.reject {
                    "**yes**".to_string()
                } else {
                    "no".to_string()
                }
            );
        }
    }
    s.push('\n');
    s
}

/// One cell of a ratio table: `significant/settings (ratio; k ties)`, a dash when nothing was
/// compared.
pub fn ratio_cell(i: &Improvement) -> String {
    if i.settings == 0 {
        "—".to_string()
    } else {
        format!(
            "{}/{} ({:.2}{})",
            i.significant,
            i.settings,
            i.significant as f64 / i.settings as f64,
            match i.ties {
                0 => String::new(),
                1 => "; 1 tie".to_string(),
                t => format!("; {t} ties"),
            }
        )
    }
}

/// The Markdown table of the ratios of significant improvements (one column per noise entry
/// and one over all).
pub fn markdown_improvements(r: &ResultSet, tests: &[SettingTests]) -> String {
    let all = improvements(r, tests, None);
    if all.is_empty() {
        return String::new();
    }
    let mut s = format!("## Ratio of significant improvements\n\nShare of settings (noise rate × noise entry) where the USN method's mean {} is higher than the baseline's and Tukey's HSD rejects equality at α = 0.05. A setting where both methods score the same in every seed is a *tie* (counted, never an improvement); one where each method scores a single value in every seed has no spread to test, and counts as an improvement when the USN method's value is higher.\n\n| USN method | baseline |", r.metric_name());
    for n in &r.noise {
        let _ = write!(s, " {} |", n.label);
    }
    s.push_str(" all |\n|---|---|");
    for _ in 0..=r.noise.len() {
        s.push_str("---|");
    }
    s.push('\n');
    for imp in &all {
        let _ = write!(
            s,
            "| {} | {} |",
            r.methods[imp.usn].name, r.methods[imp.baseline].name
        );
        for ni in 0..r.noise.len() {
            let per = improvements(r, tests, Some(ni));
            let mine = per
                .iter()
                .find(|x| x.usn == imp.usn && x.baseline == imp.baseline)
                .expect("same pairs");
            let _ = write!(s, " {} |", ratio_cell(mine));
        }
        let _ = writeln!(s, " {} |", ratio_cell(imp));
    }
    s.push('\n');
    s
}

/// The CSV of every test: one row per (noise, ε, pair), with the ANOVA of the setting, Tukey's
/// HSD (method §7) and the paired statistics of method §9 (`paired`, see
/// [`super::paired::CSV_COLUMNS`]).
pub fn csv(r: &ResultSet, tests: &[SettingTests], paired: &[super::paired::CellTests]) -> String {
    let mut s = format!(
        "noise,epsilon,anova_f,anova_p,method_i,method_j,mean_i,mean_j,mean_diff,q,p,reject,{}\n",
        super::paired::CSV_COLUMNS
    );
    let num = |v: Option<f64>| v.map_or(String::new(), |x| x.to_string());
    for t in tests {
        let n = &r.noise[t.noise];
        for p in &t.pairs {
            let mean = |m: usize| {
                let v = &n.returns[t.rate][m];
                if v.is_empty() {
                    String::new()
                } else {
                    mean_std(v).0.to_string()
                }
            };
            let _ = writeln!(
                s,
                "{},{},{},{},{},{},{},{},{},{},{},{},{}",
                super::table::quote(&n.label),
                n.rates[t.rate],
                num(t.anova.f),
                num(t.anova.p),
                super::table::quote(&r.methods[p.i].name),
                super::table::quote(&r.methods[p.j].name),
                mean(p.i),
                mean(p.j),
                num(p.mean_diff),
                num(p.q),
                num(p.p),
                p.reject,
                super::paired::csv_fields(paired, t.noise, t.rate, p.i, p.j)
            );
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::{MethodInfo, NoiseResults};

    fn results(returns: Vec<Vec<Vec<f64>>>) -> ResultSet {
        let rates = (0..returns.len()).map(|i| i as f64 / 10.0).collect();
        ResultSet {
            title: "t".into(),
            metric: "return".into(),
            methods: vec![
                MethodInfo::new("BC", "ce"),
                MethodInfo::new("BC-USN", "usn"),
                MethodInfo::new("BC-GCE", "gce"),
            ],
            noise: vec![NoiseResults::for_test("symmetric", rates, returns)],
            failed: 0,
            errors: Vec::new(),
            master_seed: None,
        }
    }

    #[test]
    fn counts_only_significant_improvements_of_usn() {
        let r = results(vec![
            // USN far above BC, level with GCE: one significant improvement (over BC).
            vec![
                vec![0.0, 1.0, 2.0],
                vec![100.0, 101.0, 102.0],
                vec![100.5, 101.5, 99.0],
            ],
            // USN far *below* BC: significant, but not an improvement.
            vec![
                vec![100.0, 101.0, 102.0],
                vec![0.0, 1.0, 2.0],
                vec![50.0, 51.0, 52.0],
            ],
        ]);
        let t = tests(&r);
        assert_eq!(t.len(), 2);
        assert!(t[0].anova.p.unwrap() < 1e-6);
        let imp = improvements(&r, &t, None);
        assert_eq!(
            imp,
            vec![
                Improvement {
                    usn: 1,
                    baseline: 0,
                    significant: 1,
                    settings: 2,
                    ties: 0
                },
                Improvement {
                    usn: 1,
                    baseline: 2,
                    significant: 0,
                    settings: 2,
                    ties: 0
                },
            ]
        );
        let md = markdown_improvements(&r, &t);
        assert!(
            md.contains("| BC-USN | BC | 1/2 (0.50) | 1/2 (0.50) |"),
            "{md}"
        );
        let per = markdown_for_noise(&r, &t, 0);
        assert!(per.contains("| 0 | BC − BC-USN | -100.0 |"), "{per}");
    }

    /// A reference (clean labels, the exact oracle) is never a contender: marking BC as one
    /// leaves USN only GCE to be compared with, and marking the USN method leaves no ratio.
    #[test]
    fn references_are_not_contenders() {
        let mut r = results(vec![vec![
            vec![0.0, 1.0, 2.0],
            vec![100.0, 101.0, 102.0],
            vec![100.5, 101.5, 99.0],
        ]]);
        r.methods[0].labels = Some("clean".into());
        let t = tests(&r);
        let pairs: Vec<_> = improvements(&r, &t, None)
            .iter()
            .map(|i| (i.usn, i.baseline))
            .collect();
        assert_eq!(pairs, [(1, 2)]);
        r.methods[1].labels = Some("oracle-drop".into());
        assert!(improvements(&r, &t, None).is_empty());
        assert_eq!(
            r.methods[1].row_label(),
            "BC-USN *(reference: oracle-drop labels)*"
        );
    }

    /// Settings whose scores have no spread are counted, not dropped: identical scores are a
    /// tie, a difference between single values is certain.
    #[test]
    fn settings_without_spread_count_as_ties_or_certain_differences() {
        let r = results(vec![
            vec![vec![5.0; 3], vec![5.0; 3], vec![7.0; 3]],
            vec![vec![5.0; 3], vec![9.0; 3], vec![7.0; 3]],
        ]);
        let t = tests(&r);
        let imp = improvements(&r, &t, None);
        assert_eq!(
            (imp[0].significant, imp[0].settings, imp[0].ties),
            (1, 2, 1)
        );
        assert_eq!(
            (imp[1].significant, imp[1].settings, imp[1].ties),
            (1, 2, 0)
        );
        let md = markdown_improvements(&r, &t);
        assert!(md.contains("| BC-USN | BC | 1/2 (0.50; 1 tie) |"), "{md}");
    }

    #[test]
    fn method_names_with_commas_are_quoted_in_the_csv() {
        let mut r = results(vec![vec![
            vec![0.0, 1.0, 2.0],
            vec![1.0, 2.0, 3.0],
            vec![2.0, 3.0, 4.0],
        ]]);
        r.methods[1].name = "suspected ECE, observed".into();
        let csv = csv(&r, &tests(&r), &crate::report::paired::tests(&r, None));
        let row = csv.lines().nth(1).unwrap();
        assert!(row.contains(",BC,\"suspected ECE, observed\","), "{row}");
        assert!(csv
            .lines()
            .skip(1)
            .all(|l| !l.contains(",suspected ECE, observed,")));
    }

    #[test]
    fn p_values_are_readable() {
        assert_eq!(format_p(0.5), "0.5000");
        assert_eq!(format_p(1.234e-7), "1.23e-7");
        assert_eq!(format_p(0.0), "0");
    }
}
