//! Drawing helpers shared by the report's figures and the study's: the method colours, value
//! ranges with room for a legend, Tukey box shapes and file-name-safe labels.

use plotters::prelude::*;

/// The method colours (matplotlib's tab10 order).
pub const COLOURS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

/// The colour of series `i` of a figure whose series are not methods (the study's).
pub fn colour(i: usize) -> RGBColor {
    COLOURS[i % COLOURS.len()]
}

/// The methods' colours, by name: each name has a colour of its own wherever it appears (a
/// hash of the name picks it), so a method keeps its colour across figures and recipes; only
/// when two methods of one figure hash to the same colour does the later one (in `names`'
/// order) take the next free one.
pub fn method_colours(names: &[String]) -> Vec<RGBColor> {
    let mut taken = [false; COLOURS.len()];
    names
        .iter()
        .map(|name| {
            // FNV-1a: fixed, unlike the standard library's hasher.
            let hash = name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
                (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
            });
            let start = (hash % COLOURS.len() as u64) as usize;
            let slot = (0..COLOURS.len())
                .map(|k| (start + k) % COLOURS.len())
                .find(|&i| !taken[i])
                .unwrap_or(start);
            taken[slot] = true;
            COLOURS[slot]
        })
        .collect()
}

/// Width in pixels of the legend strip right of a figure's plot area.
pub const LEGEND_WIDTH: u32 = 190;

/// Draw a legend of `entries` (name, colour) in the strip of [`LEGEND_WIDTH`] at the right
/// edge of `area`, outside any plot, from `top` pixels down.
pub fn legend_strip<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    entries: &[(String, RGBColor)],
    top: i32,
) -> anyhow::Result<()> {
    let (w, _) = area.dim_in_pixel();
    let x = w as i32 - LEGEND_WIDTH as i32 + 12;
    for (i, (name, c)) in entries.iter().enumerate() {
        let y = top + 22 * i as i32;
        area.draw(&Rectangle::new([(x, y - 6), (x + 16, y + 6)], c.filled()))
            .map_err(draw_err)?;
        area.draw(&Text::new(
            name.clone(),
            (x + 24, y - 8),
            ("sans-serif", 15).into_font(),
        ))
        .map_err(draw_err)?;
    }
    Ok(())
}

/// A tick label for `v` on an axis spanning `span`: as many decimals as the ticks' spacing
/// needs (about a fifth of the span), no more (`1.05`, not `1.0500001`).
pub fn tick_label(v: f64, span: f64) -> String {
    let step = (span / 5.0).abs();
    let decimals = if step > 0.0 && step.is_finite() {
        (-step.log10().floor()).clamp(0.0, 6.0) as usize
    } else {
        0
    };
    let text = format!("{v:.decimals$}");
    // No "-0".
    if text
        .trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.')
    {
        text.trim_start_matches('-').to_string()
    } else {
        text
    }
}

/// A file-name-safe form of a label.
pub fn slug(label: &str) -> String {
    label
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// `[lo, hi]` of every finite value, padded by 5 % on each side (the legend is outside the
/// plot); a constant series gets a span of a tenth of its size (at least 0.001), so that its
/// ticks read `0.95 1.00 1.05`, not `1.0 1.0001 1.0003`.
pub fn value_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let floor = (0.1 * hi.abs().max(lo.abs())).max(1e-3);
    let span = (hi - lo).max(floor);
    let mid = (hi + lo) / 2.0;
    let (lo, hi) = if hi - lo < floor {
        (mid - span / 2.0, mid + span / 2.0)
    } else {
        (lo, hi)
    };
    (lo - 0.05 * span, hi + 0.05 * span)
}

/// The parts of one box of a box plot, in data coordinates.
pub struct BoxShape {
    /// The box from the first to the third quartile.
    pub body: [(f64, f64); 2],
    /// The median line, the two whiskers and their caps.
    pub lines: Vec<Vec<(f64, f64)>>,
}

/// The box of `values` centred on `xc`, `half` wide on each side.
pub fn box_shape(xc: f64, half: f64, values: &[f64]) -> BoxShape {
    let [low, q1, med, q3, high] = tukey_box(values);
    let cap = half * 0.5;
    BoxShape {
        body: [(xc - half, q1), (xc + half, q3)],
        lines: vec![
            vec![(xc - half, med), (xc + half, med)],
            vec![(xc, low), (xc, q1)],
            vec![(xc, q3), (xc, high)],
            vec![(xc - cap, low), (xc + cap, low)],
            vec![(xc - cap, high), (xc + cap, high)],
        ],
    }
}

/// Tukey's box: quartiles, and whiskers at the most extreme values within 1.5 IQR of the box.
fn tukey_box(v: &[f64]) -> [f64; 5] {
    let [_, q1, med, q3, _] = Quartiles::new(v).values().map(f64::from);
    let iqr = q3 - q1;
    let low = v
        .iter()
        .copied()
        .filter(|&x| x >= q1 - 1.5 * iqr)
        .fold(f64::INFINITY, f64::min);
    let high = v
        .iter()
        .copied()
        .filter(|&x| x <= q3 + 1.5 * iqr)
        .fold(f64::NEG_INFINITY, f64::max);
    [low.min(q1), q1, med, q3, high.max(q3)]
}

/// A plotting backend error as an `anyhow` error.
pub fn draw_err(e: impl std::fmt::Debug) -> anyhow::Error {
    anyhow::anyhow!("plotting failed: {e:?}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn methods_keep_their_colour_by_name_and_axes_read_well() {
        let names = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        let a = method_colours(&names(&["BC", "BC-GCE", "BC-USN"]));
        let b = method_colours(&names(&["BC-USN", "BC"]));
        assert_eq!((a[0], a[2]), (b[1], b[0]), "a method changed colour");
        let many = method_colours(&names(&["a", "b", "c", "d", "e", "f", "g", "h"]));
        let distinct: std::collections::BTreeSet<_> =
            many.iter().map(|c| (c.0, c.1, c.2)).collect();
        assert_eq!(
            distinct.len(),
            8,
            "two methods of one figure share a colour"
        );
        // A constant series: ticks of two decimals around it.
        let (lo, hi) = value_range([1.0, 1.0].into_iter());
        assert!(lo < 0.96 && hi > 1.04, "{lo} {hi}");
        assert_eq!(tick_label(1.05, hi - lo), "1.05");
        assert_eq!(tick_label(1.000_000_1, hi - lo), "1.00");
        assert_eq!(tick_label(212.43, 300.0), "212");
        assert_eq!(tick_label(-0.0001, 1.0), "0.0");
    }

    #[test]
    fn whiskers_stop_at_the_data() {
        // Quartiles (plotters, linear interpolation) of 1..=5 and an outlier at 100.
        let b = tukey_box(&[1.0, 2.0, 3.0, 4.0, 5.0, 100.0]);
        assert_eq!(b[0], 1.0);
        assert!(b[4] < 100.0 && b[4] >= b[3], "{b:?}");
        assert_eq!(tukey_box(&[7.0]), [7.0; 5]);
    }
}
