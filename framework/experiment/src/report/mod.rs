//! Reports built from trial records alone (`trials.jsonl`), so `usn report <dir>` can rebuild
//! them without re-training: the mean ± std table (Markdown and CSV), the significance tests
//! of method §7, the paired statistics, power and verdicts of method §9 ("Can this table
//! tell?") and SVG figures (box plots and bar charts like the paper's).

pub mod curves;
pub mod figures;
pub mod html;
pub mod paired;
pub mod selection;
pub mod significance;
pub mod table;

use crate::files::write_atomic;
use crate::record::{Status, TrialRecord};
use anyhow::Context;
use std::collections::BTreeMap;
use std::path::Path;
use usn_core::eval::mean_std;
use usn_core::loss::LossKind;

/// A method as reports see it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MethodInfo {
    /// Its name.
    pub name: String,
    /// Its loss (`ce`, `gce`, `usn`).
    pub loss: String,
    /// The reference labels it trains on (`clean`, `oracle-drop`); `None` for the noisy
    /// labels.
    pub labels: Option<String>,
}

#[cfg(test)]
impl NoiseResults {
    /// Test support: noise entry `label` with `returns[r][m]` (one score per seed, the seeds
    /// numbered from 0), flip rate 0, no argmax-corrupted share, empty curves.
    pub(crate) fn for_test(label: &str, rates: Vec<f64>, returns: Vec<Vec<Vec<f64>>>) -> Self {
        let (n, m) = (returns.len(), returns.first().map_or(0, Vec::len));
        Self {
            label: label.into(),
            rates,
            flip_rates: vec![0.0; n],
            argmax_corrupted: vec![None; n],
            curves: vec![vec![Default::default(); m]; n],
            learner_curves: vec![vec![Default::default(); m]; n],
            last_epochs: vec![vec![Vec::new(); m]; n],
            seeds: returns
                .iter()
                .map(|per| per.iter().map(|v| (0..v.len() as u64).collect()).collect())
                .collect(),
            returns,
        }
    }
}

impl ResultSet {
    /// The method whose scores are each cell's clean-label reference (method §9): the first
    /// trained on the clean labels (`labels = "clean"`).
    pub fn clean_reference(&self) -> Option<usize> {
        self.methods
            .iter()
            .position(|m| m.labels.as_deref() == Some("clean"))
    }
}

impl MethodInfo {
    /// A method on the noisy labels.
    pub fn new(name: impl Into<String>, loss: impl Into<String>) -> Self {
        Self {
            name: name.into(),
            loss: loss.into(),
            labels: None,
        }
    }

    /// Whether this is a USN method (the others are its baselines).
    pub fn is_usn(&self) -> bool {
        LossKind::parse(&self.loss) == Some(LossKind::Usn)
    }

    /// Whether this is a reference that knows the clean labels (method §9): reported in its
    /// own row, never a contender in a ratio of significant improvements.
    pub fn is_reference(&self) -> bool {
        self.labels.is_some()
    }

    /// The row label of reports: the name, and for a reference what it trains on.
    pub fn row_label(&self) -> String {
        match &self.labels {
            None => self.name.clone(),
            Some(l) => format!("{} *(reference: {} labels)*", self.name, l),
        }
    }
}

/// The results of one noise entry: per noise rate and method, the trials' scores (the
/// recipe's metric: mean return by default).
#[derive(Debug, Clone, PartialEq)]
pub struct NoiseResults {
    /// The noise entry's label.
    pub label: String,
    /// Its noise rates, ascending.
    pub rates: Vec<f64>,
    /// `returns[r][m]`: the score of each finished trial (ordered by seed) at rate
    /// `rates[r]` for method `m` (its mean evaluation return unless the recipe names another
    /// metric).
    pub returns: Vec<Vec<Vec<f64>>>,
    /// `seeds[r][m][k]`: the seed of the trial whose score is `returns[r][m][k]` (the paired
    /// statistics of method §9 compare methods seed by seed).
    pub seeds: Vec<Vec<Vec<u64>>>,
    /// Mean realised flip rate per rate.
    pub flip_rates: Vec<f64>,
    /// Per rate, the mean argmax-corrupted share (method §9) over the records that carry it,
    /// with the mean standard error of the estimates (plugins; `None` when exact); `None`
    /// where no record carries it.
    pub argmax_corrupted: Vec<Option<(f64, Option<f64>)>>,
    /// The learning curves (`[rate][method][metric]`, see [`curves::METRICS`]): mean ± std
    /// over seeds of each epoch's training metrics.
    pub curves: curves::Curves,
    /// The learners' own per-iteration metrics as curves (`[rate][method][metric]`, see
    /// [`curves::LEARNER_METRICS`]).
    pub learner_curves: curves::Curves,
    /// `last_epochs[r][m]`: the last epoch's metrics of each finished trial (ordered by seed)
    /// that recorded epochs, at rate `rates[r]` for method `m` (USN's selection diagnostics).
    pub last_epochs: Vec<Vec<Vec<usn_core::learner::EpochMetrics>>>,
}

/// Everything a report shows.
#[derive(Debug, Clone, PartialEq)]
pub struct ResultSet {
    /// The recipe's name.
    pub title: String,
    /// The metric the values are (`return` unless the recipe names another).
    pub metric: String,
    /// The methods, in recipe order.
    pub methods: Vec<MethodInfo>,
    /// The noise entries, in recipe order.
    pub noise: Vec<NoiseResults>,
    /// Trials that failed (with coordinates but no result).
    pub failed: usize,
    /// The distinct errors of the failed trials, each with how many trials it ended, in the
    /// order first met.
    pub errors: Vec<(String, usize)>,
    /// The recipe's master seed (`experiment.seed`), which seeds the bootstrap intervals of
    /// method §9 with each cell's coordinates; `None` (the bootstrap then derives from 0)
    /// when the records are reported without their recipe.
    pub master_seed: Option<u64>,
}

/// The distinct errors of the failed records among `records`, each with its count, in the
/// order first met.
pub fn distinct_errors<'a>(
    records: impl IntoIterator<Item = &'a TrialRecord>,
) -> Vec<(String, usize)> {
    let mut out: Vec<(String, usize)> = Vec::new();
    for r in records.into_iter().filter(|r| r.status == Status::Failed) {
        let e = r.error.as_deref().unwrap_or("(no message)");
        match out.iter_mut().find(|(x, _)| x == e) {
            Some((_, n)) => *n += 1,
            None => out.push((e.to_string(), 1)),
        }
    }
    out
}

impl ResultSet {
    /// Group records by noise entry, rate and method. Later records with the same key replace
    /// earlier ones; failed trials give coordinates but no value.
    pub fn from_records(records: &[TrialRecord]) -> Self {
        let mut latest: BTreeMap<&str, &TrialRecord> = BTreeMap::new();
        let mut order: Vec<&str> = Vec::new();
        for r in records {
            if latest.insert(&r.key, r).is_none() {
                order.push(&r.key);
            }
            // A failure never hides a success recorded earlier for the same key.
            if r.status == Status::Failed {
                if let Some(ok) = records
                    .iter()
                    .find(|o| o.key == r.key && o.status == Status::Ok)
                {
                    latest.insert(&r.key, ok);
                }
            }
        }
        let recs: Vec<&TrialRecord> = order.iter().map(|k| latest[k]).collect();
        let title = recs
            .first()
            .map(|r| r.experiment.clone())
            .unwrap_or_default();
        let metric = recs
            .first()
            .map(|r| r.metric.clone())
            .unwrap_or_else(|| usn_core::learner::RETURN.to_string());
        // A method is its name and a noise entry its label (what the trial key holds); the
        // positions only order them (the smallest seen, should records of two orders of the
        // recipe meet; a run or report with the recipe re-stamps them first, see
        // `runner::trial::restamp`).
        let mut methods: Vec<(usize, MethodInfo)> = Vec::new();
        let mut noise: Vec<(usize, String, Vec<f64>)> = Vec::new();
        for r in &recs {
            match methods.iter_mut().find(|(_, m)| m.name == r.method) {
                Some((at, _)) => *at = (*at).min(r.method_index),
                None => methods.push((
                    r.method_index,
                    MethodInfo {
                        name: r.method.clone(),
                        loss: r.loss.clone(),
                        labels: r.labels.clone(),
                    },
                )),
            }
            let at = match noise.iter().position(|(_, label, _)| *label == r.noise) {
                Some(at) => at,
                None => {
                    noise.push((r.noise_index, r.noise.clone(), Vec::new()));
                    noise.len() - 1
                }
            };
            let entry = &mut noise[at];
            entry.0 = entry.0.min(r.noise_index);
            if !entry.2.contains(&r.epsilon) {
                entry.2.push(r.epsilon);
            }
        }
        methods.sort_by_key(|(at, _)| *at);
        noise.sort_by_key(|(at, _, _)| *at);
        let methods: Vec<MethodInfo> = methods.into_iter().map(|(_, m)| m).collect();
        let noise = noise
            .into_iter()
            .map(|(_, label, mut rates)| {
                rates.sort_by(f64::total_cmp);
                let mut returns = vec![vec![Vec::new(); methods.len()]; rates.len()];
                let mut seeds = vec![vec![Vec::new(); methods.len()]; rates.len()];
                let mut flips = vec![Vec::new(); rates.len()];
                let mut argmax: Vec<Vec<(f64, Option<f64>)>> = vec![Vec::new(); rates.len()];
                let mut trained: Vec<Vec<Vec<&TrialRecord>>> =
                    vec![vec![Vec::new(); methods.len()]; rates.len()];
                let mut last_epochs = vec![vec![Vec::new(); methods.len()]; rates.len()];
                let mut mine: Vec<&&TrialRecord> = recs
                    .iter()
                    .filter(|r| r.noise == label && r.status == Status::Ok)
                    .collect();
                mine.sort_by_key(|r| r.seed);
                for r in mine {
                    let ri = rates
                        .iter()
                        .position(|&e| e == r.epsilon)
                        .expect("rate collected above");
                    let mi = methods
                        .iter()
                        .position(|m| m.name == r.method)
                        .expect("method collected above");
                    returns[ri][mi].push(r.score.unwrap_or(f64::NAN));
                    seeds[ri][mi].push(r.seed);
                    if let Some(last) = r.epochs.last() {
                        last_epochs[ri][mi].push(last.clone());
                    }
                    flips[ri].push(r.flip_rate);
                    if let Some(a) = r.argmax_corrupted {
                        argmax[ri].push((a, r.argmax_corrupted_se));
                    }
                    trained[ri][mi].push(r);
                }
                let curves_of = |set: curves::CurveSet| -> curves::Curves {
                    trained
                        .iter()
                        .map(|per| {
                            per.iter()
                                .map(|rs| {
                                    set.metrics()
                                        .iter()
                                        .map(|(name, _)| {
                                            curves::Curve::of(rs.iter().copied(), name)
                                        })
                                        .collect()
                                })
                                .collect()
                        })
                        .collect()
                };
                let curves = curves_of(curves::CurveSet::Usn);
                let learner_curves = curves_of(curves::CurveSet::Learner);
                let flip_rates = flips
                    .iter()
                    .map(|f| {
                        if f.is_empty() {
                            f64::NAN
                        } else {
                            mean_std(f).0
                        }
                    })
                    .collect();
                let argmax_corrupted = argmax
                    .iter()
                    .map(|a| {
                        (!a.is_empty()).then(|| {
                            let share = a.iter().map(|x| x.0).sum::<f64>() / a.len() as f64;
                            let ses: Vec<f64> = a.iter().filter_map(|x| x.1).collect();
                            let se = (!ses.is_empty())
                                .then(|| ses.iter().sum::<f64>() / ses.len() as f64);
                            (share, se)
                        })
                    })
                    .collect();
                NoiseResults {
                    label,
                    rates,
                    returns,
                    seeds,
                    flip_rates,
                    argmax_corrupted,
                    curves,
                    learner_curves,
                    last_epochs,
                }
            })
            .collect();
        let failed = recs.iter().filter(|r| r.status == Status::Failed).count();
        ResultSet {
            title,
            metric,
            methods,
            noise,
            failed,
            errors: distinct_errors(recs.iter().copied()),
            master_seed: None,
        }
    }
}

impl ResultSet {
    /// The metric as text names it (`return`, `accuracy`, …).
    pub fn metric_name(&self) -> &str {
        &self.metric
    }

    /// The metric as a figure's value axis names it.
    pub fn metric_axis(&self) -> String {
        if self.metric == usn_core::learner::RETURN {
            "mean evaluation return".to_string()
        } else {
            self.metric.clone()
        }
    }
}

/// Write `summary.md`, `summary.html` (the same report as one self-contained page, figures
/// inline), `summary.csv`, `significance.csv` (method §7's tests and §9's paired statistics)
/// and `figures/*.svg` into `dir`; returns the Markdown.
pub fn write(dir: &Path, results: &ResultSet, header: &str) -> anyhow::Result<String> {
    let figures_dir = dir.join("figures");
    std::fs::create_dir_all(&figures_dir)
        .with_context(|| format!("creating {}", figures_dir.display()))?;
    let figures = figures::write_all(&figures_dir, results)?;
    let tests = significance::tests(results);
    // The clean-label reference of each cell (method §9's headroom): the first method trained
    // on the clean labels, if any.
    let paired = paired::tests(results, results.clean_reference());
    let mut md = table::markdown(results, header);
    md.push_str(&significance::markdown_improvements(results, &tests));
    md.push_str(&paired::markdown_improvements(results, &paired));
    md.push_str(&paired::markdown(results, &paired));
    md.push_str(&selection::markdown(results));
    if results.methods.len() > 1 {
        md.push_str("## Significance per setting (method §7)\n\n");
        for ni in 0..results.noise.len() {
            md.push_str(&significance::markdown_for_noise(results, &tests, ni));
        }
    }
    if !figures.is_empty() {
        md.push_str("## Figures\n\n");
        for f in &figures {
            let rel = f.strip_prefix(dir).unwrap_or(f);
            md.push_str(&format!("![{}]({})\n\n", rel.display(), rel.display()));
        }
    }
    write_atomic(&dir.join("summary.md"), &md)?;
    write_atomic(
        &dir.join("summary.html"),
        html::page(dir, &results.title, &md),
    )?;
    write_atomic(&dir.join("summary.csv"), table::csv(results))?;
    write_atomic(
        &dir.join("significance.csv"),
        significance::csv(results, &tests, &paired),
    )?;
    Ok(md)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(
        key: &str,
        noise: (usize, &str),
        eps: f64,
        method: (usize, &str, &str),
        seed: u64,
        ret: f64,
        status: Status,
    ) -> TrialRecord {
        TrialRecord {
            key: key.into(),
            experiment: "t".into(),
            noise: noise.1.into(),
            noise_index: noise.0,
            epsilon: eps,
            method: method.1.into(),
            method_index: method.0,
            loss: method.2.into(),
            labels: None,
            seed,
            status,
            error: None,
            flip_rate: eps,
            noise_counts: Vec::new(),
            argmax_corrupted: None,
            argmax_corrupted_se: None,
            return_mean: ret,
            return_std: 0.0,
            returns: vec![ret],
            metric: "return".into(),
            score: (status == Status::Ok).then_some(ret),
            scores: Default::default(),
            epochs: vec![],
            seconds: 0.0,
        }
    }

    #[test]
    fn groups_in_recipe_order_and_ignores_failures_and_duplicates() {
        let usn = (1, "BC-USN", "usn");
        let bc = (0, "BC", "ce");
        let sym = (1, "symmetric");
        let pf = (0, "pair-flip");
        let records = vec![
            rec("a", sym, 0.4, usn, 1, 10.0, Status::Ok),
            rec("b", sym, 0.2, bc, 0, 20.0, Status::Ok),
            rec("c", pf, 0.2, bc, 0, 30.0, Status::Failed),
            rec("d", sym, 0.4, usn, 0, 40.0, Status::Ok),
            rec("a", sym, 0.4, usn, 1, 10.0, Status::Failed), // a retry that failed
        ];
        let r = ResultSet::from_records(&records);
        assert_eq!(
            r.methods
                .iter()
                .map(|m| m.name.as_str())
                .collect::<Vec<_>>(),
            ["BC", "BC-USN"]
        );
        assert!(r.methods[1].is_usn() && !r.methods[0].is_usn());
        assert_eq!(
            r.noise.iter().map(|n| n.label.as_str()).collect::<Vec<_>>(),
            ["pair-flip", "symmetric"]
        );
        let sym = &r.noise[1];
        assert_eq!(sym.rates, vec![0.2, 0.4]);
        assert_eq!(sym.returns[1][1], vec![40.0, 10.0]); // by seed
        assert_eq!(sym.returns[0][0], vec![20.0]);
        assert!(r.noise[0].returns[0][0].is_empty());
        assert_eq!(r.failed, 1);
        let md = table::markdown(&r, "# t\n\n");
        assert!(md.contains("| BC | — |"), "{md}");
        assert!(md.contains("| BC-USN | — | 25.0 ± 21.2 (n=2) |"), "{md}");
    }
}
