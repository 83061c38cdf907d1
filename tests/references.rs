//! Clean-label references (`[[methods]] labels`, method §9): a method with `labels = "clean"`
//! trains on the expert's labels, one with `labels = "oracle-drop"` on the noisy labels without
//! the flipped samples; both are marked in their records and in the report, never enter the
//! ratio of significant improvements, and leave every other method's trial keys as they were.

mod common;

use common::{records, write_recipe};
use std::path::Path;
use usn_core::learner::{Learner, LearnerPlugin, Needs, TrainContext, Trained};
use usn_core::params::ParamError;
use usn_core::registry::Registry;
use usn_experiment::recipe::{Recipe, TrainLabels};
use usn_experiment::runner::trial::expand;
use usn_experiment::runner::{run, RunOptions};

/// A learner that trains nothing and reports what it was given: the training set's size `n`
/// and the share `agree` of its labels equal to the clean ones.
struct AuditPlugin;

impl LearnerPlugin for AuditPlugin {
    fn name(&self) -> &str {
        "audit"
    }
    fn summary(&self) -> &str {
        "test learner: reports the size of its training set and its labels' agreement with the clean ones"
    }
    fn build(&self, _: &toml::Table) -> Result<Box<dyn Learner>, ParamError> {
        struct Audit;
        impl Learner for Audit {
            fn needs(&self) -> Needs {
                Needs::default()
            }
            fn target_has_dropout(&self) -> bool {
                false
            }
            fn metrics(&self) -> Vec<String> {
                vec!["n".into(), "agree".into()]
            }
            fn train(&self, ctx: &TrainContext<'_>) -> anyhow::Result<Trained> {
                let labels = ctx.data.samples.labels;
                let clean = ctx
                    .data
                    .clean_labels
                    .expect("the runner passes the clean labels");
                let same = labels.iter().zip(clean).filter(|(a, b)| a == b).count();
                assert_eq!(ctx.data.samples.states.len(), labels.len());
                assert_eq!(ctx.data.next_states.len(), labels.len());
                Ok(Trained {
                    scores: [
                        ("n".to_string(), labels.len() as f64),
                        ("agree".to_string(), same as f64 / labels.len() as f64),
                    ]
                    .into(),
                    ..Trained::default()
                })
            }
        }
        Ok(Box::new(Audit))
    }
}

fn registry() -> Registry {
    let mut r = usn::registry();
    r.register_learner(AuditPlugin);
    r
}

fn recipe_text(dir: &Path, methods: &str) -> String {
    format!(
        r#"
[experiment]
name = "references"
seeds = [0, 1]
output = "{out}"
cache_dir = "{cache}"

[env]
id = "CartPole-v1"

[expert]
kind = "heuristic"

[demonstrations]
steps = 2000

[[noise]]
kind = "symmetric"
rates = [0.0, 0.4]
{methods}
[evaluation]
metric = "agree"
"#,
        out = dir.join("out").display(),
        cache = dir.join("cache").display()
    )
}

const METHODS: &str = r#"
[[methods]]
name = "noisy"
learner = "audit"
loss = "ce"

[[methods]]
name = "clean"
learner = "audit"
loss = "ce"
labels = "clean"

[[methods]]
name = "drop"
learner = "audit"
loss = "usn"
labels = "oracle-drop"
"#;

#[test]
fn references_train_on_the_clean_labels_or_without_the_flips() {
    let dir = tempfile::tempdir().unwrap();
    let path = write_recipe(dir.path(), &recipe_text(dir.path(), METHODS));
    let recipe = Recipe::load(&path, &registry()).unwrap();
    let labels: Vec<_> = recipe.methods.iter().map(|m| m.labels).collect();
    assert_eq!(
        labels,
        [
            TrainLabels::Noisy,
            TrainLabels::Clean,
            TrainLabels::OracleDrop
        ]
    );
    let report = run(&recipe, &RunOptions::default()).unwrap();
    assert_eq!((report.executed, report.failed), (12, 0));
    let recs = records(&recipe.output);
    for r in &recs {
        // The cell's noise diagnostics (method §9), whatever the method trains on: symmetric
        // noise over 2 actions below ε = 1/2 never corrupts the argmax, exactly.
        assert_eq!(
            (r.argmax_corrupted, r.argmax_corrupted_se),
            (Some(0.0), None)
        );
        let counts: u64 = r.noise_counts.iter().flatten().sum();
        let flipped = r.noise_counts[0][1] + r.noise_counts[1][0];
        assert_eq!((counts, flipped as f64 / 2000.0), (2000, r.flip_rate));
        let (n, agree) = (r.scores["n"], r.scores["agree"]);
        match r.method.as_str() {
            "noisy" => {
                assert_eq!(r.labels, None);
                assert_eq!(n, 2000.0);
                assert!((agree - (1.0 - r.flip_rate)).abs() < 1e-12, "{r:?}");
                if r.epsilon > 0.0 {
                    // Symmetric noise flips ε of the labels (method §2).
                    let sd = (0.4f64 * 0.6 / 2000.0).sqrt();
                    assert!((r.flip_rate - 0.4).abs() < 3.0 * sd, "{r:?}");
                }
            }
            "clean" => {
                assert_eq!(r.labels.as_deref(), Some("clean"));
                assert_eq!((n, agree), (2000.0, 1.0));
            }
            "drop" => {
                assert_eq!(r.labels.as_deref(), Some("oracle-drop"));
                assert_eq!(agree, 1.0);
                // Exactly the unflipped samples: the cell's flip rate is the same draw.
                assert_eq!(n, (2000.0 * (1.0 - r.flip_rate)).round(), "{r:?}");
            }
            other => panic!("{other}"),
        }
    }
    // The report shows the references in their own rows (the ratios leave them out:
    // `report::significance` tests `references_are_not_contenders`).
    let summary = std::fs::read_to_string(recipe.output.join("summary.md")).unwrap();
    assert!(
        summary.contains("| clean *(reference: clean labels)* |"),
        "{summary}"
    );
    assert!(
        summary.contains("| drop *(reference: oracle-drop labels)* |"),
        "{summary}"
    );
    // The clean reference gives the headroom of "Can this table tell?" over the CE baseline.
    assert!(
        summary.contains("the clean-label reference `clean` minus the baseline `noisy`"),
        "{summary}"
    );
}

/// `labels = "noisy"` is the default and keeps the method's trial keys; a reference is another
/// trial; a misspelt value is refused with the choices.
#[test]
fn labels_keep_keys_and_are_checked() {
    let dir = tempfile::tempdir().unwrap();
    let keys = |methods: &str| -> Vec<String> {
        let path = write_recipe(dir.path(), &recipe_text(dir.path(), methods));
        expand(&Recipe::load(&path, &registry()).unwrap())
            .into_iter()
            .map(|t| t.key)
            .collect()
    };
    let plain = "\n[[methods]]\nname = \"m\"\nlearner = \"audit\"\nloss = \"ce\"\n";
    let default = keys(plain);
    assert_eq!(keys(&format!("{plain}labels = \"noisy\"\n")), default);
    let clean = keys(&format!("{plain}labels = \"clean\"\n"));
    assert!(clean.iter().all(|k| !default.contains(k)));
    let path = write_recipe(
        dir.path(),
        &recipe_text(dir.path(), &format!("{plain}labels = \"cleen\"\n")),
    );
    let Err(err) = Recipe::load(&path, &registry()) else {
        panic!("a misspelt `labels` was accepted")
    };
    let err = format!("{err:#}");
    assert!(
        err.contains("methods[0].labels")
            && err.contains("`noisy`")
            && err.contains("`clean`")
            && err.contains("`oracle-drop`")
            && err.contains("`cleen`"),
        "{err}"
    );
}
