//! Symmetric noise (method §2): keep `a` with probability `1 − ε`, otherwise draw uniformly
//! among the other `|A| − 1` actions. `M[p][p] = 1 − ε`, `M[p][q] = ε / (|A| − 1)`.

use super::{NoiseInput, NoiseModel};
use crate::rng::uniform_other;
use rand::Rng;

/// Symmetric (state-independent) label noise.
#[derive(Debug, Clone, Copy, Default)]
pub struct Symmetric;

impl NoiseModel for Symmetric {
    fn name(&self) -> &str {
        "symmetric"
    }

    fn corrupt(&self, input: &NoiseInput<'_>) -> anyhow::Result<Vec<u32>> {
        let mut rng = crate::rng::derived_rng(input.seed, &["noise", "symmetric"]);
        Ok(input
            .samples
            .labels
            .iter()
            .map(|&a| {
                if rng.gen_bool(input.epsilon) {
                    uniform_other(&mut rng, a, input.samples.num_classes)
                } else {
                    a
                }
            })
            .collect())
    }

    fn expected_transition(&self, num_actions: usize, epsilon: f64) -> Option<Vec<Vec<f64>>> {
        let off = epsilon / (num_actions - 1) as f64;
        Some(
            (0..num_actions)
                .map(|p| {
                    (0..num_actions)
                        .map(|q| if p == q { 1.0 - epsilon } else { off })
                        .collect()
                })
                .collect(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_support::*;
    use super::super::{corrupt, NoiseInput, NoiseModel};
    use super::*;
    use crate::batch::Labelled;
    use crate::obs::ObsSlice;

    #[test]
    fn flip_rate_and_transition_match_spec() {
        for &(num_actions, epsilon) in &[(2, 0.2), (4, 0.3), (4, 0.45), (6, 0.1)] {
            let n = 40_000;
            let (states, actions) = synthetic(n, 3, num_actions, 1);
            let input = NoiseInput {
                samples: Labelled {
                    states: ObsSlice::f32(&states, 3),
                    labels: &actions,
                    num_classes: num_actions,
                },
                epsilon,
                seed: 5,
            };
            let (_, report) = corrupt(&Symmetric, &input).unwrap();
            assert_flip_rate(&report, n, epsilon);
            assert_transition(
                &report,
                &Symmetric.expected_transition(num_actions, epsilon).unwrap(),
            );
        }
    }

    #[test]
    fn seeded() {
        assert_seeded(&Symmetric, 4);
    }

    #[test]
    fn zero_rate_changes_nothing() {
        let (states, actions) = synthetic(1000, 2, 3, 2);
        let input = NoiseInput {
            samples: Labelled {
                states: ObsSlice::f32(&states, 2),
                labels: &actions,
                num_classes: 3,
            },
            epsilon: 0.0,
            seed: 1,
        };
        assert_eq!(Symmetric.corrupt(&input).unwrap(), actions);
    }
}
