//! The gymnasium bridge (`--features gym`): `gym:<id>` environments (LunarLander, Atari with
//! `atari = true`), gymnasium's LunarLander heuristic, the messages for a missing package or a mismatched venv, and the step rate;
//! Minari datasets (`tests/minari/`).
//!
//! Needs a venv with `requirements.txt` installed: `VIRTUAL_ENV`, `USN_PYTHON_VENV` or `./.venv`
//! (`tests/run-all.sh` creates it).
#![cfg(feature = "gym")]

mod minari;

use std::path::Path;
use std::process::Command;
use usn_core::env::{CartPole, Env};
use usn_core::eval::{episode_return, mean_std};
use usn_gym::pyo3::prelude::*;
use usn_gym::GymEnv;

fn make(id: &str) -> Box<dyn Env> {
    let r = usn::registry();
    let entry = r.env(id).unwrap_or_else(|| panic!("{id} not registered"));
    (entry.make)(&toml::Table::new()).unwrap_or_else(|e| panic!("{id}: {e:#}"))
}

#[test]
fn cartpole_through_the_bridge_follows_the_native_dynamics() {
    let mut gym = GymEnv::make("gym:CartPole-v1", &toml::Table::new()).unwrap();
    assert_eq!(
        (gym.id(), gym.observation_dim(), gym.num_actions()),
        ("gym:CartPole-v1", 4, 2)
    );
    let mut native = CartPole::new();
    let mut expert = usn_core::expert::CartPoleHeuristic;
    for seed in [0, 7] {
        gym.reset(seed).unwrap();
        // Start the native CartPole from gymnasium's float64 state.
        let state: [f64; 4] = Python::attach(|py| {
            let s = gym
                .py_env()
                .bind(py)
                .getattr("unwrapped")?
                .getattr("state")?;
            s.call_method0("tolist")?.extract::<Vec<f64>>()
        })
        .unwrap()
        .try_into()
        .unwrap();
        native.set_state(state);
        assert_eq!(gym.observation(), native.observation());
        let mut steps = 0;
        loop {
            use usn_core::policy::Policy;
            let a = expert.act(gym.observation());
            let (g, n) = (gym.step(a).unwrap(), native.step(a).unwrap());
            steps += 1;
            assert_eq!(
                (g.reward, g.terminated),
                (n.reward, n.terminated),
                "step {steps}"
            );
            assert_eq!(gym.observation(), native.observation(), "step {steps}");
            if g.done() {
                assert_eq!(g.truncated, n.truncated);
                break;
            }
        }
        assert_eq!(
            steps, 500,
            "the heuristic balances the pole for the full episode"
        );
    }
}

#[test]
fn lunarlander_makes_resets_and_runs_an_episode() {
    let mut env = make("gym:LunarLander-v3");
    assert_eq!((env.observation_dim(), env.num_actions()), (8, 4));
    env.reset(3).unwrap();
    let first = env.observation().to_vec();
    env.reset(3).unwrap();
    assert_eq!(
        env.observation(),
        first.as_slice(),
        "reset is a function of the seed"
    );
    let mut steps = 0;
    while !env.step(0).unwrap().done() {
        steps += 1;
        assert!(steps < 1000, "a free fall ends");
    }
    assert!(env.step(4).is_err(), "action 4 is out of range");
}

#[test]
fn lunarlander_heuristic_lands() {
    let r = usn::registry();
    let mut env = make("gym:LunarLander-v3");
    let expert = r.expert("heuristic", "gym:LunarLander-v3").unwrap();
    let none = toml::Table::new();
    let env_builder = usn_core::env::EnvBuilder {
        id: "gym:LunarLander-v3".into(),
        params: none.clone(),
        factory: r.env("gym:LunarLander-v3").unwrap().make,
    };
    let args = usn_core::expert::ExpertArgs {
        env: &env_builder,
        cache_dir: Path::new("/nonexistent"),
        params: &none,
    };
    (expert.check)(&args).unwrap();
    let mut policy = (expert.make)(&args).unwrap();
    let seeds: Vec<u64> = match std::env::var("USN_GYM_HEURISTIC_SEEDS") {
        Ok(n) => (0..n.parse().unwrap()).collect(),
        Err(_) => vec![0, 1, 2],
    };
    let returns: Vec<f64> = seeds
        .iter()
        .map(|&s| episode_return(env.as_mut(), policy.as_mut(), s).unwrap())
        .collect();
    let (mean, std) = mean_std(&returns);
    eprintln!("LunarLander heuristic over seeds {seeds:?}: {mean:.1} ± {std:.1} ({returns:.1?})");
    for (s, ret) in seeds.iter().zip(&returns).take(3) {
        assert!(*ret > 200.0, "seed {s}: return {ret}");
    }
}

fn make_with(id: &str, params: &str) -> anyhow::Result<Box<dyn Env>> {
    let r = usn::registry();
    (r.env(id).unwrap().make)(&params.parse::<toml::Table>().unwrap())
}

#[test]
fn atari_preprocessing_gives_four_stacked_84x84_frames() {
    let mut env = make_with("gym:ALE/Qbert-v5", "atari = true").unwrap();
    assert_eq!(env.observation_shape(), vec![4, 84, 84]);
    assert_eq!((env.observation_dim(), env.num_actions()), (4 * 84 * 84, 6));
    let run = |env: &mut dyn Env| {
        env.reset(11).unwrap();
        let mut total = 0.0;
        for t in 0..60u32 {
            let out = env.step(t % 6).unwrap();
            total += out.reward;
            if out.done() {
                break;
            }
        }
        (env.observation().to_vec(), total)
    };
    let (obs, ret) = run(env.as_mut());
    assert!(
        obs.iter().all(|v| (0.0..=1.0).contains(v)),
        "scaled to [0, 1]"
    );
    // Every value is exactly k / 255 (numpy's float32 division): demonstrations and the
    // replay hold these frames as bytes, bit-exactly.
    assert!(usn_core::obs::is_u8_exact(&obs), "frames of k / 255");
    let bytes = usn_core::obs::Observations::from_f32(obs.clone(), obs.len());
    assert_eq!(bytes.encoding(), usn_core::obs::Encoding::U8);
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&bytes.to_f32_vec()), bits(&obs));
    // Frames differ across the stack once the game moves, and the screen is not blank.
    let frame = 84 * 84;
    assert_ne!(obs[..frame], obs[3 * frame..]);
    assert!(obs[3 * frame..].iter().any(|&v| v > 0.0));
    assert_eq!(
        run(env.as_mut()),
        (obs, ret),
        "a function of the reset seed"
    );
    assert!(env.step(6).is_err(), "action 6 is out of range");
}

#[test]
fn atari_option_errors_name_the_problem() {
    let err = format!(
        "{:#}",
        make_with("gym:CartPole-v1", "atari = true").err().unwrap()
    );
    assert!(err.contains("for `gym:ALE/<game>` ids"), "{err}");
    let err = format!(
        "{:#}",
        make_with("gym:ALE/Qbert-v5", "atari = 1").err().unwrap()
    );
    assert!(err.contains("`atari` must be true or false"), "{err}");
    let err = format!(
        "{:#}",
        make_with("gym:ALE/Qbert-v5", "atari = true\nframeskip = 4")
            .err()
            .unwrap()
    );
    assert!(err.contains("needs `frameskip = 1`"), "{err}");
    // Without the option the raw ALE environment (RGB frames) is made.
    let raw = make_with("gym:ALE/Qbert-v5", "").unwrap();
    assert_eq!(raw.observation_shape(), vec![210, 160, 3]);
}

#[test]
fn non_discrete_action_spaces_are_rejected() {
    let r = usn::registry();
    let err = (r.env("gym:Pendulum-v1").unwrap().make)(&toml::Table::new())
        .err()
        .expect("Pendulum has a Box action space");
    let msg = format!("{err:#}");
    assert!(
        msg.contains("supports only Discrete action spaces"),
        "{msg}"
    );
    assert!(msg.contains("Box("), "{msg}");
}

fn validate_with_venv(venv: &Path) -> String {
    let dir = tempfile::tempdir().unwrap();
    let recipe = dir.path().join("r.toml");
    std::fs::write(
        &recipe,
        include_str!("../examples/recipes/lunarlander-bc-symmetric.toml"),
    )
    .unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_usn"))
        .args(["validate", recipe.to_str().unwrap()])
        .env("USN_PYTHON_VENV", venv)
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert!(!out.status.success());
    String::from_utf8(out.stderr).unwrap()
}

#[test]
fn a_venv_without_gymnasium_gets_one_message_with_the_fix() {
    let dir = tempfile::tempdir().unwrap();
    let venv = dir.path().join("bare");
    let linked = usn_gym::python::LINKED_PYTHON;
    // The venv must be of the linked Python; the one the tests run in is.
    usn_gym::python::python().unwrap();
    let base = Python::attach(|py| -> PyResult<String> {
        py.import("sys")?.getattr("_base_executable")?.extract()
    })
    .unwrap();
    let made = Command::new(&base)
        .args(["-m", "venv", "--without-pip", venv.to_str().unwrap()])
        .status()
        .unwrap();
    assert!(made.success(), "{base} -m venv failed");
    let err = validate_with_venv(&venv);
    assert_eq!(err.matches("needs the Python package").count(), 1, "{err}");
    assert!(err.contains("Python package `gymnasium`"), "{err}");
    assert!(
        err.contains(&format!("{}/bin/python", venv.display())),
        "{err}"
    );
    assert!(err.contains(&format!("Python {linked}")), "{err}");
    assert!(
        err.contains(&format!(
            "`{}/bin/pip install -r requirements.txt`",
            venv.display()
        )),
        "{err}"
    );
    assert!(err.contains("from USN_PYTHON_VENV"), "{err}");
}

#[test]
fn a_venv_without_box2d_names_box2d() {
    // A venv that sees this venv's packages (a .pth file) but whose own `Box2D` is missing
    // (a stand-in raising the ModuleNotFoundError of a missing module shadows the real one).
    usn_gym::python::python().unwrap();
    let (base, site) = Python::attach(|py| -> PyResult<(String, String)> {
        let sys = py.import("sys")?;
        let site: Vec<String> = py
            .import("site")?
            .call_method0("getsitepackages")?
            .extract()?;
        Ok((sys.getattr("_base_executable")?.extract()?, site[0].clone()))
    })
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let venv = dir.path().join("nobox");
    let made = Command::new(&base)
        .args(["-m", "venv", "--without-pip", venv.to_str().unwrap()])
        .status()
        .unwrap();
    assert!(made.success());
    let linked = usn_gym::python::LINKED_PYTHON;
    let own_site = venv.join(format!("lib/python{linked}/site-packages"));
    std::fs::write(own_site.join("parent.pth"), format!("{site}\n")).unwrap();
    std::fs::create_dir(own_site.join("Box2D")).unwrap();
    std::fs::write(
        own_site.join("Box2D/__init__.py"),
        "raise ModuleNotFoundError(\"No module named 'Box2D'\", name='Box2D')\n",
    )
    .unwrap();
    let err = validate_with_venv(&venv);
    assert_eq!(err.matches("needs the Python package").count(), 1, "{err}");
    assert!(
        err.contains("Python package `Box2D (gymnasium[box2d])`"),
        "{err}"
    );
    assert!(
        err.contains(&format!(
            "`{}/bin/pip install -r requirements.txt`",
            venv.display()
        )),
        "{err}"
    );
}

#[test]
fn a_venv_of_another_python_version_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("pyvenv.cfg"),
        "home = /x\nversion = 2.7.18\n",
    )
    .unwrap();
    let err = validate_with_venv(dir.path());
    assert!(
        err.contains("is Python 2.7, but usn was built against Python 3."),
        "{err}"
    );
    let err = validate_with_venv(&dir.path().join("missing"));
    assert!(
        err.contains("is not a Python venv (no pyvenv.cfg)"),
        "{err}"
    );
}

/// Steps per second of `gym:CartPole-v1` through the bridge and in a pure Python loop (the same
/// interpreter, the same policy: alternate actions, reset when done); the best of 3 alternating
/// rounds each, as the machine may be loaded. Run with
/// `cargo test --release --features gym --test gym_bridge -- --ignored --nocapture step_rate`.
#[test]
#[ignore]
fn step_rate() {
    const STEPS: usize = 100_000;
    let mut env = GymEnv::make("gym:CartPole-v1", &toml::Table::new()).unwrap();
    let python_loop = Python::attach(|py| -> PyResult<Py<PyAny>> {
        let code = c"
import gymnasium, time
def rate(n):
    env = gymnasium.make('CartPole-v1')
    env.reset(seed=0)
    seed = 0
    t = time.perf_counter()
    for i in range(n):
        obs, r, term, trunc, info = env.step(i % 2)
        if term or trunc:
            seed += 1
            env.reset(seed=seed)
    return n / (time.perf_counter() - t)
";
        let globals = usn_gym::pyo3::types::PyDict::new(py);
        py.run(code, Some(&globals), None)?;
        Ok(globals.get_item("rate")?.unwrap().unbind())
    })
    .unwrap();
    let (mut bridge, mut python) = (0f64, 0f64);
    for _ in 0..3 {
        env.reset(0).unwrap();
        let t = std::time::Instant::now();
        let mut seed = 0;
        for i in 0..STEPS {
            if env.step((i % 2) as u32).unwrap().done() {
                seed += 1;
                env.reset(seed).unwrap();
            }
        }
        bridge = bridge.max(STEPS as f64 / t.elapsed().as_secs_f64());
        let p: f64 = Python::attach(|py| python_loop.bind(py).call1((STEPS,))?.extract()).unwrap();
        python = python.max(p);
    }
    eprintln!(
        "gym:CartPole-v1 steps/s: bridge {bridge:.0}, pure Python {python:.0}, ratio {:.3}",
        bridge / python
    );
}

/// A shipped recipe's text with its cache in `dir` (so a test trains and collects afresh).
fn with_cache_dir(recipe: &str, dir: &Path) -> String {
    recipe.replacen(
        "[experiment]",
        &format!("[experiment]\ncache_dir = \"{}\"", dir.display()),
        1,
    )
}

/// Runs a tiny Atari recipe (`text`, writing to `output`) smaller still, in `dir`: its
/// 1 000-step DQN expert trained for 240 steps, 64 demonstration steps, one evaluation
/// episode, then `adjust` for the recipe's own keys; one thread.
fn run_tiny_atari(
    text: &str,
    output: &str,
    dir: &Path,
    adjust: impl FnOnce(String) -> String,
) -> (
    usn_experiment::recipe::Recipe,
    usn_experiment::runner::RunReport,
) {
    let text = with_cache_dir(text, dir)
        .replacen(
            &format!("output = \"{output}\""),
            &format!("output = \"{}\"", dir.join("out").display()),
            1,
        )
        .replacen("train_steps = 1000", "train_steps = 240", 1)
        .replacen("learning_starts = 500", "learning_starts = 200", 1)
        .replacen("steps = 500", "steps = 64", 1)
        .replacen("episodes = 2\n", "episodes = 1\n", 1);
    assert!(text.contains("train_steps = 240") && text.contains("steps = 64"));
    let text = adjust(text);
    let path = dir.join("r.toml");
    std::fs::write(&path, &text).unwrap();
    let recipe = usn_experiment::recipe::Recipe::load(&path, &usn::registry()).unwrap();
    let report = usn_experiment::runner::run(
        &recipe,
        &usn_experiment::runner::RunOptions {
            threads: Some(1),
            ..Default::default()
        },
    )
    .unwrap();
    (recipe, report)
}

/// Every trial in `out` of a [`run_tiny_atari`] run: two epoch records, each with a finite
/// `field`, and one evaluation return.
fn check_tiny_trials(out: &Path, field: &str) {
    let trials = std::fs::read_to_string(out.join("trials.jsonl")).unwrap();
    for line in trials.lines() {
        let t: serde_json::Value = serde_json::from_str(line).unwrap();
        let epochs = t["epochs"].as_array().unwrap();
        assert_eq!(epochs.len(), 2);
        assert!(epochs
            .iter()
            .all(|e| e[field].as_f64().unwrap().is_finite()));
        assert_eq!(t["returns"].as_array().unwrap().len(), 1);
    }
}

/// `[expert] kind = "dqn"` on `gym:LunarLander-v3`: validation trains nothing, and a few hundred
/// training steps through the bridge (the recipe's env params reach the environment) build a
/// policy and cache it under the recipe's `cache_dir/experts/`.
#[test]
fn dqn_expert_trains_through_the_bridge() {
    let dir = tempfile::tempdir().unwrap();
    let text = with_cache_dir(
        include_str!("../examples/recipes/lunarlander-bc-symmetric-dqn.toml"),
        dir.path(),
    )
    .replacen(
        "id = \"gym:LunarLander-v3\"",
        "id = \"gym:LunarLander-v3\"\nparams = { max_episode_steps = 50 }",
        1,
    );
    let tiny = "params = { hidden = [32], train_steps = 300, learning_starts = 200, batch_size = \
                32, train_freq = 4, double_dqn = true, checkpoint_every = 150, \
                checkpoint_episodes = 1, eval_episodes = 1 }";
    let text = text
        .lines()
        .map(|l| {
            if l.starts_with("params = { hidden = [256") {
                tiny
            } else {
                l
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    assert!(
        text.contains(tiny),
        "the recipe's [expert] params line moved"
    );
    let path = dir.path().join("r.toml");
    std::fs::write(&path, &text).unwrap();
    let r = usn::registry();
    let recipe = usn_experiment::recipe::Recipe::load(&path, &r).unwrap();
    assert!(!dir.path().join("experts").exists(), "validation trained");
    let mut policy = recipe.build_expert().unwrap();
    let mut env = recipe.env().unwrap().build().unwrap();
    env.reset(0).unwrap();
    assert!(policy.act(env.observation()) < 4);
    let metas: Vec<_> = std::fs::read_dir(dir.path().join("experts"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    assert_eq!(metas.len(), 1);
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&metas[0]).unwrap()).unwrap();
    assert_eq!(meta["env"], "gym:LunarLander-v3");
    assert_eq!(meta["env_params"]["max_episode_steps"], 50);
}

/// How the DQN expert of `examples/recipes/lunarlander-bc-symmetric-dqn.toml` differs from
/// gymnasium's heuristic, as demonstrators: how often their actions agree on the states each
/// visits, how peaked the DQN's Q-values are (the gap between its two largest), each expert's
/// action frequencies, and how locally consistent its labels are (the share of a state's 10
/// nearest neighbours among the 50 K demonstration states with the same action). Uses (or
/// collects) both recipes' demonstrations and the cached DQN (trains it when missing). Run with
/// `cargo test --release --features gym --test gym_bridge -- --ignored --nocapture
/// dqn_expert_vs_heuristic`.
#[test]
#[ignore]
fn dqn_expert_vs_heuristic() {
    use usn_core::expert::dqn;
    use usn_core::policy::Policy;
    use usn_experiment::recipe::Recipe;
    let r = usn::registry();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/recipes");
    let dqn_recipe = Recipe::load(&root.join("lunarlander-bc-symmetric-dqn.toml"), &r).unwrap();
    let heur_recipe = Recipe::load(&root.join("lunarlander-bc-symmetric.toml"), &r).unwrap();
    let params = dqn::params_of(&dqn_recipe.expert_args().unwrap()).unwrap();
    let env = dqn_recipe.env().unwrap();
    let trained = dqn::load_or_train(
        &dqn_recipe.cache_dir.join("experts"),
        &env.builder.id,
        &env.builder.params,
        &params,
        || env.build(),
    )
    .unwrap();
    let q = trained.q.to_inference();
    let mut heuristic = usn_gym::LunarLanderHeuristic::new().unwrap();
    let quantiles = |mut v: Vec<f32>| {
        v.sort_by(f32::total_cmp);
        [0.1, 0.25, 0.5, 0.75, 0.9].map(|p| v[((v.len() - 1) as f64 * p) as usize])
    };
    for (name, recipe) in [("DQN", &dqn_recipe), ("heuristic", &heur_recipe)] {
        let (demos, _) = usn_experiment::runner::demonstrations(recipe).unwrap();
        let n = demos.len();
        let mut agree = 0usize;
        let mut gaps = Vec::with_capacity(n);
        let (mut small_gap, mut small_gap_agree) = (0usize, 0usize);
        let (mut freq_dqn, mut freq_heur) = ([0usize; 4], [0usize; 4]);
        for i in 0..n {
            let s = demos.states.row(i);
            let qs = q.logits(&s);
            let mut sorted = qs.clone();
            sorted.sort_by(|a, b| b.total_cmp(a));
            let gap = sorted[0] - sorted[1];
            let (a_dqn, a_heur) = (usn_core::nn::argmax(&qs), heuristic.act(&s) as usize);
            freq_dqn[a_dqn] += 1;
            freq_heur[a_heur] += 1;
            agree += usize::from(a_dqn == a_heur);
            if gap < 1.0 {
                small_gap += 1;
                small_gap_agree += usize::from(a_dqn == a_heur);
            }
            gaps.push(gap);
        }
        // Label consistency of this set's own expert labels: 10 nearest neighbours of every
        // 10th state among all states.
        let k = 10;
        let mut same = 0usize;
        let mut probes = 0usize;
        for i in (0..n).step_by(10) {
            let s = demos.states.row(i);
            let mut best: Vec<(f32, usize)> = Vec::with_capacity(k + 1);
            for j in (0..n).filter(|&j| j != i) {
                let t = demos.states.row(j);
                let dist: f32 = s.iter().zip(t.iter()).map(|(a, b)| (a - b) * (a - b)).sum();
                if best.len() < k || dist < best[k - 1].0 {
                    let at = best.partition_point(|&(x, _)| x <= dist);
                    best.insert(at, (dist, j));
                    best.truncate(k);
                }
            }
            same += best
                .iter()
                .filter(|&&(_, j)| demos.actions[j] == demos.actions[i])
                .count();
            probes += 1;
        }
        let pct = |x: usize| 100.0 * x as f64 / n as f64;
        eprintln!(
            "{name} demonstrations ({n} states, expert return {:.1}): DQN and heuristic agree on \
             {:.1} %; DQN Q-gap (Q1 − Q2) quantiles 10/25/50/75/90 %: {:.2?}; gap < 1 on {:.1} % of \
             the states (agreement there {:.1} %); action frequencies DQN {:.1?} %, heuristic \
             {:.1?} %; {k}-NN label consistency of the set's labels {:.1} %",
            demos.meta.expert_return_mean.unwrap_or(f64::NAN),
            pct(agree),
            quantiles(gaps),
            pct(small_gap),
            100.0 * small_gap_agree as f64 / small_gap.max(1) as f64,
            freq_dqn.map(pct),
            freq_heur.map(pct),
            100.0 * same as f64 / (probes * k) as f64,
        );
    }
}

/// Atari end to end at tiny scale, as `examples/recipes/atari-qbert-bc-tiny.toml` but smaller:
/// a DQN expert on `atari = true` frames gets the Nature-DQN torso, its demonstrations record
/// their 4 × 84 × 84 shape, and BC-USN trains through the same torso and is evaluated.
#[test]
fn atari_recipe_runs_end_to_end_with_cnn_torsos() {
    let dir = tempfile::tempdir().unwrap();
    let (recipe, report) = run_tiny_atari(
        include_str!("../examples/recipes/atari-qbert-bc-tiny.toml"),
        "runs/atari-qbert-bc-tiny",
        dir.path(),
        |text| text,
    );
    assert_eq!(
        (report.executed, report.failed),
        (2, 0),
        "{}",
        report.summary
    );
    let weights: Vec<_> = std::fs::read_dir(dir.path().join("experts"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "safetensors"))
        .collect();
    let q = usn_core::nn::Network::load(&weights[0], 0).unwrap();
    assert_eq!(
        q.torso_layers(),
        3,
        "the DQN expert has the Nature-DQN torso"
    );
    assert_eq!(q.sizes(), &[3136, 512, 6]);
    let (demos, _) = usn_experiment::runner::demonstrations(&recipe).unwrap();
    assert_eq!(demos.meta.shape(), vec![4, 84, 84]);
    // Atari's frames are held (and cached) as bytes: a quarter of their f32 memory.
    assert_eq!(demos.states.encoding(), usn_core::obs::Encoding::U8);
    assert_eq!(demos.next_view().encoding(), usn_core::obs::Encoding::U8);
    assert_eq!(demos.states.bytes(), demos.len() * 4 * 84 * 84);
    // Next states are stored at episode ends only.
    assert_eq!(demos.next_states.stored(), demos.meta.episodes);
    check_tiny_trials(&dir.path().join("out"), "loss");
}

/// Offline imitation on Atari at tiny scale, as `examples/recipes/atari-bcq-tiny.toml` but
/// smaller: BCQ's Q-network, G and the ICM's feature net all get the Nature-DQN torso, and the
/// four offline methods train on 4 × 84 × 84 transitions and are evaluated. Also: the
/// LunarLander BCQ recipe validates through the bridge.
#[test]
fn atari_bcq_recipe_runs_end_to_end_with_cnn_torsos() {
    let dir = tempfile::tempdir().unwrap();
    let (_, report) = run_tiny_atari(
        include_str!("../examples/recipes/atari-bcq-tiny.toml"),
        "runs/atari-bcq-tiny",
        dir.path(),
        |text| {
            let text = text
                .replace(
                    "updates = 40, batch_size = 32, log_every = 20",
                    "updates = 2, batch_size = 8, log_every = 1",
                )
                .replacen(
                    "rates = [0.45]\n\n[[noise]]\nkind = \"state-dependent\"\nrates = [0.45]",
                    "rates = [0.45]",
                    1,
                );
            assert!(text.contains("updates = 2, batch_size = 8"));
            assert!(!text.contains("state-dependent"));
            text
        },
    );
    let r = usn::registry();
    assert_eq!(
        (report.executed, report.failed),
        (4, 0),
        "{}",
        report.summary
    );
    check_tiny_trials(&dir.path().join("out"), "q_loss");
    let lunar = dir.path().join("lunar.toml");
    std::fs::write(
        &lunar,
        with_cache_dir(
            include_str!("../examples/recipes/lunarlander-bcq.toml"),
            dir.path(),
        ),
    )
    .unwrap();
    let recipe = usn_experiment::recipe::Recipe::load(&lunar, &r).unwrap();
    assert_eq!(recipe.trial_count(), 120);
}

/// Online imitation on Atari at tiny scale, as `examples/recipes/atari-gail-tiny.toml` but
/// smaller: PPO's actor and critic and every discriminator get the Nature-DQN torso, the four
/// online methods step `gym:ALE/KungFuMaster-v5` copies through the bridge, and are
/// evaluated. Also: the LunarLander GAIL recipe validates through the bridge.
#[test]
fn atari_gail_recipe_runs_end_to_end_with_cnn_torsos() {
    let dir = tempfile::tempdir().unwrap();
    let (_, report) = run_tiny_atari(
        include_str!("../examples/recipes/atari-gail-tiny.toml"),
        "runs/atari-gail-tiny",
        dir.path(),
        |text| {
            let text = text
                .replace(
                    "steps = 256, n_envs = 2, n_steps = 64, ppo_epochs = 2, minibatches = 2",
                    "steps = 32, n_envs = 2, n_steps = 8, ppo_epochs = 1, minibatches = 2",
                )
                .replacen("rates = [0.3, 0.5]", "rates = [0.3]", 1);
            assert_eq!(
                text.matches("steps = 32, n_envs = 2, n_steps = 8").count(),
                4
            );
            text
        },
    );
    assert_eq!(
        (report.executed, report.failed),
        (4, 0),
        "{}",
        report.summary
    );
    check_tiny_trials(&dir.path().join("out"), "disc_reward");
    let lunar = dir.path().join("lunar.toml");
    std::fs::write(
        &lunar,
        with_cache_dir(
            include_str!("../examples/recipes/lunarlander-gail.toml"),
            dir.path(),
        ),
    )
    .unwrap();
    let recipe = usn_experiment::recipe::Recipe::load(&lunar, &usn::registry()).unwrap();
    assert_eq!(recipe.trial_count(), 120);
}
