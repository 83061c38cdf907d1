//! SVG figures (plotters): per noise entry, box plots of the trials' returns per method across
//! noise rates (the paper's Figures 13–14) and grouped bar charts of the mean with ± std error
//! bars (Figures 16–21), and the learning curves of [`super::curves`]. Axis labels, a legend
//! and a title naming the recipe.

use super::ResultSet;
use crate::plot::{
    box_shape, draw_err, legend_strip, method_colours, slug, tick_label, value_range, LEGEND_WIDTH,
};
use anyhow::Context;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use usn_core::eval::mean_std;

const SIZE: (u32, u32) = (960, 560);
/// Write every figure of `r` into `dir`; returns the files written.
pub fn write_all(dir: &Path, r: &ResultSet) -> anyhow::Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for (ni, _) in r.noise.iter().enumerate() {
        if r.noise[ni]
            .returns
            .iter()
            .all(|per| per.iter().all(|v| v.is_empty()))
        {
            continue;
        }
        let slug = slug(&r.noise[ni].label);
        let boxes = dir.join(format!("box_{slug}.svg"));
        box_plot(&boxes, r, ni).with_context(|| format!("drawing {}", boxes.display()))?;
        let bars = dir.join(format!("bars_{slug}.svg"));
        bar_chart(&bars, r, ni).with_context(|| format!("drawing {}", bars.display()))?;
        out.extend([boxes, bars]);
        use super::curves::CurveSet;
        for (set, curves) in [
            (CurveSet::Usn, &r.noise[ni].curves),
            (CurveSet::Learner, &r.noise[ni].learner_curves),
        ] {
            if super::curves::any(curves) {
                let path = dir.join(set.file_name(&slug));
                super::curves::figure(&path, r, ni, set)
                    .with_context(|| format!("drawing {}", path.display()))?;
                out.push(path);
            }
        }
    }
    Ok(out)
}

fn rate_label(r: &ResultSet, ni: usize, x: f64) -> String {
    let i = x.round();
    let rates = &r.noise[ni].rates;
    if (x - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < rates.len() {
        format!("ε = {}", rates[i as usize])
    } else {
        String::new()
    }
}

type RateChart<'a, 'b> =
    ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// A white canvas with a chart whose x axis is the noise rates of entry `ni` and whose y axis
/// spans `lo..hi`, labelled.
fn rate_chart<'a, 'b>(
    root: &'a DrawingArea<SVGBackend<'b>, Shift>,
    caption: String,
    r: &ResultSet,
    ni: usize,
    (lo, hi): (f64, f64),
    y_desc: &str,
) -> anyhow::Result<RateChart<'a, 'b>> {
    root.fill(&WHITE).map_err(draw_err)?;
    let rates = r.noise[ni].rates.len();
    let mut chart = ChartBuilder::on(root)
        .caption(caption, ("sans-serif", 22))
        .margin(16)
        .margin_right(LEGEND_WIDTH)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d(-0.5f64..(rates as f64 - 0.5), lo..hi)
        .map_err(draw_err)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(rates * 2 + 1)
        .x_label_formatter(&|x| rate_label(r, ni, *x))
        .y_label_formatter(&|y| tick_label(*y, hi - lo))
        .x_desc("noise rate ε")
        .y_desc(y_desc)
        .axis_desc_style(("sans-serif", 18))
        .label_style(("sans-serif", 15))
        .draw()
        .map_err(draw_err)?;
    Ok(chart)
}

/// The methods' legend, right of the plot area (it never covers data).
fn legend(root: &DrawingArea<SVGBackend<'_>, Shift>, r: &ResultSet) -> anyhow::Result<()> {
    let colours = method_colours(&names(r));
    let entries: Vec<(String, RGBColor)> = r
        .methods
        .iter()
        .zip(colours)
        .map(|(m, c)| (m.name.clone(), c))
        .collect();
    legend_strip(root, &entries, 70)
}

/// The methods' names, in recipe order.
fn names(r: &ResultSet) -> Vec<String> {
    r.methods.iter().map(|m| m.name.clone()).collect()
}

/// Box plots of the per-seed returns: one group per noise rate, one box per method.
/// Written to `path` atomically.
pub fn box_plot(path: &Path, r: &ResultSet, ni: usize) -> anyhow::Result<()> {
    let mut svg = String::new();
    draw_box_plot(&mut svg, r, ni)?;
    crate::files::write_atomic(path, svg)
}

/// Box plots of the per-seed returns: one group per noise rate, one box per method.
fn draw_box_plot(svg: &mut String, r: &ResultSet, ni: usize) -> anyhow::Result<()> {
    let n = &r.noise[ni];
    let (lo, hi) = value_range(n.returns.iter().flatten().flatten().copied());
    let root = SVGBackend::with_string(svg, SIZE).into_drawing_area();
    let caption = format!(
        "{} — {} noise: {} per method (box plots over seeds)",
        r.title,
        n.label,
        r.metric_name()
    );
    let mut chart = rate_chart(
        &root,
        caption,
        r,
        ni,
        (lo, hi),
        &format!("{} per seed", r.metric_axis()),
    )?;
    let m = r.methods.len() as f64;
    let slot = 0.8 / m;
    let colours = method_colours(&names(r));
    for (mi, _) in r.methods.iter().enumerate() {
        let c = colours[mi];
        let centre = |ri: usize| ri as f64 - 0.4 + slot * (mi as f64 + 0.5);
        let boxes: Vec<crate::plot::BoxShape> = n
            .returns
            .iter()
            .enumerate()
            .filter(|(_, per)| !per[mi].is_empty())
            .map(|(ri, per)| box_shape(centre(ri), slot * 0.35, &per[mi]))
            .collect();
        chart
            .draw_series(
                boxes
                    .iter()
                    .map(|b| Rectangle::new(b.body, c.mix(0.35).filled())),
            )
            .map_err(draw_err)?;
        for b in &boxes {
            chart
                .draw_series([Rectangle::new(b.body, c.stroke_width(2))])
                .map_err(draw_err)?;
            chart
                .draw_series(
                    b.lines
                        .iter()
                        .map(|l| PathElement::new(l.clone(), c.stroke_width(2))),
                )
                .map_err(draw_err)?;
        }
        // Every seed as a dot, so small samples are not hidden behind a box.
        let dots: Vec<(f64, f64)> = n
            .returns
            .iter()
            .enumerate()
            .flat_map(|(ri, per)| per[mi].iter().map(move |&v| (centre(ri), v)))
            .collect();
        chart
            .draw_series(dots.into_iter().map(|p| Circle::new(p, 3, c.filled())))
            .map_err(draw_err)?;
    }
    legend(&root, r)?;
    root.present().map_err(draw_err)?;
    Ok(())
}

/// Grouped bars of the mean return with ± std error bars.
/// Written to `path` atomically.
pub fn bar_chart(path: &Path, r: &ResultSet, ni: usize) -> anyhow::Result<()> {
    let mut svg = String::new();
    draw_bar_chart(&mut svg, r, ni)?;
    crate::files::write_atomic(path, svg)
}

/// Grouped bars of the mean return with ± std error bars.
fn draw_bar_chart(svg: &mut String, r: &ResultSet, ni: usize) -> anyhow::Result<()> {
    let n = &r.noise[ni];
    let stats: Vec<Vec<Option<(f64, f64)>>> = n
        .returns
        .iter()
        .map(|per| {
            per.iter()
                .map(|v| (!v.is_empty()).then(|| mean_std(v)))
                .collect()
        })
        .collect();
    let (lo, hi) = value_range(
        stats
            .iter()
            .flatten()
            .flatten()
            .flat_map(|&(m, s)| [m - s, m + s, 0.0]),
    );
    let root = SVGBackend::with_string(svg, SIZE).into_drawing_area();
    let caption = format!(
        "{} — {} noise: mean {} ± std over seeds",
        r.title,
        n.label,
        r.metric_name()
    );
    let mut chart = rate_chart(&root, caption, r, ni, (lo, hi), &r.metric_axis())?;
    let base = if lo < 0.0 && hi > 0.0 { 0.0 } else { lo };
    let slot = 0.8 / r.methods.len() as f64;
    let colours = method_colours(&names(r));
    for (mi, _) in r.methods.iter().enumerate() {
        let c = colours[mi];
        let bars: Vec<(f64, f64, f64)> = stats
            .iter()
            .enumerate()
            .filter_map(|(ri, per)| {
                per[mi].map(|(m, s)| (ri as f64 - 0.4 + slot * (mi as f64 + 0.5), m, s))
            })
            .collect();
        chart
            .draw_series(bars.iter().map(|&(x, m, _)| {
                Rectangle::new([(x - slot * 0.4, base), (x + slot * 0.4, m)], c.filled())
            }))
            .map_err(draw_err)?;
        chart
            .draw_series(bars.iter().map(|&(x, m, s)| {
                ErrorBar::new_vertical(x, m - s, m, m + s, BLACK.stroke_width(2), 10)
            }))
            .map_err(draw_err)?;
    }
    legend(&root, r)?;
    root.present().map_err(draw_err)?;
    Ok(())
}
