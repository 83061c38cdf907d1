//! One trial: corrupt the demonstrations with (noise, ε), train one method with one seed,
//! evaluate the policy. Every generator is derived from the recipe's master seed and the
//! trial's coordinates, so a trial's result does not depend on when or where it runs.

use crate::recipe::{Recipe, TrainLabels};
use crate::record::{Status, TrialRecord};
use anyhow::Context;
use sha2::{Digest, Sha256};
use usn_core::batch::Labelled;
use usn_core::demos::Demonstrations;
use usn_core::eval::{evaluate_with, mean_std, EvalPolicy};
use usn_core::learner::{Progress, TrainContext, RETURN};
use usn_core::nn::{with_arithmetic, with_subnormals_flushed, Arithmetic};
use usn_core::noise::diagnostics::ArgmaxCorrupted;
use usn_core::noise::{corrupt_with, NoiseInput, NoiseReport, Transitions};
use usn_core::rng::derive_seed;

/// Bump when a change makes old records incomparable with new ones.
///
/// 3: learners train with subnormal floats flushed to zero (`nn::with_subnormals_flushed`),
/// which changes a trial's numbers wherever its training met a subnormal.
const TRIAL_FORMAT: u32 = 3;

/// The coordinates of one trial in a recipe.
#[derive(Debug, Clone, PartialEq)]
pub struct Trial {
    /// Index into `recipe.noise`.
    pub noise: usize,
    /// The noise rate.
    pub epsilon: f64,
    /// Index into `recipe.methods`.
    pub method: usize,
    /// The trial seed.
    pub seed: u64,
    /// Hash of everything that determines the result.
    pub key: String,
}

/// Every trial of a recipe, in recipe order (noise × ε × method × seed).
pub fn expand(recipe: &Recipe) -> Vec<Trial> {
    let mut out = Vec::with_capacity(recipe.trial_count());
    for (ni, noise) in recipe.noise.iter().enumerate() {
        for &epsilon in &noise.rates {
            for mi in 0..recipe.methods.len() {
                for &seed in &recipe.seeds {
                    let mut t = Trial {
                        noise: ni,
                        epsilon,
                        method: mi,
                        seed,
                        key: String::new(),
                    };
                    t.key = key(recipe, &t);
                    out.push(t);
                }
            }
        }
    }
    out
}

fn key(recipe: &Recipe, t: &Trial) -> String {
    let noise = &recipe.noise[t.noise];
    let mut noise_description =
        serde_json::json!({ "label": noise.label, "kind": noise.kind, "params": noise.params });
    let fingerprint = noise.model.fingerprint();
    if !fingerprint.is_empty() {
        noise_description["fingerprint"] = fingerprint.into();
    }
    let mut description = serde_json::json!({
        "format": TRIAL_FORMAT,
        "master_seed": recipe.master_seed,
        "demos": recipe.demos_description(),
        "noise": noise_description,
        "epsilon": t.epsilon,
        "method": { "name": recipe.methods[t.method].name, "config": recipe.methods[t.method].description },
        "eval_seeds": recipe.eval_seeds,
        "seed": t.seed,
    });
    // Added only when not the default, so that greedy trials keep the keys they had.
    if recipe.eval_policy != EvalPolicy::Greedy {
        description["eval_policy"] = serde_json::to_value(recipe.eval_policy).expect("an enum");
    }
    if recipe.metric != RETURN {
        description["metric"] = recipe.metric.clone().into();
    }
    // Likewise: native-arithmetic trials keep the keys they had when native was the default;
    // portable ones (the default now) are other trials.
    if recipe.arithmetic != Arithmetic::Native {
        description["arithmetic"] = recipe.arithmetic.name().into();
    }
    let digest = Sha256::digest(description.to_string().as_bytes());
    digest.iter().take(12).map(|b| format!("{b:02x}")).collect()
}

/// Give every record of one of `trials` (the recipe's, [`expand`]) the coordinates the recipe
/// gives that trial now: its noise entry's label and position, its method's name, position
/// and loss, its rate, seed and the recipe's name. A record's identity is its key; what it
/// says of its position is only what the recipe said when it was written, so records from
/// before a reordering of `[[noise]]` or `[[methods]]`, or with a hand-edited `method`, are
/// reported where the recipe puts their trial. Records of other trials are left as they are.
pub fn restamp(recipe: &Recipe, trials: &[Trial], records: &mut [TrialRecord]) {
    let by_key: std::collections::HashMap<&str, &Trial> =
        trials.iter().map(|t| (t.key.as_str(), t)).collect();
    for r in records {
        let Some(t) = by_key.get(r.key.as_str()) else {
            continue;
        };
        let method = &recipe.methods[t.method];
        r.experiment.clone_from(&recipe.name);
        r.noise.clone_from(&recipe.noise[t.noise].label);
        r.noise_index = t.noise;
        r.epsilon = t.epsilon;
        r.method.clone_from(&method.name);
        r.method_index = t.method;
        r.loss = method.loss_kind.name().to_string();
        r.labels = reference_labels(method);
        r.seed = t.seed;
    }
}

/// What a record says of the labels `method` trains on: the reference's name, or nothing for
/// the noisy labels.
fn reference_labels(method: &crate::recipe::MethodSpec) -> Option<String> {
    method
        .labels
        .is_reference()
        .then(|| method.labels.name().to_string())
}

/// The seed of the noise instance of a trial: shared by every method at the same
/// (noise, ε, seed), so methods are compared on the same noisy labels.
pub fn noise_seed(recipe: &Recipe, t: &Trial) -> u64 {
    derive_seed(
        recipe.master_seed,
        &[
            "noise",
            &recipe.noise[t.noise].label,
            &t.epsilon.to_string(),
            &t.seed.to_string(),
        ],
    )
}

/// The seed of the learner in a trial.
pub fn train_seed(recipe: &Recipe, t: &Trial) -> u64 {
    let method = &recipe.methods[t.method].name;
    derive_seed(
        recipe.master_seed,
        &[
            "train",
            &recipe.noise[t.noise].label,
            &t.epsilon.to_string(),
            method,
            &t.seed.to_string(),
        ],
    )
}

/// Run one trial to a record (a failure becomes a `failed` record, not an error); the
/// learner reports its progress to `progress`.
pub fn run(
    recipe: &Recipe,
    demos: &Demonstrations,
    t: &Trial,
    progress: &dyn Progress,
) -> TrialRecord {
    let start = std::time::Instant::now();
    let mut record = TrialRecord {
        key: t.key.clone(),
        experiment: recipe.name.clone(),
        noise: recipe.noise[t.noise].label.clone(),
        noise_index: t.noise,
        epsilon: t.epsilon,
        method: recipe.methods[t.method].name.clone(),
        method_index: t.method,
        loss: recipe.methods[t.method].loss_kind.name().to_string(),
        labels: reference_labels(&recipe.methods[t.method]),
        seed: t.seed,
        status: Status::Ok,
        error: None,
        flip_rate: 0.0,
        noise_counts: Vec::new(),
        argmax_corrupted: None,
        argmax_corrupted_se: None,
        return_mean: 0.0,
        return_std: 0.0,
        returns: Vec::new(),
        metric: recipe.metric.clone(),
        score: None,
        scores: Default::default(),
        epochs: Vec::new(),
        seconds: 0.0,
    };
    if let Err(e) = train_and_evaluate(recipe, demos, t, progress, &mut record) {
        record.status = Status::Failed;
        record.error = Some(format!("{e:#}"));
    }
    record.seconds = start.elapsed().as_secs_f64();
    record
}

/// The noisy labels of trial `t`: the demonstrations' labels corrupted by its noise entry at
/// its ε with its [`noise_seed`] — exactly what its learner trains on, and the same for every
/// method at the same (noise, ε, seed) (`usn demos export` writes them). Only `t.noise`,
/// `t.epsilon` and `t.seed` matter.
pub fn noisy_labels(
    recipe: &Recipe,
    demos: &Demonstrations,
    t: &Trial,
) -> anyhow::Result<(Vec<u32>, NoiseReport)> {
    // Noise models that train a network (inverse dynamics) compute in the recipe's arithmetic.
    with_arithmetic(recipe.arithmetic, || noisy_labels_in_mode(recipe, demos, t))
}

/// What trial `t`'s noise model is given: the demonstrations' states and clean labels, its ε
/// and its [`noise_seed`].
fn noise_input<'a>(recipe: &Recipe, demos: &'a Demonstrations, t: &Trial) -> NoiseInput<'a> {
    NoiseInput {
        samples: Labelled {
            states: demos.states.view(),
            labels: &demos.actions,
            num_classes: demos.meta.num_actions,
        },
        epsilon: t.epsilon,
        seed: noise_seed(recipe, t),
    }
}

/// The argmax-corrupted samples of trial `t`'s noise instance (method §9): exact for the
/// built-in models, estimated from draws for a plugin; `None` for a model that reads
/// transitions.
pub fn argmax_corrupted(
    recipe: &Recipe,
    demos: &Demonstrations,
    t: &Trial,
) -> anyhow::Result<Option<ArgmaxCorrupted>> {
    let noise = &recipe.noise[t.noise];
    let input = noise_input(recipe, demos, t);
    with_arithmetic(recipe.arithmetic, || {
        usn_core::noise::diagnostics::argmax_corrupted(noise.model.as_ref(), &input)
    })
    .map_err(|e| {
        e.context(format!(
            "noise `{}` at ε = {}: argmax-corrupted share",
            noise.label, t.epsilon
        ))
    })
}

fn noisy_labels_in_mode(
    recipe: &Recipe,
    demos: &Demonstrations,
    t: &Trial,
) -> anyhow::Result<(Vec<u32>, NoiseReport)> {
    let noise = &recipe.noise[t.noise];
    let input = noise_input(recipe, demos, t);
    let transitions = (!demos.next_states.is_empty()
        && demos.next_states.len() == demos.states.len())
    .then(|| Transitions {
        next_states: demos.next_view(),
        state_shape: &demos.meta.state_shape,
    });
    corrupt_with(noise.model.as_ref(), &input, transitions.as_ref())
        .map_err(|e| e.context(format!("noise `{}` at ε = {}", noise.label, t.epsilon)))
}

/// Corrupt the labels, train the method, evaluate its policy (when it has one) and fill the
/// record's results.
fn train_and_evaluate(
    recipe: &Recipe,
    demos: &Demonstrations,
    t: &Trial,
    progress: &dyn Progress,
    record: &mut TrialRecord,
) -> anyhow::Result<()> {
    let (noisy, report) = noisy_labels(recipe, demos, t)?;
    // The cell's noise, whichever labels the method trains on.
    record.flip_rate = report.flip_rate;
    record.noise_counts = report.counts;
    if let Some(a) = argmax_corrupted(recipe, demos, t)? {
        record.argmax_corrupted = Some(a.share);
        record.argmax_corrupted_se = a.standard_error;
    }
    let method = &recipe.methods[t.method];
    let kept: Demonstrations;
    let set = match method.labels {
        TrainLabels::Noisy => demos.training_set(&noisy, Some(&demos.actions)),
        TrainLabels::Clean => demos.training_set(&demos.actions, Some(&demos.actions)),
        TrainLabels::OracleDrop => {
            let rows: Vec<usize> = (0..demos.len())
                .filter(|&i| noisy[i] == demos.actions[i])
                .collect();
            kept = demos.select(&rows);
            kept.training_set(&kept.actions, Some(&kept.actions))
        }
    };
    // Forward correction with the noise model's own T takes it at this trial's ε (method
    // §10); every other loss is the method's as it is.
    let loss = method.loss.with_noise_model(
        recipe.noise[t.noise].model.as_ref(),
        t.epsilon,
        demos.meta.num_actions,
    )?;
    let ctx = TrainContext {
        data: &set,
        loss: &loss,
        seed: train_seed(recipe, t),
        env: method
            .learner
            .needs()
            .environment
            .then(|| recipe.env.as_ref().map(|e| &e.builder))
            .flatten(),
        progress,
    };
    // Network arithmetic flushes subnormals (see `usn_core::nn::with_subnormals_flushed`);
    // the environment, noise and evaluation keep IEEE arithmetic. Training and the policy's
    // evaluation compute in the recipe's arithmetic (`usn_core::nn::Arithmetic`).
    let arithmetic = recipe.arithmetic;
    let trained = with_arithmetic(arithmetic, || {
        with_subnormals_flushed(|| method.learner.train(&ctx))
    })?;
    record.epochs = trained.epochs;
    record.scores = trained.scores;
    // A recipe without an environment (a dataset, scored by a metric of the learners' own)
    // evaluates no policy; validation made sure its metric is not `return`.
    if let (Some(mut policy), Some(env)) = (trained.policy, &recipe.env) {
        let mut env = env.build()?;
        record.returns = with_arithmetic(arithmetic, || {
            evaluate_with(
                env.as_mut(),
                policy.as_mut(),
                &recipe.eval_seeds,
                recipe.eval_policy,
                // Shared by every method at the same (noise, ε, seed), like the noisy labels.
                derive_seed(noise_seed(recipe, t), &["evaluation"]),
            )
        })?;
        (record.return_mean, record.return_std) = mean_std(&record.returns);
        record.scores.insert(RETURN.to_string(), record.return_mean);
    }
    let score = record.scores.get(&recipe.metric).copied();
    record.score = Some(score.with_context(|| {
        format!(
            "method `{}` reported no `{}` score (it reported {:?})",
            method.name,
            recipe.metric,
            record.scores.keys().collect::<Vec<_>>()
        )
    })?);
    Ok(())
}
