//! Noisy commands the paper's way (method §6, CIL; the paper's §6.2 and Appendix A): an
//! inverse-dynamics model `I(c | o_t, o_{t+1})` is trained with cross-entropy on a labelled
//! fraction `ρ = 1 − ε` of the samples (drawn uniformly without replacement), and its
//! predictions replace the labels of the rest. The labelled part keeps its true labels, so the
//! realised error rate is at most ε: it is `ε × (I's error on the rest)`, and falls as `ρ`
//! grows (`tests/cil.rs`).
//!
//! `I` sees `o_t` and `o_{t+1}` side by side: images stacked along the channels
//! (`2c × h × w`, through a convolutional torso), vectors concatenated (an MLP). The paper's
//! image module (8 convolutions with batch normalisation, two dense layers of 512) and its
//! pseudo-command module (3 × 256) are scaled down by default to three convolutions and two
//! dense layers of 256 (no batch normalisation), trained for a fixed number of updates
//! whatever `ρ` (so a smaller labelled set is seen more often, as a small dataset is), with
//! the paper's Adam at 2e-4.
//!
//! One trained model's labels serve every method of a recipe at the same (noise, ε, seed):
//! they are computed once per process and kept (keyed by the seed, ε and the labels' hash).

use super::{NoiseInput, NoiseModel, Transitions};
use crate::nn::{
    argmax, Adam, AdamConfig, Architecture, ConvSpec, LossGraph, Network, PositiveKind,
};
use crate::params::{check_hidden_bounds, ParamError};
use crate::rng::{derive_seed, derived_rng};
use rand::seq::SliceRandom;
use serde::Deserialize;
use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

/// The inverse-dynamics model's settings (a noise entry's `params`; every key optional).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InverseDynamicsParams {
    /// Convolutions for image states, `[out_channels, kernel, stride]` each (default
    /// `[[16, 5, 2], [32, 3, 2], [32, 3, 1]]`); vector states use none.
    #[serde(default = "default_conv")]
    pub conv: Vec<[usize; 3]>,
    /// Dense hidden widths (default `[256, 256]`).
    #[serde(default = "default_hidden")]
    pub hidden: Vec<usize>,
    /// Adam updates (default 1500).
    #[serde(default = "default_updates")]
    pub updates: usize,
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
fn default_hidden() -> Vec<usize> {
    vec![256, 256]
}
fn default_updates() -> usize {
    1500
}
fn default_batch() -> usize {
    32
}
fn default_lr() -> f64 {
    2e-4
}

impl Default for InverseDynamicsParams {
    /// The `serde` defaults above (an empty `params` table), so the two cannot drift apart.
    fn default() -> Self {
        crate::params::params_from_table(&toml::Table::new()).expect("the defaults")
    }
}

impl InverseDynamicsParams {
    /// Check every value; the error names the key.
    pub fn check(self) -> Result<InverseDynamics, ParamError> {
        if self.conv.len() > 16
            || self
                .conv
                .iter()
                .any(|c| c.contains(&0) || c[0] > 4096 || c[1] > 64)
        {
            return Err(ParamError::param(
                "conv",
                "`conv` lists at most 16 convolutions [out_channels ≤ 4096, kernel ≤ 64, stride], all ≥ 1",
            ));
        }
        if self.hidden.is_empty() || self.hidden.contains(&0) {
            return Err(ParamError::param(
                "hidden",
                "`hidden` must list at least one width, each ≥ 1",
            ));
        }
        check_hidden_bounds("hidden", &self.hidden)?;
        if !(1..=10_000_000).contains(&self.updates) {
            return Err(ParamError::param(
                "updates",
                format!("`updates` must be in 1..=10000000, got {}", self.updates),
            ));
        }
        if !(1..=100_000).contains(&self.batch_size) {
            return Err(ParamError::param(
                "batch_size",
                format!(
                    "`batch_size` must be in 1..=100000, got {}",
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
        Ok(InverseDynamics {
            params: self,
            done: Mutex::default(),
        })
    }
}

type Labels = Arc<OnceLock<Result<Vec<u32>, String>>>;

/// The inverse-dynamics noise model (`kind = "inverse-dynamics"`, ε = 1 − ρ).
#[derive(Debug)]
pub struct InverseDynamics {
    params: InverseDynamicsParams,
    /// Labels already computed, by (seed, ε's bits, hash of the clean labels and sizes).
    done: Mutex<HashMap<(u64, u64, u64), Labels>>,
}

impl InverseDynamics {
    /// The settings.
    pub fn params(&self) -> &InverseDynamicsParams {
        &self.params
    }

    /// Train `I` on the labelled part and label the rest (see the module documentation).
    fn label(&self, input: &NoiseInput<'_>, t: &Transitions<'_>) -> anyhow::Result<Vec<u32>> {
        let s = input.samples;
        let (n, d) = (s.len(), s.state_dim());
        anyhow::ensure!(n > 0, "inverse-dynamics noise: no samples");
        let p = &self.params;
        let rho = 1.0 - input.epsilon;
        let labelled_count = ((rho * n as f64).round() as usize).clamp(1, n);
        let mut order: Vec<usize> = (0..n).collect();
        order.shuffle(&mut derived_rng(
            input.seed,
            &["inverse-dynamics", "labelled"],
        ));
        let (labelled, rest) = order.split_at(labelled_count);
        let mut out = s.labels.to_vec();
        if rest.is_empty() {
            return Ok(out);
        }
        let arch = match t.state_shape {
            [c, h, w] if !p.conv.is_empty() => Architecture {
                input_shape: vec![2 * c, *h, *w],
                conv: p
                    .conv
                    .iter()
                    .map(|&[out_channels, kernel, stride]| ConvSpec {
                        out_channels,
                        kernel,
                        stride,
                    })
                    .collect(),
                hidden: p.hidden.clone(),
                outputs: s.num_classes,
                dropout: 0.0,
            },
            _ => Architecture::mlp(
                &[vec![2 * d], p.hidden.clone(), vec![s.num_classes]].concat(),
                0.0,
            ),
        };
        let mut net = Network::build(
            &arch,
            derive_seed(input.seed, &["inverse-dynamics", "model"]),
        )
        .map_err(|e| anyhow::anyhow!("inverse-dynamics noise: {e}"))?;
        let mut adam = Adam::new(
            &net,
            AdamConfig {
                lr: p.lr as f32,
                ..AdamConfig::default()
            },
        );
        let pair = |i: usize, x: &mut Vec<f32>| {
            s.states.extend_row(i, x);
            t.next_states.extend_row(i, x);
        };
        let mut shuffle = derived_rng(input.seed, &["inverse-dynamics", "batches"]);
        let mut pool: Vec<usize> = labelled.to_vec();
        let mut cursor = pool.len();
        let (mut x, mut y) = (Vec::new(), Vec::new());
        for _ in 0..p.updates {
            x.clear();
            y.clear();
            for _ in 0..p.batch_size.min(pool.len()) {
                if cursor == pool.len() {
                    pool.shuffle(&mut shuffle);
                    cursor = 0;
                }
                let i = pool[cursor];
                cursor += 1;
                pair(i, &mut x);
                y.push(s.labels[i]);
            }
            let loss = LossGraph::new(net.forward_taped(&x, y.len(), false), &y, PositiveKind::Ce)
                .finish(None);
            anyhow::ensure!(
                loss.value().is_finite(),
                "inverse-dynamics noise: the loss became {}",
                loss.value()
            );
            adam.step(&mut net, &loss.backward());
        }
        for chunk in rest.chunks(512) {
            x.clear();
            for &i in chunk {
                pair(i, &mut x);
            }
            let logits = net.logits(&x, chunk.len(), false);
            for (&i, row) in chunk.iter().zip(logits.chunks(s.num_classes)) {
                out[i] = argmax(row) as u32;
            }
        }
        Ok(out)
    }
}

fn fingerprint(input: &NoiseInput<'_>) -> u64 {
    let mut text = format!(
        "{}:{}:{}:",
        input.samples.len(),
        input.samples.state_dim(),
        input.samples.num_classes
    );
    text.extend(
        input
            .samples
            .labels
            .iter()
            .map(|&l| char::from(b'0' + (l % 64) as u8)),
    );
    derive_seed(0, &[&text])
}

impl NoiseModel for InverseDynamics {
    fn name(&self) -> &str {
        "inverse-dynamics"
    }

    fn corrupt(&self, _input: &NoiseInput<'_>) -> anyhow::Result<Vec<u32>> {
        anyhow::bail!("inverse-dynamics noise reads the next states, and was given none")
    }

    fn needs_transitions(&self) -> bool {
        true
    }

    fn corrupt_transitions(
        &self,
        input: &NoiseInput<'_>,
        t: &Transitions<'_>,
    ) -> anyhow::Result<Vec<u32>> {
        let key = (input.seed, input.epsilon.to_bits(), fingerprint(input));
        let slot = self
            .done
            .lock()
            .expect("no panic while holding the lock")
            .entry(key)
            .or_default()
            .clone();
        slot.get_or_init(|| self.label(input, t).map_err(|e| format!("{e:#}")))
            .clone()
            .map_err(anyhow::Error::msg)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::batch::Labelled;
    use crate::obs::ObsSlice;
    use rand::Rng;

    /// Vector states whose command is the direction of the step to the next state, blurred
    /// by noise: the labelled part keeps its labels, the realised error rate is at most ε,
    /// and the labels are computed once per (seed, ε).
    #[test]
    fn the_labelled_part_keeps_its_labels_and_the_rest_is_predicted() {
        let n = 600;
        let mut rng = crate::rng::rng_from(1);
        let mut states = Vec::new();
        let mut next = Vec::new();
        let mut labels = Vec::new();
        for _ in 0..n {
            let c = rng.gen_range(0..4u32);
            let (x, y): (f32, f32) = (rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0));
            let (dx, dy) = [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)][c as usize];
            states.extend([x, y]);
            next.extend([
                x + 0.1 * dx + rng.gen_range(-0.08..0.08),
                y + 0.1 * dy + rng.gen_range(-0.08..0.08),
            ]);
            labels.push(c);
        }
        let model = InverseDynamicsParams {
            hidden: vec![16],
            updates: 300,
            lr: 1e-2,
            ..InverseDynamicsParams::default()
        }
        .check()
        .unwrap();
        let input = |epsilon| NoiseInput {
            samples: Labelled {
                states: ObsSlice::f32(&states, 2),
                labels: &labels,
                num_classes: 4,
            },
            epsilon,
            seed: 3,
        };
        let t = Transitions {
            next_states: crate::obs::NextSlice::f32(&next, 2),
            state_shape: &[2],
        };
        let (noisy, report) = super::super::corrupt_with(&model, &input(0.7), Some(&t)).unwrap();
        let wrong = noisy.iter().zip(&labels).filter(|(a, b)| a != b).count();
        assert!(wrong > 0, "a perfect inverse model: the test shows nothing");
        assert!(report.flip_rate <= 0.7, "{}", report.flip_rate);
        // I learned the rule: well under the chance error on the predicted part (0.75 × 0.7).
        assert!(report.flip_rate < 0.25, "{}", report.flip_rate);
        // Exactly round(0.3 · n) samples are untouched by construction, so at least that many agree.
        assert!(n - wrong >= 180);
        assert_eq!(model.corrupt_transitions(&input(0.7), &t).unwrap(), noisy);
        assert_eq!(model.done.lock().unwrap().len(), 1);
        let err = super::super::corrupt(&model, &input(0.7))
            .unwrap_err()
            .to_string();
        assert!(err.contains("reads transitions"), "{err}");
        // ε = 0: every label is the true one.
        assert_eq!(model.corrupt_transitions(&input(0.0), &t).unwrap(), labels);
    }
}
