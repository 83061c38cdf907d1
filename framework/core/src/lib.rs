//! # usn-core — the core of usn
//!
//! Imitation learning from demonstrations whose discrete labels (actions, or commands) are
//! noisy, and the USN method that makes a learner robust to that noise. Every formula is in the
//! method chapter of the guide, `docs/src/method.md`; doc comments cite its sections as
//! `method §N` (e.g. `method §4.6`).
//! Learner plugins depend on this crate alone; the experiment machinery (recipes, runner,
//! reports, statistics) is `usn-experiment`.
//!
//! Where things live:
//! - [`mod@env`]: the [`env::Env`] trait and the native environments (CartPole-v1, CartPole-v0,
//!   Acrobot-v1, MountainCar-v0).
//! - [`policy`]: the [`policy::Policy`] trait (what acts in an environment).
//! - [`expert`]: heuristic experts, the DQN expert and what an expert's factory receives.
//! - [`demos`]: [`demos::Demonstrations`] (method §1), collection, `.npy` storage, the cache.
//! - [`dataset`]: the [`dataset::DatasetPlugin`] trait (demonstrations read from files, e.g.
//!   Minari datasets), the content fingerprint, the built-in `npy` dataset.
//! - [`noise`]: the [`noise::NoiseModel`] trait and the built-in noise models (method §2).
//! - [`uncertainty`]: the [`uncertainty::UncertaintyEstimator`] trait and ECE, entropy,
//!   MaxProb, MC dropout (method §3).
//! - [`loss`]: CE, GCE and the USN loss (method §4–§5).
//! - [`nn`]: the only module that names the tensor backend (dfdx): networks (MLP, optional
//!   convolutional torso), Adam, save/load.
//! - [`rl`]: value-based RL pieces shared by the DQN expert and offline learners: the replay
//!   buffer, TD targets (max, Double DQN, masked argmax), the target-network copy schedule.
//! - [`model`]: the [`model::TargetModel`] trait (the network USN inspects).
//! - [`learner`]: the [`learner::Learner`] contract that learner plugins implement.
//! - [`eval`]: evaluation of a policy by its return over fixed episode seeds.
//! - [`registry`]: where plugins register by name and recipes look names up;
//!   [`builtins`] registers the framework's own parts; [`params`] turns `params` tables into
//!   typed parameters with typed errors.
//! - [`batch`]: [`batch::Labelled`], the one view of labelled states every part shares.
//! - [`obs`]: observation storage: [`obs::Observations`] (rows held as `f32`, or as bytes
//!   `k` for frames whose values are exactly `k / 255`) and its view [`obs::ObsSlice`].
//! - [`rng`]: how every seed is derived from the recipe seed and trial coordinates.
//! - [`files`]: reading files from outside (only regular files, never more than a limit);
//!   [`text`]: outside text made safe to print.

pub mod batch;
pub mod builtins;
pub mod dataset;
pub mod demos;
pub mod env;
pub mod eval;
pub mod expert;
pub mod files;
pub mod learner;
pub mod loss;
pub mod model;
pub mod nn;
pub mod noise;
pub mod obs;
pub mod params;
pub mod policy;
pub mod registry;
pub mod rl;
pub mod rng;
pub mod text;
pub mod uncertainty;
