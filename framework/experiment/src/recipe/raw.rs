//! The recipe as written: TOML deserialised with every key checked (`deny_unknown_fields`)
//! and spans kept for error messages. Only [`super::Recipe`] (validated) reaches the runner.

use serde::Deserialize;
use toml::Spanned;

/// A whole recipe file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawRecipe {
    pub experiment: RawExperiment,
    pub env: RawEnv,
    pub expert: RawExpert,
    pub demonstrations: Spanned<RawDemonstrations>,
    pub noise: Spanned<Vec<RawNoise>>,
    pub methods: Spanned<Vec<RawMethod>>,
    #[serde(default)]
    pub evaluation: RawEvaluation,
    pub study: Option<Spanned<RawStudy>>,
}

/// `[study]`: the correlation study (SPEC §8), run by `usn study`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawStudy {
    pub method: Option<Spanned<String>>,
    pub estimators: Option<Spanned<Vec<Spanned<String>>>>,
    pub batch_size: Option<Spanned<usize>>,
}

/// `[experiment]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawExperiment {
    pub name: Spanned<String>,
    pub seeds: Spanned<Vec<u64>>,
    pub output: Spanned<String>,
    #[serde(default)]
    pub seed: u64,
    pub threads: Option<Spanned<usize>>,
    pub cache_dir: Option<String>,
}

/// `[env]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawEnv {
    pub id: Spanned<String>,
    pub params: Option<Spanned<toml::Table>>,
}

/// `[expert]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawExpert {
    pub kind: Spanned<String>,
    pub params: Option<Spanned<toml::Table>>,
}

/// `[demonstrations]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawDemonstrations {
    pub steps: Option<Spanned<usize>>,
    pub episodes: Option<Spanned<usize>>,
    #[serde(default)]
    pub seed: u64,
}

/// One `[[noise]]` entry.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawNoise {
    pub kind: Spanned<String>,
    pub name: Option<Spanned<String>>,
    pub rates: Spanned<Vec<Spanned<f64>>>,
    pub params: Option<Spanned<toml::Table>>,
    pub path: Option<Spanned<String>>,
    pub sandbox: Option<Spanned<toml::Table>>,
}

/// One `[[methods]]` entry.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawMethod {
    pub name: Spanned<String>,
    pub learner: Spanned<String>,
    pub loss: Spanned<String>,
    pub q: Option<Spanned<f64>>,
    pub positive: Option<Spanned<String>>,
    pub estimator: Option<Spanned<String>>,
    pub estimator_params: Option<Spanned<toml::Table>>,
    pub lambda_neg: Option<Spanned<f64>>,
    pub alpha: Option<Spanned<f64>>,
    pub params: Option<Spanned<toml::Table>>,
}

/// `[evaluation]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawEvaluation {
    #[serde(default = "default_episodes")]
    pub episodes: Spanned<usize>,
    #[serde(default = "default_eval_seed")]
    pub seed: u64,
    #[serde(default)]
    pub policy: usn_core::eval::EvalPolicy,
    pub metric: Option<Spanned<String>>,
}

fn default_episodes() -> Spanned<usize> {
    Spanned::new(0..0, 10)
}

fn default_eval_seed() -> u64 {
    1_000_000
}

impl Default for RawEvaluation {
    fn default() -> Self {
        Self {
            episodes: default_episodes(),
            seed: default_eval_seed(),
            policy: Default::default(),
            metric: None,
        }
    }
}
