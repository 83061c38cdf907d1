//! Label smoothing (method §10, the paper's eq. (10) form): cross-entropy against the smoothed
//! label `t = (1 − ε_ls)·q + ε_ls/K`, `q` the one-hot label and `K = |A|`:
//!
//! ```text
//! ℓ        = −Σ_k t_k ln p_k
//! ∂ℓ/∂z_j  = p_j − t_j            (Σ_k t_k = 1)
//! ```

use super::baseline::RowSoftmax;

/// Label smoothing's parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LabelSmoothing {
    /// The smoothing `ε_ls ∈ [0, 1)` (0.1 by default).
    pub smoothing: f64,
}

impl Default for LabelSmoothing {
    fn default() -> Self {
        Self { smoothing: 0.1 }
    }
}

impl LabelSmoothing {
    /// One row's value, its gradient written into `grad`.
    pub(crate) fn row(&self, s: &RowSoftmax, label: usize, grad: &mut [f64]) -> f64 {
        let k = s.p.len() as f64;
        let floor = self.smoothing / k;
        let mut value = 0.0;
        for (j, (g, (&p, &lp))) in grad.iter_mut().zip(s.p.iter().zip(&s.log_p)).enumerate() {
            let t = floor
                + if j == label {
                    1.0 - self.smoothing
                } else {
                    0.0
                };
            value -= t * lp;
            *g = p - t;
        }
        value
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
        // p = (1/8, 2/8, 5/8); ε_ls = 0.1, K = 3: t = (1/30, 1/30, 0.9 + 1/30) for label 2.
        let z = eighths();
        let ls = BaselineLoss::LabelSmoothing(LabelSmoothing::default());
        let t = [1.0 / 30.0, 1.0 / 30.0, 0.9 + 1.0 / 30.0];
        let want: f64 = -t
            .iter()
            .zip([0.125f64, 0.25, 0.625])
            .map(|(t, p)| t * p.ln())
            .sum::<f64>();
        // = (ln 8 + ln 4)/30 + (0.9 + 1/30)·ln 1.6 = 0.115 524 53… + 0.438 669 9… = 0.554 194 4…
        assert!((want - 0.554_194_4).abs() < 1e-6);
        assert!((ls.value(&z, 2) - want).abs() < 1e-6);
        // ε_ls = 0 is CE.
        let ce = BaselineLoss::LabelSmoothing(LabelSmoothing { smoothing: 0.0 });
        assert!((ce.value(&z, 0) - 8f64.ln()).abs() < 1e-6);
        let mut g = [0.0; 3];
        LabelSmoothing::default().row(&RowSoftmax::new(&z), 2, &mut g);
        for j in 0..3 {
            assert!((g[j] - ([0.125, 0.25, 0.625][j] - t[j])).abs() < 1e-6);
        }
    }

    #[test]
    fn gradients_match_finite_differences() {
        for smoothing in [0.1, 0.45] {
            let ls = BaselineLoss::LabelSmoothing(LabelSmoothing { smoothing });
            for z in [[0.0, 2f32.ln(), 5f32.ln(), 1.0], [1.5, -0.3, 0.2, -4.0]] {
                for label in 0..4 {
                    check_gradient(&ls, &z, label, 1e-6);
                }
            }
        }
    }
}
