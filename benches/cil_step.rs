//! One CIL training step (batch 32, the driving recipes' 3 × 22 × 50 images and one
//! measurement, the learner's default networks: three convolutions, 3 × 256 command and
//! action modules, four branches) with CE on C_ω (CIL-CE) and with USN (ECE estimator;
//! CIL-USN): the forward pass of every module, the branched action loss, C_ω's loss, the
//! backward pass and one Adam step over every module.
//!
//!     cargo bench --bench cil_step
//!
//! Every measured step starts from the same freshly built model and optimiser (cloned outside
//! the timing), on one fixed batch of random joint rows.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use rand::Rng;
use std::sync::Arc;
use usn_cil::learner::{objective, Batch};
use usn_cil::model::CilModel;
use usn_cil::params::CilParams;
use usn_core::learner::TrainingSet;
use usn_core::loss::{ActionLoss, PositiveKind, UsnConfig};
use usn_core::nn::{Adam, AdamConfig, Parameters};
use usn_core::rng::rng_from;
use usn_core::uncertainty::Ece;

fn step(c: &mut Criterion) {
    // As `usn run` trains with `arithmetic = "native"` (the mode of the figures recorded in
    // docs/src/performance.md; the portable default's cost is `portable_cost`'s): network
    // arithmetic with subnormals flushed to zero.
    usn_core::nn::with_arithmetic(usn_core::nn::Arithmetic::Native, || {
        usn_core::nn::with_subnormals_flushed(|| step_all(c))
    });
}

fn step_all(c: &mut Criterion) {
    let (b, shape) = (32, [3usize, 22, 50]);
    let row = shape.iter().product::<usize>() + 1;
    let mut rng = rng_from(0);
    let rows: Vec<f32> = (0..b * row).map(|_| rng.gen_range(0.0f32..1.0)).collect();
    let labels: Vec<u32> = (0..b).map(|_| rng.gen_range(0..4u32)).collect();
    let targets: Vec<f32> = (0..b * 2).map(|_| rng.gen_range(-1.0f32..1.0)).collect();
    let p = CilParams::default();
    let model = CilModel::build(&p, &shape, 1, 4, 4, 1).unwrap();
    let sets: Vec<&dyn Parameters> = model
        .networks()
        .into_iter()
        .map(|n| n as &dyn Parameters)
        .collect();
    let adam = Adam::for_sets(
        &sets,
        AdamConfig {
            lr: p.lr as f32,
            ..AdamConfig::default()
        },
    );
    let losses = [
        ("cil_ce_step", ActionLoss::Positive(PositiveKind::Ce)),
        (
            "cil_usn_step",
            ActionLoss::Usn {
                config: UsnConfig::default(),
                estimator: Arc::new(Ece::default()),
            },
        ),
    ];
    let joint = [row];
    // The loss sessions' training set: the batch itself (a batch-scoped estimator reads no
    // more).
    let set = TrainingSet::labelled(&rows, &joint, 4, &labels, None);
    let batch = Batch {
        rows: &rows,
        labels: &labels,
        clean: None,
        targets: &targets,
    };
    for (name, loss) in &losses {
        c.bench_function(name, |bench| {
            bench.iter_batched(
                || (model.clone(), adam.clone(), rng_from(2)),
                |(mut m, mut opt, mut r)| {
                    let mut session = loss.session(&set);
                    let s = objective(&m, &p, &batch, &mut session, &mut r, true);
                    let grads = s.loss.backward();
                    opt.step_sets(&mut m.parameter_sets(), &grads);
                    m
                },
                BatchSize::SmallInput,
            )
        });
    }
}

criterion_group!(benches, step);
criterion_main!(benches);
