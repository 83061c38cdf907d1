//! Portable arithmetic (`[experiment] arithmetic = "portable"`) end to end: a recipe's trials
//! give the same records on the scalar kernel, run serially, as on this CPU's widest SIMD
//! kernel, run in parallel; portable is the default and native trials keep their keys; a misspelt mode is
//! rejected.

mod common;

use common::{comparable, records, small_recipe, write_recipe};
use std::path::Path;
use usn_core::nn::portable::{force_kernel, Kernel};
use usn_experiment::recipe::Recipe;
use usn_experiment::runner::trial::expand;
use usn_experiment::runner::{run, RunOptions};

/// [`small_recipe`] in `dir` with `line` added to `[experiment]`.
fn recipe(dir: &Path, line: &str) -> Recipe {
    let text = small_recipe(dir, "").replacen("seed = 3\n", &format!("seed = 3\n{line}\n"), 1);
    Recipe::load(&write_recipe(dir, &text), &usn::registry()).unwrap()
}

#[test]
fn portable_trials_are_the_same_on_the_scalar_kernel_serially_and_on_simd_in_parallel() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let serial = recipe(a.path(), "arithmetic = \"portable\"");
    let parallel = recipe(b.path(), "arithmetic = \"portable\"");
    force_kernel(Some(Kernel::Scalar));
    let ra = run(
        &serial,
        &RunOptions {
            threads: Some(1),
            ..Default::default()
        },
    );
    force_kernel(None);
    let widest = Kernel::selected();
    let rb = run(
        &parallel,
        &RunOptions {
            threads: Some(2),
            ..Default::default()
        },
    )
    .unwrap();
    let ra = ra.unwrap();
    assert_eq!(
        (ra.executed, rb.executed, ra.failed, rb.failed),
        (16, 16, 0, 0)
    );
    let (x, y) = (
        comparable(records(&serial.output)),
        comparable(records(&parallel.output)),
    );
    assert_eq!(x, y, "scalar serial against {widest:?} in parallel");
    // Not trivially equal: the trials differ from each other.
    assert!(x
        .iter()
        .any(|r| r.return_mean != x[0].return_mean || r.epochs != x[0].epochs));
}

#[test]
fn portable_is_the_default_and_native_trials_are_other_trials() {
    let dir = tempfile::tempdir().unwrap();
    let keys = |line: &str| -> Vec<String> {
        expand(&recipe(dir.path(), line))
            .into_iter()
            .map(|t| t.key)
            .collect()
    };
    // Portable is the default; native trials keep the keys they had when native was.
    let default = keys("");
    assert_eq!(keys("arithmetic = \"portable\""), default);
    let native = keys("arithmetic = \"native\"");
    assert_eq!(native.len(), default.len());
    assert!(native.iter().all(|k| !default.contains(k)));
}

#[test]
fn a_misspelt_mode_is_rejected_with_its_line() {
    let dir = tempfile::tempdir().unwrap();
    let text =
        small_recipe(dir.path(), "").replacen("seed = 3\n", "seed = 3\narithmetic = \"fast\"\n", 1);
    let e = format!(
        "{:#}",
        Recipe::load(&write_recipe(dir.path(), &text), &usn::registry())
            .err()
            .expect("a misspelt mode was accepted")
    );
    assert!(
        e.contains(
            "recipe.toml:8: `experiment.arithmetic`: expected `native` or `portable`, got `fast`"
        ),
        "{e}"
    );
}
