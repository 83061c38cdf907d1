//! The tensor side of the action losses (SPEC §4–§5): the positive term (CE or GCE) per
//! sample and the soft negative term, combined as `(Σ L_pos + λ_neg·Σ L_neg) / B`.
//! *Which* samples get a negative term and with which targets is decided outside, in
//! [`crate::loss`]; this module only does the differentiable arithmetic.

use super::conv::{Torso, TorsoTape};
use super::{Matrix, Tape, TapedMatrix};
use dfdx::shapes::{Axis, HasShape, Rank0};
#[cfg(test)]
use dfdx::tensor::Trace;
use dfdx::tensor::{Cpu, Gradients, Tensor, TensorFromVec, WithEmptyTape};
use dfdx::tensor_ops::{Backward, SumTo};
use std::sync::Arc;

/// The positive (per-sample) loss on the noisy label.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PositiveKind {
    /// Softmax cross-entropy `−ln p_a`.
    Ce,
    /// Generalised cross-entropy `(1 − p_a^q)/q` (Zhang & Sabuncu 2018).
    Gce {
        /// The exponent `q ∈ (0, 1]`.
        q: f32,
    },
}

/// A batch of logits that remembers how it was computed (for back-propagation).
pub struct Logits(pub(crate) TapedMatrix, Option<TorsoGraph>);

/// The part of a recorded forward pass that dfdx does not trace: a network's convolutional
/// torso, its tape, and the leaf tensor through which its features entered the graph.
pub(crate) struct TorsoGraph {
    pub(crate) torso: Arc<Torso>,
    pub(crate) tape: TorsoTape,
    pub(crate) features: Matrix,
}

impl TorsoGraph {
    /// The torso's gradients from those of the dense graph.
    fn backward(self, dense: &Gradients<f32, Cpu>) -> Vec<(Vec<f32>, Vec<f32>)> {
        let d_features = dense.get(&self.features).as_vec();
        self.torso.backward(&self.tape, &d_features)
    }
}

impl Logits {
    pub(crate) fn new(t: TapedMatrix) -> Self {
        Self(t, None)
    }

    pub(crate) fn with_torso(t: TapedMatrix, torso: TorsoGraph) -> Self {
        Self(t, Some(torso))
    }

    /// `(rows, cols)` = (batch size, number of actions).
    pub fn shape(&self) -> (usize, usize) {
        *self.0.shape()
    }

    /// The values, row-major.
    pub fn values(&self) -> Vec<f32> {
        self.0.as_vec()
    }
}

/// A scalar loss that can be back-propagated.
pub struct Loss {
    /// A tensor whose gradient is the loss's gradient (its value may differ, see
    /// [`LossGraph::finish`]).
    graph: Tensor<Rank0, f32, Cpu, Tape>,
    value: f64,
    negative_sum: f64,
    torso: Option<TorsoGraph>,
}

impl Loss {
    /// The loss value.
    pub fn value(&self) -> f64 {
        self.value
    }

    /// `Σ_i Σ_k −y_ik ln max(1 − p_ik, 1e-7)`: the unweighted sum of the negative term over
    /// the batch (0 without one).
    pub fn negative_sum(&self) -> f64 {
        self.negative_sum
    }

    /// Back-propagate: the gradient of the loss with respect to every parameter used (the
    /// dense layers' by dfdx, then a torso's by hand from its features' gradient).
    pub fn backward(self) -> Grads {
        let dense = self.graph.backward();
        let torso = self.torso.map(|t| t.backward(&dense)).unwrap_or_default();
        Grads { dense, torso }
    }
}

/// Gradients from [`Loss::backward`], read by optimisers.
pub struct Grads {
    pub(crate) dense: Gradients<f32, Cpu>,
    /// Per torso layer: `(∂L/∂W, ∂L/∂b)` (empty without a torso).
    pub(crate) torso: Vec<(Vec<f32>, Vec<f32>)>,
}

/// One batch's loss under construction: the positive term is built first (its per-sample
/// values and the batch's probabilities are then readable), the negative term last.
pub struct LossGraph {
    for_negative: TapedMatrix,
    torso: Option<TorsoGraph>,
    positive_sum: Tensor<Rank0, f32, Cpu, Tape>,
    per_sample: Vec<f32>,
    probs: Vec<f32>,
    rows: usize,
    cols: usize,
}

impl LossGraph {
    /// Build the positive term of `logits` against `labels`.
    pub fn new(logits: Logits, labels: &[u32], kind: PositiveKind) -> Self {
        let (rows, cols) = logits.shape();
        assert_eq!(
            labels.len(),
            rows,
            "{} labels for a batch of {rows}",
            labels.len()
        );
        let dev = logits.0.device().clone();
        let mut onehot = vec![0.0f32; rows * cols];
        for (i, &a) in labels.iter().enumerate() {
            onehot[i * cols + a as usize] = 1.0;
        }
        let onehot = dev.tensor_from_vec(onehot, (rows, cols));
        let probs = super::softmax_rows(&logits.values(), cols);
        // The logits are used twice: the second use gets a copy with an empty tape, and the
        // two tapes merge when the terms are added.
        let Logits(logits, torso) = logits;
        let for_negative = logits.with_empty_tape();
        let log_p_label = (logits.log_softmax::<Axis<1>>() * onehot).sum::<(usize,), Axis<1>>();
        let per = match kind {
            PositiveKind::Ce => log_p_label.negate(),
            // p^q as exp(q·ln p): `exp(ln p).powf(q)` has the gradient q·p^(q−1)·p, which is
            // ∞·0 = NaN once p underflows to 0 (a confidently wrong label, e.g. on LunarLander).
            PositiveKind::Gce { q } => ((log_p_label * q).exp().negate() + 1.0) * (1.0 / q),
        };
        let per_sample = per.as_vec();
        let positive_sum = per.sum::<Rank0, Axis<0>>();
        Self {
            for_negative,
            torso,
            positive_sum,
            per_sample,
            probs,
            rows,
            cols,
        }
    }

    fn positive_value(&self) -> f64 {
        self.per_sample.iter().map(|&x| f64::from(x)).sum()
    }

    /// `L_pos,i` for every sample of the batch.
    pub fn per_sample_positive(&self) -> &[f32] {
        &self.per_sample
    }

    /// The batch's softmax probabilities, row-major (no gradient).
    pub fn probs(&self) -> &[f32] {
        &self.probs
    }

    /// Batch size.
    pub fn batch_size(&self) -> usize {
        self.rows
    }

    /// Number of actions.
    pub fn num_actions(&self) -> usize {
        self.cols
    }

    /// The loss `(Σ_i L_pos,i + λ·Σ_i Σ_k −y_ik ln max(1 − p_ik, 1e-7)) / B`, where
    /// `negative = Some((y, λ))` gives the row-major soft targets `y` (a zero row for a
    /// sample without a negative term); `None` gives the positive term alone.
    ///
    /// The negative term enters the graph through its exact gradient with respect to the
    /// logits, `G_ij = y_ij·p_ij/(1−p_ij) − p_ij·Σ_k y_ik·p_ik/(1−p_ik)` (terms with
    /// `1 − p_ik < 1e-7` have zero gradient, as the `max` does), as the surrogate `Σ G ⊙ z`:
    /// two tensor ops instead of eight, the same gradient. Its value is computed alongside.
    pub fn finish(self, negative: Option<(&[f32], f32)>) -> Loss {
        let scale = 1.0 / self.rows as f32;
        let positive = self.positive_value();
        let Some((targets, lambda)) = negative else {
            return Loss {
                graph: self.positive_sum * scale,
                value: positive * f64::from(scale),
                negative_sum: 0.0,
                torso: self.torso,
            };
        };
        assert_eq!(targets.len(), self.rows * self.cols);
        let (negative, grad) = negative_term(&self.probs, targets, self.cols, lambda * scale);
        let dev = self.for_negative.device().clone();
        let g = dev.tensor_from_vec(grad, (self.rows, self.cols));
        let surrogate = (self.for_negative * g).sum::<Rank0, _>();
        Loss {
            graph: self.positive_sum * scale + surrogate,
            value: (positive + f64::from(lambda) * negative) * f64::from(scale),
            negative_sum: negative,
            torso: self.torso,
        }
    }
}

/// The DQN temporal-difference loss (Mnih et al. 2015): the mean over the batch of the Huber
/// loss (δ = 1, i.e. PyTorch's `smooth_l1_loss`) of `Q(s_i, a_i) − y_i`, where `q` holds the
/// Q-values of every action (row `i` = state `i`), `actions` the taken actions and `targets`
/// the TD targets `y_i` (computed outside, without gradient).
///
/// Like [`LossGraph::finish`]'s negative term it enters the graph through its exact gradient
/// with respect to `q`, `G_ij = [j = a_i]·clamp(Q(s_i, a_i) − y_i, −1, 1)/B`, as the surrogate
/// `Σ G ⊙ q`; the value is computed alongside.
pub fn td_huber_loss(q: Logits, actions: &[u32], targets: &[f32]) -> Loss {
    let (rows, cols) = q.shape();
    assert_eq!(
        actions.len(),
        rows,
        "{} actions for a batch of {rows}",
        actions.len()
    );
    assert_eq!(
        targets.len(),
        rows,
        "{} targets for a batch of {rows}",
        targets.len()
    );
    let values = q.values();
    let scale = 1.0 / rows as f64;
    let mut value = 0.0;
    let mut grad = vec![0.0f32; rows * cols];
    for (i, (&a, &y)) in actions.iter().zip(targets).enumerate() {
        let a = a as usize;
        assert!(a < cols, "action {a} out of range for {cols} Q-values");
        let d = f64::from(values[i * cols + a]) - f64::from(y);
        value += if d.abs() <= 1.0 {
            0.5 * d * d
        } else {
            d.abs() - 0.5
        };
        grad[i * cols + a] = (d.clamp(-1.0, 1.0) * scale) as f32;
    }
    let Logits(q, torso) = q;
    let dev = q.device().clone();
    let g = dev.tensor_from_vec(grad, (rows, cols));
    Loss {
        graph: (q * g).sum::<Rank0, _>(),
        value: value * scale,
        negative_sum: 0.0,
        torso,
    }
}

/// `Σ_i Σ_k −y_ik ln max(1 − p_ik, 1e-7)` and its gradient with respect to the logits,
/// multiplied by `weight`.
fn negative_term(probs: &[f32], targets: &[f32], cols: usize, weight: f32) -> (f64, Vec<f32>) {
    const FLOOR: f64 = 1e-7;
    let mut value = 0.0;
    let mut grad = vec![0.0f32; probs.len()];
    for ((p, y), g) in probs
        .chunks(cols)
        .zip(targets.chunks(cols))
        .zip(grad.chunks_mut(cols))
    {
        if y.iter().all(|&v| v == 0.0) {
            continue;
        }
        // r_k = y_k p_k / (1 − p_k) where the floor is not active, else 0.
        let mut r_sum = 0.0;
        for k in 0..cols {
            let (pk, yk) = (f64::from(p[k]), f64::from(y[k]));
            let q = 1.0 - pk;
            value -= yk * q.max(FLOOR).ln();
            let r = if q > FLOOR { yk * pk / q } else { 0.0 };
            g[k] = r as f32;
            r_sum += r;
        }
        for k in 0..cols {
            g[k] = ((f64::from(g[k]) - f64::from(p[k]) * r_sum) * f64::from(weight)) as f32;
        }
    }
    (value, grad)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::Network;

    /// Known answer: Q = [[1, 3], [0, -2]], actions [1, 0], targets [2.5, 2]: errors 0.5
    /// (quadratic, 0.125) and −2 (linear, 1.5), mean 0.8125; the gradient flows only into the
    /// taken actions, clamped to ±1, divided by B.
    #[test]
    fn td_huber_known_answer() {
        let dev = crate::nn::Device::default();
        let q: crate::nn::Matrix = dev.tensor_from_vec(vec![1.0, 3.0, 0.0, -2.0], (2, 2));
        let taped = q.clone().leaky_traced();
        let loss = td_huber_loss(Logits::new(taped), &[1, 0], &[2.5, 2.0]);
        assert!((loss.value() - 0.8125).abs() < 1e-9, "{}", loss.value());
        let g = loss.backward().dense.get(&q).as_vec();
        assert_eq!(g, vec![0.0, 0.25, -0.5, 0.0]);
    }

    /// Back-propagation through an MLP agrees with finite differences.
    #[test]
    fn td_huber_gradient_matches_finite_differences() {
        let mlp = Network::new(&[2, 4, 3], 0.0, 5);
        let states = [0.5f32, -1.0, 1.5, 0.25, -0.3, 0.8];
        let actions = [2u32, 0, 1];
        // One small error (quadratic branch) and two large ones (linear branch).
        let targets = [0.1f32, 3.0, -2.5];
        let loss_at =
            |m: &Network| td_huber_loss(m.forward_taped(&states, 3, false), &actions, &targets);
        let grads = loss_at(&mlp).backward();
        let base = mlp.named_parameters();
        let h = 1e-2f32;
        for layer in [0usize, 2] {
            let analytic = grads
                .dense
                .get(if layer == 0 {
                    &mlp.layers[0].w
                } else {
                    &mlp.layers[1].w
                })
                .as_vec();
            for idx in 0..analytic.len() {
                let value_with = |delta: f32| {
                    let mut m = mlp.clone();
                    let mut values: Vec<Vec<f32>> =
                        base.iter().map(|(_, _, v)| v.clone()).collect();
                    values[layer][idx] += delta;
                    m.set_parameters(values);
                    loss_at(&m).value()
                };
                let numeric = (value_with(h) - value_with(-h)) / (2.0 * f64::from(h));
                assert!(
                    (numeric - f64::from(analytic[idx])).abs() < 2e-3,
                    "param {layer}[{idx}]: {numeric} vs {}",
                    analytic[idx]
                );
            }
        }
    }
}
