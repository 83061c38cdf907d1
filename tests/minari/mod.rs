//! Minari datasets (`[demonstrations] minari`, `usn demos export`) against datasets Minari's
//! own `DataCollector` wrote (`tests/fixtures/make_minari_dataset.py`) and checked by Minari's
//! own loader (`tests/fixtures/check_minari_export.py`), in both of its storage formats.

use std::path::{Path, PathBuf};
use std::process::Command;
use usn_core::demos::npy;
use usn_experiment::recipe::Recipe;
use usn_experiment::runner;

const ID: &str = "usn-test/cartpole-v0";

fn python() -> PathBuf {
    let venv = usn_gym::python::find_venv()
        .unwrap()
        .expect("a venv (tests/run-all.sh makes .venv)");
    venv.dir.join("bin/python")
}

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

/// Run a fixture script; its stdout.
fn script(name: &str, args: &[&Path], extra: &[&str]) -> String {
    let out = Command::new(python())
        .arg(fixture(name))
        .args(args)
        .args(extra)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{name} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// Record the CartPole dataset `ID` under `dir/root` in `format`; what the loop saw goes to
/// `dir/expected`.
fn record(dir: &Path, format: &str) -> (PathBuf, PathBuf) {
    let (root, expected) = (dir.join("root"), dir.join("expected"));
    script(
        "make_minari_dataset.py",
        &[&root, Path::new(ID), &expected],
        &[format],
    );
    (root, expected)
}

/// A BC recipe (2 noise settings × 1 method × 1 seed) on `demonstrations`.
fn recipe(dir: &Path, demonstrations: &str) -> String {
    format!(
        r#"
[experiment]
name = "minari"
seeds = [0]
output = "{out}"
cache_dir = "{cache}"

[env]
id = "CartPole-v1"

{demonstrations}

[[noise]]
kind = "symmetric"
rates = [0.0, 0.3]

[[methods]]
name = "BC"
learner = "bc"
loss = "ce"
params = {{ epochs = 5, hidden = [16, 16] }}

[evaluation]
episodes = 2
"#,
        out = dir.join("out").display(),
        cache = dir.join("cache").display(),
    )
}

fn load(dir: &Path, text: &str) -> anyhow::Result<Recipe> {
    let path = dir.join("r.toml");
    std::fs::write(&path, text).unwrap();
    Recipe::load(&path, &usn::registry())
}

#[test]
fn a_minari_dataset_loads_exactly_as_it_was_recorded() {
    for format in ["hdf5", "arrow"] {
        let dir = tempfile::tempdir().unwrap();
        let (root, expected) = record(dir.path(), format);
        // By folder (relative to the recipe's folder: here, an absolute one).
        let text = recipe(
            dir.path(),
            &format!("[demonstrations]\nminari = \"{}\"", root.join(ID).display()),
        );
        let r = load(dir.path(), &text).unwrap();
        let info = &r.dataset().unwrap().info;
        assert_eq!(
            (
                info.state_shape.as_slice(),
                info.num_classes,
                info.env_id.as_deref()
            ),
            (&[4][..], 2, Some("CartPole-v1")),
            "{format}"
        );
        assert!(info
            .source
            .contains(&format!("({format} storage, 4 episodes, 309 steps)")));
        let (d, _) = runner::demonstrations(&r).unwrap();
        let n = d.len();
        assert_eq!(n, 309, "{format}");
        let f = |k: &str, w: usize| npy::read_f32(&expected.join(format!("{k}.npy")), &[n, w]);
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(
            bits(&d.states.to_f32_vec()),
            bits(&f("states", 4).unwrap()),
            "{format}"
        );
        assert_eq!(
            bits(&d.next_view().to_f32_vec()),
            bits(&f("next_states", 4).unwrap()),
            "{format}"
        );
        assert_eq!(
            d.rewards,
            npy::read_f32(&expected.join("rewards.npy"), &[n]).unwrap()
        );
        assert_eq!(
            d.actions,
            npy::read_u32(&expected.join("actions.npy"), &[n]).unwrap()
        );
        for (k, got) in [("terminated", &d.terminated), ("truncated", &d.truncated)] {
            assert_eq!(
                got,
                &npy::read_bool(&expected.join(format!("{k}.npy")), &[n]).unwrap()
            );
        }
        // One termination (the random episode) and three truncations (the 100-step limit).
        assert_eq!(d.terminated.iter().filter(|&&t| t).count(), 1);
        assert_eq!(d.truncated.iter().filter(|&&t| t).count(), 3);
        let returns: Vec<f32> = d.meta.episode_returns.iter().map(|&x| x as f32).collect();
        assert_eq!(
            returns,
            npy::read_f32(&expected.join("episode_returns.npy"), &[4]).unwrap()
        );
        assert_eq!(d.meta.expert_id, format!("minari:{ID}"));
    }
}

/// float64 observations are read as float32, and `Discrete(n, start)` actions as `0..n`.
#[test]
fn float64_observations_and_shifted_actions_are_converted() {
    let dir = tempfile::tempdir().unwrap();
    let (root, expected) = (dir.path().join("root"), dir.path().join("expected"));
    let id = "usn-test/shifted-v0";
    script(
        "make_minari_dataset.py",
        &[&root, Path::new(id), &expected],
        &["shifted"],
    );
    // Its observations have 3 values: no CartPole here, and no `return` metric to need one.
    let text = recipe(
        dir.path(),
        &format!("[demonstrations]\nminari = \"{}\"", root.join(id).display()),
    )
    .replace("[env]\nid = \"CartPole-v1\"\n", "");
    let e = format!("{:#}", load(dir.path(), &text).err().unwrap());
    assert!(e.contains("`env`: the metric is `return`"), "{e}");
    let with_env = text.replace(
        "[demonstrations]",
        "[env]\nid = \"Acrobot-v1\"\n\n[demonstrations]",
    );
    let e = format!("{:#}", load(dir.path(), &with_env).err().unwrap());
    assert!(
        e.contains("`Acrobot-v1` has states of length 6, the dataset's have length 3"),
        "{e}"
    );
    // Read it through the plugin itself (no recipe can run it: no environment has 3 values).
    use usn_core::dataset::{DatasetContext, DatasetPlugin};
    let params: toml::Table = format!("id = \"{}\"", root.join(id).display())
        .parse()
        .unwrap();
    let ctx = DatasetContext {
        base_dir: dir.path(),
        seed: 0,
        cache_dir: &dir.path().join("cache"),
    };
    let plugin = usn_gym::minari::MinariDataset;
    let info = plugin.describe(&params, &ctx).unwrap();
    assert_eq!(
        (info.state_shape.as_slice(), info.num_classes),
        (&[3][..], 3)
    );
    let d = plugin.load(&params, &ctx).unwrap();
    info.check_loaded(&d).unwrap();
    assert_eq!(
        d.states.to_f32_vec(),
        npy::read_f32(&expected.join("states.npy"), &[5, 3]).unwrap()
    );
    assert_eq!(
        d.next_view().to_f32_vec(),
        npy::read_f32(&expected.join("next_states.npy"), &[5, 3]).unwrap()
    );
    assert_eq!(d.actions, [0, 1, 2, 2, 0]);
    assert_eq!(d.terminated, [false, false, false, false, true]);
    assert_eq!(d.truncated, [false; 5]);
}

#[test]
fn a_bc_recipe_on_a_minari_dataset_runs_end_to_end() {
    let dir = tempfile::tempdir().unwrap();
    let (root, _) = record(dir.path(), "hdf5");
    // By id, found under MINARI_DATASETS_PATH.
    let text = recipe(dir.path(), &format!("[demonstrations]\nminari = \"{ID}\""));
    let path = dir.path().join("r.toml");
    std::fs::write(&path, text).unwrap();
    let run = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_usn"))
            .args(args)
            .arg(&path)
            .env("MINARI_DATASETS_PATH", &root)
            .output()
            .unwrap()
    };
    let out = run(&["run", "--no-progress"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains("2 trials run (0 failed)") && stderr.contains("read from the dataset"),
        "{stderr}"
    );
    let summary = std::fs::read_to_string(dir.path().join("out/summary.md")).unwrap();
    assert!(
        summary.contains(&format!(
            "309 demonstration steps from dataset `minari`: the Minari dataset `{ID}` at"
        )),
        "{summary}"
    );
    let records = std::fs::read_to_string(dir.path().join("out/trials.jsonl")).unwrap();
    assert_eq!(records.lines().count(), 2);
    assert!(!records.contains("\"failed\""), "{records}");
    // Cached: the second run reads no dataset (nor Python), and runs nothing.
    let again = run(&["run", "--no-progress"]);
    let stderr = String::from_utf8_lossy(&again.stderr);
    assert!(
        stderr.contains("0 trials run") && stderr.contains("from the cache"),
        "{stderr}"
    );
}

#[test]
fn what_minari_datasets_usn_cannot_learn_from_are_refused_naming_them() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("root");
    script(
        "make_minari_dataset.py",
        &[
            &root,
            Path::new("usn-test/pendulum-v0"),
            &dir.path().join("unused"),
        ],
        &["pendulum"],
    );
    let at = root.join("usn-test/pendulum-v0");
    let text = recipe(
        dir.path(),
        &format!("[demonstrations]\nminari = \"{}\"", at.display()),
    );
    let e = format!("{:#}", load(dir.path(), &text).err().unwrap());
    assert!(
        e.contains("`demonstrations.minari`: dataset `minari`: Minari dataset `usn-test/pendulum-v0` has the action space Box(-2.0, 2.0, (1,), float32); usn learns discrete action labels only"),
        "{e}"
    );
    script(
        "make_minari_dataset.py",
        &[
            &root,
            Path::new("usn-test/blackjack-v0"),
            &dir.path().join("unused"),
        ],
        &["blackjack"],
    );
    let at = root.join("usn-test/blackjack-v0");
    let text = recipe(
        dir.path(),
        &format!("[demonstrations]\nminari = \"{}\"", at.display()),
    );
    let e = format!("{:#}", load(dir.path(), &text).err().unwrap());
    assert!(
        e.contains("Minari dataset `usn-test/blackjack-v0` has the observation space Tuple(Discrete(32), Discrete(11), Discrete(2)); usn reads numeric Box observations only"),
        "{e}"
    );
    // A missing id names where it looked; a folder that is no dataset says so.
    let text = recipe(
        dir.path(),
        "[demonstrations]\nminari = \"nobody/nothing-v0\"",
    );
    let e = format!("{:#}", load(dir.path(), &text).err().unwrap());
    assert!(
        e.contains("no local Minari dataset `nobody/nothing-v0` in"),
        "{e}"
    );
    std::fs::create_dir_all(dir.path().join("empty")).unwrap();
    let text = recipe(dir.path(), "[demonstrations]\nminari = \"./empty\"");
    let e = format!("{:#}", load(dir.path(), &text).err().unwrap());
    assert!(e.contains("empty` cannot be opened by Minari"), "{e}");
    // The long form checks its params like any dataset.
    let text = recipe(
        dir.path(),
        "[demonstrations]\ndataset = \"minari\"\nparams = { idd = \"x\" }",
    );
    let e = format!("{:#}", load(dir.path(), &text).err().unwrap());
    assert!(
        e.contains("`demonstrations.params.idd`: dataset `minari`: unknown field `idd`"),
        "{e}"
    );
}

#[test]
fn exported_demonstrations_open_in_minari_with_their_noisy_labels() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // Collected by the expert: 700 steps = a 500-step episode and a 200-step one cut by the
    // budget, so the export has a truncation at the limit and one at the budget's end.
    let text = recipe(
        d,
        "[expert]\nkind = \"heuristic\"\n\n[demonstrations]\nsteps = 700",
    )
    .replace(
        "kind = \"symmetric\"",
        "kind = \"symmetric\"\nname = \"sym\"",
    )
    .replace(
        "rates = [0.0, 0.3]",
        "rates = [0.0, 0.3]\n\n[[noise]]\nkind = \"pair-flip\"\nrates = [0.3]",
    );
    let r = load(d, &text).unwrap();
    let (demos, _) = runner::demonstrations(&r).unwrap();
    let n = demos.len();
    // The noisy labels a trial at (sym, 0.3, seed 0) trains on.
    let t = runner::trial::expand(&r)
        .into_iter()
        .find(|t| t.noise == 0 && t.epsilon == 0.3 && t.seed == 0)
        .unwrap();
    let input = usn_core::noise::NoiseInput {
        samples: usn_core::batch::Labelled {
            states: demos.states.view(),
            labels: &demos.actions,
            num_classes: 2,
        },
        epsilon: 0.3,
        seed: runner::trial::noise_seed(&r, &t),
    };
    let (noisy, _) = usn_core::noise::corrupt(r.noise[0].model.as_ref(), &input).unwrap();
    let flips = noisy
        .iter()
        .zip(&demos.actions)
        .filter(|(a, b)| a != b)
        .count();
    assert!(flips > 150 && flips < 270, "{flips} of {n} flipped");
    let expected = d.join("expected");
    std::fs::create_dir_all(&expected).unwrap();
    npy::write_f32(
        &expected.join("states.npy"),
        &demos.states.to_f32_vec(),
        &[n, 4],
    )
    .unwrap();
    npy::write_f32(
        &expected.join("next_states.npy"),
        &demos.next_view().to_f32_vec(),
        &[n, 4],
    )
    .unwrap();
    npy::write_u32(&expected.join("actions.npy"), &demos.actions, &[n]).unwrap();
    npy::write_u32(&expected.join("noisy.npy"), &noisy, &[n]).unwrap();
    npy::write_bool(&expected.join("terminated.npy"), &demos.terminated, &[n]).unwrap();
    npy::write_bool(&expected.join("truncated.npy"), &demos.truncated, &[n]).unwrap();
    for format in ["hdf5", "arrow"] {
        let root = d.join(format!("exported-{format}"));
        let id = "usn/cartpole-sym-eps30-v0";
        let out = Command::new(env!("CARGO_BIN_EXE_usn"))
            .args(["demos", "export"])
            .arg(d.join("r.toml"))
            .args(["--noise", "sym", "--epsilon", "0.3", "--seed", "0"])
            .args(["--dataset-id", id, "--data-format", format, "--root"])
            .arg(&root)
            .output()
            .unwrap();
        let said = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "{said}{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(said.contains(&format!("wrote {n} transitions")), "{said}");
        let checked = script(
            "check_minari_export.py",
            &[&root, Path::new(id), &expected],
            &[],
        );
        assert_eq!(
            checked.trim(),
            format!("ok 2 episodes {n} steps"),
            "{format}"
        );
        // And read back as usn demonstrations: the clean set, bit for bit.
        let bd = d.join(format!("back-{format}"));
        std::fs::create_dir_all(&bd).unwrap();
        let back = recipe(
            &bd,
            &format!("[demonstrations]\nminari = \"{}\"", root.join(id).display()),
        );
        let (again, _) = runner::demonstrations(&load(&bd, &back).unwrap()).unwrap();
        assert_eq!(
            (&again.states, &again.actions),
            (&demos.states, &demos.actions)
        );
        assert_eq!(
            again.next_view().to_f32_vec(),
            demos.next_view().to_f32_vec()
        );
        assert_eq!(
            (&again.terminated, &again.truncated),
            (&demos.terminated, &demos.truncated)
        );
    }
    // An unknown noise entry is named with the recipe's.
    let out = Command::new(env!("CARGO_BIN_EXE_usn"))
        .args(["demos", "export"])
        .arg(d.join("r.toml"))
        .args([
            "--noise",
            "symmetric",
            "--epsilon",
            "0.3",
            "--seed",
            "0",
            "--dataset-id",
            "x/y-v0",
        ])
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        e.contains("no noise entry `symmetric`; the recipe's are `sym`, `pair-flip`"),
        "{e}"
    );
}
