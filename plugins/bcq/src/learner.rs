//! The training loop shared by `bcq` and `uwac` (method §6; the paper's Algorithm 5, §5.3).
//!
//! Per update, on a batch of `B` transitions `(s, ã, s', terminated)` drawn uniformly with
//! replacement from the demonstrations (`ã` the noisy label, the only action there is):
//!
//! 1. the ICM gives the intrinsic rewards `r` and takes its own step ([`usn_core::rl::Icm`]);
//!    the environment's reward is never read (the training set does not even carry it);
//! 2. the bootstrap action `a* = argmax_{a allowed by G(·|s')} Q(s', a)` (the online network,
//!    dropout off; [`crate::policy::allowed_actions`]) valued by the target network:
//!    `y = r + γ·(1 − terminated)·Q_target(s', a*)` — for UWAC the mean of `T` dropout passes,
//!    and the transition weighted by [`crate::uwac::weights`];
//! 3. the loss `huber(Q(s, ã) − y)` (weighted for UWAC) `+ L_G + λ_z·mean(z_G²)`, where `L_G`
//!    is the recipe's loss (CE → BCQ_ICM, GCE → BCQ_ICM-GCE, USN → BCQ_ICM-USN) of `G`'s
//!    logits `z_G` against `ã` and `λ_z` the imitation-logits penalty; one Adam step over the
//!    Q-network and `G` together (as tianshou's one optimiser over both);
//! 4. the target network is copied every `target_update` updates.
//!
//! `G`'s loss runs through a [`LossSession`], so windowed and whole-set estimators and the
//! epoch-scheduled selection rules work as for BC; an *epoch* is `⌈n / batch_size⌉` updates
//! (as many samples as the demonstrations hold), the session's epoch `e` starting at update
//! `(e − 1)·⌈n/B⌉ + 1`.
//!
//! Terminated transitions do not bootstrap; truncated ones (a time limit) do.

use crate::params::BcqParams;
use crate::policy::{allowed_actions, BcqPolicy};
use crate::uwac;
use rand::Rng as _;
use std::collections::BTreeMap;
use usn_core::batch::Labelled;
use usn_core::learner::{EpochAccumulator, EpochMetrics, TrainContext, TrainingSet};
use usn_core::loss::{LossBatch, LossSession};
use usn_core::nn::{
    square_penalty, td_huber_loss, td_huber_loss_weighted, Adam, AdamConfig, Architecture, Network,
};
use usn_core::obs::ObsSlice;
use usn_core::rl::{masked_argmax, td_targets, Icm, NextAction, TargetNetwork};
use usn_core::rng::{derive_seed, derived_rng};

/// UWAC's settings, when the learner is UWAC.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UwacSettings {
    /// `β` of `β / Var[Q_target]`.
    pub beta: f64,
    /// Dropout passes `T`.
    pub passes: usize,
    /// The weights' range.
    pub clip: [f64; 2],
}

/// What training produced.
pub struct BcqOutcome {
    /// The Q-network.
    pub q: Network,
    /// The generative model `G(a|s)`, the target model.
    pub g: Network,
    /// One record per `log_every` updates.
    pub epochs: Vec<EpochMetrics>,
}

/// One batch of transitions, row-major, as an update takes it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TransitionBatch {
    /// States `s`, `B × state_dim`.
    pub states: Vec<f32>,
    /// Next states `s'`, `B × state_dim`.
    pub next: Vec<f32>,
    /// The (noisy) action labels `ã`.
    pub labels: Vec<u32>,
    /// The clean labels, when known (USN's selection precision only), else empty.
    pub clean: Vec<u32>,
    /// Whether `s'` is terminal.
    pub terminated: Vec<bool>,
    /// Which transitions of the training set were drawn (empty for a batch made by hand).
    pub indices: Vec<usize>,
}

impl TransitionBatch {
    /// Number of transitions.
    pub fn len(&self) -> usize {
        self.labels.len()
    }

    /// Whether the batch is empty.
    pub fn is_empty(&self) -> bool {
        self.labels.is_empty()
    }

    /// Refill with `size` transitions of `data` drawn uniformly with replacement.
    pub fn draw(&mut self, data: &TrainingSet<'_>, size: usize, rng: &mut usn_core::rng::Rng) {
        self.indices.clear();
        self.labels.clear();
        self.clean.clear();
        self.terminated.clear();
        for _ in 0..size {
            let i = rng.gen_range(0..data.len());
            self.indices.push(i);
            self.labels.push(data.samples.labels[i]);
            if let Some(c) = data.clean_labels {
                self.clean.push(c[i]);
            }
            self.terminated.push(data.terminated[i]);
        }
        data.samples.states.gather(&self.indices, &mut self.states);
        data.next_states.gather(&self.indices, &mut self.next);
    }
}

/// Sums of the learner's own per-update numbers over a logging interval.
#[derive(Default)]
struct Extras {
    n: usize,
    q_loss: f64,
    penalty: f64,
    icm_loss: f64,
    icm_inverse_accuracy: f64,
    intrinsic_reward: f64,
    allowed: f64,
    weight: f64,
    clipped: f64,
}

impl Extras {
    fn add(&mut self, u: &UpdateReport) {
        self.n += 1;
        self.q_loss += u.q_loss;
        self.penalty += u.imitation_penalty;
        self.icm_loss += u.icm_loss;
        self.icm_inverse_accuracy += u.icm_inverse_accuracy;
        self.intrinsic_reward += u.intrinsic_reward;
        self.allowed += u.allowed_actions;
        if let Some((w, c)) = u.uwac {
            self.weight += w;
            self.clipped += c;
        }
    }

    fn finish(&self, uwac: bool) -> BTreeMap<String, f64> {
        let n = self.n.max(1) as f64;
        let mut out = BTreeMap::from([
            ("q_loss".to_string(), self.q_loss / n),
            ("imitation_penalty".to_string(), self.penalty / n),
            ("icm_loss".to_string(), self.icm_loss / n),
            (
                "icm_inverse_accuracy".to_string(),
                self.icm_inverse_accuracy / n,
            ),
            ("intrinsic_reward".to_string(), self.intrinsic_reward / n),
            ("allowed_actions".to_string(), self.allowed / n),
        ]);
        if uwac {
            out.insert("uwac_weight".to_string(), self.weight / n);
            out.insert("uwac_clipped".to_string(), self.clipped / n);
        }
        out
    }
}

/// What one update reports.
#[derive(Debug, Clone)]
pub struct UpdateReport {
    /// `G`'s loss and USN's diagnostics.
    pub g: usn_core::loss::StepDiagnostics,
    /// The (weighted) Huber loss of the Q-network.
    pub q_loss: f64,
    /// `mean(z_G²)`, before its weight.
    pub imitation_penalty: f64,
    /// The ICM's loss and its inverse model's accuracy on the batch.
    pub icm_loss: f64,
    /// See [`UpdateReport::icm_loss`].
    pub icm_inverse_accuracy: f64,
    /// The batch's mean intrinsic reward.
    pub intrinsic_reward: f64,
    /// The fraction of (next state, action) pairs `G` allows.
    pub allowed_actions: f64,
    /// UWAC: the batch's mean weight and the fraction of weights at a clip bound.
    pub uwac: Option<(f64, f64)>,
}

/// The networks and optimisers of one BCQ (or UWAC) run, updated one batch at a time.
#[derive(Clone)]
pub struct Trainer {
    q: Network,
    g: Network,
    target: TargetNetwork<Network>,
    icm: Icm,
    adam: Adam,
    loss_rng: usn_core::rng::Rng,
    log_tau: f32,
    gamma: f32,
    penalty: f32,
    num_actions: usize,
    state_dim: usize,
    uwac: Option<UwacSettings>,
    updates: usize,
}

impl Trainer {
    /// Fresh networks for observations of `shape` and `num_actions` actions, from `seed`.
    pub fn new(
        p: &BcqParams,
        q_dropout: f32,
        uwac: Option<UwacSettings>,
        shape: &[usize],
        num_actions: usize,
        seed: u64,
    ) -> anyhow::Result<Self> {
        let name = if uwac.is_some() { "UWAC" } else { "BCQ" };
        let hidden = p.hidden_for(shape);
        let build = |dropout: f32, part: &str| {
            let arch = Architecture::for_observations(
                p.torso,
                shape,
                hidden.clone(),
                num_actions,
                dropout,
            );
            Network::build(&arch, derive_seed(seed, &["bcq", part]))
                .map_err(|e| anyhow::anyhow!("{name} (torso = {:?}): {e}", p.torso))
        };
        let q = build(q_dropout, "q")?;
        let g = build(p.dropout, "g")?;
        let icm = Icm::new(
            shape,
            num_actions,
            p.icm(),
            derive_seed(seed, &["bcq", "icm"]),
        )
        .map_err(|e| anyhow::anyhow!("{name}'s ICM: {e}"))?;
        let adam = Adam::for_sets(
            &[&q, &g],
            AdamConfig {
                lr: p.lr as f32,
                ..AdamConfig::default()
            },
        );
        Ok(Self {
            target: TargetNetwork::new(&q, p.target_update),
            q,
            g,
            icm,
            adam,
            loss_rng: derived_rng(seed, &["bcq", "loss"]),
            log_tau: usn_core::nn::arith::lnf(p.tau as f32),
            gamma: p.gamma as f32,
            penalty: p.imitation_penalty as f32,
            num_actions,
            state_dim: shape.iter().product(),
            uwac,
            updates: 0,
        })
    }

    /// The Q-network.
    pub fn q(&self) -> &Network {
        &self.q
    }

    /// The generative model `G`.
    pub fn g(&self) -> &Network {
        &self.g
    }

    /// One update on `batch`, `G` trained through the recipe's loss `session` (the module
    /// documentation's steps 1–4).
    pub fn update(
        &mut self,
        batch: &TransitionBatch,
        session: &mut LossSession<'_>,
    ) -> anyhow::Result<UpdateReport> {
        let (b, k) = (batch.len(), self.num_actions);
        // 1. The intrinsic reward, from the ICM before its step on this batch.
        let icm_out = self.icm.step(&batch.states, &batch.labels, &batch.next, b);
        let rewards = &icm_out.rewards;
        // 2. The bootstrap action and the TD targets (no gradient).
        let q_next = self.q.logits(&batch.next, b, false);
        let allowed = allowed_actions(&self.g.logits(&batch.next, b, false), k, self.log_tau);
        let (targets, weights) = match self.uwac {
            None => {
                let next_q = self.target.get().logits(&batch.next, b, false);
                let choice = NextAction::MaskedArgmaxOf {
                    values: &q_next,
                    allowed: &allowed,
                };
                let y = td_targets(rewards, &batch.terminated, &next_q, k, self.gamma, choice);
                (y, None)
            }
            Some(u) => {
                let a_star: Vec<u32> = q_next
                    .chunks(k)
                    .zip(allowed.chunks(k))
                    .map(|(v, m)| masked_argmax(v, m).expect("G's top action is allowed") as u32)
                    .collect();
                let passes: Vec<Vec<f32>> = (0..u.passes)
                    .map(|_| self.target.get().logits(&batch.next, b, true))
                    .collect();
                let (means, vars) = uwac::pass_moments(&passes, &a_star, k);
                // The mean pass as the target's value at a* (a one-column matrix).
                let y = td_targets(
                    rewards,
                    &batch.terminated,
                    &means,
                    1,
                    self.gamma,
                    NextAction::Given(&vec![0; b]),
                );
                let w = uwac::weights(&vars, &batch.terminated, u.beta, u.clip);
                (y, Some(w))
            }
        };
        // 3. One Adam step on the Q loss plus G's loss.
        let q_taped = self.q.forward_taped(&batch.states, b, true);
        let q_loss = match &weights {
            None => td_huber_loss(q_taped, &batch.labels, &targets),
            Some(w) => td_huber_loss_weighted(q_taped, &batch.labels, &targets, w),
        };
        let (g_logits, g_again) = self.g.forward_taped(&batch.states, b, true).fork();
        let loss_batch = LossBatch {
            samples: Labelled {
                states: ObsSlice::f32(&batch.states, self.state_dim),
                labels: &batch.labels,
                num_classes: k,
            },
            clean_labels: (!batch.clean.is_empty()).then_some(batch.clean.as_slice()),
        };
        let (g_loss, diag) = session.batch_loss(g_logits, &loss_batch, &self.g, &mut self.loss_rng);
        let pen = square_penalty(g_again);
        let uwac = match (&weights, self.uwac) {
            (Some(w), Some(u)) => {
                let mean = w.iter().map(|&x| f64::from(x)).sum::<f64>() / b as f64;
                let at_bound = |x: f32| {
                    let x = f64::from(x);
                    x <= u.clip[0] || x >= u.clip[1]
                };
                let clipped = w.iter().filter(|&&x| at_bound(x)).count() as f64 / b as f64;
                Some((mean, clipped))
            }
            _ => None,
        };
        let report = UpdateReport {
            g: diag,
            q_loss: q_loss.value(),
            imitation_penalty: pen.value(),
            icm_loss: icm_out.loss,
            icm_inverse_accuracy: icm_out.inverse_accuracy,
            intrinsic_reward: rewards.iter().map(|&r| f64::from(r)).sum::<f64>() / b as f64,
            allowed_actions: allowed.iter().filter(|&&a| a).count() as f64 / (b * k) as f64,
            uwac,
        };
        let total = q_loss + g_loss + self.penalty * pen;
        self.updates += 1;
        anyhow::ensure!(
            total.value().is_finite(),
            "the loss became {} at update {}",
            total.value(),
            self.updates
        );
        let grads = total.backward();
        self.adam.step_sets(&mut [&mut self.q, &mut self.g], &grads);
        // 4. The target copy.
        self.target.after_step(self.updates, &self.q);
        Ok(report)
    }
}

/// Train BCQ (or UWAC, with `uwac`) on `ctx`'s demonstrations.
pub fn train(
    p: &BcqParams,
    q_dropout: f32,
    uwac: Option<UwacSettings>,
    ctx: &TrainContext<'_>,
) -> anyhow::Result<BcqOutcome> {
    let (data, seed) = (ctx.data, ctx.seed);
    let name = if uwac.is_some() { "UWAC" } else { "BCQ" };
    anyhow::ensure!(!data.is_empty(), "{name}: no demonstrations to train on");
    let n = data.len();
    anyhow::ensure!(
        data.has_transitions(),
        "{name} needs transitions (next states and termination flags); these demonstrations \
         have none"
    );
    let k = data.samples.num_classes;
    let mut trainer = Trainer::new(p, q_dropout, uwac, data.state_shape, k, seed)?;
    let mut session = ctx.loss.session(data);
    let per_epoch = n.div_ceil(p.batch_size);
    let mut sample_rng = derived_rng(seed, &["bcq", "batches"]);
    let mut batch = TransitionBatch::default();
    let mut epochs = Vec::new();
    let (mut acc, mut extras) = (EpochAccumulator::default(), Extras::default());
    for step in 1..=p.updates {
        if (step - 1) % per_epoch == 0 {
            session.start_epoch((step - 1) / per_epoch + 1, &trainer.g);
        }
        batch.draw(data, p.batch_size, &mut sample_rng);
        let report = trainer
            .update(&batch, &mut session)
            .map_err(|e| anyhow::anyhow!("{name}: {e}"))?;
        acc.add(&report.g);
        extras.add(&report);
        if step % p.log_every == 0 || step == p.updates {
            let mut m = acc.finish(epochs.len() + 1);
            m.extra = extras.finish(uwac.is_some());
            epochs.push(m);
            acc = EpochAccumulator::default();
            extras = Extras::default();
            ctx.progress.update(step as u64, p.updates as u64);
        }
    }
    Ok(BcqOutcome {
        q: trainer.q,
        g: trainer.g,
        epochs,
    })
}

impl BcqOutcome {
    /// The greedy constrained policy at threshold `τ`.
    pub fn policy(&self, tau: f64) -> BcqPolicy {
        BcqPolicy::new(&self.q, &self.g, tau)
    }
}
