//! # usn-bcq — offline imitation by discrete BCQ with an ICM reward, and UWAC
//!
//! The paper's offline imitation learners (method §6, the paper's §5.3 and Algorithm 5):
//!
//! - `learner = "bcq"`: discrete BCQ (Fujimoto, Conti, Ghavamzadeh & Pineau 2019) whose
//!   reward is the Intrinsic Curiosity Module's (Pathak et al. 2017), never the environment's.
//!   Its networks: a Q-network, its target copy, the generative model `G(a|s)` — the **target
//!   model** USN trains (`usn study` inspects it) — and the ICM. With the recipe's loss on `G`
//!   it is the paper's BCQ_ICM (CE), BCQ_ICM-GCE (GCE) or BCQ_ICM-USN (USN, any estimator).
//! - `learner = "uwac"`: the same learner whose Bellman errors are weighted by UWAC's
//!   `β / Var[Q_target]` (Wu et al. 2021), the variance from MC dropout in the Q-network —
//!   the paper's UWAC baseline (with `loss = "ce"`).
//!
//! Both need transitions (next states and termination flags), which every demonstration set
//! usn collects has; validation rejects a recipe whose data has none. The trained policy is
//! `argmax Q` over the actions `G` allows ([`policy`]); the runner evaluates it by return.
//! Hyper-parameters and their defaults (tianshou's) are in [`params`].

pub mod learner;
pub mod params;
pub mod policy;
pub mod uwac;

use learner::UwacSettings;
use params::{BcqParams, UwacParams};
use usn_core::learner::{Learner, LearnerPlugin, Needs, TrainContext, Trained};
use usn_core::params::{params_from_table, ParamError};

/// UWAC's Q-network dropout when the recipe does not set `q_dropout`.
pub const UWAC_DEFAULT_Q_DROPOUT: f32 = 0.1;

/// The registered plugin `learner = "bcq"`.
#[derive(Debug, Clone, Copy, Default)]
pub struct BcqPlugin;

/// The registered plugin `learner = "uwac"`.
#[derive(Debug, Clone, Copy, Default)]
pub struct UwacPlugin;

impl LearnerPlugin for BcqPlugin {
    fn name(&self) -> &str {
        "bcq"
    }

    fn summary(&self) -> &str {
        "discrete BCQ with an ICM intrinsic reward (offline; needs transitions): Q-net, target Q-net, G(a|s) = the target model (CE/GCE/USN → BCQ_ICM, BCQ_ICM-GCE, BCQ_ICM-USN); updates, batch_size, hidden, lr, gamma, tau, target_update, icm_*"
    }

    fn build(&self, params: &toml::Table) -> Result<Box<dyn Learner>, ParamError> {
        Ok(Box::new(BcqLearner::bcq(params_from_table(params)?)?))
    }
}

impl LearnerPlugin for UwacPlugin {
    fn name(&self) -> &str {
        "uwac"
    }

    fn summary(&self) -> &str {
        "UWAC on discrete BCQ + ICM (offline): Bellman errors weighted by clip(uwac_beta / Var[Q_target]) from MC dropout (q_dropout > 0, uwac_passes, uwac_clip); every bcq key"
    }

    fn build(&self, params: &toml::Table) -> Result<Box<dyn Learner>, ParamError> {
        Ok(Box::new(BcqLearner::uwac(params_from_table(params)?)?))
    }
}

/// A configured BCQ (or UWAC) learner.
#[derive(Debug, Clone, PartialEq)]
pub struct BcqLearner {
    params: BcqParams,
    uwac: Option<UwacSettings>,
}

impl BcqLearner {
    /// BCQ with these parameters (checked).
    pub fn bcq(params: BcqParams) -> Result<Self, ParamError> {
        params.check()?;
        Ok(Self { params, uwac: None })
    }

    /// UWAC with these parameters (checked).
    pub fn uwac(params: UwacParams) -> Result<Self, ParamError> {
        params.check()?;
        Ok(Self {
            uwac: Some(UwacSettings {
                beta: params.uwac_beta,
                passes: params.uwac_passes,
                clip: params.uwac_clip,
            }),
            params: params.bcq,
        })
    }

    /// The checked hyper-parameters.
    pub fn params(&self) -> &BcqParams {
        &self.params
    }

    /// The Q-network's dropout.
    pub fn q_dropout(&self) -> f32 {
        self.params.q_dropout.unwrap_or(if self.uwac.is_some() {
            UWAC_DEFAULT_Q_DROPOUT
        } else {
            0.0
        })
    }

    /// Train, returning the networks and the per-interval metrics.
    pub fn train_networks(&self, ctx: &TrainContext<'_>) -> anyhow::Result<learner::BcqOutcome> {
        learner::train(&self.params, self.q_dropout(), self.uwac, ctx)
    }
}

impl Learner for BcqLearner {
    fn needs(&self) -> Needs {
        Needs {
            transitions: true,
            labels: Some(usn_core::learner::LabelKind::Action),
            ..Needs::default()
        }
    }

    fn target_has_dropout(&self) -> bool {
        self.params.dropout > 0.0
    }

    fn uses_loss_session(&self) -> bool {
        true
    }

    fn train(&self, ctx: &TrainContext<'_>) -> anyhow::Result<Trained> {
        let out = self.train_networks(ctx)?;
        Ok(Trained {
            policy: Some(Box::new(out.policy(self.params.tau))),
            epochs: out.epochs,
            target: Some(Box::new(out.g)),
            ..Trained::default()
        })
    }
}
