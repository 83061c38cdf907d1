//! The target model: the network whose uncertainty USN estimates and whose loss it reshapes
//! (SPEC §6: BC's policy, GAIL's auxiliary head, BCQ's generative model, CIL's command module).

/// What USN and the uncertainty estimators need from a target model.
pub trait TargetModel {
    /// Number of actions (the width of the output).
    fn num_actions(&self) -> usize;
    /// Whether the model has dropout layers (MC dropout needs them).
    fn has_dropout(&self) -> bool;
    /// Softmax probabilities of a batch (row-major `n × |A|`), dropout off, no gradient.
    fn probs(&self, states: &[f32], n: usize) -> Vec<f32>;
    /// One stochastic forward pass with dropout active (for MC dropout), no gradient.
    fn stochastic_probs(&self, states: &[f32], n: usize) -> Vec<f32>;
}
