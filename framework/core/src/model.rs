//! The target model: the network whose uncertainty USN estimates and whose loss it reshapes
//! (method §6: BC's policy, GAIL's auxiliary head, BCQ's generative model, CIL's command module).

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
    /// One stochastic forward pass with dropout active (for MC dropout), no gradient.
    fn stochastic_probs(&self, states: &[f32], n: usize) -> Vec<f32>;
}

impl TargetModel for crate::nn::Network {
    fn num_actions(&self) -> usize {
        self.output_dim()
    }

    fn has_dropout(&self) -> bool {
        self.dropout() > 0.0
    }

    fn batch_logits(&self, states: &[f32], n: usize) -> Vec<f32> {
        self.logits(states, n, false)
    }

    fn stochastic_probs(&self, states: &[f32], n: usize) -> Vec<f32> {
        crate::nn::softmax_rows(&self.logits(states, n, true), self.output_dim())
    }
}
