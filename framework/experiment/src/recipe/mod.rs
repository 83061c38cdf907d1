//! TOML recipes: environment × expert × demonstrations (or a dataset) × noise models × rates ×
//! methods (learner, loss, estimator) × seeds, and the evaluation. A recipe is parsed
//! ([`raw::RawRecipe`]) and then validated into a [`Recipe`] before any work starts; every
//! problem is reported at once with the file, line and key ([`RecipeError`]). Every key is
//! documented in `examples/recipes/README.md`.

mod baselines;
mod error;
pub mod raw;
mod validate;

pub use error::{Issue, RecipeError, MAX_KEY_CHARS};
pub use validate::limits;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use usn_core::dataset::fingerprint::Fingerprint;
use usn_core::dataset::{DatasetContext, DatasetInfo, DatasetPlugin};
use usn_core::demos::Budget;
use usn_core::env::EnvBuilder;
use usn_core::expert::{ExpertArgs, ExpertFactory};
use usn_core::learner::Learner;
use usn_core::loss::{ActionLoss, LossKind};
use usn_core::noise::NoiseModel;
use usn_core::registry::Registry;

/// A validated recipe: every name resolved, every value in range.
#[derive(Clone)]
pub struct Recipe {
    /// The file it came from.
    pub file: PathBuf,
    /// Its text (copied next to the results).
    pub source: String,
    /// `experiment.name`.
    pub name: String,
    /// The trial seeds (`experiment.seeds`).
    pub seeds: Vec<u64>,
    /// The master seed every generator is derived from (`experiment.seed`).
    pub master_seed: u64,
    /// Where results go.
    pub output: PathBuf,
    /// Worker threads (None: all cores).
    pub threads: Option<usize>,
    /// The cache folder (`experiment.cache_dir`): demonstrations under `demos/`, trained
    /// experts under `experts/`.
    pub cache_dir: PathBuf,
    /// How the network arithmetic rounds (`experiment.arithmetic`): native (the default) or
    /// portable (the same bits on every CPU; part of the trial key).
    pub arithmetic: usn_core::nn::Arithmetic,
    /// The folder relative input paths start at (`noise.path`, a dataset's files): the recipe
    /// file's, or for a run's copy the one its [`ORIGIN_FILE`] names.
    pub base_dir: PathBuf,
    /// The environment (`None`: a recipe reading a dataset whose learners step no environment
    /// and whose metric is not `return`).
    pub env: Option<EnvSpec>,
    /// Where the demonstrations come from: the expert, or a dataset.
    pub demos: DemoSource,
    /// The noise models, each with its rates.
    pub noise: Vec<NoiseSpec>,
    /// The methods compared.
    pub methods: Vec<MethodSpec>,
    /// Seeds of the evaluation episodes (the same for every policy).
    pub eval_seeds: Vec<u64>,
    /// Greedy (the default, method §6) or sampled actions during evaluation.
    pub eval_policy: usn_core::eval::EvalPolicy,
    /// The metric methods are compared by (`[evaluation] metric`, default `return`).
    pub metric: String,
    /// The correlation study, when the recipe has a `[study]` section.
    pub study: Option<StudySpec>,
}

/// The `[study]` section: which method's target model, which estimators, what batches.
#[derive(Clone)]
pub struct StudySpec {
    /// Index into `methods` of the method whose target model is studied.
    pub method: usize,
    /// The estimators compared, by name.
    pub estimators: Vec<(String, Arc<dyn usn_core::uncertainty::UncertaintyEstimator>)>,
    /// Mini-batch size.
    pub batch_size: usize,
}

/// The environment of a recipe.
#[derive(Clone)]
pub struct EnvSpec {
    /// Its id, its parameters and its factory.
    pub builder: EnvBuilder,
    /// Observation length.
    pub state_dim: usize,
    /// Number of actions.
    pub num_actions: usize,
}

impl EnvSpec {
    /// Its id.
    pub fn id(&self) -> &str {
        &self.builder.id
    }

    /// A fresh instance of the environment.
    pub fn build(&self) -> anyhow::Result<Box<dyn usn_core::env::Env>> {
        self.builder.build()
    }
}

/// The expert of a recipe.
#[derive(Clone)]
pub struct ExpertSpec {
    /// Its registered name.
    pub kind: String,
    /// Its parameters.
    pub params: toml::Table,
    /// Builds it (its parameters were checked when the recipe was validated; nothing was
    /// built then). [`Recipe::build_expert`] calls it with the recipe's context.
    pub make: ExpertFactory,
}

/// Where a recipe's demonstrations come from.
#[derive(Clone)]
pub enum DemoSource {
    /// Collected by `[expert]` in `[env]`.
    Expert {
        /// The expert.
        expert: ExpertSpec,
        /// How many (`steps` or `episodes`).
        budget: Budget,
        /// The collection seed.
        seed: u64,
    },
    /// Read from a dataset (`[demonstrations] dataset`, or `minari`).
    Dataset(DatasetSpec),
}

/// A recipe's dataset: the plugin, its checked params and what it described.
#[derive(Clone)]
pub struct DatasetSpec {
    /// The plugin's registered name.
    pub name: String,
    /// `[demonstrations.params]` (for `minari = "<id>"`: `{ id = "<id>" }`).
    pub params: toml::Table,
    /// The plugin.
    pub plugin: Arc<dyn DatasetPlugin>,
    /// What it offers (from [`DatasetPlugin::describe`]).
    pub info: DatasetInfo,
    /// The content fingerprint of its files (its `hex` enters the cache and trial keys).
    pub fingerprint: Fingerprint,
    /// `[demonstrations] seed`.
    pub seed: u64,
    /// The recipe's folder (relative paths in `params` are relative to it).
    pub base_dir: PathBuf,
}

/// One noise model of a recipe with its rates.
#[derive(Clone)]
pub struct NoiseSpec {
    /// The label in reports (`name`, else `kind`).
    pub label: String,
    /// The registered kind.
    pub kind: String,
    /// Its parameters.
    pub params: toml::Table,
    /// The noise rates ε.
    pub rates: Vec<f64>,
    /// The model.
    pub model: Arc<dyn NoiseModel>,
}

/// One method of a recipe: a learner with a loss.
#[derive(Clone)]
pub struct MethodSpec {
    /// Its name in reports.
    pub name: String,
    /// The learner plugin's name.
    pub learner_name: String,
    /// The configured learner.
    pub learner: Arc<dyn Learner>,
    /// The action loss.
    pub loss: ActionLoss,
    /// Which loss it is.
    pub loss_kind: LossKind,
    /// Which labels it trains on (`labels`): the noisy ones, or a reference's.
    pub labels: TrainLabels,
    /// A canonical description of everything that configures it (for trial keys).
    pub description: serde_json::Value,
}

/// The labels a method trains on (`[[methods]] labels`, method §9): the noisy labels of its
/// cell, or one of two references that know the clean labels. A reference's row is reported
/// as such and never enters a ratio of significant improvements.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TrainLabels {
    /// The cell's noisy labels (the default).
    #[default]
    Noisy,
    /// The clean labels: the ceiling of the cell, the headroom's reference.
    Clean,
    /// The noisy labels without the flipped samples (known from the clean labels): an exact
    /// oracle that any learner can use.
    OracleDrop,
}

impl TrainLabels {
    /// Every value, by its recipe name.
    pub const ALL: [TrainLabels; 3] = [Self::Noisy, Self::Clean, Self::OracleDrop];

    /// The name recipes and trial records use.
    pub fn name(self) -> &'static str {
        match self {
            Self::Noisy => "noisy",
            Self::Clean => "clean",
            Self::OracleDrop => "oracle-drop",
        }
    }

    /// The value called `name`.
    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|l| l.name() == name)
    }

    /// Whether the method is a reference (knows the clean labels), not a contender.
    pub fn is_reference(self) -> bool {
        self != Self::Noisy
    }
}

/// The file beside a run's copy of its recipe (`<output>/recipe.toml`, written by
/// [`Recipe::save_copy`]) that names the folder the recipe was read from: relative paths in
/// `[demonstrations.params]` are relative to the recipe's folder, and the copy lives elsewhere.
/// Written only for recipes that read a dataset.
pub const ORIGIN_FILE: &str = "recipe-dir.txt";

/// The folder of a recipe file (`.` for a bare file name): relative dataset and plugin paths
/// start there.
fn folder_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// For a run's copy `<dir>/recipe.toml` with an [`ORIGIN_FILE`] beside it, the folder named
/// there.
fn saved_origin(path: &Path) -> Option<PathBuf> {
    if path.file_name()? != "recipe.toml" {
        return None;
    }
    let text = usn_core::files::read_text_bounded(
        &path.parent()?.join(ORIGIN_FILE),
        64 << 10,
        "a run's recipe-dir.txt",
    )
    .ok()?;
    let dir = text.trim_end_matches('\n');
    (!dir.is_empty()).then(|| PathBuf::from(dir))
}

/// The largest recipe file, in bytes (1 MiB; the shipped recipes are 1–3 KiB).
pub const MAX_RECIPE_BYTES: usize = 1 << 20;

/// Read the recipe file at `path`: a regular file (not a directory, a device such as
/// `/dev/zero` or a pipe, which are refused before they are opened) of at most
/// [`MAX_RECIPE_BYTES`], in UTF-8. Never reads more than that.
fn read_recipe(path: &Path) -> Result<String, RecipeError> {
    use std::io::Read;
    let whole = |m: String| error::Issues::whole(path, m);
    let cannot = |e: std::io::Error| whole(format!("cannot read the recipe: {e}"));
    let regular = |meta: &std::fs::Metadata| {
        if meta.is_file() {
            Ok(())
        } else {
            Err(whole(
                "not a regular file (a directory, a device or a pipe); a recipe is a TOML file"
                    .into(),
            ))
        }
    };
    regular(&std::fs::metadata(path).map_err(cannot)?)?;
    let file = std::fs::File::open(path).map_err(cannot)?;
    regular(&file.metadata().map_err(cannot)?)?;
    let mut bytes = Vec::new();
    file.take(MAX_RECIPE_BYTES as u64 + 1)
        .read_to_end(&mut bytes)
        .map_err(cannot)?;
    if bytes.len() > MAX_RECIPE_BYTES {
        return Err(too_large(path));
    }
    String::from_utf8(bytes).map_err(|e| {
        let at = e.utf8_error().valid_up_to();
        let line = e.as_bytes()[..at].iter().filter(|&&b| b == b'\n').count() + 1;
        whole(format!(
            "not UTF-8 text: invalid bytes on line {line}; a recipe is a TOML file"
        ))
    })
}

fn too_large(path: &Path) -> RecipeError {
    error::Issues::whole(
        path,
        format!("the file is larger than 1 MiB ({MAX_RECIPE_BYTES} bytes); a recipe is a short TOML file"),
    )
}

impl Recipe {
    /// Read and validate the recipe at `path` (see [`Recipe::parse`]; a regular file of at most
    /// [`MAX_RECIPE_BYTES`]); relative paths in it are taken from the current directory.
    pub fn load(path: &Path, registry: &Registry) -> anyhow::Result<Self> {
        let source = read_recipe(path)?;
        let base_dir = match saved_origin(path) {
            Some(dir) => dir,
            None => folder_of(path),
        };
        Ok(Self::parse_in(path, &source, registry, &base_dir)?)
    }

    /// Write the recipe's text as `<dir>/recipe.toml` (next to a run's results) and, for a
    /// recipe reading a dataset or a noise plugin's file, [`ORIGIN_FILE`] naming the folder it
    /// was read from, so that [`Recipe::load`] of the copy resolves the relative paths as the
    /// original did.
    pub fn save_copy(&self, dir: &Path) -> anyhow::Result<()> {
        crate::files::write_atomic(&dir.join("recipe.toml"), &self.source)?;
        let reads_files = self.dataset().is_some() || self.noise.iter().any(|n| n.kind == "wasm");
        if reads_files {
            let base =
                std::path::absolute(&self.base_dir).unwrap_or_else(|_| self.base_dir.clone());
            crate::files::write_atomic(&dir.join(ORIGIN_FILE), format!("{}\n", base.display()))?;
        }
        Ok(())
    }

    /// Validate recipe text (`path` names it in errors): unknown keys, wrong types, unknown
    /// names, values out of range (every count against its upper bound) and the output and
    /// cache folders (creatable, without creating them), every problem at once. Text over
    /// [`MAX_RECIPE_BYTES`] is refused unread.
    pub fn parse(path: &Path, source: &str, registry: &Registry) -> Result<Self, RecipeError> {
        Self::parse_in(path, source, registry, &folder_of(path))
    }

    /// [`Recipe::parse`], with relative dataset paths taken from `base_dir`.
    fn parse_in(
        path: &Path,
        source: &str,
        registry: &Registry,
        base_dir: &Path,
    ) -> Result<Self, RecipeError> {
        if source.len() > MAX_RECIPE_BYTES {
            return Err(too_large(path));
        }
        let doc = toml_edit::ImDocument::parse(source)
            .map_err(|e| error::Issues::from_syntax(path, source, &e))?;
        let mut issues = error::Issues::new(path, source);
        let raw = raw::read(doc.as_table(), &mut issues);
        validate::validate(issues, source, raw, registry, base_dir)
    }

    /// The environment, or an error saying the recipe has none (validation makes sure that
    /// every recipe whose methods or metric need one has one).
    pub fn env(&self) -> anyhow::Result<&EnvSpec> {
        self.env.as_ref().ok_or_else(|| {
            anyhow::anyhow!(
                "{} has no `[env]`: its demonstrations come from a dataset, and nothing \
                 that needs an environment can run",
                self.file.display()
            )
        })
    }

    /// The expert, when the demonstrations are collected from one.
    pub fn expert(&self) -> Option<&ExpertSpec> {
        match &self.demos {
            DemoSource::Expert { expert, .. } => Some(expert),
            DemoSource::Dataset(_) => None,
        }
    }

    /// The dataset, when the demonstrations are read from one.
    pub fn dataset(&self) -> Option<&DatasetSpec> {
        match &self.demos {
            DemoSource::Dataset(d) => Some(d),
            DemoSource::Expert { .. } => None,
        }
    }

    /// What the expert's factory and check receive: the recipe's environment, its params, the
    /// cache folder and `[expert] params`; an error for a recipe without an expert.
    pub fn expert_args(&self) -> anyhow::Result<ExpertArgs<'_>> {
        let expert = self.expert().ok_or_else(|| {
            anyhow::anyhow!(
                "{}: the demonstrations come from a dataset; there is no expert",
                self.file.display()
            )
        })?;
        Ok(ExpertArgs {
            env: &self.env()?.builder,
            cache_dir: &self.cache_dir,
            params: &expert.params,
        })
    }

    /// Build the expert (which may be slow: `dqn` trains unless its network is cached). The
    /// runner calls it only when the demonstrations are not cached.
    pub fn build_expert(&self) -> anyhow::Result<Box<dyn usn_core::policy::Policy>> {
        let args = self.expert_args()?;
        let expert = self.expert().expect("expert_args checked it");
        (expert.make)(&args).map_err(|e| {
            e.context(format!(
                "building expert `{}` (`expert.kind`, `expert.params`) for `{}`",
                expert.kind, args.env.id
            ))
        })
    }

    /// What a dataset plugin receives besides its params.
    pub fn dataset_context<'a>(&'a self, d: &'a DatasetSpec) -> DatasetContext<'a> {
        DatasetContext {
            base_dir: &d.base_dir,
            seed: d.seed,
            cache_dir: &self.cache_dir,
        }
    }

    /// A canonical description of the demonstrations (their cache key, part of every trial
    /// key): env, expert, budget, seed and (when portable) the arithmetic for collected ones;
    /// the dataset's name, params, seed and content fingerprint for a dataset.
    pub fn demos_description(&self) -> serde_json::Value {
        match &self.demos {
            DemoSource::Expert {
                expert,
                budget,
                seed,
            } => {
                let env = &self
                    .env
                    .as_ref()
                    .expect("an expert recipe has an env")
                    .builder;
                let mut description = serde_json::json!({
                    "env": env.id, "env_params": env.params,
                    "expert": expert.kind, "expert_params": expert.params,
                    "budget": budget, "seed": seed,
                });
                // A learned expert trains in the recipe's arithmetic; native descriptions
                // (and so their cache entries and trial keys) stay as they were.
                if self.arithmetic != usn_core::nn::Arithmetic::Native {
                    description["arithmetic"] = self.arithmetic.name().into();
                }
                description
            }
            DemoSource::Dataset(d) => serde_json::json!({
                "dataset": d.name, "params": d.params, "seed": d.seed,
                "fingerprint": d.fingerprint.hex,
            }),
        }
    }

    /// Number of trials the recipe expands to.
    pub fn trial_count(&self) -> usize {
        self.noise.iter().map(|n| n.rates.len()).sum::<usize>()
            * self.methods.len()
            * self.seeds.len()
    }
}
