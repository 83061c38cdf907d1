//! Policy evaluation: the return of each episode started from a fixed list of seeds.

use crate::env::Env;
use crate::expert::Policy;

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
    (mean, var.sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_std_known_answer() {
        let (m, s) = mean_std(&[2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]);
        assert_eq!(m, 5.0);
        assert!((s - (32.0f64 / 7.0).sqrt()).abs() < 1e-12);
        assert_eq!(mean_std(&[3.0]), (3.0, 0.0));
    }
}
