//! Experts' context (`ExpertArgs`): a factory sees the recipe's `[env] params`, a way to build the
//! recipe's environment and its `cache_dir`; validation only checks, the expert is built when the
//! demonstrations are collected; `dqn` serves environments registered after it.

mod common;

use common::{small_recipe, write_recipe};
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use usn_core::env::CartPole;
use usn_core::expert::CartPoleHeuristic;
use usn_core::registry::{Registry, ANY_ENV};
use usn_experiment::recipe::Recipe;
use usn_experiment::runner::demonstrations;

/// The registry plus `Tagged-v0`, a CartPole that takes one parameter, `tag` (an integer).
fn registry() -> Registry {
    let mut r = usn::registry();
    r.register_env("Tagged-v0", "CartPole with a `tag` parameter", |p| {
        for (k, v) in p {
            anyhow::ensure!(
                k == "tag" && v.is_integer(),
                "Tagged-v0: bad parameter `{k}`"
            );
        }
        Ok(Box::new(CartPole::new()))
    });
    r
}

/// `small_recipe` on `Tagged-v0` with `tag = 7` and the expert `kind` / `params`.
fn tagged_recipe(dir: &std::path::Path, expert: &str) -> PathBuf {
    let text = small_recipe(dir, "")
        .replacen(
            "id = \"CartPole-v1\"",
            "id = \"Tagged-v0\"\nparams = { tag = 7 }",
            1,
        )
        .replacen("kind = \"heuristic\"", expert, 1);
    write_recipe(dir, &text)
}

#[derive(Default)]
struct Seen {
    checks: AtomicUsize,
    builds: AtomicUsize,
    /// (env id, env params, cache dir, params) of each call.
    args: Mutex<Vec<(String, toml::Table, PathBuf, toml::Table)>>,
}

#[test]
fn an_expert_factory_receives_the_recipes_env_params_and_cache_dir() {
    let seen = Arc::new(Seen::default());
    let mut r = registry();
    let (c, b) = (seen.clone(), seen.clone());
    r.register_expert(
        "probe",
        "records what it receives",
        &[ANY_ENV],
        move |a| {
            c.checks.fetch_add(1, Ordering::SeqCst);
            c.args.lock().unwrap().push((
                a.env.id.clone(),
                a.env.params.clone(),
                a.cache_dir.into(),
                a.params.clone(),
            ));
            match a.params.get("level").and_then(|v| v.as_integer()) {
                Some(1..=3) => Ok(()),
                _ => Err("`level` must be 1, 2 or 3".into()),
            }
        },
        move |a| {
            b.builds.fetch_add(1, Ordering::SeqCst);
            b.args.lock().unwrap().push((
                a.env.id.clone(),
                a.env.params.clone(),
                a.cache_dir.into(),
                a.params.clone(),
            ));
            let env = a.env.build()?; // built with the recipe's params (`tag = 7`)
            assert_eq!(env.num_actions(), 2);
            Ok(Box::new(CartPoleHeuristic))
        },
    );
    let dir = tempfile::tempdir().unwrap();
    let path = tagged_recipe(dir.path(), "kind = \"probe\"\nparams = { level = 2 }");
    let recipe = Recipe::load(&path, &r).unwrap();
    assert_eq!(
        (
            seen.checks.load(Ordering::SeqCst),
            seen.builds.load(Ordering::SeqCst)
        ),
        (1, 0),
        "validation checks the expert and does not build it"
    );
    let (demos, _) = demonstrations(&recipe).unwrap();
    assert_eq!(demos.meta.expert_id, "probe");
    assert_eq!(seen.builds.load(Ordering::SeqCst), 1);
    let (_, source) = demonstrations(&recipe).unwrap();
    assert_eq!(
        (source, seen.builds.load(Ordering::SeqCst)),
        (usn_core::demos::cache::DemosOrigin::Cached, 1),
        "cached demonstrations need no expert"
    );
    let mut tag = toml::Table::new();
    tag.insert("tag".into(), toml::Value::Integer(7));
    let mut level = toml::Table::new();
    level.insert("level".into(), toml::Value::Integer(2));
    let want = (
        "Tagged-v0".to_string(),
        tag,
        dir.path().join("cache"),
        level,
    );
    let args = seen.args.lock().unwrap();
    assert_eq!(args.len(), 2);
    assert!(args.iter().all(|a| *a == want), "{:?}", *args);
    drop(args);

    // The check's message is reported at `expert.params`.
    let path = tagged_recipe(dir.path(), "kind = \"probe\"\nparams = { level = 9 }");
    let e = format!("{:#}", Recipe::load(&path, &r).err().unwrap());
    assert!(
        e.contains("`expert.params`: `level` must be 1, 2 or 3"),
        "{e}"
    );
}

/// `dqn` serves an environment registered after it; it is built with the recipe's env params,
/// and its network is cached under the recipe's `cache_dir/experts/` with those params.
#[test]
fn dqn_trains_on_an_env_registered_later_with_its_params_under_the_cache_dir() {
    let r = registry();
    assert_eq!(r.experts_for("Tagged-v0"), vec!["dqn"]);
    let dir = tempfile::tempdir().unwrap();
    let path = tagged_recipe(
        dir.path(),
        "kind = \"dqn\"\nparams = { train_steps = 300, learning_starts = 200, batch_size = 32, \
         hidden = [16], eval_episodes = 1 }",
    );
    let recipe = Recipe::load(&path, &r).unwrap();
    let experts = dir.path().join("cache/experts");
    assert!(!experts.exists(), "validation trains nothing");
    demonstrations(&recipe).unwrap();
    let metas: Vec<PathBuf> = std::fs::read_dir(&experts)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    assert_eq!(metas.len(), 1, "{metas:?}");
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&metas[0]).unwrap()).unwrap();
    assert_eq!(meta["env"], "Tagged-v0");
    assert_eq!(meta["env_params"]["tag"], 7);
    assert!(metas[0].with_extension("safetensors").exists());
    let params: usn_core::expert::dqn::DqnParams =
        serde_json::from_value(meta["params"].clone()).unwrap();
    let mut tag = toml::Table::new();
    tag.insert("tag".into(), toml::Value::Integer(7));
    assert_eq!(
        metas[0].file_stem().unwrap().to_str().unwrap(),
        usn_core::expert::dqn::cache_key("Tagged-v0", &tag, &params),
        "the key covers the env params"
    );
}
