//! How much a noise instance can hurt (method §9): per sample, whether its noisy-label
//! distribution `P(ã | s, a)` puts its largest mass on a wrong action — the only corruption a
//! learner that converges to the most frequent label of each state cannot undo — and the share
//! of such samples, the *argmax-corrupted share*.
//!
//! Exact where the model knows its distribution ([`NoiseModel::mode_is_wrong`]: the
//! state-independent built-ins from their matrix, state-dependent noise from each sample's
//! drawn rate and scores); otherwise, for a model that needs no transitions (a WebAssembly
//! plugin), estimated from [`MONTE_CARLO_DRAWS`] seeded draws of the whole set, with the
//! binomial standard error over the samples. A wrong action *strictly* more likely than the
//! true one counts; a tie does not.

use super::{NoiseInput, NoiseModel};
use crate::rng::derive_seed;
use anyhow::ensure;

/// Draws of a model without a known distribution ([`argmax_corrupted`]).
pub const MONTE_CARLO_DRAWS: usize = 32;

/// The argmax-corrupted samples of a noise instance.
#[derive(Debug, Clone, PartialEq)]
pub struct ArgmaxCorrupted {
    /// Per sample: the mode of its noisy-label distribution is a wrong action.
    pub flags: Vec<bool>,
    /// The share of flagged samples.
    pub share: f64,
    /// Its binomial standard error `√(share·(1 − share)/n)` when estimated from draws;
    /// `None` when exact.
    pub standard_error: Option<f64>,
    /// The number of draws of an estimate; `None` when exact.
    pub draws: Option<usize>,
}

impl ArgmaxCorrupted {
    fn exact(flags: Vec<bool>) -> Self {
        let share = share(&flags);
        Self {
            flags,
            share,
            standard_error: None,
            draws: None,
        }
    }
}

fn share(flags: &[bool]) -> f64 {
    if flags.is_empty() {
        0.0
    } else {
        flags.iter().filter(|&&f| f).count() as f64 / flags.len() as f64
    }
}

/// Per class `p` of the matrix `m[p][q] = P(ã = q | a = p)`: some wrong action is strictly
/// more likely than `p`.
pub fn mode_is_wrong_by_class(m: &[Vec<f64>]) -> Vec<bool> {
    m.iter()
        .enumerate()
        .map(|(p, row)| row.iter().enumerate().any(|(q, &v)| q != p && v > row[p]))
        .collect()
}

/// The argmax-corrupted samples of `model` on `input`: exact when the model knows them, else
/// estimated from [`MONTE_CARLO_DRAWS`] draws with seeds derived from `input.seed` (for a
/// model that reads no transitions); `None` for a model that reads transitions (training an
/// inverse-dynamics model per draw is not worth a diagnostic).
pub fn argmax_corrupted(
    model: &dyn NoiseModel,
    input: &NoiseInput<'_>,
) -> anyhow::Result<Option<ArgmaxCorrupted>> {
    if let Some(flags) = model.mode_is_wrong(input) {
        ensure!(
            flags.len() == input.samples.len(),
            "noise model `{}` flagged {} samples of {}",
            model.name(),
            flags.len(),
            input.samples.len()
        );
        return Ok(Some(ArgmaxCorrupted::exact(flags)));
    }
    if model.needs_transitions() {
        return Ok(None);
    }
    estimate(model, input, MONTE_CARLO_DRAWS).map(Some)
}

/// The Monte-Carlo estimate of [`argmax_corrupted`] from `draws` draws.
pub fn estimate(
    model: &dyn NoiseModel,
    input: &NoiseInput<'_>,
    draws: usize,
) -> anyhow::Result<ArgmaxCorrupted> {
    let (n, k) = (input.samples.len(), input.samples.num_classes);
    // counts[i * k + q]: draws that gave sample i the label q.
    let mut counts = vec![0u16; n * k];
    for d in 0..draws {
        let seeded = NoiseInput {
            seed: derive_seed(input.seed, &["argmax-corrupted", &d.to_string()]),
            ..*input
        };
        let (noisy, _) = super::corrupt(model, &seeded)?;
        for (i, &q) in noisy.iter().enumerate() {
            counts[i * k + q as usize] += 1;
        }
    }
    let flags: Vec<bool> = (0..n)
        .map(|i| {
            let row = &counts[i * k..(i + 1) * k];
            let a = input.samples.labels[i] as usize;
            row.iter().enumerate().any(|(q, &c)| q != a && c > row[a])
        })
        .collect();
    let share = share(&flags);
    Ok(ArgmaxCorrupted {
        share,
        standard_error: Some(if n == 0 {
            0.0
        } else {
            (share * (1.0 - share) / n as f64).sqrt()
        }),
        draws: Some(draws),
        flags,
    })
}

#[cfg(test)]
mod tests {
    use super::super::test_support::synthetic;
    use super::super::{PairFlip, StateDependent, Symmetric};
    use super::*;
    use crate::batch::Labelled;
    use crate::obs::ObsSlice;

    fn input<'a>(states: &'a [f32], labels: &'a [u32], k: usize, epsilon: f64) -> NoiseInput<'a> {
        NoiseInput {
            samples: Labelled {
                states: ObsSlice::f32(states, 3),
                labels,
                num_classes: k,
            },
            epsilon,
            seed: 9,
        }
    }

    /// Symmetric noise corrupts the argmax only past `ε = (|A| − 1)/|A|`, pair-flip only past
    /// `ε = 1/2`; at the thresholds themselves the true action ties and is not corrupted.
    #[test]
    fn state_independent_thresholds() {
        let (states, labels) = synthetic(200, 3, 4, 1);
        let share = |model: &dyn NoiseModel, e: f64| {
            argmax_corrupted(model, &input(&states, &labels, 4, e))
                .unwrap()
                .unwrap()
        };
        for (e, want) in [
            (0.0, 0.0),
            (0.4, 0.0),
            (0.74, 0.0),
            (0.75, 0.0),
            (0.76, 1.0),
        ] {
            let s = share(&Symmetric, e);
            assert_eq!(
                (s.share, s.standard_error),
                (want, None),
                "symmetric ε = {e}"
            );
        }
        for (e, want) in [(0.45, 0.0), (0.5, 0.0), (0.51, 1.0)] {
            assert_eq!(share(&PairFlip, e).share, want, "pair-flip ε = {e}");
        }
    }

    /// State-dependent noise, exact, against a brute-force count: 4 000 categorical draws from
    /// each sample's distribution; every sample whose margin between its likeliest wrong action
    /// and its true one exceeds 0.05 (≥ 4 standard errors of the counts' difference) gets the
    /// flag the counts give, and the shares agree within the undecidable samples' share.
    #[test]
    fn state_dependent_is_exact_against_a_brute_force_count() {
        let (states, labels) = synthetic(400, 3, 3, 2);
        let model = StateDependent::default();
        // ε = 0.55: rates spread around 1/2 with σ = 0.1, so both kinds of samples occur.
        let x = input(&states, &labels, 3, 0.55);
        let exact = argmax_corrupted(&model, &x).unwrap().unwrap();
        assert!(exact.share > 0.05 && exact.share < 0.95, "{}", exact.share);
        let brute = model.brute_force_modes(&x, 4000);
        let decidable: Vec<usize> = (0..400).filter(|&i| brute[i].1.abs() > 0.05).collect();
        assert!(decidable.len() > 300, "{} decidable", decidable.len());
        for &i in &decidable {
            assert_eq!(
                exact.flags[i], brute[i].0,
                "sample {i}, margin {}",
                brute[i].1
            );
            assert_eq!(exact.flags[i], brute[i].1 > 0.0);
        }
        let counted: Vec<bool> = brute.iter().map(|b| b.0).collect();
        let undecidable = (400 - decidable.len()) as f64 / 400.0;
        assert!((exact.share - share(&counted)).abs() <= undecidable);
    }

    /// The Monte-Carlo estimate of a model that hides its distribution equals the exact value
    /// within 3 standard errors (here: symmetric noise, whose mode is known, run as an opaque
    /// model).
    #[test]
    fn the_estimate_of_an_opaque_model_matches_the_exact_value() {
        struct Opaque;
        impl NoiseModel for Opaque {
            fn name(&self) -> &str {
                "opaque"
            }
            fn corrupt(&self, input: &NoiseInput<'_>) -> anyhow::Result<Vec<u32>> {
                Symmetric.corrupt(input)
            }
        }
        let (states, labels) = synthetic(2000, 3, 4, 3);
        for e in [0.3, 0.95] {
            let x = input(&states, &labels, 4, e);
            let exact = argmax_corrupted(&Symmetric, &x).unwrap().unwrap();
            let est = argmax_corrupted(&Opaque, &x).unwrap().unwrap();
            let se = est.standard_error.unwrap();
            assert_eq!(est.draws, Some(MONTE_CARLO_DRAWS));
            assert!(
                (est.share - exact.share).abs() <= 3.0 * se.max(1.0 / 2000.0),
                "ε = {e}: {} ± {se} against {}",
                est.share,
                exact.share
            );
        }
    }
}
