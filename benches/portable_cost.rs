//! The cost of portable arithmetic (`experiment.arithmetic = "portable"`) against native,
//! measured interleaved: each round times every workload once in each mode, the order of the
//! two alternating from round to round, so a drift of the machine's speed falls on both.
//! Workloads, as `usn run` trains (subnormals flushed, one thread):
//!
//! - `bc_run_ce`, `bc_run_usn_ece`: `bc_run`'s whole 20-epoch BC run (50 000 states, the
//!   paper's 8→32→32→32→4 MLP, batch 64, 15 640 steps);
//! - `cnn_step`: `training_step`'s Atari-sized CE step (batch 32 of 4 × 84 × 84 frames, the
//!   Nature-DQN torso, 512 units, |A| = 6), 10 steps from fresh copies of one model.
//!
//! Prints per workload the median time of each mode, and the median, minimum and maximum of
//! the rounds' ratios portable / native.
//!
//!     cargo bench --bench portable_cost            # 7 rounds
//!     PORTABLE_COST_ROUNDS=11 cargo bench --bench portable_cost

use rand::Rng;
use std::sync::Arc;
use std::time::Instant;
use usn_bc::BcParams;
use usn_core::batch::Labelled;
use usn_core::learner::{Learner, TrainContext, TrainingSet};
use usn_core::loss::{ActionLoss, LossBatch, PositiveKind, UsnConfig};
use usn_core::nn::{
    with_arithmetic, with_subnormals_flushed, Adam, AdamConfig, Architecture, Arithmetic, Network,
    NATURE_CNN,
};
use usn_core::obs::ObsSlice;
use usn_core::rng::rng_from;
use usn_core::uncertainty::Ece;

#[path = "common/synthetic.rs"]
mod synthetic;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    // `cargo bench` passes `--bench`; a filter argument selects workloads by name.
    let filter: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    let rounds: usize = std::env::var("PORTABLE_COST_ROUNDS")
        .ok()
        .and_then(|r| r.parse().ok())
        .unwrap_or(7);
    let (states, labels) = synthetic::synthetic(50_000, 8, 4, 0.2);
    let set = TrainingSet::labelled(&states, &[8], 4, &labels, None);
    let learner = BcParams::default().check().unwrap();
    let ce = ActionLoss::Positive(PositiveKind::Ce);
    let usn = ActionLoss::Usn {
        config: UsnConfig::default(),
        estimator: Arc::new(Ece::default()),
    };
    let cnn = CnnStep::new();
    type Workload<'a> = (&'a str, Box<dyn Fn() + 'a>);
    let workloads: Vec<Workload<'_>> = vec![
        (
            "bc_run_ce",
            Box::new(|| {
                learner.train(&TrainContext::new(&set, &ce, 1)).unwrap();
            }),
        ),
        (
            "bc_run_usn_ece",
            Box::new(|| {
                learner.train(&TrainContext::new(&set, &usn, 1)).unwrap();
            }),
        ),
        ("cnn_step", Box::new(|| cnn.steps(10))),
    ];
    let kernel = usn_core::nn::portable::Kernel::selected();
    println!(
        "portable kernel {}; {rounds} rounds, each mode once per round",
        kernel.name()
    );
    for (name, work) in &workloads {
        if !filter.is_empty() && !filter.iter().any(|f| name.contains(f.as_str())) {
            continue;
        }
        let time = |mode: Arithmetic| {
            let start = Instant::now();
            with_arithmetic(mode, || with_subnormals_flushed(work));
            start.elapsed().as_secs_f64()
        };
        // A warm-up of each.
        time(Arithmetic::Native);
        time(Arithmetic::Portable);
        let (mut native, mut portable, mut ratios) = (Vec::new(), Vec::new(), Vec::new());
        for round in 0..rounds {
            let (n, p) = if round % 2 == 0 {
                let n = time(Arithmetic::Native);
                (n, time(Arithmetic::Portable))
            } else {
                let p = time(Arithmetic::Portable);
                (time(Arithmetic::Native), p)
            };
            native.push(n);
            portable.push(p);
            ratios.push(p / n);
        }
        let (lo, hi) = ratios
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(l, h), &r| (l.min(r), h.max(r)));
        println!(
            "{name:16} native {:8.4} s  portable {:8.4} s  portable/native median {:.3} (min {:.3}, max {:.3})",
            median(native),
            median(portable),
            median(ratios),
            lo,
            hi
        );
    }
}

/// `training_step`'s Nature-CNN CE step.
struct CnnStep {
    model: Network,
    adam: Adam,
    states: Vec<f32>,
    labels: Vec<u32>,
}

impl CnnStep {
    fn new() -> Self {
        let arch = Architecture {
            input_shape: vec![4, 84, 84],
            conv: NATURE_CNN.to_vec(),
            hidden: vec![512],
            outputs: 6,
            dropout: 0.0,
        };
        let model = Network::build(&arch, 1).unwrap();
        let mut rng = rng_from(0);
        let b = 32;
        let states = (0..b * model.input_dim())
            .map(|_| rng.gen_range(0.0..1.0))
            .collect();
        let labels = (0..b).map(|_| rng.gen_range(0..6)).collect();
        let adam = Adam::new(&model, AdamConfig::default());
        Self {
            model,
            adam,
            states,
            labels,
        }
    }

    /// `n` steps, each from a fresh copy of the model and optimiser.
    fn steps(&self, n: usize) {
        let b = self.labels.len();
        let d = self.model.input_dim();
        let batch = LossBatch {
            samples: Labelled {
                states: ObsSlice::f32(&self.states, d),
                labels: &self.labels,
                num_classes: 6,
            },
            clean_labels: None,
        };
        let loss = ActionLoss::Positive(PositiveKind::Ce);
        let mut rng = rng_from(2);
        for _ in 0..n {
            let mut model = self.model.clone();
            model.set_parameters(
                self.model
                    .named_parameters()
                    .into_iter()
                    .map(|(_, _, v)| v)
                    .collect(),
            );
            let mut adam = self.adam.clone();
            let logits = model.forward_taped(&self.states, b, true);
            let (value, _) = loss.batch_loss(logits, &batch, &model, &mut rng);
            adam.step(&mut model, &value.backward());
        }
    }
}
