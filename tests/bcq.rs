//! End to end: discrete BCQ with the ICM reward (and UWAC) learn CartPole-v0 from clean
//! demonstrations without ever reading the environment's reward; a recipe of them runs
//! deterministically (parallel == serial) and resumes; bad parameters are rejected at
//! validation naming the key.

mod common;

use common::sorted_records as records;

use usn_bcq::params::{BcqParams, UwacParams};
use usn_bcq::BcqLearner;
use usn_core::demos::Demonstrations;
use usn_core::env::CartPoleV0;
use usn_core::eval::{evaluate, mean_std};
use usn_core::learner::{Learner, TrainContext};
use usn_core::loss::{ActionLoss, PositiveKind};
use usn_core::model::TargetModel;
use usn_experiment::recipe::Recipe;
use usn_experiment::record::TrialRecord;
use usn_experiment::runner::{run, RunOptions};

fn demos(steps: usize) -> Demonstrations {
    common::heuristic_demos(&mut CartPoleV0::new(), steps)
}

fn small_bcq(updates: usize) -> BcqParams {
    BcqParams {
        updates,
        log_every: 500,
        ..BcqParams::default()
    }
}

#[test]
fn bcq_icm_on_clean_cartpole_v0_reaches_190() {
    let d = demos(5000);
    let learner = BcqLearner::bcq(small_bcq(3000)).unwrap();
    let ce = ActionLoss::Positive(PositiveKind::Ce);
    let set = d.training_set(&d.actions, Some(&d.actions));
    let trained = learner.train(&TrainContext::new(&set, &ce, 1)).unwrap();
    let seeds: Vec<u64> = (100..110).collect();
    let mut policy = trained.policy.unwrap();
    let returns = evaluate(&mut CartPoleV0::new(), policy.as_mut(), &seeds).unwrap();
    let (mean, _) = mean_std(&returns);
    assert!(mean >= 190.0, "mean return {mean} ({returns:?})");
    // Six logged intervals of 500 updates, with the learner’s own metrics; G’s loss fell
    // (the first interval’s mean already includes most of the fast early drop).
    assert_eq!(trained.epochs.len(), 6);
    let (first, last) = (&trained.epochs[0], &trained.epochs[5]);
    assert!(
        last.loss < 0.8 * first.loss,
        "{} → {}",
        first.loss,
        last.loss
    );
    for key in ["q_loss", "icm_loss", "intrinsic_reward", "allowed_actions"] {
        assert!(last.extra[key].is_finite(), "{key}");
    }
    // The ICM learned something: its loss fell.
    assert!(last.extra["icm_loss"] < first.extra["icm_loss"]);
    // With 2 actions G is soon confident, so mostly one action is allowed.
    assert!(last.extra["allowed_actions"] < 0.75);
}

/// The learners never read the stored rewards: the same demonstrations with their rewards
/// replaced by NaN (which would poison any arithmetic they entered) or shuffled train to the
/// same networks, bit for bit.
#[test]
fn the_environment_reward_is_never_read() {
    let d = demos(800);
    let mut poisoned = d.clone();
    poisoned.rewards.iter_mut().for_each(|r| *r = f32::NAN);
    let mut shuffled = d.clone();
    shuffled.rewards.reverse();
    shuffled.rewards[0] = 1e9;
    let ce = ActionLoss::Positive(PositiveKind::Ce);
    for learner in [
        BcqLearner::bcq(small_bcq(150)).unwrap(),
        BcqLearner::uwac(UwacParams {
            bcq: small_bcq(150),
            ..UwacParams::default()
        })
        .unwrap(),
    ] {
        let outputs = |demos: &Demonstrations| {
            let set = demos.training_set(&demos.actions, None);
            let out = learner
                .train_networks(&TrainContext::new(&set, &ce, 4))
                .unwrap();
            (
                out.q.logits(&d.states.to_f32_vec(), d.len(), false),
                out.g.batch_logits(&d.states.to_f32_vec(), d.len()),
                serde_json::to_string(&out.epochs).unwrap(),
            )
        };
        let clean = outputs(&d);
        assert!(clean.0.iter().all(|v| v.is_finite()));
        assert_eq!(outputs(&poisoned), clean);
        assert_eq!(outputs(&shuffled), clean);
    }
}

#[test]
fn uwac_weights_transitions_within_their_range_and_learns() {
    let d = demos(3000);
    let learner = BcqLearner::uwac(UwacParams {
        bcq: small_bcq(2000),
        ..UwacParams::default()
    })
    .unwrap();
    assert_eq!(learner.q_dropout(), 0.1);
    let ce = ActionLoss::Positive(PositiveKind::Ce);
    let set = d.training_set(&d.actions, None);
    let trained = learner.train(&TrainContext::new(&set, &ce, 2)).unwrap();
    for e in &trained.epochs {
        let w = e.extra["uwac_weight"];
        assert!((0.0..=1.5).contains(&w), "{w}");
        assert!((0.0..=1.0).contains(&e.extra["uwac_clipped"]));
    }
    let seeds: Vec<u64> = (100..105).collect();
    let mut policy = trained.policy.unwrap();
    let (mean, _) = mean_std(&evaluate(&mut CartPoleV0::new(), policy.as_mut(), &seeds).unwrap());
    assert!(mean >= 150.0, "mean return {mean}");
}

/// A small recipe of the four offline methods on CartPole-v0 (8 trials).
fn recipe_text(dir: &std::path::Path, extra: &str) -> String {
    format!(
        r#"
[experiment]
name = "bcq-small"
seeds = [0, 1]
output = "{out}"
cache_dir = "{cache}"

[env]
id = "CartPole-v0"

[expert]
kind = "heuristic"

[demonstrations]
steps = 600

[[noise]]
kind = "symmetric"
rates = [0.4]

[[methods]]
name = "BCQ_ICM"
learner = "bcq"
loss = "ce"
params = {{ updates = 60, log_every = 20, hidden = [16, 16] {extra} }}

[[methods]]
name = "BCQ_ICM-GCE"
learner = "bcq"
loss = "gce"
params = {{ updates = 60, log_every = 20, hidden = [16, 16] }}

[[methods]]
name = "BCQ_ICM-USN"
learner = "bcq"
loss = "usn"
params = {{ updates = 60, log_every = 20, hidden = [16, 16] }}

[[methods]]
name = "UWAC"
learner = "uwac"
loss = "ce"
params = {{ updates = 60, log_every = 20, hidden = [16, 16], uwac_passes = 3 }}

[evaluation]
episodes = 2
"#,
        out = dir.join("out").display(),
        cache = dir.join("cache").display()
    )
}

#[test]
fn a_bcq_recipe_is_deterministic_and_resumes() {
    let run = common::recipe_resumes_and_matches_parallel(|dir| recipe_text(dir, ""), 3, 8);
    let (x, serial) = (&run.records, &run.serial);
    // Every method ran, with its own per-interval metrics.
    let summary = std::fs::read_to_string(serial.output.join("summary.md")).unwrap();
    for m in ["BCQ_ICM", "BCQ_ICM-GCE", "BCQ_ICM-USN", "UWAC"] {
        assert!(summary.contains(m), "{m}");
    }
    assert!(x.iter().all(|r| r.epochs.len() == 3));
    assert!(x
        .iter()
        .filter(|r| r.method == "UWAC")
        .all(|r| r.epochs[0].extra.contains_key("uwac_weight")));
}

#[test]
fn bad_bcq_parameters_are_rejected_at_validation_naming_the_key() {
    let registry = usn::registry();
    let dir = tempfile::tempdir().unwrap();
    let check = |extra: &str| {
        let path = common::write_recipe(dir.path(), &recipe_text(dir.path(), extra));
        format!("{:#}", Recipe::load(&path, &registry).err().unwrap())
    };
    let err = check(", tau = 0.0");
    assert!(err.contains("methods[0].params.tau"), "{err}");
    assert!(err.contains("must be in (0, 1]"), "{err}");
    let err = check(", taget_update = 5");
    assert!(err.contains("unknown field `taget_update`"), "{err}");
    // UWAC without dropout cannot estimate Var[Q_target].
    let text = recipe_text(dir.path(), "").replace("uwac_passes = 3", "q_dropout = 0.0");
    let err = format!(
        "{:#}",
        Recipe::load(&common::write_recipe(dir.path(), &text), &registry)
            .err()
            .unwrap()
    );
    assert!(err.contains("methods[3].params.q_dropout"), "{err}");
    assert!(err.contains("MC dropout"), "{err}");
    // MC dropout as USN's estimator needs dropout in G, the target model.
    let text = recipe_text(dir.path(), "").replace(
        "loss = \"usn\"",
        "loss = \"usn\"\nestimator = \"mc-dropout\"",
    );
    let err = format!(
        "{:#}",
        Recipe::load(&common::write_recipe(dir.path(), &text), &registry)
            .err()
            .unwrap()
    );
    assert!(err.contains("methods[2]"), "{err}");
    assert!(err.contains("dropout"), "{err}");
}

/// A learner that needs transitions is refused data without them (the contract's check, as
/// validation applies it to every recipe's data source).
#[test]
fn bcq_needs_transitions() {
    let learner = BcqLearner::bcq(BcqParams::default()).unwrap();
    let offer = usn_core::learner::Offer {
        environment: false,
        transitions: false,
        side_columns: Vec::new(),
        labels: usn_core::learner::LabelKind::Action,
    };
    let unmet = learner.needs().unmet(&offer);
    assert_eq!(unmet.len(), 1);
    assert!(unmet[0].contains("needs transitions"), "{unmet:?}");
    // And training on a set without them fails with the reason.
    let d = demos(100);
    let set =
        usn_core::learner::TrainingSet::labelled_rows(d.states.view(), &[4], 2, &d.actions, None);
    let ce = ActionLoss::Positive(PositiveKind::Ce);
    let err = learner
        .train(&TrainContext::new(&set, &ce, 0))
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("needs transitions"), "{err}");
}

/// BCQ keeps a loss session: a USN method on G with a whole-set estimator and the oracle
/// selection rule validates and runs, and its selection diagnostics are recorded.
#[test]
fn a_bcq_method_may_use_a_loss_that_needs_a_session() {
    let registry = usn::registry();
    let dir = tempfile::tempdir().unwrap();
    let text = recipe_text(dir.path(), "").replace(
        "loss = \"usn\"\n",
        "loss = \"usn\"\nestimator = \"ece\"\nestimator_params = { scope = \"epoch\" }\nselection = \"oracle\"\n",
    );
    assert!(text.contains("selection = \"oracle\""));
    let recipe = Recipe::load(&common::write_recipe(dir.path(), &text), &registry).unwrap();
    let report = run(&recipe, &RunOptions::default()).unwrap();
    assert_eq!((report.executed, report.failed), (8, 0));
    let usn: Vec<TrialRecord> = records(&recipe.output)
        .into_iter()
        .filter(|r| r.method == "BCQ_ICM-USN")
        .collect();
    assert_eq!(usn.len(), 2);
    for r in &usn {
        // The oracle selects ⌊B·ε̂⌋ of 64 at ε ≈ 0.4; the selection is recorded.
        let e = &r.epochs[0];
        assert!(e.selected_frac.unwrap() > 0.2, "{e:?}");
        assert!(e.precision.is_some() && e.recall.is_some(), "{e:?}");
    }
}
