//! The native Acrobot-v1 and MountainCar-v0 against trajectories recorded from gymnasium
//! (`tests/fixtures/make_classic_control_fixture.py`): same initial state, same actions ⇒ the
//! same states, observations, rewards and termination/truncation flags at every step, and the
//! heuristic experts pick the recorded action wherever they drove the episode.
//!
//! Agreement is bit for bit (same constants, same operation order, same libm), with one
//! exception: right after `reset`, gymnasium's Acrobot state is `float32`, so numpy evaluates
//! the initial observation's cos/sin in single precision with its own SIMD routines, while the
//! native env evaluates them in `f64` and rounds; those four numbers may differ by one `f32`
//! ulp (none does in the recorded episodes). Every later observation comes from a `float64`
//! state on both sides and agrees exactly. One Acrobot episode starts from a state where
//! numpy's `x**2` (libm `pow`, not always correctly rounded) and `x * x` lead to different next
//! states, so squaring with `x * x` natively would fail here.

mod common;

use common::floats;
use usn_core::env::{Acrobot, Env, MountainCar, StepOutcome};
use usn_core::expert::{AcrobotHeuristic, MountainCarHeuristic};
use usn_core::policy::Policy;

fn f32s(v: &serde_json::Value) -> Vec<f32> {
    floats(v).iter().map(|&x| x as f32).collect()
}

/// Distance in units in the last place between two finite `f32`s of the same sign.
fn ulps(a: f32, b: f32) -> u32 {
    assert_eq!(a.is_sign_negative(), b.is_sign_negative(), "{a} vs {b}");
    a.to_bits().abs_diff(b.to_bits())
}

/// What one environment needs for the replay.
trait Replay: Env {
    fn new_at(state: &[f64]) -> Self;
    fn exact_state(&self) -> Vec<f64>;
    fn expert(obs: &[f32]) -> u32;
}

impl Replay for Acrobot {
    fn new_at(s: &[f64]) -> Self {
        let mut env = Acrobot::new();
        env.set_state([s[0], s[1], s[2], s[3]]);
        env
    }
    fn exact_state(&self) -> Vec<f64> {
        self.state().to_vec()
    }
    fn expert(obs: &[f32]) -> u32 {
        AcrobotHeuristic.act(obs)
    }
}

impl Replay for MountainCar {
    fn new_at(s: &[f64]) -> Self {
        let mut env = MountainCar::new();
        env.set_state([s[0], s[1]]);
        env
    }
    fn exact_state(&self) -> Vec<f64> {
        self.state().to_vec()
    }
    fn expert(obs: &[f32]) -> u32 {
        MountainCarHeuristic.act(obs)
    }
}

#[derive(Debug, Default)]
struct Counts {
    steps: usize,
    terminated: usize,
    truncated: usize,
    expert_checked: usize,
    initial_obs_ulps: u32,
}

/// Replay every episode of `episodes` on `E`, asserting agreement; `initial_obs_ulps` is the
/// tolerance (in `f32` ulps) on the observation right after a gymnasium `reset`.
fn replay<E: Replay>(episodes: &serde_json::Value, initial_obs_ulps: u32) -> Counts {
    let mut c = Counts::default();
    for ep in episodes.as_array().unwrap() {
        let tag = format!("{} seed {} ({})", ep["policy"], ep["seed"], ep["start"]);
        let mut env = E::new_at(&floats(&ep["initial_state"]));
        let want = f32s(&ep["initial_obs"]);
        let tol = if ep["start"] == "reset" {
            initial_obs_ulps
        } else {
            0
        };
        for (k, (&got, &w)) in env.observation().iter().zip(&want).enumerate() {
            let d = ulps(got, w);
            assert!(d <= tol, "{tag} initial obs[{k}]: {got} vs {w}");
            c.initial_obs_ulps = c.initial_obs_ulps.max(d);
        }
        for (t, step) in ep["steps"].as_array().unwrap().iter().enumerate() {
            let action = step["action"].as_u64().unwrap() as u32;
            if ep["policy"] == "heuristic" {
                assert_eq!(
                    E::expert(env.observation()),
                    action,
                    "{tag} step {t}: expert disagrees"
                );
                c.expert_checked += 1;
            }
            let out: StepOutcome = env.step(action).unwrap();
            let want = floats(&step["state"]);
            let got = env.exact_state();
            assert_eq!(got.len(), want.len());
            for (k, (&g, &w)) in got.iter().zip(&want).enumerate() {
                // Bit for bit: same constants, same operation order, same libm.
                assert_eq!(
                    g.to_bits(),
                    w.to_bits(),
                    "{tag} step {t} state[{k}]: {g} vs {w}"
                );
            }
            assert_eq!(
                env.observation(),
                f32s(&step["obs"]).as_slice(),
                "{tag} step {t}"
            );
            assert_eq!(
                out.reward,
                step["reward"].as_f64().unwrap(),
                "{tag} step {t}"
            );
            assert_eq!(
                out.terminated,
                step["terminated"].as_bool().unwrap(),
                "{tag} step {t}"
            );
            assert_eq!(
                out.truncated,
                step["truncated"].as_bool().unwrap(),
                "{tag} step {t}"
            );
            c.steps += 1;
            c.terminated += usize::from(out.terminated);
            c.truncated += usize::from(out.truncated);
        }
    }
    c
}

/// The fixture's own count of an edge case (computed by the generator from gymnasium's states).
fn covered(fx: &serde_json::Value, env: &str, what: &str) -> u64 {
    fx["coverage"][env][what].as_u64().unwrap()
}

#[test]
fn acrobot_replays_gymnasium_trajectories_exactly() {
    let fx = common::fixture("classic_control_gymnasium.json");
    let c = replay::<Acrobot>(&fx["acrobot"], 1);
    println!("Acrobot-v1: {c:?}");
    // Both ways an episode ends, both velocity bounds and angle wrapping are exercised.
    assert!(
        c.steps > 700 && c.terminated >= 5 && c.truncated >= 1 && c.expert_checked > 200,
        "{c:?}"
    );
    for what in ["bound_vel1", "bound_vel2", "wrap"] {
        assert!(covered(&fx, "Acrobot-v1", what) >= 2, "{what}");
    }
}

#[test]
fn mountain_car_replays_gymnasium_trajectories_exactly() {
    let fx = common::fixture("classic_control_gymnasium.json");
    let c = replay::<MountainCar>(&fx["mountain_car"], 0);
    println!("MountainCar-v0: {c:?}");
    // Both ways an episode ends, velocity clipping and the left wall are exercised.
    assert!(
        c.steps > 800 && c.terminated >= 5 && c.truncated >= 2 && c.expert_checked > 400,
        "{c:?}"
    );
    for what in ["clip_vel", "left_wall"] {
        assert!(covered(&fx, "MountainCar-v0", what) >= 2, "{what}");
    }
}
