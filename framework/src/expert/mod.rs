//! Policies and experts. An expert is any [`Policy`] that produces the demonstrations.

pub mod cartpole_heuristic;

pub use cartpole_heuristic::CartPoleHeuristic;

/// Maps an observation to a discrete action (greedy; deterministic).
pub trait Policy: Send {
    /// The action to take in `observation`.
    fn act(&mut self, observation: &[f32]) -> u32;
}
