//! The correlation study (method §8; the paper's §3.2): how well does each uncertainty
//! estimator track the noise? Pre-train the target model on the clean demonstrations, then for
//! each noise entry and rate corrupt the labels and compute, per mini-batch and without any
//! further training, the mean positive loss `L_pos` (cross-entropy) and `U` of every
//! estimator. Report the three Spearman coefficients `C(U, L_pos)`, `C(U, ε)`, `C(L_pos, ε)`
//! over the pooled per-batch values (the paper's Table 1) and box plots per estimator (its
//! Figures 4–6).

pub mod figures;

use crate::recipe::{Recipe, StudySpec};
use crate::stats::spearman;
use anyhow::Context;
use rand::seq::SliceRandom;
use std::fmt::Write;
use std::path::PathBuf;
use usn_core::batch::Labelled;
use usn_core::learner::TrainContext;
use usn_core::loss::positive::per_sample;
use usn_core::loss::{ActionLoss, PositiveKind};
use usn_core::noise::{corrupt, NoiseInput};
use usn_core::obs::ObsSlice;
use usn_core::rng::{derive_seed, derived_rng};
use usn_core::uncertainty::EstimatorBatch;

/// One mini-batch of the study.
#[derive(Debug, Clone, PartialEq)]
pub struct StudyBatch {
    /// Index of the noise entry.
    pub noise: usize,
    /// The noise rate.
    pub epsilon: f64,
    /// Mean cross-entropy of the pre-trained model on the batch's noisy labels.
    pub l_pos: f64,
    /// `U` of each estimator, in `StudyResult::estimators` order.
    pub u: Vec<f64>,
}

/// Spearman coefficients of one (estimator, noise entry); `None` where undefined.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Correlations {
    /// `C(U, L_pos)`.
    pub u_loss: Option<f64>,
    /// `C(U, ε)`.
    pub u_eps: Option<f64>,
    /// `C(L_pos, ε)`.
    pub loss_eps: Option<f64>,
}

/// Everything the study measured.
#[derive(Debug, Clone, PartialEq)]
pub struct StudyResult {
    /// The recipe's name.
    pub title: String,
    /// Estimator names.
    pub estimators: Vec<String>,
    /// Noise labels and their rates.
    pub noise: Vec<(String, Vec<f64>)>,
    /// Every batch.
    pub batches: Vec<StudyBatch>,
    /// `correlations[e][n]` for estimator `e` and noise entry `n`.
    pub correlations: Vec<Vec<Correlations>>,
    /// Batch size.
    pub batch_size: usize,
}

/// Run the study of `recipe` (it must have a `[study]` section), its network arithmetic in
/// the recipe's mode (`experiment.arithmetic`).
/// (The demonstrations, and an expert trained for them, in native arithmetic, as cached.)
pub fn run(recipe: &Recipe) -> anyhow::Result<StudyResult> {
    let spec = recipe.study.as_ref().with_context(|| {
        format!(
            "{}: the recipe has no [study] section",
            recipe.file.display()
        )
    })?;
    let (demos, _) = crate::runner::demonstrations(recipe)?;
    usn_core::nn::with_arithmetic(recipe.arithmetic, || study_on(recipe, spec, &demos))
}

/// The study of `spec` on `demos`.
fn study_on(
    recipe: &Recipe,
    spec: &StudySpec,
    demos: &usn_core::demos::Demonstrations,
) -> anyhow::Result<StudyResult> {
    let (d, k) = (demos.meta.state_dim, demos.meta.num_actions);
    let clean = demos.training_set(&demos.actions, None);
    let method = &recipe.methods[spec.method];
    let ce = ActionLoss::Positive(PositiveKind::Ce);
    let ctx = TrainContext {
        env: method
            .learner
            .needs()
            .environment
            .then(|| recipe.env.as_ref().map(|e| &e.builder))
            .flatten(),
        ..TrainContext::new(
            &clean,
            &ce,
            derive_seed(recipe.master_seed, &["study", "pretrain"]),
        )
    };
    // As `usn run` trains (network arithmetic with subnormals flushed).
    let model = usn_core::nn::with_subnormals_flushed(|| method.learner.train(&ctx))
        .and_then(|t| {
            t.target.with_context(|| {
                format!(
                    "learner `{}` returned no target model to study",
                    method.learner_name
                )
            })
        })
        .with_context(|| format!("pre-training the target model of method `{}`", method.name))?;
    // One fixed partition into batches, shared by every noise setting.
    let mut order: Vec<usize> = (0..demos.len()).collect();
    order.shuffle(&mut derived_rng(recipe.master_seed, &["study", "batches"]));
    let mut batches = Vec::new();
    let (mut states, mut labels) = (Vec::new(), Vec::new());
    for (ni, noise) in recipe.noise.iter().enumerate() {
        for &eps in &noise.rates {
            let input = NoiseInput {
                samples: Labelled {
                    states: demos.states.view(),
                    labels: &demos.actions,
                    num_classes: k,
                },
                epsilon: eps,
                seed: derive_seed(
                    recipe.master_seed,
                    &["study", "noise", &noise.label, &eps.to_string()],
                ),
            };
            let (noisy, _) = corrupt(noise.model.as_ref(), &input)?;
            for chunk in order.chunks_exact(spec.batch_size) {
                demos.states.view().gather(chunk, &mut states);
                labels.clear();
                labels.extend(chunk.iter().map(|&i| noisy[i]));
                let probs = model.probs(&states, chunk.len());
                let l_pos = per_sample(model.as_ref(), &states, &labels, PositiveKind::Ce)
                    .iter()
                    .sum::<f64>()
                    / chunk.len() as f64;
                let eb = EstimatorBatch {
                    samples: Labelled {
                        states: ObsSlice::f32(&states, d),
                        labels: &labels,
                        num_classes: k,
                    },
                    probs: &probs,
                };
                let u = spec
                    .estimators
                    .iter()
                    .map(|(_, e)| e.estimate(&eb, model.as_ref()))
                    .collect();
                batches.push(StudyBatch {
                    noise: ni,
                    epsilon: eps,
                    l_pos,
                    u,
                });
            }
        }
    }
    anyhow::ensure!(
        !batches.is_empty(),
        "the study has no batch: {} demonstrations, batch size {}",
        demos.len(),
        spec.batch_size
    );
    let correlations = (0..spec.estimators.len())
        .map(|e| {
            (0..recipe.noise.len())
                .map(|ni| {
                    let mine: Vec<&StudyBatch> = batches.iter().filter(|b| b.noise == ni).collect();
                    let u: Vec<f64> = mine.iter().map(|b| b.u[e]).collect();
                    let l: Vec<f64> = mine.iter().map(|b| b.l_pos).collect();
                    let eps: Vec<f64> = mine.iter().map(|b| b.epsilon).collect();
                    Correlations {
                        u_loss: spearman::rho(&u, &l),
                        u_eps: spearman::rho(&u, &eps),
                        loss_eps: spearman::rho(&l, &eps),
                    }
                })
                .collect()
        })
        .collect();
    Ok(StudyResult {
        title: recipe.name.clone(),
        estimators: spec.estimators.iter().map(|(n, _)| n.clone()).collect(),
        noise: recipe
            .noise
            .iter()
            .map(|n| (n.label.clone(), n.rates.clone()))
            .collect(),
        batches,
        correlations,
        batch_size: spec.batch_size,
    })
}

fn coef(c: Option<f64>) -> String {
    c.map_or_else(|| "—".to_string(), |v| format!("{v:.3}"))
}

/// The Markdown report: the coefficients table in the layout of the paper's Table 1.
pub fn markdown(r: &StudyResult) -> String {
    let mut s = format!("# {} — correlation study (method §8)\n\n", r.title);
    let per_noise = r.batches.len() / r.noise.len().max(1);
    let _ = writeln!(
        s,
        "Spearman rank correlations over the pooled per-batch values ({per_noise} batches of {} per noise entry): `C(U, L_pos)`, `C(U, ε)`, `C(L_pos, ε)`. `L_pos` is the pre-trained target model's mean cross-entropy on the noisy labels.\n",
        r.batch_size
    );
    let _ = write!(s, "| estimator |");
    for (label, _) in &r.noise {
        let _ = write!(
            s,
            " {label}: C(U, L_pos) | {label}: C(U, ε) | {label}: C(L_pos, ε) |"
        );
    }
    let _ = write!(s, "\n|---|");
    r.noise.iter().for_each(|_| s.push_str("---|---|---|"));
    s.push('\n');
    for (e, name) in r.estimators.iter().enumerate() {
        let _ = write!(s, "| {name} |");
        for c in &r.correlations[e] {
            let _ = write!(
                s,
                " {} | {} | {} |",
                coef(c.u_loss),
                coef(c.u_eps),
                coef(c.loss_eps)
            );
        }
        s.push('\n');
    }
    s.push('\n');
    s
}

/// One CSV row per batch: noise, ε, L_pos and every estimator's U.
pub fn csv(r: &StudyResult) -> String {
    let mut s = format!(
        "noise,epsilon,l_pos,{}\n",
        r.estimators
            .iter()
            .map(|e| format!("u_{e}"))
            .collect::<Vec<_>>()
            .join(",")
    );
    for b in &r.batches {
        let _ = writeln!(
            s,
            "{},{},{},{}",
            r.noise[b.noise].0,
            b.epsilon,
            b.l_pos,
            b.u.iter()
                .map(|u| u.to_string())
                .collect::<Vec<_>>()
                .join(",")
        );
    }
    s
}

/// Write `study.md`, `study.csv` and `figures/study_<estimator>.svg` under
/// `<output>/study/`; returns the folder.
pub fn write(recipe: &Recipe, r: &StudyResult) -> anyhow::Result<PathBuf> {
    let dir = recipe.output.join("study");
    let fig_dir = dir.join("figures");
    std::fs::create_dir_all(&fig_dir).with_context(|| format!("creating {}", fig_dir.display()))?;
    let mut md = markdown(r);
    for (e, name) in r.estimators.iter().enumerate() {
        let file = fig_dir.join(format!("study_{}.svg", crate::plot::slug(name)));
        figures::estimator_figure(&file, r, e)?;
        let _ = writeln!(
            md,
            "![{name}](figures/{})\n",
            file.file_name().expect("file").to_string_lossy()
        );
    }
    crate::files::write_atomic(&dir.join("study.md"), &md)?;
    crate::files::write_atomic(&dir.join("study.csv"), csv(r))?;
    Ok(dir)
}
