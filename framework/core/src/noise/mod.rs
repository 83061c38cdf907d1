//! Noise models: corrupt the action labels of a demonstration set, never its states (method §2).
//!
//! A [`NoiseModel`] maps (states, expert actions, |A|, |S|, ε, seed) to one noisy action per
//! sample, deterministically given its seed. [`corrupt`] runs one, checks every returned
//! action is in range and reports the realised flip rate and the empirical transition matrix.
//! A model that also reads the transitions (next states and the states' shape: CIL's
//! inverse-dynamics commands, method §6) says so ([`NoiseModel::needs_transitions`]) and is run
//! by [`corrupt_with`].

pub mod diagnostics;
pub mod inverse_dynamics;
pub mod pair_flip;
pub mod state_dependent;
pub mod symmetric;
pub mod truncated_normal;

pub use inverse_dynamics::InverseDynamics;
pub use pair_flip::PairFlip;
pub use state_dependent::StateDependent;
pub use symmetric::Symmetric;

use crate::batch::Labelled;
use crate::obs::NextSlice;
use anyhow::{bail, ensure};

/// What a noise model is given: the samples with their clean labels, and the noise instance's
/// settings.
#[derive(Debug, Clone, Copy)]
pub struct NoiseInput<'a> {
    /// The states and the expert's (clean) labels, one per sample; `num_classes` is |A|.
    pub samples: Labelled<'a>,
    /// The noise rate ε ∈ [0, 1).
    pub epsilon: f64,
    /// Seed of this noise instance.
    pub seed: u64,
}

/// The transitions of the samples of a [`NoiseInput`], for the models that read them.
#[derive(Debug, Clone, Copy)]
pub struct Transitions<'a> {
    /// Next states, one per sample (read them with [`NextSlice::extend_row`] or
    /// [`NextSlice::row_into`]).
    pub next_states: NextSlice<'a>,
    /// The state's shape (`[state_dim]`, or `[c, h, w]` for images).
    pub state_shape: &'a [usize],
}

/// A model of how annotators corrupt action labels.
pub trait NoiseModel: Send + Sync {
    /// The noise model's name (as in recipes).
    fn name(&self) -> &str;
    /// One noisy action per sample; deterministic given `input.seed`.
    fn corrupt(&self, input: &NoiseInput<'_>) -> anyhow::Result<Vec<u32>>;
    /// Whether the model reads the transitions ([`NoiseModel::corrupt_transitions`]); default
    /// `false`.
    fn needs_transitions(&self) -> bool {
        false
    }
    /// One noisy action per sample from the samples and their transitions; deterministic
    /// given `input.seed`. The default ignores the transitions ([`NoiseModel::corrupt`]).
    fn corrupt_transitions(
        &self,
        input: &NoiseInput<'_>,
        _transitions: &Transitions<'_>,
    ) -> anyhow::Result<Vec<u32>> {
        self.corrupt(input)
    }
    /// What identifies this model's behaviour beyond its name and parameters (e.g. a plugin
    /// file's hash); part of every trial key, so changing it re-runs the trials. Empty for
    /// built-in models.
    fn fingerprint(&self) -> String {
        String::new()
    }
    /// The transition matrix `M[p][q] = P(ã = q | a = p)` the model promises, where it is
    /// state-independent; `None` otherwise.
    fn expected_transition(&self, _num_actions: usize, _epsilon: f64) -> Option<Vec<Vec<f64>>> {
        None
    }
    /// Per sample, whether its noisy-label distribution `P(ã | s, a)` puts strictly more mass
    /// on some wrong action than on `a` (method §9, [`diagnostics`]), when the model knows it.
    /// The default reads [`NoiseModel::expected_transition`] (a state-independent model);
    /// `None` otherwise, and the host estimates it from draws.
    fn mode_is_wrong(&self, input: &NoiseInput<'_>) -> Option<Vec<bool>> {
        let m = self.expected_transition(input.samples.num_classes, input.epsilon)?;
        let by_class = diagnostics::mode_is_wrong_by_class(&m);
        Some(
            input
                .samples
                .labels
                .iter()
                .map(|&a| by_class[a as usize])
                .collect(),
        )
    }
}

/// What a noise model did to a label set.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NoiseReport {
    /// Fraction of samples with `ã != a`.
    pub flip_rate: f64,
    /// `counts[p][q]`: samples with clean action `p` and noisy action `q`.
    pub counts: Vec<Vec<u64>>,
    /// Row-normalised `counts` (a row with no samples is all zeros).
    pub transition: Vec<Vec<f64>>,
}

impl NoiseReport {
    /// The report of a (clean, noisy) label pair.
    pub fn from_labels(clean: &[u32], noisy: &[u32], num_actions: usize) -> Self {
        let mut counts = vec![vec![0u64; num_actions]; num_actions];
        let mut flips = 0usize;
        for (&a, &b) in clean.iter().zip(noisy) {
            counts[a as usize][b as usize] += 1;
            flips += usize::from(a != b);
        }
        let transition = counts
            .iter()
            .map(|row| {
                let total: u64 = row.iter().sum();
                row.iter()
                    .map(|&c| {
                        if total == 0 {
                            0.0
                        } else {
                            c as f64 / total as f64
                        }
                    })
                    .collect()
            })
            .collect();
        Self {
            flip_rate: if clean.is_empty() {
                0.0
            } else {
                flips as f64 / clean.len() as f64
            },
            counts,
            transition,
        }
    }
}

/// Run `model` on `input`, check its output, and report what it did.
pub fn corrupt(
    model: &dyn NoiseModel,
    input: &NoiseInput<'_>,
) -> anyhow::Result<(Vec<u32>, NoiseReport)> {
    corrupt_with(model, input, None)
}

/// [`corrupt`] with the samples' transitions, when there are any: a model that
/// [needs them](NoiseModel::needs_transitions) is refused without.
pub fn corrupt_with(
    model: &dyn NoiseModel,
    input: &NoiseInput<'_>,
    transitions: Option<&Transitions<'_>>,
) -> anyhow::Result<(Vec<u32>, NoiseReport)> {
    if let Some(t) = transitions {
        ensure!(
            t.next_states.num_values() == input.samples.states.num_values()
                && t.state_shape.iter().product::<usize>() == input.samples.state_dim(),
            "noise input: {} next-state values and the shape {:?} for {} states of dimension {}",
            t.next_states.num_values(),
            t.state_shape,
            input.samples.len(),
            input.samples.state_dim()
        );
    }
    ensure!(
        input.samples.states.num_values() == input.samples.len() * input.samples.state_dim(),
        "noise input: {} state values for {} samples of dimension {}",
        input.samples.states.num_values(),
        input.samples.len(),
        input.samples.state_dim()
    );
    ensure!(
        input.samples.num_classes >= 2,
        "noise needs at least 2 actions, got {}",
        input.samples.num_classes
    );
    if let Some(bad) = input
        .samples
        .labels
        .iter()
        .find(|&&a| a as usize >= input.samples.num_classes)
    {
        bail!(
            "expert action {bad} is out of range 0..{}",
            input.samples.num_classes
        );
    }
    let noisy = match transitions {
        Some(t) => model.corrupt_transitions(input, t)?,
        None if model.needs_transitions() => bail!(
            "noise model `{}` reads transitions (next states), which these demonstrations do \
             not have",
            model.name()
        ),
        None => model.corrupt(input)?,
    };
    ensure!(
        noisy.len() == input.samples.len(),
        "noise model `{}` returned {} actions for {} samples",
        model.name(),
        noisy.len(),
        input.samples.len()
    );
    if let Some((i, bad)) = noisy
        .iter()
        .enumerate()
        .find(|(_, &a)| a as usize >= input.samples.num_classes)
    {
        bail!(
            "noise model `{}` returned action {bad} for sample {i}, outside 0..{}",
            model.name(),
            input.samples.num_classes
        );
    }
    let report = NoiseReport::from_labels(input.samples.labels, &noisy, input.samples.num_classes);
    Ok((noisy, report))
}

#[cfg(test)]
pub(crate) mod test_support {
    //! Shared fixtures for the noise models' statistical tests.
    use super::*;
    use rand::Rng;

    /// `n` samples with uniform actions in `0..num_actions` and random states.
    pub fn synthetic(
        n: usize,
        state_dim: usize,
        num_actions: usize,
        seed: u64,
    ) -> (Vec<f32>, Vec<u32>) {
        let mut rng = crate::rng::rng_from(seed);
        let states = (0..n * state_dim)
            .map(|_| rng.gen_range(-1.0..1.0))
            .collect();
        let actions = (0..n)
            .map(|_| rng.gen_range(0..num_actions as u32))
            .collect();
        (states, actions)
    }

    /// Assert the realised flip rate is within 3σ of ε (binomial σ).
    pub fn assert_flip_rate(report: &NoiseReport, n: usize, epsilon: f64) {
        let sigma = (epsilon * (1.0 - epsilon) / n as f64).sqrt();
        assert!(
            (report.flip_rate - epsilon).abs() <= 3.0 * sigma,
            "flip rate {} vs ε = {epsilon} (3σ = {})",
            report.flip_rate,
            3.0 * sigma
        );
    }

    /// Assert every entry of the empirical transition matrix is within 4σ of `expected`.
    pub fn assert_transition(report: &NoiseReport, expected: &[Vec<f64>]) {
        for (p, row) in expected.iter().enumerate() {
            let n: u64 = report.counts[p].iter().sum();
            for (q, &m) in row.iter().enumerate() {
                let got = report.transition[p][q];
                let sigma = (m * (1.0 - m) / n as f64).sqrt().max(1e-12);
                assert!(
                    (got - m).abs() <= 4.0 * sigma,
                    "M[{p}][{q}] = {got}, expected {m} (n = {n})"
                );
            }
        }
    }

    /// Same seed ⇒ same output; different seed ⇒ different output.
    pub fn assert_seeded(model: &dyn NoiseModel, num_actions: usize) {
        let (states, actions) = synthetic(2_000, 4, num_actions, 9);
        let input = |seed| NoiseInput {
            samples: Labelled {
                states: crate::obs::ObsSlice::f32(&states, 4),
                labels: &actions,
                num_classes: num_actions,
            },
            epsilon: 0.3,
            seed,
        };
        let a = model.corrupt(&input(1)).unwrap();
        assert_eq!(a, model.corrupt(&input(1)).unwrap());
        assert_ne!(a, model.corrupt(&input(2)).unwrap());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct OutOfRange;
    impl NoiseModel for OutOfRange {
        fn name(&self) -> &str {
            "out-of-range"
        }
        fn corrupt(&self, input: &NoiseInput<'_>) -> anyhow::Result<Vec<u32>> {
            Ok(vec![input.samples.num_classes as u32; input.samples.len()])
        }
    }

    #[test]
    fn report_counts_flips_and_normalises_rows() {
        let r = NoiseReport::from_labels(&[0, 0, 0, 1, 1, 2], &[0, 1, 1, 1, 0, 2], 3);
        assert!((r.flip_rate - 3.0 / 6.0).abs() < 1e-12);
        assert_eq!(r.counts, vec![vec![1, 2, 0], vec![1, 1, 0], vec![0, 0, 1]]);
        assert!((r.transition[0][1] - 2.0 / 3.0).abs() < 1e-12);
    }

    #[test]
    fn out_of_range_actions_from_a_model_are_rejected() {
        let input = NoiseInput {
            samples: Labelled {
                states: crate::obs::ObsSlice::f32(&[0.0; 2], 1),
                labels: &[0, 1],
                num_classes: 2,
            },
            epsilon: 0.1,
            seed: 0,
        };
        let err = corrupt(&OutOfRange, &input).unwrap_err().to_string();
        assert!(err.contains("returned action 2 for sample 0"), "{err}");
    }
}
