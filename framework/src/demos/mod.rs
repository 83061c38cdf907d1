//! Demonstrations (SPEC §1): transitions `(s, a, s', done)` recorded from an expert, with the
//! metadata SPEC §1 requires; collection, storage as `.npy` files plus `meta.json` (readable
//! with numpy), and a cache keyed by a hash of what produced them.

pub mod cache;
pub mod npy;

use crate::env::Env;
use crate::eval::mean_std;
use crate::expert::Policy;
use anyhow::{ensure, Context};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// How many demonstrations to collect.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Budget {
    /// This many transitions (the last episode is cut where the budget ends).
    Steps(usize),
    /// This many whole episodes.
    Episodes(usize),
}

/// What SPEC §1 requires a demonstration set to record about itself.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DemoMeta {
    /// Environment id.
    pub env_id: String,
    /// Expert id.
    pub expert_id: String,
    /// Episodes started (the last may be cut by a step budget).
    pub episodes: usize,
    /// Transitions recorded.
    pub steps: usize,
    /// Mean return of the expert's complete episodes (none when no episode completed).
    pub expert_return_mean: Option<f64>,
    /// Standard deviation (n − 1) of those returns.
    pub expert_return_std: Option<f64>,
    /// Returns of the complete episodes.
    pub episode_returns: Vec<f64>,
    /// The seed that produced the set (episode `i` starts from `derive_seed(seed, ["episode", i])`).
    pub seed: u64,
    /// Length of a state.
    pub state_dim: usize,
    /// The state's shape (`[state_dim]` for vectors, `[c, h, w]` for images); absent in sets
    /// written before shapes were recorded, which were all vectors (see [`DemoMeta::shape`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub state_shape: Vec<usize>,
    /// Number of actions.
    pub num_actions: usize,
}

impl DemoMeta {
    /// The state's shape: `state_shape`, or `[state_dim]` when it was not recorded.
    pub fn shape(&self) -> Vec<usize> {
        if self.state_shape.is_empty() {
            vec![self.state_dim]
        } else {
            self.state_shape.clone()
        }
    }
}

/// A demonstration set. Rewards are kept for reporting the expert's return only: no learner
/// reads them.
#[derive(Debug, Clone, PartialEq)]
pub struct Demonstrations {
    /// What produced the set.
    pub meta: DemoMeta,
    /// States, row-major `steps × state_dim`.
    pub states: Vec<f32>,
    /// The expert's actions.
    pub actions: Vec<u32>,
    /// Next states, row-major.
    pub next_states: Vec<f32>,
    /// Episode ended after this transition (terminated or truncated).
    pub dones: Vec<bool>,
    /// Rewards (reporting only).
    pub rewards: Vec<f32>,
}

impl Demonstrations {
    /// Number of transitions.
    pub fn len(&self) -> usize {
        self.actions.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }

    /// Roll out `expert` in `env` until `budget` is met.
    pub fn collect(
        env: &mut dyn Env,
        expert: &mut dyn Policy,
        expert_id: &str,
        budget: Budget,
        seed: u64,
    ) -> anyhow::Result<Self> {
        let d = env.observation_dim();
        let mut demos = Demonstrations {
            meta: DemoMeta {
                env_id: env.id().to_string(),
                expert_id: expert_id.to_string(),
                episodes: 0,
                steps: 0,
                expert_return_mean: None,
                expert_return_std: None,
                episode_returns: Vec::new(),
                seed,
                state_dim: d,
                state_shape: env.observation_shape(),
                num_actions: env.num_actions(),
            },
            states: Vec::new(),
            actions: Vec::new(),
            next_states: Vec::new(),
            dones: Vec::new(),
            rewards: Vec::new(),
        };
        let full = |demos: &Self| match budget {
            Budget::Steps(n) => demos.len() >= n,
            Budget::Episodes(n) => demos.meta.episodes >= n,
        };
        while !full(&demos) {
            let episode = demos.meta.episodes;
            env.reset(crate::rng::derive_seed(
                seed,
                &["episode", &episode.to_string()],
            ))
            .with_context(|| format!("resetting {} for episode {episode}", env.id()))?;
            demos.meta.episodes += 1;
            let mut total = 0.0;
            loop {
                let state = env.observation().to_vec();
                let action = expert.act(&state);
                let outcome = env.step(action)?;
                total += outcome.reward;
                demos.states.extend_from_slice(&state);
                demos.actions.push(action);
                demos.next_states.extend_from_slice(env.observation());
                demos.dones.push(outcome.done());
                demos.rewards.push(outcome.reward as f32);
                if outcome.done() {
                    demos.meta.episode_returns.push(total);
                    break;
                }
                if matches!(budget, Budget::Steps(n) if demos.len() >= n) {
                    break;
                }
            }
        }
        demos.meta.steps = demos.len();
        if !demos.meta.episode_returns.is_empty() {
            let (mean, std) = mean_std(&demos.meta.episode_returns);
            demos.meta.expert_return_mean = Some(mean);
            demos.meta.expert_return_std = Some(std);
        }
        Ok(demos)
    }

    /// Write the set into the folder `dir`: `states.npy` (f32, steps × dim), `actions.npy`
    /// (u32), `next_states.npy`, `dones.npy` (bool), `rewards.npy` (f32) and `meta.json`.
    pub fn save(&self, dir: &Path) -> anyhow::Result<()> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let (n, d) = (self.len(), self.meta.state_dim);
        npy::write_f32(&dir.join("states.npy"), &self.states, &[n, d])?;
        npy::write_u32(&dir.join("actions.npy"), &self.actions, &[n])?;
        npy::write_f32(&dir.join("next_states.npy"), &self.next_states, &[n, d])?;
        npy::write_bool(&dir.join("dones.npy"), &self.dones, &[n])?;
        npy::write_f32(&dir.join("rewards.npy"), &self.rewards, &[n])?;
        let meta = serde_json::to_string_pretty(&self.meta)?;
        std::fs::write(dir.join("meta.json"), meta + "\n")
            .with_context(|| format!("writing {}/meta.json", dir.display()))
    }

    /// Read a set written by [`Demonstrations::save`].
    pub fn load(dir: &Path) -> anyhow::Result<Self> {
        let meta_path = dir.join("meta.json");
        let meta: DemoMeta = serde_json::from_str(
            &std::fs::read_to_string(&meta_path)
                .with_context(|| format!("reading {}", meta_path.display()))?,
        )
        .with_context(|| format!("parsing {}", meta_path.display()))?;
        let (n, d) = (meta.steps, meta.state_dim);
        let demos = Self {
            states: npy::read_f32(&dir.join("states.npy"), &[n, d])?,
            actions: npy::read_u32(&dir.join("actions.npy"), &[n])?,
            next_states: npy::read_f32(&dir.join("next_states.npy"), &[n, d])?,
            dones: npy::read_bool(&dir.join("dones.npy"), &[n])?,
            rewards: npy::read_f32(&dir.join("rewards.npy"), &[n])?,
            meta,
        };
        ensure!(
            demos
                .actions
                .iter()
                .all(|&a| (a as usize) < demos.meta.num_actions),
            "{}: an action is out of range 0..{}",
            dir.display(),
            demos.meta.num_actions
        );
        Ok(demos)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::CartPole;
    use crate::expert::CartPoleHeuristic;

    #[test]
    fn collect_by_steps_and_episodes_and_round_trip() {
        let mut env = CartPole::new();
        let d = Demonstrations::collect(
            &mut env,
            &mut CartPoleHeuristic,
            "heuristic",
            Budget::Steps(1200),
            3,
        )
        .unwrap();
        assert_eq!(d.len(), 1200);
        assert_eq!(d.meta.episodes, 3); // 500 + 500 + 200 (cut)
        assert_eq!(d.meta.episode_returns, vec![500.0, 500.0]);
        assert_eq!(d.states.len(), 1200 * 4);
        // s'_i = s_{i+1} inside an episode.
        assert_eq!(&d.next_states[..4], &d.states[4..8]);
        let e = Demonstrations::collect(
            &mut env,
            &mut CartPoleHeuristic,
            "heuristic",
            Budget::Episodes(2),
            3,
        )
        .unwrap();
        assert_eq!(e.len(), 1000);
        assert_eq!(&e.states[..], &d.states[..4000]);

        let dir = tempfile::tempdir().unwrap();
        d.save(dir.path()).unwrap();
        assert_eq!(Demonstrations::load(dir.path()).unwrap(), d);
    }
}
