//! Pair-flip noise (method §2): `M[p][p] = 1 − ε`, `M[p][(p + 1) mod |A|] = ε`, zero elsewhere.

use super::{NoiseInput, NoiseModel};
use rand::Rng;

/// Pair-flip (state-independent) label noise.
#[derive(Debug, Clone, Copy, Default)]
pub struct PairFlip;

impl NoiseModel for PairFlip {
    fn name(&self) -> &str {
        "pair-flip"
    }

    fn corrupt(&self, input: &NoiseInput<'_>) -> anyhow::Result<Vec<u32>> {
        let mut rng = crate::rng::derived_rng(input.seed, &["noise", "pair-flip"]);
        let n = input.samples.num_classes as u32;
        Ok(input
            .samples
            .labels
            .iter()
            .map(|&a| {
                if rng.gen_bool(input.epsilon) {
                    (a + 1) % n
                } else {
                    a
                }
            })
            .collect())
    }

    fn expected_transition(&self, num_actions: usize, epsilon: f64) -> Option<Vec<Vec<f64>>> {
        Some(
            (0..num_actions)
                .map(|p| {
                    let mut row = vec![0.0; num_actions];
                    row[p] = 1.0 - epsilon;
                    row[(p + 1) % num_actions] += epsilon;
                    row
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
        for &(num_actions, epsilon) in &[(2, 0.3), (4, 0.2), (5, 0.4)] {
            let n = 40_000;
            let (states, actions) = synthetic(n, 3, num_actions, 3);
            let input = NoiseInput {
                samples: Labelled {
                    states: ObsSlice::f32(&states, 3),
                    labels: &actions,
                    num_classes: num_actions,
                },
                epsilon,
                seed: 11,
            };
            let (_, report) = corrupt(&PairFlip, &input).unwrap();
            assert_flip_rate(&report, n, epsilon);
            let expected = PairFlip.expected_transition(num_actions, epsilon).unwrap();
            assert_transition(&report, &expected);
            // Nothing ever lands off the diagonal and the next class.
            for p in 0..num_actions {
                for q in 0..num_actions {
                    if q != p && q != (p + 1) % num_actions {
                        assert_eq!(report.counts[p][q], 0);
                    }
                }
            }
        }
    }

    #[test]
    fn seeded() {
        assert_seeded(&PairFlip, 4);
    }
}
