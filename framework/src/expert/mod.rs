//! Policies and experts. An expert is any [`Policy`] that produces the demonstrations.

pub mod acrobot_heuristic;
pub mod cartpole_heuristic;
pub mod dqn;
pub mod mountain_car_heuristic;

pub use acrobot_heuristic::AcrobotHeuristic;
pub use cartpole_heuristic::CartPoleHeuristic;
pub use mountain_car_heuristic::MountainCarHeuristic;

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
