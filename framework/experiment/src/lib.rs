//! # usn-experiment — the experiment machinery of usn
//!
//! Everything that turns a TOML recipe into numbers a paper can cite, on top of the core
//! crate `usn-core` (traits, data, networks, noise models, estimators, losses, learners'
//! contract). Learner plugins never depend on this crate.
//!
//! Where things live:
//! - [`recipe`]: TOML recipes, parsed and validated before any work.
//! - [`runner`]: trials, parallel execution, `trials.jsonl`, resume.
//! - [`record`]: what one trial records (one line of `trials.jsonl`).
//! - [`report`]: tables, significance tests and SVG figures from trial records.
//! - [`study`]: the correlation study of the estimators (method §8).
//! - [`stats`]: one-way ANOVA, Tukey's HSD, Spearman correlation and their distributions (method §7).
//! - [`files`]: atomic writes and the output folder's lock.
//! - [`plot`]: drawing helpers shared by the report's and the study's figures.

pub mod files;
pub mod plot;
pub mod recipe;
pub mod record;
pub mod report;
pub mod runner;
pub mod stats;
pub mod study;
