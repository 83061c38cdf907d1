//! # usn-framework — the core of usn
//!
//! Imitation learning from demonstrations whose discrete action labels are noisy, and the
//! USN method that makes a learner robust to that noise (`../shared/SPEC.md`).
//!
//! Where things live:
//! - [`mod@env`]: the [`env::Env`] trait and the native environments (CartPole-v1,
//!   Acrobot-v1, MountainCar-v0).
//! - [`expert`]: the [`expert::Policy`] trait, heuristic experts and the DQN expert.
//! - [`demos`]: [`demos::Demonstrations`] (SPEC §1), collection, `.npy` storage, the cache.
//! - [`noise`]: the [`noise::NoiseModel`] trait and the built-in noise models (SPEC §2).
//! - [`uncertainty`]: the [`uncertainty::UncertaintyEstimator`] trait and ECE, entropy,
//!   MaxProb, MC dropout (SPEC §3).
//! - [`loss`]: CE, GCE and the USN loss (SPEC §4–§5).
//! - [`nn`]: the only module that names the tensor backend (dfdx): the network (MLP, optional
//!   convolutional torso), Adam, save/load.
//! - [`model`]: the [`model::TargetModel`] trait (the network USN inspects).
//! - [`learner`]: the [`learner::Learner`] trait that learner plugins implement.
//! - [`registry`]: where plugins register by name and recipes look names up.
//! - [`recipe`]: TOML recipes, parsed and validated before any work.
//! - [`runner`]: trials, parallel execution, `trials.jsonl`, resume.
//! - [`report`]: tables, significance tests and SVG figures from trial records.
//! - [`study`]: the correlation study of the estimators (SPEC §8).
//! - [`rng`]: how every seed is derived from the recipe seed and trial coordinates.
//! - [`stats`]: one-way ANOVA, Tukey's HSD, Spearman correlation and their distributions (SPEC §7).

pub mod demos;
pub mod env;
pub mod eval;
pub mod expert;
pub mod learner;
pub mod loss;
pub mod model;
pub mod nn;
pub mod noise;
pub mod recipe;
pub mod registry;
pub mod report;
pub mod rng;
pub mod runner;
pub mod stats;
pub mod study;
pub mod uncertainty;
