//! Native CartPole-v1, matching gymnasium 1.x `CartPoleEnv` exactly: the same constants,
//! Euler integration in `f64`, the same termination thresholds, observations cast to `f32`,
//! reward 1 per step (including the terminating one) and the 500-step truncation of
//! `TimeLimit`. The initial state is uniform in ±0.05 per component, drawn from usn's own
//! seeded generator (gymnasium's numpy stream is not reproduced; the dynamics are, see the
//! fixture test in `tests/cartpole_fixture.rs`).

use super::{Env, StepOutcome};
use anyhow::bail;
use rand::Rng as _;

const GRAVITY: f64 = 9.8;
const MASS_CART: f64 = 1.0;
const MASS_POLE: f64 = 0.1;
const TOTAL_MASS: f64 = MASS_POLE + MASS_CART;
const LENGTH: f64 = 0.5; // half the pole's length
const POLE_MASS_LENGTH: f64 = MASS_POLE * LENGTH;
const FORCE_MAG: f64 = 10.0;
const TAU: f64 = 0.02;
const THETA_THRESHOLD: f64 = 12.0 * 2.0 * std::f64::consts::PI / 360.0;
const X_THRESHOLD: f64 = 2.4;
/// `max_episode_steps` of CartPole-v1's registration.
pub const MAX_EPISODE_STEPS: u32 = 500;

/// CartPole-v1 (state `[x, ẋ, θ, θ̇]`, actions 0 = push left, 1 = push right).
#[derive(Debug, Clone)]
pub struct CartPole {
    state: [f64; 4],
    obs: [f32; 4],
    steps: u32,
}

impl Default for CartPole {
    fn default() -> Self {
        Self::new()
    }
}

impl CartPole {
    /// A CartPole at the origin; call [`Env::reset`] before stepping.
    pub fn new() -> Self {
        Self {
            state: [0.0; 4],
            obs: [0.0; 4],
            steps: 0,
        }
    }

    /// Put the environment in an exact state (used to replay gymnasium trajectories).
    pub fn set_state(&mut self, state: [f64; 4]) {
        self.state = state;
        self.steps = 0;
        self.sync_obs();
    }

    /// The exact internal (`f64`) state.
    pub fn state(&self) -> [f64; 4] {
        self.state
    }

    fn sync_obs(&mut self) {
        for (o, s) in self.obs.iter_mut().zip(self.state) {
            *o = s as f32;
        }
    }
}

impl Env for CartPole {
    fn id(&self) -> &str {
        "CartPole-v1"
    }

    fn observation_dim(&self) -> usize {
        4
    }

    fn num_actions(&self) -> usize {
        2
    }

    fn reset(&mut self, seed: u64) -> anyhow::Result<()> {
        let mut rng = crate::rng::derived_rng(seed, &["CartPole-v1", "reset"]);
        let mut s = [0.0; 4];
        for v in &mut s {
            *v = rng.gen_range(-0.05..0.05);
        }
        self.set_state(s);
        Ok(())
    }

    fn step(&mut self, action: u32) -> anyhow::Result<StepOutcome> {
        if action > 1 {
            bail!("CartPole-v1: action {action} is out of range (expected 0 or 1)");
        }
        let [x, x_dot, theta, theta_dot] = self.state;
        let force = if action == 1 { FORCE_MAG } else { -FORCE_MAG };
        let (sin, cos) = (theta.sin(), theta.cos());
        // Operation order as in gymnasium (np.square first), so results agree to the last bit.
        let temp = (force + POLE_MASS_LENGTH * (theta_dot * theta_dot) * sin) / TOTAL_MASS;
        let theta_acc = (GRAVITY * sin - cos * temp)
            / (LENGTH * (4.0 / 3.0 - MASS_POLE * (cos * cos) / TOTAL_MASS));
        let x_acc = temp - POLE_MASS_LENGTH * theta_acc * cos / TOTAL_MASS;
        // Euler integration, in gymnasium's order.
        self.state = [
            x + TAU * x_dot,
            x_dot + TAU * x_acc,
            theta + TAU * theta_dot,
            theta_dot + TAU * theta_acc,
        ];
        self.sync_obs();
        self.steps += 1;
        let [x, _, theta, _] = self.state;
        let terminated = !(-X_THRESHOLD..=X_THRESHOLD).contains(&x)
            || !(-THETA_THRESHOLD..=THETA_THRESHOLD).contains(&theta);
        Ok(StepOutcome {
            reward: 1.0,
            terminated,
            // gymnasium's TimeLimit sets `truncated` at the limit whether or not the step terminated.
            truncated: self.steps >= MAX_EPISODE_STEPS,
        })
    }

    fn observation(&self) -> &[f32] {
        &self.obs
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reset_is_uniform_in_the_small_box_and_seeded() {
        let mut env = CartPole::new();
        env.reset(3).unwrap();
        let a = env.state();
        assert!(a.iter().all(|v| v.abs() < 0.05));
        env.reset(3).unwrap();
        assert_eq!(a, env.state());
        env.reset(4).unwrap();
        assert_ne!(a, env.state());
    }

    #[test]
    fn rejects_an_out_of_range_action() {
        let mut env = CartPole::new();
        env.reset(0).unwrap();
        assert!(env.step(2).is_err());
    }
}
