//! Native CartPole-v1 and CartPole-v0, matching gymnasium 1.x `CartPoleEnv` exactly: the same
//! constants, Euler integration in `f64`, the same termination thresholds, observations cast
//! to `f32`, reward 1 per step (including the terminating one) and the 500-step truncation of
//! `TimeLimit` (CartPole-v0: the same dynamics with the 200-step limit of its registration,
//! the environment of the paper's Table 17). The initial state is uniform in ±0.05 per
//! component, drawn from usn's own seeded generator (gymnasium's numpy stream is not
//! reproduced; the dynamics are, see the fixture tests in `tests/cartpole_fixture.rs`).

use super::classic::{ClassicControl, Dynamics, DynamicsStep};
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
/// `max_episode_steps` of CartPole-v0's registration.
pub const MAX_EPISODE_STEPS_V0: u32 = 200;

/// CartPole-v1 (state `[x, ẋ, θ, θ̇]`, actions 0 = push left, 1 = push right); built by
/// `CartPole::new()` at the origin, call [`crate::env::Env::reset`] before stepping.
pub type CartPole = ClassicControl<CartPoleDynamics>;

/// CartPole-v1's dynamics (see the module documentation); the observation is the state in
/// `f32`.
#[derive(Debug, Clone, Copy, Default)]
pub struct CartPoleDynamics;

impl Dynamics for CartPoleDynamics {
    const ID: &'static str = "CartPole-v1";
    const NUM_ACTIONS: u32 = 2;
    const MAX_EPISODE_STEPS: u32 = MAX_EPISODE_STEPS;
    type State = [f64; 4];
    type Observation = [f32; 4];

    fn initial_state(&self) -> [f64; 4] {
        [0.0; 4]
    }

    fn reset_state(&self, rng: &mut crate::rng::Rng) -> [f64; 4] {
        let mut s = [0.0; 4];
        for v in &mut s {
            *v = rng.gen_range(-0.05..0.05);
        }
        s
    }

    fn observe(&self, state: &[f64; 4]) -> [f32; 4] {
        state.map(|s| s as f32)
    }

    fn step(&self, state: &[f64; 4], action: u32) -> DynamicsStep<[f64; 4]> {
        let [x, x_dot, theta, theta_dot] = *state;
        let force = if action == 1 { FORCE_MAG } else { -FORCE_MAG };
        let (sin, cos) = (theta.sin(), theta.cos());
        // Operation order as in gymnasium (np.square first), so results agree to the last bit.
        let temp = (force + POLE_MASS_LENGTH * (theta_dot * theta_dot) * sin) / TOTAL_MASS;
        let theta_acc = (GRAVITY * sin - cos * temp)
            / (LENGTH * (4.0 / 3.0 - MASS_POLE * (cos * cos) / TOTAL_MASS));
        let x_acc = temp - POLE_MASS_LENGTH * theta_acc * cos / TOTAL_MASS;
        // Euler integration, in gymnasium's order.
        let state = [
            x + TAU * x_dot,
            x_dot + TAU * x_acc,
            theta + TAU * theta_dot,
            theta_dot + TAU * theta_acc,
        ];
        let [x, _, theta, _] = state;
        DynamicsStep {
            state,
            reward: 1.0,
            terminated: !(-X_THRESHOLD..=X_THRESHOLD).contains(&x)
                || !(-THETA_THRESHOLD..=THETA_THRESHOLD).contains(&theta),
        }
    }
}

/// CartPole-v0 (gymnasium's registration: CartPole-v1's dynamics, a 200-step limit and
/// reward threshold 195); built by `CartPoleV0::new()`.
pub type CartPoleV0 = ClassicControl<CartPoleV0Dynamics>;

/// CartPole-v0's dynamics: [`CartPoleDynamics`] with its own id (so its episodes' initial
/// states are drawn from their own seed path) and time limit.
#[derive(Debug, Clone, Copy, Default)]
pub struct CartPoleV0Dynamics;

impl Dynamics for CartPoleV0Dynamics {
    const ID: &'static str = "CartPole-v0";
    const NUM_ACTIONS: u32 = 2;
    const MAX_EPISODE_STEPS: u32 = MAX_EPISODE_STEPS_V0;
    type State = [f64; 4];
    type Observation = [f32; 4];

    fn initial_state(&self) -> [f64; 4] {
        CartPoleDynamics.initial_state()
    }

    fn reset_state(&self, rng: &mut crate::rng::Rng) -> [f64; 4] {
        CartPoleDynamics.reset_state(rng)
    }

    fn observe(&self, state: &[f64; 4]) -> [f32; 4] {
        CartPoleDynamics.observe(state)
    }

    fn step(&self, state: &[f64; 4], action: u32) -> DynamicsStep<[f64; 4]> {
        CartPoleDynamics.step(state, action)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::Env;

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
        let err = env.step(2).unwrap_err().to_string();
        assert_eq!(
            err,
            "CartPole-v1: action 2 is out of range (expected 0 or 1)"
        );
        assert!(env.step(1).is_ok());
    }
}
