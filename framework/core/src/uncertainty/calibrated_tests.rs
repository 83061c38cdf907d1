//! Statistical checks of the ECE family on a perfectly calibrated synthetic model: each
//! sample's probabilities are random, and its label is drawn from them, so `P(label =
//! argmax) = max p` exactly. Batch-64 ECE is far from 0 on it (the small-sample bias of
//! binning: ≈ 0.1); the debiased estimator and the whole-set ECE are ≈ 0. Fixed seeds.

use super::test_support::{batch, unused};
use super::{Ece, EceDebiased, EceMass, EceSweep, Scope, UncertaintyEstimator};
use rand::Rng as _;

const K: usize = 4;

/// `n` calibrated samples: row-major probabilities and labels drawn from them.
pub(crate) fn calibrated(n: usize, seed: u64) -> (Vec<f32>, Vec<u32>) {
    let mut rng = crate::rng::rng_from(seed);
    let mut probs = Vec::with_capacity(n * K);
    let mut labels = Vec::with_capacity(n);
    for _ in 0..n {
        let z: Vec<f64> = (0..K).map(|_| rng.gen_range(-3.0..3.0)).collect();
        let sum: f64 = z.iter().map(|x| x.exp()).sum();
        let p: Vec<f32> = z.iter().map(|x| (x.exp() / sum) as f32).collect();
        // Draw the label from the f32 probabilities actually reported.
        let total: f64 = p.iter().map(|&x| f64::from(x)).sum();
        let mut r = rng.gen::<f64>() * total;
        let mut label = K - 1;
        for (j, &x) in p.iter().enumerate() {
            if r < f64::from(x) {
                label = j;
                break;
            }
            r -= f64::from(x);
        }
        probs.extend(p);
        labels.push(label as u32);
    }
    (probs, labels)
}

/// The mean estimate over `batches` mini-batches of `size` calibrated samples.
fn mean_over_batches(est: &dyn UncertaintyEstimator, size: usize, batches: usize) -> f64 {
    let (probs, labels) = calibrated(size * batches, 11);
    (0..batches)
        .map(|b| {
            let (lo, hi) = (b * size, (b + 1) * size);
            est.estimate(
                &batch(&probs[lo * K..hi * K], &labels[lo..hi], K),
                &unused(K),
            )
        })
        .sum::<f64>()
        / batches as f64
}

#[test]
fn on_a_calibrated_model_batch_ece_is_biased_and_the_debiased_and_whole_set_ones_are_not() {
    let batch_ece = mean_over_batches(&Ece::default(), 64, 400);
    let batch_mass = mean_over_batches(&EceMass::default(), 64, 400);
    let batch_sweep = mean_over_batches(&EceSweep::default(), 64, 400);
    let batch_debiased = mean_over_batches(&EceDebiased::default(), 64, 400);
    // The whole set at once (what `scope = "epoch"` hands the estimator).
    let (probs, labels) = calibrated(50_000, 12);
    let whole = batch(&probs, &labels, K);
    let set_ece = Ece::default().estimate(&whole, &unused(K));
    let set_mass = EceMass::default().estimate(&whole, &unused(K));
    let set_debiased = EceDebiased::default().raw_estimate(&whole, &unused(K));
    eprintln!(
        "batch 64: ece {batch_ece:.4}, ece-mass {batch_mass:.4}, ece-sweep {batch_sweep:.4}, \
         ece-debiased {batch_debiased:.5}; 50 000: ece {set_ece:.4}, ece-mass {set_mass:.4}, \
         ece-debiased {set_debiased:.6}"
    );
    assert!(batch_ece > 0.08, "batch-64 ECE {batch_ece}");
    assert!(batch_mass > 0.08, "batch-64 equal-mass ECE {batch_mass}");
    // ECE_sweep's fewer bins halve the bias, not remove it.
    assert!(
        batch_sweep > 0.03 && batch_sweep < batch_ece,
        "{batch_sweep}"
    );
    // Debiased: a squared gap, so compare it with the squared batch ECE's scale too.
    assert!(batch_debiased < 0.01, "batch-64 debiased {batch_debiased}");
    assert!(batch_debiased < batch_ece * batch_ece, "{batch_debiased}");
    assert!(
        set_ece < 0.01 && set_mass < 0.01,
        "whole set: {set_ece}, {set_mass}"
    );
    assert!(
        set_debiased.abs() < 2e-4,
        "whole-set debiased {set_debiased}"
    );
}

#[test]
fn a_miscalibrated_model_is_detected_at_every_scope() {
    // Over-confident: the reported probabilities are calibrated ones sharpened (squared and
    // renormalised); labels still drawn from the calibrated ones.
    let (probs, labels) = calibrated(50_000, 13);
    let sharp: Vec<f32> = probs
        .chunks(K)
        .flat_map(|r| {
            let s: f32 = r.iter().map(|p| p * p).sum();
            r.iter().map(move |p| p * p / s).collect::<Vec<_>>()
        })
        .collect();
    let whole = batch(&sharp, &labels, K);
    let gap = Ece::default().estimate(&whole, &unused(K));
    let squared = EceDebiased::default().estimate(&whole, &unused(K));
    eprintln!("sharpened: whole-set ECE {gap:.4}, debiased squared {squared:.5}");
    assert!(gap > 0.05, "{gap}");
    assert!(
        squared > 0.5 * gap * gap && squared < gap,
        "{squared} vs {gap}²"
    );
    assert_eq!(EceDebiased::default().scope(), Scope::Batch);
}
