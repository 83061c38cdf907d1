//! Reference (plain `f64`) positive losses per sample, SPEC §5. The training path computes
//! the same quantities on tensors in [`crate::nn::LossGraph`]; tests hold the two together.

/// Softmax cross-entropy `−ln softmax(z)_a` of one row of logits.
pub fn cross_entropy(logits: &[f32], label: u32) -> f64 {
    let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max) as f64;
    let lse = max
        + logits
            .iter()
            .map(|&z| (f64::from(z) - max).exp())
            .sum::<f64>()
            .ln();
    lse - f64::from(logits[label as usize])
}

/// Generalised cross-entropy `(1 − p_a^q)/q` (Zhang & Sabuncu 2018; the paper's eq. 9
/// prints `(1 − p_a)^q/q`, a typo) of one row of logits.
pub fn generalized_cross_entropy(logits: &[f32], label: u32, q: f64) -> f64 {
    let p = (-cross_entropy(logits, label)).exp();
    (1.0 - p.powf(q)) / q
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
}
