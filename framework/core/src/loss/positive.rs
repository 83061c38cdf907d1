//! Reference (plain `f64`) positive losses per sample, method §5 (`exp`, `ln`, `powf` as
//! [`crate::nn::arith`]'s, so portable in portable arithmetic). The training path computes
//! the same quantities on tensors in [`crate::nn::LossGraph`]; tests hold the two together.

use crate::model::TargetModel;
use crate::nn::arith::{exp, ln, powf};
use crate::nn::PositiveKind;

/// The positive loss `kind` (method §5) of every sample of a batch of `model` against `labels`,
/// dropout off, no gradient (what the correlation study measures, method §8).
pub fn per_sample(
    model: &dyn TargetModel,
    states: &[f32],
    labels: &[u32],
    kind: PositiveKind,
) -> Vec<f64> {
    let k = model.num_actions();
    let logits = model.batch_logits(states, labels.len());
    labels
        .iter()
        .zip(logits.chunks(k))
        .map(|(&a, z)| match kind {
            PositiveKind::Ce => cross_entropy(z, a),
            PositiveKind::Gce { q } => generalized_cross_entropy(z, a, f64::from(q)),
        })
        .collect()
}

/// Softmax cross-entropy `−ln softmax(z)_a` of one row of logits.
pub fn cross_entropy(logits: &[f32], label: u32) -> f64 {
    let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max) as f64;
    let sum: f64 = logits.iter().map(|&z| exp(f64::from(z) - max)).sum();
    let lse = max + ln(sum);
    lse - f64::from(logits[label as usize])
}

/// Generalised cross-entropy `(1 − p_a^q)/q` (Zhang & Sabuncu 2018; the paper's eq. 9
/// prints `(1 − p_a)^q/q`, a typo) of one row of logits.
pub fn generalized_cross_entropy(logits: &[f32], label: u32, q: f64) -> f64 {
    let p = exp(-cross_entropy(logits, label));
    (1.0 - powf(p, q)) / q
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_answers() {
        // logits [1, 2, 3]: ln(e + e² + e³) = 3.40760596…
        assert!((cross_entropy(&[1.0, 2.0, 3.0], 2) - 0.407_605_96).abs() < 1e-7);
        assert!((cross_entropy(&[1.0, 2.0, 3.0], 0) - 2.407_605_96).abs() < 1e-7);
        // p_a = 0.5 (two equal logits), q = 0.7: (1 − 0.5^0.7)/0.7 = 0.549 182 6…
        let want = (1.0 - 0.5f64.powf(0.7)) / 0.7;
        assert!((generalized_cross_entropy(&[0.3, 0.3], 1, 0.7) - want).abs() < 1e-12);
        assert!((want - 0.549_182_6).abs() < 1e-6);
        // q → 1 is MAE-like: 1 − p_a.
        assert!((generalized_cross_entropy(&[0.0, 0.0, 0.0, 0.0], 1, 1.0) - 0.75).abs() < 1e-12);
    }

    #[test]
    fn per_sample_loss_matches_the_training_loss() {
        use crate::nn::{LossGraph, Network};
        let mlp = Network::new(&[3, 6, 4], 0.0, 2);
        let states: Vec<f32> = (0..15).map(|i| (i as f32 * 0.7).cos()).collect();
        let labels = [0, 3, 1, 2, 2];
        for kind in [PositiveKind::Ce, PositiveKind::Gce { q: 0.7 }] {
            let graph = LossGraph::new(mlp.forward_taped(&states, 5, false), &labels, kind);
            let reference = per_sample(&mlp, &states, &labels, kind);
            for (a, b) in graph.per_sample_positive().iter().zip(&reference) {
                assert!((f64::from(*a) - b).abs() < 1e-5, "{kind:?}: {a} vs {b}");
            }
        }
        let p = mlp.probs(&states, 5);
        assert!(p
            .chunks(4)
            .all(|r| (r.iter().sum::<f32>() - 1.0).abs() < 1e-5));
    }
}
