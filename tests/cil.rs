//! Conditional imitation (`plugins/cil`) on the procedural driving data
//! (`plugins/driving`): learning happens, commands help, `C_ω` learns the commands; the
//! inverse-dynamics commands; a driving recipe end to end and its errors.

mod common;

use usn_cil::learner::{ACTION_ERROR, COMMAND_ACCURACY};
use usn_cil::params::{CilParams, Switch};
use usn_cil::CilLearner;
use usn_core::demos::Demonstrations;
use usn_core::learner::{Learner, TrainContext};
use usn_core::loss::{ActionLoss, PositiveKind};
use usn_driving::{generate, DrivingParams};

fn driving(steps: usize, seed: u64) -> Demonstrations {
    generate(
        &DrivingParams {
            steps,
            ..DrivingParams::default()
        },
        seed,
    )
    .unwrap()
}

/// Small, fast settings for the tests (the paper's 3 × 256 heads are the learner's defaults).
fn small(switch: Switch, command_weight: f64) -> CilParams {
    CilParams {
        image_features: 64,
        branch_hidden: vec![64, 64],
        command_hidden: vec![64, 64],
        dropout: 0.0,
        switch,
        command_weight,
        epochs: 8,
        lr: 1e-3,
        ..CilParams::default()
    }
}

fn scores(demos: &Demonstrations, p: CilParams, loss: &ActionLoss) -> (f64, f64) {
    let set = demos.training_set(&demos.actions, Some(&demos.actions));
    let learner = CilLearner::new(p).unwrap();
    let t = std::time::Instant::now();
    let trained = learner.train(&TrainContext::new(&set, loss, 5)).unwrap();
    eprintln!(
        "{:?}: {:.1}s, scores {:?}",
        learner.params().switch,
        t.elapsed().as_secs_f64(),
        trained.scores
    );
    (
        trained.scores[COMMAND_ACCURACY],
        trained.scores[ACTION_ERROR],
    )
}

/// With clean commands, the branch the command selects predicts the driver's actions on
/// held-out routes much better than one command-blind branch does (measured: 0.0035 against
/// 0.0120); and `C_ω` trained with CE on the clean commands recovers them on the held-out
/// routes (measured: 99.3 %), where an untrained `C_ω` (command weight 0) is no better than
/// always answering the commonest command.
#[test]
fn commands_lower_the_action_error_and_c_omega_learns_them() {
    let demos = driving(3000, 1);
    let ce = ActionLoss::Positive(PositiveKind::Ce);
    let (untrained, given) = scores(&demos, small(Switch::Given, 0.0), &ce);
    let (_, blind) = scores(&demos, small(Switch::None, 0.0), &ce);
    let (accuracy, corrected) = scores(&demos, small(Switch::Corrected, 1.0), &ce);
    eprintln!(
        "action error: given {given:.4}, corrected {corrected:.4}, blind {blind:.4}; \
         accuracy {accuracy:.3} (untrained {untrained:.3})"
    );
    assert!(given < 0.6 * blind, "given {given} vs blind {blind}");
    assert!(accuracy > 95.0, "C_ω's held-out accuracy {accuracy} %");
    let split = (demos.len() as f64 * 0.8) as usize;
    let held = &demos.actions[split..];
    let commonest = (0..4)
        .map(|c| held.iter().filter(|&&a| a == c).count())
        .max()
        .unwrap() as f64
        * 100.0
        / held.len() as f64;
    assert!(
        untrained < commonest + 0.05,
        "untrained {untrained}, commonest {commonest}"
    );
}

/// Noisy commands the paper's way: the inverse-dynamics model trained on a labelled fraction
/// ρ = 1 − ε labels the rest; its realised error rate is at most ε and falls as ρ grows.
#[test]
fn the_inverse_dynamics_error_rate_falls_as_the_labelled_fraction_grows() {
    use usn_core::batch::Labelled;
    use usn_core::noise::inverse_dynamics::InverseDynamicsParams;
    use usn_core::noise::{corrupt_with, NoiseInput, Transitions};
    let demos = driving(3000, 2);
    let model = InverseDynamicsParams {
        updates: 800,
        ..InverseDynamicsParams::default()
    }
    .check()
    .unwrap();
    let t = Transitions {
        next_states: demos.next_view(),
        state_shape: &demos.meta.state_shape,
    };
    let mut rates = Vec::new();
    for epsilon in [0.9, 0.6, 0.3] {
        let input = NoiseInput {
            samples: Labelled {
                states: demos.states.view(),
                labels: &demos.actions,
                num_classes: 4,
            },
            epsilon,
            seed: 4,
        };
        let start = std::time::Instant::now();
        let (_, report) = corrupt_with(&model, &input, Some(&t)).unwrap();
        eprintln!(
            "ε = {epsilon} (ρ = {:.1}): realised error rate {:.4} ({:.1}s)",
            1.0 - epsilon,
            report.flip_rate,
            start.elapsed().as_secs_f64()
        );
        assert!(report.flip_rate <= epsilon);
        rates.push(report.flip_rate);
    }
    assert!(rates[0] > rates[1] && rates[1] > rates[2], "{rates:?}");
    // The model learned something: far below labelling the rest at chance (0.75 ε).
    assert!(rates[0] < 0.5 * 0.75 * 0.9, "{rates:?}");
}

/// A small driving recipe in `dir`: inverse-dynamics commands at ε = 0.4, CIL-CE and CIL-USN
/// for one epoch on tiny networks.
fn driving_recipe(dir: &std::path::Path) -> String {
    format!(
        r#"
[experiment]
name = "driving-small"
seeds = [0]
output = "{out}"
cache_dir = "{cache}"

[demonstrations]
dataset = "driving"
params = {{ steps = 500 }}

[[noise]]
kind = "inverse-dynamics"
rates = [0.4]
params = {{ updates = 30, hidden = [16] }}

[[methods]]
name = "CIL-CE"
learner = "cil"
loss = "ce"
params = {{ epochs = 1, image_features = 16, branch_hidden = [16], command_hidden = [16] }}

[[methods]]
name = "CIL-USN"
learner = "cil"
loss = "usn"
params = {{ epochs = 1, image_features = 16, branch_hidden = [16], command_hidden = [16] }}

[evaluation]
metric = "command_accuracy"
"#,
        out = dir.join("out").display(),
        cache = dir.join("cache").display()
    )
}

/// The recipe runs end to end: every trial is scored by `command_accuracy` (a percentage)
/// and records `action_error` and the realised command error rate (≤ ε); a second run in
/// another folder gives the same records.
#[test]
fn a_driving_recipe_runs_and_is_deterministic() {
    use usn_experiment::recipe::Recipe;
    use usn_experiment::runner::{self, RunOptions};
    let r = usn::registry();
    let mut runs = Vec::new();
    for _ in 0..2 {
        let dir = tempfile::tempdir().unwrap();
        let recipe = Recipe::load(
            &common::write_recipe(dir.path(), &driving_recipe(dir.path())),
            &r,
        )
        .unwrap();
        runner::run(&recipe, &RunOptions::default()).unwrap();
        let records = common::sorted_records(&dir.path().join("out"));
        assert_eq!(records.len(), 2);
        for rec in &records {
            assert!(rec.error.is_none(), "{:?}", rec.error);
            let score = rec.score.unwrap();
            assert!((0.0..=100.0).contains(&score));
            assert_eq!(rec.scores[COMMAND_ACCURACY], score);
            assert!(rec.scores[ACTION_ERROR] > 0.0);
            assert!(rec.flip_rate <= 0.4);
        }
        // Both methods saw the same noisy commands.
        assert_eq!(records[0].flip_rate, records[1].flip_rate);
        runs.push(common::comparable(records));
    }
    assert_eq!(runs[0], runs[1]);
}

/// A dataset without transitions cannot feed the inverse-dynamics noise, and CIL refuses
/// action labels: both before any work, naming the key.
#[test]
fn driving_recipes_with_problems_are_rejected_naming_the_key() {
    use usn_core::dataset::{DatasetContext, DatasetInfo, DatasetPlugin};
    use usn_core::learner::LabelKind;
    use usn_core::params::ParamError;
    use usn_experiment::recipe::Recipe;
    struct Frames(LabelKind, bool);
    impl DatasetPlugin for Frames {
        fn name(&self) -> &str {
            "frames"
        }
        fn summary(&self) -> &str {
            "a test set"
        }
        fn describe(
            &self,
            _: &toml::Table,
            _: &DatasetContext<'_>,
        ) -> Result<DatasetInfo, ParamError> {
            Ok(DatasetInfo {
                state_shape: vec![3, 22, 50],
                num_classes: 4,
                labels: self.0,
                side_columns: vec!["speed".into(), "steer".into(), "accel".into()],
                transitions: self.1,
                env_id: None,
                files: Vec::new(),
                source: "a test set".into(),
            })
        }
        fn load(&self, _: &toml::Table, _: &DatasetContext<'_>) -> anyhow::Result<Demonstrations> {
            anyhow::bail!("not loaded in this test")
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let text = driving_recipe(dir.path()).replace(
        "dataset = \"driving\"\nparams = { steps = 500 }",
        "dataset = \"frames\"",
    );
    let error = |plugin: Frames| {
        let mut r = usn::registry();
        r.register_dataset(plugin);
        match Recipe::load(&common::write_recipe(dir.path(), &text), &r) {
            Ok(_) => panic!("accepted"),
            Err(e) => format!("{e:#}"),
        }
    };
    let e = error(Frames(LabelKind::Command, false));
    assert!(
        e.contains("`noise[0].kind`: noise model `inverse-dynamics` reads transitions"),
        "{e}"
    );
    let e = error(Frames(LabelKind::Action, true));
    assert!(
        e.contains("`methods[0].learner`: learner `cil` cannot run on this recipe: it trains on command labels"),
        "{e}"
    );
}
