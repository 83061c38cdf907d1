//! BCQ's action constraint and its greedy policy (method §6; Fujimoto, Conti, Ghavamzadeh &
//! Pineau 2019, discrete BCQ).
//!
//! Action `a` is allowed in `s` when `G(a|s)/max_â G(â|s) ≥ τ`, i.e. — as tianshou applies
//! it — when `log G(a|s) − max_â log G(â|s) ≥ ln τ` (an action is masked when the difference
//! is `< ln τ`). The log-softmax shifts every logit of a row by the same constant, so the
//! difference is the logits' own `z_a − max z`; it is computed that way (exactly, with no
//! normaliser to round). The most likely action is always allowed (`0 ≥ ln τ` for `τ ≤ 1`).
//! The policy acts by `argmax` of `Q(s, ·)` over the allowed actions.

use usn_core::nn::{InferenceMlp, Network};
use usn_core::policy::Policy;
use usn_core::rl::masked_argmax;

/// Row by row, which actions `G`'s logits (row-major `n × num_actions`) allow at threshold
/// `ln τ` (`log_tau = ln τ ≤ 0`).
pub fn allowed_actions(g_logits: &[f32], num_actions: usize, log_tau: f32) -> Vec<bool> {
    let mut out = Vec::with_capacity(g_logits.len());
    for row in g_logits.chunks(num_actions) {
        let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        out.extend(row.iter().map(|&z| z - max >= log_tau));
    }
    out
}

/// A network evaluated one observation at a time.
enum Scorer {
    /// A dense network, as plain Rust.
    Dense(InferenceMlp),
    /// A network with a convolutional torso.
    Full(Network),
}

impl Scorer {
    fn new(net: &Network) -> Self {
        if net.torso_layers() == 0 {
            Self::Dense(net.to_inference())
        } else {
            Self::Full(net.clone())
        }
    }

    fn scores(&self, observation: &[f32]) -> Vec<f32> {
        match self {
            Self::Dense(m) => m.logits(observation),
            Self::Full(n) => n.logits(observation, 1, false),
        }
    }
}

/// The trained BCQ policy: `argmax_a Q(s, a)` over the actions `G` allows.
pub struct BcqPolicy {
    q: Scorer,
    g: Scorer,
    log_tau: f32,
    num_actions: usize,
}

impl BcqPolicy {
    /// The policy of Q-network `q` constrained by generative model `g` at threshold `τ`.
    pub fn new(q: &Network, g: &Network, tau: f64) -> Self {
        assert_eq!(q.output_dim(), g.output_dim(), "Q and G disagree on |A|");
        Self {
            q: Scorer::new(q),
            g: Scorer::new(g),
            log_tau: usn_core::nn::arith::lnf(tau as f32),
            num_actions: q.output_dim(),
        }
    }
}

impl Policy for BcqPolicy {
    fn act(&mut self, observation: &[f32]) -> u32 {
        let allowed = allowed_actions(&self.g.scores(observation), self.num_actions, self.log_tau);
        masked_argmax(&self.q.scores(observation), &allowed)
            .expect("G's most likely action is always allowed") as u32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Known answer on a hand-made batch: τ = 0.3 (ln τ ≈ −1.204). Row 1: G ∝ (0.5, 0.3,
    /// 0.2) allows the actions with ratio 1, 0.6, 0.4 (all ≥ 0.3); row 2: G ∝ (0.7, 0.2, 0.1)
    /// has ratios 1, 0.286, 0.143 and allows only action 0; row 3 ties at the threshold:
    /// a ratio of exactly τ is allowed (`< ln τ` masks).
    #[test]
    fn mask_known_answer() {
        let ln = |p: f32| p.ln();
        let g = [
            ln(0.5),
            ln(0.3),
            ln(0.2),
            ln(0.7),
            ln(0.2),
            ln(0.1),
            0.0,
            -1.0,
            -5.0,
        ];
        let allowed = allowed_actions(&g, 3, -1.0);
        assert_eq!(
            allowed,
            [true, true, true, true, false, false, true, true, false]
        );
        let allowed = allowed_actions(&g[..6], 3, 0.3f32.ln());
        assert_eq!(allowed, [true, true, true, true, false, false]);
        // Shifting a row's logits (what the log-softmax does) changes nothing.
        let shifted: Vec<f32> = g[..3].iter().map(|z| z + 7.25).collect();
        assert_eq!(allowed_actions(&shifted, 3, 0.3f32.ln()), [true; 3]);
    }

    /// Known answer: BCQ's constrained double-DQN target on a hand-made batch of three
    /// transitions, |A| = 3, τ = 0.3, γ = 0.9. Row 1: G allows actions 0 and 1 (ratios 1 and
    /// 0.5), the online Q prefers 1 among them (2 > 1; action 2's 9 is masked), the target
    /// values it at 4: y = 0.5 + 0.9·4 = 4.1. Row 2: only action 2 is allowed; target 10:
    /// y = 1 + 9 = 10. Row 3 is terminal: y = r = −1 whatever the networks say.
    #[test]
    fn constrained_double_dqn_target_known_answer() {
        let ln = |p: f32| p.ln();
        let g = [
            ln(0.6),
            ln(0.3),
            ln(0.1),
            ln(0.05),
            ln(0.05),
            ln(0.9),
            0.0,
            0.0,
            0.0,
        ];
        let allowed = allowed_actions(&g, 3, 0.3f32.ln());
        assert_eq!(
            allowed,
            [true, true, false, false, false, true, true, true, true]
        );
        let q_online = [1.0, 2.0, 9.0, 5.0, 6.0, 0.0, 0.0, 0.0, 0.0];
        let q_target = [3.0, 4.0, 100.0, 7.0, 8.0, 10.0, 50.0, 50.0, 50.0];
        let y = usn_core::rl::td_targets(
            &[0.5, 1.0, -1.0],
            &[false, false, true],
            &q_target,
            3,
            0.9,
            usn_core::rl::NextAction::MaskedArgmaxOf {
                values: &q_online,
                allowed: &allowed,
            },
        );
        assert!((y[0] - 4.1).abs() < 1e-6, "{y:?}");
        assert_eq!(&y[1..], &[10.0, -1.0]);
    }

    /// The policy picks the best allowed Q-value, not the best Q-value.
    #[test]
    fn policy_maximises_q_over_the_allowed_actions() {
        // Q: one layer, Q = x·W with W chosen so Q(s) = (s0, 2·s0, 3·s0) (biases 0);
        // G: G logits = (s0, 0, −s0) · 10, so for s0 = 1 only action 0 is allowed.
        let mut q = Network::new(&[1, 3], 0.0, 0);
        let mut g = Network::new(&[1, 3], 0.0, 0);
        q.set_parameters(vec![vec![1.0, 2.0, 3.0], vec![0.0; 3]]);
        g.set_parameters(vec![vec![10.0, 0.0, -10.0], vec![0.0; 3]]);
        let mut policy = BcqPolicy::new(&q, &g, 0.3);
        assert_eq!(policy.act(&[1.0]), 0);
        // s0 = −1: G allows only action 2, Q's smallest there (−3 < −2 < −1): still chosen.
        assert_eq!(policy.act(&[-1.0]), 2);
        // With τ tiny every action is allowed: Q's argmax (action 2 at s0 = 1).
        let mut free = BcqPolicy::new(&q, &g, 1e-12);
        assert_eq!(free.act(&[1.0]), 2);
    }
}
