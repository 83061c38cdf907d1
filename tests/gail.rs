//! End to end: GAIL learns CartPole from clean demonstrations without ever reading the
//! environment's reward; RIL_CO and SAIL-soft train; a recipe of the four methods runs
//! deterministically (parallel == serial) and resumes; validation refuses a loss the
//! baselines would ignore.

mod common;

use std::sync::Arc;
use usn_core::demos::Demonstrations;
use usn_core::env::{CartPole, Env, EnvBuilder, StepOutcome};
use usn_core::eval::{evaluate, mean_std};
use usn_core::learner::TrainContext;
use usn_core::loss::{ActionLoss, PositiveKind};
use usn_experiment::recipe::Recipe;
use usn_gail::learner::Variant;
use usn_gail::params::GailParams;
use usn_gail::GailLearner;

fn demos(steps: usize) -> Demonstrations {
    common::heuristic_demos(&mut CartPole::new(), steps)
}

/// PPO as rl-baselines3-zoo tunes it for CartPole (8 × 32 steps, 20 epochs of one
/// minibatch), a fresh actor (no behavioural cloning: the discriminator alone must teach it).
fn fast(steps: usize) -> GailParams {
    GailParams {
        steps,
        n_steps: 32,
        ppo_epochs: 20,
        minibatches: 1,
        gamma: 0.98,
        gae_lambda: 0.8,
        clip: 0.2,
        ent_coef: 0.0,
        lr: 1e-3,
        bc_epochs: 0,
        disc_batch_size: 256,
        disc_lr: 1e-3,
        aux_weight: 0.0,
        ..GailParams::default()
    }
}

/// CartPole-v1 whose rewards are replaced: by NaN, or by a constant.
struct Rewarded {
    inner: CartPole,
    reward: f64,
}

impl Env for Rewarded {
    fn id(&self) -> &str {
        "CartPole-v1"
    }
    fn observation_dim(&self) -> usize {
        4
    }
    fn num_actions(&self) -> usize {
        2
    }
    fn reset(&mut self, seed: u64) -> anyhow::Result<()> {
        self.inner.reset(seed)
    }
    fn step(&mut self, action: u32) -> anyhow::Result<StepOutcome> {
        let mut s = self.inner.step(action)?;
        s.reward = self.reward;
        Ok(s)
    }
    fn observation(&self) -> &[f32] {
        self.inner.observation()
    }
}

fn builder(reward: Option<f64>) -> EnvBuilder {
    EnvBuilder {
        id: "CartPole-v1".into(),
        params: toml::Table::new(),
        factory: Arc::new(move |_| {
            Ok(match reward {
                None => Box::new(CartPole::new()) as Box<dyn Env>,
                Some(r) => Box::new(Rewarded {
                    inner: CartPole::new(),
                    reward: r,
                }),
            })
        }),
    }
}

fn train(
    params: GailParams,
    variant: Variant,
    loss: &ActionLoss,
    env: &EnvBuilder,
    d: &Demonstrations,
) -> usn_gail::learner::GailOutcome {
    let set = d.training_set(&d.actions, Some(&d.actions));
    let mut ctx = TrainContext::new(&set, loss, 1);
    ctx.env = Some(env);
    GailLearner::new(params, variant)
        .unwrap()
        .train_networks(&ctx)
        .unwrap()
}

fn greedy_return(out: &usn_gail::learner::GailOutcome) -> f64 {
    let mut policy = out.model.actor.greedy_policy();
    let seeds: Vec<u64> = (100..110).collect();
    mean_std(&evaluate(&mut CartPole::new(), policy.as_mut(), &seeds).unwrap()).0
}

/// GAIL from 5,000 clean demonstration steps of the heuristic expert (return 500) reaches a
/// mean greedy return ≥ 450 within 100,000 agent steps on at least two of three training
/// seeds, and learns on all three (≥ 250; one PPO run of 100 K steps can still be caught in a
/// poor basin: seed 1 reads 302.8 in portable arithmetic, 500 in native, while seeds 2–6 read
/// 500 in portable and 483.8–500 in native); the discriminator's accuracy and the agent's
/// (reported) return are recorded per iteration.
#[test]
fn gail_on_clean_cartpole_reaches_450() {
    let d = demos(5000);
    let ce = ActionLoss::Positive(PositiveKind::Ce);
    let runs: Vec<_> = (1..=3u64)
        .map(|seed| {
            let set = d.training_set(&d.actions, Some(&d.actions));
            let mut ctx = TrainContext::new(&set, &ce, seed);
            let env = builder(None);
            ctx.env = Some(&env);
            GailLearner::new(fast(100_000), Variant::Gail)
                .unwrap()
                .train_networks(&ctx)
                .unwrap()
        })
        .collect();
    let returns: Vec<f64> = runs.iter().map(greedy_return).collect();
    assert!(
        returns.iter().filter(|&&r| r >= 450.0).count() >= 2 && returns.iter().all(|&r| r >= 250.0),
        "mean greedy returns {returns:?}"
    );
    let out = &runs[0];
    assert_eq!(out.epochs.len(), 100_000 / 256);
    let e = &out.epochs[10];
    for key in [
        "disc_acc_expert",
        "disc_acc_agent",
        "disc_reward",
        "ppo_entropy",
    ] {
        assert!(e.extra.contains_key(key), "{key}: {e:?}");
    }
}

/// The reward is the discriminator's: environments whose rewards are all NaN, or all 7,
/// give bit-identical agents and discriminators, for each of the four methods.
#[test]
fn the_environment_reward_is_never_read() {
    let d = demos(600);
    let usn = ActionLoss::Usn {
        config: Default::default(),
        estimator: Arc::new(usn_core::uncertainty::Ece::default()),
    };
    let ce = ActionLoss::Positive(PositiveKind::Ce);
    let cases = [
        (Variant::Gail, &ce, 0.0),
        (Variant::Gail, &usn, 1.0),
        (Variant::RilCo, &ce, 0.0),
        (Variant::SailSoft, &ce, 0.0),
    ];
    for (variant, loss, aux) in cases {
        let params = GailParams {
            aux_weight: aux,
            bc_epochs: 1,
            ..fast(2048)
        };
        let a = train(params.clone(), variant, loss, &builder(Some(f64::NAN)), &d);
        let b = train(params, variant, loss, &builder(Some(7.0)), &d);
        let weights = |o: &usn_gail::learner::GailOutcome| {
            let (h, f_d, f_l) = o.discriminator.parts();
            (
                o.model.actor.named_parameters(),
                o.model.critic.named_parameters(),
                h.named_parameters(),
                f_d.named_parameters(),
                f_l.named_parameters(),
            )
        };
        assert_eq!(weights(&a), weights(&b), "{variant:?}");
        // The agent's return is reported from the environment (NaN here, 7 per step there).
        let ret = |o: &usn_gail::learner::GailOutcome| {
            o.epochs
                .iter()
                .find_map(|e| e.extra.get("agent_return").copied())
        };
        assert!(ret(&a).is_none_or(f64::is_nan), "{variant:?}");
    }
}

fn recipe_text(dir: &std::path::Path, extra: &str) -> String {
    format!(
        r#"
[experiment]
name = "gail-small"
seeds = [0, 1]
output = "{out}"
cache_dir = "{cache}"

[env]
id = "CartPole-v1"

[expert]
kind = "heuristic"

[demonstrations]
steps = 600

[[noise]]
kind = "symmetric"
rates = [0.3]

[[methods]]
name = "GAIL"
learner = "gail"
loss = "ce"
params = {{ steps = 1024, n_steps = 64, aux_weight = 0.0, bc_epochs = 1 {extra} }}

[[methods]]
name = "GAIL-USN"
learner = "gail"
loss = "usn"
params = {{ steps = 1024, n_steps = 64, bc_epochs = 1 }}

[[methods]]
name = "RIL_CO"
learner = "ril-co"
loss = "ce"
params = {{ steps = 1024, n_steps = 64, bc_epochs = 1 }}

[[methods]]
name = "SAIL-soft"
learner = "sail-soft"
loss = "ce"
params = {{ steps = 1024, n_steps = 64, bc_epochs = 1 }}

[evaluation]
episodes = 2
"#,
        out = dir.join("out").display(),
        cache = dir.join("cache").display()
    )
}

#[test]
fn a_gail_recipe_is_deterministic_and_resumes() {
    let run = common::recipe_resumes_and_matches_parallel(|dir| recipe_text(dir, ""), 3, 8);
    let (x, serial) = (&run.records, &run.serial);
    // Two iterations each, with the learners' own metrics, drawn as learning curves.
    assert!(x.iter().all(|r| r.epochs.len() == 2));
    assert!(x
        .iter()
        .filter(|r| r.method == "SAIL-soft")
        .all(|r| r.epochs[0].extra.contains_key("sail_weight")));
    assert!(x
        .iter()
        .filter(|r| r.method == "GAIL-USN")
        .all(|r| r.epochs[0].u.is_some()));
    let figures = serial.output.join("figures");
    assert!(figures.join("learner_curves_symmetric.svg").exists());
    let summary = std::fs::read_to_string(serial.output.join("summary.md")).unwrap();
    assert!(
        summary.contains("learner_curves_symmetric.svg"),
        "{summary}"
    );
}

#[test]
fn bad_gail_methods_are_rejected_at_validation_naming_the_key() {
    let registry = usn::registry();
    let dir = tempfile::tempdir().unwrap();
    let load = |text: &str| {
        format!(
            "{:#}",
            Recipe::load(&common::write_recipe(dir.path(), text), &registry)
                .err()
                .unwrap()
        )
    };
    let err = load(&recipe_text(dir.path(), ", clip = 1.5"));
    assert!(err.contains("methods[0].params.clip"), "{err}");
    let err = load(&recipe_text(dir.path(), ", n_evns = 4"));
    assert!(err.contains("unknown field `n_evns`"), "{err}");
    let err = load(&recipe_text(dir.path(), "").replacen("steps = 1024", "steps = 100", 1));
    assert!(err.contains("less than one rollout"), "{err}");
    // RIL_CO's classifiers have their own loss: USN would change nothing.
    let text = recipe_text(dir.path(), "").replacen(
        "learner = \"ril-co\"\nloss = \"ce\"",
        "learner = \"ril-co\"\nloss = \"usn\"",
        1,
    );
    let err = load(&text);
    assert!(err.contains("methods[2].loss"), "{err}");
    assert!(
        err.contains("trains no network with the recipe's loss"),
        "{err}"
    );
}
