//! Bootstrapping (Reed et al. 2015; method §10): cross-entropy against a target that mixes the
//! label with the model's own prediction, **the target not differentiated through `p`**:
//!
//! ```text
//! soft:  t = β·q + (1 − β)·p                  (β = 0.95 by default)
//! hard:  t = β·q + (1 − β)·onehot(argmax p)   (β = 0.8 by default)
//! ℓ        = −Σ_k t_k ln p_k
//! ∂ℓ/∂z_j  = p_j − t_j                        (t held fixed, Σ_k t_k = 1)
//! ```
//!
//! `q` is the one-hot label and `argmax p` the first largest logit. With the target held
//! fixed, the soft version's gradient is `p − β q − (1 − β) p = β·(p − q)`: β times CE's.
//! (Reed et al.'s soft loss differentiated through the target is CE plus an entropy
//! minimisation term; method §10 pins the stop-gradient reading, which this module follows.)

use super::baseline::RowSoftmax;

/// Which bootstrapping target.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BootstrapMode {
    /// `t = β·q + (1 − β)·p`.
    Soft,
    /// `t = β·q + (1 − β)·onehot(argmax p)`.
    Hard,
}

impl BootstrapMode {
    /// The name recipes use (`mode = "soft" | "hard"`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Soft => "soft",
            Self::Hard => "hard",
        }
    }

    /// The mode called `name`.
    pub fn parse(name: &str) -> Option<Self> {
        [Self::Soft, Self::Hard]
            .into_iter()
            .find(|m| m.name() == name)
    }

    /// The default β of the mode: 0.95 (soft) or 0.8 (hard), Reed et al.'s.
    pub fn default_beta(self) -> f64 {
        match self {
            Self::Soft => 0.95,
            Self::Hard => 0.8,
        }
    }
}

/// Bootstrapping's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bootstrap {
    /// Soft or hard.
    pub mode: BootstrapMode,
    /// The weight `β ∈ [0, 1]` of the label in the target.
    pub beta: f64,
}

impl Bootstrap {
    /// Soft bootstrapping with its default β = 0.95.
    pub fn soft() -> Self {
        Self {
            mode: BootstrapMode::Soft,
            beta: BootstrapMode::Soft.default_beta(),
        }
    }

    /// Hard bootstrapping with its default β = 0.8.
    pub fn hard() -> Self {
        Self {
            mode: BootstrapMode::Hard,
            beta: BootstrapMode::Hard.default_beta(),
        }
    }

    /// One row's value, its gradient written into `grad`.
    pub(crate) fn row(&self, s: &RowSoftmax, label: usize, grad: &mut [f64]) -> f64 {
        let b = self.beta;
        let mut value = 0.0;
        for (j, (g, (&p, &lp))) in grad.iter_mut().zip(s.p.iter().zip(&s.log_p)).enumerate() {
            let own = match self.mode {
                BootstrapMode::Soft => p,
                BootstrapMode::Hard => {
                    if j == s.argmax {
                        1.0
                    } else {
                        0.0
                    }
                }
            };
            let t = (1.0 - b) * own + if j == label { b } else { 0.0 };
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
        let p = [0.125f64, 0.25, 0.625];
        // Soft, β = 0.95, label 0: t = 0.95·e_0 + 0.05·p = (0.956 25, 0.0125, 0.031 25);
        // ℓ = 0.956 25·ln 8 + 0.0125·ln 4 + 0.031 25·ln 1.6 = 2.020 482 3…
        let soft = BaselineLoss::Bootstrap(Bootstrap::soft());
        let want = 0.95625 * 8f64.ln() + 0.0125 * 4f64.ln() - 0.03125 * 0.625f64.ln();
        assert!((want - 2.020_482_3).abs() < 1e-6, "{want}");
        assert!((soft.value(&eighths(), 0) - want).abs() < 1e-6);
        // Its gradient is β·(p − onehot(0)): (−0.831 25, 0.2375, 0.593 75).
        let mut g = [0.0; 3];
        Bootstrap::soft().row(&RowSoftmax::new(&eighths()), 0, &mut g);
        for (got, want) in g.iter().zip([0.95 * -0.875, 0.95 * 0.25, 0.95 * 0.625]) {
            assert!((got - want).abs() < 1e-6, "{g:?}");
        }
        // Hard, β = 0.8, label 0: argmax p = 2, t = (0.8, 0, 0.2);
        // ℓ = 0.8·ln 8 + 0.2·ln 1.6 = 1.757 554 0…; gradient p − t = (−0.675, 0.25, 0.425).
        let hard = BaselineLoss::Bootstrap(Bootstrap::hard());
        let want = 0.8 * 8f64.ln() - 0.2 * 0.625f64.ln();
        assert!((want - 1.757_554_0).abs() < 1e-7, "{want}");
        assert!((hard.value(&eighths(), 0) - want).abs() < 1e-6);
        Bootstrap::hard().row(&RowSoftmax::new(&eighths()), 0, &mut g);
        for (got, want) in g.iter().zip([-0.675, 0.25, 0.425]) {
            assert!((got - want).abs() < 1e-6, "{g:?}");
        }
        // Hard with the label on the argmax is CE: t = e_2.
        assert!((hard.value(&eighths(), 2) + p[2].ln()).abs() < 1e-6);
        // β = 1 is CE for both.
        for mode in [BootstrapMode::Soft, BootstrapMode::Hard] {
            let ce = BaselineLoss::Bootstrap(Bootstrap { mode, beta: 1.0 });
            assert!((ce.value(&eighths(), 1) - 4f64.ln()).abs() < 1e-6);
        }
    }

    /// The gradient with the target held fixed: finite differences of `−Σ_k t_k ln p_k(z)` with
    /// `t` computed once at the point (not of the value, whose `t` moves with `z`).
    #[test]
    fn gradients_are_those_of_the_fixed_target() {
        for b in [Bootstrap::soft(), Bootstrap::hard()] {
            for z in [eighths(), [1.5, -0.3, 0.2], [-2.0, 3.0, 0.0]] {
                for label in 0..3usize {
                    let s = RowSoftmax::new(&z);
                    let mut g = [0.0; 3];
                    b.row(&s, label, &mut g);
                    // The fixed target: t_j = p_j − g_j.
                    let t: Vec<f64> = (0..3).map(|j| s.p[j] - g[j]).collect();
                    assert!((t.iter().sum::<f64>() - 1.0).abs() < 1e-12);
                    let fixed = BaselineLoss::LabelSmoothing(
                        super::super::label_smoothing::LabelSmoothing { smoothing: 0.0 },
                    );
                    // CE against a soft target t is Σ_k t_k·CE(z, k).
                    let h = 1.0 / 1024.0;
                    for j in 0..3 {
                        let at = |d: f32| {
                            let mut zz = z;
                            zz[j] += d;
                            (0..3)
                                .map(|k| t[k] * fixed.value(&zz, k as u32))
                                .sum::<f64>()
                        };
                        let numeric = (at(h) - at(-h)) / (2.0 * f64::from(h));
                        assert!(
                            (numeric - g[j]).abs() < 1e-6,
                            "{b:?} label {label} ∂/∂z_{j}: {numeric} vs {}",
                            g[j]
                        );
                    }
                }
            }
        }
        // Hard bootstrapping away from argmax ties: its value's own derivative is the
        // fixed-target gradient too (the argmax is locally constant).
        check_gradient(
            &BaselineLoss::Bootstrap(Bootstrap::hard()),
            &[1.5, -0.3, 0.2],
            1,
            1e-6,
        );
    }
}
