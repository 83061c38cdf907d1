//! One BC training step (batch 64, the paper's 3×32 MLP, |S| = 8, |A| = 4) with CE and with
//! USN (ECE estimator): forward, loss, backward, Adam. Target: USN ≤ 1.3× CE. The same step
//! with each noisy-label baseline of method §10 (`sce`, `bootstrap_soft`, `bootstrap_hard`,
//! `label_smoothing`, `forward`, the last with pair-flip ε = 0.3's matrix): target ≤ 1.2× CE.
//! Those run in the MLP group only, e.g.
//!
//!     cargo bench --bench training_step -- 'bc_training_step/(ce|sce|bootstrap_.*|label_smoothing|forward)$' --warm-up-time 1 --measurement-time 3
//!
//! Also the Atari-sized step: batch 32 of 4 × 84 × 84 frames through the Nature-DQN torso
//! and its 512-unit layer, |A| = 6 (`bc_cnn_training_step`). That group states its steps in
//! floating-point operations per second (the products' multiply-adds; criterion's
//! "elem/s") and times the single-core GEMM peak's 512³ product next to them
//! (`gemm_512_peak`, as `gemm_peak`), so the step's fraction of the peak is the ratio of two
//! figures of one run. Each step is timed in native arithmetic and in portable arithmetic
//! (`…_portable`, `usn_core::nn::Arithmetic::Portable`).
//!
//!     cargo bench --bench training_step
//!
//! Every measured step starts from the same freshly initialised model and optimiser (copied
//! outside the timing, the model with buffers of its own): stepping one model millions of
//! times on one batch would drive its gradients towards zero (denormal floats) and measure
//! that instead.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use rand::Rng;
use std::sync::Arc;
use usn_core::batch::Labelled;
use usn_core::loss::{
    ActionLoss, BaselineLoss, Bootstrap, Forward, LabelSmoothing, LossBatch, PositiveKind, Sce,
    TransitionMatrix, UsnConfig,
};
use usn_core::nn::{
    with_arithmetic, Adam, AdamConfig, Architecture, Arithmetic, Network, NATURE_CNN,
};
use usn_core::obs::ObsSlice;
use usn_core::rng::rng_from;
use usn_core::uncertainty::Ece;

#[path = "common/gemm_512.rs"]
mod gemm_512;

fn step(c: &mut Criterion) {
    // As `usn run` trains: network arithmetic with subnormals flushed to zero.
    usn_core::nn::with_subnormals_flushed(|| step_all(c));
}

fn step_all(c: &mut Criterion) {
    let model = Network::new(&[8, 32, 32, 32, 4], 0.0, 1);
    let mut losses = paper_losses();
    losses.extend(baseline_losses(4));
    bench_steps(c, "bc_training_step", model, 64, None, &losses);
    let cnn = Architecture {
        input_shape: vec![4, 84, 84],
        conv: NATURE_CNN.to_vec(),
        hidden: vec![512],
        outputs: 6,
        dropout: 0.0,
    };
    let model = Network::build(&cnn, 1).unwrap();
    bench_steps(
        c,
        "bc_cnn_training_step",
        model,
        32,
        Some(nature_cnn_step_flop(32)),
        &paper_losses(),
    );
}

/// CE and USN (ECE estimator).
fn paper_losses() -> Vec<(&'static str, ActionLoss)> {
    vec![
        ("ce", ActionLoss::Positive(PositiveKind::Ce)),
        (
            "usn_ece",
            ActionLoss::Usn {
                config: UsnConfig::default(),
                estimator: Arc::new(Ece::default()),
            },
        ),
    ]
}

/// The noisy-label baselines (method §10) with their defaults, for `k` actions.
fn baseline_losses(k: usize) -> Vec<(&'static str, ActionLoss)> {
    let b = ActionLoss::Baseline;
    vec![
        ("sce", b(BaselineLoss::Sce(Sce::default()))),
        (
            "bootstrap_soft",
            b(BaselineLoss::Bootstrap(Bootstrap::soft())),
        ),
        (
            "bootstrap_hard",
            b(BaselineLoss::Bootstrap(Bootstrap::hard())),
        ),
        (
            "label_smoothing",
            b(BaselineLoss::LabelSmoothing(LabelSmoothing::default())),
        ),
        (
            "forward",
            b(BaselineLoss::Forward(Forward::known(
                TransitionMatrix::pair_flip(k, 0.3),
            ))),
        ),
    ]
}

/// Floating-point operations of the matrix products of one Nature-CNN training step on `b`
/// frames (4 × 84 × 84): per layer a forward product and the weights' gradient, and the
/// input's gradient but for the first convolution's; 2 per multiply-add. 1.585 G at
/// `b = 32`.
fn nature_cnn_step_flop(b: u64) -> u64 {
    // (filters, in·k², output positions) of the three convolutions.
    let conv = [
        (32u64, 4 * 8 * 8, 20 * 20),
        (64, 32 * 4 * 4, 9 * 9),
        (64, 64 * 3 * 3, 7 * 7),
    ];
    let conv: u64 = conv
        .iter()
        .enumerate()
        .map(|(i, &(o, rows, p))| if i == 0 { 2 } else { 3 } * o * rows * p)
        .sum();
    let dense = 3 * (3136 * 512 + 512 * 6);
    2 * b * (conv + dense)
}

fn bench_steps(
    c: &mut Criterion,
    group: &str,
    model: Network,
    b: usize,
    flop: Option<u64>,
    losses: &[(&str, ActionLoss)],
) {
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
    let mut group = c.benchmark_group(group);
    if let Some(flop) = flop {
        group.throughput(Throughput::Elements(flop));
    }
    // Each loss in native arithmetic, then in portable arithmetic (`…_portable`).
    for (name, loss) in losses {
        for arithmetic in Arithmetic::ALL {
            let mut loss_rng = rng_from(2);
            let id = match arithmetic {
                Arithmetic::Native => name.to_string(),
                Arithmetic::Portable => format!("{name}_portable"),
            };
            group.bench_function(id, |bench| {
                with_arithmetic(arithmetic, || {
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
                })
            });
        }
    }
    if flop.is_some() {
        group.throughput(Throughput::Elements(gemm_512::FLOP));
        gemm_512::bench(&mut group, "gemm_512_peak");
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
