//! Reinforcement learning pieces shared by the DQN expert ([`crate::expert::dqn`]), offline
//! learners that bootstrap Q-values from demonstrations (discrete BCQ) and online ones (GAIL):
//!
//! - [`ReplayBuffer`]: a uniform ring of transitions `(s, a, r, s', terminated)`, sampled
//!   with replacement from a caller's seeded generator into a [`Batch`]; filled online
//!   ([`ReplayBuffer::push_step`]) or from offline transitions with a caller's reward
//!   ([`ReplayBuffer::from_transitions`], [`ReplayBuffer::from_training_set`]);
//! - [`td_targets`]: the one-step TD target `y = r + γ·(1 − terminated)·Q_target(s', a*)`,
//!   with the bootstrap action `a*` chosen by a [`NextAction`]: the target's own max (DQN,
//!   Mnih et al. 2015), another network's argmax (Double DQN, van Hasselt et al. 2016), an
//!   argmax over allowed actions (discrete BCQ, Fujimoto et al. 2019), or given;
//! - [`TargetNetwork`]: the target network and its copy schedule (a hard copy of the online
//!   network every `every` steps);
//! - [`Icm`]: the Intrinsic Curiosity Module (Pathak et al. 2017, method §6), the reward of
//!   offline imitation learners that must not read the environment's.
//!
//! - [`ppo`]: proximal policy optimisation over [`VecEnv`], several copies of an environment
//!   stepped together (GAIL's agent, method §6).
//!
//! Only `terminated` stops bootstrapping. A transition cut by a time limit (`truncated`) is
//! stored as not terminated, so its target still bootstraps from `s'`: the episode did not
//! end in a terminal state, it was merely stopped.
//!
//! Nothing here names the tensor backend (the ICM's networks are [`crate::nn`]'s): Q-values come in as row-major slices
//! (`batch × actions`), as [`crate::nn::Network::logits`] returns them.

mod icm;
pub mod ppo;
mod replay;
mod target;
mod td;
mod vec_env;

pub use icm::{Icm, IcmConfig, IcmStep};
pub use replay::{Batch, ReplayBuffer, Transition};
pub use target::TargetNetwork;
pub use td::{masked_argmax, td_targets, NextAction};
pub use vec_env::{CopyStep, Episode, VecEnv};
