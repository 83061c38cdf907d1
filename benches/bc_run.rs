//! A whole BC training run, everything `train` does (shuffling, batch gathering, forward,
//! loss, backward, Adam, per-epoch metrics): 20 epochs on 50 000 states of LunarLander's shape
//! (|S| = 8, |A| = 4; synthetic states, labels from a fixed random linear teacher with 20 %
//! symmetric noise), the paper's 8→32→32→32→4 MLP, batch 64 — 15 640 steps — with CE and with
//! USN (ECE). Issue 14's targets: ≤ 0.6 s (CE) and ≤ 0.7 s (USN) on one thread. Each is timed
//! as `usn run` trains in native arithmetic (`experiment.arithmetic = "native"`: network
//! arithmetic with subnormals flushed to zero, see `usn_core::nn::with_subnormals_flushed`),
//! natively with IEEE arithmetic (`…_ieee`), and as `usn run` trains by default, in portable
//! arithmetic (`…_portable`). Run on one thread, as the per-step bench:
//!
//!     RAYON_NUM_THREADS=1 cargo bench --bench bc_run
//!
//! `benches/peers/torch_bc.py` times the same run in PyTorch.

use criterion::{criterion_group, criterion_main, Criterion};
use std::sync::Arc;
use usn_bc::BcParams;
use usn_core::learner::{Learner, TrainContext, TrainingSet};
use usn_core::loss::{ActionLoss, PositiveKind, UsnConfig};
use usn_core::nn::{with_arithmetic, with_subnormals_flushed, Arithmetic};
use usn_core::uncertainty::Ece;

#[path = "common/synthetic.rs"]
mod synthetic;
use synthetic::synthetic;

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
    // As `usn run` trains natively (subnormals flushed), natively with IEEE arithmetic
    // throughout, and by default (portable).
    let native = |f: &dyn Fn()| with_arithmetic(Arithmetic::Native, f);
    for (name, loss) in &losses {
        group.bench_function(*name, |b| {
            b.iter(|| {
                native(&|| {
                    with_subnormals_flushed(|| learner.train(&TrainContext::new(&set, loss, 1)))
                        .unwrap();
                })
            })
        });
        group.bench_function(format!("{name}_ieee"), |b| {
            b.iter(|| native(&|| drop(learner.train(&TrainContext::new(&set, loss, 1)).unwrap())))
        });
        group.bench_function(format!("{name}_portable"), |b| {
            b.iter(|| {
                with_arithmetic(Arithmetic::Portable, || {
                    with_subnormals_flushed(|| learner.train(&TrainContext::new(&set, loss, 1)))
                })
                .unwrap()
            })
        });
    }
    group.finish();
}

criterion_group!(benches, run);
criterion_main!(benches);
