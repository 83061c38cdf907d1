//! A true truncated normal `N(μ, σ²)` restricted to `[lo, hi]`, by rejection sampling
//! (exact; never a clamp, which would pile mass on the bounds). method §2 draws the
//! state-dependent model's per-sample flip rates from `N(ε, 0.1²)` truncated to `[0, 1]`.

use rand::Rng;
use rand_distr::{Distribution, Normal};

/// A normal distribution truncated to an interval.
#[derive(Debug, Clone, Copy)]
pub struct TruncatedNormal {
    normal: Normal<f64>,
    lo: f64,
    hi: f64,
}

impl TruncatedNormal {
    /// `N(mean, std²)` truncated to `[lo, hi]`. The interval must hold non-negligible mass
    /// (within 5σ of the mean), so that rejection stays fast.
    pub fn new(mean: f64, std: f64, lo: f64, hi: f64) -> anyhow::Result<Self> {
        anyhow::ensure!(
            std > 0.0 && std.is_finite(),
            "truncated normal: std must be > 0, got {std}"
        );
        anyhow::ensure!(lo < hi, "truncated normal: empty interval [{lo}, {hi}]");
        anyhow::ensure!(
            mean + 5.0 * std >= lo && mean - 5.0 * std <= hi,
            "truncated normal: [{lo}, {hi}] is too far from mean {mean} (std {std})"
        );
        Ok(Self {
            normal: Normal::new(mean, std)?,
            lo,
            hi,
        })
    }
}

impl Distribution<f64> for TruncatedNormal {
    fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> f64 {
        loop {
            let x = self.normal.sample(rng);
            if (self.lo..=self.hi).contains(&x) {
                return x;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Moments against scipy.stats.truncnorm (mean, std) for N(μ, 0.1²) on [0, 1].
    #[test]
    fn moments_match_scipy() {
        let cases = [
            (0.0, 0.079_788_456_080_286_55, 0.060_281_027_498_908_69),
            (0.1, 0.128_759_997_093_917_83, 0.079_352_774_732_620_76),
            (0.3, 0.300_443_783_903_298_4, 0.099_331_102_299_042_96),
        ];
        let mut rng = crate::rng::rng_from(42);
        let n = 200_000;
        for (mu, mean, std) in cases {
            let d = TruncatedNormal::new(mu, 0.1, 0.0, 1.0).unwrap();
            let xs: Vec<f64> = (0..n).map(|_| d.sample(&mut rng)).collect();
            assert!(xs.iter().all(|x| (0.0..=1.0).contains(x)));
            let m = xs.iter().sum::<f64>() / n as f64;
            let s = (xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n as f64).sqrt();
            // 4 standard errors of the mean; a clamp at 0 would give 0.108 for μ = 0.1.
            assert!(
                (m - mean).abs() < 4.0 * std / (n as f64).sqrt(),
                "μ={mu}: mean {m} vs {mean}"
            );
            assert!((s - std).abs() < 0.01 * std, "μ={mu}: std {s} vs {std}");
        }
    }
}
