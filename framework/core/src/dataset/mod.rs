//! Datasets: demonstrations read from files instead of collected from an expert
//! (`[demonstrations] dataset = "<name>"` in a recipe, or the shorthand `minari = "<id>"`).
//!
//! A dataset is a plugin ([`DatasetPlugin`], registered with
//! [`crate::registry::Registry::register_dataset`]). When a recipe is validated the plugin
//! checks its `params` and **describes** the set cheaply ([`DatasetPlugin::describe`]: the
//! state shape, the label classes and their kind, side columns, whether it has transitions,
//! and the files it reads), without loading it; validation matches that description against
//! the recipe's environment and every learner's [`crate::learner::Needs`]. The set is
//! **loaded** ([`DatasetPlugin::load`]) only when the demonstrations are not cached; the cache
//! key holds the dataset's name, its params and a content fingerprint of its files
//! ([`fingerprint`]), so an edited file is read again and an unchanged one never is.
//!
//! [`NpyDataset`] (`dataset = "npy"`) is the built-in example: a folder written by
//! [`crate::demos::Demonstrations::save`].

pub mod fingerprint;
mod npy;

pub use npy::NpyDataset;

use crate::demos::Demonstrations;
use crate::learner::{LabelKind, Offer};
use crate::params::ParamError;
use std::path::{Path, PathBuf};

/// What a dataset plugin's [`describe`](DatasetPlugin::describe) and
/// [`load`](DatasetPlugin::load) receive besides their `params`.
#[derive(Debug, Clone, Copy)]
pub struct DatasetContext<'a> {
    /// The folder of the recipe file: a relative path in `params` is relative to it.
    pub base_dir: &'a Path,
    /// The recipe's `[demonstrations] seed` (default 0), for plugins that draw anything (a
    /// subset, a split, a generator's episodes); part of the cache key.
    pub seed: u64,
    /// The recipe's `experiment.cache_dir` (a plugin may keep converted data under a folder of
    /// its own there).
    pub cache_dir: &'a Path,
}

impl DatasetContext<'_> {
    /// `path` as the plugin should open it: absolute paths as they are, a leading `~/` from
    /// `$HOME`, anything else relative to the recipe's folder.
    pub fn resolve(&self, path: &str) -> PathBuf {
        if let (Some(rest), Some(home)) = (path.strip_prefix("~/"), std::env::var_os("HOME")) {
            return PathBuf::from(home).join(rest);
        }
        let p = Path::new(path);
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            self.base_dir.join(p)
        }
    }
}

/// What a dataset offers, as [`DatasetPlugin::describe`] finds it without loading the set.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DatasetInfo {
    /// The state's shape (`[d]` for vectors, `[c, h, w]` for images).
    pub state_shape: Vec<usize>,
    /// Number of label classes (actions, or commands).
    pub num_classes: usize,
    /// What the labels are.
    pub labels: LabelKind,
    /// Names of the side columns.
    pub side_columns: Vec<String>,
    /// Whether it has transitions (next states and termination flags) a learner can use.
    pub transitions: bool,
    /// The environment the data was recorded in, when the set says (`CartPole-v1`); a
    /// recipe's `[env] id` is not required to match it (a native twin of a gymnasium id may
    /// be used), only its state and action sizes are.
    pub env_id: Option<String>,
    /// Every file the set is read from: their content is fingerprinted for the cache key
    /// (none for a generator).
    pub files: Vec<PathBuf>,
    /// Where the data comes from, in a few words for the report (`the Minari dataset
    /// cartpole/test-v0 at /data/...`).
    pub source: String,
}

impl DatasetInfo {
    /// Length of a state (the product of the shape).
    pub fn state_dim(&self) -> usize {
        self.state_shape.iter().product()
    }

    /// What it offers a learner (`environment`: whether the recipe has one).
    pub fn offer(&self, environment: bool) -> Offer {
        Offer {
            environment,
            transitions: self.transitions,
            side_columns: self.side_columns.clone(),
            labels: self.labels,
        }
    }

    /// Fail unless `demos` is what this description promised (a plugin's `load` that does
    /// not match its own `describe` would train on something validation never checked).
    pub fn check_loaded(&self, demos: &Demonstrations) -> anyhow::Result<()> {
        let m = &demos.meta;
        let promised = (
            self.state_shape.clone(),
            self.num_classes,
            self.labels,
            &self.side_columns,
        );
        let got = (m.shape(), m.num_actions, m.labels, &m.side_columns);
        anyhow::ensure!(
            promised == got,
            "the loaded set is not what the dataset described: described (state shape, \
             classes, labels, side columns) = {promised:?}, loaded {got:?}"
        );
        let n = demos.len();
        let d = m.state_dim;
        anyhow::ensure!(
            m.steps == n
                && (demos.states.len(), demos.states.dim()) == (n, d)
                && (demos.next_states.len(), demos.next_states.dim()) == (n, d)
                && demos.terminated.len() == n
                && demos.truncated.len() == n
                && demos.rewards.len() == n
                && demos.side.len() == n * m.side_columns.len(),
            "the loaded set's arrays disagree with its {n} steps of state length {d}"
        );
        anyhow::ensure!(
            demos.actions.iter().all(|&a| (a as usize) < m.num_actions),
            "a label is out of range 0..{}",
            m.num_actions
        );
        demos.check_finite()
    }
}

/// A source of demonstrations read from files (or generated), named in recipes by
/// `[demonstrations] dataset = "<name>"` with its options in `[demonstrations.params]`.
pub trait DatasetPlugin: Send + Sync {
    /// The name recipes use.
    fn name(&self) -> &str;
    /// One line for `usn list`.
    fn summary(&self) -> &str;
    /// Check `params` (unknown keys, wrong types, missing files: a [`ParamError`] naming the
    /// key, and the file where one is at fault) and describe the set **cheaply**: read its
    /// metadata, never the whole set. Runs at every validation.
    fn describe(
        &self,
        params: &toml::Table,
        ctx: &DatasetContext<'_>,
    ) -> Result<DatasetInfo, ParamError>;
    /// Read the whole set (called only when it is not cached, after a successful
    /// [`describe`](DatasetPlugin::describe) of the same `params`). Rewards, when the set has
    /// them, are for reporting the demonstrator's return only (zeros otherwise). A set without
    /// transitions (`transitions: false`) still fills every array of [`Demonstrations`] to its
    /// length (`next_states` e.g. with the states, `terminated` false, `truncated` true at the
    /// end of each recorded sequence); validation keeps it from learners that need
    /// transitions. The framework checks the result against the description
    /// ([`DatasetInfo::check_loaded`]) before caching it.
    fn load(
        &self,
        params: &toml::Table,
        ctx: &DatasetContext<'_>,
    ) -> anyhow::Result<Demonstrations>;
}
