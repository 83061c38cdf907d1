//! Taking samples out of the positive term. [`crate::nn::LossGraph`] sums the positive loss
//! over the whole batch; a rule that drops its selected samples from it
//! ([`super::selection::Selection::excludes_positive`]) adds this correction, whose value is
//! `−(1/B)·Σ_{i∈S} L_pos,i` and whose gradient with respect to the logits is minus those
//! samples' positive-loss gradient: for CE `∂L_pos,i/∂z_ij = p_ij − [j = ã_i]`, for GCE
//! `(1 − p_ã^q)/q` gives `p_iã^q·(p_ij − [j = ã_i])`. It enters the graph, like the losses of
//! [`crate::nn`], as the surrogate `Σ G ⊙ z` ([`crate::nn::surrogate_loss`]) on a second handle
//! of the same logits ([`crate::nn::Logits::fork`]); the sum of the two losses then has exactly
//! the masked positive term's value and (up to `f32` rounding) gradient.

use crate::nn::{surrogate_loss, Logits, Loss, PositiveKind};

/// The correction that removes samples `rows` from the positive term of a batch with
/// probabilities `probs` (row-major `B × K`), per-sample positive losses `per_sample` and
/// labels `labels`.
pub(crate) fn positive_correction(
    logits: Logits,
    probs: &[f32],
    per_sample: &[f32],
    labels: &[u32],
    rows: &[usize],
    kind: PositiveKind,
) -> Loss {
    let (b, k) = logits.shape();
    let scale = 1.0 / b as f64;
    let mut grad = vec![0.0f32; b * k];
    let mut value = 0.0;
    for &i in rows {
        let p = &probs[i * k..(i + 1) * k];
        let a = labels[i] as usize;
        let weight = match kind {
            PositiveKind::Ce => 1.0,
            PositiveKind::Gce { q } => crate::nn::arith::powf(f64::from(p[a]), f64::from(q)),
        };
        for j in 0..k {
            let d = f64::from(p[j]) - if j == a { 1.0 } else { 0.0 };
            grad[i * k + j] = (-weight * d * scale) as f32;
        }
        value -= f64::from(per_sample[i]);
    }
    surrogate_loss(logits, grad, value * scale)
}
