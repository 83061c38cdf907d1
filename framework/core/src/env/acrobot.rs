//! Native Acrobot-v1, matching gymnasium 1.x `AcrobotEnv` exactly: the same constants, the
//! "book" dynamics (`_dsdt`) integrated over one `dt = 0.2` step by gymnasium's `rk4`, in `f64`
//! and in the same operation order, then angle wrapping to [−π, π] and the velocity bounds
//! (±4π, ±9π). Torque noise is 0, as in gymnasium. The observation
//! `[cos θ1, sin θ1, cos θ2, sin θ2, θ̇1, θ̇2]` is computed in `f64` and cast to `f32`; the
//! reward is −1 per step and 0 on the step that reaches the goal (`−cos θ1 − cos(θ1 + θ2) > 1`),
//! which terminates; `TimeLimit` truncates at 500 steps. Squares of state-dependent values are
//! taken with libm's `pow`, as numpy's `x**2` does, so the trajectories agree to the last bit.
//!
//! The initial state is uniform in ±0.1 per component and, as in gymnasium (which stores it as
//! `float32`), rounded to `f32`; it is drawn from usn's own seeded generator (gymnasium's numpy
//! stream is not reproduced; the dynamics are, see `tests/classic_control_fixture.rs`).

use super::classic::{ClassicControl, Dynamics, DynamicsStep};
use rand::Rng as _;
use std::f64::consts::PI;

const DT: f64 = 0.2;
const L1: f64 = 1.0; // LINK_LENGTH_1 (LINK_LENGTH_2 does not enter the dynamics)
const M1: f64 = 1.0; // LINK_MASS_1
const M2: f64 = 1.0; // LINK_MASS_2
const LC1: f64 = 0.5; // LINK_COM_POS_1
const LC2: f64 = 0.5; // LINK_COM_POS_2
const I1: f64 = 1.0; // LINK_MOI
const I2: f64 = 1.0; // LINK_MOI
const G: f64 = 9.8;
const MAX_VEL_1: f64 = 4.0 * PI;
const MAX_VEL_2: f64 = 9.0 * PI;
/// The torque of each action (`AVAIL_TORQUE`).
const TORQUES: [f64; 3] = [-1.0, 0.0, 1.0];
/// `max_episode_steps` of Acrobot-v1's registration.
pub const MAX_EPISODE_STEPS: u32 = 500;

/// Acrobot-v1 (state `[θ1, θ2, θ̇1, θ̇2]`, observation `[cos θ1, sin θ1, cos θ2, sin θ2, θ̇1,
/// θ̇2]`, actions 0/1/2 = torque −1/0/+1 on the middle joint); built by `Acrobot::new()`
/// hanging straight down at rest, call [`crate::env::Env::reset`] before stepping.
pub type Acrobot = ClassicControl<AcrobotDynamics>;

/// Acrobot-v1's dynamics (see the module documentation).
#[derive(Debug, Clone, Copy, Default)]
pub struct AcrobotDynamics;

/// `x²` the way numpy's `x**2` computes it on a `float64` scalar: with libm's `pow`, which is
/// not always correctly rounded (it differs from `x * x` in about 1 case in 1000). `black_box`
/// keeps the compiler from rewriting `pow(x, 2.0)` as `x * x`.
#[inline]
fn square(x: f64) -> f64 {
    x.powf(std::hint::black_box(2.0))
}

/// gymnasium's `AcrobotEnv._dsdt` ("book" dynamics): the time derivative of `s` under torque `a`.
/// Products of constants are written as in gymnasium, left to right, so every intermediate
/// rounds the same way.
#[inline]
fn dsdt(s: [f64; 4], a: f64) -> [f64; 4] {
    let [theta1, theta2, dtheta1, dtheta2] = s;
    let (sin2, cos2) = (theta2.sin(), theta2.cos());
    let d1 = M1 * (LC1 * LC1) + M2 * (L1 * L1 + LC2 * LC2 + 2.0 * L1 * LC2 * cos2) + I1 + I2;
    let d2 = M2 * (LC2 * LC2 + L1 * LC2 * cos2) + I2;
    let phi2 = M2 * LC2 * G * (theta1 + theta2 - PI / 2.0).cos();
    let phi1 = -M2 * L1 * LC2 * square(dtheta2) * sin2
        - 2.0 * M2 * L1 * LC2 * dtheta2 * dtheta1 * sin2
        + (M1 * LC1 + M2 * L1) * G * (theta1 - PI / 2.0).cos()
        + phi2;
    let ddtheta2 = (a + d2 / d1 * phi1 - M2 * L1 * LC2 * square(dtheta1) * sin2 - phi2)
        / (M2 * (LC2 * LC2) + I2 - square(d2) / d1);
    let ddtheta1 = -(d2 * ddtheta2 + phi1) / d1;
    [dtheta1, dtheta2, ddtheta1, ddtheta2]
}

/// `y + h·k`, element by element (numpy's `y0 + dt2 * k1`).
#[inline]
fn axpy(y: [f64; 4], h: f64, k: [f64; 4]) -> [f64; 4] {
    std::array::from_fn(|i| y[i] + h * k[i])
}

/// gymnasium's `wrap(x, -π, π)`: shift by whole turns into [−π, π].
#[inline]
fn wrap(mut x: f64) -> f64 {
    let diff = 2.0 * PI; // gymnasium's `M - m` = π − (−π), the same double
    while x > PI {
        x -= diff;
    }
    while x < -PI {
        x += diff;
    }
    x
}

impl Dynamics for AcrobotDynamics {
    const ID: &'static str = "Acrobot-v1";
    const NUM_ACTIONS: u32 = TORQUES.len() as u32;
    const MAX_EPISODE_STEPS: u32 = MAX_EPISODE_STEPS;
    type State = [f64; 4];
    type Observation = [f32; 6];

    fn initial_state(&self) -> [f64; 4] {
        [0.0; 4]
    }

    fn reset_state(&self, rng: &mut crate::rng::Rng) -> [f64; 4] {
        let mut s = [0.0; 4];
        for v in &mut s {
            // gymnasium: `np_random.uniform(-0.1, 0.1, size=4).astype(np.float32)`.
            *v = f64::from(rng.gen_range(-0.1..0.1) as f32);
        }
        s
    }

    fn observe(&self, state: &[f64; 4]) -> [f32; 6] {
        let [theta1, theta2, dtheta1, dtheta2] = *state;
        [
            theta1.cos() as f32,
            theta1.sin() as f32,
            theta2.cos() as f32,
            theta2.sin() as f32,
            dtheta1 as f32,
            dtheta2 as f32,
        ]
    }

    fn step(&self, state: &[f64; 4], action: u32) -> DynamicsStep<[f64; 4]> {
        let torque = TORQUES[action as usize];
        // gymnasium's `rk4(self._dsdt, s_augmented, [0, self.dt])`: one classical RK4 step.
        let s = *state;
        let dt2 = DT / 2.0;
        let k1 = dsdt(s, torque);
        let k2 = dsdt(axpy(s, dt2, k1), torque);
        let k3 = dsdt(axpy(s, dt2, k2), torque);
        let k4 = dsdt(axpy(s, DT, k3), torque);
        let ns: [f64; 4] =
            std::array::from_fn(|i| s[i] + DT / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
        let state = [
            wrap(ns[0]),
            wrap(ns[1]),
            ns[2].clamp(-MAX_VEL_1, MAX_VEL_1),
            ns[3].clamp(-MAX_VEL_2, MAX_VEL_2),
        ];
        let [theta1, theta2, _, _] = state;
        let terminated = -theta1.cos() - (theta2 + theta1).cos() > 1.0;
        DynamicsStep {
            state,
            reward: if terminated { 0.0 } else { -1.0 },
            terminated,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::Env;

    #[test]
    fn reset_is_uniform_in_the_small_box_in_f32_and_seeded() {
        let mut env = Acrobot::new();
        env.reset(3).unwrap();
        let a = env.state();
        assert!(a.iter().all(|&v| v.abs() <= f64::from(0.1f32)));
        assert!(a.iter().all(|&v| f64::from(v as f32) == v));
        assert_eq!(env.observation().len(), 6);
        env.reset(3).unwrap();
        assert_eq!(a, env.state());
        env.reset(4).unwrap();
        assert_ne!(a, env.state());
    }

    #[test]
    fn rejects_an_out_of_range_action() {
        let mut env = Acrobot::new();
        env.reset(0).unwrap();
        let err = env.step(3).unwrap_err().to_string();
        assert_eq!(
            err,
            "Acrobot-v1: action 3 is out of range (expected 0, 1 or 2)"
        );
        assert!(env.step(2).is_ok());
    }

    #[test]
    fn wraps_angles_and_truncates_at_the_limit_even_when_terminating() {
        assert_eq!(wrap(PI + 0.5), PI + 0.5 - 2.0 * PI);
        assert_eq!(wrap(-PI - 0.5), -PI - 0.5 + 2.0 * PI);
        assert_eq!(wrap(1.0), 1.0);
        let mut env = Acrobot::new();
        // Hanging down at rest with no torque: nothing moves, no goal, truncated at 500.
        env.set_state([0.0; 4]);
        for t in 1..=MAX_EPISODE_STEPS {
            let out = env.step(1).unwrap();
            assert_eq!(out.reward, -1.0);
            assert!(!out.terminated);
            assert_eq!(out.truncated, t == MAX_EPISODE_STEPS);
        }
        // Straight up (goal region) on the last step: terminated and truncated together.
        env.set_state([PI, 0.0, 0.0, 0.0]);
        env.steps = MAX_EPISODE_STEPS - 1;
        let out = env.step(1).unwrap();
        assert!(out.terminated && out.truncated);
        assert_eq!(out.reward, 0.0);
    }
}
