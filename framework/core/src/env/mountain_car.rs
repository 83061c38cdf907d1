//! Native MountainCar-v0, matching gymnasium 1.x `MountainCarEnv` exactly: the same constants,
//! the same `f64` update (velocity += (a − 1)·force − cos(3·x)·gravity, clipped to ±0.07;
//! position += velocity, clipped to [−1.2, 0.6]; the velocity is zeroed when the car hits the
//! left wall moving left), the observation `[x, ẋ]` cast to `f32`, reward −1 on every step
//! (including the one that reaches the goal `x ≥ 0.5, ẋ ≥ 0`, which terminates) and the
//! 200-step truncation of `TimeLimit`.
//!
//! The initial position is uniform in [−0.6, −0.4) with zero velocity, drawn from usn's own
//! seeded generator (gymnasium's numpy stream is not reproduced; the dynamics are, see
//! `tests/classic_control_fixture.rs`).

use super::classic::{ClassicControl, Dynamics, DynamicsStep};
use rand::Rng as _;

const MIN_POSITION: f64 = -1.2;
const MAX_POSITION: f64 = 0.6;
const MAX_SPEED: f64 = 0.07;
const GOAL_POSITION: f64 = 0.5;
const GOAL_VELOCITY: f64 = 0.0;
const FORCE: f64 = 0.001;
const GRAVITY: f64 = 0.0025;
/// `max_episode_steps` of MountainCar-v0's registration.
pub const MAX_EPISODE_STEPS: u32 = 200;

/// MountainCar-v0 (state `[x, ẋ]`, actions 0/1/2 = accelerate left / don't / right); built by
/// `MountainCar::new()` at the bottom of the valley (x = −0.5) at rest, call
/// [`crate::env::Env::reset`] before stepping.
pub type MountainCar = ClassicControl<MountainCarDynamics>;

/// MountainCar-v0's dynamics (see the module documentation); the observation is the state in
/// `f32`.
#[derive(Debug, Clone, Copy, Default)]
pub struct MountainCarDynamics;

impl Dynamics for MountainCarDynamics {
    const ID: &'static str = "MountainCar-v0";
    const NUM_ACTIONS: u32 = 3;
    const MAX_EPISODE_STEPS: u32 = MAX_EPISODE_STEPS;
    type State = [f64; 2];
    type Observation = [f32; 2];

    fn initial_state(&self) -> [f64; 2] {
        [-0.5, 0.0]
    }

    fn reset_state(&self, rng: &mut crate::rng::Rng) -> [f64; 2] {
        [rng.gen_range(-0.6..-0.4), 0.0]
    }

    fn observe(&self, state: &[f64; 2]) -> [f32; 2] {
        state.map(|s| s as f32)
    }

    fn step(&self, state: &[f64; 2], action: u32) -> DynamicsStep<[f64; 2]> {
        let [mut position, mut velocity] = *state;
        // In gymnasium's order: the right-hand side is summed first, then added.
        velocity += f64::from(action as i32 - 1) * FORCE + (3.0 * position).cos() * (-GRAVITY);
        velocity = velocity.clamp(-MAX_SPEED, MAX_SPEED);
        position += velocity;
        position = position.clamp(MIN_POSITION, MAX_POSITION);
        if position == MIN_POSITION && velocity < 0.0 {
            velocity = 0.0;
        }
        DynamicsStep {
            state: [position, velocity],
            reward: -1.0,
            terminated: position >= GOAL_POSITION && velocity >= GOAL_VELOCITY,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::Env;

    #[test]
    fn reset_is_uniform_in_the_valley_at_rest_and_seeded() {
        let mut env = MountainCar::new();
        env.reset(3).unwrap();
        let a = env.state();
        assert!((-0.6..-0.4).contains(&a[0]) && a[1] == 0.0, "{a:?}");
        env.reset(3).unwrap();
        assert_eq!(a, env.state());
        env.reset(4).unwrap();
        assert_ne!(a, env.state());
    }

    #[test]
    fn rejects_an_out_of_range_action() {
        let mut env = MountainCar::new();
        env.reset(0).unwrap();
        let err = env.step(3).unwrap_err().to_string();
        assert_eq!(
            err,
            "MountainCar-v0: action 3 is out of range (expected 0, 1 or 2)"
        );
        assert!(env.step(0).is_ok());
    }

    #[test]
    fn left_wall_stops_the_car_and_the_limit_truncates_even_when_terminating() {
        let mut env = MountainCar::new();
        env.set_state([-1.19, -0.05]);
        env.step(0).unwrap();
        assert_eq!(env.state(), [MIN_POSITION, 0.0]);
        // Idling at the bottom (3x = −π/2) never reaches the goal: truncated at 200.
        env.set_state([-std::f64::consts::FRAC_PI_6, 0.0]);
        for t in 1..=MAX_EPISODE_STEPS {
            let out = env.step(1).unwrap();
            assert_eq!(out.reward, -1.0);
            assert!(!out.terminated);
            assert_eq!(out.truncated, t == MAX_EPISODE_STEPS);
        }
        // Reaching the goal on the last step: terminated and truncated together.
        env.set_state([0.49, 0.02]);
        env.steps = MAX_EPISODE_STEPS - 1;
        let out = env.step(2).unwrap();
        assert!(out.terminated && out.truncated);
        assert_eq!(out.reward, -1.0);
    }
}
