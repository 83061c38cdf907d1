//! The hyper-parameters of `learner = "bcq"` and `learner = "uwac"` (a method's `params`
//! table), their defaults and their checked ranges.
//!
//! Defaults are tianshou's discrete-BCQ CartPole settings (method §6: `τ = 0.3`, imitation-logits
//! penalty `1e-2`, `γ = 0.99`, lr 3e-4, batch 64, hidden `[64, 64]`, the target copied every
//! 320 updates — tianshou's policy default of 8000 is for Atari-length runs, set
//! `target_update = 8000` there) and its ICM's (reward scale 0.01, forward weight 0.2).

use serde::Deserialize;
use usn_core::nn::TorsoKind;
use usn_core::params::{check, ParamError};
use usn_core::rl::IcmConfig;

/// The most `updates` a recipe may ask for.
pub const MAX_UPDATES: usize = 100_000_000;
/// The largest `batch_size` a recipe may ask for.
pub const MAX_BATCH_SIZE: usize = 1_000_000;
/// The most `uwac_passes` (dropout forward passes of the target network per update).
pub const MAX_UWAC_PASSES: usize = 1_000;

/// Discrete BCQ's hyper-parameters (every key optional). Also the first part of UWAC's.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BcqParams {
    /// Gradient steps (default 10 000: tianshou's CartPole test runs 5 epochs of 2000).
    #[serde(default = "default_updates")]
    pub updates: usize,
    /// Transitions per gradient step, sampled uniformly with replacement (default 64).
    #[serde(default = "default_batch")]
    pub batch_size: usize,
    /// `auto` (default), `mlp` or `nature-cnn`: the torso of the Q-network, of `G` and of the
    /// ICM's feature net.
    #[serde(default)]
    pub torso: TorsoKind,
    /// Hidden widths of the Q-network and of `G` (default `[64, 64]`; `[512]` after the
    /// Nature-DQN torso).
    #[serde(default)]
    pub hidden: Option<Vec<usize>>,
    /// Dropout after each hidden layer of `G`, the target model, in `[0, 1)` (default 0; MC
    /// dropout needs > 0).
    #[serde(default)]
    pub dropout: f32,
    /// Dropout after each hidden layer of the Q-network, in `[0, 1)` (default 0 for BCQ;
    /// UWAC's default is 0.1 and it needs > 0).
    #[serde(default)]
    pub q_dropout: Option<f32>,
    /// Adam's learning rate for the Q-network and `G` (one optimiser, as tianshou).
    #[serde(default = "default_lr")]
    pub lr: f64,
    /// Discount factor in `[0, 1]`.
    #[serde(default = "default_gamma")]
    pub gamma: f64,
    /// BCQ's threshold `τ ∈ (0, 1]`: action `a` is allowed when `G(a|s)/max G ≥ τ`.
    #[serde(default = "default_tau")]
    pub tau: f64,
    /// The target Q-network is copied every this many updates.
    #[serde(default = "default_target_update")]
    pub target_update: usize,
    /// Weight of the imitation-logits penalty `mean(z²)` in `G`'s loss (≥ 0).
    #[serde(default = "default_penalty")]
    pub imitation_penalty: f64,
    /// Updates per logged interval (one "epoch" record; default 1000).
    #[serde(default = "default_log_every")]
    pub log_every: usize,
    /// Hidden widths of the ICM's feature net (default `[64]`).
    #[serde(default = "default_icm_hidden")]
    pub icm_feature_hidden: Vec<usize>,
    /// Width of the ICM's features `φ(s)` (default 64).
    #[serde(default = "default_icm_dim")]
    pub icm_feature_dim: usize,
    /// Hidden widths of the ICM's forward and inverse models (default `[64]`).
    #[serde(default = "default_icm_hidden")]
    pub icm_model_hidden: Vec<usize>,
    /// The ICM's learning rate (default 3e-4).
    #[serde(default = "default_lr")]
    pub icm_lr: f64,
    /// The intrinsic reward is `icm_reward_scale · e` (default 0.01).
    #[serde(default = "default_reward_scale")]
    pub icm_reward_scale: f64,
    /// `β`, the forward error's weight in the ICM loss, in `[0, 1]` (default 0.2).
    #[serde(default = "default_forward_weight")]
    pub icm_forward_weight: f64,
}

/// UWAC's keys on top of [`BcqParams`].
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UwacParams {
    /// Every BCQ key.
    #[serde(flatten)]
    pub bcq: BcqParams,
    /// `β` of the weight `β / Var[Q_target]` (> 0).
    #[serde(default = "default_uwac_beta")]
    pub uwac_beta: f64,
    /// Dropout forward passes `T` of the target network per update (2 to 1000, default 10).
    #[serde(default = "default_uwac_passes")]
    pub uwac_passes: usize,
    /// `[low, high]` the weights are clipped to (default `[0, 1.5]`).
    #[serde(default = "default_uwac_clip")]
    pub uwac_clip: [f64; 2],
}

fn default_updates() -> usize {
    10_000
}
fn default_batch() -> usize {
    64
}
fn default_lr() -> f64 {
    3e-4
}
fn default_gamma() -> f64 {
    0.99
}
fn default_tau() -> f64 {
    0.3
}
fn default_target_update() -> usize {
    320
}
fn default_penalty() -> f64 {
    1e-2
}
fn default_log_every() -> usize {
    1000
}
fn default_icm_hidden() -> Vec<usize> {
    vec![64]
}
fn default_icm_dim() -> usize {
    64
}
fn default_reward_scale() -> f64 {
    0.01
}
fn default_forward_weight() -> f64 {
    0.2
}
fn default_uwac_beta() -> f64 {
    1e-3
}
fn default_uwac_passes() -> usize {
    10
}
fn default_uwac_clip() -> [f64; 2] {
    [0.0, 1.5]
}

impl Default for BcqParams {
    fn default() -> Self {
        usn_core::params::params_from_table(&toml::Table::new()).expect("the defaults")
    }
}

impl Default for UwacParams {
    fn default() -> Self {
        usn_core::params::params_from_table(&toml::Table::new()).expect("the defaults")
    }
}

impl BcqParams {
    /// Check every value (the error names the key).
    pub fn check(&self) -> Result<(), ParamError> {
        check::count("updates", self.updates, MAX_UPDATES)?;
        check::count("batch_size", self.batch_size, MAX_BATCH_SIZE)?;
        check::count("target_update", self.target_update, MAX_UPDATES)?;
        check::count("log_every", self.log_every, MAX_UPDATES)?;
        if let Some(h) = &self.hidden {
            check::widths("hidden", h, false)?;
        }
        check::dropout("dropout", self.dropout)?;
        if let Some(p) = self.q_dropout {
            check::dropout("q_dropout", p)?;
        }
        check::positive_finite("lr", self.lr)?;
        check::positive_finite("icm_lr", self.icm_lr)?;
        check::in_unit("gamma", self.gamma, "a discount factor")?;
        if !(self.tau > 0.0 && self.tau <= 1.0) {
            return Err(ParamError::param(
                "tau",
                format!(
                    "`tau` must be in (0, 1] (BCQ allows the actions with G(a|s)/max G ≥ τ), got {}",
                    self.tau
                ),
            ));
        }
        if !(self.imitation_penalty >= 0.0 && self.imitation_penalty.is_finite()) {
            return Err(ParamError::param(
                "imitation_penalty",
                format!(
                    "`imitation_penalty` must be ≥ 0, got {}",
                    self.imitation_penalty
                ),
            ));
        }
        check::widths("icm_feature_hidden", &self.icm_feature_hidden, true)?;
        check::widths("icm_model_hidden", &self.icm_model_hidden, true)?;
        check::count("icm_feature_dim", self.icm_feature_dim, 1 << 14)?;
        check::positive_finite("icm_reward_scale", self.icm_reward_scale)?;
        check::in_unit(
            "icm_forward_weight",
            self.icm_forward_weight,
            "β weighs the forward error against the inverse model's CE",
        )?;
        Ok(())
    }

    /// The Q-network's and `G`'s hidden widths for observations of `shape`.
    pub fn hidden_for(&self, shape: &[usize]) -> Vec<usize> {
        self.hidden.clone().unwrap_or_else(|| {
            if self.torso.is_cnn(shape) {
                vec![512]
            } else {
                vec![64, 64]
            }
        })
    }

    /// The ICM's configuration.
    pub fn icm(&self) -> IcmConfig {
        IcmConfig {
            torso: self.torso,
            feature_hidden: self.icm_feature_hidden.clone(),
            feature_dim: self.icm_feature_dim,
            model_hidden: self.icm_model_hidden.clone(),
            reward_scale: self.icm_reward_scale as f32,
            forward_weight: self.icm_forward_weight as f32,
            lr: self.icm_lr as f32,
        }
    }
}

impl UwacParams {
    /// Check every value (the error names the key). UWAC needs dropout in the Q-network.
    pub fn check(&self) -> Result<(), ParamError> {
        self.bcq.check()?;
        if self.bcq.q_dropout == Some(0.0) {
            return Err(ParamError::param(
                "q_dropout",
                "UWAC estimates Var[Q_target] by MC dropout: `q_dropout` must be in (0, 1) \
                 (default 0.1), got 0",
            ));
        }
        check::positive_finite("uwac_beta", self.uwac_beta)?;
        if !(2..=MAX_UWAC_PASSES).contains(&self.uwac_passes) {
            return Err(ParamError::param(
                "uwac_passes",
                format!(
                    "`uwac_passes` must be in [2, {MAX_UWAC_PASSES}] (a variance needs two \
                     passes), got {}",
                    self.uwac_passes
                ),
            ));
        }
        let [lo, hi] = self.uwac_clip;
        if !(lo >= 0.0 && lo < hi && hi.is_finite()) {
            return Err(ParamError::param(
                "uwac_clip",
                format!("`uwac_clip` must be [low, high] with 0 ≤ low < high, got [{lo}, {hi}]"),
            ));
        }
        Ok(())
    }
}
