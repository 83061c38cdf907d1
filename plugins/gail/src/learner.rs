//! The online imitation loop (the paper's §5.2): PPO's agent collects a rollout, the
//! discriminator (or critic, or classifiers) takes its steps on the rollout's pairs against
//! demonstration pairs, the agent is rewarded by it — never by the environment (method §1) —
//! and PPO updates. The variants differ only in the discriminator's objective and reward
//! ([`Variant`], [`crate::ril_co`], [`crate::sail`]).

use crate::bc_init::clone_behaviour;
use crate::discriminator::{sample_indices, Discriminator};
use crate::params::GailParams;
use crate::{ril_co, sail};
use rand::seq::SliceRandom;
use usn_core::batch::Labelled;
use usn_core::learner::{EpochAccumulator, EpochMetrics, TrainContext, TrainingSet};
use usn_core::loss::{LossBatch, LossSession};
use usn_core::nn::{surrogate_loss, Adam, AdamConfig};
use usn_core::obs::ObsSlice;
use usn_core::rl::ppo::{ActorCritic, Ppo, Rollout};
use usn_core::rl::VecEnv;
use usn_core::rng::{derive_seed, derived_rng, Rng};

/// Which discriminator objective.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variant {
    /// GAIL (Ho & Ermon 2016) and, with the recipe's loss on the auxiliary head, GAIL-USN
    /// (eq. 14): `min_φ (1/B)Σ_agent softplus(−d) + (1/B)Σ_demo softplus(d) + w·(USN_demo +
    /// USN_agent)`, reward from `d` ([`crate::discriminator::RewardForm`]).
    Gail,
    /// RIL_CO ([`crate::ril_co`]): two classifiers with the symmetric active-passive loss and
    /// co-pseudo-labelling; reward `ℓ(−g_1)`.
    RilCo,
    /// SAIL-soft ([`crate::sail`]): a squashed Wasserstein critic whose demonstrations are
    /// weighted by `σ(r_φ − K)`; reward `r_φ`.
    SailSoft,
}

impl Variant {
    /// Whether the recipe's loss trains a network (GAIL's auxiliary head).
    pub fn trains_with_loss(self) -> bool {
        self == Variant::Gail
    }
}

/// What training produced.
pub struct GailOutcome {
    /// The agent.
    pub model: ActorCritic,
    /// The discriminator (GAIL's auxiliary head is the target model; RIL_CO's first
    /// classifier; SAIL's critic).
    pub discriminator: Discriminator,
    /// One entry per iteration.
    pub epochs: Vec<EpochMetrics>,
}

/// A discriminator with its optimiser (one per classifier or critic).
struct Trainable {
    net: Discriminator,
    adam: Adam,
}

impl Trainable {
    fn new(
        p: &GailParams,
        data: &TrainingSet<'_>,
        seed: u64,
        with_aux: bool,
    ) -> anyhow::Result<Self> {
        let net = Discriminator::new(
            data.state_shape,
            data.samples.num_classes,
            &p.discriminator(),
            seed,
        )
        .map_err(|e| anyhow::anyhow!("the discriminator: {e}"))?;
        let cfg = AdamConfig {
            lr: p.disc_lr as f32,
            ..AdamConfig::default()
        };
        let (h, f_d, f_l) = net.parts();
        let adam = if with_aux {
            Adam::for_sets(&[h, f_d, f_l], cfg)
        } else {
            Adam::for_sets(&[h, f_d], cfg)
        };
        Ok(Self { net, adam })
    }

    fn step(&mut self, loss: usn_core::nn::Loss, with_aux: bool) {
        let grads = loss.backward();
        let (h, f_d, f_l) = self.net.parts_mut();
        if with_aux {
            self.adam.step_sets(&mut [h, f_d, f_l], &grads);
        } else {
            self.adam.step_sets(&mut [h, f_d], &grads);
        }
    }
}

/// The discriminator side of each variant, and its state across iterations.
enum Critic {
    Gail {
        d: Trainable,
        with_aux: bool,
    },
    RilCo {
        nets: Box<[Trainable; 2]>,
        halves: [Vec<usize>; 2],
    },
    Sail {
        d: Trainable,
        schedule: sail::Schedule,
        weights: Vec<f32>,
        k: Option<f64>,
    },
}

/// Per-iteration sums for the metrics.
#[derive(Default)]
struct Tally {
    loss: f64,
    steps: usize,
    right_expert: usize,
    expert_seen: usize,
    right_agent: usize,
    seen: usize,
    critic_gap: f64,
    pseudo: usize,
}

/// The run's generators and the loss session (GAIL-USN's estimators and selection rules).
struct Draws<'a> {
    session: LossSession<'a>,
    expert: Rng,
    loss: Rng,
}

/// Run the loop.
pub fn train(
    p: &GailParams,
    variant: Variant,
    ctx: &TrainContext<'_>,
) -> anyhow::Result<GailOutcome> {
    let data = ctx.data;
    anyhow::ensure!(!data.is_empty(), "GAIL: no demonstrations to imitate");
    let seed = ctx.seed;
    let envs = VecEnv::new(ctx.env()?, p.n_envs, derive_seed(seed, &["gail", "envs"]))?;
    let (dim, k) = (data.samples.state_dim(), data.samples.num_classes);
    anyhow::ensure!(
        envs.observation_dim() == dim && envs.num_actions() == k,
        "GAIL: the environment has {}-value observations and {} actions, the demonstrations \
         {dim} and {k}",
        envs.observation_dim(),
        envs.num_actions()
    );
    let mut model = ActorCritic::new(
        data.state_shape,
        k,
        &p.hidden,
        p.torso,
        derive_seed(seed, &["gail", "agent"]),
    )
    .map_err(|e| anyhow::anyhow!("GAIL's agent: {e}"))?;
    clone_behaviour(
        &mut model.actor,
        data,
        p.bc_epochs,
        p.bc_batch_size,
        p.bc_lr,
        seed,
    )?;
    let mut ppo = Ppo::with_model(p.ppo(), envs, model, derive_seed(seed, &["gail", "ppo"]));
    let disc_seed = |i: &str| derive_seed(seed, &["gail", "discriminator", i]);
    let mut critic = match variant {
        Variant::Gail => {
            let with_aux = p.aux_weight > 0.0;
            Critic::Gail {
                d: Trainable::new(p, data, disc_seed("0"), with_aux)?,
                with_aux,
            }
        }
        Variant::RilCo => {
            anyhow::ensure!(
                data.len() >= 4,
                "RIL_CO splits the demonstrations in two halves and needs at least 4, got {}",
                data.len()
            );
            let mut order: Vec<usize> = (0..data.len()).collect();
            order.shuffle(&mut derived_rng(seed, &["gail", "ril-co", "split"]));
            let second = order.split_off(order.len() / 2);
            Critic::RilCo {
                nets: Box::new([
                    Trainable::new(p, data, disc_seed("0"), false)?,
                    Trainable::new(p, data, disc_seed("1"), false)?,
                ]),
                halves: [order, second],
            }
        }
        Variant::SailSoft => Critic::Sail {
            d: Trainable::new(p, data, disc_seed("0"), false)?,
            schedule: sail::Schedule {
                warmup: p.sail_warmup,
                exponent: p.sail_exponent,
                total_steps: (p.iterations() * p.n_envs * p.n_steps) as f64,
            },
            weights: vec![1.0; data.len()],
            k: None,
        },
    };
    let mut draws = Draws {
        session: ctx.loss.session(data),
        expert: derived_rng(seed, &["gail", "expert"]),
        loss: derived_rng(seed, &["gail", "loss"]),
    };
    let mut shuffle_rng = derived_rng(seed, &["gail", "shuffle"]);
    let iterations = p.iterations();
    let mut epochs = Vec::with_capacity(iterations);
    let mut buf = Buffers::default();
    for it in 1..=iterations {
        let steps_before = ((it - 1) * p.n_envs * p.n_steps) as f64;
        let rollout = ppo.collect()?;
        critic.begin_iteration(it, steps_before, data, &mut draws.session);
        let mut acc = EpochAccumulator::default();
        let mut tally = Tally::default();
        let mut order: Vec<usize> = (0..rollout.len()).collect();
        for _ in 0..p.disc_epochs {
            order.shuffle(&mut shuffle_rng);
            for chunk in order.chunks(p.disc_batch_size) {
                critic.step(
                    p, ctx, &rollout, chunk, &mut buf, &mut draws, &mut acc, &mut tally,
                )?;
            }
            anyhow::ensure!(
                tally.loss.is_finite(),
                "{variant:?}: the discriminator's loss became {} in iteration {it}",
                tally.loss
            );
        }
        let rewards = critic.rewards(p, &rollout);
        let stats = ppo.update(&rollout, &rewards)?;
        let mut metrics = acc.finish(it);
        metrics.loss = tally.loss / tally.steps.max(1) as f64;
        let extra = &mut metrics.extra;
        if !matches!(critic, Critic::Sail { .. }) {
            extra.insert(
                "disc_acc_expert".into(),
                tally.right_expert as f64 / tally.expert_seen.max(1) as f64,
            );
            extra.insert(
                "disc_acc_agent".into(),
                tally.right_agent as f64 / tally.seen.max(1) as f64,
            );
        }
        extra.insert("disc_reward".into(), mean(&rewards));
        extra.insert("ppo_entropy".into(), stats.entropy);
        match &critic {
            Critic::RilCo { .. } => {
                extra.insert(
                    "pseudo_negatives".into(),
                    tally.pseudo as f64 / tally.steps.max(1) as f64,
                );
            }
            Critic::Sail { weights, k, .. } => {
                extra.insert("sail_weight".into(), mean(weights));
                extra.insert(
                    "critic_gap".into(),
                    tally.critic_gap / tally.steps.max(1) as f64,
                );
                if let Some(k) = k {
                    extra.insert("sail_threshold".into(), *k);
                }
            }
            Critic::Gail { .. } => {}
        }
        if !rollout.episodes.is_empty() {
            let returns: Vec<f64> = rollout.episodes.iter().map(|e| e.ret).collect();
            extra.insert(
                "agent_return".into(),
                returns.iter().sum::<f64>() / returns.len() as f64,
            );
        }
        epochs.push(metrics);
        ctx.progress.update(it as u64, iterations as u64);
    }
    let discriminator = match critic {
        Critic::Gail { d, .. } | Critic::Sail { d, .. } => d.net,
        Critic::RilCo { nets, .. } => {
            let [first, _] = *nets;
            first.net
        }
    };
    Ok(GailOutcome {
        model: ppo.model().clone(),
        discriminator,
        epochs,
    })
}

/// Demonstration pairs per evaluation chunk (SAIL's values on the whole set).
const CHUNK: usize = 4096;

impl Critic {
    fn begin_iteration(
        &mut self,
        it: usize,
        t: f64,
        data: &TrainingSet<'_>,
        session: &mut LossSession<'_>,
    ) {
        match self {
            Critic::Gail { d, .. } => session.start_epoch(it, &d.net.auxiliary()),
            Critic::RilCo { .. } => {}
            Critic::Sail {
                d,
                schedule,
                weights,
                k,
            } => {
                let s = data.samples;
                let mut values = Vec::with_capacity(s.len());
                for start in (0..s.len()).step_by(CHUNK) {
                    let n = CHUNK.min(s.len() - start);
                    let f = d.net.logits(
                        &s.states.rows(start..start + n),
                        &s.labels[start..start + n],
                        n,
                    );
                    values.extend(f.iter().map(|&f| sail::critic(f)));
                }
                let (w, threshold) = schedule.weights(t, &values);
                *weights = w;
                *k = threshold;
            }
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn step(
        &mut self,
        p: &GailParams,
        ctx: &TrainContext<'_>,
        rollout: &Rollout,
        chunk: &[usize],
        buf: &mut Buffers,
        draws: &mut Draws<'_>,
        acc: &mut EpochAccumulator,
        tally: &mut Tally,
    ) -> anyhow::Result<()> {
        let data = ctx.data;
        let m = chunk.len();
        buf.agent(chunk, rollout);
        tally.steps += 1;
        tally.seen += m;
        match self {
            Critic::Gail { d, with_aux } => {
                let demo = sample_indices(data.len(), m, &mut draws.expert);
                buf.expert(data, &demo);
                let expert = d.net.forward(
                    &buf.expert_states,
                    &buf.expert_labels,
                    demo.len(),
                    *with_aux,
                );
                let agent = d
                    .net
                    .forward(&buf.agent_states, &buf.agent_actions, m, *with_aux);
                // D = σ(d) is the probability of the agent's.
                tally.right_expert += count(&expert.d.values(), |d| d < 0.0);
                tally.expert_seen += demo.len();
                tally.right_agent += count(&agent.d.values(), |d| d > 0.0);
                let (le, ve) = Discriminator::bce_loss(expert.d, false, None);
                let (la, va) = Discriminator::bce_loss(agent.d, true, None);
                let mut loss = le + la;
                let mut total = ve + va;
                if let (Some(aux_e), Some(aux_a)) = (expert.aux, agent.aux) {
                    let head = d.net.auxiliary();
                    let (dim, k) = (data.samples.state_dim(), data.samples.num_classes);
                    let expert_batch = LossBatch {
                        samples: Labelled {
                            states: ObsSlice::f32(&buf.expert_states, dim),
                            labels: &buf.expert_labels,
                            num_classes: k,
                        },
                        clean_labels: data.clean_labels.map(|_| buf.expert_clean.as_slice()),
                    };
                    let (ue, diag) =
                        draws
                            .session
                            .batch_loss(aux_e, &expert_batch, &head, &mut draws.loss);
                    let agent_batch = LossBatch {
                        samples: Labelled {
                            states: ObsSlice::f32(&buf.agent_states, dim),
                            labels: &buf.agent_actions,
                            num_classes: k,
                        },
                        clean_labels: None,
                    };
                    // The agent's pairs carry its own actions: clean labels (forward
                    // correction's T is the demonstrations' noise, so CE there).
                    let (ua, diag_a) = ctx.loss.on_clean_labels().batch_loss(
                        aux_a,
                        &agent_batch,
                        &head,
                        &mut draws.loss,
                    );
                    acc.add(&diag);
                    total += p.aux_weight * (diag.loss + diag_a.loss);
                    loss = loss + (p.aux_weight as f32) * (ue + ua);
                }
                tally.loss += total;
                d.step(loss, *with_aux);
            }
            Critic::RilCo { nets, halves } => {
                // Both classifiers' positives and pseudo-negatives, chosen with the weights
                // as they are before this step.
                let mut plans = Vec::with_capacity(2);
                for own in 0..2 {
                    let other = 1 - own;
                    let positives: Vec<usize> =
                        sample_indices(halves[own].len(), m, &mut draws.expert)
                            .into_iter()
                            .map(|i| halves[own][i])
                            .collect();
                    let candidates: Vec<usize> = sample_indices(
                        halves[other].len(),
                        ril_co::CANDIDATES_PER_PAIR * m,
                        &mut draws.expert,
                    )
                    .into_iter()
                    .map(|i| halves[other][i])
                    .collect();
                    buf.expert(data, &candidates);
                    let scores = nets[other].net.logits(
                        &buf.expert_states,
                        &buf.expert_labels,
                        candidates.len(),
                    );
                    plans.push((positives, ril_co::pseudo_negatives(&candidates, &scores, m)));
                }
                for (own, (positives, pseudo)) in plans.into_iter().enumerate() {
                    let net = &mut nets[own];
                    buf.expert(data, &positives);
                    let g_e = net
                        .net
                        .forward(
                            &buf.expert_states,
                            &buf.expert_labels,
                            positives.len(),
                            false,
                        )
                        .d;
                    let g_a = net
                        .net
                        .forward(&buf.agent_states, &buf.agent_actions, m, false)
                        .d;
                    if own == 0 {
                        tally.right_expert += count(&g_e.values(), |g| g > 0.0);
                        tally.expert_seen += positives.len();
                        tally.right_agent += count(&g_a.values(), |g| g < 0.0);
                    }
                    let use_pseudo = pseudo.len() > 1;
                    let agent_weight = if use_pseudo {
                        1.0 - ril_co::PSEUDO_WEIGHT
                    } else {
                        1.0
                    };
                    let (ve, ge) = ril_co::mean_apl(&g_e.values(), 1.0, 1.0);
                    let (va, ga) = ril_co::mean_apl(&g_a.values(), -1.0, agent_weight);
                    let mut loss = surrogate_loss(g_e, ge, ve) + surrogate_loss(g_a, ga, va);
                    let mut total = ve + va;
                    if use_pseudo {
                        buf.expert(data, &pseudo);
                        let g_p = net
                            .net
                            .forward(&buf.expert_states, &buf.expert_labels, pseudo.len(), false)
                            .d;
                        let (vp, gp) = ril_co::mean_apl(&g_p.values(), -1.0, ril_co::PSEUDO_WEIGHT);
                        loss = loss + surrogate_loss(g_p, gp, vp);
                        total += vp;
                        if own == 0 {
                            tally.pseudo += pseudo.len();
                        }
                    }
                    if own == 0 {
                        tally.loss += total;
                    }
                    net.step(loss, false);
                }
            }
            Critic::Sail { d, weights, .. } => {
                let demo = sample_indices(data.len(), m, &mut draws.expert);
                buf.expert(data, &demo);
                let w: Vec<f32> = demo.iter().map(|&i| weights[i]).collect();
                let f_e = d
                    .net
                    .forward(&buf.expert_states, &buf.expert_labels, demo.len(), false)
                    .d;
                let f_a = d
                    .net
                    .forward(&buf.agent_states, &buf.agent_actions, m, false)
                    .d;
                let ((ve, ge), (va, ga)) = sail::critic_loss(&f_e.values(), &w, &f_a.values());
                // A Wasserstein critic's level is arbitrary (it classifies nothing): what it
                // separates is the gap between the demonstrations' mean value and the agent's.
                let value = |f: &[f32]| {
                    f.iter().map(|&x| sail::critic(x)).sum::<f64>() / f.len().max(1) as f64
                };
                tally.critic_gap += value(&f_e.values()) - value(&f_a.values());
                tally.loss += ve + va;
                d.step(
                    surrogate_loss(f_e, ge, ve) + surrogate_loss(f_a, ga, va),
                    false,
                );
            }
        }
        Ok(())
    }

    /// The agent's rewards for the rollout's pairs.
    fn rewards(&self, p: &GailParams, rollout: &Rollout) -> Vec<f32> {
        let net = match self {
            Critic::Gail { d, .. } | Critic::Sail { d, .. } => &d.net,
            Critic::RilCo { nets, .. } => &nets[0].net,
        };
        let scores = net.logits(&rollout.states, &rollout.actions, rollout.len());
        scores
            .into_iter()
            .map(|x| match self {
                Critic::Gail { .. } => p.reward.reward(x),
                Critic::RilCo { .. } => ril_co::reward(x),
                Critic::Sail { .. } => sail::critic(x) as f32,
            })
            .collect()
    }
}

fn count(values: &[f32], pred: impl Fn(f32) -> bool) -> usize {
    values.iter().filter(|&&v| pred(v)).count()
}

fn mean(v: &[f32]) -> f64 {
    v.iter().map(|&x| f64::from(x)).sum::<f64>() / v.len().max(1) as f64
}

/// Reused minibatch buffers.
#[derive(Default)]
struct Buffers {
    expert_states: Vec<f32>,
    expert_labels: Vec<u32>,
    expert_clean: Vec<u32>,
    agent_states: Vec<f32>,
    agent_actions: Vec<u32>,
}

impl Buffers {
    fn expert(&mut self, data: &TrainingSet<'_>, demo: &[usize]) {
        data.samples.states.gather(demo, &mut self.expert_states);
        self.expert_labels.clear();
        self.expert_clean.clear();
        for &i in demo {
            self.expert_labels.push(data.samples.labels[i]);
            if let Some(c) = data.clean_labels {
                self.expert_clean.push(c[i]);
            }
        }
    }

    fn agent(&mut self, agent: &[usize], rollout: &Rollout) {
        self.agent_states.clear();
        self.agent_actions.clear();
        for &i in agent {
            self.agent_states.extend_from_slice(rollout.state(i));
            self.agent_actions.push(rollout.actions[i]);
        }
    }
}
