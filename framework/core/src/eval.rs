//! Policy evaluation: the return of each episode started from a fixed list of seeds, acting
//! greedily (method §6, the default) or by sampling from the policy's action probabilities.

use crate::env::Env;
use crate::policy::Policy;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// How a trained policy picks its actions during evaluation (`[evaluation] policy`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EvalPolicy {
    /// `argmax_a π(a|s)`, as method §6 prescribes.
    #[default]
    Greedy,
    /// `a ~ π(·|s)`, one generator per episode derived from the episode's seed (for studying
    /// how evaluation choices change a comparison; not the paper's protocol).
    Sample,
}

/// [`evaluate`] with actions chosen as `how` says; sampling needs a policy that has action
/// probabilities ([`Policy::action_probs`]), and its draws come from `sample_seed` and each
/// episode's seed.
pub fn evaluate_with(
    env: &mut dyn Env,
    policy: &mut dyn Policy,
    seeds: &[u64],
    how: EvalPolicy,
    sample_seed: u64,
) -> anyhow::Result<Vec<f64>> {
    match how {
        EvalPolicy::Greedy => evaluate(env, policy, seeds),
        EvalPolicy::Sample => {
            anyhow::ensure!(
                policy
                    .action_probs(&vec![0.0; env.observation_dim()])
                    .is_some(),
                "`[evaluation] policy = \"sample\"` needs action probabilities, and this \
                 learner's policy has none"
            );
            seeds
                .iter()
                .map(|&seed| {
                    let mut rng = crate::rng::derived_rng(
                        sample_seed,
                        &["eval", "sample", &seed.to_string()],
                    );
                    let mut sampler = Sampling {
                        policy: &mut *policy,
                        rng: &mut rng,
                    };
                    episode_return(env, &mut sampler, seed)
                })
                .collect()
        }
    }
}

/// A policy that samples from another's action probabilities.
struct Sampling<'a> {
    policy: &'a mut dyn Policy,
    rng: &'a mut crate::rng::Rng,
}

impl Policy for Sampling<'_> {
    fn act(&mut self, observation: &[f32]) -> u32 {
        let p = self
            .policy
            .action_probs(observation)
            .expect("checked before the first episode");
        let u: f32 = self.rng.gen();
        let mut acc = 0.0;
        for (a, &pa) in p.iter().enumerate() {
            acc += pa;
            if u < acc {
                return a as u32;
            }
        }
        // Rounding left u ≥ Σ p: the last action with probability > 0.
        p.iter().rposition(|&pa| pa > 0.0).unwrap_or(0) as u32
    }
}

/// Run one episode per seed with `policy` and return each episode's total reward.
pub fn evaluate(
    env: &mut dyn Env,
    policy: &mut dyn Policy,
    seeds: &[u64],
) -> anyhow::Result<Vec<f64>> {
    seeds
        .iter()
        .map(|&seed| episode_return(env, policy, seed))
        .collect()
}

/// The total reward of one episode from `seed`.
pub fn episode_return(
    env: &mut dyn Env,
    policy: &mut dyn Policy,
    seed: u64,
) -> anyhow::Result<f64> {
    env.reset(seed)?;
    let mut total = 0.0;
    loop {
        let action = policy.act(env.observation());
        let outcome = env.step(action)?;
        total += outcome.reward;
        if outcome.done() {
            return Ok(total);
        }
    }
}

/// Mean and sample standard deviation (n − 1 in the denominator; 0 for fewer than 2 values).
pub fn mean_std(values: &[f64]) -> (f64, f64) {
    let n = values.len();
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    if n < 2 {
        return (mean, 0.0);
    }
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    let std = var.sqrt();
    // The plain two-pass sums overflow for |values| near 1e155 and underflow near 1e-162;
    // only then (so ordinary results keep their exact bits) the same sums are formed on the
    // values scaled by a power of two, which is exact.
    let all_equal = values.iter().all(|&v| v == values[0]);
    if mean.is_finite() && std.is_finite() && (std > 0.0 || all_equal) {
        return (mean, std);
    }
    let largest = values.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if !largest.is_finite() || largest == 0.0 {
        return (mean, std);
    }
    let scale = 2f64.powi(-largest.log2().ceil() as i32);
    let scaled: Vec<f64> = values.iter().map(|v| v * scale).collect();
    let m = scaled.iter().sum::<f64>() / n as f64;
    let v = scaled.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1) as f64;
    (m / scale, v.sqrt() / scale)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Issue 10: the mean ± std of values near 1e200 overflowed (inf) and near 1e-170
    /// underflowed to 0; scaled sums keep both, and ordinary values keep their exact bits.
    #[test]
    fn mean_std_survives_extreme_magnitudes() {
        let base = [1.0, 2.0, 4.0];
        let (m, s) = mean_std(&base);
        for scale in [1e200, 1e-170, -1e300] {
            let v: Vec<f64> = base.iter().map(|x| x * scale).collect();
            let (ms, ss) = mean_std(&v);
            assert!((ms / (m * scale) - 1.0).abs() < 1e-12, "{scale}: mean {ms}");
            assert!(
                (ss / (s * scale.abs()) - 1.0).abs() < 1e-12,
                "{scale}: std {ss}"
            );
        }
        assert_eq!(mean_std(&[3.0, 3.0]), (3.0, 0.0));
        let plain = [0.1, 0.7, 0.2];
        let mean = plain.iter().sum::<f64>() / 3.0;
        let var = plain.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / 2.0;
        assert_eq!(mean_std(&plain), (mean, var.sqrt()));
    }

    #[test]
    fn mean_std_known_answer() {
        let (m, s) = mean_std(&[2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]);
        assert_eq!(m, 5.0);
        assert!((s - (32.0f64 / 7.0).sqrt()).abs() < 1e-12);
        assert_eq!(mean_std(&[3.0]), (3.0, 0.0));
    }

    /// A two-action policy with `P(a = 1) = 0.25` on a one-step environment whose reward is
    /// the action: sampled evaluation averages ≈ 0.25 (within 4σ), greedy gives 0, and a
    /// policy without probabilities is refused.
    #[test]
    fn sampled_evaluation_follows_the_probabilities() {
        struct Quarter;
        impl Policy for Quarter {
            fn act(&mut self, _: &[f32]) -> u32 {
                0
            }
            fn action_probs(&mut self, _: &[f32]) -> Option<Vec<f32>> {
                Some(vec![0.75, 0.25])
            }
        }
        struct OneStep;
        impl Env for OneStep {
            fn id(&self) -> &str {
                "one-step"
            }
            fn observation_dim(&self) -> usize {
                1
            }
            fn num_actions(&self) -> usize {
                2
            }
            fn reset(&mut self, _: u64) -> anyhow::Result<()> {
                Ok(())
            }
            fn step(&mut self, action: u32) -> anyhow::Result<crate::env::StepOutcome> {
                Ok(crate::env::StepOutcome {
                    reward: f64::from(action),
                    terminated: true,
                    truncated: false,
                })
            }
            fn observation(&self) -> &[f32] {
                &[0.0]
            }
        }
        let seeds: Vec<u64> = (0..4000).collect();
        let sampled =
            evaluate_with(&mut OneStep, &mut Quarter, &seeds, EvalPolicy::Sample, 1).unwrap();
        let mean = sampled.iter().sum::<f64>() / 4000.0;
        let sigma = (0.25f64 * 0.75 / 4000.0).sqrt();
        assert!((mean - 0.25).abs() < 4.0 * sigma, "mean {mean}");
        let again =
            evaluate_with(&mut OneStep, &mut Quarter, &seeds, EvalPolicy::Sample, 1).unwrap();
        assert_eq!(sampled, again, "deterministic from the seeds");
        let greedy =
            evaluate_with(&mut OneStep, &mut Quarter, &seeds, EvalPolicy::Greedy, 1).unwrap();
        assert!(greedy.iter().all(|&r| r == 0.0));
        struct Deterministic;
        impl Policy for Deterministic {
            fn act(&mut self, _: &[f32]) -> u32 {
                1
            }
        }
        let err = evaluate_with(
            &mut OneStep,
            &mut Deterministic,
            &[0],
            EvalPolicy::Sample,
            1,
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("needs action probabilities"), "{err}");
    }
}
