//! State-dependent noise (method §2; Algorithm 2 of the paper, after Xia et al. 2020).
//!
//! Per noise instance, in this order: per-sample flip rates `q_i ~ N(ε, 0.1²)` truncated to
//! `[0, 1]`; then one weight matrix per true class `W_c ∈ R^{|S|×|A|}` with `N(0, 1)` entries
//! (or a single shared `W`, the paper's Algorithm 2 box, with `shared_weights = true`). For
//! sample `i` with action `a_i`: `p = s_i · W_{a_i}`, `p[a_i] = −∞`, `p = q_i · softmax(p)`,
//! `p[a_i] = 1 − q_i`, `ã_i ~ Categorical(p)`. States are used as recorded.
//!
//! Note: by construction `P(ã_i ≠ a_i) = q_i`, whatever the state; the state decides *which*
//! wrong action a flipped label lands on (with |A| = 2 there is only one, so on CartPole this
//! model is symmetric noise with a random per-sample rate).

use super::truncated_normal::TruncatedNormal;
use super::{NoiseInput, NoiseModel};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

/// State-dependent label noise.
#[derive(Debug, Clone, Copy, Default, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StateDependent {
    /// Use one `W` for every class (the paper's Algorithm 2 box) instead of one per class.
    #[serde(default)]
    pub shared_weights: bool,
}

/// Standard deviation of the per-sample flip rates (method §2).
pub const FLIP_RATE_STD: f64 = 0.1;

/// One noise instance's draws: the per-sample rates, the weight matrices, and the generator
/// the per-sample categorical draws continue from.
struct Instance {
    q: Vec<f64>,
    /// `w[c][j * k + m]`: row `j`, column `m` of `W_c`.
    w: Vec<Vec<f64>>,
    rng: crate::rng::Rng,
}

impl StateDependent {
    /// The instance of `input`'s seed: rates first, then the matrices (method §2's order).
    fn instance(&self, input: &NoiseInput<'_>) -> anyhow::Result<Instance> {
        let (n, d, k) = (
            input.samples.len(),
            input.samples.state_dim(),
            input.samples.num_classes,
        );
        let mut rng = crate::rng::derived_rng(input.seed, &["noise", "state-dependent"]);
        let rates = TruncatedNormal::new(input.epsilon, FLIP_RATE_STD, 0.0, 1.0)?;
        let q: Vec<f64> = (0..n).map(|_| rates.sample(&mut rng)).collect();
        let matrices = if self.shared_weights { 1 } else { k };
        let w: Vec<Vec<f64>> = (0..matrices)
            .map(|_| {
                (0..d * k)
                    .map(|_| StandardNormal.sample(&mut rng))
                    .collect()
            })
            .collect();
        Ok(Instance { q, w, rng })
    }

    /// `P(ã | s_i, a_i)` of sample `i` into `p` (`s` is scratch of the state's length).
    fn distribution(
        &self,
        inst: &Instance,
        input: &NoiseInput<'_>,
        i: usize,
        s: &mut [f32],
        p: &mut [f64],
    ) {
        let k = p.len();
        let a = input.samples.labels[i] as usize;
        let qi = inst.q[i];
        let wc = &inst.w[if self.shared_weights { 0 } else { a }];
        input.samples.states.row_into(i, s);
        for (m, pm) in p.iter_mut().enumerate() {
            *pm = s
                .iter()
                .enumerate()
                .map(|(j, &sj)| f64::from(sj) * wc[j * k + m])
                .sum();
        }
        let max = p
            .iter()
            .enumerate()
            .filter(|&(m, _)| m != a)
            .map(|(_, &v)| v)
            .fold(f64::NEG_INFINITY, f64::max);
        let mut z = 0.0;
        for (m, pm) in p.iter_mut().enumerate() {
            *pm = if m == a { 0.0 } else { (*pm - max).exp() };
            z += *pm;
        }
        for (m, pm) in p.iter_mut().enumerate() {
            *pm = if m == a { 1.0 - qi } else { qi * *pm / z };
        }
    }

    /// Test support: per sample, whether the empirical mode of `draws` categorical draws from
    /// its distribution (with a generator of their own) is a wrong action, and the exact
    /// margin `max_{j ≠ a} p_j − p_a` (how decidable that is).
    #[cfg(test)]
    pub(crate) fn brute_force_modes(
        &self,
        input: &NoiseInput<'_>,
        draws: usize,
    ) -> Vec<(bool, f64)> {
        let inst = self.instance(input).unwrap();
        let k = input.samples.num_classes;
        let (mut p, mut s) = (vec![0.0; k], vec![0.0f32; input.samples.state_dim()]);
        let mut rng = crate::rng::rng_from(77);
        (0..input.samples.len())
            .map(|i| {
                self.distribution(&inst, input, i, &mut s, &mut p);
                let mut counts = vec![0usize; k];
                for _ in 0..draws {
                    counts[categorical(&p, rng.gen::<f64>())] += 1;
                }
                let a = input.samples.labels[i] as usize;
                let wrong = (0..k).filter(|&q| q != a);
                let margin = wrong
                    .clone()
                    .map(|q| p[q])
                    .fold(f64::NEG_INFINITY, f64::max)
                    - p[a];
                (wrong.into_iter().any(|q| counts[q] > counts[a]), margin)
            })
            .collect()
    }
}

impl NoiseModel for StateDependent {
    fn name(&self) -> &str {
        "state-dependent"
    }

    fn corrupt(&self, input: &NoiseInput<'_>) -> anyhow::Result<Vec<u32>> {
        let mut inst = self.instance(input)?;
        let k = input.samples.num_classes;
        let (mut p, mut s) = (vec![0.0f64; k], vec![0.0f32; input.samples.state_dim()]);
        let mut noisy = Vec::with_capacity(input.samples.len());
        for i in 0..input.samples.len() {
            self.distribution(&inst, input, i, &mut s, &mut p);
            noisy.push(categorical(&p, inst.rng.gen::<f64>()) as u32);
        }
        Ok(noisy)
    }

    /// Exact: the mode of sample `i`'s distribution is wrong when its largest wrong share
    /// `q_i · softmax_j` exceeds `1 − q_i` (with |A| = 2, when `q_i > 1/2`).
    fn mode_is_wrong(&self, input: &NoiseInput<'_>) -> Option<Vec<bool>> {
        let inst = self.instance(input).ok()?;
        let k = input.samples.num_classes;
        let (mut p, mut s) = (vec![0.0f64; k], vec![0.0f32; input.samples.state_dim()]);
        Some(
            (0..input.samples.len())
                .map(|i| {
                    self.distribution(&inst, input, i, &mut s, &mut p);
                    let a = input.samples.labels[i] as usize;
                    p.iter().enumerate().any(|(q, &v)| q != a && v > p[a])
                })
                .collect(),
        )
    }
}

/// Index drawn from the probabilities `p` (summing to 1) with the uniform `u ∈ [0, 1)`.
fn categorical(p: &[f64], u: f64) -> usize {
    let mut acc = 0.0;
    for (i, &pi) in p.iter().enumerate() {
        acc += pi;
        if u < acc {
            return i;
        }
    }
    // Rounding left `acc` a hair below 1: the last class with mass.
    p.iter().rposition(|&pi| pi > 0.0).unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::super::test_support::*;
    use super::super::{corrupt, NoiseInput, NoiseReport};
    use super::*;
    use crate::batch::Labelled;
    use crate::obs::ObsSlice;

    #[test]
    fn flip_rate_is_the_truncated_normal_mean() {
        let n = 40_000;
        for &(num_actions, epsilon) in &[(4, 0.3), (3, 0.4), (2, 0.5)] {
            let (states, actions) = synthetic(n, 5, num_actions, 4);
            let input = NoiseInput {
                samples: Labelled {
                    states: ObsSlice::f32(&states, 5),
                    labels: &actions,
                    num_classes: num_actions,
                },
                epsilon,
                seed: 8,
            };
            let (_, report) = corrupt(&StateDependent::default(), &input).unwrap();
            // For ε ≥ 0.3 the truncation moves the mean by < 5e-4, far inside 3σ.
            assert_flip_rate(&report, n, epsilon);
        }
        // ε = 0.1: a true truncated normal has mean 0.12876 (a clamp would give 0.1083).
        let (states, actions) = synthetic(n, 5, 4, 4);
        let input = NoiseInput {
            samples: Labelled {
                states: ObsSlice::f32(&states, 5),
                labels: &actions,
                num_classes: 4,
            },
            epsilon: 0.1,
            seed: 8,
        };
        let (_, report) = corrupt(&StateDependent::default(), &input).unwrap();
        assert_flip_rate(&report, n, 0.128_759_997_093_917_83);
    }

    /// Two state clusters get measurably different flip rates towards each wrong action.
    #[test]
    fn where_a_label_flips_to_depends_on_the_state() {
        let (n, d, k) = (20_000, 4, 4);
        let centre = [2.0f32, -1.0, 0.5, 1.5];
        let mut states = Vec::with_capacity(2 * n * d);
        let mut rng = crate::rng::rng_from(3);
        for cluster in [1.0f32, -1.0] {
            for _ in 0..n {
                states.extend(
                    centre
                        .iter()
                        .map(|c| cluster * c + rng.gen_range(-0.1..0.1)),
                );
            }
        }
        let actions = vec![0u32; 2 * n];
        let input = NoiseInput {
            samples: Labelled {
                states: ObsSlice::f32(&states, d),
                labels: &actions,
                num_classes: k,
            },
            epsilon: 0.4,
            seed: 2,
        };
        let noisy = StateDependent::default().corrupt(&input).unwrap();
        let a = NoiseReport::from_labels(&actions[..n], &noisy[..n], k);
        let b = NoiseReport::from_labels(&actions[n..], &noisy[n..], k);
        // Per-destination flip rates: with 20K samples a rate's σ is < 0.0035; demand > 10σ.
        let gap = (1..k)
            .map(|q| (a.transition[0][q] - b.transition[0][q]).abs())
            .fold(0.0, f64::max);
        assert!(
            gap > 0.035,
            "clusters flip alike: {:?} vs {:?}",
            a.transition[0],
            b.transition[0]
        );
        // ...while the overall rate is q_i's mean in both (method §2: P(ã ≠ a) = q_i).
        assert_flip_rate(&a, n, 0.4);
        assert_flip_rate(&b, n, 0.4);
    }

    #[test]
    fn seeded_and_shared_option_differs() {
        assert_seeded(&StateDependent::default(), 4);
        let (states, actions) = synthetic(2_000, 4, 4, 1);
        let input = NoiseInput {
            samples: Labelled {
                states: ObsSlice::f32(&states, 4),
                labels: &actions,
                num_classes: 4,
            },
            epsilon: 0.3,
            seed: 1,
        };
        let per_class = StateDependent::default().corrupt(&input).unwrap();
        let shared = StateDependent {
            shared_weights: true,
        }
        .corrupt(&input)
        .unwrap();
        assert_ne!(per_class, shared);
    }

    #[test]
    fn categorical_known_answers() {
        let p = [0.2, 0.0, 0.5, 0.3];
        assert_eq!(categorical(&p, 0.0), 0);
        assert_eq!(categorical(&p, 0.19), 0);
        assert_eq!(categorical(&p, 0.2), 2);
        assert_eq!(categorical(&p, 0.69), 2);
        assert_eq!(categorical(&p, 0.71), 3);
        assert_eq!(categorical(&p, 1.0), 3);
    }
}
