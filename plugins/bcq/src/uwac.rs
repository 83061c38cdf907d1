//! UWAC's uncertainty weights (Wu, Zhai, Srivastava, Susskind, Zhang, Salakhutdinov & Goh,
//! *Uncertainty Weighted Actor-Critic for Offline Reinforcement Learning*, ICML 2021, eq. 8;
//! method §6), on top of discrete BCQ.
//!
//! For a batch, the target network runs `T` stochastic forward passes (MC dropout) on the next
//! states; at each row's bootstrap action `a*` (BCQ's constrained argmax of the online
//! network) the passes give `q_t = Q_target^{(t)}(s', a*)`. The target uses their mean
//! `μ = (1/T)·Σ_t q_t` and the transition's Bellman error is weighted by
//!
//! `w = clip(β / Var[Q_target], low, high)`, `Var = (1/T)·Σ_t (q_t − μ)²`
//!
//! (the population variance of the `T` passes), with `[low, high] = [0, 1.5]` by default:
//! a transition whose target the dropout ensemble disagrees on counts less, one it agrees on
//! counts at most 1.5 times. A zero variance gives `high`, and so does a terminal
//! transition, whose target is its reward alone (no uncertainty to weigh).

/// The mean and the population variance over passes of each row's value at `actions`:
/// `passes[t]` is pass `t`'s row-major `batch × num_actions` values.
pub fn pass_moments(
    passes: &[Vec<f32>],
    actions: &[u32],
    num_actions: usize,
) -> (Vec<f32>, Vec<f64>) {
    let t = passes.len() as f64;
    let mut means = Vec::with_capacity(actions.len());
    let mut vars = Vec::with_capacity(actions.len());
    for (i, &a) in actions.iter().enumerate() {
        let at = |p: &Vec<f32>| f64::from(p[i * num_actions + a as usize]);
        let mean = passes.iter().map(at).sum::<f64>() / t;
        let var = passes.iter().map(|p| (at(p) - mean).powi(2)).sum::<f64>() / t;
        means.push(mean as f32);
        vars.push(var);
    }
    (means, vars)
}

/// The weights `clip(β / var, low, high)` (`high` where the variance is 0 or the row is
/// terminal).
pub fn weights(vars: &[f64], terminated: &[bool], beta: f64, [low, high]: [f64; 2]) -> Vec<f32> {
    vars.iter()
        .zip(terminated)
        .map(|(&v, &done)| {
            if done || v <= 0.0 {
                high as f32
            } else {
                (beta / v).clamp(low, high) as f32
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Known answer: three passes over two rows of two actions; row 0 at action 1 sees
    /// (1, 2, 3): mean 2, variance 2/3; row 1 at action 0 sees (4, 4, 4): variance 0.
    #[test]
    fn moments_known_answer() {
        let passes = vec![
            vec![9.0, 1.0, 4.0, 0.0],
            vec![9.0, 2.0, 4.0, 5.0],
            vec![9.0, 3.0, 4.0, 7.0],
        ];
        let (means, vars) = pass_moments(&passes, &[1, 0], 2);
        assert_eq!(means, [2.0, 4.0]);
        assert!((vars[0] - 2.0 / 3.0).abs() < 1e-12);
        assert_eq!(vars[1], 0.0);
    }

    /// Known answer for the weight and its clipping: β = 0.1 over variances 0.2, 0.05, 1e-9,
    /// 0 and 100 with clip [0.01, 1.5]: 0.5, 1.5 (2 clipped), 1.5 (clipped), 1.5 (zero
    /// variance), 0.01 (0.001 clipped); a terminal row gets the upper bound.
    #[test]
    fn weights_known_answer_and_clipping() {
        let w = weights(
            &[0.2, 0.05, 1e-9, 0.0, 100.0, 0.2],
            &[false, false, false, false, false, true],
            0.1,
            [0.01, 1.5],
        );
        assert_eq!(w, [0.5, 1.5, 1.5, 1.5, 0.01, 1.5]);
    }
}
