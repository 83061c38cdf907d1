//! TOML recipes: environment × expert × demonstrations × noise models × rates × methods
//! (learner, loss, estimator) × seeds, and the evaluation. A recipe is parsed
//! ([`raw::RawRecipe`]) and then validated into a [`Recipe`] before any work starts; every
//! problem is reported at once with the file, line and key ([`RecipeError`]). Every key is
//! documented in `examples/recipes/README.md`.

mod error;
pub mod raw;
mod validate;

pub use error::{Issue, RecipeError, MAX_KEY_CHARS};
pub use validate::limits;

use std::path::{Path, PathBuf};
use std::sync::Arc;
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
    /// The environment.
    pub env: EnvSpec,
    /// The expert.
    pub expert: ExpertSpec,
    /// What demonstrations to collect.
    pub demos: DemoSpec,
    /// The noise models, each with its rates.
    pub noise: Vec<NoiseSpec>,
    /// The methods compared.
    pub methods: Vec<MethodSpec>,
    /// Seeds of the evaluation episodes (the same for every policy).
    pub eval_seeds: Vec<u64>,
    /// Greedy (the default, SPEC §6) or sampled actions during evaluation.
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

/// The demonstrations of a recipe.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DemoSpec {
    /// How many.
    pub budget: Budget,
    /// The collection seed.
    pub seed: u64,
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
    /// A canonical description of everything that configures it (for trial keys).
    pub description: serde_json::Value,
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
        Ok(Self::parse(path, &source, registry)?)
    }

    /// Validate recipe text (`path` names it in errors): unknown keys, wrong types, unknown
    /// names, values out of range (every count against its upper bound) and the output and
    /// cache folders (creatable, without creating them), every problem at once. Text over
    /// [`MAX_RECIPE_BYTES`] is refused unread.
    pub fn parse(path: &Path, source: &str, registry: &Registry) -> Result<Self, RecipeError> {
        if source.len() > MAX_RECIPE_BYTES {
            return Err(too_large(path));
        }
        let doc = toml_edit::ImDocument::parse(source)
            .map_err(|e| error::Issues::from_syntax(path, source, &e))?;
        let mut issues = error::Issues::new(path, source);
        let raw = raw::read(doc.as_table(), &mut issues);
        validate::validate(issues, source, raw, registry)
    }

    /// What the expert's factory and check receive: the recipe's environment, its params, the
    /// cache folder and `[expert] params`.
    pub fn expert_args(&self) -> ExpertArgs<'_> {
        ExpertArgs {
            env: &self.env.builder,
            cache_dir: &self.cache_dir,
            params: &self.expert.params,
        }
    }

    /// Build the expert (which may be slow: `dqn` trains unless its network is cached). The
    /// runner calls it only when the demonstrations are not cached.
    pub fn build_expert(&self) -> anyhow::Result<Box<dyn usn_core::policy::Policy>> {
        (self.expert.make)(&self.expert_args()).map_err(|e| {
            e.context(format!(
                "building expert `{}` (`expert.kind`, `expert.params`) for `{}`",
                self.expert.kind, self.env.builder.id
            ))
        })
    }

    /// A canonical description of the demonstrations (their cache key).
    pub fn demos_description(&self) -> serde_json::Value {
        serde_json::json!({
            "env": self.env.builder.id, "env_params": self.env.builder.params,
            "expert": self.expert.kind, "expert_params": self.expert.params,
            "budget": self.demos.budget, "seed": self.demos.seed,
        })
    }

    /// Number of trials the recipe expands to.
    pub fn trial_count(&self) -> usize {
        self.noise.iter().map(|n| n.rates.len()).sum::<usize>()
            * self.methods.len()
            * self.seeds.len()
    }
}
