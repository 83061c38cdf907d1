//! A DQN expert (Mnih et al. 2015, "Human-level control through deep reinforcement
//! learning") for environments without a heuristic: an MLP Q-network ([`Mlp`]) trained with
//! Adam on the Huber TD loss ([`td_huber_loss`]) against a target network copied every
//! `target_update` steps, from a uniform replay buffer, with ε-greedy exploration decaying
//! linearly. The TD target is `r + γ·(1 − terminated)·max_a' Q_target(s', a')`: a time-limit
//! truncation is not a terminal state, so it still bootstraps.
//!
//! Training is deterministic from `seed`. The trained network is cached with its measured
//! mean return under `<cache>/experts/<hash>.{safetensors,json}`, the hash covering the
//! environment id, its parameters and the DQN parameters; a later build loads it. The
//! expert itself is the greedy policy `argmax_a Q(s, a)`.

use crate::env::Env;
use crate::nn::{td_huber_loss, Adam, AdamConfig, InferenceMlp, Mlp};
use anyhow::{bail, Context};
use rand::Rng;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// Bump when the training procedure or the cache layout changes.
const FORMAT_VERSION: u32 = 1;

/// DQN's parameters (`[expert] params` of `kind = "dqn"`); every one has a default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DqnParams {
    /// Hidden layer widths of the Q-network.
    pub hidden: Vec<usize>,
    /// Adam's learning rate.
    pub lr: f32,
    /// Discount factor γ.
    pub gamma: f32,
    /// Transitions per gradient step.
    pub batch_size: usize,
    /// Replay buffer capacity (oldest transitions are overwritten).
    pub buffer: usize,
    /// Environment steps of pure exploration before the first gradient step.
    pub learning_starts: usize,
    /// Total environment steps (one gradient step per step after `learning_starts`).
    pub train_steps: usize,
    /// The target network is copied from the online one every this many steps.
    pub target_update: usize,
    /// ε at step 0.
    pub epsilon_start: f64,
    /// ε after the decay.
    pub epsilon_end: f64,
    /// Fraction of `train_steps` over which ε decays linearly.
    pub epsilon_fraction: f64,
    /// Seed of the network, exploration, replay sampling and episodes.
    pub seed: u64,
    /// Greedy episodes measuring the trained policy's mean return.
    pub eval_episodes: usize,
    /// Training fails if the measured mean return is below this.
    pub min_return: f64,
}

impl Default for DqnParams {
    fn default() -> Self {
        Self {
            hidden: vec![64, 64],
            lr: 3e-4,
            gamma: 0.99,
            batch_size: 128,
            buffer: 50_000,
            learning_starts: 1_000,
            train_steps: 40_000,
            target_update: 500,
            epsilon_start: 1.0,
            epsilon_end: 0.01,
            epsilon_fraction: 0.1,
            seed: 0,
            eval_episodes: 20,
            min_return: f64::MIN,
        }
    }
}

impl DqnParams {
    /// Reject out-of-range values, naming the parameter.
    pub fn check(&self) -> Result<(), String> {
        let bad = |what: &str, v: String, want: &str| Err(format!("`{what}` = {v}: {want}"));
        if self.hidden.is_empty() || self.hidden.contains(&0) {
            return bad(
                "hidden",
                format!("{:?}", self.hidden),
                "need ≥ 1 positive widths",
            );
        }
        if !(self.lr > 0.0 && self.lr.is_finite()) {
            return bad("lr", self.lr.to_string(), "must be > 0");
        }
        if !(0.0..=1.0).contains(&self.gamma) {
            return bad("gamma", self.gamma.to_string(), "must be in [0, 1]");
        }
        for (what, v) in [
            ("batch_size", self.batch_size),
            ("buffer", self.buffer),
            ("train_steps", self.train_steps),
            ("target_update", self.target_update),
            ("eval_episodes", self.eval_episodes),
        ] {
            if v == 0 {
                return bad(what, v.to_string(), "must be ≥ 1");
            }
        }
        if self.batch_size > self.buffer {
            return bad(
                "batch_size",
                self.batch_size.to_string(),
                "must be ≤ `buffer`",
            );
        }
        if self.learning_starts < self.batch_size {
            return bad(
                "learning_starts",
                self.learning_starts.to_string(),
                "must be ≥ `batch_size`",
            );
        }
        for (what, v) in [
            ("epsilon_start", self.epsilon_start),
            ("epsilon_end", self.epsilon_end),
            ("epsilon_fraction", self.epsilon_fraction),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return bad(what, v.to_string(), "must be in [0, 1]");
            }
        }
        if self.min_return.is_nan() {
            return bad("min_return", "NaN".into(), "must be a number");
        }
        Ok(())
    }

    /// ε at environment step `t`: linear from `epsilon_start` to `epsilon_end` over the first
    /// `epsilon_fraction·train_steps` steps, then constant.
    pub fn epsilon(&self, t: usize) -> f64 {
        let span = self.epsilon_fraction * self.train_steps as f64;
        let frac = if span <= 0.0 {
            1.0
        } else {
            (t as f64 / span).min(1.0)
        };
        self.epsilon_start + frac * (self.epsilon_end - self.epsilon_start)
    }
}

/// Whether a DQN was loaded from the cache or trained now.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// Read from the cache.
    Cached,
    /// Trained by this call (and stored).
    Trained,
}

/// A trained Q-network and its measured mean greedy return.
#[derive(Debug, Clone)]
pub struct TrainedDqn {
    /// The Q-network.
    pub q: Mlp,
    /// Mean return over `eval_episodes` greedy episodes.
    pub mean_return: f64,
    /// Cached or trained now.
    pub source: Source,
}

impl TrainedDqn {
    /// The greedy policy `argmax_a Q(s, a)`.
    pub fn policy(&self) -> InferenceMlp {
        self.q.to_inference()
    }
}

/// The expert cache folder: `$USN_CACHE_DIR/experts`, else `.usn-cache/experts`.
pub fn default_cache_dir() -> PathBuf {
    std::env::var_os("USN_CACHE_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(".usn-cache"))
        .join("experts")
}

/// The cache key: SHA-256 (first 16 bytes, hex) of the canonical JSON of the format version,
/// environment id, environment parameters and DQN parameters.
pub fn cache_key(env_id: &str, env_params: &toml::Table, params: &DqnParams) -> String {
    let text = serde_json::json!({
        "format": FORMAT_VERSION,
        "expert": "dqn",
        "env": env_id,
        "env_params": env_params,
        "params": params,
    })
    .to_string();
    Sha256::digest(text.as_bytes())
        .iter()
        .take(16)
        .map(|b| format!("{b:02x}"))
        .collect()
}

#[derive(Serialize, Deserialize)]
struct CacheMeta {
    env: String,
    params: DqnParams,
    mean_return: f64,
}

/// Load the DQN for `(env_id, env_params, params)` from `cache_dir`, or train it on a fresh
/// environment from `make_env` (and store it, atomically). Fails if the mean return is below
/// `params.min_return`.
pub fn load_or_train(
    cache_dir: &Path,
    env_id: &str,
    env_params: &toml::Table,
    params: &DqnParams,
    make_env: impl Fn() -> anyhow::Result<Box<dyn Env>>,
) -> anyhow::Result<TrainedDqn> {
    params.check().map_err(anyhow::Error::msg)?;
    let key = cache_key(env_id, env_params, params);
    let (weights, meta_path) = (
        cache_dir.join(format!("{key}.safetensors")),
        cache_dir.join(format!("{key}.json")),
    );
    if meta_path.exists() && weights.exists() {
        let meta: CacheMeta = serde_json::from_str(
            &std::fs::read_to_string(&meta_path)
                .with_context(|| format!("reading {}", meta_path.display()))?,
        )
        .with_context(|| format!("parsing {}", meta_path.display()))?;
        let q = Mlp::load(&weights, params.seed)?;
        return Ok(TrainedDqn {
            q,
            mean_return: meta.mean_return,
            source: Source::Cached,
        });
    }
    let mut env = make_env()?;
    let q = train(env.as_mut(), params)?;
    let eval_seeds: Vec<u64> = (0..params.eval_episodes as u64)
        .map(|k| crate::rng::derive_seed(params.seed, &["dqn", "eval"]).wrapping_add(k))
        .collect();
    let returns = crate::eval::evaluate(env.as_mut(), &mut q.to_inference(), &eval_seeds)?;
    let mean_return = returns.iter().sum::<f64>() / returns.len() as f64;
    if mean_return < params.min_return {
        bail!(
            "DQN on {env_id}: the trained policy's mean return over {} episodes is \
             {mean_return:.1}, below `min_return` = {}; train longer (`train_steps`) or tune it",
            params.eval_episodes,
            params.min_return
        );
    }
    std::fs::create_dir_all(cache_dir)
        .with_context(|| format!("creating {}", cache_dir.display()))?;
    let tmp = |p: &Path| {
        let mut name = p.file_name().expect("a file name").to_os_string();
        name.push(format!(".tmp-{}", std::process::id()));
        p.with_file_name(name)
    };
    q.save(&tmp(&weights))?;
    let meta = CacheMeta {
        env: env_id.into(),
        params: params.clone(),
        mean_return,
    };
    std::fs::write(tmp(&meta_path), serde_json::to_string_pretty(&meta)? + "\n")?;
    // Weights first: an entry counts once its JSON exists.
    std::fs::rename(tmp(&weights), &weights)?;
    std::fs::rename(tmp(&meta_path), &meta_path)?;
    Ok(TrainedDqn {
        q,
        mean_return,
        source: Source::Trained,
    })
}

/// Register expert `dqn` for every environment registered so far under an exact id (the
/// native ones in [`crate::registry::Registry::builtin`]). The factory trains (or loads from
/// [`default_cache_dir`]) a DQN on a fresh environment built with empty parameters (expert
/// factories do not see the recipe's `[env] params`; the native environments take none) and
/// returns its greedy policy.
pub fn register(r: &mut crate::registry::Registry) {
    use crate::registry::Category;
    let ids: Vec<String> = r
        .names(Category::Env)
        .into_iter()
        .filter(|id| !id.ends_with("<id>"))
        .collect();
    let envs: std::collections::BTreeMap<String, crate::registry::EnvFactory> = ids
        .iter()
        .filter_map(|id| Some((id.clone(), r.env(id)?.make)))
        .collect();
    let id_refs: Vec<&str> = ids.iter().map(String::as_str).collect();
    r.register_expert(
        "dqn",
        "DQN (Mnih et al. 2015) trained in-framework, cached under <cache>/experts; params: hidden, \
         lr, gamma, batch_size, buffer, learning_starts, train_steps, target_update, \
         epsilon_start/end/fraction, seed, eval_episodes, min_return",
        &id_refs,
        move |env_id, p| {
            let params: DqnParams = crate::registry::params_from_table(p)?;
            params.check()?;
            let make = envs
                .get(env_id)
                .ok_or_else(|| format!("dqn: no environment `{env_id}`"))?
                .clone();
            let none = toml::Table::new();
            let trained = load_or_train(&default_cache_dir(), env_id, &none, &params, || {
                make(&toml::Table::new())
            })
            .map_err(|e| format!("{e:#}"))?;
            Ok(Box::new(trained.policy()))
        },
    );
}

/// Uniform replay buffer of `(s, a, r, s', terminated)`, a ring of `capacity`.
struct Replay {
    dim: usize,
    capacity: usize,
    len: usize,
    next: usize,
    states: Vec<f32>,
    next_states: Vec<f32>,
    actions: Vec<u32>,
    rewards: Vec<f32>,
    terminated: Vec<bool>,
}

impl Replay {
    fn new(dim: usize, capacity: usize) -> Self {
        Self {
            dim,
            capacity,
            len: 0,
            next: 0,
            states: vec![0.0; dim * capacity],
            next_states: vec![0.0; dim * capacity],
            actions: vec![0; capacity],
            rewards: vec![0.0; capacity],
            terminated: vec![false; capacity],
        }
    }

    fn push(&mut self, s: &[f32], a: u32, r: f32, s2: &[f32], terminated: bool) {
        let i = self.next;
        self.states[i * self.dim..(i + 1) * self.dim].copy_from_slice(s);
        self.next_states[i * self.dim..(i + 1) * self.dim].copy_from_slice(s2);
        self.actions[i] = a;
        self.rewards[i] = r;
        self.terminated[i] = terminated;
        self.next = (i + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }
}

/// Train a Q-network on `env` with DQN; deterministic from `params.seed`.
pub fn train(env: &mut dyn Env, params: &DqnParams) -> anyhow::Result<Mlp> {
    params.check().map_err(anyhow::Error::msg)?;
    let (dim, n_actions) = (env.observation_dim(), env.num_actions());
    let mut sizes = vec![dim];
    sizes.extend(&params.hidden);
    sizes.push(n_actions);
    let mut q = Mlp::new(&sizes, 0.0, params.seed);
    let mut target = q.clone();
    let mut adam = Adam::new(
        &q,
        AdamConfig {
            lr: params.lr,
            ..AdamConfig::default()
        },
    );
    let mut rng = crate::rng::derived_rng(params.seed, &["dqn", "train"]);
    let episode_seed = crate::rng::derive_seed(params.seed, &["dqn", "episodes"]);
    let mut replay = Replay::new(dim, params.buffer);
    let b = params.batch_size;
    let (mut bs, mut bs2) = (vec![0.0f32; b * dim], vec![0.0f32; b * dim]);
    let (mut ba, mut by, mut bt) = (vec![0u32; b], vec![0.0f32; b], vec![false; b]);
    let mut episodes = 0u64;
    env.reset(episode_seed)?;
    let mut greedy = q.to_inference();
    let mut s = env.observation().to_vec();
    for t in 0..params.train_steps {
        let action = if rng.gen::<f64>() < params.epsilon(t) {
            rng.gen_range(0..n_actions as u32)
        } else {
            crate::nn::argmax(&greedy.logits(&s)) as u32
        };
        let out = env.step(action)?;
        let s2 = env.observation().to_vec();
        replay.push(&s, action, out.reward as f32, &s2, out.terminated);
        if out.done() {
            episodes += 1;
            env.reset(episode_seed.wrapping_add(episodes))?;
            s = env.observation().to_vec();
        } else {
            s = s2;
        }
        if t + 1 >= params.learning_starts {
            for k in 0..b {
                let i = rng.gen_range(0..replay.len);
                bs[k * dim..(k + 1) * dim].copy_from_slice(&replay.states[i * dim..(i + 1) * dim]);
                bs2[k * dim..(k + 1) * dim]
                    .copy_from_slice(&replay.next_states[i * dim..(i + 1) * dim]);
                ba[k] = replay.actions[i];
                by[k] = replay.rewards[i];
                bt[k] = replay.terminated[i];
            }
            // y = r + γ·(1 − terminated)·max_a' Q_target(s', a').
            let next_q = target.logits(&bs2, b, false);
            for (k, row) in next_q.chunks(n_actions).enumerate() {
                if !bt[k] {
                    let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                    by[k] += params.gamma * max;
                }
            }
            let loss = td_huber_loss(q.forward_taped(&bs, b, false), &ba, &by);
            adam.step(&mut q, &loss.backward());
            greedy = q.to_inference();
        }
        if (t + 1) % params.target_update == 0 {
            target = q.clone();
        }
    }
    Ok(q)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::CartPole;

    /// The defaults with seed 0 reach 500 on CartPole in ≈ 10 s of release-mode training
    /// (seeds 1–3: 283, 201, 207).
    fn cartpole_params() -> DqnParams {
        DqnParams {
            min_return: 195.0,
            ..DqnParams::default()
        }
    }

    #[test]
    fn params_are_range_checked() {
        assert!(DqnParams::default().check().is_ok());
        let bad = DqnParams {
            gamma: 1.5,
            ..DqnParams::default()
        };
        assert!(bad.check().unwrap_err().contains("`gamma`"));
        let bad = DqnParams {
            learning_starts: 10,
            ..DqnParams::default()
        };
        assert!(bad.check().unwrap_err().contains("`learning_starts`"));
        let p = DqnParams::default();
        assert_eq!(p.epsilon(0), 1.0);
        assert!((p.epsilon(p.train_steps) - 0.01).abs() < 1e-12);
    }

    #[test]
    fn dqn_solves_cartpole_and_the_second_build_loads_the_cache() {
        let dir = tempfile::tempdir().unwrap();
        let params = cartpole_params();
        let make = || -> anyhow::Result<Box<dyn Env>> { Ok(Box::new(CartPole::new())) };
        let none = toml::Table::new();
        let start = std::time::Instant::now();
        let a = load_or_train(dir.path(), "CartPole-v1", &none, &params, make).unwrap();
        eprintln!(
            "DQN CartPole: mean return {} in {:.1?}",
            a.mean_return,
            start.elapsed()
        );
        assert_eq!(a.source, Source::Trained);
        assert!(a.mean_return >= 195.0, "{}", a.mean_return);
        let b = load_or_train(dir.path(), "CartPole-v1", &none, &params, || {
            panic!("must not train again")
        })
        .unwrap();
        assert_eq!(b.source, Source::Cached);
        assert_eq!(b.mean_return, a.mean_return);
        assert_eq!(a.q.named_parameters(), b.q.named_parameters());
    }
}
