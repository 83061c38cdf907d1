//! Experts: any [`Policy`] that produces the demonstrations, and what an expert's factory
//! receives ([`ExpertArgs`]).

pub mod acrobot_heuristic;
pub mod cartpole_heuristic;
pub mod dqn;
pub mod mountain_car_heuristic;

pub use acrobot_heuristic::AcrobotHeuristic;
pub use cartpole_heuristic::CartPoleHeuristic;
pub use mountain_car_heuristic::MountainCarHeuristic;

use crate::env::EnvBuilder;
use crate::params::ParamError;
use crate::policy::Policy;
use std::sync::Arc;

/// Builds an expert from its context ([`ExpertArgs`]): called only when demonstrations must
/// actually be collected (a demonstration-cache miss), never while a recipe is validated. It
/// may be slow (e.g. train a DQN).
pub type ExpertFactory =
    Arc<dyn Fn(&ExpertArgs<'_>) -> anyhow::Result<Box<dyn Policy>> + Send + Sync>;
/// Checks an expert's parameters ([`ExpertArgs::params`]) without building it: called when a
/// recipe is validated, so it must be cheap (no training, no environment built). The message
/// of an `Err` is reported at the recipe key `expert.params`.
pub type ExpertCheck = Arc<dyn Fn(&ExpertArgs<'_>) -> Result<(), ParamError> + Send + Sync>;

/// What an expert's [`ExpertCheck`] and [`ExpertFactory`] receive: the recipe's environment
/// (its id, its `[env] params` and a way to build fresh instances of it), the recipe's cache
/// folder and the `[expert] params`.
#[derive(Debug, Clone, Copy)]
pub struct ExpertArgs<'a> {
    /// The recipe's environment (`env.id`, `[env] params`).
    pub env: &'a EnvBuilder,
    /// The recipe's `experiment.cache_dir`; an expert that stores anything (a trained network)
    /// keeps it under a sub-folder of its own (e.g. `<cache_dir>/experts/`).
    pub cache_dir: &'a std::path::Path,
    /// The recipe's `[expert] params`.
    pub params: &'a toml::Table,
}
