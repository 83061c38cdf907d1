//! The actor's initialisation by behavioural cloning on the (noisy) demonstrations — the
//! paper's trick that lets GAIL work on Atari (its §5.2; `behavior_cloning` in the paper's
//! code base): softmax cross-entropy on the demonstrations' labels, Adam, shuffled
//! minibatches.

use rand::seq::SliceRandom;
use usn_core::learner::TrainingSet;
use usn_core::nn::{Adam, AdamConfig, LossGraph, Network, PositiveKind};
use usn_core::rng::derived_rng;

/// Train `actor` by cross-entropy on `data`'s labels for `epochs` passes; returns the mean
/// loss of the last pass (`None` for no pass).
pub fn clone_behaviour(
    actor: &mut Network,
    data: &TrainingSet<'_>,
    epochs: usize,
    batch_size: usize,
    lr: f64,
    seed: u64,
) -> anyhow::Result<Option<f64>> {
    let mut adam = Adam::new(
        actor,
        AdamConfig {
            lr: lr as f32,
            ..AdamConfig::default()
        },
    );
    let mut rng = derived_rng(seed, &["gail", "bc"]);
    let mut order: Vec<usize> = (0..data.len()).collect();
    let (mut states, mut labels) = (Vec::new(), Vec::new());
    let mut last = None;
    for epoch in 1..=epochs {
        order.shuffle(&mut rng);
        let (mut sum, mut batches) = (0.0, 0usize);
        for chunk in order.chunks(batch_size) {
            data.samples.states.gather(chunk, &mut states);
            labels.clear();
            labels.extend(chunk.iter().map(|&i| data.samples.labels[i]));
            let logits = actor.forward_taped(&states, chunk.len(), false);
            let loss = LossGraph::new(logits, &labels, PositiveKind::Ce).finish(None);
            anyhow::ensure!(
                loss.value().is_finite(),
                "GAIL's behavioural cloning: the loss became {} in epoch {epoch}",
                loss.value()
            );
            sum += loss.value();
            batches += 1;
            let grads = loss.backward();
            adam.step(actor, &grads);
        }
        last = Some(sum / batches.max(1) as f64);
    }
    Ok(last)
}
