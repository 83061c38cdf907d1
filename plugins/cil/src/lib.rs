//! # usn-cil — conditional imitation learning as a usn learner plugin
//!
//! CIL (Codevilla et al. 2018) with the paper's command-correction module (§6, Fig. 22 b;
//! method §6): an image module and a measurement module give the joint features `J`; one action
//! branch per command predicts steer and acceleration; the branch is switched by the corrected
//! command `ĉ = argmax C_ω(J)`, where `C_ω` — the **target model** — is trained on the
//! (noisy) commands with the recipe's loss: CE gives CIL-CE, GCE CIL-GCE, USN CIL-USN, with
//! any estimator and selection rule. The trial's scores ([`learner::COMMAND_ACCURACY`],
//! [`learner::ACTION_ERROR`]) are measured on the held-out end of the data against the true
//! commands. [`params::CilParams`] lists the hyper-parameters and which defaults are the
//! paper's.

pub mod learner;
pub mod model;
pub mod params;

use params::CilParams;
use usn_core::learner::{LabelKind, Learner, LearnerPlugin, Needs, TrainContext, Trained};
use usn_core::params::{params_from_table, ParamError};

/// The registered plugin (`learner = "cil"`).
#[derive(Debug, Clone, Copy, Default)]
pub struct CilPlugin;

impl LearnerPlugin for CilPlugin {
    fn name(&self) -> &str {
        "cil"
    }

    fn summary(&self) -> &str {
        "conditional imitation (CIL-CE/GCE/USN): image + measurement modules, one action branch per command switched by argmax C_ω; target model = the command-correction module C_ω; scores command_accuracy, action_error"
    }

    fn build(&self, params: &toml::Table) -> Result<Box<dyn Learner>, ParamError> {
        let p: CilParams = params_from_table(params)?;
        p.check()?;
        Ok(Box::new(CilLearner { params: p }))
    }
}

/// A configured CIL learner.
#[derive(Debug, Clone, PartialEq)]
pub struct CilLearner {
    params: CilParams,
}

impl CilLearner {
    /// A learner with checked parameters.
    pub fn new(params: CilParams) -> Result<Self, ParamError> {
        params.check()?;
        Ok(Self { params })
    }

    /// The parameters.
    pub fn params(&self) -> &CilParams {
        &self.params
    }
}

impl Learner for CilLearner {
    fn needs(&self) -> Needs {
        let mut side_columns = self.params.measurements.clone();
        side_columns.extend(self.params.actions.iter().cloned());
        Needs {
            environment: false,
            transitions: false,
            side_columns,
            labels: Some(LabelKind::Command),
        }
    }

    fn target_has_dropout(&self) -> bool {
        self.params.dropout > 0.0
    }

    fn metrics(&self) -> Vec<String> {
        vec![
            learner::COMMAND_ACCURACY.to_string(),
            learner::ACTION_ERROR.to_string(),
        ]
    }

    fn uses_loss_session(&self) -> bool {
        true
    }

    fn train(&self, ctx: &TrainContext<'_>) -> anyhow::Result<Trained> {
        learner::train(&self.params, ctx)
    }
}

#[cfg(test)]
mod tests;
