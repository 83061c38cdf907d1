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

/// The colour of method `i`.
pub fn colour(i: usize) -> RGBColor {
    COLOURS[i % COLOURS.len()]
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

/// `[lo, hi]` of every value, padded by 5 % below and 20 % above (room for the legend).
pub fn value_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let span = (hi - lo).max(1.0);
    (lo - 0.05 * span, hi + 0.2 * span)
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
    fn whiskers_stop_at_the_data() {
        // Quartiles (plotters, linear interpolation) of 1..=5 and an outlier at 100.
        let b = tukey_box(&[1.0, 2.0, 3.0, 4.0, 5.0, 100.0]);
        assert_eq!(b[0], 1.0);
        assert!(b[4] < 100.0 && b[4] >= b[3], "{b:?}");
        assert_eq!(tukey_box(&[7.0]), [7.0; 5]);
    }
}
