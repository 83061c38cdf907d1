//! GAIL's discriminator `D = f_d∘h` and its auxiliary action head `f_l∘h` (method §6, the
//! paper's §5.2 and eq. 14).
//!
//! - `h` is a feature trunk on the **state** (an MLP, or the Nature-DQN convolutions for
//!   images), `F` features wide.
//! - `f_d` reads `[h(s), onehot(a)]` and gives one logit `d(s, a)`; `D(s, a) = σ(d)` is the
//!   probability that the pair is the **agent's** (Ho & Ermon 2016, eq. 14:
//!   `max_φ E_agent[log D] + E_expert[log(1 − D)]`), as the paper's code base
//!   (`yunke-wang/gail_atari`) labels it.
//! - `f_l` is one fully-connected layer on `h(s)` giving `|A|` action logits: the **target
//!   model** USN trains (GAIL-USN) and `usn study` inspects.
//!
//! The action enters after the trunk, as in the paper's code base (its Atari discriminator
//! concatenates the action to the convolutional features): were `h` to read `a`, `f_l∘h`
//! could copy the label from its input and USN's loss would say nothing about the state.

use usn_core::model::TargetModel;
use usn_core::nn::arith::{exp, ln_1p};
use usn_core::nn::{surrogate_loss, Architecture, Logits, Loss, Network, TorsoKind};
use usn_core::rng::derive_seed;

/// The discriminator's sizes.
#[derive(Debug, Clone, PartialEq)]
pub struct DiscriminatorShape {
    /// The trunk's torso.
    pub torso: TorsoKind,
    /// The trunk's hidden widths.
    pub hidden: Vec<usize>,
    /// The trunk's output width `F` (the features `f_d` and `f_l` read).
    pub features: usize,
    /// `f_d`'s hidden widths.
    pub head_hidden: Vec<usize>,
    /// Dropout after each of the trunk's hidden layers (MC dropout on the auxiliary head
    /// needs > 0).
    pub dropout: f32,
}

/// `h`, `f_d` and `f_l`.
#[derive(Debug, Clone)]
pub struct Discriminator {
    trunk: Network,
    head: Network,
    aux: Network,
    num_actions: usize,
}

/// What the agent is rewarded with, from the discriminator's logit `d` (`D = σ(d)`, the
/// probability of the agent's).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RewardForm {
    /// `−log D(s, a) = softplus(−d)` (the paper's code base): always positive, so it also
    /// rewards staying alive.
    #[default]
    NegLogD,
    /// `log(1 − D) − log D = −d` (the logit; Fu et al. 2018's form): no sign bias.
    Logit,
}

impl RewardForm {
    /// The reward of a pair whose discriminator logit is `d`.
    pub fn reward(self, d: f32) -> f32 {
        match self {
            Self::NegLogD => softplus(-f64::from(d)) as f32,
            Self::Logit => -d,
        }
    }
}

/// `ln(1 + eˣ)`, without overflow (`exp`, `ln_1p` as `usn_core::nn::arith`'s: portable in
/// portable arithmetic).
pub fn softplus(x: f64) -> f64 {
    if x > 0.0 {
        x + ln_1p(exp(-x))
    } else {
        ln_1p(exp(x))
    }
}

/// `σ(x)` (`exp` as `usn_core::nn::arith`'s).
pub fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + exp(-x))
}

/// The binary cross-entropy of logits `d` against one label for the whole batch (`agent`:
/// target 1, else 0), each sample weighted by `weights` (`None`: all 1), divided by the batch
/// size: `(1/B)·Σ_i w_i·softplus(∓d_i)`, and its gradient `w_i·(σ(d_i) − y)/B`.
pub fn bce(d: &[f32], agent: bool, weights: Option<&[f32]>) -> (f64, Vec<f32>) {
    let scale = 1.0 / d.len().max(1) as f64;
    let y = if agent { 1.0 } else { 0.0 };
    let mut value = 0.0;
    let grad = d
        .iter()
        .enumerate()
        .map(|(i, &di)| {
            let w = weights.map_or(1.0, |w| f64::from(w[i]));
            let di = f64::from(di);
            value += w * softplus(if agent { -di } else { di }) * scale;
            (w * (sigmoid(di) - y) * scale) as f32
        })
        .collect();
    (value, grad)
}

/// One-hot rows of `actions` over `k` actions.
pub fn one_hot(actions: &[u32], k: usize) -> Vec<f32> {
    let mut out = vec![0.0; actions.len() * k];
    for (i, &a) in actions.iter().enumerate() {
        out[i * k + a as usize] = 1.0;
    }
    out
}

/// The recorded outputs of one forward pass over a batch of pairs.
pub struct PairOutputs {
    /// `d(s, a)`, `B × 1`.
    pub d: Logits,
    /// `f_l(h(s))`, `B × |A|`, when asked for.
    pub aux: Option<Logits>,
}

impl Discriminator {
    /// A fresh discriminator for observations of `shape` and `num_actions` actions.
    pub fn new(
        shape: &[usize],
        num_actions: usize,
        s: &DiscriminatorShape,
        seed: u64,
    ) -> Result<Self, String> {
        let trunk = Network::build(
            &Architecture::for_observations(
                s.torso,
                shape,
                s.hidden.clone(),
                s.features,
                s.dropout,
            ),
            derive_seed(seed, &["discriminator", "trunk"]),
        )?;
        let mut head_sizes = vec![s.features + num_actions];
        head_sizes.extend(&s.head_hidden);
        head_sizes.push(1);
        let head = Network::build(
            &Architecture::mlp(&head_sizes, 0.0),
            derive_seed(seed, &["discriminator", "head"]),
        )?;
        let aux = Network::build(
            &Architecture::mlp(&[s.features, num_actions], 0.0),
            derive_seed(seed, &["discriminator", "aux"]),
        )?;
        Ok(Self {
            trunk,
            head,
            aux,
            num_actions,
        })
    }

    /// Number of actions.
    pub fn num_actions(&self) -> usize {
        self.num_actions
    }

    /// `d(s, a)` of `n` pairs, no gradient, dropout off.
    pub fn logits(&self, states: &[f32], actions: &[u32], n: usize) -> Vec<f32> {
        let mut x = Vec::with_capacity(n * self.head.input_dim());
        let h = self.trunk.logits(states, n, false);
        let onehot = one_hot(actions, self.num_actions);
        for (row, code) in h
            .chunks(self.trunk.output_dim())
            .zip(onehot.chunks(self.num_actions))
        {
            x.extend_from_slice(row);
            x.extend_from_slice(code);
        }
        self.head.logits(&x, n, false)
    }

    /// Forward `n` pairs recording the graph: `d`, and `f_l∘h` when `with_aux`.
    pub fn forward(
        &self,
        states: &[f32],
        actions: &[u32],
        n: usize,
        with_aux: bool,
    ) -> PairOutputs {
        let h = self.trunk.forward_taped(states, n, true);
        let onehot = one_hot(actions, self.num_actions);
        if with_aux {
            let (h1, h2) = h.fork();
            PairOutputs {
                d: self
                    .head
                    .forward_from(h1.concat_constant(&onehot, self.num_actions), false),
                aux: Some(self.aux.forward_from(h2, false)),
            }
        } else {
            PairOutputs {
                d: self
                    .head
                    .forward_from(h.concat_constant(&onehot, self.num_actions), false),
                aux: None,
            }
        }
    }

    /// The binary cross-entropy of recorded logits (agent pairs: target 1) as a loss.
    pub fn bce_loss(d: Logits, agent: bool, weights: Option<&[f32]>) -> (Loss, f64) {
        let (value, grad) = bce(&d.values(), agent, weights);
        (surrogate_loss(d, grad, value), value)
    }

    /// The networks `h`, `f_d`, `f_l` (for the optimiser), mutably.
    pub fn parts_mut(&mut self) -> (&mut Network, &mut Network, &mut Network) {
        (&mut self.trunk, &mut self.head, &mut self.aux)
    }

    /// The networks `h`, `f_d`, `f_l`.
    pub fn parts(&self) -> (&Network, &Network, &Network) {
        (&self.trunk, &self.head, &self.aux)
    }

    /// The auxiliary action head as a target model (borrowed).
    pub fn auxiliary(&self) -> AuxiliaryHead<'_> {
        AuxiliaryHead {
            trunk: &self.trunk,
            head: &self.aux,
        }
    }

    /// The auxiliary action head as an owned target model (what training returns).
    pub fn into_auxiliary(self) -> AuxiliaryModel {
        AuxiliaryModel {
            trunk: self.trunk,
            head: self.aux,
        }
    }
}

/// `f_l∘h`, borrowed from a [`Discriminator`]: the target model during training.
#[derive(Clone, Copy)]
pub struct AuxiliaryHead<'a> {
    trunk: &'a Network,
    head: &'a Network,
}

/// `f_l∘h`, owned: the target model a trained GAIL returns.
#[derive(Debug, Clone)]
pub struct AuxiliaryModel {
    trunk: Network,
    head: Network,
}

fn aux_logits(
    trunk: &Network,
    head: &Network,
    states: &[f32],
    n: usize,
    stochastic: bool,
) -> Vec<f32> {
    head.logits(&trunk.logits(states, n, stochastic), n, false)
}

impl TargetModel for AuxiliaryHead<'_> {
    fn num_actions(&self) -> usize {
        self.head.output_dim()
    }

    fn has_dropout(&self) -> bool {
        self.trunk.dropout() > 0.0
    }

    fn batch_logits(&self, states: &[f32], n: usize) -> Vec<f32> {
        aux_logits(self.trunk, self.head, states, n, false)
    }

    fn stochastic_probs(&self, states: &[f32], n: usize) -> Vec<f32> {
        usn_core::nn::softmax_rows(
            &aux_logits(self.trunk, self.head, states, n, true),
            self.num_actions(),
        )
    }
}

impl TargetModel for AuxiliaryModel {
    fn num_actions(&self) -> usize {
        self.head.output_dim()
    }

    fn has_dropout(&self) -> bool {
        self.trunk.dropout() > 0.0
    }

    fn batch_logits(&self, states: &[f32], n: usize) -> Vec<f32> {
        aux_logits(&self.trunk, &self.head, states, n, false)
    }

    fn stochastic_probs(&self, states: &[f32], n: usize) -> Vec<f32> {
        usn_core::nn::softmax_rows(
            &aux_logits(&self.trunk, &self.head, states, n, true),
            self.num_actions(),
        )
    }
}

/// `n` distinct indices of `0..len` drawn uniformly (all of them, shuffled, when `n ≥ len`).
pub fn sample_indices(len: usize, n: usize, rng: &mut usn_core::rng::Rng) -> Vec<usize> {
    if n >= len {
        let mut all: Vec<usize> = (0..len).collect();
        rand::seq::SliceRandom::shuffle(all.as_mut_slice(), rng);
        return all;
    }
    rand::seq::index::sample(rng, len, n).into_vec()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Known answers: at d = 0 both labels cost ln 2 with gradient ±½/B; the rewards at
    /// d = 0 are ln 2 (−log ½) and 0 (the logit).
    #[test]
    fn bce_and_rewards_known_answers() {
        let (v, g) = bce(&[0.0, 0.0], true, None);
        assert!((v - 2f64.ln()).abs() < 1e-12);
        assert_eq!(g, vec![-0.25, -0.25]);
        let (v, g) = bce(&[0.0, 2.0], false, Some(&[1.0, 0.5]));
        let want = (2f64.ln() + 0.5 * (1.0 + 2f64.exp()).ln()) / 2.0;
        assert!((v - want).abs() < 1e-12, "{v} vs {want}");
        assert!((f64::from(g[1]) - 0.5 * sigmoid(2.0) / 2.0).abs() < 1e-7);
        assert!((f64::from(RewardForm::NegLogD.reward(0.0)) - 2f64.ln()).abs() < 1e-7);
        assert_eq!(RewardForm::Logit.reward(0.5), -0.5);
        // An agent-looking pair (d ≫ 0) earns little, an expert-looking one a lot.
        assert!(RewardForm::NegLogD.reward(5.0) < 0.01);
        assert!((RewardForm::NegLogD.reward(-5.0) - 5.0).abs() < 0.01);
        // softplus never overflows.
        assert!((softplus(1000.0) - 1000.0).abs() < 1e-9);
        assert!(softplus(-1000.0) >= 0.0);
    }

    /// The BCE gradient against central finite differences.
    #[test]
    fn bce_gradient_matches_finite_differences() {
        let d = [-1.5f32, 0.3, 2.0];
        let w = [0.2f32, 1.0, 0.7];
        for agent in [true, false] {
            let (_, g) = bce(&d, agent, Some(&w));
            for j in 0..d.len() {
                let h = 1e-3;
                let (mut up, mut down) = (d, d);
                up[j] += h;
                down[j] -= h;
                let numeric = (bce(&up, agent, Some(&w)).0 - bce(&down, agent, Some(&w)).0)
                    / (2.0 * f64::from(h));
                assert!((numeric - f64::from(g[j])).abs() < 1e-5, "{agent} {j}");
            }
        }
    }

    /// The recorded forward pass and the plain one agree, and the auxiliary head reads the
    /// state only (changing the action changes `d`, not `f_l∘h`).
    #[test]
    fn forward_passes_agree_and_the_head_ignores_the_action() {
        let shape = DiscriminatorShape {
            torso: TorsoKind::Mlp,
            hidden: vec![8],
            features: 6,
            head_hidden: vec![5],
            dropout: 0.0,
        };
        let disc = Discriminator::new(&[3], 2, &shape, 1).unwrap();
        let states = [0.1, -0.2, 0.3, 1.0, 0.5, -1.0];
        let out = disc.forward(&states, &[0, 1], 2, true);
        let plain = disc.logits(&states, &[0, 1], 2);
        for (a, b) in out.d.values().iter().zip(&plain) {
            assert!((a - b).abs() < 1e-6);
        }
        let flipped = disc.logits(&states, &[1, 0], 2);
        assert_ne!(plain, flipped);
        let aux = out.aux.unwrap().values();
        let again = disc
            .forward(&states, &[1, 0], 2, true)
            .aux
            .unwrap()
            .values();
        assert_eq!(aux, again);
        assert_eq!(aux, disc.auxiliary().batch_logits(&states, 2));
    }
}
