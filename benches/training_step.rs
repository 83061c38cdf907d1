//! One BC training step (batch 64, the paper's 3×32 MLP, |S| = 8, |A| = 4) with CE and with
//! USN (ECE estimator): forward, loss, backward, Adam. Target: USN ≤ 1.3× CE.
//! Also the Atari-sized step: batch 32 of 4 × 84 × 84 frames through the Nature-DQN torso
//! and its 512-unit layer, |A| = 6 (`bc_cnn_training_step`).
//!
//!     cargo bench --bench training_step
//!
//! Every measured step starts from the same freshly initialised model and optimiser (copied
//! outside the timing, the model with buffers of its own): stepping one model millions of
//! times on one batch would drive its gradients towards zero (denormal floats) and measure
//! that instead.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use rand::Rng;
use std::sync::Arc;
use usn_core::batch::Labelled;
use usn_core::loss::{ActionLoss, LossBatch, PositiveKind, UsnConfig};
use usn_core::nn::{Adam, AdamConfig, Architecture, Network, NATURE_CNN};
use usn_core::obs::ObsSlice;
use usn_core::rng::rng_from;
use usn_core::uncertainty::Ece;

fn step(c: &mut Criterion) {
    // As `usn run` trains: network arithmetic with subnormals flushed to zero.
    usn_core::nn::with_subnormals_flushed(|| step_all(c));
}

fn step_all(c: &mut Criterion) {
    let model = Network::new(&[8, 32, 32, 32, 4], 0.0, 1);
    bench_steps(c, "bc_training_step", model, 64);
    let cnn = Architecture {
        input_shape: vec![4, 84, 84],
        conv: NATURE_CNN.to_vec(),
        hidden: vec![512],
        outputs: 6,
        dropout: 0.0,
    };
    let model = Network::build(&cnn, 1).unwrap();
    bench_steps(c, "bc_cnn_training_step", model, 32);
}

fn bench_steps(c: &mut Criterion, group: &str, model: Network, b: usize) {
    let (d, k) = (model.input_dim(), model.output_dim());
    let mut rng = rng_from(0);
    let states: Vec<f32> = (0..b * d).map(|_| rng.gen_range(0.0..1.0)).collect();
    let labels: Vec<u32> = (0..b).map(|_| rng.gen_range(0..k as u32)).collect();
    let batch = LossBatch {
        samples: Labelled {
            states: ObsSlice::f32(&states, d),
            labels: &labels,
            num_classes: k,
        },
        clean_labels: None,
    };
    let adam = Adam::new(&model, AdamConfig::default());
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
    let mut group = c.benchmark_group(group);
    for (name, loss) in &losses {
        let mut loss_rng = rng_from(2);
        group.bench_function(*name, |bench| {
            bench.iter_batched(
                || (owned(&model), adam.clone()),
                |(mut model, mut adam)| {
                    let logits = model.forward_taped(&states, b, true);
                    let (value, _) = loss.batch_loss(logits, &batch, &model, &mut loss_rng);
                    let grads = value.backward();
                    adam.step(&mut model, &grads);
                    model
                },
                BatchSize::SmallInput,
            )
        });
    }
    group.finish();
}

/// A copy of `model` with parameter buffers of its own: a clone shares them copy-on-write,
/// and the timed step's first write (Adam's) would copy every weight of the original.
fn owned(model: &Network) -> Network {
    let mut m = model.clone();
    m.set_parameters(
        model
            .named_parameters()
            .into_iter()
            .map(|(_, _, v)| v)
            .collect(),
    );
    m
}

criterion_group!(benches, step);
criterion_main!(benches);
