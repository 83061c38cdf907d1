//! The tensor side of the action losses (SPEC §4–§5): the positive term (CE or GCE) per
//! sample and the soft negative term, combined as `(Σ L_pos + λ_neg·Σ L_neg) / B`.
//! *Which* samples get a negative term and with which targets is decided outside, in
//! [`crate::loss`]; this module only does the differentiable arithmetic.

use super::{Tape, TapedMatrix};
use dfdx::shapes::{Axis, HasShape, Rank0};
use dfdx::tensor::{Cpu, Gradients, Tensor, TensorFromVec, WithEmptyTape};
use dfdx::tensor_ops::{Backward, SumTo};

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
pub struct Logits(pub(crate) TapedMatrix);

impl Logits {
    pub(crate) fn new(t: TapedMatrix) -> Self {
        Self(t)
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
pub struct Loss(Tensor<Rank0, f32, Cpu, Tape>);

impl Loss {
    /// The loss value.
    pub fn value(&self) -> f32 {
        self.0.as_vec()[0]
    }

    /// Back-propagate: the gradient of the loss with respect to every parameter used.
    pub fn backward(self) -> Grads {
        Grads(self.0.backward())
    }
}

/// Gradients from [`Loss::backward`], read by optimisers.
pub struct Grads(pub(crate) Gradients<f32, Cpu>);

/// One batch's loss under construction: the positive term is built first (its per-sample
/// values and the batch's probabilities are then readable), the negative term last.
pub struct LossGraph {
    for_negative: TapedMatrix,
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
        assert_eq!(labels.len(), rows, "{} labels for a batch of {rows}", labels.len());
        let dev = logits.0.device().clone();
        let mut onehot = vec![0.0f32; rows * cols];
        for (i, &a) in labels.iter().enumerate() {
            onehot[i * cols + a as usize] = 1.0;
        }
        let onehot = dev.tensor_from_vec(onehot, (rows, cols));
        let probs = super::softmax_rows(&logits.values(), cols);
        // The logits are used twice: the second use gets a copy with an empty tape, and the
        // two tapes merge when the terms are added.
        let for_negative = logits.0.with_empty_tape();
        let log_p_label = (logits.0.log_softmax::<Axis<1>>() * onehot).sum::<(usize,), Axis<1>>();
        let per = match kind {
            PositiveKind::Ce => log_p_label.negate(),
            PositiveKind::Gce { q } => (log_p_label.exp().powf(q).negate() + 1.0) * (1.0 / q),
        };
        let per_sample = per.as_vec();
        let positive_sum = per.sum::<Rank0, Axis<0>>();
        Self { for_negative, positive_sum, per_sample, probs, rows, cols }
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
    pub fn finish(self, negative: Option<(&[f32], f32)>) -> Loss {
        let scale = 1.0 / self.rows as f32;
        let Some((targets, lambda)) = negative else {
            return Loss(self.positive_sum * scale);
        };
        assert_eq!(targets.len(), self.rows * self.cols);
        let dev = self.for_negative.device().clone();
        let y = dev.tensor_from_vec(targets.to_vec(), (self.rows, self.cols));
        let p = self.for_negative.softmax::<Axis<1>>();
        let log_q = (p.negate() + 1.0).clamp(1e-7, 2.0).ln();
        let negative_sum = (log_q * y).sum::<Rank0, _>().negate();
        Loss((self.positive_sum + negative_sum * lambda) * scale)
    }
}
