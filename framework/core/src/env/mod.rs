//! Environments: the [`Env`] trait and the native (pure Rust) environments.
//!
//! Native environments are the embedded default: the core and the main recipes need no Python.
//! The classic-control ones share one shell, [`ClassicControl`], around their [`Dynamics`].

pub mod acrobot;
pub mod cartpole;
pub mod classic;
pub mod mountain_car;

pub use acrobot::Acrobot;
pub use cartpole::{CartPole, CartPoleV0};
pub use classic::{ClassicControl, Dynamics};
pub use mountain_car::MountainCar;

use std::sync::Arc;

/// Builds an environment from its recipe parameters.
pub type EnvFactory = Arc<dyn Fn(&toml::Table) -> anyhow::Result<Box<dyn Env>> + Send + Sync>;
/// Builds fresh instances of one environment of a recipe: its id, its `[env] params` and the
/// registered factory. Experts and online learners get one to make their own instances.
#[derive(Clone)]
pub struct EnvBuilder {
    /// The environment id (e.g. `CartPole-v1`, `gym:LunarLander-v3`).
    pub id: String,
    /// Its `[env] params`.
    pub params: toml::Table,
    /// The registered factory.
    pub factory: EnvFactory,
}

impl EnvBuilder {
    /// A fresh instance, built with [`EnvBuilder::params`].
    pub fn build(&self) -> anyhow::Result<Box<dyn Env>> {
        (self.factory)(&self.params)
    }
}

impl std::fmt::Debug for EnvBuilder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EnvBuilder")
            .field("id", &self.id)
            .field("params", &self.params)
            .finish_non_exhaustive()
    }
}

/// What one step of an environment returned (the observation is read with [`Env::observation`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutcome {
    /// Reward of this step (recorded for reporting; no learner reads it, method §1).
    pub reward: f64,
    /// The episode ended in a terminal state.
    pub terminated: bool,
    /// The episode was cut by the time limit.
    pub truncated: bool,
}

impl StepOutcome {
    /// The episode is over, for either reason.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// An episodic environment with a flat `f32` observation and a discrete action space.
pub trait Env: Send {
    /// The environment id, e.g. `CartPole-v1`.
    fn id(&self) -> &str;
    /// Length of the observation vector.
    fn observation_dim(&self) -> usize;
    /// The observation's shape, row-major (its product is [`Env::observation_dim`]):
    /// `[d]` for a vector (the default), `[channels, height, width]` for stacked frames.
    fn observation_shape(&self) -> Vec<usize> {
        vec![self.observation_dim()]
    }
    /// Number of discrete actions.
    fn num_actions(&self) -> usize;
    /// Start a new episode; the initial state is a function of `seed` alone.
    fn reset(&mut self, seed: u64) -> anyhow::Result<()>;
    /// Apply `action` (in `0..num_actions()`).
    fn step(&mut self, action: u32) -> anyhow::Result<StepOutcome>;
    /// The current observation.
    fn observation(&self) -> &[f32];
}
