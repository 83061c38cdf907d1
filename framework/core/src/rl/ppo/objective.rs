//! PPO's per-minibatch objective in closed form (Schulman et al. 2017, as stable-baselines3
//! computes it), with its exact gradient with respect to the actor's logits and the critic's
//! values, so that it enters the network graph as a surrogate ([`crate::nn::surrogate_loss`]).
//!
//! For a minibatch of `M` samples with actions `a_i`, old log-probabilities `ℓ_i`, advantages
//! `A_i` (normalised by the caller when it asks for it) and returns `R_i`:
//!
//! - ratio `r_i = exp(log π(a_i|s_i) − ℓ_i)`;
//! - clipped surrogate `L_clip = −(1/M)·Σ_i min(r_i·A_i, clip(r_i, 1−c, 1+c)·A_i)`;
//! - entropy bonus `L_ent = −(1/M)·Σ_i H(π(·|s_i))`, weighted by `ent_coef`;
//! - value loss `L_V = (1/M)·Σ_i (V(s_i) − R_i)²` (no value clipping), weighted by `vf_coef`;
//! - total `L = L_clip + ent_coef·L_ent + vf_coef·L_V`.
//!
//! Gradients: `∂ log π(a|s)/∂z_k = [k = a] − p_k`; `∂ min(·)/∂ log π = r·A` where the unclipped
//! term is the smaller (or the ratio is inside the clip range), else 0; `∂H/∂z_k =
//! −p_k·(ln p_k + H)`.

use crate::nn::arith::{exp, ln};

/// PPO's loss coefficients.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Coefficients {
    /// The clip range `c` of the ratio.
    pub clip: f64,
    /// Weight of the entropy bonus.
    pub ent_coef: f64,
    /// Weight of the value loss.
    pub vf_coef: f64,
}

/// One minibatch's objective: its parts, and the gradients of the total.
#[derive(Debug, Clone, PartialEq)]
pub struct Objective {
    /// `L_clip`.
    pub policy_loss: f64,
    /// Mean entropy `(1/M)·Σ H_i` (the bonus is its negative).
    pub entropy: f64,
    /// `L_V`.
    pub value_loss: f64,
    /// The total loss `L`.
    pub total: f64,
    /// Fraction of samples whose ratio left the clip range.
    pub clip_fraction: f64,
    /// Approximate KL divergence `(1/M)·Σ (r_i − 1) − ln r_i` (stable-baselines3's estimate).
    pub approx_kl: f64,
    /// `∂L/∂z`, row-major `M × |A|`.
    pub logits_grad: Vec<f32>,
    /// `∂L/∂V`, one per sample.
    pub values_grad: Vec<f32>,
}

/// Log-softmax of one row of logits, in `f64` (`exp`, `ln` as [`crate::nn::arith`]'s).
pub fn log_softmax(z: &[f32]) -> Vec<f64> {
    let max = z.iter().copied().fold(f32::NEG_INFINITY, f32::max) as f64;
    let lse = ln(z.iter().map(|&v| exp(v as f64 - max)).sum::<f64>()) + max;
    z.iter().map(|&v| v as f64 - lse).collect()
}

/// The objective of a minibatch of `actions.len()` samples from the actor's logits
/// (row-major `M × |A|`) and the critic's values.
///
/// # Panics
/// If the slices' lengths disagree.
pub fn objective(
    logits: &[f32],
    values: &[f32],
    actions: &[u32],
    old_log_probs: &[f32],
    advantages: &[f32],
    returns: &[f32],
    c: Coefficients,
) -> Objective {
    let m = actions.len();
    assert!(m > 0, "an empty minibatch");
    assert_eq!(logits.len() % m, 0, "logits for {m} samples");
    let k = logits.len() / m;
    for (name, len) in [
        ("values", values.len()),
        ("old log-probabilities", old_log_probs.len()),
        ("advantages", advantages.len()),
        ("returns", returns.len()),
    ] {
        assert_eq!(len, m, "{len} {name} for {m} samples");
    }
    let scale = 1.0 / m as f64;
    let (mut policy_loss, mut entropy, mut value_loss) = (0.0, 0.0, 0.0);
    let (mut clipped, mut kl) = (0usize, 0.0);
    let mut logits_grad = vec![0.0f32; m * k];
    let mut values_grad = vec![0.0f32; m];
    for i in 0..m {
        let z = &logits[i * k..(i + 1) * k];
        let logp = log_softmax(z);
        let p: Vec<f64> = logp.iter().map(|&l| exp(l)).collect();
        let a = actions[i] as usize;
        let adv = f64::from(advantages[i]);
        let log_ratio = logp[a] - f64::from(old_log_probs[i]);
        let r = exp(log_ratio);
        let rc = r.clamp(1.0 - c.clip, 1.0 + c.clip);
        let (unclipped, clipped_term) = (r * adv, rc * adv);
        policy_loss -= unclipped.min(clipped_term) * scale;
        if (r - 1.0).abs() > c.clip {
            clipped += 1;
        }
        kl += ((r - 1.0) - log_ratio) * scale;
        // ∂L_clip/∂ log π(a|s): the unclipped branch carries the gradient when it is the
        // smaller one, or when the ratio is inside the range (both branches agree there).
        let d_logp = if unclipped <= clipped_term || (r - rc).abs() == 0.0 {
            -r * adv * scale
        } else {
            0.0
        };
        let h: f64 = -p.iter().zip(&logp).map(|(pk, lk)| pk * lk).sum::<f64>();
        entropy += h * scale;
        let g = &mut logits_grad[i * k..(i + 1) * k];
        for j in 0..k {
            let onehot = if j == a { 1.0 } else { 0.0 };
            let d_policy = d_logp * (onehot - p[j]);
            // L_ent = −mean H, so ∂(ent_coef·L_ent)/∂z_j = ent_coef·p_j·(ln p_j + H)/M.
            let d_entropy = c.ent_coef * p[j] * (logp[j] + h) * scale;
            g[j] = (d_policy + d_entropy) as f32;
        }
        let dv = f64::from(values[i]) - f64::from(returns[i]);
        value_loss += dv * dv * scale;
        values_grad[i] = (c.vf_coef * 2.0 * dv * scale) as f32;
    }
    Objective {
        policy_loss,
        entropy,
        value_loss,
        total: policy_loss - c.ent_coef * entropy + c.vf_coef * value_loss,
        clip_fraction: clipped as f64 * scale,
        approx_kl: kl,
        logits_grad,
        values_grad,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const C: Coefficients = Coefficients {
        clip: 0.2,
        ent_coef: 0.01,
        vf_coef: 0.5,
    };

    /// Known answer, one sample per case with two actions and logits (0, 0) (p = ½, ½,
    /// log π(a) = −ln 2, H = ln 2), old log-probability chosen to set the ratio.
    #[test]
    fn clipped_surrogate_known_answers() {
        let half = (0.5f64).ln() as f32;
        let run =
            |old: f32, adv: f32| objective(&[0.0, 0.0], &[1.0], &[0], &[old], &[adv], &[3.0], C);
        // Ratio 1 (old = log ½): L_clip = −A.
        let o = run(half, 2.0);
        assert!((o.policy_loss + 2.0).abs() < 1e-6, "{o:?}");
        assert!((o.entropy - 2f64.ln()).abs() < 1e-9);
        // V = 1, R = 3: (1 − 3)² = 4.
        assert!((o.value_loss - 4.0).abs() < 1e-12);
        assert!((o.total - (-2.0 - 0.01 * 2f64.ln() + 0.5 * 4.0)).abs() < 1e-6);
        assert_eq!(o.clip_fraction, 0.0);
        // ∂L/∂V = 0.5·2·(1 − 3) = −2.
        assert!((o.values_grad[0] + 2.0).abs() < 1e-6);
        // Ratio 2 (old = log ¼), A > 0: clipped at 1.2, no policy gradient.
        let o = run((0.25f64).ln() as f32, 1.0);
        assert!((o.policy_loss + 1.2).abs() < 1e-6, "{o:?}");
        assert_eq!(o.clip_fraction, 1.0);
        // Only the entropy's gradient is left, and at p = (½, ½) it is zero.
        assert!(o.logits_grad.iter().all(|g| g.abs() < 1e-7), "{o:?}");
        // Ratio 2, A < 0: the unclipped −2 is the smaller, so it counts, gradient −r·A = 2
        // on log π(a): ∂/∂z = 2·(1 − ½, −½)·(−1)… as L = −min: ∂L/∂z_0 = −r·A·(1 − p_0) = 1.
        let o = run((0.25f64).ln() as f32, -1.0);
        assert!((o.policy_loss - 2.0).abs() < 1e-6, "{o:?}");
        assert!((o.logits_grad[0] - 1.0).abs() < 1e-6, "{o:?}");
        assert!((o.logits_grad[1] + 1.0).abs() < 1e-6, "{o:?}");
        // Ratio ½ (old = 0), A > 0: 0.5·A is below the clipped 0.8·A: it counts.
        let o = run(0.0, 1.0);
        assert!((o.policy_loss + 0.5).abs() < 1e-6, "{o:?}");
        assert!((o.logits_grad[0] + 0.25).abs() < 1e-6, "{o:?}");
        // Ratio ½, A < 0: clipped at 0.8 (−0.8 < −0.5), no gradient.
        let o = run(0.0, -1.0);
        assert!((o.policy_loss - 0.8).abs() < 1e-6, "{o:?}");
        assert!(o.logits_grad.iter().all(|g| g.abs() < 1e-7), "{o:?}");
    }

    /// The gradients against central finite differences of the total, on random inputs
    /// away from the clip boundaries.
    #[test]
    fn gradients_match_finite_differences() {
        use rand::Rng;
        let mut rng = crate::rng::rng_from(7);
        let (m, k) = (6, 3);
        let logits: Vec<f32> = (0..m * k).map(|_| rng.gen_range(-2.0..2.0)).collect();
        let values: Vec<f32> = (0..m).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let actions: Vec<u32> = (0..m).map(|_| rng.gen_range(0..k as u32)).collect();
        let advantages: Vec<f32> = (0..m).map(|_| rng.gen_range(-2.0..2.0)).collect();
        let returns: Vec<f32> = (0..m).map(|_| rng.gen_range(-1.0..1.0)).collect();
        // Old log-probabilities that put some ratios inside and some outside the range.
        let old: Vec<f32> = (0..m)
            .map(|i| {
                let lp = log_softmax(&logits[i * k..(i + 1) * k])[actions[i] as usize];
                (lp + [0.0, 0.5, -0.5, 0.05, -0.1, 0.9][i]) as f32
            })
            .collect();
        let f =
            |z: &[f32], v: &[f32]| objective(z, v, &actions, &old, &advantages, &returns, C).total;
        let o = objective(&logits, &values, &actions, &old, &advantages, &returns, C);
        assert!(o.clip_fraction > 0.0 && o.clip_fraction < 1.0, "{o:?}");
        let h = 1e-3f32;
        for j in 0..logits.len() {
            let (mut up, mut down) = (logits.clone(), logits.clone());
            up[j] += h;
            down[j] -= h;
            let numeric = (f(&up, &values) - f(&down, &values)) / (2.0 * f64::from(h));
            let exact = f64::from(o.logits_grad[j]);
            assert!(
                (numeric - exact).abs() < 1e-3,
                "logit {j}: {numeric} vs {exact}"
            );
        }
        for j in 0..m {
            let (mut up, mut down) = (values.clone(), values.clone());
            up[j] += h;
            down[j] -= h;
            let numeric = (f(&logits, &up) - f(&logits, &down)) / (2.0 * f64::from(h));
            let exact = f64::from(o.values_grad[j]);
            assert!(
                (numeric - exact).abs() < 1e-3,
                "value {j}: {numeric} vs {exact}"
            );
        }
    }
}
