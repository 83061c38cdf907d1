//! The study's figure per estimator: one panel per noise entry; per noise rate, a box of the
//! per-batch `L_pos` (left axis) beside a box of the per-batch `U` (right axis).

use super::StudyResult;
use crate::plot::{box_shape, colour, draw_err, value_range};
use plotters::prelude::*;
use std::path::Path;

/// Draw estimator `e`'s figure into `path`.
/// Written to `path` atomically.
pub fn estimator_figure(path: &Path, r: &StudyResult, e: usize) -> anyhow::Result<()> {
    let mut svg = String::new();
    draw_estimator_figure(&mut svg, r, e)?;
    crate::files::write_atomic(path, svg)
}

/// Draw estimator `e`'s figure into `path`.
fn draw_estimator_figure(svg: &mut String, r: &StudyResult, e: usize) -> anyhow::Result<()> {
    let panels = r.noise.len().max(1);
    let root = SVGBackend::with_string(svg, (560 * panels as u32, 520)).into_drawing_area();
    root.fill(&WHITE).map_err(draw_err)?;
    let title = format!(
        "{} — {}: per-batch L_pos (left axis) and U (right axis) per noise rate",
        r.title, r.estimators[e]
    );
    let root = root.titled(&title, ("sans-serif", 22)).map_err(draw_err)?;
    let (loss_c, u_c) = (colour(0), colour(1));
    for (ni, area) in root.split_evenly((1, panels)).iter().enumerate() {
        let (label, rates) = &r.noise[ni];
        let mine: Vec<_> = r.batches.iter().filter(|b| b.noise == ni).collect();
        let (llo, lhi) = value_range(mine.iter().map(|b| b.l_pos));
        let (ulo, uhi) = value_range(mine.iter().map(|b| b.u[e]));
        let x = -0.5f64..(rates.len() as f64 - 0.5);
        let mut chart = ChartBuilder::on(area)
            .caption(format!("{label} noise"), ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .right_y_label_area_size(60)
            .build_cartesian_2d(x.clone(), llo..lhi)
            .map_err(draw_err)?
            .set_secondary_coord(x, ulo.max(0.0)..uhi);
        let label_of = |v: &f64| {
            let i = v.round();
            if (v - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < rates.len() {
                format!("ε = {}", rates[i as usize])
            } else {
                String::new()
            }
        };
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(rates.len() * 2 + 1)
            .x_label_formatter(&label_of)
            .x_desc("noise rate ε")
            .y_desc("L_pos (mean CE per batch)")
            .axis_desc_style(("sans-serif", 16))
            .draw()
            .map_err(draw_err)?;
        chart
            .configure_secondary_axes()
            .y_desc(format!("U ({})", r.estimators[e]))
            .axis_desc_style(("sans-serif", 16))
            .draw()
            .map_err(draw_err)?;
        let per_rate = |ri: usize, f: &dyn Fn(&super::StudyBatch) -> f64| -> Vec<f64> {
            mine.iter()
                .filter(|b| b.epsilon == rates[ri])
                .map(|b| f(b))
                .collect()
        };
        let loss_boxes: Vec<_> = (0..rates.len())
            .map(|ri| box_shape(ri as f64 - 0.18, 0.14, &per_rate(ri, &|b| b.l_pos)))
            .collect();
        let u_boxes: Vec<_> = (0..rates.len())
            .map(|ri| box_shape(ri as f64 + 0.18, 0.14, &per_rate(ri, &|b| b.u[e])))
            .collect();
        chart
            .draw_series(
                loss_boxes
                    .iter()
                    .map(|b| Rectangle::new(b.body, loss_c.mix(0.35).filled())),
            )
            .map_err(draw_err)?
            .label("L_pos")
            .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 14, y + 6)], loss_c.filled()));
        for b in &loss_boxes {
            chart
                .draw_series([Rectangle::new(b.body, loss_c.stroke_width(2))])
                .map_err(draw_err)?;
            chart
                .draw_series(
                    b.lines
                        .iter()
                        .map(|l| PathElement::new(l.clone(), loss_c.stroke_width(2))),
                )
                .map_err(draw_err)?;
        }
        chart
            .draw_secondary_series(
                u_boxes
                    .iter()
                    .map(|b| Rectangle::new(b.body, u_c.mix(0.35).filled())),
            )
            .map_err(draw_err)?
            .label("U")
            .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 14, y + 6)], u_c.filled()));
        for b in &u_boxes {
            chart
                .draw_secondary_series([Rectangle::new(b.body, u_c.stroke_width(2))])
                .map_err(draw_err)?;
            chart
                .draw_secondary_series(
                    b.lines
                        .iter()
                        .map(|l| PathElement::new(l.clone(), u_c.stroke_width(2))),
                )
                .map_err(draw_err)?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(draw_err)?;
    }
    root.present().map_err(draw_err)?;
    Ok(())
}
