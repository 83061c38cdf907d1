//! The correlation study (method §8) end to end on a small CartPole recipe.

mod common;

use common::{small_recipe, write_recipe};
use usn_experiment::recipe::Recipe;
use usn_experiment::study;

fn study_recipe(dir: &std::path::Path, estimators: &str, dropout: &str) -> String {
    small_recipe(dir, "")
        .replace("rates = [0.0, 0.3]", "rates = [0.1, 0.2, 0.3, 0.4, 0.5]")
        .replace(
            "params = { epochs = 2, hidden = [16, 16] }",
            &format!("params = {{ epochs = 10, {dropout} }}"),
        )
        .replace("steps = 600", "steps = 2000")
        + &format!("\n[study]\nmethod = \"BC\"\nestimators = {estimators}\nbatch_size = 50\n")
}

#[test]
fn ece_tracks_the_noise_and_label_free_estimators_do_not() {
    let dir = tempfile::tempdir().unwrap();
    let text = study_recipe(
        dir.path(),
        r#"["ece", "max-prob", "mc-dropout"]"#,
        "dropout = 0.1",
    );
    let recipe = Recipe::load(&write_recipe(dir.path(), &text), &usn::registry()).unwrap();
    let r = study::run(&recipe).unwrap();
    assert_eq!(r.estimators, ["ece", "max-prob", "mc-dropout"]);
    // 2000 steps / 50 = 40 batches per rate; symmetric has 5 rates, state-dependent 2.
    assert_eq!(r.batches.len(), 40 * 5 + 40 * 2);
    let sym = r.correlations[0][0];
    assert!(
        sym.u_eps.unwrap() > 0.7 && sym.u_loss.unwrap() > 0.7,
        "ECE on symmetric noise: {sym:?}"
    );
    assert!(sym.loss_eps.unwrap() > 0.7, "{sym:?}");
    // MaxProb never looks at the labels, and every rate sees the same batches of states:
    // U is the same at every ε, so it cannot rank ε (ties everywhere: ρ = 0).
    assert_eq!(r.correlations[1][0].u_eps, Some(0.0));
    assert!(r.batches.iter().all(|b| (0.0..1.0).contains(&b.u[2])));

    let out = study::write(&recipe, &r).unwrap();
    let md = std::fs::read_to_string(out.join("study.md")).unwrap();
    assert!(
        md.contains("| ece |") && md.contains("symmetric: C(U, ε)"),
        "{md}"
    );
    assert_eq!(
        std::fs::read_to_string(out.join("study.csv"))
            .unwrap()
            .lines()
            .count(),
        1 + r.batches.len()
    );
    for e in ["ece", "max-prob", "mc-dropout"] {
        let svg = std::fs::read_to_string(out.join(format!("figures/study_{e}.svg"))).unwrap();
        assert!(
            svg.contains("L_pos") && svg.contains(&format!("U ({e})")),
            "{e}"
        );
    }
    // Deterministic.
    assert_eq!(study::run(&recipe).unwrap(), r);
}

#[test]
fn mc_dropout_without_dropout_is_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let text = study_recipe(dir.path(), r#"["ece", "mc-dropout"]"#, "dropout = 0.0");
    let e = format!(
        "{:#}",
        Recipe::load(&write_recipe(dir.path(), &text), &usn::registry())
            .err()
            .unwrap()
    );
    assert!(
        e.contains("`study.estimators[1]`: `mc-dropout` needs a target model with dropout"),
        "{e}"
    );
    let text = study_recipe(dir.path(), r#"["ece"]"#, "dropout = 0.0")
        .replace("method = \"BC\"", "method = \"BCX\"");
    let e = format!(
        "{:#}",
        Recipe::load(&write_recipe(dir.path(), &text), &usn::registry())
            .err()
            .unwrap()
    );
    assert!(e.contains("`study.method`: no method called `BCX`"), "{e}");
}

/// The study on BCQ's generative model G (the paper's Table 3 layout): `Trained::target` of the
/// `bcq` learner is what the estimators inspect.
#[test]
fn the_study_inspects_bcqs_generative_model() {
    let dir = tempfile::tempdir().unwrap();
    let text = study_recipe(dir.path(), r#"["ece", "mc-dropout"]"#, "dropout = 0.1")
        .replace("id = \"CartPole-v1\"", "id = \"CartPole-v0\"")
        .replace(
            "name = \"BC\"\nlearner = \"bc\"\nloss = \"ce\"\nparams = { epochs = 10, dropout = 0.1 }",
            "name = \"BC\"\nlearner = \"bcq\"\nloss = \"ce\"\nparams = { updates = 1500, dropout = 0.1 }",
        );
    assert!(text.contains("learner = \"bcq\""), "{text}");
    let recipe = Recipe::load(&write_recipe(dir.path(), &text), &usn::registry()).unwrap();
    let r = study::run(&recipe).unwrap();
    assert_eq!(r.batches.len(), 40 * 5 + 40 * 2);
    // G imitates the labels like BC's policy: its loss and ECE rise with symmetric noise.
    let sym = r.correlations[0][0];
    assert!(sym.loss_eps.unwrap() > 0.7, "{sym:?}");
    assert!(sym.u_eps.unwrap() > 0.5, "ECE on symmetric noise: {sym:?}");
    let out = study::write(&recipe, &r).unwrap();
    assert!(std::fs::read_to_string(out.join("study.md"))
        .unwrap()
        .contains("| ece |"));
}

/// The study on GAIL's discriminator (the paper's Table 2 layout): the auxiliary action head
/// `f_l∘h`, pre-trained with its CE on the clean pairs while the discriminator learns, is
/// what the estimators inspect; the agent needs the environment even here.
#[test]
fn the_study_inspects_gails_auxiliary_head() {
    let dir = tempfile::tempdir().unwrap();
    let gail = "params = { steps = 8192, n_steps = 32, bc_epochs = 2, disc_batch_size = 256, \
                disc_lr = 1e-3, disc_dropout = 0.1 }";
    let text = study_recipe(dir.path(), r#"["ece", "mc-dropout"]"#, "dropout = 0.1")
        .replace("learner = \"bc\"", "learner = \"gail\"")
        .replace("params = { epochs = 10, dropout = 0.1 }", gail);
    assert!(text.contains("learner = \"gail\""), "{text}");
    let recipe = Recipe::load(&write_recipe(dir.path(), &text), &usn::registry()).unwrap();
    let r = study::run(&recipe).unwrap();
    assert_eq!(r.batches.len(), 40 * 5 + 40 * 2);
    // The head imitates the demonstrations' labels: its loss rises with symmetric noise.
    let sym = r.correlations[0][0];
    assert!(sym.loss_eps.unwrap() > 0.7, "{sym:?}");
    let out = study::write(&recipe, &r).unwrap();
    assert!(std::fs::read_to_string(out.join("study.md"))
        .unwrap()
        .contains("| mc-dropout |"));
}
