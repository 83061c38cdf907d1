//! The results table: one table per noise model, one row per method, one column per noise
//! rate, each cell `mean ± std (n=k)` of the trials' mean evaluation returns (std with
//! n − 1). Written as Markdown (`summary.md`) and CSV (`summary.csv`).

use super::record::{Status, TrialRecord};
use crate::eval::mean_std;
use crate::recipe::Recipe;
use std::collections::BTreeMap;
use std::fmt::Write;

/// One cell of the table.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    /// Noise label.
    pub noise: String,
    /// Noise rate.
    pub epsilon: f64,
    /// Method name.
    pub method: String,
    /// Mean over seeds of the trials' mean return.
    pub mean: f64,
    /// Standard deviation over seeds (n − 1).
    pub std: f64,
    /// Number of seeds with a finished trial.
    pub n: usize,
    /// Mean realised flip rate.
    pub flip_rate: f64,
}

/// The cells of the recipe, in recipe order, from the finished records (matched by key).
pub fn cells(recipe: &Recipe, records: &[TrialRecord]) -> Vec<Cell> {
    let by_key: BTreeMap<&str, &TrialRecord> = records
        .iter()
        .filter(|r| r.status == Status::Ok)
        .map(|r| (r.key.as_str(), r))
        .collect();
    let trials = super::trial::expand(recipe);
    let mut out = Vec::new();
    for (ni, noise) in recipe.noise.iter().enumerate() {
        for &eps in &noise.rates {
            for (mi, method) in recipe.methods.iter().enumerate() {
                let found: Vec<&TrialRecord> = trials
                    .iter()
                    .filter(|t| t.noise == ni && t.epsilon == eps && t.method == mi)
                    .filter_map(|t| by_key.get(t.key.as_str()).copied())
                    .collect();
                let returns: Vec<f64> = found.iter().map(|r| r.return_mean).collect();
                let (mean, std) = mean_std(&returns);
                let flip =
                    found.iter().map(|r| r.flip_rate).sum::<f64>() / found.len().max(1) as f64;
                out.push(Cell {
                    noise: noise.label.clone(),
                    epsilon: eps,
                    method: method.name.clone(),
                    mean,
                    std,
                    n: found.len(),
                    flip_rate: flip,
                });
            }
        }
    }
    out
}

fn cell_text(c: &Cell) -> String {
    if c.n == 0 {
        "—".to_string()
    } else {
        format!("{:.1} ± {:.1} (n={})", c.mean, c.std, c.n)
    }
}

/// The Markdown report.
pub fn markdown(recipe: &Recipe, cells: &[Cell], expert_return: Option<f64>) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# {}\n", recipe.name);
    let _ = writeln!(
        s,
        "Mean evaluation return over {} episodes per policy; mean ± std over seeds (n = seeds finished). Environment `{}`, expert `{}`{}.\n",
        recipe.eval_seeds.len(),
        recipe.env.id,
        recipe.expert.kind,
        expert_return.map(|r| format!(" (demonstration return {r:.1})")).unwrap_or_default()
    );
    for noise in &recipe.noise {
        let _ = writeln!(s, "## Noise: {}\n", noise.label);
        let _ = write!(s, "| method |");
        for eps in &noise.rates {
            let _ = write!(s, " ε = {eps} |");
        }
        let _ = write!(s, "\n|---|");
        for _ in &noise.rates {
            let _ = write!(s, "---|");
        }
        s.push('\n');
        for method in &recipe.methods {
            let _ = write!(s, "| {} |", method.name);
            for &eps in &noise.rates {
                let c = cells
                    .iter()
                    .find(|c| c.noise == noise.label && c.epsilon == eps && c.method == method.name)
                    .expect("every cell exists");
                let _ = write!(s, " {} |", cell_text(c));
            }
            s.push('\n');
        }
        let _ = write!(s, "| *realised flip rate* |");
        for &eps in &noise.rates {
            let c = cells
                .iter()
                .find(|c| c.noise == noise.label && c.epsilon == eps)
                .expect("every cell exists");
            let _ = write!(s, " {:.3} |", c.flip_rate);
        }
        s.push_str("\n\n");
    }
    s
}

/// The CSV report: one row per cell.
pub fn csv(cells: &[Cell]) -> String {
    let mut s = String::from("noise,epsilon,method,mean,std,n,flip_rate\n");
    for c in cells {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{}",
            quote(&c.noise),
            c.epsilon,
            quote(&c.method),
            c.mean,
            c.std,
            c.n,
            c.flip_rate
        );
    }
    s
}

fn quote(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}
