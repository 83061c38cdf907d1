//! One discrete-BCQ + ICM update (batch 64, hidden [64, 64], CartPole-sized: |S| = 4, |A| = 2)
//! with CE on G (BCQ_ICM) and with USN (ECE estimator; BCQ_ICM-USN), and one UWAC update
//! (10 dropout passes of the target network). Each update: the ICM's step (reward, loss,
//! Adam), the constrained double-DQN targets, the Huber loss of Q, G's loss and penalty, one
//! Adam step over Q and G. Target: USN ≤ 1.3× CE.
//!
//!     cargo bench --bench bcq_update
//!
//! Every measured update starts from the same freshly initialised trainer (cloned outside the
//! timing), on one fixed batch of random transitions.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use rand::Rng;
use std::sync::Arc;
use usn_bcq::learner::{Trainer, TransitionBatch, UwacSettings};
use usn_bcq::params::BcqParams;
use usn_core::learner::TrainingSet;
use usn_core::loss::{ActionLoss, PositiveKind, UsnConfig};
use usn_core::rng::rng_from;
use usn_core::uncertainty::Ece;

fn update(c: &mut Criterion) {
    // As `usn run` trains with `arithmetic = "native"` (the mode of the figures recorded in
    // docs/src/performance.md; the portable default's cost is `portable_cost`'s): network
    // arithmetic with subnormals flushed to zero.
    usn_core::nn::with_arithmetic(usn_core::nn::Arithmetic::Native, || {
        usn_core::nn::with_subnormals_flushed(|| update_all(c))
    });
}

fn update_all(c: &mut Criterion) {
    let (b, d, k) = (64, 4, 2);
    let mut rng = rng_from(0);
    let mut floats = |n: usize| {
        (0..n)
            .map(|_| rng.gen_range(-1.0f32..1.0))
            .collect::<Vec<_>>()
    };
    let (states, next) = (floats(b * d), floats(b * d));
    let mut rng = rng_from(1);
    let batch = TransitionBatch {
        states,
        next,
        labels: (0..b).map(|_| rng.gen_range(0..k as u32)).collect(),
        clean: Vec::new(),
        terminated: (0..b).map(|_| rng.gen_bool(0.05)).collect(),
        indices: Vec::new(),
    };
    let p = BcqParams::default();
    let bcq = Trainer::new(&p, 0.0, None, &[d], k, 1).unwrap();
    let uwac = Trainer::new(
        &p,
        0.1,
        Some(UwacSettings {
            beta: 1e-3,
            passes: 10,
            clip: [0.0, 1.5],
        }),
        &[d],
        k,
        1,
    )
    .unwrap();
    let ce = ActionLoss::Positive(PositiveKind::Ce);
    let usn = ActionLoss::Usn {
        config: UsnConfig::default(),
        estimator: Arc::new(Ece::default()),
    };
    // The loss sessions' training set: the batch itself (only windowed or whole-set
    // estimators would read it; these do not).
    let shape = [d];
    let set = TrainingSet::labelled(&batch.states, &shape, k, &batch.labels, None);
    let mut group = c.benchmark_group("bcq_update");
    for (name, trainer, loss) in [
        ("ce", &bcq, &ce),
        ("usn_ece", &bcq, &usn),
        ("uwac", &uwac, &ce),
    ] {
        let mut session = loss.session(&set);
        group.bench_function(name, |bench| {
            bench.iter_batched(
                || trainer.clone(),
                |mut t| {
                    t.update(&batch, &mut session).unwrap();
                    t
                },
                BatchSize::SmallInput,
            )
        });
    }
    group.finish();
}

criterion_group!(benches, update);
criterion_main!(benches);
