//! Training CIL (method §6, the paper's eq. 16–19): every mini-batch, the branch `ĉ` selects
//! (the corrected command by default) is trained on `‖s − s_gt‖² + λ_a‖a − a_gt‖²`, `C_ω` on
//! the recipe's loss (CE → CIL-CE, GCE → CIL-GCE, USN → CIL-USN) against the noisy commands,
//! and the image and measurement modules on the sum. The scores come from the held-out end of
//! the data: the command-correction accuracy against the **true** commands and the action
//! error.

use crate::model::CilModel;
use crate::params::{CilParams, Switch};
use rand::seq::SliceRandom;
use usn_core::batch::Labelled;
use usn_core::learner::{EpochAccumulator, EpochMetrics, TrainContext, Trained, TrainingSet};
use usn_core::loss::{LossBatch, LossSession, StepDiagnostics};
use usn_core::nn::{mse_loss, Adam, AdamConfig, Loss, MseWeights, Parameters};
use usn_core::obs::ObsSlice;
use usn_core::rng::{derive_seed, derived_rng, Rng};

/// The score names (`[evaluation] metric = "command_accuracy"`): the held-out
/// command-correction accuracy in percent (as the paper's Table 21 reports it).
pub const COMMAND_ACCURACY: &str = "command_accuracy";
/// The held-out action error: the mean of `‖s − s_gt‖² + λ_a‖a − a_gt‖²` with the branch
/// switched as in training (lower is better).
pub const ACTION_ERROR: &str = "action_error";

/// One mini-batch in joint rows (see [`crate::model`]).
#[derive(Debug, Clone, Copy)]
pub struct Batch<'a> {
    /// Joint rows, `n × row_dim`.
    pub rows: &'a [f32],
    /// The (noisy) commands `C_ω` is trained on.
    pub labels: &'a [u32],
    /// The true commands, when known (USN's selection diagnostics only).
    pub clean: Option<&'a [u32]>,
    /// Steer and acceleration targets, `n × 2`.
    pub targets: &'a [f32],
}

/// What one step's objective reports.
pub struct Step {
    /// The whole loss to back-propagate.
    pub loss: Loss,
    /// `C_ω`'s loss diagnostics.
    pub command: StepDiagnostics,
    /// The action loss (mean over the batch).
    pub action: f64,
}

/// The branch each row is routed to: the corrected command, the given label, or the only
/// branch.
pub fn routes(switch: Switch, corrected: &[u32], given: &[u32]) -> Vec<u32> {
    match switch {
        Switch::Corrected => corrected.to_vec(),
        Switch::Given => given.to_vec(),
        Switch::None => vec![0; given.len()],
    }
}

/// The objective of one mini-batch: `Σ_k mse(A^k on the rows routed to k) + w·L(C_ω)`, the
/// mse with column weights `(1, λ_a)` and 0/1 row masks, each divided by the whole batch (so
/// the branches' terms add up to the batch mean of eq. 16), `L` the recipe's loss through
/// `session`.
pub fn objective(
    model: &CilModel,
    p: &CilParams,
    batch: &Batch<'_>,
    session: &mut LossSession<'_>,
    rng: &mut Rng,
    dropout: bool,
) -> Step {
    let n = batch.labels.len();
    let taped = model.forward_taped(batch.rows, n, dropout);
    let corrected = model.corrected(&taped.command.values());
    let routed = routes(p.switch, &corrected, batch.labels);
    let columns = [1.0f32, p.lambda_a as f32];
    let mut action: Option<Loss> = None;
    for (k, out) in taped.branches.into_iter().enumerate() {
        let mask: Vec<f32> = routed.iter().map(|&r| f32::from(r as usize == k)).collect();
        let term = mse_loss(
            out,
            batch.targets,
            MseWeights {
                columns: Some(&columns),
                rows: Some(&mask),
            },
        );
        action = Some(match action {
            None => term,
            Some(sum) => sum + term,
        });
    }
    let action = action.expect("at least one branch");
    let action_value = action.value();
    let loss_batch = LossBatch {
        samples: Labelled {
            states: ObsSlice::f32(batch.rows, model.row_dim()),
            labels: batch.labels,
            num_classes: model.num_commands(),
        },
        clean_labels: batch.clean,
    };
    let (command_loss, command) = session.batch_loss(taped.command, &loss_batch, model, rng);
    Step {
        loss: action + command_loss * p.command_weight as f32,
        command,
        action: action_value,
    }
}

/// The data in joint rows, split into its training and held-out parts.
pub struct Prepared {
    /// Joint rows of every sample.
    pub rows: Vec<f32>,
    /// Values per row.
    pub row_dim: usize,
    /// Steer and acceleration of every sample.
    pub targets: Vec<f32>,
    /// Samples `0..split` train, `split..` are held out.
    pub split: usize,
    /// The measurements' training means and deviations.
    pub standardise: Vec<(f32, f32)>,
}

/// Where the held-out part starts: `⌊n·(1 − holdout)⌋`, moved forward to the next episode
/// start (or back to the previous one when there is none after it) when the data has
/// episodes.
pub fn holdout_start(data: &TrainingSet<'_>, holdout: f64) -> usize {
    let n = data.len();
    let at = ((n as f64) * (1.0 - holdout)).floor() as usize;
    if data.terminated.len() != n || data.truncated.len() != n {
        return at;
    }
    let starts = |i: usize| i > 0 && data.episode_ends(i - 1);
    (at..n)
        .find(|&i| starts(i))
        .or_else(|| (1..at).rev().find(|&i| starts(i)))
        .unwrap_or(at)
}

/// Join images and standardised measurements, read the action targets and split.
pub fn prepare(data: &TrainingSet<'_>, p: &CilParams) -> anyhow::Result<Prepared> {
    let side = data.side.ok_or_else(|| {
        anyhow::anyhow!("CIL needs side columns (measurements and actions); the data has none")
    })?;
    let column = |name: &str| {
        side.column(name).ok_or_else(|| {
            anyhow::anyhow!(
                "CIL reads the side column `{name}`; the data has {:?}",
                side.columns
            )
        })
    };
    let meas: Vec<usize> = p
        .measurements
        .iter()
        .map(|c| column(c))
        .collect::<Result<_, _>>()?;
    let acts: Vec<usize> = p
        .actions
        .iter()
        .map(|c| column(c))
        .collect::<Result<_, _>>()?;
    let n = data.len();
    let split = holdout_start(data, p.holdout);
    anyhow::ensure!(
        split >= 1 && split < n,
        "CIL: {n} samples leave nothing to train on or to hold out (holdout = {})",
        p.holdout
    );
    let standardise: Vec<(f32, f32)> = meas
        .iter()
        .map(|&c| {
            let values: Vec<f64> = (0..split).map(|i| f64::from(side.row(i)[c])).collect();
            let mean = values.iter().sum::<f64>() / split as f64;
            let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / split as f64;
            let std = if var.sqrt() > 1e-6 { var.sqrt() } else { 1.0 };
            (mean as f32, std as f32)
        })
        .collect();
    let d = data.samples.state_dim();
    let row_dim = d + meas.len();
    let mut rows = Vec::with_capacity(n * row_dim);
    let mut targets = Vec::with_capacity(n * 2);
    for i in 0..n {
        data.samples.states.extend_row(i, &mut rows);
        let r = side.row(i);
        for (&c, &(mean, std)) in meas.iter().zip(&standardise) {
            rows.push((r[c] - mean) / std);
        }
        targets.extend(acts.iter().map(|&c| r[c]));
    }
    Ok(Prepared {
        rows,
        row_dim,
        targets,
        split,
        standardise,
    })
}

/// Train on `ctx` (see the module documentation).
pub fn train(p: &CilParams, ctx: &TrainContext<'_>) -> anyhow::Result<Trained> {
    let data = ctx.data;
    anyhow::ensure!(!data.is_empty(), "CIL: no demonstrations to train on");
    let prepared = prepare(data, p)?;
    let split = prepared.split;
    let num_commands = data.samples.num_classes;
    let branches = if p.switch == Switch::None {
        1
    } else {
        num_commands
    };
    let seed = ctx.seed;
    let mut model = CilModel::build(
        p,
        data.state_shape,
        p.measurements.len(),
        num_commands,
        branches,
        derive_seed(seed, &["cil", "model"]),
    )
    .map_err(|e| anyhow::anyhow!("CIL: {e}"))?;
    let sets: Vec<&dyn Parameters> = model
        .networks()
        .into_iter()
        .map(|n| n as &dyn Parameters)
        .collect();
    let mut adam = Adam::for_sets(
        &sets,
        AdamConfig {
            lr: p.lr as f32,
            ..AdamConfig::default()
        },
    );
    // The training part in joint rows, for the loss's session (whole-set estimators run the
    // model on these rows).
    let row_dim = prepared.row_dim;
    let train_shape = [row_dim];
    let train_set = TrainingSet {
        samples: Labelled {
            states: ObsSlice::f32(&prepared.rows[..split * row_dim], row_dim),
            labels: &data.samples.labels[..split],
            num_classes: num_commands,
        },
        next_states: usn_core::obs::NextSlice::empty(row_dim),
        terminated: &[],
        truncated: &[],
        state_shape: &train_shape,
        label_kind: data.label_kind,
        clean_labels: data.clean_labels.map(|c| &c[..split]),
        side: None,
    };
    let mut session = ctx.loss.session(&train_set);
    let mut shuffle = derived_rng(seed, &["cil", "shuffle"]);
    let mut loss_rng = derived_rng(seed, &["cil", "loss"]);
    let mut order: Vec<usize> = (0..split).collect();
    let (mut rows, mut labels, mut clean, mut targets) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut epochs: Vec<EpochMetrics> = Vec::new();
    for epoch in 1..=p.epochs {
        order.shuffle(&mut shuffle);
        session.start_epoch(epoch, &model);
        let mut acc = EpochAccumulator::default();
        let (mut action_sum, mut steps) = (0.0, 0usize);
        for chunk in order.chunks(p.batch_size) {
            rows.clear();
            labels.clear();
            clean.clear();
            targets.clear();
            for &i in chunk {
                rows.extend_from_slice(&prepared.rows[i * row_dim..(i + 1) * row_dim]);
                labels.push(data.samples.labels[i]);
                if let Some(c) = data.clean_labels {
                    clean.push(c[i]);
                }
                targets.extend_from_slice(&prepared.targets[i * 2..i * 2 + 2]);
            }
            let batch = Batch {
                rows: &rows,
                labels: &labels,
                clean: data.clean_labels.map(|_| clean.as_slice()),
                targets: &targets,
            };
            let step = objective(&model, p, &batch, &mut session, &mut loss_rng, true);
            anyhow::ensure!(
                step.loss.value().is_finite(),
                "CIL: the loss became {} in epoch {epoch}",
                step.loss.value()
            );
            let grads = step.loss.backward();
            adam.step_sets(&mut model.parameter_sets(), &grads);
            acc.add(&step.command);
            action_sum += step.action;
            steps += 1;
        }
        let mut metrics = acc.finish(epoch);
        metrics
            .extra
            .insert("action_loss".to_string(), action_sum / steps.max(1) as f64);
        epochs.push(metrics);
        ctx.progress.update(epoch as u64, p.epochs as u64);
    }
    let scores = evaluate(&model, p, data, &prepared);
    Ok(Trained {
        policy: None,
        target: Some(Box::new(model)),
        epochs,
        scores: [
            (COMMAND_ACCURACY.to_string(), scores.command_accuracy),
            (ACTION_ERROR.to_string(), scores.action_error),
        ]
        .into(),
    })
}

/// The held-out scores.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scores {
    /// Percentage of held-out samples whose `argmax C_ω` is the true command (the labels when
    /// the true commands are not known).
    pub command_accuracy: f64,
    /// Mean `‖s − s_gt‖² + λ_a‖a − a_gt‖²` with the branch switched as in training (the true
    /// command for `switch = "given"`).
    pub action_error: f64,
}

/// Score `model` on the held-out part `prepared.split..`.
pub fn evaluate(
    model: &CilModel,
    p: &CilParams,
    data: &TrainingSet<'_>,
    prepared: &Prepared,
) -> Scores {
    let truth = data.clean_labels.unwrap_or(data.samples.labels);
    let (n, d) = (data.len(), prepared.row_dim);
    let (mut correct, mut error) = (0usize, 0.0f64);
    let lambda = p.lambda_a;
    for start in (prepared.split..n).step_by(512) {
        let m = 512.min(n - start);
        let (command, branches) = model.predict(&prepared.rows[start * d..(start + m) * d], m);
        let corrected = model.corrected(&command);
        let routed = routes(p.switch, &corrected, &truth[start..start + m]);
        for i in 0..m {
            correct += usize::from(corrected[i] == truth[start + i]);
            let out = &branches[routed[i] as usize][i * 2..i * 2 + 2];
            let t = &prepared.targets[(start + i) * 2..(start + i) * 2 + 2];
            let (ds, da) = (f64::from(out[0] - t[0]), f64::from(out[1] - t[1]));
            error += ds * ds + lambda * da * da;
        }
    }
    let held = (n - prepared.split) as f64;
    Scores {
        command_accuracy: 100.0 * correct as f64 / held,
        action_error: error / held,
    }
}
