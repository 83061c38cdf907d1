//! A whole BC training run, everything `train` does (shuffling, batch gathering, forward,
//! loss, backward, Adam, per-epoch metrics): 20 epochs on 50 000 states of LunarLander's shape
//! (|S| = 8, |A| = 4; synthetic states, labels from a fixed random linear teacher with 20 %
//! symmetric noise), the paper's 8→32→32→32→4 MLP, batch 64 — 15 640 steps — with CE and with
//! USN (ECE). Issue 14's targets: ≤ 0.6 s (CE) and ≤ 0.7 s (USN) on one thread. Each is timed
//! as `usn run` trains (network arithmetic with subnormals flushed to zero, see
//! `usn_core::nn::with_subnormals_flushed`) and with IEEE arithmetic (`…_ieee`). Run on one
//! thread, as the per-step bench:
//!
//!     RAYON_NUM_THREADS=1 cargo bench --bench bc_run
//!
//! `benches/peers/torch_bc.py` times the same run in PyTorch.

use criterion::{criterion_group, criterion_main, Criterion};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use std::sync::Arc;
use usn_bc::BcParams;
use usn_core::learner::{Learner, TrainContext, TrainingSet};
use usn_core::loss::{ActionLoss, PositiveKind, UsnConfig};
use usn_core::nn::with_subnormals_flushed;
use usn_core::rng::rng_from;
use usn_core::uncertainty::Ece;

/// `n` states of `d` standard-normal values and labels `argmax(s·W)` of a random teacher `W`,
/// each flipped to another action with probability `flip`; the same for every call.
pub fn synthetic(n: usize, d: usize, k: usize, flip: f64) -> (Vec<f32>, Vec<u32>) {
    let mut rng = rng_from(7);
    let w: Vec<f32> = (0..d * k)
        .map(|_| StandardNormal.sample(&mut rng))
        .collect();
    let states: Vec<f32> = (0..n * d)
        .map(|_| StandardNormal.sample(&mut rng))
        .collect();
    let labels = states
        .chunks(d)
        .map(|s| {
            let scores: Vec<f32> = (0..k)
                .map(|a| s.iter().zip(&w[a * d..]).map(|(x, v)| x * v).sum())
                .collect();
            let best = usn_core::nn::argmax(&scores) as u32;
            if rng.gen_bool(flip) {
                (best + rng.gen_range(1..k as u32)) % k as u32
            } else {
                best
            }
        })
        .collect();
    (states, labels)
}

fn run(c: &mut Criterion) {
    let (states, labels) = synthetic(50_000, 8, 4, 0.2);
    let set = TrainingSet::labelled(&states, &[8], 4, &labels, None);
    let learner = BcParams::default().check().unwrap();
    let losses = [
        ("ce", ActionLoss::Positive(PositiveKind::Ce)),
        (
            "usn_ece",
            ActionLoss::Usn {
                config: UsnConfig::default(),
                estimator: Arc::new(Ece::default()),
            },
        ),
    ];
    let mut group = c.benchmark_group("bc_run_20_epochs_50k");
    group.sample_size(10);
    // As `usn run` trains (subnormals flushed), and with IEEE arithmetic throughout.
    for (name, loss) in &losses {
        group.bench_function(*name, |b| {
            b.iter(|| {
                with_subnormals_flushed(|| learner.train(&TrainContext::new(&set, loss, 1)))
                    .unwrap()
            })
        });
        group.bench_function(format!("{name}_ieee"), |b| {
            b.iter(|| learner.train(&TrainContext::new(&set, loss, 1)).unwrap())
        });
    }
    group.finish();
}

criterion_group!(benches, run);
criterion_main!(benches);
