//! CIL's hyper-parameters (a method's `params` table) and their checks.

use serde::Deserialize;
use usn_core::nn::ConvSpec;
use usn_core::params::{check_hidden_bounds, clip, ParamError};

/// Which command switches the action branch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Switch {
    /// The corrected command `ĉ = argmax C_ω(J)` (CIL-USN and its baselines, method §6), in
    /// training and evaluation.
    #[default]
    Corrected,
    /// The command the data gives (the noisy label in training, the true command on the
    /// held-out part): the original CIL of Codevilla et al. 2018.
    Given,
    /// No command: one action branch (a command-blind network).
    None,
}

/// CIL's hyper-parameters (every key optional). The defaults are the paper's where it gives
/// them (§6: command-correction and action modules of 3 × 256 units with ReLU and dropout,
/// Adam at 2e-4); the image module is scaled down from its 8 convolutions (Appendix A) to
/// three, for small images on a CPU.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CilParams {
    /// The image module's convolutions, `[out_channels, kernel, stride]` each (default
    /// `[[16, 5, 2], [32, 3, 2], [32, 3, 1]]`); empty: the flattened state feeds a dense
    /// layer.
    #[serde(default = "default_conv")]
    pub conv: Vec<[usize; 3]>,
    /// The image module's output width `I(i)` (a linear layer on the convolutions' features;
    /// default 128).
    #[serde(default = "default_image_features")]
    pub image_features: usize,
    /// The measurement module's hidden widths (default `[32]`).
    #[serde(default = "default_measurement_hidden")]
    pub measurement_hidden: Vec<usize>,
    /// The measurement module's output width `M(m)` (default 32).
    #[serde(default = "default_measurement_features")]
    pub measurement_features: usize,
    /// Hidden widths of each action branch `A^k` (default `[256, 256, 256]`).
    #[serde(default = "default_head")]
    pub branch_hidden: Vec<usize>,
    /// Hidden widths of the command-correction module `C_ω` (default `[256, 256, 256]`).
    #[serde(default = "default_head")]
    pub command_hidden: Vec<usize>,
    /// Dropout after each hidden layer of the branches, `C_ω` and the measurement module, in
    /// `[0, 1)` (default 0.2; the paper has dropout without its rate).
    #[serde(default = "default_dropout")]
    pub dropout: f32,
    /// `λ_a`, the weight of the acceleration error (default 1).
    #[serde(default = "default_one")]
    pub lambda_a: f64,
    /// The weight of `C_ω`'s loss in the sum the shared modules are trained on (default 1).
    #[serde(default = "default_one")]
    pub command_weight: f64,
    /// Which command switches the branch (default `corrected`).
    #[serde(default)]
    pub switch: Switch,
    /// The side columns of the measurement vector (default `["speed"]`), standardised with
    /// the training part's mean and deviation.
    #[serde(default = "default_measurements")]
    pub measurements: Vec<String>,
    /// The side columns of the action: steer, then acceleration (default
    /// `["steer", "accel"]`).
    #[serde(default = "default_actions")]
    pub actions: Vec<String>,
    /// The share of the data, at its end (cut at an episode boundary where there is one),
    /// held out for the scores (default 0.2).
    #[serde(default = "default_holdout")]
    pub holdout: f64,
    /// Passes over the training part (default 10).
    #[serde(default = "default_epochs")]
    pub epochs: usize,
    /// Mini-batch size (default 32).
    #[serde(default = "default_batch")]
    pub batch_size: usize,
    /// Adam's learning rate (default 2e-4, the paper's).
    #[serde(default = "default_lr")]
    pub lr: f64,
}

fn default_conv() -> Vec<[usize; 3]> {
    vec![[16, 5, 2], [32, 3, 2], [32, 3, 1]]
}
fn default_image_features() -> usize {
    128
}
fn default_measurement_hidden() -> Vec<usize> {
    vec![32]
}
fn default_measurement_features() -> usize {
    32
}
fn default_head() -> Vec<usize> {
    vec![256, 256, 256]
}
fn default_dropout() -> f32 {
    0.2
}
fn default_one() -> f64 {
    1.0
}
fn default_measurements() -> Vec<String> {
    vec!["speed".to_string()]
}
fn default_actions() -> Vec<String> {
    vec!["steer".to_string(), "accel".to_string()]
}
fn default_holdout() -> f64 {
    0.2
}
fn default_epochs() -> usize {
    10
}
fn default_batch() -> usize {
    32
}
fn default_lr() -> f64 {
    2e-4
}

impl Default for CilParams {
    /// The `serde` defaults above (an empty `params` table), so the two cannot drift apart.
    fn default() -> Self {
        usn_core::params::params_from_table(&toml::Table::new()).expect("the defaults")
    }
}

/// The most `epochs` a recipe may ask for.
pub const MAX_EPOCHS: usize = 100_000;
/// The largest `batch_size`.
pub const MAX_BATCH_SIZE: usize = 1_000_000;

impl CilParams {
    /// The image module's convolutions.
    pub fn conv_specs(&self) -> Vec<ConvSpec> {
        self.conv
            .iter()
            .map(|&[out_channels, kernel, stride]| ConvSpec {
                out_channels,
                kernel,
                stride,
            })
            .collect()
    }

    /// Check every value; the error names the key.
    pub fn check(&self) -> Result<(), ParamError> {
        let bad = |key: &str, msg: String| Err(ParamError::param(key, msg));
        if self.conv.len() > 16 {
            return bad(
                "conv",
                format!("`conv` lists {} layers, at most 16", self.conv.len()),
            );
        }
        if let Some(c) = self
            .conv
            .iter()
            .find(|c| c.contains(&0) || c[0] > 4096 || c[1] > 64)
        {
            return bad(
                "conv",
                format!(
                    "each convolution is [out_channels ≤ 4096, kernel ≤ 64, stride], all ≥ 1; \
                     got {}",
                    clip(&format!("{c:?}"))
                ),
            );
        }
        for (key, width) in [
            ("image_features", self.image_features),
            ("measurement_features", self.measurement_features),
        ] {
            if width == 0 || width > usn_core::params::MAX_LAYER_WIDTH {
                return bad(
                    key,
                    format!(
                        "`{key}` must be in 1..={}, got {width}",
                        usn_core::params::MAX_LAYER_WIDTH
                    ),
                );
            }
        }
        for (key, hidden, may_be_empty) in [
            ("measurement_hidden", &self.measurement_hidden, true),
            ("branch_hidden", &self.branch_hidden, false),
            ("command_hidden", &self.command_hidden, false),
        ] {
            if (hidden.is_empty() && !may_be_empty) || hidden.contains(&0) {
                return bad(
                    key,
                    format!(
                        "`{key}` must list {}layer widths, each ≥ 1, got {}",
                        if may_be_empty {
                            ""
                        } else {
                            "at least one of the "
                        },
                        clip(&format!("{hidden:?}"))
                    ),
                );
            }
            check_hidden_bounds(key, hidden)?;
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return bad(
                "dropout",
                format!("`dropout` must be in [0, 1), got {}", self.dropout),
            );
        }
        for (key, v) in [
            ("lambda_a", self.lambda_a),
            ("command_weight", self.command_weight),
        ] {
            if !(v.is_finite() && (0.0..=1e6).contains(&v)) {
                return bad(key, format!("`{key}` must be in [0, 1e6], got {v}"));
            }
        }
        if self.measurements.is_empty() {
            return bad(
                "measurements",
                "`measurements` must name at least one side column".into(),
            );
        }
        if self.actions.len() != 2 {
            return bad(
                "actions",
                format!(
                    "`actions` must name two side columns (steer, acceleration), got {}",
                    clip(&format!("{:?}", self.actions))
                ),
            );
        }
        if !(self.holdout > 0.0 && self.holdout < 1.0) {
            return bad(
                "holdout",
                format!("`holdout` must be in (0, 1), got {}", self.holdout),
            );
        }
        if !(1..=MAX_EPOCHS).contains(&self.epochs) {
            return bad(
                "epochs",
                format!("`epochs` must be in 1..={MAX_EPOCHS}, got {}", self.epochs),
            );
        }
        if !(1..=MAX_BATCH_SIZE).contains(&self.batch_size) {
            return bad(
                "batch_size",
                format!(
                    "`batch_size` must be in 1..={MAX_BATCH_SIZE}, got {}",
                    self.batch_size
                ),
            );
        }
        if !(self.lr > 0.0 && self.lr.is_finite()) {
            return bad("lr", format!("`lr` must be > 0, got {}", self.lr));
        }
        Ok(())
    }
}
