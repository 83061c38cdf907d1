//! The native CartPole-v1 and CartPole-v0 against trajectories recorded from gymnasium
//! (`tests/fixtures/make_cartpole_fixture.py [CartPole-v0]`): same initial state, same actions
//! ⇒ the same states, observations, rewards and termination/truncation flags at every step.

mod common;

use common::floats;
use usn_core::env::{CartPole, CartPoleV0, Env};
use usn_core::expert::CartPoleHeuristic;
use usn_core::policy::Policy;

#[test]
fn replays_gymnasium_trajectories_exactly() {
    let (steps, truncations, terminations) = replay("cartpole_gymnasium.json", CartPole::new);
    // The fixture covers both ways an episode ends.
    assert!(
        steps > 1000 && truncations >= 2 && terminations >= 4,
        "{steps} {truncations} {terminations}"
    );
}

/// CartPole-v0: the same dynamics, truncated after 200 steps (the heuristic's episodes).
#[test]
fn replays_gymnasium_v0_trajectories_exactly() {
    let (steps, truncations, terminations) = replay("cartpole_v0_gymnasium.json", CartPoleV0::new);
    assert!(
        steps > 400 && truncations >= 2 && terminations >= 4,
        "{steps} {truncations} {terminations}"
    );
}

/// Replays every episode of `fixture` in environments from `make`; returns the number of
/// steps, truncations and terminations seen.
fn replay<D>(
    fixture: &str,
    make: fn() -> usn_core::env::classic::ClassicControl<D>,
) -> (usize, usize, usize)
where
    D: usn_core::env::classic::Dynamics<State = [f64; 4], Observation = [f32; 4]>,
{
    let fx = common::fixture(fixture);
    let episodes = fx["episodes"].as_array().unwrap();
    let (mut steps, mut truncations, mut terminations) = (0, 0, 0);
    for ep in episodes {
        let s0 = floats(&ep["initial_state"]);
        let mut env = make();
        env.set_state([s0[0], s0[1], s0[2], s0[3]]);
        let obs0 = floats(&ep["initial_obs"]);
        assert_eq!(
            env.observation(),
            obs0.iter()
                .map(|&x| x as f32)
                .collect::<Vec<_>>()
                .as_slice()
        );
        for (t, step) in ep["steps"].as_array().unwrap().iter().enumerate() {
            let action = step["action"].as_u64().unwrap() as u32;
            if ep["policy"] == "heuristic" {
                assert_eq!(
                    CartPoleHeuristic.act(env.observation()),
                    action,
                    "seed {} step {t}: expert disagrees",
                    ep["seed"]
                );
            }
            let out = env.step(action).unwrap();
            let want = floats(&step["state"]);
            for (k, (&got, &w)) in env.state().iter().zip(&want).enumerate() {
                // Bit-for-bit: same constants, same operation order, same libm.
                assert_eq!(
                    got.to_bits(),
                    w.to_bits(),
                    "seed {} step {t} state[{k}]: {got} vs {w}",
                    ep["seed"]
                );
            }
            let obs: Vec<f32> = floats(&step["obs"]).iter().map(|&x| x as f32).collect();
            assert_eq!(
                env.observation(),
                obs.as_slice(),
                "seed {} step {t}",
                ep["seed"]
            );
            assert_eq!(out.reward, step["reward"].as_f64().unwrap());
            assert_eq!(
                out.terminated,
                step["terminated"].as_bool().unwrap(),
                "seed {} step {t}",
                ep["seed"]
            );
            assert_eq!(
                out.truncated,
                step["truncated"].as_bool().unwrap(),
                "seed {} step {t}",
                ep["seed"]
            );
            steps += 1;
            truncations += usize::from(out.truncated);
            terminations += usize::from(out.terminated);
        }
    }
    (steps, truncations, terminations)
}
