//! Spearman rank correlation (method §7, for the correlation study of method §8), matching
//! `scipy.stats.spearmanr`.

use std::cmp::Ordering;

/// Ranks `1..=n` of `x`, ties given the average of the ranks they span (method §7), like
/// `scipy.stats.rankdata(method="average")`. `-0.0` and `0.0` tie; NaNs rank after every
/// number (and tie with each other).
pub fn average_ranks(x: &[f64]) -> Vec<f64> {
    let cmp = |a: &f64, b: &f64| {
        a.partial_cmp(b)
            .unwrap_or_else(|| a.is_nan().cmp(&b.is_nan()))
    };
    let mut order: Vec<usize> = (0..x.len()).collect();
    order.sort_by(|&i, &j| cmp(&x[i], &x[j]));
    let mut ranks = vec![0.0; x.len()];
    let mut start = 0;
    while start < order.len() {
        let mut end = start + 1;
        while end < order.len() && cmp(&x[order[start]], &x[order[end]]) == Ordering::Equal {
            end += 1;
        }
        // Positions start..end (0-based) hold ranks start+1..=end: their average.
        let rank = 0.5 * ((start + 1 + end) as f64);
        for &i in &order[start..end] {
            ranks[i] = rank;
        }
        start = end;
    }
    ranks
}

/// Spearman's rank correlation of `x` and `y` (method §7): Pearson's correlation of their
/// [`average_ranks`], in `[−1, 1]`; agrees with `scipy.stats.spearmanr`.
///
/// `None` when it is undefined: fewer than two pairs, `x` and `y` of different lengths, a NaN
/// in either, or either input constant (all ranks equal, zero variance). Infinities are ranked
/// like any other value.
pub fn rho(x: &[f64], y: &[f64]) -> Option<f64> {
    if x.len() != y.len() || x.len() < 2 || x.iter().chain(y).any(|v| v.is_nan()) {
        return None;
    }
    let (rx, ry) = (average_ranks(x), average_ranks(y));
    // The ranks always sum to n(n+1)/2, so their mean is exactly (n+1)/2.
    let mean = 0.5 * (x.len() as f64 + 1.0);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in rx.iter().zip(&ry) {
        let (dx, dy) = (a - mean, b - mean);
        sxy += dx * dy;
        sxx += dx * dx;
        syy += dy * dy;
    }
    if sxx == 0.0 || syy == 0.0 {
        return None;
    }
    Some((sxy / (sxx * syy).sqrt()).clamp(-1.0, 1.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranks_with_ties() {
        assert_eq!(
            average_ranks(&[10.0, 20.0, 10.0, 30.0, 20.0, 10.0]),
            vec![2.0, 4.5, 2.0, 6.0, 4.5, 2.0]
        );
        assert_eq!(average_ranks(&[-0.0, 0.0]), vec![1.5, 1.5]);
        assert_eq!(average_ranks(&[f64::NAN, 1.0]), vec![2.0, 1.0]);
        assert!(average_ranks(&[]).is_empty());
    }

    #[test]
    fn hand_computed() {
        // Monotone: ±1 whatever the spacing.
        assert_eq!(
            rho(&[1.0, 2.0, 3.0, 4.0], &[1.0, 10.0, 100.0, 1e4]),
            Some(1.0)
        );
        assert_eq!(rho(&[1.0, 2.0, 3.0], &[3.0, 2.0, -5.0]), Some(-1.0));
        // No ties: 1 − 6Σd²/(n(n²−1)); ranks y = [2, 1, 4, 3, 5], d² = 1+1+1+1+0 = 4, n = 5:
        // 1 − 24/120 = 0.8.
        let r = rho(&[1.0, 2.0, 3.0, 4.0, 5.0], &[2.0, 1.0, 4.0, 3.0, 5.0]).unwrap();
        assert!((r - 0.8).abs() < 1e-15);
        // Ties: x ranks [1.5, 1.5, 3], y ranks [1, 2, 3] → deviations [−.5, −.5, 1] and
        // [−1, 0, 1]: sxy = 1.5, sxx = 1.5, syy = 2 → 1.5/√3 = √3/2.
        let r = rho(&[1.0, 1.0, 2.0], &[1.0, 2.0, 3.0]).unwrap();
        assert!((r - 0.75f64.sqrt()).abs() < 1e-15);
    }

    #[test]
    fn undefined_cases() {
        assert_eq!(rho(&[], &[]), None);
        assert_eq!(rho(&[1.0], &[2.0]), None);
        assert_eq!(rho(&[1.0, 2.0], &[1.0]), None);
        assert_eq!(rho(&[1.0, 1.0, 1.0], &[1.0, 2.0, 3.0]), None);
        assert_eq!(rho(&[1.0, 2.0, 3.0], &[4.0, 4.0, 4.0]), None);
        assert_eq!(rho(&[1.0, f64::NAN], &[1.0, 2.0]), None);
        assert_eq!(rho(&[1.0, f64::INFINITY], &[1.0, 2.0]), Some(1.0));
    }
}
