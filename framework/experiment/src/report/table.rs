//! The results table: one table per noise entry, one row per method, one column per noise
//! rate, each cell `mean ± std (n=k)` over seeds of the trials' mean returns (std with
//! n − 1; `mean (n=1, no std)` for one seed); a dash where no trial finished.

use super::ResultSet;
use std::fmt::Write;
use usn_core::eval::mean_std;

fn cell(values: &[f64]) -> String {
    if values.is_empty() {
        return "—".to_string();
    }
    let (m, s) = mean_std(values);
    match values.len() {
        // One seed has no standard deviation: none is shown.
        1 => format!("{m:.1} (n=1, no std)"),
        n => format!("{m:.1} ± {s:.1} (n={n})"),
    }
}

/// `n thing` / `n things`.
pub fn count(n: usize, thing: &str) -> String {
    if n == 1 {
        format!("1 {thing}")
    } else {
        format!("{n} {thing}s")
    }
}

/// The Markdown tables, after `header` (a title and a line of context).
pub fn markdown(r: &ResultSet, header: &str) -> String {
    let mut s = String::from(header);
    if r.failed > 0 {
        let _ = writeln!(
            s,
            "**{} failed**, with {}:\n",
            count(r.failed, "trial"),
            count(r.errors.len(), "distinct error")
        );
        for (e, n) in &r.errors {
            let _ = writeln!(
                s,
                "- {}: `{}`",
                count(*n, "trial"),
                usn_core::text::markdown_inline(e)
            );
        }
        let _ = writeln!(
            s,
            "\nA trial's result is deterministic: re-running the recipe retries these trials, and \
             repeats these errors unless what caused them (a plugin, its params, the recipe, a full \
             disk) has changed. Every record is in `trials.jsonl`.\n"
        );
    }
    for n in &r.noise {
        let _ = writeln!(s, "## Noise: {}\n", n.label);
        rate_header(&mut s, &n.rates);
        for (mi, m) in r.methods.iter().enumerate() {
            let _ = write!(s, "| {} |", m.row_label());
            for per_rate in &n.returns {
                let _ = write!(s, " {} |", cell(&per_rate[mi]));
            }
            s.push('\n');
        }
        let _ = write!(s, "| *realised flip rate* |");
        for f in &n.flip_rates {
            if f.is_nan() {
                s.push_str(" — |");
            } else {
                let _ = write!(s, " {f:.3} |");
            }
        }
        s.push('\n');
        // Method §9: the share of samples whose most likely noisy label is wrong — what a
        // learner converging to each state's most frequent label cannot undo.
        if n.argmax_corrupted.iter().any(Option::is_some) {
            let _ = write!(s, "| *argmax-corrupted share* |");
            for a in &n.argmax_corrupted {
                match a {
                    None => s.push_str(" — |"),
                    Some((share, None)) => {
                        let _ = write!(s, " {share:.3} |");
                    }
                    Some((share, Some(se))) => {
                        let _ = write!(s, " {share:.3} ± {se:.3} |");
                    }
                }
            }
            s.push('\n');
        }
        s.push('\n');
    }
    s
}

/// One CSV row per (noise, rate, method): mean, std, n, mean flip rate.
pub fn csv(r: &ResultSet) -> String {
    let mut s = String::from("noise,epsilon,method,loss,mean,std,n,flip_rate\n");
    for n in &r.noise {
        for (ri, eps) in n.rates.iter().enumerate() {
            for (mi, m) in r.methods.iter().enumerate() {
                let v = &n.returns[ri][mi];
                let (mean, std) = if v.is_empty() {
                    (f64::NAN, f64::NAN)
                } else {
                    mean_std(v)
                };
                let _ = writeln!(
                    s,
                    "{},{eps},{},{},{mean},{std},{},{}",
                    quote(&n.label),
                    quote(&m.name),
                    m.loss,
                    v.len(),
                    n.flip_rates[ri]
                );
            }
        }
    }
    s
}

/// A CSV field: quoted (with `"` doubled) when it holds a comma, a quote or a line break.
pub(crate) fn quote(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// A per-rate table's header: `| method | ε = … |` and its separator row.
pub(super) fn rate_header(s: &mut String, rates: &[f64]) {
    let _ = write!(s, "| method |");
    for eps in rates {
        let _ = write!(s, " ε = {eps} |");
    }
    let _ = write!(s, "\n|---|");
    rates.iter().for_each(|_| s.push_str("---|"));
    s.push('\n');
}
