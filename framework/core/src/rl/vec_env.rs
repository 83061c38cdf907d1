//! Several copies of one environment stepped together (PPO's rollouts, GAIL's agent data):
//! one batch of actions in, one batch of observations out, each copy reset as soon as its
//! episode ends.
//!
//! Copies are stepped in order on the calling thread, so the result is a function of the
//! seed alone. Copy `i`'s `j`-th episode starts from `derive_seed(seed, ["env", i,
//! "episode", j])`. The environment's rewards are summed into episode returns for
//! **reporting** (a learner's progress); imitation learners never train on them (method §1).

use crate::env::{Env, EnvBuilder};
use crate::rng::derive_seed;

/// What one environment copy did in one step.
#[derive(Debug, Clone, PartialEq)]
pub struct CopyStep {
    /// The environment's reward (for reporting, or for RL from the true reward).
    pub reward: f32,
    /// The episode ended in a terminal state.
    pub terminated: bool,
    /// The episode was cut (time limit).
    pub truncated: bool,
    /// The observation the episode ended in, when it ended (the copy has been reset since,
    /// and [`VecEnv::observations`] holds the new episode's first one).
    pub final_observation: Option<Vec<f32>>,
}

/// A finished episode of one copy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Episode {
    /// The sum of the environment's rewards.
    pub ret: f64,
    /// Its number of steps.
    pub length: usize,
}

/// `n` copies of an environment, each in its own episode.
pub struct VecEnv {
    envs: Vec<Box<dyn Env>>,
    dim: usize,
    obs: Vec<f32>,
    seed: u64,
    episodes: Vec<u64>,
    running: Vec<(f64, usize)>,
    finished: Vec<Episode>,
}

impl VecEnv {
    /// `n` fresh copies from `builder`, each reset to its first episode.
    pub fn new(builder: &EnvBuilder, n: usize, seed: u64) -> anyhow::Result<Self> {
        anyhow::ensure!(n > 0, "a vector of environments needs at least one copy");
        let envs = (0..n)
            .map(|_| builder.build())
            .collect::<anyhow::Result<Vec<_>>>()?;
        Self::from_envs(envs, seed)
    }

    /// The given copies (all of one environment), each reset to its first episode.
    pub fn from_envs(mut envs: Vec<Box<dyn Env>>, seed: u64) -> anyhow::Result<Self> {
        anyhow::ensure!(!envs.is_empty(), "a vector of environments needs a copy");
        let dim = envs[0].observation_dim();
        anyhow::ensure!(
            envs.iter().all(|e| e.observation_dim() == dim),
            "the copies' observations differ in length"
        );
        let mut obs = Vec::with_capacity(envs.len() * dim);
        for (i, env) in envs.iter_mut().enumerate() {
            env.reset(episode_seed(seed, i, 0))?;
            obs.extend_from_slice(env.observation());
        }
        let n = envs.len();
        Ok(Self {
            envs,
            dim,
            obs,
            seed,
            episodes: vec![0; n],
            running: vec![(0.0, 0); n],
            finished: Vec::new(),
        })
    }

    /// Number of copies.
    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// Whether there are no copies (never: construction needs one).
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// Observation length.
    pub fn observation_dim(&self) -> usize {
        self.dim
    }

    /// The observation's shape.
    pub fn observation_shape(&self) -> Vec<usize> {
        self.envs[0].observation_shape()
    }

    /// Number of actions.
    pub fn num_actions(&self) -> usize {
        self.envs[0].num_actions()
    }

    /// The copies' current observations, row-major `n × dim`.
    pub fn observations(&self) -> &[f32] {
        &self.obs
    }

    /// Apply one action per copy; a copy whose episode ends is reset to its next episode.
    ///
    /// # Panics
    /// If `actions` does not have one action per copy.
    pub fn step(&mut self, actions: &[u32]) -> anyhow::Result<Vec<CopyStep>> {
        assert_eq!(actions.len(), self.envs.len(), "one action per copy");
        let mut out = Vec::with_capacity(actions.len());
        for (i, (env, &a)) in self.envs.iter_mut().zip(actions).enumerate() {
            let s = env.step(a)?;
            let running = &mut self.running[i];
            running.0 += s.reward;
            running.1 += 1;
            let mut final_observation = None;
            if s.done() {
                final_observation = Some(env.observation().to_vec());
                self.finished.push(Episode {
                    ret: running.0,
                    length: running.1,
                });
                *running = (0.0, 0);
                self.episodes[i] += 1;
                env.reset(episode_seed(self.seed, i, self.episodes[i]))?;
            }
            self.obs[i * self.dim..(i + 1) * self.dim].copy_from_slice(env.observation());
            out.push(CopyStep {
                reward: s.reward as f32,
                terminated: s.terminated,
                truncated: s.truncated && !s.terminated,
                final_observation,
            });
        }
        Ok(out)
    }

    /// The episodes finished since the last call, in the order they finished.
    pub fn take_finished(&mut self) -> Vec<Episode> {
        std::mem::take(&mut self.finished)
    }
}

fn episode_seed(seed: u64, copy: usize, episode: u64) -> u64 {
    derive_seed(
        seed,
        &["env", &copy.to_string(), "episode", &episode.to_string()],
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::CartPole;

    fn cartpoles(n: usize, seed: u64) -> VecEnv {
        let envs: Vec<Box<dyn Env>> = (0..n)
            .map(|_| Box::new(CartPole::new()) as Box<dyn Env>)
            .collect();
        VecEnv::from_envs(envs, seed).unwrap()
    }

    /// Copies reset on their own when an episode ends; the final observation is the one the
    /// episode ended in; returns add up; the same seed replays the same steps.
    #[test]
    fn copies_reset_and_replay() {
        let mut a = cartpoles(3, 5);
        let mut b = cartpoles(3, 5);
        assert_eq!(a.observations(), b.observations());
        assert_ne!(&a.observations()[0..4], &a.observations()[4..8]);
        let mut ends = 0;
        let mut total = 0.0;
        for _ in 0..300 {
            // Always push right: episodes end quickly by the pole falling.
            let sa = a.step(&[1, 1, 1]).unwrap();
            let sb = b.step(&[1, 1, 1]).unwrap();
            assert_eq!(sa, sb);
            for s in &sa {
                total += f64::from(s.reward);
                if s.terminated || s.truncated {
                    ends += 1;
                    let last = s.final_observation.as_ref().unwrap();
                    // The pole fell or the cart left the track.
                    assert!(last[2].abs() > 0.2 || last[0].abs() > 2.4, "{last:?}");
                } else {
                    assert!(s.final_observation.is_none());
                }
            }
        }
        let episodes = a.take_finished();
        assert_eq!(episodes.len(), ends);
        assert!(ends > 10);
        let in_finished: f64 = episodes.iter().map(|e| e.ret).sum();
        assert!(in_finished <= total && total - in_finished < 3.0 * 200.0);
        assert!(a.take_finished().is_empty());
    }
}
