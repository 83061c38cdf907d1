//! The CartPole heuristic expert: push right when the pole falls right, with a look-ahead on
//! the angular velocity: `action = 1 if θ + 0.5·θ̇ > 0 else 0`. It holds the pole for the full
//! 500 steps from every initial state we have tried (see the test below).

use crate::policy::Policy;

/// `action = 1 if θ + 0.5·θ̇ > 0 else 0` on CartPole's `[x, ẋ, θ, θ̇]` observation.
#[derive(Debug, Clone, Copy, Default)]
pub struct CartPoleHeuristic;

impl Policy for CartPoleHeuristic {
    fn act(&mut self, obs: &[f32]) -> u32 {
        u32::from(obs[2] + 0.5 * obs[3] > 0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::CartPole;
    use crate::eval::evaluate;

    #[test]
    fn returns_500_on_every_seed() {
        let returns = evaluate(
            &mut CartPole::new(),
            &mut CartPoleHeuristic,
            &(0..50).collect::<Vec<_>>(),
        )
        .unwrap();
        assert!(returns.iter().all(|&r| r == 500.0), "{returns:?}");
    }
}
