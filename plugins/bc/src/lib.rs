//! # usn-bc — behavioural cloning as a usn learner plugin
//!
//! BC's target model is the policy itself (method §6): an MLP over the state trained with the
//! recipe's action loss (CE, GCE or USN) by Adam, on shuffled mini-batches, and evaluated
//! greedily. The paper's setting is the default: 3 hidden layers of 32 units, Adam, 20
//! epochs. Image observations (`[c, h, w]`, e.g. Atari's 4 stacked 84 × 84 frames) get the
//! Nature-DQN convolutional torso and its 512-unit hidden layer. Hyper-parameters come from a
//! method's `params` table (see [`BcParams`]).

use rand::seq::SliceRandom;
use serde::Deserialize;
use usn_core::batch::Labelled;
use usn_core::learner::{
    EpochAccumulator, EpochMetrics, Learner, LearnerPlugin, TrainContext, Trained,
};
use usn_core::loss::LossBatch;
#[cfg(test)]
use usn_core::nn::NATURE_CNN;
use usn_core::nn::{Adam, AdamConfig, Architecture, Network, TorsoKind};
use usn_core::obs::ObsSlice;
use usn_core::params::{check_hidden_bounds, clip, params_from_table, ParamError};
use usn_core::rng::{derive_seed, derived_rng};

/// BC's hyper-parameters (a method's `params` table; every key optional).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BcParams {
    /// `auto` (default), `mlp` or `nature-cnn`.
    #[serde(default)]
    pub torso: TorsoKind,
    /// Hidden layer widths of the dense part (default `[32, 32, 32]`, the paper's MLP, or
    /// `[512]` after the Nature-DQN torso).
    #[serde(default)]
    pub hidden: Option<Vec<usize>>,
    /// Dropout probability after each hidden layer, in `[0, 1)` (default 0; MC dropout needs > 0).
    #[serde(default)]
    pub dropout: f32,
    /// Passes over the demonstrations (default 20).
    #[serde(default = "default_epochs")]
    pub epochs: usize,
    /// Mini-batch size (default 64).
    #[serde(default = "default_batch")]
    pub batch_size: usize,
    /// Adam's learning rate (default 1e-3).
    #[serde(default = "default_lr")]
    pub lr: f64,
}

/// The most `epochs` a recipe may ask for (the paper trains 20).
pub const MAX_EPOCHS: usize = 100_000;

/// The largest `batch_size` a recipe may ask for.
pub const MAX_BATCH_SIZE: usize = 1_000_000;

fn default_epochs() -> usize {
    20
}
fn default_batch() -> usize {
    64
}
fn default_lr() -> f64 {
    1e-3
}

impl Default for BcParams {
    fn default() -> Self {
        Self {
            torso: TorsoKind::Auto,
            hidden: None,
            dropout: 0.0,
            epochs: default_epochs(),
            batch_size: default_batch(),
            lr: default_lr(),
        }
    }
}

impl BcParams {
    /// Check every value is in range, counts against their upper bounds too ([`MAX_EPOCHS`],
    /// [`MAX_BATCH_SIZE`], [`usn_core::params::check_hidden_bounds`]); the message names the
    /// key.
    pub fn check(self) -> Result<BcLearner, ParamError> {
        if let Some(hidden) = &self.hidden {
            if hidden.is_empty() || hidden.contains(&0) {
                return Err(ParamError::param(
                    "hidden",
                    format!(
                        "`hidden` must list at least one layer width, each ≥ 1, got {}",
                        clip(&format!("{hidden:?}"))
                    ),
                ));
            }
            check_hidden_bounds("hidden", hidden)?;
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return Err(ParamError::param(
                "dropout",
                format!("`dropout` must be in [0, 1), got {}", self.dropout),
            ));
        }
        if self.epochs == 0 {
            return Err(ParamError::param("epochs", "`epochs` must be at least 1"));
        }
        if self.epochs > MAX_EPOCHS {
            return Err(ParamError::param(
                "epochs",
                format!("`epochs` must be at most {MAX_EPOCHS}, got {}", self.epochs),
            ));
        }
        if self.batch_size == 0 {
            return Err(ParamError::param(
                "batch_size",
                "`batch_size` must be at least 1",
            ));
        }
        if self.batch_size > MAX_BATCH_SIZE {
            return Err(ParamError::param(
                "batch_size",
                format!(
                    "`batch_size` must be at most {MAX_BATCH_SIZE}, got {}",
                    self.batch_size
                ),
            ));
        }
        if !(self.lr > 0.0 && self.lr.is_finite()) {
            return Err(ParamError::param(
                "lr",
                format!("`lr` must be > 0, got {}", self.lr),
            ));
        }
        Ok(BcLearner { params: self })
    }
}

/// The registered plugin (`learner = "bc"`).
#[derive(Debug, Clone, Copy, Default)]
pub struct BcPlugin;

impl LearnerPlugin for BcPlugin {
    fn name(&self) -> &str {
        "bc"
    }

    fn summary(&self) -> &str {
        "behavioural cloning: MLP policy (hidden, dropout; torso = auto|mlp|nature-cnn for images), Adam (lr), epochs, batch_size; target model = the policy"
    }

    fn build(&self, params: &toml::Table) -> Result<Box<dyn Learner>, ParamError> {
        Ok(Box::new(params_from_table::<BcParams>(params)?.check()?))
    }
}

/// A configured BC learner.
#[derive(Debug, Clone, PartialEq)]
pub struct BcLearner {
    params: BcParams,
}

impl BcLearner {
    /// The checked hyper-parameters.
    pub fn params(&self) -> &BcParams {
        &self.params
    }

    /// The policy network for observations of `shape` and `num_actions` actions.
    pub fn architecture(&self, shape: &[usize], num_actions: usize) -> Architecture {
        let p = &self.params;
        let hidden = p.hidden.clone().unwrap_or_else(|| {
            if p.torso.is_cnn(shape) {
                vec![512]
            } else {
                vec![32, 32, 32]
            }
        });
        Architecture::for_observations(p.torso, shape, hidden, num_actions, p.dropout)
    }

    /// Train the policy network itself (the target model), returning it with the per-epoch
    /// metrics.
    pub fn train_network(
        &self,
        ctx: &TrainContext<'_>,
    ) -> anyhow::Result<(Network, Vec<EpochMetrics>)> {
        let (data, loss, seed) = (ctx.data, ctx.loss, ctx.seed);
        anyhow::ensure!(!data.is_empty(), "BC: no demonstrations to train on");
        let p = &self.params;
        let arch = self.architecture(data.state_shape, data.samples.num_classes);
        let mut model = Network::build(&arch, derive_seed(seed, &["bc", "model"]))
            .map_err(|e| anyhow::anyhow!("BC (torso = {:?}): {e}", p.torso))?;
        let mut adam = Adam::new(
            &model,
            AdamConfig {
                lr: p.lr as f32,
                ..AdamConfig::default()
            },
        );
        let mut shuffle = derived_rng(seed, &["bc", "shuffle"]);
        let mut loss_rng = derived_rng(seed, &["bc", "loss"]);
        let mut session = loss.session(data);
        let d = data.samples.state_dim();
        let mut order: Vec<usize> = (0..data.len()).collect();
        let (mut states, mut labels, mut clean) = (Vec::new(), Vec::new(), Vec::new());
        let mut epochs = Vec::new();
        for epoch in 1..=p.epochs {
            order.shuffle(&mut shuffle);
            session.start_epoch(epoch, &model);
            let mut acc = EpochAccumulator::default();
            for chunk in order.chunks(p.batch_size) {
                data.samples.states.gather(chunk, &mut states);
                labels.clear();
                clean.clear();
                for &i in chunk {
                    labels.push(data.samples.labels[i]);
                    if let Some(c) = data.clean_labels {
                        clean.push(c[i]);
                    }
                }
                let logits = model.forward_taped(&states, chunk.len(), true);
                let batch = LossBatch {
                    samples: Labelled {
                        states: ObsSlice::f32(&states, d),
                        labels: &labels,
                        num_classes: data.samples.num_classes,
                    },
                    clean_labels: data.clean_labels.map(|_| clean.as_slice()),
                };
                let (value, diag) = session.batch_loss(logits, &batch, &model, &mut loss_rng);
                anyhow::ensure!(
                    diag.loss.is_finite(),
                    "BC: the loss became {} in epoch {epoch}",
                    diag.loss
                );
                let grads = value.backward();
                adam.step(&mut model, &grads);
                acc.add(&diag);
            }
            epochs.push(acc.finish(epoch));
            ctx.progress.update(epoch as u64, p.epochs as u64);
        }
        Ok((model, epochs))
    }
}

impl Learner for BcLearner {
    fn target_has_dropout(&self) -> bool {
        self.params.dropout > 0.0
    }

    fn uses_loss_session(&self) -> bool {
        true
    }

    fn train(&self, ctx: &TrainContext<'_>) -> anyhow::Result<Trained> {
        let (model, epochs) = self.train_network(ctx)?;
        Ok(Trained {
            policy: Some(model.greedy_policy()),
            target: Some(Box::new(model)),
            epochs,
            ..Trained::default()
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn params_are_checked_with_the_key_named() {
        let table = |s: &str| s.parse::<toml::Table>().unwrap();
        assert!(BcPlugin.build(&table("")).is_ok());
        let err = BcPlugin.build(&table("hiden = [8]")).err().unwrap().message;
        assert!(err.contains("unknown field `hiden`"), "{err}");
        let err = BcPlugin
            .build(&table("epochs = \"many\""))
            .err()
            .unwrap()
            .message;
        assert!(err.contains("invalid type"), "{err}");
        let err = BcPlugin
            .build(&table("dropout = 1.0"))
            .err()
            .unwrap()
            .message;
        assert!(err.contains("`dropout` must be in [0, 1)"), "{err}");
        let key = BcPlugin.build(&table("dropout = 1.0")).err().unwrap().key;
        assert_eq!(key.to_string(), "params.dropout");
        assert!(BcPlugin.build(&table("hidden = []")).is_err());
        let key = |t: &str| BcPlugin.build(&table(t)).err().unwrap().key.to_string();
        assert_eq!(key("epochs = 100001"), "params.epochs");
        assert_eq!(key("batch_size = 1000001"), "params.batch_size");
        assert_eq!(key("hidden = [16385]"), "params.hidden");
        assert_eq!(key("epochs = \"many\""), "params.epochs");
        assert!(BcPlugin
            .build(&table(
                "epochs = 100000\nbatch_size = 1000000\nhidden = [16384, 16384]"
            ))
            .is_ok());
        assert!(BcPlugin.build(&table("lr = 0.0")).is_err());
        let mlp: BcParams = params_from_table(&table("torso = \"mlp\"")).unwrap();
        assert_eq!(mlp.torso, TorsoKind::Mlp);
        let err = BcPlugin
            .build(&table("torso = \"resnet\""))
            .err()
            .unwrap()
            .message;
        assert!(err.contains("unknown variant `resnet`"), "{err}");
    }

    #[test]
    fn images_get_the_nature_cnn_and_vectors_the_paper_mlp() {
        let bc = BcParams::default().check().unwrap();
        let cnn = bc.architecture(&[4, 84, 84], 6);
        assert_eq!(cnn.conv, NATURE_CNN.to_vec());
        assert_eq!((cnn.hidden.as_slice(), cnn.outputs), (&[512][..], 6));
        assert_eq!(Network::build(&cnn, 0).unwrap().sizes(), &[3136, 512, 6]);
        let mlp = bc.architecture(&[8], 4);
        assert!(mlp.conv.is_empty());
        assert_eq!(mlp.hidden, vec![32, 32, 32]);
        let flat = BcParams {
            torso: TorsoKind::Mlp,
            ..BcParams::default()
        }
        .check()
        .unwrap()
        .architecture(&[2, 3, 3], 2);
        assert_eq!(flat.input_shape, vec![18]);
        let forced = BcParams {
            torso: TorsoKind::NatureCnn,
            ..BcParams::default()
        }
        .check()
        .unwrap()
        .architecture(&[8], 4);
        let err = Network::build(&forced, 0).unwrap_err();
        assert!(err.contains("needs image observations"), "{err}");
    }
}
