//! Proximal policy optimisation (Schulman et al. 2017) with a separate actor and critic, over
//! `n_envs` copies of an environment stepped together ([`super::VecEnv`]): what GAIL trains
//! its agent with (method §6), and what solves an environment from its true reward in tests.
//!
//! One iteration: [`Ppo::collect`] steps every copy `n_steps` times with actions sampled from
//! the actor; the caller supplies the rewards (the environment's for RL, a discriminator's for
//! GAIL); [`Ppo::update`] computes advantages by GAE ([`gae`]) and runs `epochs` passes of
//! `minibatches` shuffled minibatches of the clipped objective ([`objective`]), one Adam step
//! over both networks each. Advantages are normalised per minibatch (stable-baselines3's
//! default). Not done, unlike stable-baselines3: gradient-norm clipping and learning-rate
//! schedules.
//!
//! Defaults are the paper's PPO settings (its §5.2): learning rate 2.5e-4, clip 0.1, entropy
//! coefficient 0.01, value coefficient 0.5, GAE λ = 0.95 (γ = 0.99; 8 copies, 128 steps,
//! 4 epochs of 4 minibatches as in the Atari PPO the paper's code base runs).
//!
//! Every random choice comes from the seed given to [`Ppo::new`]: the networks' initial
//! weights, the copies' episode seeds, the sampled actions, the minibatch order.

pub mod gae;
pub mod objective;

use super::vec_env::{Episode, VecEnv};
use crate::nn::{surrogate_loss, Adam, AdamConfig, Architecture, InferenceMlp, Network, TorsoKind};
use crate::rng::{derive_seed, derived_rng, Rng};
use objective::{log_softmax, Coefficients};
use rand::seq::SliceRandom;
use rand::Rng as _;

/// PPO's hyper-parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct PpoConfig {
    /// Environment copies stepped together.
    pub n_envs: usize,
    /// Steps of each copy per iteration (the rollout length).
    pub n_steps: usize,
    /// Passes over each rollout.
    pub epochs: usize,
    /// Minibatches per pass (the rollout's `n_envs·n_steps` samples split evenly; the last
    /// takes the remainder).
    pub minibatches: usize,
    /// Discount factor.
    pub gamma: f64,
    /// GAE's λ.
    pub gae_lambda: f64,
    /// The ratio's clip range.
    pub clip: f64,
    /// Weight of the entropy bonus.
    pub ent_coef: f64,
    /// Weight of the value loss.
    pub vf_coef: f64,
    /// Adam's learning rate.
    pub lr: f64,
    /// Hidden widths of the actor and of the critic (ReLU).
    pub hidden: Vec<usize>,
    /// Their torso (the Nature-DQN convolutions for image observations by default).
    pub torso: TorsoKind,
    /// Normalise advantages per minibatch.
    pub normalize_advantages: bool,
}

impl Default for PpoConfig {
    fn default() -> Self {
        Self {
            n_envs: 8,
            n_steps: 128,
            epochs: 4,
            minibatches: 4,
            gamma: 0.99,
            gae_lambda: 0.95,
            clip: 0.1,
            ent_coef: 0.01,
            vf_coef: 0.5,
            lr: 2.5e-4,
            hidden: vec![64, 64],
            torso: TorsoKind::Auto,
            normalize_advantages: true,
        }
    }
}

impl PpoConfig {
    /// rl-baselines3-zoo's CartPole-v1 settings, without its linear schedules: 8 copies of
    /// 32 steps, 20 epochs of one minibatch of 256, γ = 0.98, λ = 0.8, clip 0.2, no entropy
    /// bonus, lr 1e-3 (the tests', benchmarks' and CartPole recipes' PPO).
    pub fn rl_zoo_cartpole() -> Self {
        Self {
            n_envs: 8,
            n_steps: 32,
            epochs: 20,
            minibatches: 1,
            gamma: 0.98,
            gae_lambda: 0.8,
            clip: 0.2,
            ent_coef: 0.0,
            vf_coef: 0.5,
            lr: 1e-3,
            ..Self::default()
        }
    }
}

/// The actor (logits over actions) and the critic (one value).
#[derive(Debug, Clone)]
pub struct ActorCritic {
    /// `π(·|s)` as logits.
    pub actor: Network,
    /// `V(s)`.
    pub critic: Network,
}

impl ActorCritic {
    /// Fresh networks for observations of `shape` and `num_actions` actions.
    pub fn new(
        shape: &[usize],
        num_actions: usize,
        hidden: &[usize],
        torso: TorsoKind,
        seed: u64,
    ) -> Result<Self, String> {
        let arch =
            |outputs| Architecture::for_observations(torso, shape, hidden.to_vec(), outputs, 0.0);
        Ok(Self {
            actor: Network::build(&arch(num_actions), derive_seed(seed, &["ppo", "actor"]))?,
            critic: Network::build(&arch(1), derive_seed(seed, &["ppo", "critic"]))?,
        })
    }
}

/// One iteration's steps, time-major: sample `t·n_envs + e` is copy `e`'s `t`-th step.
#[derive(Debug, Clone)]
pub struct Rollout {
    /// Copies.
    pub n_envs: usize,
    /// Steps per copy.
    pub n_steps: usize,
    /// Observation length.
    pub dim: usize,
    /// The states the actions were taken in, row-major.
    pub states: Vec<f32>,
    /// The sampled actions.
    pub actions: Vec<u32>,
    /// The environment's rewards (for reporting, or for RL from the true reward).
    pub env_rewards: Vec<f32>,
    /// The step ended its episode in a terminal state.
    pub terminated: Vec<bool>,
    /// The step's episode was cut (time limit).
    pub truncated: Vec<bool>,
    /// For each cut step: its sample index and the observation the episode ended in.
    pub final_observations: Vec<(usize, Vec<f32>)>,
    /// The copies' observations after the last step (to bootstrap from), row-major.
    pub last_observations: Vec<f32>,
    /// Episodes that finished during the rollout.
    pub episodes: Vec<Episode>,
}

impl Rollout {
    /// Number of samples (`n_envs · n_steps`).
    pub fn len(&self) -> usize {
        self.actions.len()
    }

    /// Whether it holds no sample.
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }

    /// The state of sample `i`.
    pub fn state(&self, i: usize) -> &[f32] {
        &self.states[i * self.dim..(i + 1) * self.dim]
    }
}

/// What one [`Ppo::update`] did, averaged over its minibatches.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct UpdateStats {
    /// Mean clipped-surrogate loss.
    pub policy_loss: f64,
    /// Mean value loss.
    pub value_loss: f64,
    /// Mean entropy of the policy.
    pub entropy: f64,
    /// Mean fraction of clipped ratios.
    pub clip_fraction: f64,
    /// Mean approximate KL divergence between the old and the new policy.
    pub approx_kl: f64,
}

/// Samples actions from the actor: a plain-Rust copy for a dense actor (one observation at
/// a time is cheaper than a tensor per step), the network itself with a torso.
enum Sampler {
    Dense(InferenceMlp),
    Network,
}

/// A PPO agent with its environment copies.
pub struct Ppo {
    cfg: PpoConfig,
    model: ActorCritic,
    adam: Adam,
    envs: VecEnv,
    sampler: Sampler,
    act_rng: Rng,
    shuffle_rng: Rng,
    updates: usize,
}

impl Ppo {
    /// A fresh agent on `envs` (whose copies are already reset), every random choice from
    /// `seed`.
    pub fn new(cfg: PpoConfig, envs: VecEnv, seed: u64) -> anyhow::Result<Self> {
        anyhow::ensure!(
            cfg.n_envs == envs.len(),
            "PPO was configured for {} environment copies and given {}",
            cfg.n_envs,
            envs.len()
        );
        let model = ActorCritic::new(
            &envs.observation_shape(),
            envs.num_actions(),
            &cfg.hidden,
            cfg.torso,
            seed,
        )
        .map_err(|e| anyhow::anyhow!("PPO's networks: {e}"))?;
        Ok(Self::with_model(cfg, envs, model, seed))
    }

    /// An agent with the given networks (e.g. an actor initialised by behavioural cloning).
    pub fn with_model(cfg: PpoConfig, envs: VecEnv, model: ActorCritic, seed: u64) -> Self {
        let adam = Adam::for_sets(
            &[&model.actor, &model.critic],
            AdamConfig {
                lr: cfg.lr as f32,
                ..AdamConfig::default()
            },
        );
        let mut ppo = Self {
            adam,
            envs,
            sampler: Sampler::Network,
            act_rng: derived_rng(seed, &["ppo", "act"]),
            shuffle_rng: derived_rng(seed, &["ppo", "shuffle"]),
            cfg,
            model,
            updates: 0,
        };
        ppo.refresh_sampler();
        ppo
    }

    /// The configuration.
    pub fn config(&self) -> &PpoConfig {
        &self.cfg
    }

    /// The networks.
    pub fn model(&self) -> &ActorCritic {
        &self.model
    }

    /// The networks, mutably (e.g. to initialise the actor); call
    /// [`Ppo::refresh_sampler`] after changing the actor.
    pub fn model_mut(&mut self) -> &mut ActorCritic {
        &mut self.model
    }

    /// Updates done so far.
    pub fn updates(&self) -> usize {
        self.updates
    }

    /// Re-read the actor for sampling (after its weights changed outside [`Ppo::update`]).
    pub fn refresh_sampler(&mut self) {
        self.sampler = if self.model.actor.torso_layers() == 0 {
            Sampler::Dense(self.model.actor.to_inference())
        } else {
            Sampler::Network
        };
    }

    /// Step every copy `n_steps` times with actions sampled from the actor.
    pub fn collect(&mut self) -> anyhow::Result<Rollout> {
        let (n, t_max, dim) = (
            self.envs.len(),
            self.cfg.n_steps,
            self.envs.observation_dim(),
        );
        let k = self.envs.num_actions();
        let mut r = Rollout {
            n_envs: n,
            n_steps: t_max,
            dim,
            states: Vec::with_capacity(n * t_max * dim),
            actions: Vec::with_capacity(n * t_max),
            env_rewards: Vec::with_capacity(n * t_max),
            terminated: Vec::with_capacity(n * t_max),
            truncated: Vec::with_capacity(n * t_max),
            final_observations: Vec::new(),
            last_observations: Vec::new(),
            episodes: Vec::new(),
        };
        let mut actions = vec![0u32; n];
        for _ in 0..t_max {
            let obs = self.envs.observations();
            let logits = match &self.sampler {
                Sampler::Dense(mlp) => obs.chunks(dim).flat_map(|o| mlp.logits(o)).collect(),
                Sampler::Network => self.model.actor.logits(obs, n, false),
            };
            for (e, a) in actions.iter_mut().enumerate() {
                *a = sample(&logits[e * k..(e + 1) * k], &mut self.act_rng);
            }
            r.states.extend_from_slice(obs);
            let steps = self.envs.step(&actions)?;
            for (a, s) in actions.iter().zip(steps) {
                if s.truncated {
                    let obs = s.final_observation.clone().expect("a cut episode's end");
                    r.final_observations.push((r.actions.len(), obs));
                }
                r.actions.push(*a);
                r.env_rewards.push(s.reward);
                r.terminated.push(s.terminated);
                r.truncated.push(s.truncated);
            }
        }
        r.last_observations = self.envs.observations().to_vec();
        r.episodes = self.envs.take_finished();
        Ok(r)
    }

    /// Advantages and returns of `rollout` under `rewards` (one per sample), by GAE with the
    /// critic as it is now.
    pub fn advantages(&self, rollout: &Rollout, rewards: &[f32]) -> (Vec<f32>, Vec<f32>) {
        let (n, t_max) = (rollout.n_envs, rollout.n_steps);
        assert_eq!(rewards.len(), rollout.len(), "one reward per sample");
        let critic = &self.model.critic;
        let values = critic.logits(&rollout.states, rollout.len(), false);
        let last = critic.logits(&rollout.last_observations, n, false);
        let finals: Vec<f32> = rollout
            .final_observations
            .iter()
            .flat_map(|(_, o)| o.iter().copied())
            .collect();
        let final_values = if finals.is_empty() {
            Vec::new()
        } else {
            critic.logits(&finals, rollout.final_observations.len(), false)
        };
        let mut next_values = vec![0.0f32; rollout.len()];
        for (i, next) in next_values.iter_mut().enumerate() {
            let (t, e) = (i / n, i % n);
            *next = if rollout.terminated[i] || rollout.truncated[i] {
                0.0
            } else if t + 1 < t_max {
                values[i + n]
            } else {
                last[e]
            };
        }
        for ((i, _), v) in rollout.final_observations.iter().zip(final_values) {
            next_values[*i] = v;
        }
        let (mut adv, mut ret) = (vec![0.0; rollout.len()], vec![0.0; rollout.len()]);
        for e in 0..n {
            let pick = |v: &[f32]| (0..t_max).map(|t| v[t * n + e]).collect::<Vec<f32>>();
            let done: Vec<bool> = (0..t_max)
                .map(|t| rollout.terminated[t * n + e] || rollout.truncated[t * n + e])
                .collect();
            let (r, v, nv) = (pick(rewards), pick(&values), pick(&next_values));
            let (a, g) = gae::gae(
                gae::Steps {
                    rewards: &r,
                    values: &v,
                    next_values: &nv,
                    done: &done,
                },
                self.cfg.gamma,
                self.cfg.gae_lambda,
            );
            for t in 0..t_max {
                adv[t * n + e] = a[t];
                ret[t * n + e] = g[t];
            }
        }
        (adv, ret)
    }

    /// One PPO update from `rollout` under `rewards` (one per sample).
    pub fn update(&mut self, rollout: &Rollout, rewards: &[f32]) -> anyhow::Result<UpdateStats> {
        let (adv, ret) = self.advantages(rollout, rewards);
        let total = rollout.len();
        let k = self.envs.num_actions();
        let old_logits = self.model.actor.logits(&rollout.states, total, false);
        let old_log_probs: Vec<f32> = (0..total)
            .map(|i| {
                log_softmax(&old_logits[i * k..(i + 1) * k])[rollout.actions[i] as usize] as f32
            })
            .collect();
        let coefficients = Coefficients {
            clip: self.cfg.clip,
            ent_coef: self.cfg.ent_coef,
            vf_coef: self.cfg.vf_coef,
        };
        let size = total.div_ceil(self.cfg.minibatches.clamp(1, total));
        let mut order: Vec<usize> = (0..total).collect();
        let mut stats = UpdateStats::default();
        let mut batches = 0usize;
        let (mut states, mut actions, mut old, mut a_mb, mut r_mb) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for _ in 0..self.cfg.epochs {
            order.shuffle(&mut self.shuffle_rng);
            for chunk in order.chunks(size) {
                states.clear();
                actions.clear();
                old.clear();
                a_mb.clear();
                r_mb.clear();
                for &i in chunk {
                    states.extend_from_slice(rollout.state(i));
                    actions.push(rollout.actions[i]);
                    old.push(old_log_probs[i]);
                    a_mb.push(adv[i]);
                    r_mb.push(ret[i]);
                }
                if self.cfg.normalize_advantages && chunk.len() > 1 {
                    normalize(&mut a_mb);
                }
                let m = chunk.len();
                let logits = self.model.actor.forward_taped(&states, m, false);
                let values = self.model.critic.forward_taped(&states, m, false);
                let o = objective::objective(
                    &logits.values(),
                    &values.values(),
                    &actions,
                    &old,
                    &a_mb,
                    &r_mb,
                    coefficients,
                );
                anyhow::ensure!(
                    o.total.is_finite(),
                    "PPO: the loss became {} in update {}",
                    o.total,
                    self.updates + 1
                );
                let loss =
                    surrogate_loss(
                        logits,
                        o.logits_grad,
                        o.policy_loss - coefficients.ent_coef * o.entropy,
                    ) + surrogate_loss(values, o.values_grad, coefficients.vf_coef * o.value_loss);
                let grads = loss.backward();
                self.adam
                    .step_sets(&mut [&mut self.model.actor, &mut self.model.critic], &grads);
                stats.policy_loss += o.policy_loss;
                stats.value_loss += o.value_loss;
                stats.entropy += o.entropy;
                stats.clip_fraction += o.clip_fraction;
                stats.approx_kl += o.approx_kl;
                batches += 1;
            }
        }
        let b = batches.max(1) as f64;
        stats.policy_loss /= b;
        stats.value_loss /= b;
        stats.entropy /= b;
        stats.clip_fraction /= b;
        stats.approx_kl /= b;
        self.updates += 1;
        self.refresh_sampler();
        Ok(stats)
    }
}

/// Draw an action from the softmax of `logits`.
pub fn sample(logits: &[f32], rng: &mut Rng) -> u32 {
    let lp = log_softmax(logits);
    let u: f64 = rng.gen();
    let mut acc = 0.0;
    for (a, l) in lp.iter().enumerate() {
        acc += crate::nn::arith::exp(*l);
        if u < acc {
            return a as u32;
        }
    }
    lp.iter()
        .rposition(|&l| crate::nn::arith::exp(l) > 0.0)
        .unwrap_or(lp.len() - 1) as u32
}

/// `(x − mean)/(sd + 1e-8)` in place, `sd` the sample standard deviation (n − 1), as
/// stable-baselines3's `advantages.std()`.
fn normalize(x: &mut [f32]) {
    let n = x.len() as f64;
    let mean = x.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
    let var = x
        .iter()
        .map(|&v| (f64::from(v) - mean).powi(2))
        .sum::<f64>()
        / (n - 1.0);
    let sd = var.sqrt() + 1e-8;
    for v in x {
        *v = ((f64::from(*v) - mean) / sd) as f32;
    }
}
