//! Forward loss correction (Patrini et al. 2017; method §10): cross-entropy of `Tᵀp`, the
//! model's predicted distribution of the *noisy* label, against the noisy label `ỹ`, where
//! `T_ij = P(ỹ = j | y = i)`:
//!
//! ```text
//! u_j      = Σ_i T_ij p_i             ((Tᵀp)_j)
//! ℓ        = −ln u_ỹ
//! ∂ℓ/∂z_j  = p_j · (1 − T_jỹ / u_ỹ)   (∂u_ỹ/∂z_j = p_j (T_jỹ − u_ỹ))
//! ```
//!
//! `u_ỹ` is floored at [`U_FLOOR`] (a label `T` says the noise never produces; the gradient is
//! then zero, as a `max` gives). `T` is the recipe's noise model's own matrix at the trial's ε
//! ([`Transition::NoiseModel`], resolved per trial by [`super::ActionLoss::with_noise_model`]),
//! a known matrix ([`Transition::Known`]), or estimated from anchor points
//! ([`Transition::Anchors`]: the [`super::LossSession`] trains with CE for the first epochs,
//! then estimates `T` with [`TransitionMatrix::from_anchors`] on the whole training set).

use super::baseline::RowSoftmax;
use crate::nn::arith::ln;
use std::sync::Arc;

/// The floor of `u_ỹ = (Tᵀp)_ỹ` inside the logarithm.
pub const U_FLOOR: f64 = 1e-12;

/// A `K × K` row-stochastic matrix `T_ij = P(ỹ = j | y = i)`.
#[derive(Debug, Clone, PartialEq)]
pub struct TransitionMatrix {
    k: usize,
    t: Arc<[f64]>,
}

impl TransitionMatrix {
    /// The matrix of `rows`, checked: square, at least 2 × 2, entries in `[0, 1]` and every row
    /// summing to 1 (to 1e-9).
    pub fn new(rows: &[Vec<f64>]) -> anyhow::Result<Self> {
        let k = rows.len();
        anyhow::ensure!(
            k >= 2,
            "a transition matrix needs at least 2 classes, got {k}"
        );
        let mut t = Vec::with_capacity(k * k);
        for (i, row) in rows.iter().enumerate() {
            anyhow::ensure!(
                row.len() == k,
                "row {i} of a {k} × {k} transition matrix has {} entries",
                row.len()
            );
            anyhow::ensure!(
                row.iter().all(|x| (0.0..=1.0).contains(x)),
                "row {i} of the transition matrix has an entry outside [0, 1]: {row:?}"
            );
            let sum: f64 = row.iter().sum();
            anyhow::ensure!(
                (sum - 1.0).abs() < 1e-9,
                "row {i} of the transition matrix sums to {sum}, not 1"
            );
            t.extend_from_slice(row);
        }
        Ok(Self { k, t: t.into() })
    }

    /// Symmetric noise's matrix (method §2): `1 − ε` on the diagonal, `ε/(K − 1)` elsewhere.
    pub fn symmetric(k: usize, epsilon: f64) -> Self {
        let off = epsilon / (k - 1) as f64;
        let rows: Vec<Vec<f64>> = (0..k)
            .map(|i| {
                (0..k)
                    .map(|j| if i == j { 1.0 - epsilon } else { off })
                    .collect()
            })
            .collect();
        Self::new(&rows).expect("a stochastic matrix")
    }

    /// Pair-flip noise's matrix (method §2): `1 − ε` on the diagonal, `ε` at `(i, i + 1 mod K)`.
    pub fn pair_flip(k: usize, epsilon: f64) -> Self {
        let rows: Vec<Vec<f64>> = (0..k)
            .map(|i| {
                let mut row = vec![0.0; k];
                row[i] = 1.0 - epsilon;
                row[(i + 1) % k] += epsilon;
                row
            })
            .collect();
        Self::new(&rows).expect("a stochastic matrix")
    }

    /// The number of classes `K`.
    pub fn classes(&self) -> usize {
        self.k
    }

    /// `T_ij`.
    pub fn get(&self, i: usize, j: usize) -> f64 {
        self.t[i * self.k + j]
    }
}

/// The percentile of `p_i` at which [`TransitionMatrix::from_anchors`] takes class `i`'s
/// anchor (Patrini et al. 2017: the 97th).
pub const ANCHOR_PERCENTILE: f64 = 0.97;

impl TransitionMatrix {
    /// `T` estimated from anchor points (method §10, Patrini et al. 2017): `probs` holds a
    /// CE-trained model's class probabilities for every sample of the training set (row-major
    /// `n × k`); for each class `i`, the anchor is the sample whose `p_i` is the
    /// [`ANCHOR_PERCENTILE`] percentile of `p_i` over the set — the order statistic at
    /// position `⌈0.97·(n − 1)⌉` of the ascending `p_i` (numpy's `interpolation = "higher"`),
    /// ties going to the lowest sample index — and row `i` of `T` is that sample's `p`
    /// (renormalised in `f64` to sum to 1 exactly).
    ///
    /// # Errors
    /// If `probs` is empty, not a whole number of rows of `k`, or has a row that is not a
    /// distribution (a negative or non-finite entry, or a zero sum).
    pub fn from_anchors(probs: &[f32], k: usize) -> anyhow::Result<Self> {
        anyhow::ensure!(k >= 2, "anchors need at least 2 classes, got {k}");
        anyhow::ensure!(
            !probs.is_empty() && probs.len().is_multiple_of(k),
            "anchors need n × {k} probabilities, got {} values",
            probs.len()
        );
        let n = probs.len() / k;
        let position = (ANCHOR_PERCENTILE * (n - 1) as f64).ceil() as usize;
        let mut rows = Vec::with_capacity(k);
        let mut order: Vec<usize> = (0..n).collect();
        for i in 0..k {
            // Stable: equal p_i keep the sample order, so ties go to the lowest index.
            order.sort_by(|&a, &b| probs[a * k + i].total_cmp(&probs[b * k + i]));
            let anchor = order[position.min(n - 1)];
            let p = &probs[anchor * k..(anchor + 1) * k];
            anyhow::ensure!(
                p.iter().all(|x| x.is_finite() && *x >= 0.0),
                "the anchor of class {i} (sample {anchor}) has probabilities {p:?}"
            );
            let sum: f64 = p.iter().map(|&x| f64::from(x)).sum();
            anyhow::ensure!(
                sum > 0.0,
                "the anchor of class {i} (sample {anchor}) sums to 0"
            );
            rows.push(p.iter().map(|&x| f64::from(x) / sum).collect::<Vec<f64>>());
            order.sort_unstable();
        }
        Self::new(&rows)
    }
}

/// Where forward correction's `T` comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum Transition {
    /// The recipe's noise model's own matrix at the trial's ε (`transition = "noise-model"`):
    /// resolved per trial into [`Transition::Known`]; exact for symmetric and pair-flip noise.
    NoiseModel,
    /// Estimated from anchor points (`transition = "anchors"`): the loss session trains with
    /// CE for the first `warmup_epochs` epochs, then, at the start of the next, estimates `T`
    /// from the model's probabilities on the whole training set
    /// ([`TransitionMatrix::from_anchors`]) and trains with forward correction from there on.
    /// A run of no more epochs than that trains with CE throughout.
    Anchors {
        /// Epochs of CE before `T` is estimated (≥ 1).
        warmup_epochs: usize,
    },
    /// A known matrix.
    Known(TransitionMatrix),
}

/// Forward correction's parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct Forward {
    /// The transition matrix `T`.
    pub transition: Transition,
}

impl Forward {
    /// Forward correction with the known matrix `t`.
    pub fn known(t: TransitionMatrix) -> Self {
        Self {
            transition: Transition::Known(t),
        }
    }

    /// The resolved matrix.
    ///
    /// # Panics
    /// If `T` is still [`Transition::NoiseModel`] (a learner handed an unresolved loss).
    fn matrix(&self) -> &TransitionMatrix {
        match &self.transition {
            Transition::Known(t) => t,
            Transition::NoiseModel => panic!(
                "forward correction with `transition = \"noise-model\"` has no matrix yet: \
                 the trial resolves it from its noise model (ActionLoss::with_noise_model)"
            ),
            Transition::Anchors { .. } => panic!(
                "forward correction with `transition = \"anchors\"` estimates its matrix in a \
                 loss session (LossSession::batch_loss)"
            ),
        }
    }

    /// Panics unless `T` is resolved and `K × K`.
    pub(crate) fn check_classes(&self, k: usize) {
        let t = self.matrix();
        assert_eq!(
            t.classes(),
            k,
            "a {0} × {0} transition matrix for {k} outputs",
            t.classes()
        );
    }

    /// One row's value, its gradient written into `grad`.
    pub(crate) fn row(&self, s: &RowSoftmax, label: usize, grad: &mut [f64]) -> f64 {
        let t = self.matrix();
        let k = s.p.len();
        let mut u = 0.0;
        for i in 0..k {
            u += t.get(i, label) * s.p[i];
        }
        if u <= U_FLOOR {
            grad.iter_mut().for_each(|g| *g = 0.0);
            return -ln(U_FLOOR);
        }
        for (j, (g, &p)) in grad.iter_mut().zip(&s.p).enumerate() {
            *g = p * (1.0 - t.get(j, label) / u);
        }
        -ln(u)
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
        // Pair-flip ε = 0.2, K = 3: (Tᵀp)_0 = 0.8·p_0 + 0.2·p_2 = 0.1 + 0.125 = 0.225.
        let f = Forward::known(TransitionMatrix::pair_flip(3, 0.2));
        let loss = BaselineLoss::Forward(f.clone());
        assert!((loss.value(&eighths(), 0) + 0.225f64.ln()).abs() < 1e-6);
        // Gradient p_j (1 − T_j0/u): (0.125·(1 − 0.8/0.225), 0.25, 0.625·(1 − 0.2/0.225)).
        let mut g = [0.0; 3];
        f.row(&RowSoftmax::new(&eighths()), 0, &mut g);
        let want = [
            0.125 * (1.0 - 0.8 / 0.225),
            0.25,
            0.625 * (1.0 - 0.2 / 0.225),
        ];
        for (a, b) in g.iter().zip(want) {
            assert!((a - b).abs() < 1e-6, "{g:?}");
        }
        // Symmetric ε = 0.3, K = 3: u_1 = 0.7·0.25 + 0.15·0.75 = 0.2875.
        let sym = BaselineLoss::Forward(Forward::known(TransitionMatrix::symmetric(3, 0.3)));
        assert!((sym.value(&eighths(), 1) + 0.2875f64.ln()).abs() < 1e-6);
        // T = I is CE.
        let id = BaselineLoss::Forward(Forward::known(TransitionMatrix::symmetric(3, 0.0)));
        assert!((id.value(&eighths(), 2) + 0.625f64.ln()).abs() < 1e-6);
        // A label T never produces: the floor, no gradient.
        let never =
            Forward::known(TransitionMatrix::new(&[vec![1.0, 0.0], vec![1.0, 0.0]]).unwrap());
        let mut g = [1.0; 2];
        let v = never.row(&RowSoftmax::new(&[0.3, -0.2]), 1, &mut g);
        assert_eq!(g, [0.0, 0.0]);
        assert!((v + U_FLOOR.ln()).abs() < 1e-9);
    }

    #[test]
    fn gradients_match_finite_differences() {
        for t in [
            TransitionMatrix::pair_flip(3, 0.2),
            TransitionMatrix::pair_flip(3, 0.55),
            TransitionMatrix::symmetric(3, 0.4),
            TransitionMatrix::new(&[
                vec![0.6, 0.3, 0.1],
                vec![0.05, 0.9, 0.05],
                vec![0.2, 0.2, 0.6],
            ])
            .unwrap(),
        ] {
            let loss = BaselineLoss::Forward(Forward::known(t));
            for z in [eighths(), [1.5, -0.3, 0.2], [-2.0, 3.0, 0.0]] {
                for label in 0..3 {
                    check_gradient(&loss, &z, label, 1e-6);
                }
            }
        }
    }

    /// The anchor of class i is the sample at position ⌈0.97·(n − 1)⌉ of the ascending p_i.
    #[test]
    fn anchors_known_answer() {
        // 101 samples of 2 classes: sample j has p_0 = j/100. Position ⌈0.97·100⌉ = 97: class
        // 0's anchor is sample 97 (p = (0.97, 0.03)), class 1's the sample with the 98th
        // smallest p_1 = 1 − j/100, i.e. sample 3 (p = (0.03, 0.97)).
        let probs: Vec<f32> = (0..101)
            .flat_map(|j| {
                let p0 = j as f32 / 100.0;
                [p0, 1.0 - p0]
            })
            .collect();
        let t = TransitionMatrix::from_anchors(&probs, 2).unwrap();
        assert!((t.get(0, 0) - 0.97).abs() < 1e-6 && (t.get(0, 1) - 0.03).abs() < 1e-6);
        assert!((t.get(1, 0) - 0.03).abs() < 1e-6 && (t.get(1, 1) - 0.97).abs() < 1e-6);
        // Ties go to the lowest index; one sample is its own anchor.
        let t = TransitionMatrix::from_anchors(&[0.5, 0.5, 0.5, 0.5, 0.2, 0.8], 2).unwrap();
        assert_eq!(t.get(0, 0), 0.5);
        assert!((t.get(1, 1) - 0.8).abs() < 1e-6);
        let t = TransitionMatrix::from_anchors(&[0.25, 0.75], 2).unwrap();
        assert_eq!((t.get(0, 0), t.get(1, 0)), (0.25, 0.25));
        assert!(TransitionMatrix::from_anchors(&[], 2).is_err());
        assert!(TransitionMatrix::from_anchors(&[0.5, 0.5, 0.1], 2).is_err());
        assert!(TransitionMatrix::from_anchors(&[f32::NAN, 0.5], 2).is_err());
    }

    #[test]
    fn bad_matrices_are_refused() {
        assert!(TransitionMatrix::new(&[vec![1.0]]).is_err());
        assert!(TransitionMatrix::new(&[vec![0.5, 0.5], vec![0.5]]).is_err());
        assert!(TransitionMatrix::new(&[vec![0.5, 0.6], vec![0.5, 0.5]]).is_err());
        assert!(TransitionMatrix::new(&[vec![1.5, -0.5], vec![0.5, 0.5]]).is_err());
    }
}
