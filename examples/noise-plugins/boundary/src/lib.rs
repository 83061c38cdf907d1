//! Boundary noise: annotators confuse actions where the expert's decision is close. For a
//! linear decision score `z = w·s` (params `weights`, default CartPole's `θ + 0.5·θ̇`), a label
//! flips with probability `ε · 2 / (1 + exp(|z| / width))` (param `width`, default 0.05):
//! `ε` on the boundary itself, falling to 0 far from it. A flipped label goes to a uniformly
//! drawn other action. Unlike method §2's state-dependent model, here the flip *rate* depends on
//! the state.

use usn_noise_sdk::{export_noise_model, Config, NoiseModel, SampleRng};

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    #[serde(default = "default_weights")]
    weights: Vec<f32>,
    #[serde(default = "default_width")]
    width: f32,
}

fn default_weights() -> Vec<f32> {
    vec![0.0, 0.0, 1.0, 0.5]
}

fn default_width() -> f32 {
    0.05
}

/// The model.
pub struct Boundary {
    epsilon: f64,
    weights: Vec<f32>,
    width: f32,
}

impl NoiseModel for Boundary {
    fn new(cfg: &Config) -> Result<Self, String> {
        let p: Params = cfg.params()?;
        if p.weights.len() != cfg.state_dim as usize {
            return Err(format!("`weights` has {} entries, the state has {}", p.weights.len(), cfg.state_dim));
        }
        if !(p.width > 0.0) {
            return Err(format!("`width` must be > 0, got {}", p.width));
        }
        Ok(Self { epsilon: f64::from(cfg.epsilon), weights: p.weights, width: p.width })
    }

    fn noise(&self, cfg: &Config, state: &[f32], action: u32, rng: &mut SampleRng) -> u32 {
        let z: f32 = state.iter().zip(&self.weights).map(|(s, w)| s * w).sum();
        let rate = self.epsilon * 2.0 / (1.0 + f64::from(z.abs() / self.width).exp());
        if rng.next_f64() < rate {
            rng.other_than(action, cfg.num_actions)
        } else {
            action
        }
    }
}

export_noise_model!(Boundary);
