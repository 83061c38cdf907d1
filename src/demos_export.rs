//! `usn demos export`: a recipe's demonstrations as a Minari dataset, with the clean labels as
//! its `actions` and the noisy labels of one noise setting (noise entry, ε, seed), exactly as
//! that trial corrupts them ([`usn_experiment::runner::trial::noisy_labels`]), in
//! `infos["noisy_actions"]`. Writing goes through Minari's own Python package (the gymnasium
//! bridge, `--features gym`).

use std::path::PathBuf;
use usn_core::registry::Registry;
use usn_experiment::recipe::Recipe;
use usn_experiment::runner::{self, trial};

/// What to export: also the arguments of `usn demos export`, whose help the field docs give.
#[derive(Debug, Clone, clap::Args)]
pub struct ExportArgs {
    /// The recipe file.
    pub recipe: PathBuf,
    /// The noise entry (its `name`, else its `kind`).
    #[arg(long)]
    pub noise: String,
    /// The noise rate ε.
    #[arg(long)]
    pub epsilon: f64,
    /// The trial seed (with ε and the noise entry it gives the noise instance's seed).
    #[arg(long)]
    pub seed: u64,
    /// The Minari dataset id to create (e.g. `usn/cartpole-symmetric-0.2-v0`).
    #[arg(long)]
    pub dataset_id: String,
    /// The datasets folder (default: $MINARI_DATASETS_PATH, else ~/.minari/datasets).
    #[arg(long)]
    pub root: Option<PathBuf>,
    /// Minari's storage format: `hdf5` or `arrow` (default: Minari's).
    #[arg(long, value_parser = ["hdf5", "arrow"])]
    pub data_format: Option<String>,
}

/// What was written.
#[derive(Debug, Clone)]
pub struct Exported {
    /// The dataset's folder.
    pub path: PathBuf,
    /// Transitions written.
    pub steps: usize,
    /// The share of labels the noise changed.
    pub flip_rate: f64,
    /// Whether (noise, ε, seed) is one of the recipe's trials' settings.
    pub in_recipe: bool,
}

/// The datasets folder Minari itself uses: `$MINARI_DATASETS_PATH`, else `~/.minari/datasets`.
pub fn default_root() -> PathBuf {
    match std::env::var_os("MINARI_DATASETS_PATH") {
        Some(p) => PathBuf::from(p),
        None => PathBuf::from(std::env::var_os("HOME").unwrap_or_default())
            .join(".minari")
            .join("datasets"),
    }
}

/// Export as [`ExportArgs`] says (the demonstrations loaded, or collected, as `usn run` would).
pub fn export(registry: &Registry, args: &ExportArgs) -> anyhow::Result<Exported> {
    // Before anything is collected.
    anyhow::ensure!(cfg!(feature = "gym"), "{NOT_BUILT}");
    let recipe = Recipe::load(&args.recipe, registry)?;
    let Some(noise) = recipe.noise.iter().position(|n| n.label == args.noise) else {
        anyhow::bail!(
            "{}: no noise entry `{}`; the recipe's are {}",
            args.recipe.display(),
            args.noise,
            recipe
                .noise
                .iter()
                .map(|n| format!("`{}`", n.label))
                .collect::<Vec<_>>()
                .join(", ")
        );
    };
    anyhow::ensure!(
        (0.0..1.0).contains(&args.epsilon),
        "--epsilon: expected a noise rate ε in [0, 1), got {}",
        args.epsilon
    );
    let in_recipe =
        recipe.noise[noise].rates.contains(&args.epsilon) && recipe.seeds.contains(&args.seed);
    let t = trial::Trial {
        noise,
        epsilon: args.epsilon,
        method: 0,
        seed: args.seed,
        key: String::new(),
    };
    let (demos, _) = runner::demonstrations(&recipe)?;
    let (noisy, report) = trial::noisy_labels(&recipe, &demos, &t)?;
    let entry = &recipe.noise[noise];
    let description = serde_json::json!({
        "written_by": "usn demos export",
        "recipe": args.recipe.display().to_string(),
        "demonstrations": recipe.demos_description(),
        "noise": { "label": entry.label, "kind": entry.kind, "params": entry.params },
        "epsilon": args.epsilon,
        "seed": args.seed,
        "noise_seed": trial::noise_seed(&recipe, &t),
        "flip_rate": report.flip_rate,
        "labels": "actions: the clean labels; infos[\"noisy_actions\"][t]: the noisy label of \
                   actions[t] (one entry per observation, the episode's last is -1)",
    })
    .to_string();
    let env_id = recipe
        .env
        .as_ref()
        .map(|e| e.id().to_string())
        .or_else(|| (!demos.meta.env_id.is_empty()).then(|| demos.meta.env_id.clone()))
        .map(|id| id.strip_prefix("gym:").unwrap_or(&id).to_string());
    let path = write(args, env_id, description, &demos, &noisy)?;
    Ok(Exported {
        path,
        steps: demos.len(),
        flip_rate: report.flip_rate,
        in_recipe,
    })
}

#[cfg(feature = "gym")]
fn write(
    args: &ExportArgs,
    env_id: Option<String>,
    description: String,
    demos: &usn_core::demos::Demonstrations,
    noisy: &[u32],
) -> anyhow::Result<PathBuf> {
    let spec = usn_gym::minari::ExportSpec {
        root: args.root.clone().unwrap_or_else(default_root),
        dataset_id: args.dataset_id.clone(),
        env_id,
        description,
        data_format: args.data_format.clone(),
    };
    usn_gym::minari::export(&spec, demos, noisy)
}

#[cfg(not(feature = "gym"))]
fn write(
    _: &ExportArgs,
    _: Option<String>,
    _: String,
    _: &usn_core::demos::Demonstrations,
    _: &[u32],
) -> anyhow::Result<PathBuf> {
    anyhow::bail!("{NOT_BUILT}")
}

/// Why a build without the gymnasium bridge cannot export.
const NOT_BUILT: &str = "`usn demos export` writes Minari datasets through Minari's own Python \
     package, which this build of usn does not include; rebuild with --features gym (`cargo \
     build --release --features gym`) and install the Python packages (`.venv/bin/pip install \
     -r requirements.txt`)";
