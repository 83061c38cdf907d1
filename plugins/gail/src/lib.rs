//! # usn-gail — online imitation: GAIL with PPO, GAIL-USN, RIL_CO and SAIL-soft
//!
//! The paper's online imitation learners (method §6, the paper's §5.2 and eq. 14). Each trains
//! a PPO agent ([`usn_core::rl::ppo`]; its actor first cloned from the noisy demonstrations,
//! [`bc_init`]) on a reward from a discriminator between the agent's pairs and the
//! demonstrations' ([`discriminator`]), in the recipe's environment (they declare
//! [`Needs::environment`]); the environment's reward is never read. The trained policy is
//! the greedy actor; the target model is the discriminator's auxiliary action head.
//!
//! - `learner = "gail"`: GAIL; with the recipe's loss on the auxiliary head (`loss = "usn"`)
//!   it is GAIL-USN, eq. 14; `params.aux_weight = 0` leaves the head out (plain GAIL).
//! - `learner = "ril-co"`: RIL_CO (Tangkaratt et al. 2021, [`ril_co`]).
//! - `learner = "sail-soft"`: SAIL with soft weights (Wang et al. 2021, [`sail`]).
//!
//! RIL_CO's and SAIL-soft's networks have objectives of their own: recipes give them
//! `loss = "ce"` (validation refuses another), and they have no target model.
//!
//! Hyper-parameters and their defaults are in [`params`].

pub mod bc_init;
pub mod discriminator;
pub mod learner;
pub mod params;
pub mod ril_co;
pub mod sail;

use learner::Variant;
use params::GailParams;
use usn_core::learner::{Learner, LearnerPlugin, Needs, TrainContext, Trained};
use usn_core::params::{params_from_table, ParamError};

/// The registered plugin `learner = "gail"`.
#[derive(Debug, Clone, Copy, Default)]
pub struct GailPlugin;

impl LearnerPlugin for GailPlugin {
    fn name(&self) -> &str {
        "gail"
    }

    fn summary(&self) -> &str {
        "GAIL with PPO (online; needs an environment): discriminator f_d∘h, auxiliary action head f_l∘h = the target model (loss = usn → GAIL-USN, eq. 14; aux_weight = 0 → plain GAIL), actor initialised by BC; steps, n_envs, n_steps, ppo_epochs, minibatches, lr, clip, ent_coef, vf_coef, gae_lambda, bc_epochs, disc_*, reward"
    }

    fn build(&self, params: &toml::Table) -> Result<Box<dyn Learner>, ParamError> {
        Ok(Box::new(GailLearner::new(
            params_from_table(params)?,
            Variant::Gail,
        )?))
    }
}

/// The registered plugin `learner = "ril-co"`.
#[derive(Debug, Clone, Copy, Default)]
pub struct RilCoPlugin;

impl LearnerPlugin for RilCoPlugin {
    fn name(&self) -> &str {
        "ril-co"
    }

    fn summary(&self) -> &str {
        "RIL_CO (online; needs an environment): two classifiers with the symmetric active-passive loss and co-pseudo-labelling, reward ℓ(−g₁); PPO as gail's, every gail key; loss = \"ce\""
    }

    fn build(&self, params: &toml::Table) -> Result<Box<dyn Learner>, ParamError> {
        Ok(Box::new(GailLearner::new(
            params_from_table(params)?,
            Variant::RilCo,
        )?))
    }
}

/// The registered plugin `learner = "sail-soft"`.
#[derive(Debug, Clone, Copy, Default)]
pub struct SailSoftPlugin;

impl LearnerPlugin for SailSoftPlugin {
    fn name(&self) -> &str {
        "sail-soft"
    }

    fn summary(&self) -> &str {
        "SAIL-soft (online; needs an environment): Wasserstein critic r = 5σ(f) with demonstrations weighted by σ(r − K), K scheduled (sail_warmup, sail_exponent); PPO as gail's, every gail key; loss = \"ce\""
    }

    fn build(&self, params: &toml::Table) -> Result<Box<dyn Learner>, ParamError> {
        Ok(Box::new(GailLearner::new(
            params_from_table(params)?,
            Variant::SailSoft,
        )?))
    }
}

/// A configured GAIL-family learner.
#[derive(Debug, Clone, PartialEq)]
pub struct GailLearner {
    params: GailParams,
    variant: Variant,
}

impl GailLearner {
    /// A learner of `variant` with these parameters (checked).
    pub fn new(params: GailParams, variant: Variant) -> Result<Self, ParamError> {
        params.check()?;
        Ok(Self { params, variant })
    }

    /// The checked hyper-parameters.
    pub fn params(&self) -> &GailParams {
        &self.params
    }

    /// Train, returning the networks and the per-iteration metrics.
    pub fn train_networks(&self, ctx: &TrainContext<'_>) -> anyhow::Result<learner::GailOutcome> {
        learner::train(&self.params, self.variant, ctx)
    }
}

impl Learner for GailLearner {
    fn needs(&self) -> Needs {
        Needs {
            environment: true,
            labels: Some(usn_core::learner::LabelKind::Action),
            ..Needs::default()
        }
    }

    fn target_has_dropout(&self) -> bool {
        self.params.disc_dropout > 0.0
    }

    fn dropout_key(&self) -> &'static str {
        "disc_dropout"
    }

    fn uses_loss_session(&self) -> bool {
        self.variant.trains_with_loss()
    }

    fn trains_with_loss(&self) -> bool {
        self.variant.trains_with_loss()
    }

    fn train(&self, ctx: &TrainContext<'_>) -> anyhow::Result<Trained> {
        let out = self.train_networks(ctx)?;
        let target: Option<Box<dyn usn_core::model::TargetModel>> =
            if self.variant.trains_with_loss() {
                Some(Box::new(out.discriminator.into_auxiliary()))
            } else {
                None
            };
        Ok(Trained {
            policy: Some(out.model.actor.greedy_policy()),
            target,
            epochs: out.epochs,
            ..Trained::default()
        })
    }
}
