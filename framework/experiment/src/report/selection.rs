//! USN's selection diagnostics in the report: per noise entry, rate and USN method, the mean
//! over seeds of the **last epoch's** selection precision (share of the selected samples whose
//! label is flipped), recall (share of the flipped labels selected) and `B_N/B`, from the
//! per-epoch metrics of `trials.jsonl` (records from before recall was recorded show `—`).
//! A rule finds the noisy labels when its precision is well above the flip rate (the
//! precision of a random selection).

use super::table::rate_header;
use super::ResultSet;
use std::fmt::Write;
use usn_core::learner::EpochMetrics;

fn mean_of(epochs: &[EpochMetrics], f: impl Fn(&EpochMetrics) -> Option<f64>) -> Option<f64> {
    let v: Vec<f64> = epochs.iter().filter_map(f).collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

fn fmt(v: Option<f64>) -> String {
    v.map_or("—".to_string(), |x| format!("{x:.2}"))
}

/// The Markdown section (empty when no method recorded a selection precision).
pub fn markdown(r: &ResultSet) -> String {
    let mut s = String::new();
    let shows = |mi: usize| {
        r.noise.iter().any(|n| {
            n.last_epochs
                .iter()
                .any(|per| per[mi].iter().any(|e| e.precision.is_some()))
        })
    };
    let methods: Vec<usize> = (0..r.methods.len()).filter(|&mi| shows(mi)).collect();
    if methods.is_empty() {
        return s;
    }
    s.push_str(
        "## Selection diagnostics (last epoch, mean over seeds)\n\n\
         Each cell: precision / recall of USN's selected set against the flipped labels, and \
         `B_N/B`. A random selection's precision is the flip rate.\n\n",
    );
    for n in &r.noise {
        let _ = writeln!(s, "### Noise: {}\n", n.label);
        rate_header(&mut s, &n.rates);
        for &mi in &methods {
            let _ = write!(s, "| {} |", r.methods[mi].name);
            for per in &n.last_epochs {
                let e = &per[mi];
                let _ = write!(
                    s,
                    " {} / {} ({}) |",
                    fmt(mean_of(e, |m| m.precision)),
                    fmt(mean_of(e, |m| m.recall)),
                    fmt(mean_of(e, |m| m.selected_frac)),
                );
            }
            s.push('\n');
        }
        let _ = write!(s, "| *realised flip rate* |");
        for f in &n.flip_rates {
            let _ = write!(s, " {} |", fmt((!f.is_nan()).then_some(*f)));
        }
        s.push_str("\n\n");
    }
    s
}

#[cfg(test)]
mod tests {
    use super::super::{MethodInfo, NoiseResults, ResultSet};
    use usn_core::learner::EpochMetrics;

    fn epoch(precision: Option<f64>, recall: Option<f64>) -> EpochMetrics {
        EpochMetrics {
            epoch: 20,
            loss: 1.0,
            l_pos: 1.0,
            u: Some(0.1),
            selected_frac: Some(0.5),
            l_neg: Some(0.2),
            precision,
            recall,
            extra: Default::default(),
        }
    }

    #[test]
    fn cells_average_the_last_epochs_and_old_records_show_a_dash() {
        let r = ResultSet {
            title: "t".into(),
            metric: "return".into(),
            methods: vec![MethodInfo::new("BC", "ce"), MethodInfo::new("USN", "usn")],
            noise: vec![NoiseResults {
                label: "symmetric".into(),
                rates: vec![0.2],
                returns: vec![vec![vec![1.0], vec![1.0, 2.0]]],
                seeds: vec![vec![vec![0], vec![0, 1]]],
                flip_rates: vec![0.2],
                argmax_corrupted: vec![None; 1],
                curves: vec![vec![Default::default(); 2]],
                learner_curves: vec![vec![Default::default(); 2]],
                last_epochs: vec![vec![
                    vec![],
                    vec![epoch(Some(0.4), Some(0.9)), epoch(Some(0.6), None)],
                ]],
            }],
            failed: 0,
            errors: Vec::new(),
            master_seed: None,
        };
        let md = super::markdown(&r);
        assert!(md.contains("| USN | 0.50 / 0.90 (0.50) |"), "{md}");
        assert!(!md.contains("| BC |"), "{md}");
        assert!(md.contains("| *realised flip rate* | 0.20 |"), "{md}");
    }
}
