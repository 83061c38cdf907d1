//! Symmetric cross-entropy (Wang et al. 2019; method §10): `α·CE + β·RCE`, where the reverse
//! cross-entropy `RCE = −Σ_k p_k ln q_k` of the one-hot label `q` takes `ln 0` as the clip
//! value `A` (−4 by default), so that `RCE = −A·(1 − p_ỹ)`:
//!
//! ```text
//! ℓ        = −α ln p_ỹ + β·(−A)·(1 − p_ỹ)
//! ∂ℓ/∂z_j  = (α + β·(−A)·p_ỹ) · (p_j − [j = ỹ])
//! ```
//!
//! (`∂p_ỹ/∂z_j = p_ỹ([j = ỹ] − p_j)`.)

use super::baseline::RowSoftmax;

/// SCE's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sce {
    /// Weight `α ≥ 0` of the CE term (0.1 by default, the authors' code).
    pub alpha: f64,
    /// Weight `β ≥ 0` of the RCE term (1.0 by default).
    pub beta: f64,
    /// The value `A < 0` that `ln 0` is clipped to in RCE (−4 by default).
    pub clip: f64,
}

impl Default for Sce {
    fn default() -> Self {
        Self {
            alpha: 0.1,
            beta: 1.0,
            clip: -4.0,
        }
    }
}

impl Sce {
    /// One row's value, its gradient written into `grad`.
    pub(crate) fn row(&self, s: &RowSoftmax, label: usize, grad: &mut [f64]) -> f64 {
        let p_y = s.p[label];
        let rce_weight = self.beta * -self.clip;
        let w = self.alpha + rce_weight * p_y;
        for (j, (g, &p)) in grad.iter_mut().zip(&s.p).enumerate() {
            *g = w * (p - if j == label { 1.0 } else { 0.0 });
        }
        -self.alpha * s.log_p[label] + rce_weight * (1.0 - p_y)
    }
}

// Index loops over the K entries of a row read as the formulas do.
#[cfg(test)]
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::super::baseline::tests::{check_gradient, eighths};
    use super::super::baseline::BaselineLoss;
    use super::*;

    #[test]
    fn known_answers() {
        let sce = BaselineLoss::Sce(Sce::default());
        let z = eighths();
        // Label 2, p = 0.625 (to f32 rounding of the logits): 0.1·(−ln 0.625) + 4·0.375
        //   = 0.1·0.470 003 6… + 1.5 = 1.547 000 36…
        assert!((sce.value(&z, 2) - 1.547_000_36).abs() < 1e-6);
        // Label 0, p = 0.125: 0.1·ln 8 + 4·0.875 = 0.207 944 15… + 3.5.
        assert!((sce.value(&z, 0) - 3.707_944_15).abs() < 1e-6);
        // α = 1, β = 0 is CE; α = 0, β = 1, A = −1 is the MAE-like 1 − p_ỹ.
        let ce = BaselineLoss::Sce(Sce {
            alpha: 1.0,
            beta: 0.0,
            clip: -4.0,
        });
        assert!((ce.value(&z, 1) - 4f64.ln()).abs() < 1e-6);
        let mae = BaselineLoss::Sce(Sce {
            alpha: 0.0,
            beta: 1.0,
            clip: -1.0,
        });
        assert!((mae.value(&z, 1) - 0.75).abs() < 1e-6);
        // Hand-computed gradient at label 2: w = 0.1 + 4·0.625 = 2.6, times p − onehot(2).
        let mut g = [0.0; 3];
        Sce::default().row(&RowSoftmax::new(&z), 2, &mut g);
        for (got, want) in g.iter().zip([2.6 * 0.125, 2.6 * 0.25, 2.6 * -0.375]) {
            assert!((got - want).abs() < 1e-6, "{g:?}");
        }
    }

    #[test]
    fn gradients_match_finite_differences() {
        for sce in [
            Sce::default(),
            Sce {
                alpha: 0.7,
                beta: 0.3,
                clip: -2.5,
            },
        ] {
            for z in [eighths(), [1.5, -0.3, 0.2], [-2.0, 3.0, 0.0]] {
                for label in 0..3 {
                    check_gradient(&BaselineLoss::Sce(sce), &z, label, 1e-6);
                }
            }
        }
    }
}
