//! Malformed recipes are rejected before any work, with the file, line, key and what was
//! expected.

mod common;

use common::{small_recipe, write_recipe};
use usn_experiment::recipe::Recipe;

/// Validate `small_recipe` with `from` replaced by `to`; return the error text.
fn error_of(from: &str, to: &str) -> String {
    let dir = tempfile::tempdir().unwrap();
    let text = small_recipe(dir.path(), "");
    assert!(
        text.contains(from),
        "test bug: `{from}` is not in the recipe"
    );
    let path = write_recipe(dir.path(), &text.replacen(from, to, 1));
    match Recipe::load(&path, &usn::registry()) {
        Ok(_) => panic!("`{to}` was accepted"),
        Err(e) => format!("{e:#}"),
    }
}

fn line_of(text: &str, needle: &str) -> usize {
    text.lines().position(|l| l.contains(needle)).unwrap() + 1
}

#[test]
fn a_typo_in_a_key_names_the_file_line_and_key() {
    let e = error_of("seeds = [0, 1]", "sedes = [0, 1]");
    assert!(e.contains("recipe.toml:4:"), "{e}");
    assert!(e.contains("unknown field `sedes`, expected one of"), "{e}");
    let e = error_of(
        "params = { epochs = 2, hidden = [16, 16] }",
        "params = { epochs = 2, hiden = [16, 16] }",
    );
    assert!(
        e.contains("`methods[0].params.hiden`: learner `bc`: unknown field `hiden`"),
        "{e}"
    );
}

#[test]
fn a_wrong_type_says_what_was_expected() {
    let e = error_of("seeds = [0, 1]", "seeds = \"0\"");
    assert!(
        e.contains("recipe.toml:4:")
            && e.contains("`seeds`")
            && e.contains("invalid type: string \"0\", expected a sequence"),
        "{e}"
    );
    let e = error_of("params = { epochs = 2,", "params = { epochs = \"two\",");
    assert!(
        e.contains("learner `bc`: invalid type: string \"two\", expected a non-negative integer"),
        "{e}"
    );
}

#[test]
fn unknown_plugins_list_the_registered_ones() {
    let e = error_of("learner = \"bc\"", "learner = \"bcc\"");
    assert!(
        e.contains("`methods[0].learner`: unknown learner `bcc`; registered: `bc`"),
        "{e}"
    );
    let e = error_of("kind = \"symmetric\"", "kind = \"symetric\"");
    assert!(e.contains("`noise[0].kind`: unknown noise model `symetric`; registered: `pair-flip`, `state-dependent`, `symmetric`"), "{e}");
    let e = error_of("estimator = \"entropy\"", "estimator = \"ecee\"");
    assert!(e.contains("unknown estimator `ecee`"), "{e}");
    let e = error_of("id = \"CartPole-v1\"", "id = \"CartPole-v0\"");
    assert!(
        e.contains("`env.id`: unknown environment `CartPole-v0`"),
        "{e}"
    );
}

#[test]
fn out_of_range_values_are_rejected_with_their_line() {
    let dir = tempfile::tempdir().unwrap();
    let text = small_recipe(dir.path(), "").replacen("rates = [0.0, 0.3]", "rates = [0.0, 1.2]", 1);
    let line = line_of(&text, "rates = [0.0, 1.2]");
    let e = format!(
        "{:#}",
        Recipe::load(&write_recipe(dir.path(), &text), &usn::registry())
            .err()
            .unwrap()
    );
    assert!(
        e.contains(&format!(
            "recipe.toml:{line}: `noise[0].rates[1]`: expected a noise rate ε in [0, 1), got 1.2"
        )),
        "{e}"
    );

    let e = error_of(
        "estimator = \"entropy\"",
        "estimator = \"entropy\"\nalpha = 1.5",
    );
    assert!(
        e.contains("`methods[1].alpha`: expected the smooth rate α in [0, 1), got 1.5"),
        "{e}"
    );
    let e = error_of("seeds = [0, 1]", "seeds = []");
    assert!(
        e.contains("`experiment.seeds`: expected at least one seed, got an empty list"),
        "{e}"
    );
    let e = error_of("steps = 600", "steps = 0");
    assert!(
        e.contains("`demonstrations.steps`: expected at least 1 step"),
        "{e}"
    );
    let e = error_of("episodes = 2", "episodes = 0");
    assert!(e.contains("`evaluation.episodes`"), "{e}");
}

#[test]
fn keys_that_do_not_fit_the_method_are_rejected() {
    let e = error_of("loss = \"ce\"", "loss = \"ce\"\nq = 0.5");
    assert!(e.contains("`methods[0].q`: `q` applies only to GCE"), "{e}");
    let e = error_of("loss = \"ce\"", "loss = \"ce\"\nlambda_neg = 2.0");
    assert!(
        e.contains("`lambda_neg` applies only to `loss = \"usn\"`"),
        "{e}"
    );
    let e = error_of("estimator = \"entropy\"", "estimator = \"mc-dropout\"");
    assert!(
        e.contains("`mc-dropout` needs a target model with dropout; set `dropout` (> 0)"),
        "{e}"
    );
    // With dropout it is accepted.
    let dir = tempfile::tempdir().unwrap();
    let ok = small_recipe(dir.path(), "").replace(
        "estimator = \"entropy\"\nparams = { epochs = 2,",
        "estimator = \"mc-dropout\"\nparams = { dropout = 0.1, epochs = 2,",
    );
    assert!(Recipe::load(&write_recipe(dir.path(), &ok), &usn::registry()).is_ok());
}

#[test]
fn every_problem_is_reported_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let text = small_recipe(dir.path(), "")
        .replace("learner = \"bc\"", "learner = \"nope\"")
        .replace("rates = [0.1, 0.4]", "rates = [-0.1, 0.4]");
    let e = format!(
        "{:#}",
        Recipe::load(&write_recipe(dir.path(), &text), &usn::registry())
            .err()
            .unwrap()
    );
    // Both methods name the unknown learner, and one rate is out of range.
    assert!(e.contains("3 problems in the recipe"), "{e}");
    assert_eq!(e.matches("unknown learner `nope`").count(), 2, "{e}");
}

#[test]
fn the_cli_rejects_a_bad_recipe_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let text = small_recipe(dir.path(), "").replacen("rates = [0.0, 0.3]", "rates = [0.0, 1.0]", 1);
    let line = line_of(&text, "rates = [0.0, 1.0]");
    let path = write_recipe(dir.path(), &text);
    for cmd in ["validate", "run"] {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_usn"))
            .args([cmd, path.to_str().unwrap()])
            .output()
            .unwrap();
        assert!(!out.status.success());
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            stderr.contains(&format!(
                "recipe.toml:{line}: `noise[0].rates[1]`: expected a noise rate ε in [0, 1), got 1"
            )),
            "{cmd}: {stderr}"
        );
    }
    assert!(
        !dir.path().join("out").exists(),
        "`usn run` did work before rejecting the recipe"
    );
    assert!(!dir.path().join("cache").exists());
}

#[cfg(not(feature = "gym"))]
#[test]
fn gym_environments_in_a_build_without_the_bridge_say_how_to_get_it() {
    let e = error_of("id = \"CartPole-v1\"", "id = \"gym:LunarLander-v3\"");
    assert!(
        e.contains("`gym:LunarLander-v3` needs the gymnasium bridge")
            && e.contains("cargo build --release --features gym"),
        "{e}"
    );
    assert!(
        !e.contains("expert.kind"),
        "one problem, not a second about the expert: {e}"
    );
}

/// `kind = "dqn"`: validation checks its parameters (errors at `expert.params`) and trains
/// nothing; a policy below `min_return` is reported when the demonstrations are collected,
/// naming the expert's keys.
#[test]
fn a_dqn_expert_validates_and_reports_a_low_return() {
    let dir = tempfile::tempdir().unwrap();
    let tiny =
        "kind = \"dqn\"\nparams = { train_steps = 1200, learning_starts = 1000, eval_episodes = 2";
    let text = small_recipe(dir.path(), "").replacen(
        "kind = \"heuristic\"",
        &format!("{tiny}, min_return = 0.0 }}"),
        1,
    );
    let recipe = Recipe::load(&write_recipe(dir.path(), &text), &usn::registry());
    assert!(recipe.is_ok(), "{:#}", recipe.err().unwrap());
    let text = small_recipe(dir.path(), "").replacen(
        "kind = \"heuristic\"",
        &format!("{tiny}, min_return = 1000.0 }}"),
        1,
    );
    let recipe = Recipe::load(&write_recipe(dir.path(), &text), &usn::registry())
        .expect("min_return is checked when the expert is trained, not at validation");
    let e = format!(
        "{:#}",
        usn_experiment::runner::demonstrations(&recipe)
            .expect_err("an unreachable min_return was accepted")
    );
    assert!(
        e.contains("building expert `dqn` (`expert.kind`, `expert.params`) for `CartPole-v1`")
            && e.contains("below `min_return` = 1000"),
        "{e}"
    );
    let e = error_of(
        "kind = \"heuristic\"",
        "kind = \"dqn\"\nparams = { gamma = 2.0 }",
    );
    assert!(
        e.contains("`expert.params.gamma`: `gamma` = 2: must be in [0, 1]"),
        "{e}"
    );
    let e = error_of(
        "kind = \"heuristic\"",
        "kind = \"dqn\"\nparams = { train_freq = 0 }",
    );
    assert!(
        e.contains("`expert.params.train_freq`: `train_freq` = 0: must be ≥ 1"),
        "{e}"
    );
}

/// Validating a DQN recipe trains nothing: a billion training steps and an empty cache
/// validate at once, and no expert is written.
#[test]
fn validating_a_dqn_recipe_does_not_train() {
    let dir = tempfile::tempdir().unwrap();
    let text = small_recipe(dir.path(), "").replacen(
        "kind = \"heuristic\"",
        "kind = \"dqn\"\nparams = { train_steps = 1000000000, min_return = 10000.0 }",
        1,
    );
    let path = write_recipe(dir.path(), &text);
    let start = std::time::Instant::now();
    let recipe = Recipe::load(&path, &usn::registry());
    let took = start.elapsed();
    assert!(recipe.is_ok(), "{:#}", recipe.err().unwrap());
    assert!(took.as_secs_f64() < 2.0, "validation took {took:?}");
    assert!(!dir.path().join("cache").exists(), "nothing was cached");
    // The CLI's `validate` as well.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_usn"))
        .args(["validate", path.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(!dir.path().join("cache").exists(), "nothing was cached");
}

/// A wrong type inside a plugin's `params` names the key, not the table, in words a user
/// reads (not `usize`).
#[test]
fn type_errors_in_plugin_params_name_the_key() {
    let e = error_of("params = { epochs = 2,", "params = { epochs = \"two\",");
    assert!(
        e.contains("`methods[0].params.epochs`: learner `bc`: invalid type: string \"two\", expected a non-negative integer"),
        "{e}"
    );
    let e = error_of("hidden = [16, 16] }", "hidden = [16, \"x\"] }");
    assert!(e.contains("`methods[0].params.hidden`"), "{e}");
    let e = error_of(
        "kind = \"heuristic\"",
        "kind = \"dqn\"\nparams = { gamma = \"high\" }",
    );
    assert!(e.contains("`expert.params.gamma`"), "{e}");
    let e = error_of(
        "rates = [0.1, 0.4]",
        "rates = [0.1, 0.4]\nparams = { shared_weights = 3 }",
    );
    assert!(e.contains("`noise[1].params.shared_weights`"), "{e}");
}
