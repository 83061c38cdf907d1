//! Shared helpers for the end-to-end tests: small, fast recipes in temporary folders.
#![allow(dead_code)]

use std::path::Path;

/// A small recipe (16 trials of a few epochs each) writing into `dir`.
pub fn small_recipe(dir: &Path, extra_noise: &str) -> String {
    format!(
        r#"
[experiment]
name = "small"
seeds = [0, 1]
output = "{out}"
cache_dir = "{cache}"
seed = 3

[env]
id = "CartPole-v1"

[expert]
kind = "heuristic"

[demonstrations]
steps = 600

[[noise]]
kind = "symmetric"
rates = [0.0, 0.3]

[[noise]]
kind = "state-dependent"
rates = [0.1, 0.4]
{extra_noise}
[[methods]]
name = "BC"
learner = "bc"
loss = "ce"
params = {{ epochs = 2, hidden = [16, 16] }}

[[methods]]
name = "BC-USN"
learner = "bc"
loss = "usn"
estimator = "entropy"
params = {{ epochs = 2, hidden = [16, 16] }}

[evaluation]
episodes = 2
"#,
        out = dir.join("out").display(),
        cache = dir.join("cache").display()
    )
}

/// Write `text` as `dir/recipe.toml` and return its path.
pub fn write_recipe(dir: &Path, text: &str) -> std::path::PathBuf {
    let p = dir.join("recipe.toml");
    std::fs::write(&p, text).unwrap();
    p
}

/// A JSON fixture from `tests/fixtures/` (floats parse exactly: serde_json's float_roundtrip).
pub fn fixture(name: &str) -> serde_json::Value {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

/// A JSON array of numbers as `f64`s.
pub fn floats(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}
