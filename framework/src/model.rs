//! The target model: the network whose uncertainty USN estimates and whose loss it reshapes
//! (SPEC §6: BC's policy, GAIL's auxiliary head, BCQ's generative model, CIL's command module).

/// What USN and the uncertainty estimators need from a target model.
pub trait TargetModel {
    /// Number of actions (the width of the output).
    fn num_actions(&self) -> usize;
    /// Whether the model has dropout layers (MC dropout needs them).
    fn has_dropout(&self) -> bool;
    /// Logits of a batch (row-major `n × |A|`), dropout off, no gradient.
    fn batch_logits(&self, states: &[f32], n: usize) -> Vec<f32>;
    /// Softmax probabilities of a batch (row-major `n × |A|`), dropout off, no gradient.
    fn probs(&self, states: &[f32], n: usize) -> Vec<f32> {
        crate::nn::softmax_rows(&self.batch_logits(states, n), self.num_actions())
    }
    /// The positive loss (SPEC §5) of every sample of a batch against `labels`, no gradient.
    fn per_sample_loss(
        &self,
        states: &[f32],
        labels: &[u32],
        kind: crate::nn::PositiveKind,
    ) -> Vec<f64> {
        let k = self.num_actions();
        let logits = self.batch_logits(states, labels.len());
        labels
            .iter()
            .zip(logits.chunks(k))
            .map(|(&a, z)| match kind {
                crate::nn::PositiveKind::Ce => crate::loss::positive::cross_entropy(z, a),
                crate::nn::PositiveKind::Gce { q } => {
                    crate::loss::positive::generalized_cross_entropy(z, a, f64::from(q))
                }
            })
            .collect()
    }
    /// One stochastic forward pass with dropout active (for MC dropout), no gradient.
    fn stochastic_probs(&self, states: &[f32], n: usize) -> Vec<f32>;
}
