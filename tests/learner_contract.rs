//! The learner contract end to end with a learner that is not BC: `centroid` steps the
//! recipe's environment itself (through the factory in its context), has no policy, and is
//! scored by a metric of its own (`accuracy`), with a per-epoch metric of its own. It runs
//! through a recipe: the runner, resume, the report and the statistics all work on it; and
//! validation rejects recipes that cannot serve a learner's needs.

mod common;

use common::write_recipe;
use rand::Rng;
use std::path::Path;
use usn_core::expert::CartPoleHeuristic;
use usn_core::learner::{
    EpochMetrics, Learner, LearnerPlugin, Needs, TrainContext, Trained, TrainingSet,
};
use usn_core::model::TargetModel;
use usn_core::params::{params_from_table, ParamError};
use usn_core::policy::Policy;
use usn_core::registry::Registry;
use usn_experiment::recipe::Recipe;
use usn_experiment::record::Status;
use usn_experiment::runner::{run, RunOptions};

/// A nearest-centroid classifier of the (noisy) labels: one mean state per class.
#[derive(Clone)]
struct Centroids {
    means: Vec<Vec<f32>>,
}

impl Centroids {
    fn fit(data: &TrainingSet<'_>) -> Self {
        let d = data.samples.state_dim();
        let mut sums = vec![vec![0.0f64; d]; data.samples.num_classes];
        let mut counts = vec![0usize; data.samples.num_classes];
        let mut state = vec![0.0f32; d];
        for i in 0..data.len() {
            let a = data.samples.labels[i] as usize;
            counts[a] += 1;
            data.samples.states.row_into(i, &mut state);
            for (s, &x) in sums[a].iter_mut().zip(&state) {
                *s += f64::from(x);
            }
        }
        let means = sums
            .iter()
            .zip(&counts)
            .map(|(s, &n)| s.iter().map(|v| (v / n.max(1) as f64) as f32).collect())
            .collect();
        Self { means }
    }

    /// Logits: minus the squared distance to each class mean.
    fn logits(&self, state: &[f32]) -> Vec<f32> {
        self.means
            .iter()
            .map(|m| {
                -m.iter()
                    .zip(state)
                    .map(|(a, b)| (a - b) * (a - b))
                    .sum::<f32>()
            })
            .collect()
    }
}

impl TargetModel for Centroids {
    fn num_actions(&self) -> usize {
        self.means.len()
    }
    fn has_dropout(&self) -> bool {
        false
    }
    fn batch_logits(&self, states: &[f32], n: usize) -> Vec<f32> {
        let d = states.len() / n.max(1);
        states.chunks(d).flat_map(|s| self.logits(s)).collect()
    }
    fn stochastic_probs(&self, states: &[f32], n: usize) -> Vec<f32> {
        self.probs(states, n)
    }
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct CentroidParams {
    /// Episodes of its own rollouts in the recipe's environment to score on.
    episodes: usize,
}

struct CentroidLearner {
    episodes: usize,
}

impl Learner for CentroidLearner {
    fn needs(&self) -> Needs {
        Needs {
            environment: true,
            ..Needs::default()
        }
    }
    fn target_has_dropout(&self) -> bool {
        false
    }
    fn metrics(&self) -> Vec<String> {
        vec!["accuracy".into()]
    }
    fn train(&self, ctx: &TrainContext<'_>) -> anyhow::Result<Trained> {
        let model = Centroids::fit(ctx.data);
        // Score on states of its own rollouts (random actions from the trial seed), against
        // the expert's choice there.
        let mut env = ctx.env()?.build()?;
        let mut rng = usn_core::rng::rng_from(ctx.seed);
        let (mut right, mut total) = (0usize, 0usize);
        for episode in 0..self.episodes {
            env.reset(rng.gen())?;
            for _ in 0..50 {
                let s = env.observation().to_vec();
                let guess = usn_core::nn::argmax(&model.logits(&s)) as u32;
                right += usize::from(guess == CartPoleHeuristic.act(&s));
                total += 1;
                if env.step(rng.gen_range(0..2))?.done() {
                    break;
                }
            }
            ctx.progress
                .update(episode as u64 + 1, self.episodes as u64);
        }
        let spread = (model.means[0].iter().zip(&model.means[1]))
            .map(|(a, b)| f64::from((a - b).abs()))
            .sum::<f64>();
        let mut epoch = EpochMetrics {
            epoch: 1,
            loss: 0.0,
            l_pos: 0.0,
            u: None,
            selected_frac: None,
            l_neg: None,
            precision: None,
            recall: None,
            extra: Default::default(),
        };
        epoch.extra.insert("centroid_spread".into(), spread);
        Ok(Trained {
            policy: None,
            target: Some(Box::new(model)),
            epochs: vec![epoch],
            scores: [("accuracy".to_string(), right as f64 / total as f64)].into(),
        })
    }
}

struct CentroidPlugin;

impl LearnerPlugin for CentroidPlugin {
    fn name(&self) -> &str {
        "centroid"
    }
    fn summary(&self) -> &str {
        "test learner: class centroids, scored by accuracy on its own rollouts"
    }
    fn build(&self, params: &toml::Table) -> Result<Box<dyn Learner>, ParamError> {
        let p: CentroidParams = params_from_table(params)?;
        if p.episodes == 0 {
            return Err(ParamError::param("episodes", "`episodes` must be ≥ 1"));
        }
        Ok(Box::new(CentroidLearner {
            episodes: p.episodes,
        }))
    }
}

/// A learner that needs side columns, which demonstrations from an expert do not have.
struct SidePlugin;

impl LearnerPlugin for SidePlugin {
    fn name(&self) -> &str {
        "side"
    }
    fn summary(&self) -> &str {
        "test learner that reads a side column `speed`"
    }
    fn build(&self, _: &toml::Table) -> Result<Box<dyn Learner>, ParamError> {
        struct Side;
        impl Learner for Side {
            fn needs(&self) -> Needs {
                Needs {
                    side_columns: vec!["speed".into()],
                    ..Needs::default()
                }
            }
            fn target_has_dropout(&self) -> bool {
                false
            }
            fn train(&self, _: &TrainContext<'_>) -> anyhow::Result<Trained> {
                anyhow::bail!("never trained: validation rejects it")
            }
        }
        Ok(Box::new(Side))
    }
}

fn registry() -> Registry {
    let mut r = usn::registry();
    r.register_learner(CentroidPlugin);
    r.register_learner(SidePlugin);
    r
}

fn recipe(dir: &Path, metric: &str, methods: &str) -> String {
    format!(
        r#"
[experiment]
name = "contract"
seeds = [0, 1, 2]
output = "{out}"
cache_dir = "{cache}"

[env]
id = "CartPole-v1"

[expert]
kind = "heuristic"

[demonstrations]
steps = 400

[[noise]]
kind = "symmetric"
rates = [0.1, 0.45]
{methods}
[evaluation]
episodes = 2
{metric}
"#,
        out = dir.join("out").display(),
        cache = dir.join("cache").display(),
    )
}

const CENTROID_METHODS: &str = r#"
[[methods]]
name = "centroid-ce"
learner = "centroid"
loss = "ce"
params = { episodes = 3 }

[[methods]]
name = "centroid-usn"
learner = "centroid"
loss = "usn"
params = { episodes = 5 }
"#;

#[test]
fn a_learner_with_its_own_metric_and_environment_runs_through_a_recipe() {
    let r = registry();
    let dir = tempfile::tempdir().unwrap();
    let path = write_recipe(
        dir.path(),
        &recipe(dir.path(), "metric = \"accuracy\"", CENTROID_METHODS),
    );
    let recipe = Recipe::load(&path, &r).unwrap();
    // Interrupted after 5 of 12 trials, then resumed.
    let first = run(
        &recipe,
        &RunOptions {
            max_trials: Some(5),
            threads: Some(2),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!((first.executed, first.remaining), (5, 7));
    let second = run(&recipe, &RunOptions::default()).unwrap();
    assert_eq!((second.executed, second.skipped, second.failed), (7, 5, 0));

    let text = std::fs::read_to_string(recipe.output.join("trials.jsonl")).unwrap();
    let records: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(records.len(), 12);
    for rec in &records {
        assert_eq!(rec["status"], "ok", "{rec}");
        assert_eq!(rec["metric"], "accuracy");
        let score = rec["score"].as_f64().unwrap();
        assert_eq!(rec["scores"]["accuracy"].as_f64().unwrap(), score);
        assert!((0.0..=1.0).contains(&score), "{score}");
        // No policy: no return was measured.
        assert!(rec["returns"].as_array().unwrap().is_empty());
        assert!(rec["scores"].get("return").is_none());
        // The per-epoch metric of its own, flattened into the epoch record.
        assert!(rec["epochs"][0]["centroid_spread"].as_f64().unwrap() > 0.0);
    }
    // Learning happened: at ε = 0.1 the centroids agree with the expert mostly.
    let low: Vec<f64> = records
        .iter()
        .filter(|r| r["epsilon"] == 0.1)
        .map(|r| r["score"].as_f64().unwrap())
        .collect();
    assert!(low.iter().sum::<f64>() / low.len() as f64 > 0.6, "{low:?}");

    // The report and the statistics are about accuracy.
    let summary = std::fs::read_to_string(recipe.output.join("summary.md")).unwrap();
    assert!(summary.contains("each trial's `accuracy`"), "{summary}");
    assert!(summary.contains("ANOVA"), "{summary}");
    assert!(summary.contains("centroid-usn"), "{summary}");
    assert!(!summary.contains("NaN"), "{summary}");
    // Rebuilt from trials.jsonl alone, identically.
    std::fs::remove_file(recipe.output.join("summary.md")).unwrap();
    assert_eq!(
        usn_experiment::runner::report(&recipe.output, Some(&recipe)).unwrap(),
        summary
    );
    let svg = std::fs::read_to_string(recipe.output.join("figures/bars_symmetric.svg")).unwrap();
    assert!(
        svg.contains("accuracy"),
        "the figure's axis names the metric"
    );

    // The target model is what `usn study` would inspect.
    let demos = usn_experiment::runner::demonstrations(&recipe).unwrap().0;
    let set = demos.training_set(&demos.actions, None);
    let method = &recipe.methods[0];
    let ctx = TrainContext {
        env: Some(&recipe.env().unwrap().builder),
        ..TrainContext::new(&set, &method.loss, 1)
    };
    let trained = method.learner.train(&ctx).unwrap();
    assert_eq!(trained.target.unwrap().num_actions(), 2);
    assert_eq!(usn_experiment::record::Status::Ok, Status::Ok);
}

#[test]
fn validation_rejects_what_a_learner_cannot_be_served() {
    let r = registry();
    let dir = tempfile::tempdir().unwrap();
    // The centroid learner has no policy, so it cannot be scored by return (the default).
    let path = write_recipe(dir.path(), &recipe(dir.path(), "", CENTROID_METHODS));
    let err = Recipe::load(&path, &r).err().unwrap().to_string();
    assert!(err.contains("evaluation.metric"), "{err}");
    assert!(
        err.contains("cannot be scored by `return`; it reports `accuracy`"),
        "{err}"
    );
    // BC cannot be scored by accuracy.
    let bc = "[[methods]]\nname = \"BC\"\nlearner = \"bc\"\nloss = \"ce\"\n";
    let path = write_recipe(dir.path(), &recipe(dir.path(), "metric = \"accuracy\"", bc));
    let err = Recipe::load(&path, &r).err().unwrap().to_string();
    assert!(err.contains("it reports `return`"), "{err}");
    // Side columns that expert demonstrations do not have.
    let side = "[[methods]]\nname = \"S\"\nlearner = \"side\"\nloss = \"ce\"\n";
    let path = write_recipe(dir.path(), &recipe(dir.path(), "", side));
    let err = Recipe::load(&path, &r).err().unwrap().to_string();
    assert!(err.contains("methods[0].learner"), "{err}");
    assert!(err.contains("side columns [\"speed\"]"), "{err}");
    // A typed parameter error points at its key.
    let bad = CENTROID_METHODS.replace("episodes = 3", "episodes = 0");
    let path = write_recipe(
        dir.path(),
        &recipe(dir.path(), "metric = \"accuracy\"", &bad),
    );
    let err = Recipe::load(&path, &r).err().unwrap().to_string();
    assert!(err.contains("methods[0].params.episodes"), "{err}");
    // A loss that needs a session (a per-epoch estimator, the oracle rule), for a learner
    // that keeps none; the paper's and the suspected-noisy rule on batches are fine.
    for (extra, refused) in [
        ("estimator_params = { scope = \"epoch\" }", true),
        ("selection = \"oracle\"", true),
        ("selection = \"suspected\"\nnegative = \"observed\"", false),
    ] {
        let methods =
            CENTROID_METHODS.replace("loss = \"usn\"\n", &format!("loss = \"usn\"\n{extra}\n"));
        let path = write_recipe(
            dir.path(),
            &recipe(dir.path(), "metric = \"accuracy\"", &methods),
        );
        let result = Recipe::load(&path, &r);
        if refused {
            let err = result.err().unwrap().to_string();
            assert!(
                err.contains("methods[1].estimator") && err.contains("keeps no loss session"),
                "{err}"
            );
        } else {
            assert!(result.is_ok(), "{extra}: {:?}", result.err());
        }
    }
}
