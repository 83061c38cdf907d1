//! Demonstrations read from a dataset (`[demonstrations] dataset = "…"`) instead of collected
//! from an expert: the built-in `npy` dataset end to end (the same numbers as collecting the
//! same set, the cache, the report's header, `usn prepare`), a dataset with side columns and
//! no environment, and every recipe error of the seam.

mod common;

use common::{small_recipe, sorted_records, write_recipe};
use std::path::Path;
use usn_core::demos::{Budget, Demonstrations};
use usn_core::env::CartPole;
use usn_core::expert::CartPoleHeuristic;
use usn_core::learner::{LabelKind, Learner, LearnerPlugin, Needs, TrainContext, Trained};
use usn_core::params::ParamError;
use usn_core::registry::Registry;
use usn_experiment::recipe::Recipe;
use usn_experiment::runner::{self, RunOptions};

/// `small_recipe`'s demonstrations exactly: 600 steps of the CartPole heuristic, seed 0.
fn collected() -> Demonstrations {
    Demonstrations::collect(
        &mut CartPole::new(),
        &mut CartPoleHeuristic,
        "heuristic",
        Budget::Steps(600),
        0,
    )
    .unwrap()
}

/// `small_recipe` with its `[expert]` and `[demonstrations]` replaced by `demonstrations`.
fn dataset_recipe(dir: &Path, demonstrations: &str) -> String {
    let text = small_recipe(dir, "");
    let from = "[expert]\nkind = \"heuristic\"\n\n[demonstrations]\nsteps = 600\n";
    assert!(text.contains(from), "test bug: small_recipe changed");
    text.replacen(from, demonstrations, 1)
}

const NPY: &str = "[demonstrations]\ndataset = \"npy\"\nparams = { path = \"set\" }\n";

fn quiet() -> RunOptions {
    RunOptions {
        threads: Some(2),
        ..RunOptions::default()
    }
}

#[test]
fn a_saved_set_read_as_a_dataset_gives_the_numbers_of_collecting_it() {
    let r = usn::registry();
    // The expert recipe, run in a folder of its own.
    let a = tempfile::tempdir().unwrap();
    let longer = |t: String| t.replace("epochs = 2,", "epochs = 25,");
    let expert = Recipe::load(
        &write_recipe(a.path(), &longer(small_recipe(a.path(), ""))),
        &r,
    )
    .unwrap();
    runner::run(&expert, &quiet()).unwrap();

    // The same set, saved and read back through `dataset = "npy"` (path relative to the
    // recipe's folder, not the current one).
    let b = tempfile::tempdir().unwrap();
    collected().save(&b.path().join("set")).unwrap();
    let path = write_recipe(b.path(), &longer(dataset_recipe(b.path(), NPY)));
    let recipe = Recipe::load(&path, &r).unwrap();
    assert!(recipe.expert().is_none());
    let ds = recipe.dataset().unwrap();
    assert_eq!(
        (ds.name.as_str(), ds.info.state_shape.as_slice()),
        ("npy", &[4][..])
    );
    let memo = b.path().join("cache/datasets/fingerprints");
    assert!(!memo.exists(), "validation wrote the fingerprint memo");
    let report = runner::run(&recipe, &quiet()).unwrap();
    assert_eq!((report.executed, report.failed), (16, 0));
    assert!(!report.demos_cached);
    // One remembered hash per file (meta.json and six arrays): the next validation reads none.
    assert_eq!(std::fs::read_dir(&memo).unwrap().count(), 7);

    // Every trial's numbers are those of the collected set (the keys differ: they name the
    // source of the demonstrations).
    let strip = |rs: Vec<usn_experiment::record::TrialRecord>| {
        let mut rs: Vec<_> = rs
            .into_iter()
            .map(|mut r| {
                r.key.clear();
                r
            })
            .collect();
        rs.sort_by(|x, y| {
            (x.noise_index, x.method_index, x.seed, x.epsilon.to_bits()).cmp(&(
                y.noise_index,
                y.method_index,
                y.seed,
                y.epsilon.to_bits(),
            ))
        });
        rs
    };
    let ours = strip(sorted_records(&b.path().join("out")));
    assert_eq!(ours, strip(sorted_records(&a.path().join("out"))));
    // BC learnt from it (clean labels: well above a random policy's ≈ 20).
    let clean: Vec<f64> = ours
        .iter()
        .filter(|r| r.epsilon == 0.0)
        .map(|r| r.return_mean)
        .collect();
    assert!(
        clean.iter().sum::<f64>() / clean.len() as f64 > 100.0,
        "{clean:?}"
    );

    // The report and demonstrations.json say where the data came from.
    let out = b.path().join("out");
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(
        summary
            .contains("600 demonstration steps from dataset `npy`: the usn demonstration folder"),
        "{summary}"
    );
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("demonstrations.json")).unwrap())
            .unwrap();
    assert!(
        meta["source"]
            .as_str()
            .unwrap()
            .starts_with("dataset `npy`"),
        "{meta}"
    );

    // The run's copy of the recipe (what `usn report` and `usn merge` read) finds the dataset
    // where the original did: its relative path is resolved from the original's folder.
    let keys = |r: &Recipe| {
        usn_experiment::runner::trial::expand(r)
            .into_iter()
            .map(|t| t.key)
            .collect::<Vec<_>>()
    };
    let copy = Recipe::load(&out.join("recipe.toml"), &r).unwrap();
    assert_eq!(keys(&copy), keys(&recipe));
    assert!(runner::report(&out, Some(&copy))
        .unwrap()
        .contains("dataset `npy`"));

    // Cached: a second run (and `usn prepare`) reads the cache, not the dataset.
    let again = runner::run(&recipe, &quiet()).unwrap();
    assert!(again.demos_cached && again.executed == 0);
    let prepare = std::process::Command::new(env!("CARGO_BIN_EXE_usn"))
        .args(["prepare"])
        .arg(&path)
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&prepare.stdout);
    assert!(prepare.status.success(), "{said}");
    assert!(
        said.contains("steps of dataset `npy`") && said.contains("already in"),
        "{said}"
    );

    // A changed file is a different dataset: new trial keys, read again.
    let mut other = collected();
    other.actions[0] = 1 - other.actions[0];
    other.save(&b.path().join("set")).unwrap();
    let edited = Recipe::load(&path, &r).unwrap();
    assert_ne!(edited.dataset().unwrap().fingerprint, ds.fingerprint);
    assert!(keys(&edited).iter().all(|k| !keys(&recipe).contains(k)));
    let (demos, origin) = runner::demonstrations(&edited).unwrap();
    assert_eq!(origin, usn_core::demos::cache::DemosOrigin::Collected);
    assert_eq!(demos.actions, other.actions);
}

/// A learner that reads the side column `speed` and scores itself by its mean (a known
/// answer), with no environment: what a conditional-imitation learner on a driving dataset
/// looks like to the seam.
struct SpeedPlugin;

impl LearnerPlugin for SpeedPlugin {
    fn name(&self) -> &str {
        "speed"
    }
    fn summary(&self) -> &str {
        "test learner: the mean of the side column `speed`"
    }
    fn build(&self, _: &toml::Table) -> Result<Box<dyn Learner>, ParamError> {
        struct Speed;
        impl Learner for Speed {
            fn needs(&self) -> Needs {
                Needs {
                    side_columns: vec!["speed".into()],
                    labels: Some(LabelKind::Command),
                    ..Needs::default()
                }
            }
            fn target_has_dropout(&self) -> bool {
                false
            }
            fn metrics(&self) -> Vec<String> {
                vec!["mean_speed".into()]
            }
            fn train(&self, ctx: &TrainContext<'_>) -> anyhow::Result<Trained> {
                assert!(ctx.env.is_none());
                let side = ctx.data.side.expect("validation checked it");
                let c = side.column("speed").unwrap();
                let n = ctx.data.samples.labels.len();
                let mean = (0..n).map(|i| side.row(i)[c] as f64).sum::<f64>() / n as f64;
                Ok(Trained {
                    scores: [("mean_speed".to_string(), mean)].into(),
                    ..Trained::default()
                })
            }
        }
        Ok(Box::new(Speed))
    }
}

fn registry() -> Registry {
    let mut r = usn::registry();
    r.register_learner(SpeedPlugin);
    r
}

/// A 100-step command set with side columns `speed` (= i/2) and `steer`.
fn command_set() -> Demonstrations {
    let mut d = collected();
    let n = 100;
    d.truncate(n);
    d.actions = (0..n as u32).map(|i| i % 4).collect();
    d.meta.num_actions = 4;
    d.meta.labels = LabelKind::Command;
    d.meta.side_columns = vec!["steer".into(), "speed".into()];
    d.side = (0..n).flat_map(|i| [0.0, i as f32 * 0.5]).collect();
    d
}

const SPEED_METHOD: &str =
    "[[methods]]\nname = \"speed\"\nlearner = \"speed\"\nloss = \"ce\"\n\n[evaluation]";

/// `dataset_recipe` without `[env]`, with the `speed` learner scored by `mean_speed`.
fn envless_recipe(dir: &Path) -> String {
    let text = dataset_recipe(dir, NPY);
    let methods_at = text.find("[[methods]]").unwrap();
    let eval_at = text.find("[evaluation]").unwrap();
    let text = format!(
        "{}{SPEED_METHOD}{}",
        &text[..methods_at],
        &text[eval_at + "[evaluation]".len()..]
    );
    text.replacen("[env]\nid = \"CartPole-v1\"\n", "", 1)
        .replacen("episodes = 2", "metric = \"mean_speed\"", 1)
}

#[test]
fn a_dataset_with_side_columns_runs_a_learner_that_needs_no_environment() {
    let dir = tempfile::tempdir().unwrap();
    command_set().save(&dir.path().join("set")).unwrap();
    let text = envless_recipe(dir.path());
    let recipe = Recipe::load(&write_recipe(dir.path(), &text), &registry()).unwrap();
    assert!(recipe.env.is_none());
    let report = runner::run(&recipe, &quiet()).unwrap();
    assert_eq!(
        (report.executed, report.failed),
        (8, 0),
        "{}",
        report.summary
    );
    for r in sorted_records(&dir.path().join("out")) {
        // Σ i/2 over 0..100, / 100.
        assert_eq!(r.score, Some(24.75), "{r:?}");
        assert!(r.returns.is_empty());
    }
}

/// Validate `text` (written into `dir`) with `registry`; the error text.
fn error_in(dir: &Path, text: &str, registry: &Registry) -> String {
    match Recipe::load(&write_recipe(dir, text), registry) {
        Ok(_) => panic!("accepted:\n{text}"),
        Err(e) => format!("{e:#}"),
    }
}

#[test]
fn dataset_recipes_with_problems_are_rejected_naming_the_key() {
    let r = registry();
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    collected().save(&d.join("set")).unwrap();

    // An unknown dataset lists the registered ones.
    let e = error_in(
        d,
        &dataset_recipe(d, &NPY.replace("\"npy\"", "\"npz\"")),
        &r,
    );
    assert!(
        e.contains(
            "`demonstrations.dataset`: unknown dataset `npz` (did you mean `npy`?); registered: \
             `carla`, `driving`, `minari`, `npy`"
        ),
        "{e}"
    );
    // Both an expert and a dataset.
    let both = dataset_recipe(d, &format!("[expert]\nkind = \"heuristic\"\n\n{NPY}"));
    let e = error_in(d, &both, &r);
    assert!(
        e.contains("`expert`: the demonstrations come from a dataset")
            && e.contains("recipe.toml:"),
        "{e}"
    );
    // A budget with a dataset.
    let e = error_in(d, &dataset_recipe(d, &format!("{NPY}steps = 600\n")), &r);
    assert!(
        e.contains("`demonstrations.steps`: `steps` sets how many"),
        "{e}"
    );
    // The plugin's params: a missing folder, a missing key, an unknown key, a wrong type.
    let e = error_in(
        d,
        &dataset_recipe(d, &NPY.replace("\"set\"", "\"nope\"")),
        &r,
    );
    assert!(
        e.contains("`demonstrations.params.path`: dataset `npy`: `")
            && e.contains("nope` is not a folder"),
        "{e}"
    );
    let e = error_in(
        d,
        &dataset_recipe(d, &NPY.replace("path = \"set\"", "")),
        &r,
    );
    assert!(
        e.contains("`demonstrations.params.path`: dataset `npy`: missing key `path`"),
        "{e}"
    );
    let e = error_in(d, &dataset_recipe(d, &NPY.replace("path", "paht")), &r);
    assert!(
        e.contains("`demonstrations.params.paht`: dataset `npy`: unknown field `paht`"),
        "{e}"
    );
    let e = error_in(d, &dataset_recipe(d, &NPY.replace("\"set\"", "7")), &r);
    assert!(
        e.contains("`demonstrations.params.path`: dataset `npy`: invalid type"),
        "{e}"
    );
    // A folder that is not a usn set names the file.
    std::fs::create_dir_all(d.join("empty")).unwrap();
    let e = error_in(
        d,
        &dataset_recipe(d, &NPY.replace("\"set\"", "\"empty\"")),
        &r,
    );
    assert!(
        e.contains("reading ") && e.contains("empty/meta.json: No such file"),
        "{e}"
    );
    // The environment's states and actions must be the dataset's.
    let acrobot = dataset_recipe(d, NPY).replacen("CartPole-v1", "Acrobot-v1", 1);
    let e = error_in(d, &acrobot, &r);
    assert!(
        e.contains("`env.id`: `Acrobot-v1` has states of length 6, the dataset's have length 4")
            && e.contains("(the dataset says `CartPole-v1`)"),
        "{e}"
    );
    assert!(
        e.contains("`env.id`: `Acrobot-v1` has 3 actions, the dataset's labels have 2 classes"),
        "{e}"
    );
    // No `[env]`, and the metric is `return`.
    let e = error_in(
        d,
        &dataset_recipe(d, NPY).replacen("[env]\nid = \"CartPole-v1\"\n", "", 1),
        &r,
    );
    assert!(
        e.contains("`env`: the metric is `return` (the default)"),
        "{e}"
    );
    // A learner that needs side columns (and command labels) the dataset lacks.
    let text = envless_recipe(d);
    let e = error_in(d, &text, &r);
    assert!(
        e.contains("`methods[0].learner`: learner `speed` cannot run on this recipe: it reads the side columns [\"speed\"]; the demonstrations have []"),
        "{e}"
    );
    assert!(
        e.contains("it trains on command labels; the demonstrations' labels are action"),
        "{e}"
    );
    // Without a dataset, the expert recipe's tables are required as before.
    let e = error_in(
        d,
        &small_recipe(d, "").replacen("[env]\nid = \"CartPole-v1\"\n", "", 1),
        &r,
    );
    assert!(e.contains("`env`: missing table `[env]`"), "{e}");
    // `minari` and `dataset` together.
    let e = error_in(
        d,
        &dataset_recipe(d, &format!("{NPY}minari = \"x/y-v0\"\n")),
        &r,
    );
    assert!(
        e.contains("`demonstrations.minari`: `minari` is short for `dataset = \"minari\"`"),
        "{e}"
    );
}

/// Without the gymnasium bridge, `minari = "…"` says how to get it.
#[cfg(not(feature = "gym"))]
#[test]
fn minari_without_the_gym_feature_says_to_rebuild() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let text = dataset_recipe(d, "[demonstrations]\nminari = \"cartpole/test-v0\"\n");
    let e = error_in(d, &text, &usn::registry());
    assert!(
        e.contains("`demonstrations.minari`: dataset `minari`: Minari datasets are read through")
            && e.contains("rebuild with --features gym"),
        "{e}"
    );
}

/// Without the gymnasium bridge, `usn demos export` says how to get it, before any work.
#[cfg(not(feature = "gym"))]
#[test]
fn demos_export_without_the_gym_feature_says_to_rebuild() {
    let dir = tempfile::tempdir().unwrap();
    let path = write_recipe(dir.path(), &small_recipe(dir.path(), ""));
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_usn"))
        .args(["demos", "export"])
        .arg(&path)
        .args(["--noise", "symmetric", "--epsilon", "0.3", "--seed", "0"])
        .args(["--dataset-id", "usn/x-v0"])
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(e.contains("rebuild with --features gym"), "{e}");
    assert!(
        !dir.path().join("cache").exists(),
        "it collected demonstrations first"
    );
}
