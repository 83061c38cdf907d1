//! The noisy-label baseline losses (method §10) end to end: the one-state check (the one
//! `tests/learning.rs` runs for USN) against each loss's closed-form optimum, their recipe keys
//! refused or range-checked at validation, and methods without them keeping their trial keys.

// Index loops over the K entries of a distribution read as the formulas do.
#![allow(clippy::needless_range_loop)]

mod common;

use common::{small_recipe, write_recipe};
use usn_bc::BcParams;
use usn_core::batch::Labelled;
use usn_core::learner::{Learner, TrainContext, TrainingSet};
use usn_core::loss::{
    ActionLoss, BaselineLoss, Bootstrap, Forward, LabelSmoothing, PositiveKind, Sce, Transition,
};
use usn_core::noise::{corrupt, NoiseInput, NoiseModel, PairFlip, Symmetric};
use usn_core::obs::ObsSlice;
use usn_experiment::recipe::Recipe;

/// The actions of the one-state data.
const K: usize = 4;

/// The one-state data of `tests/learning.rs`: 4 000 copies of one state whose expert action is
/// 0 among 4, corrupted by `noise` at `epsilon` (seed 3).
struct OneState {
    states: Vec<f32>,
    clean: Vec<u32>,
    noisy: Vec<u32>,
    /// The realised label frequencies `r_j = P̂(ã = j)`.
    r: [f64; K],
}

impl OneState {
    fn new(noise: &dyn NoiseModel, epsilon: f64) -> Self {
        let n = 4000;
        let states: Vec<f32> = [1.0f32, -0.5].repeat(n);
        let clean = vec![0u32; n];
        let (noisy, _) = corrupt(
            noise,
            &NoiseInput {
                samples: Labelled {
                    states: ObsSlice::f32(&states, 2),
                    labels: &clean,
                    num_classes: K,
                },
                epsilon,
                seed: 3,
            },
        )
        .unwrap();
        let mut r = [0.0; K];
        for &a in &noisy {
            r[a as usize] += 1.0 / n as f64;
        }
        Self {
            states,
            clean,
            noisy,
            r,
        }
    }

    fn set(&self) -> TrainingSet<'_> {
        TrainingSet::labelled(&self.states, &[2], K, &self.noisy, Some(&self.clean))
    }

    /// π(· | s) after training BC with `loss`. Full-batch (one step per epoch on all 4 000
    /// samples), so that each step follows the gradient of the expected loss under the
    /// realised label frequencies `r` exactly, and the optimum below is where it converges
    /// (mini-batches of 64 would leave it jittering by more than the 0.01 checked).
    fn train(&self, loss: &ActionLoss) -> Vec<f32> {
        let learner = BcParams {
            epochs: 1500,
            batch_size: 4000,
            lr: 0.02,
            hidden: Some(vec![8]),
            ..BcParams::default()
        }
        .check()
        .unwrap();
        let trained = learner
            .train(&TrainContext::new(&self.set(), loss, 5))
            .unwrap();
        trained.target.unwrap().probs(&[1.0, -0.5], 1)
    }
}

/// The closed-form optimum (or, for bootstrapping, fixed point) of each loss on one state
/// whose labels have frequencies `r`: the `p` on the simplex that minimises the expected loss
/// `E_r[ℓ(p, ã)]`.
///
/// - **CE**: `p = r`.
/// - **Soft bootstrapping** (target held fixed): the gradient is `β·(p − q)`, whose
///   expectation `β·(p − r)` vanishes at `p = r`.
/// - **Hard bootstrapping**: the expected gradient `p − β r − (1 − β) e_m` (`m = argmax p`)
///   vanishes at `p = β r + (1 − β) e_m`, a fixed point only if `m` is then still the argmax.
///   Under pair-flip noise `m = 0` and `m = 1` are both fixed points; which one training reaches
///   depends on the initial argmax, so the check takes `m` from the trained model and asserts
///   the fixed point is self-consistent.
/// - **Label smoothing**: `−Σ_k ((1 − ε_ls) r_k + ε_ls/K) ln p_k` is minimal at
///   `p = (1 − ε_ls) r + ε_ls/K`.
/// - **SCE** (`α·CE + β·(−A)(1 − p_ã)`): the Lagrangian of
///   `−α Σ r_k ln p_k − (−A)β Σ r_k p_k` on the simplex gives `α r_k / p_k + (−A)β r_k = λ`, so
///   `p_k = α r_k / (λ − (−A)β r_k)` (0 where `r_k = 0`), `λ > (−A)β·max r` the root of
///   `Σ p_k = 1` (the sum falls from ∞ to 0 on that interval: bisection).
/// - **Forward correction** with `T = c·I + d·J` (symmetric: `d = ε/(K − 1)`,
///   `c = 1 − ε − d`, `J` all ones, so `Tᵀp = c p + d·1`): minimise `−Σ r_j ln(c p_j + d)`;
///   KKT gives `c r_j/(c p_j + d) = μ` where `p_j > 0`, so `p_j = max(r_j/μ − d/c, 0)`, `μ`
///   set by `Σ p_j = 1` (water-filling: the active set is the largest `r_j`).
/// - **Forward correction**, pair-flip (`(Tᵀp)_j = (1 − ε) p_j + ε p_{j−1}`, labels only 0 and 1,
///   `r = (1 − ε̂, ε̂, 0, 0)`): at `p = e_0`, `Tᵀp = (1 − ε, ε, 0, 0)`; the partial derivatives
///   of the expected loss in `p_i` are `−1` (i = 0), `−ε̂(1 − ε)/ε` (i = 1), 0 (i = 2) and
///   `−(1 − ε̂)ε/(1 − ε)` (i = 3), so `e_0` is the optimum (its derivative is the smallest) when
///   `ε̂(1 − ε) ≤ ε` and `(1 − ε̂)ε ≤ 1 − ε`, which the check asserts: `π(true) → 1`, at
///   ε = 0.45 and at ε = 0.55 alike, where CE's `p = r` has its argmax on action 1.
#[derive(Debug, Clone, Copy)]
enum Optimum {
    Ce,
    SoftBootstrap,
    HardBootstrap { beta: f64 },
    LabelSmoothing { smoothing: f64 },
    Sce { alpha: f64, beta: f64, clip: f64 },
    ForwardSymmetric { epsilon: f64 },
    ForwardPairFlip { epsilon: f64 },
}

impl Optimum {
    /// The optimal `p`; `m` is the trained model's argmax (hard bootstrapping's fixed point).
    fn p(self, r: &[f64; K], m: usize) -> [f64; K] {
        let mut p = [0.0; K];
        match self {
            Self::Ce | Self::SoftBootstrap => p = *r,
            Self::HardBootstrap { beta } => {
                for k in 0..K {
                    p[k] = beta * r[k] + if k == m { 1.0 - beta } else { 0.0 };
                }
            }
            Self::LabelSmoothing { smoothing } => {
                for k in 0..K {
                    p[k] = (1.0 - smoothing) * r[k] + smoothing / K as f64;
                }
            }
            Self::Sce { alpha, beta, clip } => {
                let w = -clip * beta;
                let at = |lambda: f64| -> [f64; K] {
                    let mut p = [0.0; K];
                    for k in 0..K {
                        if r[k] > 0.0 {
                            p[k] = alpha * r[k] / (lambda - w * r[k]);
                        }
                    }
                    p
                };
                let max_r = r.iter().copied().fold(0.0, f64::max);
                let (mut lo, mut hi) = (w * max_r, w * max_r + alpha + 1.0);
                assert!(at(hi).iter().sum::<f64>() < 1.0);
                for _ in 0..200 {
                    let mid = 0.5 * (lo + hi);
                    if at(mid).iter().sum::<f64>() > 1.0 {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                p = at(0.5 * (lo + hi));
            }
            Self::ForwardSymmetric { epsilon } => {
                let d = epsilon / (K - 1) as f64;
                let c = 1.0 - epsilon - d;
                assert!(c > 0.0);
                let mut order: Vec<usize> = (0..K).collect();
                order.sort_by(|&a, &b| r[b].total_cmp(&r[a]));
                // The largest active set whose smallest member stays positive.
                for s in (1..=K).rev() {
                    let active = &order[..s];
                    let inv_mu =
                        (1.0 + s as f64 * d / c) / active.iter().map(|&j| r[j]).sum::<f64>();
                    if r[order[s - 1]] * inv_mu - d / c > 0.0 {
                        p = [0.0; K];
                        for &j in active {
                            p[j] = r[j] * inv_mu - d / c;
                        }
                        break;
                    }
                }
            }
            Self::ForwardPairFlip { epsilon } => {
                let flipped = r[1];
                assert!(r[2] == 0.0 && r[3] == 0.0);
                assert!(flipped * (1.0 - epsilon) <= epsilon);
                assert!((1.0 - flipped) * epsilon <= 1.0 - epsilon);
                p[0] = 1.0;
            }
        }
        assert!(
            (p.iter().sum::<f64>() - 1.0).abs() < 1e-9,
            "{self:?}: {p:?}"
        );
        p
    }
}

fn argmax(p: &[f32]) -> usize {
    (0..p.len()).fold(0, |m, k| if p[k] > p[m] { k } else { m })
}

/// Every new loss on the one-state data at symmetric ε = 0.4 and pair-flip ε = 0.45 (and
/// pair-flip ε = 0.55, where CE's argmax is the wrong action): the trained π(true) is within
/// 0.01 of the loss's closed-form optimum ([`Optimum`]), with the realised label
/// frequencies. Forward correction with the noise model's own `T` puts π(true) near 1 in every
/// case, and at ε = 0.55 puts the argmax back on the true action, where CE does not.
#[test]
fn every_baseline_reaches_its_closed_form_optimum_on_one_state() {
    let sce = Sce::default();
    let hard = Bootstrap::hard();
    let smoothing = LabelSmoothing::default().smoothing;
    let forward = ActionLoss::Baseline(BaselineLoss::Forward(Forward {
        transition: Transition::NoiseModel,
    }));
    let mut failures = Vec::new();
    for (noise, epsilon) in [
        (&Symmetric as &dyn NoiseModel, 0.4),
        (&PairFlip, 0.45),
        (&PairFlip, 0.55),
    ] {
        let one = OneState::new(noise, epsilon);
        let forward_optimum = if noise.name() == "symmetric" {
            Optimum::ForwardSymmetric { epsilon }
        } else {
            Optimum::ForwardPairFlip { epsilon }
        };
        let cases: Vec<(&str, ActionLoss, Optimum)> = vec![
            ("ce", ActionLoss::Positive(PositiveKind::Ce), Optimum::Ce),
            (
                "sce",
                ActionLoss::Baseline(BaselineLoss::Sce(sce)),
                Optimum::Sce {
                    alpha: sce.alpha,
                    beta: sce.beta,
                    clip: sce.clip,
                },
            ),
            (
                "bootstrap soft",
                ActionLoss::Baseline(BaselineLoss::Bootstrap(Bootstrap::soft())),
                Optimum::SoftBootstrap,
            ),
            (
                "bootstrap hard",
                ActionLoss::Baseline(BaselineLoss::Bootstrap(hard)),
                Optimum::HardBootstrap { beta: hard.beta },
            ),
            (
                "label-smoothing",
                ActionLoss::Baseline(BaselineLoss::LabelSmoothing(LabelSmoothing { smoothing })),
                Optimum::LabelSmoothing { smoothing },
            ),
            (
                "forward",
                forward.with_noise_model(noise, epsilon, K).unwrap(),
                forward_optimum,
            ),
        ];
        for (name, loss, optimum) in cases {
            let p = one.train(&loss);
            let m = argmax(&p);
            let want = optimum.p(&one.r, m);
            let ok = (f64::from(p[0]) - want[0]).abs() < 0.01;
            eprintln!(
                "{} ε = {epsilon}: {name:<16} π(true) = {:.4}, optimum {:.4}, argmax {m}{}",
                noise.name(),
                p[0],
                want[0],
                if ok { "" } else { "  ← off" }
            );
            if let Optimum::HardBootstrap { .. } = optimum {
                // The fixed point is one: its argmax is the model's.
                let fixed = want
                    .iter()
                    .enumerate()
                    .fold(0, |a, (k, &x)| if x > want[a] { k } else { a });
                assert_eq!(
                    fixed, m,
                    "hard bootstrapping: {want:?} vs the model's {p:?}"
                );
            }
            if !ok {
                failures.push(format!(
                    "{} ε = {epsilon} {name}: {p:?} vs {want:?}",
                    noise.name()
                ));
            }
            if name == "forward" {
                assert_eq!(m, 0, "forward correction's argmax: {p:?}");
            }
            if name == "ce" && epsilon > 0.5 {
                assert_eq!(m, 1, "CE under pair-flip ε = {epsilon}: {p:?}");
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// A `[[methods]]` entry of the small recipe replaced by `method` (the text after `loss =`).
fn recipe_with(dir: &std::path::Path, method: &str) -> String {
    let text = small_recipe(dir, "");
    let from = "loss = \"usn\"\nestimator = \"entropy\"";
    assert!(text.contains(from), "test bug: the small recipe changed");
    text.replacen(from, method, 1)
}

fn error_of(method: &str) -> String {
    let dir = tempfile::tempdir().unwrap();
    let path = write_recipe(dir.path(), &recipe_with(dir.path(), method));
    match Recipe::load(&path, &usn::registry()) {
        Ok(_) => panic!("`{method}` was accepted"),
        Err(e) => format!("{e:#}"),
    }
}

fn accepted(method: &str) -> Recipe {
    let dir = tempfile::tempdir().unwrap();
    // Without the state-dependent noise entry (forward correction refuses it).
    let text = recipe_with(dir.path(), method).replacen(
        "[[noise]]\nkind = \"state-dependent\"\nrates = [0.1, 0.4]\n",
        "[[noise]]\nkind = \"pair-flip\"\nrates = [0.1, 0.4]\n",
        1,
    );
    let path = write_recipe(dir.path(), &text);
    Recipe::load(&path, &usn::registry()).unwrap_or_else(|e| panic!("{method}: {e:#}"))
}

/// Each new key is range-checked with the file, line, key and what was expected; a key given
/// to a loss that does not take it is refused naming the losses that do.
#[test]
fn baseline_keys_are_range_checked_naming_file_line_and_key() {
    let cases = [
        ("loss = \"sce\"\nalpha = -0.5", "`methods[1].alpha`: expected SCE's α ≥ 0 (finite), got -0.5"),
        ("loss = \"sce\"\nbeta = nan", "`methods[1].beta`: expected SCE's β ≥ 0 (finite), got NaN"),
        ("loss = \"sce\"\nclip = 0.0", "`methods[1].clip`: expected SCE's clip A < 0 (finite)"),
        ("loss = \"sce\"\nalpha = 0.0\nbeta = 0.0", "`methods[1].alpha`: expected α + β > 0"),
        ("loss = \"bootstrap\"\nmode = \"medium\"", "`methods[1].mode`: unknown bootstrapping mode `medium`; expected `soft` or `hard`"),
        ("loss = \"bootstrap\"\nbeta = 1.5", "`methods[1].beta`: expected bootstrapping's β (the label's weight in the target) in [0, 1], got 1.5"),
        ("loss = \"label-smoothing\"\nsmoothing = 1.0", "`methods[1].smoothing`: expected the label smoothing ε_ls in [0, 1), got 1"),
        ("loss = \"forward\"\ntransition = \"guess\"", "`methods[1].transition`: unknown transition matrix source `guess`"),
        ("loss = \"forward\"\ntransition = \"anchors\"\nanchor_epochs = 0", "`methods[1].anchor_epochs`: expected `anchor_epochs` in 1..=100000, got 0"),
        ("loss = \"forward\"\nanchor_epochs = 3", "`methods[1].anchor_epochs`: `anchor_epochs` applies only to `transition = \"anchors\"`"),
        ("loss = \"sce\"\nanchor_epochs = 3", "`anchor_epochs` applies only to `loss = \"forward\"`"),
        ("loss = \"ce\"\nbeta = 0.5", "`methods[1].beta`: `beta` applies only to `loss = \"sce\"` or `loss = \"bootstrap\"`, this method has `loss = \"ce\"`"),
        ("loss = \"sce\"\nsmoothing = 0.1", "`smoothing` applies only to `loss = \"label-smoothing\"`, this method has `loss = \"sce\"`"),
        ("loss = \"gce\"\nalpha = 0.1", "`alpha` applies only to `loss = \"usn\"` or `loss = \"sce\"`, this method has `loss = \"gce\"`"),
        ("loss = \"bootstrap\"\nclip = -4.0", "`clip` applies only to `loss = \"sce\"`"),
        ("loss = \"usn\"\nmode = \"hard\"", "`mode` applies only to `loss = \"bootstrap\"`"),
        ("loss = \"label-smoothing\"\ntransition = \"noise-model\"", "`transition` applies only to `loss = \"forward\"`"),
        ("loss = \"sse\"", "unknown loss `sse`; expected `ce`, `gce`, `usn`, `sce`, `bootstrap`, `label-smoothing` or `forward`"),
    ];
    for (method, want) in cases {
        let e = error_of(method);
        assert!(e.contains("recipe.toml:"), "{e}");
        assert!(e.contains(want), "{method}:\n{e}\nwanted: {want}");
    }
    // The line is the key's own.
    let dir = tempfile::tempdir().unwrap();
    let text = recipe_with(dir.path(), "loss = \"sce\"\nclip = 3.0");
    let line = text.lines().position(|l| l == "clip = 3.0").unwrap() + 1;
    let e = error_of("loss = \"sce\"\nclip = 3.0");
    assert!(
        e.contains(&format!("recipe.toml:{line}: `methods[1].clip`")),
        "{e}"
    );
}

/// Forward correction with the noise model's `T` is refused, before any work, for a noise
/// model that has none (state-dependent noise; WebAssembly plugins and inverse-dynamics
/// commands likewise), naming the noise entry and why.
#[test]
fn forward_correction_needs_a_noise_model_with_a_matrix() {
    let e = error_of("loss = \"forward\"");
    assert!(
        e.contains(
            "`methods[1].transition`: `loss = \"forward\"` with `transition = \"noise-model\"` \
             trains with the noise model's own transition matrix T, and `noise[1]` \
             (`state-dependent`) has none at ε = 0.1: its flips depend on the state (method §2)"
        ),
        "{e}"
    );
}

/// The defaults and the given values reach the loss, and enter the method's description
/// (its trial key) with the defaults spelt out; a method without the new losses has none of
/// the new entries, and adding baseline methods leaves the other methods' trial keys as they
/// were.
#[test]
fn baseline_methods_describe_their_parameters_and_leave_other_keys_alone() {
    let r = accepted("loss = \"sce\"");
    let m = &r.methods[1];
    assert!(matches!(&m.loss, ActionLoss::Baseline(BaselineLoss::Sce(s)) if *s == Sce::default()));
    assert_eq!(m.description["alpha"], 0.1);
    assert_eq!(m.description["beta"], 1.0);
    assert_eq!(m.description["clip"], -4.0);
    let r = accepted("loss = \"sce\"\nalpha = 0.5\nbeta = 2.0\nclip = -6.0");
    assert!(
        matches!(&r.methods[1].loss, ActionLoss::Baseline(BaselineLoss::Sce(s))
        if *s == Sce { alpha: 0.5, beta: 2.0, clip: -6.0 })
    );
    let r = accepted("loss = \"bootstrap\"\nmode = \"hard\"");
    assert!(
        matches!(&r.methods[1].loss, ActionLoss::Baseline(BaselineLoss::Bootstrap(b))
        if *b == Bootstrap::hard())
    );
    assert_eq!(r.methods[1].description["beta"], 0.8);
    assert_eq!(r.methods[1].description["mode"], "hard");
    let r = accepted("loss = \"bootstrap\"");
    assert!(
        matches!(&r.methods[1].loss, ActionLoss::Baseline(BaselineLoss::Bootstrap(b))
        if *b == Bootstrap::soft())
    );
    let r = accepted("loss = \"label-smoothing\"\nsmoothing = 0.2");
    assert!(
        matches!(&r.methods[1].loss, ActionLoss::Baseline(BaselineLoss::LabelSmoothing(l))
        if l.smoothing == 0.2)
    );
    let r = accepted("loss = \"forward\"\ntransition = \"anchors\"\nanchor_epochs = 4");
    assert!(matches!(
        &r.methods[1].loss,
        ActionLoss::Baseline(BaselineLoss::Forward(Forward {
            transition: Transition::Anchors { warmup_epochs: 4 }
        }))
    ));
    assert!(r.methods[1].loss.needs_session() && !r.methods[1].loss.needs_noise_model());
    assert_eq!(r.methods[1].description["anchor_epochs"], 4);
    let r = accepted("loss = \"forward\"");
    assert!(r.methods[1].loss.needs_noise_model());
    assert_eq!(r.methods[1].description["transition"], "noise-model");
    // The CE method beside them has none of the new entries.
    let ce = r.methods[0].description.as_object().unwrap();
    for k in [
        "beta",
        "clip",
        "mode",
        "smoothing",
        "transition",
        "anchor_epochs",
    ] {
        assert!(!ce.contains_key(k), "{k} in {ce:?}");
    }

    // Trial keys: the small recipe's, and the same recipe with a baseline method appended.
    let dir = tempfile::tempdir().unwrap();
    let base = small_recipe(dir.path(), "");
    let keys = |text: &str| -> Vec<(String, String)> {
        let r = Recipe::load(&write_recipe(dir.path(), text), &usn::registry()).unwrap();
        usn_experiment::runner::trial::expand(&r)
            .into_iter()
            .map(|t| (r.methods[t.method].name.clone(), t.key))
            .collect()
    };
    let before = keys(&base);
    let extended = base.replacen(
        "[evaluation]",
        "[[methods]]\nname = \"BC-SCE\"\nlearner = \"bc\"\nloss = \"sce\"\n\
         params = { epochs = 2, hidden = [16, 16] }\n\n[evaluation]",
        1,
    );
    let after = keys(&extended);
    for k in &before {
        assert!(after.contains(k), "{k:?} changed");
    }
    assert_eq!(after.len(), before.len() * 3 / 2);
}

/// A shipped recipe (`examples/recipes/<name>`) shrunk to tiny settings: one seed, the first
/// rate of each noise entry, few demonstrations, one evaluation episode, and `params` of each
/// method overridden by `params` (the learner's smallest sensible run), `anchor_epochs` = 1,
/// writing into `dir`.
fn tiny(name: &str, dir: &std::path::Path, params: &str) -> String {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("examples/recipes")
        .join(name);
    let mut t: toml::Table = std::fs::read_to_string(path).unwrap().parse().unwrap();
    let ex = t["experiment"].as_table_mut().unwrap();
    ex.insert("seeds".into(), toml::Value::Array(vec![0.into()]));
    ex.insert(
        "output".into(),
        dir.join("out").display().to_string().into(),
    );
    ex.insert(
        "cache_dir".into(),
        dir.join("cache").display().to_string().into(),
    );
    let demos = t["demonstrations"].as_table_mut().unwrap();
    if demos.contains_key("steps") {
        demos.insert("steps".into(), 400.into());
    }
    if let Some(p) = demos.get_mut("params").and_then(|p| p.as_table_mut()) {
        p.insert("steps".into(), 500.into());
    }
    for n in t["noise"].as_array_mut().unwrap() {
        let n = n.as_table_mut().unwrap();
        let first = n["rates"].as_array().unwrap()[0].clone();
        n.insert("rates".into(), toml::Value::Array(vec![first]));
    }
    let overrides: toml::Table = params.parse().unwrap();
    for m in t["methods"].as_array_mut().unwrap() {
        let m = m.as_table_mut().unwrap();
        // T estimated after the first epoch, so that the tiny run reaches the estimate.
        if m.contains_key("anchor_epochs") {
            m.insert("anchor_epochs".into(), 1.into());
        }
        let p = m
            .entry("params")
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            .as_table_mut()
            .unwrap();
        for (k, v) in &overrides {
            p.insert(k.clone(), v.clone());
        }
    }
    if let Some(e) = t.get_mut("evaluation").and_then(|e| e.as_table_mut()) {
        if !e.contains_key("metric") {
            e.insert("episodes".into(), 1.into());
        }
    }
    toml::to_string(&t).unwrap()
}

/// Every new loss in the shipped recipe of each family (BC, BCQ's G, GAIL's auxiliary head,
/// CIL's C_ω), validated and run end to end at tiny settings: every trial finishes with a
/// finite score, and every baseline method of the recipe ran; the BC recipe's records are the
/// same on one thread and on two.
#[test]
fn the_shipped_baseline_recipes_run_end_to_end_for_every_family() {
    use usn_experiment::runner::{self, RunOptions};
    let families = [
        ("cartpole-bc-baselines.toml", "epochs = 2\nhidden = [8]"),
        ("cartpole-bcq-baselines.toml", "updates = 20\nhidden = [16]"),
        (
            "cartpole-gail-baselines.toml",
            "steps = 512\nppo_epochs = 2\nbc_epochs = 1",
        ),
        (
            "driving-cil-baselines.toml",
            "epochs = 2\nimage_features = 16\nbranch_hidden = [16]\ncommand_hidden = [16]",
        ),
    ];
    let registry = usn::registry();
    for (name, params) in families {
        let dir = tempfile::tempdir().unwrap();
        let text = tiny(name, dir.path(), params);
        let recipe = Recipe::load(&write_recipe(dir.path(), &text), &registry)
            .unwrap_or_else(|e| panic!("{name}: {e:#}"));
        let losses: std::collections::BTreeSet<&str> =
            recipe.methods.iter().map(|m| m.loss_kind.name()).collect();
        for baseline in ["sce", "bootstrap", "label-smoothing", "forward"] {
            assert!(losses.contains(baseline), "{name} lacks `{baseline}`");
        }
        assert!(
            recipe.methods.iter().any(|m| m.loss.needs_session()),
            "{name} lacks forward correction with anchors"
        );
        runner::run(
            &recipe,
            &RunOptions {
                threads: Some(1),
                ..RunOptions::default()
            },
        )
        .unwrap_or_else(|e| panic!("{name}: {e:#}"));
        let records = common::records(&dir.path().join("out"));
        assert_eq!(
            records.len(),
            usn_experiment::runner::trial::expand(&recipe).len()
        );
        for r in &records {
            assert!(r.error.is_none(), "{name} {}: {:?}", r.method, r.error);
            assert!(
                r.score.is_some_and(f64::is_finite),
                "{name} {}: {:?}",
                r.method,
                r.score
            );
        }
        eprintln!("{name}: {} trials ran", records.len());
        // Deterministic: the BC family again, on two threads, in another folder, gives the
        // same records.
        if name.starts_with("cartpole-bc-") {
            let again = tempfile::tempdir().unwrap();
            let text = tiny(name, again.path(), params);
            let recipe = Recipe::load(&write_recipe(again.path(), &text), &registry).unwrap();
            runner::run(
                &recipe,
                &RunOptions {
                    threads: Some(2),
                    ..RunOptions::default()
                },
            )
            .unwrap();
            assert_eq!(
                common::sorted_records(&again.path().join("out")),
                common::comparable(records)
            );
        }
    }
}

/// Forward correction with `T` estimated from anchors (method §10) on four states (one-hot
/// features), 1 000 copies each, state `i`'s expert action `i`, pair-flip ε = 0.4. CE alone
/// converges to `p(· | s_i)` = the realised row `i` of the noise's matrix, so the anchors
/// (the 97th percentile of `p_i` over the set falls among state `i`'s samples) recover `T` to
/// within the label counts' noise; trained with `anchor_epochs` of CE and then forward
/// correction with that estimate, π(true | s_i) goes from CE's ≈ 0.6 to near 1 for every state.
#[test]
fn anchors_estimate_the_transition_matrix_and_correct_the_policy() {
    let (n, k, epsilon) = (1000usize, 4usize, 0.4);
    let mut states = Vec::with_capacity(n * k * k);
    let mut clean = Vec::with_capacity(n * k);
    for i in 0..k {
        for _ in 0..n {
            states.extend((0..k).map(|j| if i == j { 1.0f32 } else { 0.0 }));
            clean.push(i as u32);
        }
    }
    let (noisy, report) = corrupt(
        &PairFlip,
        &NoiseInput {
            samples: Labelled {
                states: ObsSlice::f32(&states, k),
                labels: &clean,
                num_classes: k,
            },
            epsilon,
            seed: 11,
        },
    )
    .unwrap();
    let shape = [k];
    let set = TrainingSet::labelled(&states, &shape, k, &noisy, Some(&clean));
    let learner = |epochs| {
        BcParams {
            epochs,
            batch_size: n * k,
            lr: 0.02,
            hidden: Some(vec![8]),
            ..BcParams::default()
        }
        .check()
        .unwrap()
    };
    let warmup = 600;
    let anchored = ActionLoss::Baseline(BaselineLoss::Forward(Forward {
        transition: Transition::Anchors {
            warmup_epochs: warmup,
        },
    }));
    // The estimate, as the session makes it after the warm-up (the warm-up is CE).
    let ce = ActionLoss::Positive(PositiveKind::Ce);
    let model = learner(warmup)
        .train(&TrainContext::new(&set, &ce, 2))
        .unwrap();
    let model = model.target.unwrap();
    let mut session = anchored.session(&set);
    session.start_epoch(warmup, model.as_ref());
    assert!(
        session.estimated_transition().is_none(),
        "estimated during the warm-up"
    );
    session.start_epoch(warmup + 1, model.as_ref());
    let t = session
        .estimated_transition()
        .expect("estimated after the warm-up")
        .clone();
    for i in 0..k {
        for j in 0..k {
            let want = report.transition[i][j];
            assert!(
                (t.get(i, j) - want).abs() < 0.01,
                "T[{i}][{j}] = {} vs the realised {want}",
                t.get(i, j)
            );
        }
    }
    // The whole run: CE for the warm-up, then forward correction with the estimate.
    let trained = learner(2 * warmup)
        .train(&TrainContext::new(&set, &anchored, 2))
        .unwrap();
    let model = trained.target.unwrap();
    let mut ce_model = learner(2 * warmup)
        .train(&TrainContext::new(&set, &ce, 2))
        .unwrap();
    let ce_model = ce_model.target.take().unwrap();
    for i in 0..k {
        let s: Vec<f32> = (0..k).map(|j| if i == j { 1.0 } else { 0.0 }).collect();
        let (p, p_ce) = (model.probs(&s, 1)[i], ce_model.probs(&s, 1)[i]);
        eprintln!("state {i}: π(true) anchors {p:.4}, CE {p_ce:.4}");
        assert!(p > 0.95, "state {i}: π(true) = {p} with the anchors' T");
        assert!((f64::from(p_ce) - report.transition[i][i]).abs() < 0.01);
    }
}

/// The cost of one BC training step (batch 64, the paper's 3×32 MLP, |S| = 8, |A| = 4:
/// forward, loss, backward, Adam, as `benches/training_step.rs`'s `bc_training_step`) with
/// each baseline loss against CE, in **thread CPU time** and interleaved: 40 rounds, each
/// timing 200 steps of every loss in turn (the order rotating), each step from a fresh copy of
/// the same model and optimiser; the ratio to CE per round, then the median over rounds. On a
/// machine shared with other work, wall-clock benches swing by tens of per cent from one run to
/// the next; this measure does not count the time the thread waits for a core. Ignored (a
/// measurement, not a check):
///
///     RAYON_NUM_THREADS=1 cargo test --release --test baselines step_cost -- --ignored --nocapture
#[test]
#[ignore]
fn step_cost_of_each_baseline_against_ce() {
    use rand::Rng;
    use usn_core::loss::{LossBatch, TransitionMatrix};
    use usn_core::nn::{Adam, AdamConfig, Network};
    fn cpu_seconds() -> f64 {
        let mut t = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: a valid out-pointer to a timespec.
        unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) };
        t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9
    }
    usn_core::nn::with_subnormals_flushed(|| {
        let (b, d, k) = (64usize, 8usize, 4usize);
        let model = Network::new(&[d, 32, 32, 32, k], 0.0, 1);
        let mut rng = usn_core::rng::rng_from(0);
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
        let base = ActionLoss::Baseline;
        let losses = [
            ("ce", ActionLoss::Positive(PositiveKind::Ce)),
            ("sce", base(BaselineLoss::Sce(Sce::default()))),
            (
                "bootstrap_soft",
                base(BaselineLoss::Bootstrap(Bootstrap::soft())),
            ),
            (
                "bootstrap_hard",
                base(BaselineLoss::Bootstrap(Bootstrap::hard())),
            ),
            (
                "label_smoothing",
                base(BaselineLoss::LabelSmoothing(LabelSmoothing::default())),
            ),
            (
                "forward",
                base(BaselineLoss::Forward(Forward::known(
                    TransitionMatrix::pair_flip(k, 0.3),
                ))),
            ),
        ];
        let owned = |m: &Network| {
            let mut c = m.clone();
            c.set_parameters(
                m.named_parameters()
                    .into_iter()
                    .map(|(_, _, v)| v)
                    .collect(),
            );
            c
        };
        let (rounds, steps) = (40, 200);
        let mut ratios = vec![Vec::new(); losses.len()];
        let mut per_step = vec![Vec::new(); losses.len()];
        let mut loss_rng = usn_core::rng::rng_from(2);
        for round in 0..rounds {
            let mut seconds = vec![0.0; losses.len()];
            for offset in 0..losses.len() {
                let li = (round + offset) % losses.len();
                let loss = &losses[li].1;
                for _ in 0..steps {
                    let (mut m, mut a) = (owned(&model), adam.clone());
                    let start = cpu_seconds();
                    let logits = m.forward_taped(&states, b, true);
                    let (value, _) = loss.batch_loss(logits, &batch, &m, &mut loss_rng);
                    let grads = value.backward();
                    a.step(&mut m, &grads);
                    seconds[li] += cpu_seconds() - start;
                    std::hint::black_box(&m);
                }
            }
            for li in 0..losses.len() {
                ratios[li].push(seconds[li] / seconds[0]);
                per_step[li].push(seconds[li] / steps as f64);
            }
        }
        let median = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        for (li, (name, _)) in losses.iter().enumerate() {
            let r = median(&mut ratios[li]);
            let t = median(&mut per_step[li]);
            eprintln!(
                "{name:<16} {:6.1} µs per step (thread CPU, median of {rounds} rounds), {r:.3}× CE",
                t * 1e6
            );
        }
    });
}
