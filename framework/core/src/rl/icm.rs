//! The Intrinsic Curiosity Module (Pathak, Agrawal, Efros & Darrell 2017) as tianshou's
//! `IntrinsicCuriosityModule` / `ICMPolicy` implement it — the reward of the paper's offline
//! imitation learners (discrete BCQ, method §6), which never read the environment's reward.
//!
//! method §6, for a batch of transitions `(s_i, a_i, s'_i)`:
//! - a feature net `φ` (an MLP, or a convolutional torso for images);
//! - a forward model predicting `φ̂(s') = f([φ(s), onehot(a)])`;
//! - an inverse model classifying `a` from `[φ(s), φ(s')]`;
//! - the forward error `e_i = 0.5·Σ_j (φ̂(s'_i)_j − φ(s'_i)_j)²`;
//! - the intrinsic reward `r_i = reward_scale · e_i` (default 0.01);
//! - the loss `(1 − β)·CE(inverse, a) + β·mean_i(e_i)` (default β = 0.2), minimised by its own
//!   Adam. Gradients flow through every use of `φ` — both sides of the forward error
//!   included, as in tianshou (`φ(s')` is not detached).
//!
//! The reward of a batch is computed by the module *before* its update on that batch
//! (tianshou computes it in `process_fn`, then learns), which [`Icm::step`] does in one call.

use crate::nn::{
    mse_loss, Adam, AdamConfig, Architecture, Loss, LossGraph, MseWeights, Network, PositiveKind,
    TorsoKind,
};

/// The ICM's sizes and weights.
#[derive(Debug, Clone, PartialEq)]
pub struct IcmConfig {
    /// `auto`: the feature net gets the Nature-DQN convolutional torso for image
    /// observations, none for vectors; `mlp` or `nature-cnn` to force.
    pub torso: TorsoKind,
    /// Hidden layer widths of the feature net's dense part (tianshou's CartPole test: `[64]`).
    pub feature_hidden: Vec<usize>,
    /// Width of `φ(s)` (tianshou's CartPole test: 64). The feature net's output is linear.
    pub feature_dim: usize,
    /// Hidden layer widths of the forward and the inverse model (tianshou: `[64]`).
    pub model_hidden: Vec<usize>,
    /// `reward_scale`: the intrinsic reward is `reward_scale · e` (method §6: 0.01).
    pub reward_scale: f32,
    /// `β`, the forward error's weight in the loss (method §6: 0.2).
    pub forward_weight: f32,
    /// Adam's learning rate for the module.
    pub lr: f32,
}

impl Default for IcmConfig {
    /// tianshou's CartPole settings: `φ: obs → 64 → 64`, models with one hidden layer of 64,
    /// reward scale 0.01, β = 0.2, lr 3e-4.
    fn default() -> Self {
        Self {
            torso: TorsoKind::Auto,
            feature_hidden: vec![64],
            feature_dim: 64,
            model_hidden: vec![64],
            reward_scale: 0.01,
            forward_weight: 0.2,
            lr: 3e-4,
        }
    }
}

/// What one batch gave.
#[derive(Debug, Clone, PartialEq)]
pub struct IcmStep {
    /// The intrinsic reward of every transition, `reward_scale · e_i`.
    pub rewards: Vec<f32>,
    /// The loss `(1 − β)·CE + β·mean(e)`.
    pub loss: f64,
    /// The inverse model's cross-entropy.
    pub inverse_loss: f64,
    /// `mean_i e_i`.
    pub forward_error: f64,
    /// The fraction of the batch whose action the inverse model's argmax recovers.
    pub inverse_accuracy: f64,
}

/// The module: three networks and their optimiser.
#[derive(Debug, Clone)]
pub struct Icm {
    phi: Network,
    forward: Network,
    inverse: Network,
    adam: Adam,
    cfg: IcmConfig,
    num_actions: usize,
}

impl Icm {
    /// A module for observations of `shape` and `num_actions` actions, initialised from
    /// `seed`; or why the configuration cannot be built (e.g. a torso for vectors).
    pub fn new(
        shape: &[usize],
        num_actions: usize,
        cfg: IcmConfig,
        seed: u64,
    ) -> Result<Self, String> {
        let arch = Architecture::for_observations(
            cfg.torso,
            shape,
            cfg.feature_hidden.clone(),
            cfg.feature_dim,
            0.0,
        );
        let phi = Network::build(&arch, crate::rng::derive_seed(seed, &["icm", "phi"]))?;
        let mlp = |input: usize, output: usize, name: &str| {
            let mut sizes = vec![input];
            sizes.extend(&cfg.model_hidden);
            sizes.push(output);
            Network::build(
                &Architecture::mlp(&sizes, 0.0),
                crate::rng::derive_seed(seed, &["icm", name]),
            )
        };
        let forward = mlp(cfg.feature_dim + num_actions, cfg.feature_dim, "forward")?;
        let inverse = mlp(2 * cfg.feature_dim, num_actions, "inverse")?;
        let adam = Adam::for_sets(
            &[&phi, &forward, &inverse],
            AdamConfig {
                lr: cfg.lr,
                ..AdamConfig::default()
            },
        );
        Ok(Self {
            phi,
            forward,
            inverse,
            adam,
            cfg,
            num_actions,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &IcmConfig {
        &self.cfg
    }

    /// The loss of a batch of `n` transitions (row-major `states`, `next_states`; `actions`
    /// in `0..num_actions`) and what it gave, without updating anything.
    ///
    /// # Panics
    /// If the lengths disagree or an action is out of range.
    pub fn loss(
        &self,
        states: &[f32],
        actions: &[u32],
        next_states: &[f32],
        n: usize,
    ) -> (Loss, IcmStep) {
        icm_loss(
            (&self.phi, &self.forward, &self.inverse),
            &self.cfg,
            self.num_actions,
            (states, actions, next_states, n),
        )
    }

    /// The batch's intrinsic rewards from the module as it is, then one Adam step on its loss.
    pub fn step(
        &mut self,
        states: &[f32],
        actions: &[u32],
        next_states: &[f32],
        n: usize,
    ) -> IcmStep {
        let (loss, out) = self.loss(states, actions, next_states, n);
        let grads = loss.backward();
        self.adam.step_sets(
            &mut [&mut self.phi, &mut self.forward, &mut self.inverse],
            &grads,
        );
        out
    }
}

/// method §6's ICM loss on networks `(φ, forward, inverse)`.
fn icm_loss(
    (phi, forward, inverse): (&Network, &Network, &Network),
    cfg: &IcmConfig,
    num_actions: usize,
    (states, actions, next_states, n): (&[f32], &[u32], &[f32], usize),
) -> (Loss, IcmStep) {
    assert_eq!(
        actions.len(),
        n,
        "{} actions for {n} transitions",
        actions.len()
    );
    let mut onehot = vec![0.0f32; n * num_actions];
    for (i, &a) in actions.iter().enumerate() {
        assert!(
            (a as usize) < num_actions,
            "action {a} out of range for {num_actions} actions"
        );
        onehot[i * num_actions + a as usize] = 1.0;
    }
    let (f, f_again) = phi.forward_taped(states, n, false).fork();
    let (f2, f2_again) = phi.forward_taped(next_states, n, false).fork();
    let predicted = forward.forward_from(f.concat_constant(&onehot, num_actions), false);
    let logits = inverse.forward_from(f_again.concat(f2), false);
    let inverse_accuracy = {
        let values = logits.values();
        let hits = values
            .chunks(num_actions)
            .zip(actions)
            .filter(|(row, &a)| crate::nn::argmax(row) == a as usize)
            .count();
        hits as f64 / n as f64
    };
    let diff = predicted - f2_again;
    let d = cfg.feature_dim;
    let errors: Vec<f64> = diff
        .values()
        .chunks(d)
        .map(|row| 0.5 * row.iter().map(|&x| f64::from(x).powi(2)).sum::<f64>())
        .collect();
    let rewards = errors
        .iter()
        .map(|&e| cfg.reward_scale * e as f32)
        .collect();
    let beta = cfg.forward_weight;
    let ce = LossGraph::new(logits, actions, PositiveKind::Ce).finish(None);
    // mean_i e_i = 0.5 · (1/B)·Σ_i Σ_j d_ij², the latter being `mse_loss` against zeros.
    let squared = mse_loss(diff, &vec![0.0; n * d], MseWeights::default());
    let inverse_loss = ce.value();
    let forward_error = 0.5 * squared.value();
    let loss = (1.0 - beta) * ce + (0.5 * beta) * squared;
    let value = loss.value();
    (
        loss,
        IcmStep {
            rewards,
            loss: value,
            inverse_loss,
            forward_error,
            inverse_accuracy,
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::testutil::{all, check_gradients};

    fn small() -> IcmConfig {
        IcmConfig {
            feature_hidden: vec![3],
            feature_dim: 2,
            model_hidden: vec![3],
            reward_scale: 0.5,
            forward_weight: 0.25,
            ..IcmConfig::default()
        }
    }

    fn batch() -> ([f32; 6], [u32; 2], [f32; 6]) {
        (
            [0.5, -1.0, 1.5, 0.25, -0.3, 0.8],
            [1, 0],
            [0.1, 0.7, -0.4, 1.2, 0.0, -0.9],
        )
    }

    /// Known answer on a toy transition, computed by hand from the three networks' plain
    /// outputs: `e = 0.5·‖f([φ(s), onehot(a)]) − φ(s')‖²`, `r = scale·e`, the inverse CE from
    /// the softmax of `inv([φ(s), φ(s')])`, and the loss `(1 − β)·CE + β·mean(e)`.
    #[test]
    fn reward_and_loss_known_answer() {
        let icm = Icm::new(&[3], 2, small(), 7).unwrap();
        let (s, a, s2) = batch();
        let (_, out) = icm.loss(&s, &a, &s2, 2);
        let phi = icm.phi.logits(&s, 2, false);
        let phi2 = icm.phi.logits(&s2, 2, false);
        let mut want_e = Vec::new();
        let mut ce = 0.0;
        for i in 0..2 {
            let mut input = phi[2 * i..2 * i + 2].to_vec();
            input.extend(if a[i] == 0 { [1.0, 0.0] } else { [0.0, 1.0] });
            let pred = icm.forward.logits(&input, 1, false);
            let e: f64 = 0.5
                * pred
                    .iter()
                    .zip(&phi2[2 * i..2 * i + 2])
                    .map(|(&p, &q)| f64::from(p - q).powi(2))
                    .sum::<f64>();
            want_e.push(e);
            let mut pair = phi[2 * i..2 * i + 2].to_vec();
            pair.extend(&phi2[2 * i..2 * i + 2]);
            let z = icm.inverse.logits(&pair, 1, false);
            let p = crate::nn::softmax_rows(&z, 2);
            ce -= f64::from(p[a[i] as usize]).ln() / 2.0;
        }
        for (r, e) in out.rewards.iter().zip(&want_e) {
            assert!((f64::from(*r) - 0.5 * e).abs() < 1e-6, "{r} vs {e}");
        }
        let mean_e = (want_e[0] + want_e[1]) / 2.0;
        assert!((out.forward_error - mean_e).abs() < 1e-6);
        assert!(
            (out.inverse_loss - ce).abs() < 1e-5,
            "{} {ce}",
            out.inverse_loss
        );
        assert!((out.loss - (0.75 * ce + 0.25 * mean_e)).abs() < 1e-5);
    }

    /// The loss's gradient in every parameter of the three networks against finite
    /// differences (φ is reached through four paths).
    #[test]
    fn gradients_match_finite_differences() {
        let icm = Icm::new(&[3], 2, small(), 3).unwrap();
        let (s, a, s2) = batch();
        let (cfg, k) = (icm.cfg.clone(), 2);
        let run = |phi: &Network, fwd: &Network, inv: &Network| {
            icm_loss((phi, fwd, inv), &cfg, k, (&s, &a, &s2, 2)).0
        };
        check_gradients(
            &icm.phi,
            |m| run(m, &icm.forward, &icm.inverse),
            1e-3,
            2e-3,
            all,
        );
        check_gradients(
            &icm.forward,
            |m| run(&icm.phi, m, &icm.inverse),
            1e-3,
            2e-3,
            all,
        );
        check_gradients(
            &icm.inverse,
            |m| run(&icm.phi, &icm.forward, m),
            1e-3,
            2e-3,
            all,
        );
    }

    /// Training on a deterministic toy world (`s' = s + shift(a)`) drives the forward error
    /// down and teaches the inverse model the action; the same seed gives the same numbers.
    #[test]
    fn learns_a_toy_world_deterministically() {
        let run = || {
            let mut icm = Icm::new(
                &[2],
                2,
                IcmConfig {
                    lr: 3e-3,
                    ..IcmConfig::default()
                },
                1,
            )
            .unwrap();
            let mut rng = crate::rng::derived_rng(5, &["toy"]);
            let mut first = None;
            let mut last = None;
            for _ in 0..400 {
                use rand::Rng as _;
                let mut s = Vec::new();
                let mut a = Vec::new();
                let mut s2 = Vec::new();
                for _ in 0..32 {
                    let (x, y) = (rng.gen_range(-1.0f32..1.0), rng.gen_range(-1.0f32..1.0));
                    let act = rng.gen_range(0..2u32);
                    s.extend([x, y]);
                    a.push(act);
                    s2.extend(if act == 0 { [x + 0.5, y] } else { [x, y - 0.5] });
                }
                let out = icm.step(&s, &a, &s2, 32);
                first.get_or_insert(out.clone());
                last = Some(out);
            }
            (first.unwrap(), last.unwrap())
        };
        let (first, last) = run();
        assert!(last.inverse_accuracy > 0.95, "{last:?}");
        assert!(
            last.inverse_loss < 0.5 * first.inverse_loss,
            "{first:?} {last:?}"
        );
        assert_eq!(run().1, last);
    }
}
