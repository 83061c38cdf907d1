//! A seeded percentile bootstrap interval of the mean paired difference (method §9).
//!
//! `B` resamples of the `n` paired differences, each drawn with replacement (indices uniform
//! on `0..n`, from [`usn_core::rng::Rng`], ChaCha8: the same bits on every platform), give `B`
//! resample means; the interval's ends are their `α/2` and `1 − α/2` quantiles with linear
//! interpolation between order statistics (numpy's default `percentile`, which
//! `scipy.stats.bootstrap(method="percentile")` uses). The same seed and the same `n` draw the
//! same resamples, whatever the values.

use rand::Rng as _;
use usn_core::rng::rng_from;

/// Resamples of the report's intervals (method §9).
pub const RESAMPLES: usize = 10_000;

/// A bootstrap interval.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interval {
    /// Lower end.
    pub lo: f64,
    /// Upper end.
    pub hi: f64,
}

/// The resample indices of a bootstrap: `resamples × n` indices into the data, row by row,
/// drawn from `seed`. Shared by every comparison of one report cell with the same `n` (the
/// same seed draws the same rows), so it is drawn once per cell.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Resamples {
    n: usize,
    rows: usize,
    idx: Vec<u32>,
}

impl Resamples {
    /// Draw `rows` resamples of `n` indices from `seed` (`n ≥ 1`, `n < 2³²`).
    pub fn draw(seed: u64, n: usize, rows: usize) -> Self {
        assert!(
            n >= 1 && u32::try_from(n).is_ok(),
            "bootstrap of {n} values"
        );
        let mut rng = rng_from(seed);
        let bound = n as u32;
        let idx = (0..n * rows).map(|_| rng.gen_range(0..bound)).collect();
        Self { n, rows, idx }
    }

    /// The percentile interval at confidence `level` (e.g. 0.95) of the mean of `d`
    /// (`d.len()` must be the `n` these resamples were drawn for).
    pub fn mean_interval(&self, d: &[f64], level: f64) -> Interval {
        assert_eq!(d.len(), self.n, "resamples drawn for another n");
        // Sums of values scaled by a power of two (exact): no overflow near ±f64::MAX, and the
        // same bits as plain sums for any other data.
        let scale = super::paired_t::pow2_scale(d);
        let scaled: Vec<f64> = d.iter().map(|x| x / scale).collect();
        let mut means: Vec<f64> = self
            .idx
            .chunks_exact(self.n)
            .map(|row| row.iter().map(|&i| scaled[i as usize]).sum::<f64>() / self.n as f64)
            .collect();
        let alpha = 1.0 - level;
        Interval {
            lo: quantile(&mut means, 0.5 * alpha) * scale,
            hi: quantile(&mut means, 1.0 - 0.5 * alpha) * scale,
        }
    }

    /// How many resamples.
    pub fn rows(&self) -> usize {
        self.rows
    }
}

/// The percentile interval at confidence `level` of the mean of `d` from `resamples`
/// resamples drawn from `seed` (method §9); `None` for empty `d`.
pub fn mean_interval(d: &[f64], seed: u64, resamples: usize, level: f64) -> Option<Interval> {
    (!d.is_empty()).then(|| Resamples::draw(seed, d.len(), resamples).mean_interval(d, level))
}

/// The `q` quantile of `v` with linear interpolation between the order statistics at
/// `(len − 1)·q` (numpy's `linear` method); reorders `v`.
fn quantile(v: &mut [f64], q: f64) -> f64 {
    let pos = (v.len() - 1) as f64 * q;
    let k = pos.floor() as usize;
    let frac = pos - k as f64;
    let (_, &mut lo, rest) = v.select_nth_unstable_by(k, f64::total_cmp);
    if frac == 0.0 || rest.is_empty() {
        return lo;
    }
    let hi = rest.iter().copied().fold(f64::INFINITY, f64::min);
    lo + frac * (hi - lo)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_interpolate_like_numpy() {
        // numpy.percentile([1, 2, 3, 4], [2.5, 50, 97.5]) = [1.075, 2.5, 3.925].
        let mut v = vec![4.0, 1.0, 3.0, 2.0];
        assert!((quantile(&mut v, 0.025) - 1.075).abs() < 1e-15);
        assert!((quantile(&mut v, 0.5) - 2.5).abs() < 1e-15);
        assert!((quantile(&mut v, 0.975) - 3.925).abs() < 1e-15);
        assert_eq!(quantile(&mut [7.0], 0.3), 7.0);
    }

    /// A constant sample has the point interval; one value is its own interval; the interval
    /// holds the mean and is reproducible bit for bit.
    #[test]
    fn known_answers_and_determinism() {
        let c = mean_interval(&[2.5; 6], 1, 1000, 0.95).unwrap();
        assert_eq!((c.lo, c.hi), (2.5, 2.5));
        let one = mean_interval(&[-1.0], 1, 100, 0.95).unwrap();
        assert_eq!((one.lo, one.hi), (-1.0, -1.0));
        let d = [3.0, -1.0, 4.0, 1.0, 5.0, 9.0, 2.0, 6.0];
        let a = mean_interval(&d, 42, RESAMPLES, 0.95).unwrap();
        let b = mean_interval(&d, 42, RESAMPLES, 0.95).unwrap();
        assert_eq!(
            (a.lo.to_bits(), a.hi.to_bits()),
            (b.lo.to_bits(), b.hi.to_bits())
        );
        assert!(a.lo < 3.625 && 3.625 < a.hi);
        assert_ne!(mean_interval(&d, 43, RESAMPLES, 0.95), Some(a));
        assert_eq!(mean_interval(&[], 1, 10, 0.95), None);
    }

    /// Scaling the data by a power of two scales the interval exactly, even where plain sums
    /// would overflow.
    #[test]
    fn scale_does_not_matter() {
        let d = [3.0, -1.0, 4.0, 1.0, 5.0, 9.0, 2.0, 6.0];
        let i = mean_interval(&d, 4, 2000, 0.95).unwrap();
        let a = 2f64.powi(1020);
        let big: Vec<f64> = d.iter().map(|x| a * x).collect();
        let j = mean_interval(&big, 4, 2000, 0.95).unwrap();
        assert_eq!((j.lo / a, j.hi / a), (i.lo, i.hi));
        assert!(j.hi.is_finite());
    }

    /// Two values: each resample mean is 0, 1/2 or 1 with probabilities 1/4, 1/2, 1/4, so the
    /// 2.5 % and 97.5 % quantiles of many resamples are 0 and 1.
    #[test]
    fn two_values_span_their_range() {
        let i = mean_interval(&[0.0, 1.0], 7, RESAMPLES, 0.95).unwrap();
        assert_eq!((i.lo, i.hi), (0.0, 1.0));
    }
}
