//! The shell shared by the native classic-control environments ([`super::CartPole`],
//! [`super::Acrobot`], [`super::MountainCar`]): a [`ClassicControl`] holds the exact state,
//! its observation and the episode's step count, and implements [`Env`] (action range check,
//! seeded reset, step counting, gymnasium's `TimeLimit` truncation) around a [`Dynamics`],
//! which supplies what differs: the id, the action count, the time limit, the initial-state
//! distribution, the state's observation and one step of the physics.

use super::{Env, StepOutcome};
use anyhow::bail;
use std::fmt::Debug;

/// What one step of a [`Dynamics`] returns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DynamicsStep<S> {
    /// The next exact state.
    pub state: S,
    /// The step's reward.
    pub reward: f64,
    /// The next state is terminal.
    pub terminated: bool,
}

/// An environment's dynamics, wrapped into an [`Env`] by [`ClassicControl`].
pub trait Dynamics: Debug + Clone + Send {
    /// The environment id, e.g. `CartPole-v1` (also the first part of the reset seed path).
    const ID: &'static str;
    /// Number of discrete actions (`0..NUM_ACTIONS`).
    const NUM_ACTIONS: u32;
    /// `max_episode_steps` of the registration: the step on which `TimeLimit` truncates.
    const MAX_EPISODE_STEPS: u32;
    /// The exact internal state (`f64`s, e.g. `[f64; 4]`).
    type State: Debug + Copy + PartialEq + Send;
    /// The observation an agent sees (e.g. `[f32; 4]`); its length is the observation dim.
    type Observation: Debug + Copy + Send + AsRef<[f32]>;

    /// The state of a freshly built environment, before any reset.
    fn initial_state(&self) -> Self::State;
    /// The state an episode starts from, drawn from `rng` (seeded by the episode seed alone,
    /// see [`ClassicControl`]'s [`Env::reset`]).
    fn reset_state(&self, rng: &mut crate::rng::Rng) -> Self::State;
    /// The observation of `state`.
    fn observe(&self, state: &Self::State) -> Self::Observation;
    /// One step from `state` under `action`, which is in `0..NUM_ACTIONS`.
    fn step(&self, state: &Self::State, action: u32) -> DynamicsStep<Self::State>;
}

/// A classic-control environment: a [`Dynamics`] with its exact state, the observation of
/// that state and the episode's step count.
///
/// As an [`Env`]: `reset(seed)` draws the initial state from
/// `derived_rng(seed, [D::ID, "reset"])` ([`crate::rng::derived_rng`]); `step` rejects an
/// action outside `0..D::NUM_ACTIONS`, applies the dynamics, counts the step and reports
/// `truncated` once `D::MAX_EPISODE_STEPS` steps are done, whether or not the step also
/// terminated (as gymnasium's `TimeLimit` does).
#[derive(Debug, Clone)]
pub struct ClassicControl<D: Dynamics> {
    dynamics: D,
    state: D::State,
    obs: D::Observation,
    /// Steps since the last reset or [`ClassicControl::set_state`] (the environments' own
    /// tests set it to reach the time limit quickly).
    pub(super) steps: u32,
}

impl<D: Dynamics + Default> Default for ClassicControl<D> {
    fn default() -> Self {
        Self::new()
    }
}

impl<D: Dynamics + Default> ClassicControl<D> {
    /// The environment in its dynamics' [`Dynamics::initial_state`]; call [`Env::reset`]
    /// before stepping.
    pub fn new() -> Self {
        Self::with_dynamics(D::default())
    }
}

impl<D: Dynamics> ClassicControl<D> {
    /// The environment of `dynamics`, in its [`Dynamics::initial_state`].
    pub fn with_dynamics(dynamics: D) -> Self {
        let state = dynamics.initial_state();
        let obs = dynamics.observe(&state);
        Self {
            dynamics,
            state,
            obs,
            steps: 0,
        }
    }

    /// Put the environment in an exact state and restart the step count (used to replay
    /// gymnasium trajectories).
    pub fn set_state(&mut self, state: D::State) {
        self.state = state;
        self.steps = 0;
        self.obs = self.dynamics.observe(&self.state);
    }

    /// The exact internal state.
    pub fn state(&self) -> D::State {
        self.state
    }

    /// Steps taken since the last reset (or [`ClassicControl::set_state`]).
    pub fn steps(&self) -> u32 {
        self.steps
    }

    /// The dynamics.
    pub fn dynamics(&self) -> &D {
        &self.dynamics
    }
}

/// The valid actions in words: `0 or 1`, `0, 1 or 2`, …
fn expected_actions(n: u32) -> String {
    match n {
        0 => "none".into(),
        1 => "0".into(),
        _ => {
            let head: Vec<String> = (0..n - 1).map(|a| a.to_string()).collect();
            format!("{} or {}", head.join(", "), n - 1)
        }
    }
}

impl<D: Dynamics> Env for ClassicControl<D> {
    fn id(&self) -> &str {
        D::ID
    }

    fn observation_dim(&self) -> usize {
        self.obs.as_ref().len()
    }

    fn num_actions(&self) -> usize {
        D::NUM_ACTIONS as usize
    }

    fn reset(&mut self, seed: u64) -> anyhow::Result<()> {
        let mut rng = crate::rng::derived_rng(seed, &[D::ID, "reset"]);
        let state = self.dynamics.reset_state(&mut rng);
        self.set_state(state);
        Ok(())
    }

    fn step(&mut self, action: u32) -> anyhow::Result<StepOutcome> {
        if action >= D::NUM_ACTIONS {
            bail!(
                "{}: action {action} is out of range (expected {})",
                D::ID,
                expected_actions(D::NUM_ACTIONS)
            );
        }
        let next = self.dynamics.step(&self.state, action);
        self.state = next.state;
        self.obs = self.dynamics.observe(&self.state);
        self.steps += 1;
        Ok(StepOutcome {
            reward: next.reward,
            terminated: next.terminated,
            // gymnasium's TimeLimit sets `truncated` at the limit whether or not the step
            // terminated.
            truncated: self.steps >= D::MAX_EPISODE_STEPS,
        })
    }

    fn observation(&self) -> &[f32] {
        self.obs.as_ref()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A counter: the state counts actions of 1, the observation is the state and its
    /// square, the episode terminates at 3 and is truncated at step 4.
    #[derive(Debug, Clone, Default)]
    struct Counter;

    impl Dynamics for Counter {
        const ID: &'static str = "Counter-v0";
        const NUM_ACTIONS: u32 = 2;
        const MAX_EPISODE_STEPS: u32 = 4;
        type State = [f64; 1];
        type Observation = [f32; 2];

        fn initial_state(&self) -> [f64; 1] {
            [-1.0]
        }

        fn reset_state(&self, rng: &mut crate::rng::Rng) -> [f64; 1] {
            use rand::Rng as _;
            [f64::from(rng.gen_range(0..1u8))]
        }

        fn observe(&self, s: &[f64; 1]) -> [f32; 2] {
            [s[0] as f32, (s[0] * s[0]) as f32]
        }

        fn step(&self, s: &[f64; 1], action: u32) -> DynamicsStep<[f64; 1]> {
            let state = [s[0] + f64::from(action)];
            DynamicsStep {
                state,
                reward: 0.5,
                terminated: state[0] >= 3.0,
            }
        }
    }

    #[test]
    fn the_shell_counts_steps_truncates_and_observes() {
        let mut env = ClassicControl::<Counter>::new();
        assert_eq!(
            (env.state(), env.observation()),
            ([-1.0], &[-1.0f32, 1.0][..])
        );
        assert_eq!(
            (env.id(), env.observation_dim(), env.num_actions()),
            ("Counter-v0", 2, 2)
        );
        env.reset(7).unwrap();
        assert_eq!(env.state(), [0.0]);
        let outs: Vec<_> = (0..4).map(|_| env.step(1).unwrap()).collect();
        assert_eq!(env.observation(), [4.0, 16.0]);
        assert_eq!(env.steps(), 4);
        let flags: Vec<_> = outs.iter().map(|o| (o.terminated, o.truncated)).collect();
        // Terminated from 3 on; truncated on the 4th step together with terminated.
        assert_eq!(
            flags,
            [(false, false), (false, false), (true, false), (true, true)]
        );
        // set_state restarts the count.
        env.set_state([2.0]);
        assert_eq!((env.steps(), env.observation()), (0, &[2.0f32, 4.0][..]));
        assert!(!env.step(0).unwrap().truncated);
        let err = env.step(2).unwrap_err().to_string();
        assert_eq!(
            err,
            "Counter-v0: action 2 is out of range (expected 0 or 1)"
        );
        assert_eq!(env.steps(), 1, "a rejected action is not a step");
    }

    #[test]
    fn the_action_range_reads_like_the_old_messages() {
        assert_eq!(expected_actions(2), "0 or 1");
        assert_eq!(expected_actions(3), "0, 1 or 2");
        assert_eq!(expected_actions(1), "0");
    }
}
