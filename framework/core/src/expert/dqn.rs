//! A DQN expert (Mnih et al. 2015, "Human-level control through deep reinforcement
//! learning") for environments without a heuristic: an MLP Q-network ([`Network`]) trained with
//! Adam on the Huber TD loss ([`td_huber_loss`]) against a target network copied every
//! `target_update` steps, from a uniform replay buffer, with ε-greedy exploration decaying
//! linearly. The TD target is `r + γ·(1 − terminated)·max_a' Q_target(s', a')`: a time-limit
//! truncation is not a terminal state, so it still bootstraps. The replay buffer, the TD
//! targets and the target network's copy schedule are [`crate::rl`]'s.
//!
//! Options beyond the 2015 algorithm, all off by default (the defaults train exactly as before
//! they existed, and keep their cache keys):
//!
//! - `train_freq` / `gradient_steps`: `gradient_steps` gradient steps every `train_freq`
//!   environment steps (Mnih et al. 2015 update every 4 steps; Stable-Baselines3's `DQN` has
//!   the same two knobs, its `gradient_steps = -1` being `gradient_steps = train_freq` here);
//! - `double_dqn`: the Double DQN target (van Hasselt, Guez & Silver 2016, "Deep Reinforcement
//!   Learning with Double Q-learning"), `r + γ·(1 − terminated)·Q_target(s', argmax_a' Q(s', a'))`:
//!   the online network picks the action, the target network values it, which removes most of
//!   the max operator's over-estimation;
//! - `checkpoint_every`: keep the best of periodic greedy evaluations instead of the last
//!   network (what Stable-Baselines3's `EvalCallback` with `best_model_save_path` does, and
//!   how rl-baselines3-zoo keeps `best_model`): DQN's greedy return fluctuates strongly during
//!   training (LunarLander, seed 0, checkpoints 10 K steps apart: 118, −9, 258, 226, 211), so
//!   the last network is a lottery. The checkpoints are measured on
//!   episode seeds of their own; the returned network's `mean_return` is measured afterwards
//!   on the independent `eval_episodes` seeds, so it carries no selection bias.
//!
//! Training is deterministic from `seed`. The trained network is cached with its measured
//! mean return under `<cache_dir>/experts/<hash>.{safetensors,json}` (`cache_dir` being the
//! recipe's `experiment.cache_dir`), the hash covering the environment id, its `[env] params`
//! and the DQN parameters; a later build loads it. The expert itself is the greedy policy
//! `argmax_a Q(s, a)`. It is registered for every environment ([`crate::builtins`]); a recipe's
//! validation only checks its parameters ([`DqnParams::check`]), training happens when the
//! demonstrations are first collected.

use crate::env::Env;
use crate::expert::ExpertArgs;
use crate::nn::{td_huber_loss, Adam, AdamConfig, Architecture, InferenceMlp, Network, TorsoKind};
use crate::params::{params_from_table, ParamError};
use crate::policy::Policy;
use crate::rl::{td_targets, Batch, NextAction, ReplayBuffer, TargetNetwork};
use anyhow::{bail, ensure, Context};
use rand::Rng;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::path::Path;

/// Bump when the training procedure or the cache layout changes.
const FORMAT_VERSION: u32 = 1;

/// DQN's parameters (`[expert] params` of `kind = "dqn"`); every one has a default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DqnParams {
    /// The Q-network's torso (default `auto`: the Nature-DQN convolutions for image
    /// observations such as `atari = true`'s 4 × 84 × 84 frames, none for vectors).
    #[serde(skip_serializing_if = "is_auto")]
    pub torso: TorsoKind,
    /// Hidden layer widths of the Q-network's dense part (the Nature DQN has `[512]` after
    /// its torso).
    pub hidden: Vec<usize>,
    /// Adam's learning rate.
    pub lr: f32,
    /// Discount factor γ.
    pub gamma: f32,
    /// Transitions per gradient step.
    pub batch_size: usize,
    /// Replay buffer capacity (oldest transitions are overwritten). The ring reserves
    /// `2 × buffer × observation size` bytes for frames of `k / 255` values (Atari's: ≈ 56 KB
    /// a transition), four times that for `f32` observations ([`ReplayBuffer::bytes`]); the
    /// operating system commits it as it fills. [`MAX_BUFFER`] bounds the count, not the
    /// memory: size it to the machine.
    pub buffer: usize,
    /// Environment steps of pure exploration before the first gradient step.
    pub learning_starts: usize,
    /// Total environment steps.
    pub train_steps: usize,
    /// Environment steps between two updates: after `learning_starts`, every `train_freq`-th
    /// step runs `gradient_steps` gradient steps (default 1 and 1: one gradient step per
    /// environment step; Stable-Baselines3's `train_freq`).
    #[serde(skip_serializing_if = "is_default_train_freq")]
    pub train_freq: usize,
    /// Gradient steps per update (default 1; Stable-Baselines3's `gradient_steps`, whose −1
    /// is `gradient_steps = train_freq` here).
    #[serde(skip_serializing_if = "is_default_gradient_steps")]
    pub gradient_steps: usize,
    /// Double DQN targets (van Hasselt et al. 2016): the online network chooses the next
    /// action, the target network values it. Default false (the 2015 max target).
    #[serde(skip_serializing_if = "is_false")]
    pub double_dqn: bool,
    /// Every this many environment steps (at the end of the episode then running), measure
    /// the greedy policy on `checkpoint_episodes` episodes and keep the best network; training
    /// returns the best of these and the final network. 0 (default): off, the final network.
    #[serde(skip_serializing_if = "is_zero")]
    pub checkpoint_every: usize,
    /// Greedy episodes per checkpoint evaluation (default 10; their seeds are distinct from
    /// those of `eval_episodes`).
    #[serde(skip_serializing_if = "is_default_checkpoint_episodes")]
    pub checkpoint_episodes: usize,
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

// Options added after the first cached networks are left out of their serialisation (the
// cache key) at their defaults, so those networks keep their keys.
fn is_auto(v: &TorsoKind) -> bool {
    *v == TorsoKind::Auto
}

const DEFAULT_TRAIN_FREQ: usize = 1;
const DEFAULT_GRADIENT_STEPS: usize = 1;
const DEFAULT_CHECKPOINT_EPISODES: usize = 10;

fn is_default_train_freq(v: &usize) -> bool {
    *v == DEFAULT_TRAIN_FREQ
}

fn is_default_gradient_steps(v: &usize) -> bool {
    *v == DEFAULT_GRADIENT_STEPS
}

fn is_default_checkpoint_episodes(v: &usize) -> bool {
    *v == DEFAULT_CHECKPOINT_EPISODES
}

fn is_false(v: &bool) -> bool {
    !*v
}

fn is_zero(v: &usize) -> bool {
    *v == 0
}

impl Default for DqnParams {
    fn default() -> Self {
        Self {
            torso: TorsoKind::Auto,
            hidden: vec![64, 64],
            lr: 3e-4,
            gamma: 0.99,
            batch_size: 128,
            buffer: 50_000,
            learning_starts: 1_000,
            train_steps: 40_000,
            train_freq: DEFAULT_TRAIN_FREQ,
            gradient_steps: DEFAULT_GRADIENT_STEPS,
            double_dqn: false,
            checkpoint_every: 0,
            checkpoint_episodes: DEFAULT_CHECKPOINT_EPISODES,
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

/// The most environment steps a DQN may count to (`train_steps`, `learning_starts`,
/// `train_freq`, `target_update`, `checkpoint_every`); the Nature DQN trained 50 M.
pub const MAX_STEPS: usize = 1_000_000_000;

/// The largest replay `buffer` (the Nature DQN's held 1 M transitions): a bound on the count
/// only; the memory it takes depends on the observations ([`DqnParams::buffer`]).
pub const MAX_BUFFER: usize = 10_000_000;

/// The largest `batch_size`.
pub const MAX_BATCH_SIZE: usize = 1_000_000;

/// The most `gradient_steps` per update.
pub const MAX_GRADIENT_STEPS: usize = 100_000;

/// The most `eval_episodes` and `checkpoint_episodes`.
pub const MAX_EPISODES: usize = 100_000;

impl DqnParams {
    /// Reject out-of-range values, naming the parameter; every count has an upper bound
    /// ([`MAX_STEPS`], [`MAX_BUFFER`], [`MAX_BATCH_SIZE`], [`MAX_GRADIENT_STEPS`],
    /// [`MAX_EPISODES`], [`crate::params::check_hidden_bounds`]).
    pub fn check(&self) -> Result<(), ParamError> {
        let bad = |what: &str, v: String, want: &str| {
            Err(ParamError::param(what, format!("`{what}` = {v}: {want}")))
        };
        if self.hidden.is_empty() || self.hidden.contains(&0) {
            return bad(
                "hidden",
                crate::params::clip(&format!("{:?}", self.hidden)),
                "need ≥ 1 positive widths",
            );
        }
        crate::params::check_hidden_bounds("hidden", &self.hidden)?;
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
            ("train_freq", self.train_freq),
            ("gradient_steps", self.gradient_steps),
            ("target_update", self.target_update),
            ("eval_episodes", self.eval_episodes),
            ("checkpoint_episodes", self.checkpoint_episodes),
        ] {
            if v == 0 {
                return bad(what, v.to_string(), "must be ≥ 1");
            }
        }
        for (what, v, max) in [
            ("train_steps", self.train_steps, MAX_STEPS),
            ("learning_starts", self.learning_starts, MAX_STEPS),
            ("train_freq", self.train_freq, MAX_STEPS),
            ("target_update", self.target_update, MAX_STEPS),
            ("checkpoint_every", self.checkpoint_every, MAX_STEPS),
            ("buffer", self.buffer, MAX_BUFFER),
            ("batch_size", self.batch_size, MAX_BATCH_SIZE),
            ("gradient_steps", self.gradient_steps, MAX_GRADIENT_STEPS),
            ("eval_episodes", self.eval_episodes, MAX_EPISODES),
            (
                "checkpoint_episodes",
                self.checkpoint_episodes,
                MAX_EPISODES,
            ),
        ] {
            if v > max {
                return bad(what, v.to_string(), &format!("must be at most {max}"));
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
pub enum DqnOrigin {
    /// Read from the cache.
    Cached,
    /// Trained by this call (and stored).
    Trained,
}

/// A trained Q-network and its measured mean greedy return.
#[derive(Debug, Clone)]
pub struct TrainedDqn {
    /// The Q-network.
    pub q: Network,
    /// Mean return over `eval_episodes` greedy episodes.
    pub mean_return: f64,
    /// Seconds its training took (recorded in the cache; `None` in entries older than it).
    pub train_seconds: Option<f64>,
    /// Cached or trained now.
    pub source: DqnOrigin,
}

impl TrainedDqn {
    /// The greedy policy `argmax_a Q(s, a)`.
    pub fn policy(&self) -> Box<dyn Policy> {
        self.q.greedy_policy()
    }
}

/// The cache key: SHA-256 (first 16 bytes, hex) of the canonical JSON of the format version,
/// environment id, environment parameters, DQN parameters and (when not native) this thread's
/// arithmetic ([`crate::nn::arith`]), in which the network trains.
pub fn cache_key(env_id: &str, env_params: &toml::Table, params: &DqnParams) -> String {
    let mut description = serde_json::json!({
        "format": FORMAT_VERSION,
        "expert": "dqn",
        "env": env_id,
        "env_params": env_params,
        "params": params,
    });
    // The network trains in the calling thread's arithmetic: portable entries are other
    // entries; native ones keep the keys they had before portable became the default.
    if crate::nn::arith::arithmetic() != crate::nn::Arithmetic::Native {
        description["arithmetic"] = crate::nn::arith::arithmetic().name().into();
    }
    let text = description.to_string();
    Sha256::digest(text.as_bytes())
        .iter()
        .take(16)
        .map(|b| format!("{b:02x}"))
        .collect()
}

#[derive(Serialize, Deserialize)]
struct CacheMeta {
    env: String,
    #[serde(default)]
    env_params: toml::Table,
    params: DqnParams,
    mean_return: f64,
    #[serde(default)]
    train_seconds: Option<f64>,
    /// The network's architecture (absent in entries written before it was recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    architecture: Option<Architecture>,
}

/// Load the DQN for `(env_id, env_params, params)` from `cache_dir` (the folder holding the
/// entries, e.g. `<recipe cache_dir>/experts`), or train it on a fresh environment from
/// `make_env` (and store it, atomically). Fails if the mean return is below
/// `params.min_return`. Training reports its progress on stderr.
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
    if meta_path.exists() || weights.exists() {
        // An entry is used only when it is the network this key promises; a damaged, foreign
        // or edited one (another environment's network copied over the key, a truncated file)
        // is trained again and replaced, as a damaged demonstration set is collected again.
        match load_cached(&meta_path, &weights, env_id, env_params, params, &make_env) {
            Ok(trained) => return Ok(trained),
            Err(e) => eprintln!(
                "dqn: the cached network {} cannot be used ({}); training it again",
                weights.display(),
                crate::text::printable(&format!("{e:#}"))
            ),
        }
    } else {
        eprintln!(
            "dqn: no network for {env_id} in {} (key {key}): training {} steps",
            cache_dir.display(),
            params.train_steps
        );
    }
    let start = std::time::Instant::now();
    let mut env = make_env()?;
    let q = train_logged(env.as_mut(), params, true)?;
    let train_seconds = start.elapsed().as_secs_f64();
    let eval_seeds: Vec<u64> = (0..params.eval_episodes as u64)
        .map(|k| crate::rng::derive_seed(params.seed, &["dqn", "eval"]).wrapping_add(k))
        .collect();
    let returns = crate::eval::evaluate(env.as_mut(), q.greedy_policy().as_mut(), &eval_seeds)?;
    let mean_return = returns.iter().sum::<f64>() / returns.len() as f64;
    eprintln!(
        "dqn: {env_id}: trained in {train_seconds:.1} s; greedy mean return {mean_return:.1} \
         over {} episodes",
        params.eval_episodes
    );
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
    // Temporary names unique across the hosts and processes that may share this cache, then
    // renames: a reader sees no entry or a whole one (both writers' entries are identical).
    let suffix = crate::demos::cache::unique_suffix();
    let tmp = |p: &Path| {
        let mut name = p.file_name().expect("a file name").to_os_string();
        name.push(format!(".tmp-{suffix}"));
        p.with_file_name(name)
    };
    let (tmp_weights, tmp_meta) = (tmp(&weights), tmp(&meta_path));
    let stored = (|| -> anyhow::Result<()> {
        q.save(&tmp_weights)?;
        let meta = CacheMeta {
            env: env_id.into(),
            env_params: env_params.clone(),
            params: params.clone(),
            mean_return,
            train_seconds: Some(train_seconds),
            architecture: Some(q.architecture().clone()),
        };
        std::fs::write(&tmp_meta, serde_json::to_string_pretty(&meta)? + "\n")?;
        // Weights first: an entry counts once its JSON exists.
        std::fs::rename(&tmp_weights, &weights)?;
        std::fs::rename(&tmp_meta, &meta_path)?;
        Ok(())
    })();
    if let Err(e) = stored {
        std::fs::remove_file(&tmp_weights).ok();
        std::fs::remove_file(&tmp_meta).ok();
        return Err(e.context(format!(
            "storing the trained DQN in {}",
            cache_dir.display()
        )));
    }
    Ok(TrainedDqn {
        q,
        mean_return,
        train_seconds: Some(train_seconds),
        source: DqnOrigin::Trained,
    })
}

/// The largest cache entry's JSON read.
const MAX_CACHE_META_BYTES: u64 = crate::files::MIB;

/// The cache entry (`meta_path`, `weights`) if it holds a DQN trained for `(env_id,
/// env_params, params)` whose network has the architecture its entry records (entries from
/// before architectures were recorded: the one an environment from `make_env` gives); why
/// not otherwise. A cache hit builds no environment.
fn load_cached(
    meta_path: &Path,
    weights: &Path,
    env_id: &str,
    env_params: &toml::Table,
    params: &DqnParams,
    make_env: &impl Fn() -> anyhow::Result<Box<dyn Env>>,
) -> anyhow::Result<TrainedDqn> {
    let text = crate::files::read_text_bounded(
        meta_path,
        MAX_CACHE_META_BYTES,
        "a DQN cache entry's JSON",
    )?;
    let meta: CacheMeta = serde_json::from_str(&text)
        .with_context(|| format!("{}: not a DQN cache entry", meta_path.display()))?;
    ensure!(
        meta.env == env_id && meta.env_params == *env_params && meta.params == *params,
        "{} was trained for `{}` with other parameters",
        meta_path.display(),
        meta.env
    );
    ensure!(
        meta.mean_return.is_finite(),
        "{}: its mean return is {}",
        meta_path.display(),
        meta.mean_return
    );
    let q = Network::load(weights, params.seed)?;
    let expected = match meta.architecture {
        Some(a) => a,
        None => architecture(make_env()?.as_ref(), params),
    };
    ensure!(
        expected.hidden == params.hidden,
        "{} records hidden layers {:?}, not the parameters' {:?}",
        meta_path.display(),
        expected.hidden,
        params.hidden
    );
    let expected = &expected;
    ensure!(
        q.architecture() == expected,
        "{} is a network of another shape ({:?} inputs, hidden {:?}, {} outputs) than this \
         environment's DQN ({:?} inputs, hidden {:?}, {} outputs)",
        weights.display(),
        q.architecture().input_shape,
        q.architecture().hidden,
        q.architecture().outputs,
        expected.input_shape,
        expected.hidden,
        expected.outputs
    );
    Ok(TrainedDqn {
        q,
        mean_return: meta.mean_return,
        train_seconds: meta.train_seconds,
        source: DqnOrigin::Cached,
    })
}

/// The Q-network's architecture for `env` under `params`.
fn architecture(env: &dyn Env, params: &DqnParams) -> Architecture {
    Architecture::for_observations(
        params.torso,
        &env.observation_shape(),
        params.hidden.clone(),
        env.num_actions(),
        0.0,
    )
}

/// The `[expert] params` of `kind = "dqn"`, parsed and range-checked (what validation runs).
pub fn params_of(args: &ExpertArgs<'_>) -> Result<DqnParams, ParamError> {
    let params: DqnParams = params_from_table(args.params)?;
    params.check()?;
    Ok(params)
}

/// Build expert `dqn` (registered for every environment by [`crate::builtins`]): train (or load
/// from `<cache_dir>/experts`) a DQN on fresh instances of the recipe's environment, built with
/// the recipe's `[env] params`, and return its greedy policy. Validation runs [`params_of`]
/// only.
pub fn build(args: &ExpertArgs<'_>) -> anyhow::Result<Box<dyn Policy>> {
    let params = params_of(args).map_err(anyhow::Error::msg)?;
    let trained = load_or_train(
        &args.cache_dir.join("experts"),
        &args.env.id,
        &args.env.params,
        &params,
        || args.env.build(),
    )?;
    Ok(trained.policy())
}

/// Train a Q-network on `env` with DQN; deterministic from `params.seed`.
pub fn train(env: &mut dyn Env, params: &DqnParams) -> anyhow::Result<Network> {
    train_logged(env, params, false)
}

/// [`train`], printing progress (ten lines) on stderr when `log`.
fn train_logged(env: &mut dyn Env, params: &DqnParams, log: bool) -> anyhow::Result<Network> {
    params.check().map_err(anyhow::Error::msg)?;
    let start = std::time::Instant::now();
    let (dim, n_actions) = (env.observation_dim(), env.num_actions());
    let arch = architecture(&*env, params);
    let mut q = Network::build(&arch, params.seed)
        .map_err(|e| anyhow::anyhow!("dqn on {}: {e}", env.id()))?;
    let mut target = TargetNetwork::new(&q, params.target_update);
    let mut adam = Adam::new(
        &q,
        AdamConfig {
            lr: params.lr,
            ..AdamConfig::default()
        },
    );
    let mut rng = crate::rng::derived_rng(params.seed, &["dqn", "train"]);
    let episode_seed = crate::rng::derive_seed(params.seed, &["dqn", "episodes"]);
    let mut replay = ReplayBuffer::new(dim, params.buffer);
    let mut batch = Batch::new(dim, params.batch_size);
    let mut episodes = 0u64;
    env.reset(episode_seed)?;
    // Acting greedily: a plain-Rust copy of a dense network (refreshed after each update),
    // the network itself when it has a torso.
    let mut greedy = (q.torso_layers() == 0).then(|| q.to_inference());
    let mut s = env.observation().to_vec();
    let (mut ep_return, mut recent) = (0.0f64, std::collections::VecDeque::new());
    let (mut gradient_steps, mut env_seconds) = (0usize, 0.0f64);
    let checkpoint_seeds: Vec<u64> = (0..params.checkpoint_episodes as u64)
        .map(|k| crate::rng::derive_seed(params.seed, &["dqn", "checkpoint"]).wrapping_add(k))
        .collect();
    // `changed`: the network was updated since the last checkpoint (or none was taken yet).
    let (mut next_checkpoint, mut changed) = (params.checkpoint_every, true);
    // (greedy mean return, step, network) of the best checkpoint so far.
    let mut best: Option<(f64, usize, Network)> = None;
    let mut checkpoint = |env: &mut dyn Env,
                          greedy: &mut Option<InferenceMlp>,
                          q: &Network,
                          step: usize|
     -> anyhow::Result<()> {
        let returns = match greedy {
            Some(g) => crate::eval::evaluate(env, g, &checkpoint_seeds)?,
            None => crate::eval::evaluate(env, &mut q.clone(), &checkpoint_seeds)?,
        };
        let mean = returns.iter().sum::<f64>() / returns.len() as f64;
        let improved = best.as_ref().is_none_or(|(b, _, _)| mean > *b);
        if improved {
            best = Some((mean, step, q.clone()));
        }
        if log {
            eprintln!(
                "dqn: checkpoint at step {step}: greedy return {mean:.1} over {} episodes{}",
                returns.len(),
                if improved { " (best so far)" } else { "" }
            );
        }
        Ok(())
    };
    for t in 0..params.train_steps {
        let action = if rng.gen::<f64>() < params.epsilon(t) {
            rng.gen_range(0..n_actions as u32)
        } else {
            match &greedy {
                Some(g) => crate::nn::argmax(&g.logits(&s)) as u32,
                None => crate::nn::argmax(&q.logits(&s, 1, false)) as u32,
            }
        };
        let env_start = std::time::Instant::now();
        let out = env.step(action)?;
        env_seconds += env_start.elapsed().as_secs_f64();
        let s2 = env.observation().to_vec();
        // Stores `terminated` only: a time-limit truncation bootstraps.
        replay.push_step(&s, action, &out, &s2);
        ep_return += out.reward;
        if out.done() {
            episodes += 1;
            recent.push_back(ep_return);
            if recent.len() > 20 {
                recent.pop_front();
            }
            ep_return = 0.0;
            if params.checkpoint_every > 0 && t + 1 >= next_checkpoint {
                checkpoint(env, &mut greedy, &q, t + 1)?;
                changed = false;
                while next_checkpoint <= t + 1 {
                    next_checkpoint += params.checkpoint_every;
                }
            }
            env.reset(episode_seed.wrapping_add(episodes))?;
            s = env.observation().to_vec();
        } else {
            s = s2;
        }
        let update = t + 1 >= params.learning_starts && (t + 1) % params.train_freq == 0;
        for _ in 0..if update { params.gradient_steps } else { 0 } {
            gradient_steps += 1;
            // The replay sampling shares `rng` with exploration: one draw per row.
            replay.sample_into(&mut rng, &mut batch);
            let b = batch.len();
            // y = r + γ·(1 − terminated)·max_a' Q_target(s', a'), or with Double DQN
            // y = r + γ·(1 − terminated)·Q_target(s', argmax_a' Q(s', a')).
            let next_q = target.get().logits(&batch.next_states, b, false);
            let online_next = params
                .double_dqn
                .then(|| q.logits(&batch.next_states, b, false));
            let next = match &online_next {
                None => NextAction::Max,
                Some(online) => NextAction::ArgmaxOf(online),
            };
            let y = td_targets(
                &batch.rewards,
                &batch.terminated,
                &next_q,
                n_actions,
                params.gamma,
                next,
            );
            let loss = td_huber_loss(q.forward_taped(&batch.states, b, false), &batch.actions, &y);
            adam.step(&mut q, &loss.backward());
        }
        if update {
            if greedy.is_some() {
                greedy = Some(q.to_inference());
            }
            changed = true;
        }
        target.after_step(t + 1, &q);
        if log && (t + 1) % (params.train_steps / 10).max(1) == 0 {
            let mean = recent.iter().sum::<f64>() / recent.len().max(1) as f64;
            eprintln!(
                "dqn: step {}/{}: {episodes} episodes, last {} returns {mean:.1} on average, \
                 ε {:.3}, {gradient_steps} gradient steps, {:.0} s ({:.0} s in env.step)",
                t + 1,
                params.train_steps,
                recent.len(),
                params.epsilon(t),
                start.elapsed().as_secs_f64(),
                env_seconds
            );
        }
    }
    if params.checkpoint_every == 0 {
        return Ok(q);
    }
    if changed {
        checkpoint(env, &mut greedy, &q, params.train_steps)?;
    }
    let (mean, step, best) = best.expect("the final network was evaluated");
    if log {
        eprintln!("dqn: keeping the checkpoint of step {step} (greedy return {mean:.1})");
    }
    Ok(best)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::CartPole;
    use crate::nn::{with_arithmetic, Arithmetic};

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
        assert!(bad.check().unwrap_err().message.contains("`gamma`"));
        let bad = DqnParams {
            learning_starts: 10,
            ..DqnParams::default()
        };
        assert!(bad.check().unwrap_err().key.to_string() == "params.learning_starts");
        for (bad, key) in [
            (
                DqnParams {
                    train_steps: MAX_STEPS + 1,
                    ..DqnParams::default()
                },
                "train_steps",
            ),
            (
                DqnParams {
                    buffer: MAX_BUFFER + 1,
                    ..DqnParams::default()
                },
                "buffer",
            ),
            (
                DqnParams {
                    eval_episodes: MAX_EPISODES + 1,
                    ..DqnParams::default()
                },
                "eval_episodes",
            ),
            (
                DqnParams {
                    hidden: vec![100_000],
                    ..DqnParams::default()
                },
                "hidden",
            ),
        ] {
            let e = bad.check().unwrap_err();
            assert_eq!(e.key.to_string(), format!("params.{key}"), "{e}");
        }
        assert!(DqnParams {
            train_steps: MAX_STEPS,
            ..DqnParams::default()
        }
        .check()
        .is_ok());
        let p = DqnParams::default();
        assert_eq!(p.epsilon(0), 1.0);
        assert!((p.epsilon(p.train_steps) - 0.01).abs() < 1e-12);
    }

    /// The options added after the first cached networks are not in the serialisation (the
    /// cache key) at their defaults, so those networks keep their keys; set, they are.
    #[test]
    fn default_options_keep_the_cache_key() {
        let json = serde_json::to_value(DqnParams::default()).unwrap();
        for k in ["train_freq", "gradient_steps", "double_dqn"] {
            assert!(json.get(k).is_none(), "{k} in {json}");
        }
        let none = toml::Table::new();
        let key = |p: &DqnParams| cache_key("CartPole-v1", &none, p);
        let d = DqnParams::default();
        assert_ne!(
            key(&d),
            key(&DqnParams {
                double_dqn: true,
                ..d.clone()
            })
        );
        assert_ne!(
            key(&d),
            key(&DqnParams {
                train_freq: 4,
                ..d.clone()
            })
        );
        let back: DqnParams = serde_json::from_value(json).unwrap();
        assert_eq!(back, d);
    }

    /// Double DQN and `train_freq`/`gradient_steps` train (a smoke run, deterministic).
    #[test]
    fn double_dqn_with_train_freq_is_deterministic() {
        let params = DqnParams {
            hidden: vec![16],
            lr: 0.01,
            batch_size: 32,
            learning_starts: 100,
            train_steps: 600,
            train_freq: 4,
            gradient_steps: 2,
            target_update: 50,
            double_dqn: true,
            ..DqnParams::default()
        };
        let a = train(&mut CartPole::new(), &params).unwrap();
        let b = train(&mut CartPole::new(), &params).unwrap();
        assert_eq!(a.named_parameters(), b.named_parameters());
        let c = train(
            &mut CartPole::new(),
            &DqnParams {
                double_dqn: false,
                ..params
            },
        )
        .unwrap();
        assert_ne!(a.named_parameters(), c.named_parameters());
    }

    /// SHA-256 of every parameter of `q` (names, shapes and the `f32`s' little-endian bytes,
    /// in [`Network::named_parameters`] order), hex.
    fn parameter_digest(q: &Network) -> String {
        let mut h = Sha256::new();
        for (name, shape, values) in q.named_parameters() {
            h.update(name.as_bytes());
            for d in shape {
                h.update((d as u64).to_le_bytes());
            }
            for v in values {
                h.update(v.to_le_bytes());
            }
        }
        h.finalize().iter().map(|b| format!("{b:02x}")).collect()
    }

    /// Pinned numbers of the training procedure: two small CartPole runs (the 2015 target with
    /// a buffer that wraps; Double DQN with `train_freq`/`gradient_steps` and checkpoints),
    /// their trained parameters' digest and greedy mean return, recorded from the code before
    /// the replay buffer, TD targets and target copies moved to [`crate::rl`]. Any change to
    /// the arithmetic or to the order of random draws changes them; so does a change of
    /// dfdx's kernels (then re-record, with `FORMAT_VERSION` bumped if cached networks would
    /// no longer be what their key says).
    #[test]
    fn training_is_pinned_bit_for_bit() {
        let small = DqnParams {
            hidden: vec![32, 32],
            lr: 1e-3,
            batch_size: 64,
            buffer: 1_000,
            learning_starts: 500,
            train_steps: 3_000,
            target_update: 200,
            eval_episodes: 5,
            seed: 7,
            ..DqnParams::default()
        };
        let double = DqnParams {
            double_dqn: true,
            train_freq: 4,
            gradient_steps: 2,
            checkpoint_every: 1_000,
            checkpoint_episodes: 3,
            ..small.clone()
        };
        let none = toml::Table::new();
        let mut got = Vec::new();
        // Native arithmetic (the pins recorded before portable became the default), then
        // portable (the same bits on every CPU).
        for mode in [Arithmetic::Native, Arithmetic::Portable] {
            for params in [&small, &double] {
                let dir = tempfile::tempdir().unwrap();
                let make = || -> anyhow::Result<Box<dyn Env>> { Ok(Box::new(CartPole::new())) };
                got.push(with_arithmetic(mode, || {
                    let t = load_or_train(dir.path(), "CartPole-v1", &none, params, make).unwrap();
                    (
                        cache_key("CartPole-v1", &none, params),
                        parameter_digest(&t.q),
                        t.mean_return,
                    )
                }));
            }
        }
        let want = [
            (
                "5ed2afe583b862b80355677311452fcb",
                "38d091ac33390af1dca85299e657556dfcab5291f56074975f610c90260d69ac",
                65.4,
            ),
            (
                "e35f08a87067a368c355ba76abee2266",
                "e5d76907094ffb8144a348a2ba91f32381dd401c851a09123959d883d1c866cc",
                10.0,
            ),
            // Portable: other keys; the same networks here (on these small products the
            // `gemm` kernels of this AVX2 machine happen to add in the portable order).
            (
                "336a02a91ea3104dc00479304193a255",
                "38d091ac33390af1dca85299e657556dfcab5291f56074975f610c90260d69ac",
                65.4,
            ),
            (
                "23873b6c1ed96517524ee5a64c7446e2",
                "e5d76907094ffb8144a348a2ba91f32381dd401c851a09123959d883d1c866cc",
                10.0,
            ),
        ];
        // What to paste into `want` when re-recording (shown with `--nocapture`).
        for (key, digest, mean) in &got {
            eprintln!("(\"{key}\", \"{digest}\", {mean:?}),");
        }
        for ((key, digest, mean), (wk, wd, wm)) in got.iter().zip(want) {
            assert_eq!((key.as_str(), digest.as_str()), (wk, wd));
            assert_eq!(mean.to_bits(), f64::to_bits(wm), "{mean} vs {wm}");
        }
    }

    /// The cache key of the default parameters on CartPole-v1, as computed when the first
    /// networks were cached: it must not change, or those networks are no longer found.
    #[test]
    fn the_default_cache_key_is_stable() {
        let none = toml::Table::new();
        let key = |mode| {
            with_arithmetic(mode, || {
                cache_key("CartPole-v1", &none, &DqnParams::default())
            })
        };
        assert_eq!(key(Arithmetic::Native), "8697f65503066ec09566610157bc141a");
        // Portable networks (the default since) are other entries.
        assert_eq!(
            key(Arithmetic::Portable),
            "b71a9ba366192c4da06e6269e4df73e6"
        );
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
        assert_eq!(a.source, DqnOrigin::Trained);
        assert!(a.mean_return >= 195.0, "{}", a.mean_return);
        let b = load_or_train(dir.path(), "CartPole-v1", &none, &params, || {
            panic!("must not train again")
        })
        .unwrap();
        assert_eq!(b.source, DqnOrigin::Cached);
        assert_eq!(b.mean_return, a.mean_return);
        assert_eq!(a.q.named_parameters(), b.q.named_parameters());
    }
}
