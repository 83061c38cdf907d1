//! `dataset = "carla"` (`--features carla`): files written by h5py in the CARLA
//! imitation-learning dataset's layout (`tests/fixtures/make_carla_h5.py`) read bit for bit,
//! and every wrong layout refused with the file and the dataset named.

use std::path::{Path, PathBuf};
use std::process::Command;
use usn_core::dataset::{DatasetContext, DatasetPlugin};
use usn_driving::carla::{CarlaDataset, BRAKE, COMMAND, GAS, SPEED, STEER};

/// The venv's Python (`VIRTUAL_ENV`, else `./.venv`), which has h5py (requirements.txt).
fn python() -> PathBuf {
    let venv = std::env::var_os("VIRTUAL_ENV")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv"));
    venv.join("bin/python")
}

fn fixtures() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/make_carla_h5.py");
    let out = Command::new(python())
        .arg(&script)
        .arg(dir.path())
        .output()
        .expect("running the venv's Python (tests/run-all.sh makes .venv)");
    assert!(
        out.status.success(),
        "{}: {}",
        script.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    dir
}

fn ctx(dir: &Path) -> DatasetContext<'_> {
    DatasetContext {
        base_dir: dir,
        seed: 0,
        cache_dir: dir,
    }
}

fn params(text: &str) -> toml::Table {
    text.parse().unwrap()
}

#[test]
fn h5py_files_of_the_carla_layout_are_read_bit_for_bit() {
    let dir = fixtures();
    let p = params("path = \"good\"");
    let info = CarlaDataset.describe(&p, &ctx(dir.path())).unwrap();
    assert_eq!(info.state_shape, vec![3, 88, 200]);
    assert_eq!(info.files.len(), 2);
    let demos = CarlaDataset.load(&p, &ctx(dir.path())).unwrap();
    info.check_loaded(&demos).unwrap();
    assert_eq!(demos.len(), 8);
    // Files in name order: data_00000 (3 frames), then data_00001 (5).
    let (mut states, mut labels, mut side, mut ends) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for (stem, n) in [("data_00000", 3), ("data_00001", 5)] {
        let rgb = std::fs::read(dir.path().join(format!("{stem}.rgb.bin"))).unwrap();
        let t: Vec<f32> = std::fs::read(dir.path().join(format!("{stem}.targets.bin")))
            .unwrap()
            .chunks(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        for i in 0..n {
            for ch in 0..3 {
                for r in 0..88 {
                    for c in 0..200 {
                        states.push(f32::from(rgb[((i * 88 + r) * 200 + c) * 3 + ch]) / 255.0);
                    }
                }
            }
            let row = &t[i * 28..(i + 1) * 28];
            labels.push(row[COMMAND] as u32 - 2);
            side.extend([
                row[SPEED],
                row[STEER],
                row[GAS] - row[BRAKE],
                row[GAS],
                row[BRAKE],
            ]);
            ends.push(i + 1 == n);
        }
    }
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    // Bytes over 255: held as bytes, decoded bit for bit.
    assert_eq!(demos.states.encoding(), usn_core::obs::Encoding::U8);
    assert_eq!(bits(&demos.states.to_f32_vec()), bits(&states));
    assert_eq!(demos.actions, labels);
    assert_eq!(bits(&demos.side), bits(&side));
    assert_eq!(demos.truncated, ends);
    // The next state is the file's next frame; a file's last frame is its own.
    let dim = 3 * 88 * 200;
    let next = demos.next_view().to_f32_vec();
    assert_eq!(next[..dim], *demos.states.row(1));
    assert_eq!(next[2 * dim..3 * dim], *demos.states.row(2));
    // Stored once per file (its last frame), read from the states elsewhere.
    assert_eq!(demos.next_states.stored(), 2);
    // Averaged 2 × 2 blocks.
    let half = CarlaDataset
        .load(
            &params("path = \"good\"\ndownsample = 2\nmax_files = 1"),
            &ctx(dir.path()),
        )
        .unwrap();
    assert_eq!(
        (half.len(), half.meta.state_shape.clone()),
        (3, vec![3, 44, 100])
    );
    let block = (states[0] + states[1] + states[200] + states[201]) / 4.0;
    let first = half.states.row(0)[0];
    assert!((first - block).abs() < 1e-6, "{first} vs {block}");
}

#[test]
fn a_wrong_layout_is_refused_naming_the_file_and_the_dataset() {
    let dir = fixtures();
    let describe = |case: &str| {
        let e = CarlaDataset
            .describe(&params(&format!("path = \"bad/{case}\"")), &ctx(dir.path()))
            .unwrap_err();
        assert_eq!(e.key.to_string(), "params.path");
        e.message
    };
    for (case, dataset) in [
        ("float_rgb", "`rgb`"),
        ("no_targets", "`targets`"),
        ("narrow_targets", "`targets`"),
        ("short_targets", "`rgb` and `targets`"),
    ] {
        let m = describe(case);
        assert!(
            m.contains(&format!("{case}.h5")) && m.contains(dataset),
            "{case}: {m}"
        );
    }
    let e = CarlaDataset
        .load(&params("path = \"bad/bad_command\""), &ctx(dir.path()))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("bad_command.h5") && e.contains("frame 1") && e.contains("command 7"),
        "{e}"
    );
    let e = CarlaDataset
        .describe(&params("path = \"nowhere\""), &ctx(dir.path()))
        .unwrap_err();
    assert!(e.message.contains("nowhere"), "{}", e.message);
}

/// The shipped `carla-cil.toml`, pointed at h5py-written files, validates with this build
/// and runs one small trial end to end (2 files, 8 frames of random pixels: it shows the
/// pipeline, not learning).
#[test]
fn the_carla_recipe_runs_on_files_of_the_dataset_layout() {
    use usn_experiment::recipe::Recipe;
    use usn_experiment::runner::{self, RunOptions};
    let dir = fixtures();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("examples/recipes/carla-cil.toml"))
        .unwrap()
        .replace(
            "data/carla/SeqTrain",
            &dir.path().join("good").display().to_string(),
        )
        .replace("seeds = [0, 1, 2, 3, 4]", "seeds = [0]")
        .replace(
            "rates = [0.1, 0.4]",
            "rates = [0.4]\nparams = { updates = 5, hidden = [8] }",
        )
        .replace(
            "output = \"runs/carla-cil\"",
            &format!(
                "output = {:?}\ncache_dir = {:?}",
                dir.path().join("out"),
                dir.path().join("cache")
            ),
        )
        .replace(
            "params = { epochs = 8 }",
            "params = { epochs = 1, holdout = 0.4, branch_hidden = [8], command_hidden = [8] }",
        );
    let path = dir.path().join("carla-cil.toml");
    std::fs::write(&path, text).unwrap();
    let recipe = Recipe::load(&path, &usn::registry()).unwrap();
    assert_eq!(recipe.trial_count(), 3);
    runner::run(&recipe, &RunOptions::default()).unwrap();
    let journal = std::fs::read_to_string(dir.path().join("out/trials.jsonl")).unwrap();
    assert_eq!(journal.lines().count(), 3);
    assert!(!journal.contains("\"failed\""), "{journal}");
}
