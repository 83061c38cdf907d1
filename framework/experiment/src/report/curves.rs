//! Learning curves: per noise entry, rate and method, the per-epoch training metrics of the
//! trial records (`epochs` in `trials.jsonl`) — L_pos, USN's U and B_N/B (method §5) and its
//! selection precision — as mean ± std (n − 1) over the seeds, and one SVG per noise entry
//! (rows: noise rates; columns: the four metrics; one line and ± std band per method). A
//! second figure per noise entry draws the learners' own per-iteration metrics where they
//! record them ([`LEARNER_METRICS`]: an online learner's return and its discriminator's
//! accuracy).

use super::ResultSet;
use crate::plot::{draw_err, legend_strip, method_colours, tick_label, LEGEND_WIDTH};
use crate::record::TrialRecord;
use plotters::prelude::*;
use std::collections::BTreeMap;
use std::path::Path;
use usn_core::eval::mean_std;
use usn_core::learner::EpochMetrics;

/// The metrics drawn, in column order: (field of [`EpochMetrics`], axis label).
pub const METRICS: [(&str, &str); 4] = [
    ("l_pos", "L_pos (mean positive loss)"),
    ("u", "U (uncertainty)"),
    ("selected_frac", "B_N / B (fraction selected)"),
    ("precision", "selection precision"),
];

/// The learners' own metrics drawn in the second figure, in column order: (key in
/// [`EpochMetrics::extra`], axis label).
pub const LEARNER_METRICS: [(&str, &str); 3] = [
    ("agent_return", "agent's return (environment's)"),
    ("disc_acc_expert", "discriminator: demonstrations right"),
    ("disc_acc_agent", "discriminator: agent right"),
];

/// Which figure: USN's diagnostics or the learners' own metrics.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CurveSet {
    /// [`METRICS`].
    Usn,
    /// [`LEARNER_METRICS`].
    Learner,
}

impl CurveSet {
    /// (name, axis label) of its metrics, in column order.
    pub fn metrics(self) -> &'static [(&'static str, &'static str)] {
        match self {
            Self::Usn => &METRICS,
            Self::Learner => &LEARNER_METRICS,
        }
    }

    /// The figure's file name stem and title.
    fn naming(self) -> (&'static str, &'static str) {
        match self {
            Self::Usn => ("curves", "training per epoch"),
            Self::Learner => ("learner_curves", "the learners' own metrics per iteration"),
        }
    }

    /// The figure's file name for noise entry `slug`.
    pub fn file_name(self, slug: &str) -> String {
        format!("{}_{slug}.svg", self.naming().0)
    }
}

/// The value of metric `name` (one of [`METRICS`], or a key of the learner's own metrics)
/// in an epoch's record, when it has one.
pub fn value(e: &EpochMetrics, name: &str) -> Option<f64> {
    match name {
        "l_pos" => Some(e.l_pos),
        "u" => e.u,
        "selected_frac" => e.selected_frac,
        "precision" => e.precision,
        other => e.extra.get(other).copied(),
    }
    .filter(|v| v.is_finite())
}

/// One metric's curve: per epoch (1-based), the mean and std over the seeds that recorded it,
/// and how many did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Curve {
    /// `(epoch, mean, std, n)`, by epoch.
    pub points: Vec<(usize, f64, f64, usize)>,
}

impl Curve {
    /// The curve of metric `name` over the epochs of `records` (one trial per seed).
    pub fn of<'a>(records: impl IntoIterator<Item = &'a TrialRecord>, name: &str) -> Self {
        let mut by_epoch: BTreeMap<usize, Vec<f64>> = BTreeMap::new();
        for r in records {
            for e in &r.epochs {
                if let Some(v) = value(e, name) {
                    by_epoch.entry(e.epoch).or_default().push(v);
                }
            }
        }
        Curve {
            points: by_epoch
                .into_iter()
                .map(|(epoch, v)| {
                    let (m, s) = mean_std(&v);
                    (epoch, m, s, v.len())
                })
                .collect(),
        }
    }
}

/// Per rate and method, the curve of each metric of a [`CurveSet`] (`[rate][method][metric]`).
pub type Curves = Vec<Vec<Vec<Curve>>>;

/// Whether any curve has a point.
pub fn any(curves: &Curves) -> bool {
    curves
        .iter()
        .flatten()
        .flatten()
        .any(|c| !c.points.is_empty())
}

const PANEL: (u32, u32) = (330, 240);

/// Draw the curves of `set` of noise entry `ni` to `path` (atomically).
pub fn figure(path: &Path, r: &ResultSet, ni: usize, set: CurveSet) -> anyhow::Result<()> {
    let mut svg = String::new();
    draw(&mut svg, r, ni, set)?;
    crate::files::write_atomic(path, svg)
}

fn draw(svg: &mut String, r: &ResultSet, ni: usize, set: CurveSet) -> anyhow::Result<()> {
    let n = &r.noise[ni];
    let (all, metrics) = match set {
        CurveSet::Usn => (&n.curves, set.metrics()),
        CurveSet::Learner => (&n.learner_curves, set.metrics()),
    };
    let rows = n.rates.len().max(1);
    let size = (
        PANEL.0 * metrics.len() as u32 + LEGEND_WIDTH,
        PANEL.1 * rows as u32 + 40,
    );
    let root = SVGBackend::with_string(svg, size).into_drawing_area();
    root.fill(&WHITE).map_err(draw_err)?;
    let root = root
        .titled(
            &format!(
                "{} — {} noise: {}, mean ± std over seeds",
                r.title,
                n.label,
                set.naming().1
            ),
            ("sans-serif", 20),
        )
        .map_err(draw_err)?;
    // The legend in a strip of its own right of the panels: it never covers a curve.
    let (plots, strip) = root.split_horizontally(PANEL.0 * metrics.len() as u32);
    let names: Vec<String> = r.methods.iter().map(|m| m.name.clone()).collect();
    let colours = method_colours(&names);
    let entries: Vec<(String, RGBColor)> = names.iter().cloned().zip(colours.clone()).collect();
    legend_strip(&strip, &entries, 40)?;
    let panels = plots.split_evenly((rows, metrics.len()));
    let max_epoch = all
        .iter()
        .flatten()
        .flatten()
        .flat_map(|c| c.points.last().map(|p| p.0))
        .max()
        .unwrap_or(1);
    // One epoch (a one-iteration run) is a point in the middle of its panel.
    let (x_lo, x_hi) = if max_epoch <= 1 {
        (0.5, 1.5)
    } else {
        (1.0, max_epoch as f64)
    };
    for (ri, rate) in n.rates.iter().enumerate() {
        for (k, (_, label)) in metrics.iter().enumerate() {
            let panel = &panels[ri * metrics.len() + k];
            let curves: Vec<(usize, &Curve)> = all[ri]
                .iter()
                .enumerate()
                .map(|(mi, c)| (mi, &c[k]))
                .filter(|(_, c)| !c.points.is_empty())
                .collect();
            let (lo, hi) = range(
                curves
                    .iter()
                    .flat_map(|(_, c)| c.points.iter().flat_map(|&(_, m, s, _)| [m - s, m + s])),
            );
            let mut chart = ChartBuilder::on(panel)
                .caption(format!("ε = {rate}: {label}"), ("sans-serif", 14))
                .margin(8)
                .x_label_area_size(28)
                .y_label_area_size(46)
                .build_cartesian_2d(x_lo..x_hi, lo..hi)
                .map_err(draw_err)?;
            chart
                .configure_mesh()
                .max_light_lines(0)
                .x_desc("epoch")
                .x_labels(6)
                // Whole epochs only: no `1 1 1 2 2 2` on a short axis.
                .x_label_formatter(&|x| {
                    if (x - x.round()).abs() < 1e-9 {
                        format!("{x:.0}")
                    } else {
                        String::new()
                    }
                })
                .y_labels(5)
                .y_label_formatter(&|y| tick_label(*y, hi - lo))
                .label_style(("sans-serif", 11))
                .axis_desc_style(("sans-serif", 12))
                .draw()
                .map_err(draw_err)?;
            if curves.is_empty() {
                chart
                    .draw_series([Text::new(
                        "not recorded by these methods",
                        (x_lo + 0.1 * (x_hi - x_lo), (lo + hi) / 2.0),
                        ("sans-serif", 12),
                    )])
                    .map_err(draw_err)?;
                continue;
            }
            for (mi, c) in curves {
                let col = colours[mi];
                if let [(e, m, sd, _)] = c.points[..] {
                    // A single point: a dot with its ± std bar (a line of one point is
                    // invisible).
                    chart
                        .draw_series([ErrorBar::new_vertical(
                            e as f64,
                            m - sd,
                            m,
                            m + sd,
                            col.stroke_width(2),
                            8,
                        )])
                        .map_err(draw_err)?;
                    chart
                        .draw_series([Circle::new((e as f64, m), 4, col.filled())])
                        .map_err(draw_err)?;
                    continue;
                }
                let upper = c.points.iter().map(|&(e, m, s, _)| (e as f64, m + s));
                let lower = c.points.iter().rev().map(|&(e, m, s, _)| (e as f64, m - s));
                chart
                    .draw_series([Polygon::new(
                        upper.chain(lower).collect::<Vec<_>>(),
                        col.mix(0.18).filled(),
                    )])
                    .map_err(draw_err)?;
                chart
                    .draw_series(LineSeries::new(
                        c.points.iter().map(|&(e, m, _, _)| (e as f64, m)),
                        col.stroke_width(2),
                    ))
                    .map_err(draw_err)?;
            }
        }
    }
    root.present().map_err(draw_err)?;
    Ok(())
}

/// `[lo, hi]` of the values ([`crate::plot::value_range`]: the legend is outside).
fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    crate::plot::value_range(values)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(epochs: &[(f64, Option<f64>)]) -> TrialRecord {
        let line = r#"{"key":"k","noise":"s","epsilon":0.2,"method":"m","seed":0,"status":"ok"}"#;
        let mut r: TrialRecord = serde_json::from_str(line).unwrap();
        // Through JSON, as trials.jsonl holds them (and whatever fields epochs gain).
        r.epochs = epochs
            .iter()
            .enumerate()
            .map(|(i, &(l_pos, u))| {
                let mut e = serde_json::json!({"epoch": i + 1, "loss": l_pos, "l_pos": l_pos});
                if let Some(u) = u {
                    e["u"] = u.into();
                    e["selected_frac"] = (1.0 - u).into();
                }
                serde_json::from_value(e).unwrap()
            })
            .collect();
        r
    }

    /// Hand-computed: seeds with L_pos (1, 3) and (2, 5) at epochs 1, 2 give means 1.5 and 4,
    /// std √0.5 and √2; U is averaged over the seeds that recorded it.
    #[test]
    fn curves_are_mean_and_sample_std_over_seeds_per_epoch() {
        let a = record(&[(1.0, Some(0.1)), (3.0, Some(0.3))]);
        let b = record(&[(2.0, None), (5.0, Some(0.5))]);
        let l = Curve::of([&a, &b], "l_pos");
        assert_eq!(l.points.len(), 2);
        let (e, m, s, n) = l.points[0];
        assert_eq!((e, m, n), (1, 1.5, 2));
        assert!((s - 0.5f64.sqrt()).abs() < 1e-15);
        let (e, m, s, n) = l.points[1];
        assert_eq!((e, m, n), (2, 4.0, 2));
        assert!((s - 2f64.sqrt()).abs() < 1e-15);
        let u = Curve::of([&a, &b], "u");
        assert_eq!(u.points[0], (1, 0.1, 0.0, 1));
        assert!((u.points[1].1 - 0.4).abs() < 1e-15 && u.points[1].3 == 2);
        let b_frac = Curve::of([&a, &b], "selected_frac");
        assert!((b_frac.points[1].1 - 0.6).abs() < 1e-15);
        assert!(Curve::of([&a, &b], "precision").points.is_empty());
    }
}
