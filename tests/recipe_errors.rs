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
    assert!(
        e.contains("`experiment.sedes`: unknown key `sedes` in `[experiment]` (did you mean `seeds`?); expected one of `name`, `seeds`"),
        "{e}"
    );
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
        e.contains(
            "recipe.toml:4: `experiment.seeds`: expected an array of non-negative integers, got a string"
        ),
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
        e.contains(
            "`methods[0].learner`: unknown learner `bcc` (did you mean `bc`?); registered: `bc`, \
             `bcq`, `cil`, `gail`, `ril-co`, `sail-soft`, `uwac`"
        ),
        "{e}"
    );
    let e = error_of("kind = \"symmetric\"", "kind = \"symetric\"");
    assert!(e.contains("`noise[0].kind`: unknown noise model `symetric` (did you mean `symmetric`?); registered: `inverse-dynamics`, `pair-flip`, `state-dependent`, `symmetric`"), "{e}");
    let e = error_of("estimator = \"entropy\"", "estimator = \"ecee\"");
    assert!(e.contains("unknown estimator `ecee`"), "{e}");
    // The dropout hint names the learner's own key (GAIL's target is its discriminator).
    let e = error_of(
        "learner = \"bc\"\nloss = \"usn\"\nestimator = \"entropy\"\nparams = { epochs = 2, hidden = [16, 16] }",
        "learner = \"gail\"\nloss = \"usn\"\nestimator = \"mc-dropout\"",
    );
    assert!(
        e.contains("set `disc_dropout` (> 0) in this method's `params`"),
        "{e}"
    );
    let e = error_of("id = \"CartPole-v1\"", "id = \"CartPole-v2\"");
    assert!(
        e.contains("`env.id`: unknown environment `CartPole-v2`"),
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
fn selection_keys_are_checked() {
    let usn = "estimator = \"entropy\"";
    let e = error_of(usn, &format!("{usn}\nselection = \"co-teaching\""));
    assert!(
        e.contains("`methods[1].selection`: unknown selection rule `co-teaching`; expected `paper`, `suspected`, `small-loss`, `oracle`"),
        "{e}"
    );
    let e = error_of(usn, &format!("{usn}\nnegative = \"observed\""));
    assert!(
        e.contains("`methods[1].negative`: `negative = \"observed\"` needs a rule that takes"),
        "{e}"
    );
    let e = error_of(usn, &format!("{usn}\nnegative = \"true\""));
    assert!(e.contains("unknown complementary label `true`"), "{e}");
    let e = error_of(
        usn,
        &format!("{usn}\nselection = \"suspected\"\nforget_epochs = 5"),
    );
    assert!(
        e.contains("`forget_epochs` applies only to `selection = \"small-loss\"`"),
        "{e}"
    );
    let e = error_of(
        usn,
        &format!("{usn}\nselection = \"small-loss\"\nforget_epochs = 0"),
    );
    assert!(
        e.contains("expected `forget_epochs` in 1..=100000, got 0"),
        "{e}"
    );
    let e = error_of("loss = \"ce\"", "loss = \"ce\"\nselection = \"oracle\"");
    assert!(
        e.contains("`selection` applies only to `loss = \"usn\"`"),
        "{e}"
    );
    let e = error_of(
        usn,
        "estimator = \"ece\"\nestimator_params = { scope = \"trial\" }",
    );
    assert!(
        e.contains("`methods[1].estimator_params.scope`: unknown scope `trial`"),
        "{e}"
    );
    let e = error_of(
        usn,
        "estimator = \"ece-sweep\"\nestimator_params = { bins = 3 }",
    );
    assert!(e.contains("`methods[1].estimator_params.bins`"), "{e}");
    // Every rule, choice and scope BC can serve is accepted.
    let dir = tempfile::tempdir().unwrap();
    for extra in [
        "selection = \"small-loss\"\nforget_epochs = 3\nnegative = \"observed\"",
        "selection = \"oracle\"",
        "estimator = \"ece-debiased\"\nestimator_params = { scope = \"epoch\", bins = 10 }",
        "estimator = \"ece-sweep\"\nestimator_params = { scope = \"window\", window = 4 }",
    ] {
        let text = small_recipe(dir.path(), "").replacen(usn, &format!("{usn}\n{extra}"), 1);
        let text = if extra.starts_with("estimator") {
            text.replacen(&format!("{usn}\n"), "", 1)
        } else {
            text
        };
        let r = Recipe::load(&write_recipe(dir.path(), &text), &usn::registry());
        assert!(r.is_ok(), "{extra}: {:?}", r.err());
    }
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

// ---------------------------------------------------------------------------------------------
// Issue 10, the recipe-input parts: bounds, messages, the file, paths.

/// Validate `text` as `dir/recipe.toml`; the error text (panics if it is accepted).
fn error_in(dir: &std::path::Path, text: &str) -> String {
    match Recipe::load(&write_recipe(dir, text), &usn::registry()) {
        Ok(_) => panic!("accepted:\n{text}"),
        Err(e) => format!("{e:#}"),
    }
}

/// `small_recipe` with each `(from, to)` replaced once.
fn edited(dir: &std::path::Path, edits: &[(&str, &str)]) -> String {
    let mut text = small_recipe(dir, "");
    for (from, to) in edits {
        assert!(
            text.contains(from),
            "test bug: `{from}` is not in the recipe"
        );
        text = text.replacen(from, to, 1);
    }
    text
}

/// Every count a recipe or a plugin takes has an upper bound checked at validation: a billion
/// BC epochs (which `usn validate` used to accept, and `usn run` then aborted on) is rejected
/// naming the key and the bound, and so is every other count.
#[test]
fn every_count_has_an_upper_bound_checked_at_validation() {
    let dir = tempfile::tempdir().unwrap();
    let list = |n: usize, f: &dyn Fn(usize) -> String| (0..n).map(f).collect::<Vec<_>>().join(", ");
    let seeds = format!("seeds = [{}]", list(1001, &|i| i.to_string()));
    let rates = format!("rates = [{}]", list(101, &|i| format!("0.{i:03}")));
    let deep = format!("hidden = [{}] }}", list(65, &|_| "4".into()));
    let many_noise: String = (0..101)
        .map(|i| format!("\n[[noise]]\nname = \"n{i}\"\nkind = \"symmetric\"\nrates = [0.1]\n"))
        .collect();
    let many_methods: String = (0..100)
        .map(|i| format!("\n[[methods]]\nname = \"m{i}\"\nlearner = \"bc\"\nloss = \"ce\"\n"))
        .collect();
    let trials_methods: String = (0..10)
        .map(|i| format!("\n[[methods]]\nname = \"m{i}\"\nlearner = \"bc\"\nloss = \"ce\"\n"))
        .collect();
    let trials = format!("seeds = [{}]", list(1000, &|i| i.to_string()));
    let rates100 = format!("rates = [{}]", list(100, &|i| format!("0.{i:03}")));
    let dqn = |p: &str| format!("kind = \"dqn\"\nparams = {{ {p} }}");
    // (edits, the key named, words of the bound)
    type Case<'a> = (Vec<(&'a str, String)>, &'a str, &'a str);
    let cases: Vec<Case> = vec![
        (
            vec![("epochs = 2,", "epochs = 1000000000,".into())],
            "methods[0].params.epochs",
            "at most 100000",
        ),
        (
            vec![("epochs = 2,", "epochs = 2, batch_size = 100000000,".into())],
            "methods[0].params.batch_size",
            "at most 1000000",
        ),
        (
            vec![("hidden = [16, 16] }", "hidden = [1000000, 16] }".into())],
            "methods[0].params.hidden",
            "at most 16384",
        ),
        (
            vec![("hidden = [16, 16] }", deep.clone())],
            "methods[0].params.hidden",
            "at most 64",
        ),
        (
            vec![(
                "hidden = [16, 16] }",
                "hidden = [16384, 16384, 16384] }".into(),
            )],
            "methods[0].params.hidden",
            "weights",
        ),
        (
            vec![("kind = \"heuristic\"", dqn("train_steps = 100000000000"))],
            "expert.params.train_steps",
            "at most 1000000000",
        ),
        (
            vec![("kind = \"heuristic\"", dqn("buffer = 1000000000"))],
            "expert.params.buffer",
            "at most 10000000",
        ),
        (
            vec![("kind = \"heuristic\"", dqn("batch_size = 100000000"))],
            "expert.params.batch_size",
            "at most 1000000",
        ),
        (
            vec![("kind = \"heuristic\"", dqn("hidden = [100000]"))],
            "expert.params.hidden",
            "at most 16384",
        ),
        (
            vec![("kind = \"heuristic\"", dqn("eval_episodes = 1000000000000"))],
            "expert.params.eval_episodes",
            "at most 100000",
        ),
        (
            vec![(
                "kind = \"heuristic\"",
                dqn("checkpoint_episodes = 1000000000000"),
            )],
            "expert.params.checkpoint_episodes",
            "at most 100000",
        ),
        (
            vec![(
                "kind = \"heuristic\"",
                dqn("gradient_steps = 1000000000000"),
            )],
            "expert.params.gradient_steps",
            "at most 100000",
        ),
        (
            vec![("kind = \"heuristic\"", dqn("target_update = 1000000000000"))],
            "expert.params.target_update",
            "at most 1000000000",
        ),
        (
            vec![("steps = 600", "steps = 1000000000000".into())],
            "demonstrations.steps",
            "at most 100000000",
        ),
        (
            vec![("steps = 600", "episodes = 100000000".into())],
            "demonstrations.episodes",
            "at most 1000000",
        ),
        (
            vec![("episodes = 2", "episodes = 1000000000000".into())],
            "evaluation.episodes",
            "at most 100000",
        ),
        (
            vec![("seed = 3", "seed = 3\nthreads = 100000".into())],
            "experiment.threads",
            "at most 1024",
        ),
        (
            vec![("seeds = [0, 1]", seeds.clone())],
            "experiment.seeds",
            "at most 1000",
        ),
        (
            vec![("rates = [0.0, 0.3]", rates.clone())],
            "noise[0].rates",
            "at most 100",
        ),
        (
            vec![("\n[[methods]]", format!("{many_noise}\n[[methods]]"))],
            "noise",
            "at most 100",
        ),
        (
            vec![("\n[evaluation]", format!("{many_methods}\n[evaluation]"))],
            "methods",
            "at most 100",
        ),
        (
            vec![
                ("seeds = [0, 1]", trials.clone()),
                ("rates = [0.0, 0.3]", rates100.clone()),
                ("\n[evaluation]", format!("{trials_methods}\n[evaluation]")),
            ],
            "experiment.seeds",
            "trials",
        ),
        (
            vec![(
                "episodes = 2",
                "episodes = 2\n\n[study]\nbatch_size = 100000000".into(),
            )],
            "study.batch_size",
            "at most 1000000",
        ),
    ];
    for (edits, key, bound) in cases {
        let edits: Vec<(&str, &str)> = edits.iter().map(|(f, t)| (*f, t.as_str())).collect();
        let e = error_in(dir.path(), &edited(dir.path(), &edits));
        assert!(
            e.contains(&format!("`{key}`")) && e.contains(bound),
            "{key}: expected `{bound}` in\n{}",
            &e[..e.len().min(2000)]
        );
    }
    // The CLI's `validate` says so too (it used to say ok).
    let path = write_recipe(
        dir.path(),
        &edited(dir.path(), &[("epochs = 2,", "epochs = 1000000000,")]),
    );
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_usn"))
        .args(["validate", path.to_str().unwrap()])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && stderr.contains("`methods[0].params.epochs`"),
        "{stderr}"
    );
    // At the bounds themselves, recipes validate.
    let at = edited(
        dir.path(),
        &[
            ("epochs = 2,", "epochs = 100000,"),
            ("seed = 3", "seed = 3\nthreads = 1024"),
            ("episodes = 2", "episodes = 100000"),
            ("steps = 600", "steps = 100000000"),
        ],
    );
    let r = Recipe::load(&write_recipe(dir.path(), &at), &usn::registry());
    assert!(r.is_ok(), "{:#}", r.err().unwrap());
}

/// User text echoed in a message (keys, ids, names, values) is clipped: a 200 000-character
/// id, key or value gives a short message ending the quote with `…`.
#[test]
fn long_user_text_is_clipped_in_messages() {
    let dir = tempfile::tempdir().unwrap();
    let long = "x".repeat(200_000);
    let cases: Vec<Vec<(&str, String)>> = vec![
        vec![("id = \"CartPole-v1\"", format!("id = \"{long}\""))],
        vec![("seed = 3", format!("seed = 3\n\"{long}\" = 1"))],
        vec![(
            "params = { epochs = 2,",
            format!("params = {{ {long} = 1, epochs = 2,"),
        )],
        vec![("seeds = [0, 1]", format!("seeds = \"{long}\""))],
        vec![(
            "params = { epochs = 2,",
            format!("params = {{ epochs = \"{long}\","),
        )],
        vec![("kind = \"symmetric\"", format!("kind = \"{long}\""))],
        vec![("learner = \"bc\"", format!("learner = \"{long}\""))],
        vec![("loss = \"ce\"", format!("loss = \"{long}\""))],
        vec![
            ("name = \"BC\"", format!("name = \"{long}\"")),
            ("name = \"BC-USN\"", format!("name = \"{long}\"")),
        ],
        vec![("kind = \"heuristic\"", format!("kind = \"{long}\""))],
        vec![("seed = 3", format!("seed = 3\n{long}"))],
        vec![(
            "kind = \"heuristic\"",
            format!("kind = \"dqn\"\nparams = {{ {long} = 1 }}"),
        )],
        vec![(
            "rates = [0.1, 0.4]",
            format!("rates = [0.1, 0.4]\nparams = {{ {long} = true }}"),
        )],
    ];
    for edits in cases {
        let edits: Vec<(&str, &str)> = edits.iter().map(|(f, t)| (*f, t.as_str())).collect();
        let e = error_in(dir.path(), &edited(dir.path(), &edits));
        assert!(
            e.len() < 2_000 && !e.contains(&"x".repeat(100)) && e.contains("recipe.toml:"),
            "{} characters:\n{}",
            e.len(),
            &e[..e.len().min(1000)]
        );
    }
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

/// The structure of a recipe is explained in words: a section of the wrong type, a missing
/// section or key, a list where one entry was expected.
#[test]
fn structure_errors_are_in_words() {
    let dir = tempfile::tempdir().unwrap();
    let text = format!(
        "env = \"CartPole-v1\"\n{}",
        edited(dir.path(), &[("[env]\nid = \"CartPole-v1\"\n", "")])
    );
    let e = error_in(dir.path(), &text);
    assert!(e.contains("`env` must be a table with `id = \"…\"`"), "{e}");
    assert!(!e.contains("RawEnv") && !e.contains("``"), "{e}");
    let e = error_of("id = \"CartPole-v1\"", "");
    assert!(e.contains("`env.id`: missing key `env.id`"), "{e}");
    assert!(!e.contains("``"), "{e}");
    let e = error_of("[expert]\nkind = \"heuristic\"\n", "");
    assert!(e.contains("`expert`: missing table `[expert]`"), "{e}");
    let text = edited(
        dir.path(),
        &[
            (
                "[[noise]]\nkind = \"symmetric\"",
                "[noise]\nkind = \"symmetric\"",
            ),
            (
                "[[noise]]\nkind = \"state-dependent\"\nrates = [0.1, 0.4]\n",
                "",
            ),
        ],
    );
    let e = error_in(dir.path(), &text);
    assert!(
        e.contains("`noise` must be an array of tables (`[[noise]]` entries)"),
        "{e}"
    );
    let text = format!(
        "demonstrations = 5\n{}",
        edited(dir.path(), &[("[demonstrations]\nsteps = 600\n", "")])
    );
    let e = error_in(dir.path(), &text);
    assert!(e.contains("`demonstrations` must be a table"), "{e}");
}

/// An unknown key does not hide the other problems: unknown keys, wrong types and range
/// errors of every section are reported together.
#[test]
fn an_unknown_key_does_not_hide_later_problems() {
    let dir = tempfile::tempdir().unwrap();
    let text = edited(
        dir.path(),
        &[
            ("seed = 3", "seed = 3\ncolour = \"red\""),
            ("steps = 600", "steps = \"many\""),
            ("rates = [0.0, 0.3]", "rates = [0.0, 1.2]"),
            ("episodes = 2", "episodes = 0"),
        ],
    );
    let e = error_in(dir.path(), &text);
    assert!(e.contains("4 problems in the recipe"), "{e}");
    assert!(
        e.contains("`experiment.colour`: unknown key `colour`"),
        "{e}"
    );
    assert!(
        e.contains("`demonstrations.steps`: expected a non-negative integer, got a string"),
        "{e}"
    );
    assert!(e.contains("`noise[0].rates[1]`"), "{e}");
    assert!(e.contains("`evaluation.episodes`"), "{e}");
}

/// Run the CLI with `args`, killing it after `secs` seconds: (success, stderr).
fn usn_within(args: &[&str], secs: u64) -> (bool, String) {
    use std::io::Read;
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_usn"))
        .args(args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(secs);
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            let mut stderr = String::new();
            child
                .stderr
                .take()
                .unwrap()
                .read_to_string(&mut stderr)
                .unwrap();
            return (status.success(), stderr);
        }
        if std::time::Instant::now() > deadline {
            child.kill().unwrap();
            child.wait().unwrap();
            panic!("`usn {}` still ran after {secs} s", args.join(" "));
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

/// The recipe file is bounded: a device (`/dev/zero`, which used to be read without limit), a
/// directory or a file over 1 MiB is refused at once with a clear message.
#[test]
fn the_recipe_file_is_bounded_and_regular() {
    let dir = tempfile::tempdir().unwrap();
    #[cfg(unix)]
    for cmd in ["validate", "run"] {
        let (ok, stderr) = usn_within(&[cmd, "/dev/zero"], 5);
        assert!(
            !ok && stderr.contains("/dev/zero") && stderr.contains("not a regular file"),
            "{stderr}"
        );
    }
    let (ok, stderr) = usn_within(&["validate", dir.path().to_str().unwrap()], 5);
    assert!(!ok && stderr.contains("not a regular file"), "{stderr}");
    let big = format!(
        "{}\n{}",
        small_recipe(dir.path(), ""),
        "# padding\n".repeat(120_000)
    );
    let path = write_recipe(dir.path(), &big);
    let (ok, stderr) = usn_within(&["validate", path.to_str().unwrap()], 5);
    assert!(!ok && stderr.contains("larger than 1 MiB"), "{stderr}");
    // The library refuses it too, text given directly included.
    let e = Recipe::load(&path, &usn::registry()).err().unwrap();
    assert!(format!("{e:#}").contains("larger than 1 MiB"), "{e:#}");
    let e = Recipe::parse(&path, &big, &usn::registry()).err().unwrap();
    assert!(format!("{e:#}").contains("larger than 1 MiB"), "{e:#}");
}

/// `usn run --threads 0` is rejected with the words a recipe's `threads = 0` gets, before any
/// work (it used to mean every core).
#[test]
fn the_cli_rejects_zero_threads_like_a_recipe() {
    let dir = tempfile::tempdir().unwrap();
    let path = write_recipe(dir.path(), &small_recipe(dir.path(), ""));
    let (ok, stderr) = usn_within(
        &[
            "run",
            path.to_str().unwrap(),
            "--threads",
            "0",
            "--no-progress",
        ],
        120,
    );
    assert!(
        !ok && stderr.contains("expected at least 1 thread (leave it out to use every core)"),
        "{stderr}"
    );
    let (ok, stderr) = usn_within(
        &[
            "run",
            path.to_str().unwrap(),
            "--threads",
            "100000",
            "--no-progress",
        ],
        120,
    );
    assert!(!ok && stderr.contains("at most 1024"), "{stderr}");
    assert!(
        !dir.path().join("out").exists(),
        "`usn run --threads 0` did work"
    );
    let recipe = error_of("seed = 3", "seed = 3\nthreads = 0");
    assert!(
        recipe.contains("expected at least 1 thread (leave it out to use every core)"),
        "{recipe}"
    );
}

/// `experiment.output` and `experiment.cache_dir` are checked at validation, naming the key: a
/// path that exists as a file, one below a file, one that cannot be created. Nothing is
/// created by the check.
#[test]
fn unusable_output_and_cache_paths_are_reported_at_validation() {
    let dir = tempfile::tempdir().unwrap();
    let taken = dir.path().join("taken");
    std::fs::write(&taken, "a file").unwrap();
    let out = dir.path().join("out").display().to_string();
    let cache = dir.path().join("cache").display().to_string();
    let file = taken.display().to_string();
    let below = taken.join("sub").display().to_string();
    let cases = [
        (
            out.as_str(),
            file.as_str(),
            "experiment.output",
            "exists and is not a directory",
        ),
        (
            out.as_str(),
            below.as_str(),
            "experiment.output",
            "not a directory",
        ),
        (
            cache.as_str(),
            file.as_str(),
            "experiment.cache_dir",
            "exists and is not a directory",
        ),
        (
            cache.as_str(),
            below.as_str(),
            "experiment.cache_dir",
            "not a directory",
        ),
        #[cfg(target_os = "linux")]
        (
            cache.as_str(),
            "/proc/usn-cache",
            "experiment.cache_dir",
            "cannot be created",
        ),
        #[cfg(target_os = "linux")]
        (
            out.as_str(),
            "/proc/usn-out/x",
            "experiment.output",
            "cannot be created",
        ),
    ];
    for (from, to, key, words) in cases {
        let text = small_recipe(dir.path(), "").replacen(from, to, 1);
        let e = error_in(dir.path(), &text);
        assert!(
            e.contains(&format!("`{key}`")) && e.contains(words),
            "{key} = {to}: {e}"
        );
    }
    // A read-only folder (only meaningful when not running as root).
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let ro = dir.path().join("ro");
        std::fs::create_dir(&ro).unwrap();
        std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o555)).unwrap();
        if std::fs::write(ro.join("probe"), "").is_err() {
            let text = small_recipe(dir.path(), "").replacen(
                cache.as_str(),
                &ro.join("cache").display().to_string(),
                1,
            );
            let e = error_in(dir.path(), &text);
            assert!(
                e.contains("`experiment.cache_dir`") && e.contains("cannot be created"),
                "{e}"
            );
        }
        std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o755)).unwrap();
    }
    // `usn validate` reports it, and a valid recipe's check creates nothing.
    let path = write_recipe(
        dir.path(),
        &small_recipe(dir.path(), "").replacen(out.as_str(), &file, 1),
    );
    let (ok, stderr) = usn_within(&["validate", path.to_str().unwrap()], 30);
    assert!(!ok && stderr.contains("`experiment.output`"), "{stderr}");
    let path = write_recipe(dir.path(), &small_recipe(dir.path(), ""));
    assert!(Recipe::load(&path, &usn::registry()).is_ok());
    assert!(!dir.path().join("out").exists() && !dir.path().join("cache").exists());
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(left.len(), 3, "the probe left something: {left:?}");
}

/// The recipe is read key by key from the TOML document: inline arrays of tables, dotted keys
/// and `[methods.params]` sub-tables give exactly the recipe (and the trial keys) the plain
/// spelling gives.
#[test]
fn other_toml_spellings_give_the_same_trials() {
    let dir = tempfile::tempdir().unwrap();
    let (out, cache) = (dir.path().join("out"), dir.path().join("cache"));
    let plain = small_recipe(dir.path(), "");
    let other = format!(
        r#"experiment.name = "small"
experiment.seeds = [0, 1]
experiment.output = "{out}"
experiment.cache_dir = "{cache}"
experiment.seed = 3
env = {{ id = "CartPole-v1" }}
expert.kind = "heuristic"
demonstrations = {{ steps = 600 }}
noise = [{{ kind = "symmetric", rates = [0.0, 0.3] }}, {{ kind = "state-dependent", rates = [0.1, 0.4] }}]

[[methods]]
name = "BC"
learner = "bc"
loss = "ce"
[methods.params]
epochs = 2
hidden = [16, 16]

[[methods]]
name = "BC-USN"
learner = "bc"
loss = "usn"
estimator = "entropy"
params.epochs = 2
params.hidden = [16, 16]

[evaluation]
episodes = 2
"#,
        out = out.display(),
        cache = cache.display()
    );
    let keys = |text: &str| {
        let r = Recipe::load(&write_recipe(dir.path(), text), &usn::registry())
            .unwrap_or_else(|e| panic!("{e:#}"));
        let keys: Vec<String> = usn_experiment::runner::trial::expand(&r)
            .into_iter()
            .map(|t| t.key)
            .collect();
        (keys, r.eval_seeds, r.master_seed, r.output, r.cache_dir)
    };
    let (a, b) = (keys(&plain), keys(&other));
    assert_eq!(a.0.len(), 16);
    assert_eq!(a, b);
}

/// Every problem at once (issue: a missing `rates` hid an unknown noise kind; a learner's
/// `params` reported only their first error), with "did you mean …?" for near misses and
/// hints that name the learner's own keys.
#[test]
fn every_problem_is_reported_at_once_with_suggestions() {
    // A missing `rates` next to an unknown kind: both.
    let e = error_of(
        "kind = \"symmetric\"\nrates = [0.0, 0.3]",
        "kind = \"symetric\"",
    );
    assert!(
        e.contains("`noise[0].kind`: unknown noise model `symetric` (did you mean `symmetric`?)"),
        "{e}"
    );
    assert!(e.contains("`noise[0].rates`"), "{e}");
    // Every error inside a learner's params.
    let e = error_of(
        "params = { epochs = 2, hidden = [16, 16] }",
        "params = { epochs = \"two\", hidden = \"wide\", lr = -1.0 }",
    );
    for key in [
        "methods[0].params.epochs",
        "methods[0].params.hidden",
        "methods[0].params.lr",
    ] {
        assert!(e.contains(&format!("`{key}`")), "{key} missing: {e}");
    }
    // Near misses of keys and names.
    let e = error_of("rates = [0.0, 0.3]", "rtaes = [0.0, 0.3]");
    assert!(
        e.contains("unknown key `rtaes` in `noise[0]` (did you mean `rates`?)"),
        "{e}"
    );
    let e = error_of("learner = \"bc\"", "learner = \"bcc\"");
    assert!(
        e.contains("unknown learner `bcc` (did you mean `bc`?)"),
        "{e}"
    );
    // The dropout hint names the learner's own key (GAIL's target is its discriminator).
    let e = error_of(
        "learner = \"bc\"\nloss = \"usn\"\nestimator = \"entropy\"\nparams = { epochs = 2, hidden = [16, 16] }",
        "learner = \"gail\"\nloss = \"usn\"\nestimator = \"mc-dropout\"",
    );
    assert!(
        e.contains("set `disc_dropout` (> 0) in this method's `params`"),
        "{e}"
    );
    let e = error_of("id = \"CartPole-v1\"", "id = \"CartPole-v2\"");
    assert!(
        e.contains("(did you mean `CartPole-v1`?)") || e.contains("(did you mean `CartPole-v0`?)"),
        "{e}"
    );
}
