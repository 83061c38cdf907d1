//! Symmetric label noise (method §2) as a usn plugin: keep `a` with probability `1 − ε`,
//! otherwise an action drawn uniformly among the other `|A| − 1`. Its native reference is
//! `usn_wasm_noise::native_reference::CounterSymmetric`; both give exactly the same noisy actions.
//! Param `panic = true` makes it panic, to show how a plugin fault reaches the user.

use usn_noise_sdk::{export_noise_model, Config, NoiseModel, SampleRng};

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    #[serde(default)]
    panic: bool,
}

/// The model.
pub struct Symmetric {
    epsilon: f64,
    panic: bool,
}

impl NoiseModel for Symmetric {
    fn new(cfg: &Config) -> Result<Self, String> {
        let p: Params = cfg.params()?;
        Ok(Self { epsilon: f64::from(cfg.epsilon), panic: p.panic })
    }

    fn noise(&self, cfg: &Config, _state: &[f32], action: u32, rng: &mut SampleRng) -> u32 {
        assert!(!self.panic, "injected fault (`panic = true` in params)");
        if rng.next_f64() < self.epsilon {
            rng.other_than(action, cfg.num_actions)
        } else {
            action
        }
    }
}

export_noise_model!(Symmetric);
