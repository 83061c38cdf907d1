//! The [`Policy`] trait: what acts in an environment (an expert, a trained learner).

/// Maps an observation to a discrete action (greedy; deterministic).
pub trait Policy: Send {
    /// The action to take in `observation`.
    fn act(&mut self, observation: &[f32]) -> u32;
    /// `π(·|observation)` for a policy that has action probabilities (a trained network:
    /// the softmax of its logits); `None` (the default) for one that only picks an action.
    fn action_probs(&mut self, _observation: &[f32]) -> Option<Vec<f32>> {
        None
    }
}
