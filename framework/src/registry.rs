//! The registry: every environment, expert, noise model, uncertainty estimator and learner is
//! registered here by name; recipes look names up here, and `usn list` prints it.
//!
//! [`Registry::builtin`] holds what the framework itself provides; the `usn` binary adds the
//! learner plugins (`plugins/*`).

use crate::env::{Acrobot, CartPole, Env, MountainCar};
use crate::expert::{AcrobotHeuristic, CartPoleHeuristic, MountainCarHeuristic, Policy};
use crate::learner::LearnerPlugin;
use crate::noise::{NoiseModel, PairFlip, StateDependent, Symmetric};
use crate::uncertainty::{Ece, Entropy, MaxProb, McDropout, UncertaintyEstimator};
use serde::de::DeserializeOwned;
use std::collections::BTreeMap;
use std::sync::Arc;

/// Builds an environment from its recipe parameters.
pub type EnvFactory = Arc<dyn Fn(&toml::Table) -> anyhow::Result<Box<dyn Env>> + Send + Sync>;
/// Builds an environment of a family of ids sharing a prefix (e.g. `gym:`) from its full id and
/// its recipe parameters.
pub type EnvFamilyFactory =
    Arc<dyn Fn(&str, &toml::Table) -> anyhow::Result<Box<dyn Env>> + Send + Sync>;
/// Builds an expert from its context ([`ExpertArgs`]): called only when demonstrations must
/// actually be collected (a demonstration-cache miss), never while a recipe is validated. It
/// may be slow (e.g. train a DQN).
pub type ExpertFactory =
    Arc<dyn Fn(&ExpertArgs<'_>) -> anyhow::Result<Box<dyn Policy>> + Send + Sync>;
/// Checks an expert's parameters ([`ExpertArgs::params`]) without building it: called when a
/// recipe is validated, so it must be cheap (no training, no environment built). The message
/// of an `Err` is reported at the recipe key `expert.params`.
pub type ExpertCheck = Arc<dyn Fn(&ExpertArgs<'_>) -> Result<(), String> + Send + Sync>;

/// What an expert's [`ExpertCheck`] and [`ExpertFactory`] receive: the recipe's environment
/// (its id, its `[env] params` and a way to build fresh instances of it), the recipe's cache
/// folder and the `[expert] params`.
#[derive(Clone, Copy)]
pub struct ExpertArgs<'a> {
    /// The recipe's `env.id` (e.g. `CartPole-v1`, `gym:LunarLander-v3`).
    pub env_id: &'a str,
    /// The recipe's `[env] params`.
    pub env_params: &'a toml::Table,
    /// The environment's factory; [`ExpertArgs::new_env`] calls it with `env_params`.
    pub make_env: &'a EnvFactory,
    /// The recipe's `experiment.cache_dir`; an expert that stores anything (a trained network)
    /// keeps it under a sub-folder of its own (e.g. `<cache_dir>/experts/`).
    pub cache_dir: &'a std::path::Path,
    /// The recipe's `[expert] params`.
    pub params: &'a toml::Table,
}

impl ExpertArgs<'_> {
    /// A fresh instance of the recipe's environment, built with the recipe's `[env] params`.
    pub fn new_env(&self) -> anyhow::Result<Box<dyn Env>> {
        (self.make_env)(self.env_params)
    }
}

impl std::fmt::Debug for ExpertArgs<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ExpertArgs")
            .field("env_id", &self.env_id)
            .field("env_params", self.env_params)
            .field("cache_dir", &self.cache_dir)
            .field("params", self.params)
            .finish_non_exhaustive()
    }
}

/// The environment pattern of an expert registered for every environment
/// ([`Registry::register_expert`]).
pub const ANY_ENV: &str = "*";
/// Builds a noise model from its recipe entry.
pub type NoiseFactory =
    Arc<dyn Fn(&NoiseArgs<'_>) -> Result<Arc<dyn NoiseModel>, String> + Send + Sync>;

/// What a `[[noise]]` entry gives its noise model's factory.
#[derive(Debug, Clone, Copy)]
pub struct NoiseArgs<'a> {
    /// The entry's `params` table.
    pub params: &'a toml::Table,
    /// The entry's `path` (plugins loaded from a file).
    pub path: Option<&'a std::path::Path>,
    /// The entry's `sandbox` table (limits of sandboxed plugins).
    pub sandbox: &'a toml::Table,
    /// The recipe's `experiment.cache_dir`; a model that caches anything (a compiled plugin)
    /// keeps it under a sub-folder of its own (e.g. `<cache_dir>/wasm/`).
    pub cache_dir: &'a std::path::Path,
}

impl NoiseArgs<'_> {
    /// The `params` of a built-in model, rejecting `path` and `sandbox`, which it takes neither.
    pub fn builtin(&self, what: &str) -> Result<&toml::Table, String> {
        if self.path.is_some() {
            return Err(format!(
                "{what} takes no `path` (only `kind = \"wasm\"` does)"
            ));
        }
        if !self.sandbox.is_empty() {
            return Err(format!(
                "{what} takes no `sandbox` (only `kind = \"wasm\"` does)"
            ));
        }
        Ok(self.params)
    }
}
/// Builds an estimator from its recipe `estimator_params`.
pub type EstimatorFactory =
    Arc<dyn Fn(&toml::Table) -> Result<Arc<dyn UncertaintyEstimator>, String> + Send + Sync>;

/// A registered item: its name, a one-line summary and its factory.
#[derive(Clone)]
pub struct Entry<F> {
    /// The name recipes use.
    pub name: String,
    /// One line for `usn list`.
    pub summary: String,
    /// Builds the item.
    pub make: F,
}

/// A registered expert, for the environments it supports.
#[derive(Clone)]
pub struct ExpertEntry {
    /// The name recipes use (`[expert] kind`).
    pub name: String,
    /// One line for `usn list`.
    pub summary: String,
    /// The environments it can act in, as patterns: an exact id (`CartPole-v1`), a prefix
    /// ending in `*` (`gym:*`: every id that starts with `gym:`), or [`ANY_ENV`] (`*`: every
    /// environment, including those registered later).
    pub envs: Vec<String>,
    /// Checks its parameters when a recipe is validated (cheap; builds nothing).
    pub check: ExpertCheck,
    /// Builds it when demonstrations are collected.
    pub make: ExpertFactory,
}

impl ExpertEntry {
    /// How specifically this expert serves `env_id`: `None` if it does not, else a rank where
    /// larger is more specific (an exact id beats a longer prefix beats a shorter one beats
    /// [`ANY_ENV`]).
    fn specificity(&self, env_id: &str) -> Option<usize> {
        self.envs
            .iter()
            .filter_map(|pattern| match pattern.strip_suffix('*') {
                None => (pattern == env_id).then_some(usize::MAX),
                Some(prefix) => env_id.starts_with(prefix).then_some(prefix.len()),
            })
            .max()
    }

    /// Whether it can act in `env_id`.
    pub fn serves(&self, env_id: &str) -> bool {
        self.specificity(env_id).is_some()
    }

    /// Its environment patterns as `usn list` shows them (`*` reads "any environment").
    pub fn envs_label(&self) -> String {
        self.envs
            .iter()
            .map(|e| {
                if e == ANY_ENV {
                    "any environment".to_string()
                } else {
                    e.clone()
                }
            })
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// Everything recipes can name.
#[derive(Clone, Default)]
pub struct Registry {
    envs: BTreeMap<String, Entry<EnvFactory>>,
    env_prefixes: Vec<Entry<EnvFamilyFactory>>,
    experts: Vec<ExpertEntry>,
    noise: BTreeMap<String, Entry<NoiseFactory>>,
    estimators: BTreeMap<String, Entry<EstimatorFactory>>,
    learners: BTreeMap<String, Arc<dyn LearnerPlugin>>,
}

/// Deserialize plugin parameters from a TOML table, with serde's message on failure
/// (unknown keys and wrong types name the key).
pub fn params_from_table<T: DeserializeOwned>(table: &toml::Table) -> Result<T, String> {
    toml::Value::Table(table.clone())
        .try_into::<T>()
        .map_err(|e| e.message().to_string())
}

fn no_params(what: &str, table: &toml::Table) -> Result<(), String> {
    match table.keys().next() {
        None => Ok(()),
        Some(k) => Err(format!("{what} takes no parameters, got `{k}`")),
    }
}

impl Registry {
    /// An empty registry.
    pub fn new() -> Self {
        Self::default()
    }

    /// The framework's own environments, experts, noise models and estimators.
    pub fn builtin() -> Self {
        let mut r = Self::new();
        r.register_env(
            "CartPole-v1",
            "native CartPole-v1 (gymnasium 1.x dynamics, 500-step limit)",
            |p| {
                no_params("CartPole-v1", p).map_err(anyhow::Error::msg)?;
                Ok(Box::new(CartPole::new()))
            },
        );
        r.register_expert(
            "heuristic",
            "CartPole: push towards the pole's fall, action = 1 if θ + 0.5·θ̇ > 0",
            &["CartPole-v1"],
            |a| no_params("the CartPole heuristic", a.params),
            |_| Ok(Box::new(CartPoleHeuristic)),
        );
        r.register_env(
            "Acrobot-v1",
            "native Acrobot-v1 (gymnasium 1.x book dynamics, RK4, 500-step limit)",
            |p| {
                no_params("Acrobot-v1", p).map_err(anyhow::Error::msg)?;
                Ok(Box::new(Acrobot::new()))
            },
        );
        r.register_expert(
            "heuristic",
            "Acrobot: torque with the sign of 0.5·θ̇2 − θ̇1 (action 2 if > 0, else 0)",
            &["Acrobot-v1"],
            |a| no_params("the Acrobot heuristic", a.params),
            |_| Ok(Box::new(AcrobotHeuristic)),
        );
        r.register_env(
            "MountainCar-v0",
            "native MountainCar-v0 (gymnasium 1.x dynamics, 200-step limit)",
            |p| {
                no_params("MountainCar-v0", p).map_err(anyhow::Error::msg)?;
                Ok(Box::new(MountainCar::new()))
            },
        );
        r.register_expert(
            "heuristic",
            "MountainCar: push with the motion, action 2 if ẋ ≥ 0.03·(x + 0.4), else 0",
            &["MountainCar-v0"],
            |a| no_params("the MountainCar heuristic", a.params),
            |_| Ok(Box::new(MountainCarHeuristic)),
        );
        r.register_noise(
            "symmetric",
            "keep a w.p. 1−ε, else uniform over the other actions (SPEC §2)",
            |a| {
                no_params("symmetric noise", a.builtin("symmetric noise")?)?;
                Ok(Arc::new(Symmetric))
            },
        );
        r.register_noise(
            "pair-flip",
            "keep a w.p. 1−ε, else a+1 mod |A| (SPEC §2)",
            |a| {
                no_params("pair-flip noise", a.builtin("pair-flip noise")?)?;
                Ok(Arc::new(PairFlip))
            },
        );
        r.register_noise("state-dependent", "per-sample rate ~ TruncN(ε, 0.1²), destination from s·W_a (SPEC §2); params: shared_weights", |a| {
            Ok(Arc::new(params_from_table::<StateDependent>(a.builtin("state-dependent noise")?)?))
        });
        r.register_estimator(
            "ece",
            "expected calibration error, 15 bins (SPEC §3; default)",
            |p| {
                no_params("ece", p)?;
                Ok(Arc::new(Ece::default()))
            },
        );
        r.register_estimator(
            "entropy",
            "mean normalised predictive entropy H(p)/ln|A| (SPEC §3)",
            |p| {
                no_params("entropy", p)?;
                Ok(Arc::new(Entropy))
            },
        );
        r.register_estimator("max-prob", "mean of 1 − max_k p_k (SPEC §3)", |p| {
            no_params("max-prob", p)?;
            Ok(Arc::new(MaxProb))
        });
        r.register_estimator(
            "mc-dropout",
            "4 × mean variance over T dropout passes (SPEC §3); params: passes (10); needs dropout",
            |p| {
                let est = params_from_table::<McDropout>(p)?;
                if est.passes < 2 {
                    return Err(format!("`passes` must be at least 2, got {}", est.passes));
                }
                Ok(Arc::new(est))
            },
        );
        crate::expert::dqn::register(&mut r);
        r
    }

    /// Register an environment.
    pub fn register_env(
        &mut self,
        id: &str,
        summary: &str,
        make: impl Fn(&toml::Table) -> anyhow::Result<Box<dyn Env>> + Send + Sync + 'static,
    ) {
        self.envs.insert(
            id.into(),
            Entry {
                name: id.into(),
                summary: summary.into(),
                make: Arc::new(make),
            },
        );
    }

    /// Register a family of environments: every id that starts with `prefix` (and is longer)
    /// and is not registered exactly is built by `make`, which receives the full id.
    pub fn register_env_prefix(
        &mut self,
        prefix: &str,
        summary: &str,
        make: impl Fn(&str, &toml::Table) -> anyhow::Result<Box<dyn Env>> + Send + Sync + 'static,
    ) {
        self.env_prefixes.push(Entry {
            name: prefix.into(),
            summary: summary.into(),
            make: Arc::new(make),
        });
    }

    /// Register an expert for the environments matching `envs`: exact ids, prefixes ending in
    /// `*` (`"gym:*"`), or [`ANY_ENV`] (`"*"`, every environment, including environments
    /// registered later). `check` validates `[expert] params` when a recipe is validated and
    /// must be cheap; `make` builds the expert only when demonstrations are collected.
    /// Several experts may share a name; for an environment, the most specific match wins
    /// (exact id, then the longest prefix, then `*`).
    pub fn register_expert(
        &mut self,
        name: &str,
        summary: &str,
        envs: &[&str],
        check: impl Fn(&ExpertArgs<'_>) -> Result<(), String> + Send + Sync + 'static,
        make: impl Fn(&ExpertArgs<'_>) -> anyhow::Result<Box<dyn Policy>> + Send + Sync + 'static,
    ) {
        self.experts.push(ExpertEntry {
            name: name.into(),
            summary: summary.into(),
            envs: envs.iter().map(|e| e.to_string()).collect(),
            check: Arc::new(check),
            make: Arc::new(make),
        });
    }

    /// Register a noise model.
    pub fn register_noise(
        &mut self,
        name: &str,
        summary: &str,
        make: impl Fn(&NoiseArgs<'_>) -> Result<Arc<dyn NoiseModel>, String> + Send + Sync + 'static,
    ) {
        self.noise.insert(
            name.into(),
            Entry {
                name: name.into(),
                summary: summary.into(),
                make: Arc::new(make),
            },
        );
    }

    /// Register an uncertainty estimator.
    pub fn register_estimator(
        &mut self,
        name: &str,
        summary: &str,
        make: impl Fn(&toml::Table) -> Result<Arc<dyn UncertaintyEstimator>, String>
            + Send
            + Sync
            + 'static,
    ) {
        self.estimators.insert(
            name.into(),
            Entry {
                name: name.into(),
                summary: summary.into(),
                make: Arc::new(make),
            },
        );
    }

    /// Register a learner plugin.
    pub fn register_learner(&mut self, plugin: impl LearnerPlugin + 'static) {
        self.learners
            .insert(plugin.name().to_string(), Arc::new(plugin));
    }

    /// The environment registered as `id`, exactly or through a prefix
    /// ([`Registry::register_env_prefix`]; exact ids win).
    pub fn env(&self, id: &str) -> Option<Entry<EnvFactory>> {
        if let Some(e) = self.envs.get(id) {
            return Some(e.clone());
        }
        let family = self
            .env_prefixes
            .iter()
            .find(|p| id.len() > p.name.len() && id.starts_with(&p.name))?;
        let (make, full_id) = (family.make.clone(), id.to_string());
        Some(Entry {
            name: id.into(),
            summary: family.summary.clone(),
            make: Arc::new(move |params| make(&full_id, params)),
        })
    }

    /// The expert `name` for environment `env_id`: of the experts called `name` that serve it,
    /// the most specific (see [`Registry::register_expert`]; on a tie, the first registered).
    pub fn expert(&self, name: &str, env_id: &str) -> Option<&ExpertEntry> {
        let mut best: Option<(usize, &ExpertEntry)> = None;
        for e in self.experts.iter().filter(|e| e.name == name) {
            if let Some(rank) = e.specificity(env_id) {
                if best.is_none_or(|(b, _)| rank > b) {
                    best = Some((rank, e));
                }
            }
        }
        best.map(|(_, e)| e)
    }

    /// Names of the experts for `env_id`, each once, in registration order.
    pub fn experts_for(&self, env_id: &str) -> Vec<String> {
        let mut names: Vec<String> = Vec::new();
        for e in self.experts.iter().filter(|e| e.serves(env_id)) {
            if !names.contains(&e.name) {
                names.push(e.name.clone());
            }
        }
        names
    }

    /// The noise model registered as `name`.
    pub fn noise(&self, name: &str) -> Option<&Entry<NoiseFactory>> {
        self.noise.get(name)
    }

    /// The estimator registered as `name`.
    pub fn estimator(&self, name: &str) -> Option<&Entry<EstimatorFactory>> {
        self.estimators.get(name)
    }

    /// The learner plugin registered as `name`.
    pub fn learner(&self, name: &str) -> Option<&Arc<dyn LearnerPlugin>> {
        self.learners.get(name)
    }

    /// Names per category, for error messages.
    pub fn names(&self, category: Category) -> Vec<String> {
        match category {
            Category::Env => self
                .envs
                .keys()
                .cloned()
                .chain(self.env_prefixes.iter().map(|p| format!("{}<id>", p.name)))
                .collect(),
            Category::Expert => {
                let mut names: Vec<String> = Vec::new();
                for e in &self.experts {
                    if !names.contains(&e.name) {
                        names.push(e.name.clone());
                    }
                }
                names
            }
            Category::Noise => self.noise.keys().cloned().collect(),
            Category::Estimator => self.estimators.keys().cloned().collect(),
            Category::Learner => self.learners.keys().cloned().collect(),
        }
    }

    /// `(category, name, summary)` of everything registered, for `usn list`.
    pub fn listing(&self) -> Vec<(Category, String, String)> {
        let mut out = Vec::new();
        out.extend(
            self.envs
                .values()
                .map(|e| (Category::Env, e.name.clone(), e.summary.clone())),
        );
        out.extend(
            self.env_prefixes
                .iter()
                .map(|p| (Category::Env, format!("{}<id>", p.name), p.summary.clone())),
        );
        // Experts grouped by name (stable: registration order within a name).
        let mut experts: Vec<&ExpertEntry> = self.experts.iter().collect();
        experts.sort_by(|a, b| a.name.cmp(&b.name));
        out.extend(experts.into_iter().map(|e| {
            (
                Category::Expert,
                e.name.clone(),
                format!("[{}] {}", e.envs_label(), e.summary),
            )
        }));
        out.extend(
            self.noise
                .values()
                .map(|e| (Category::Noise, e.name.clone(), e.summary.clone())),
        );
        out.extend(
            self.estimators
                .values()
                .map(|e| (Category::Estimator, e.name.clone(), e.summary.clone())),
        );
        out.extend(self.learners.values().map(|l| {
            (
                Category::Learner,
                l.name().to_string(),
                l.summary().to_string(),
            )
        }));
        out
    }
}

/// The kinds of things the registry holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Category {
    /// Environments.
    Env,
    /// Experts.
    Expert,
    /// Noise models.
    Noise,
    /// Uncertainty estimators.
    Estimator,
    /// Learners.
    Learner,
}

impl std::fmt::Display for Category {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Env => "environments",
            Self::Expert => "experts",
            Self::Noise => "noise models",
            Self::Estimator => "uncertainty estimators",
            Self::Learner => "learners",
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtins_are_registered_and_params_are_checked() {
        let r = Registry::builtin();
        assert_eq!(
            r.names(Category::Noise),
            vec!["pair-flip", "state-dependent", "symmetric"]
        );
        assert_eq!(
            r.names(Category::Estimator),
            vec!["ece", "entropy", "max-prob", "mc-dropout"]
        );
        assert!(r.expert("heuristic", "CartPole-v1").is_some());
        assert!(r.expert("heuristic", "Other-v0").is_none());
        assert!(r.expert("dqn", "CartPole-v1").is_some());
        let mut typo = toml::Table::new();
        typo.insert("gama".into(), toml::Value::Float(0.9));
        let cartpole = r.env("CartPole-v1").unwrap().make;
        let none = toml::Table::new();
        let args = ExpertArgs {
            env_id: "CartPole-v1",
            env_params: &none,
            make_env: &cartpole,
            cache_dir: std::path::Path::new("/nonexistent"),
            params: &typo,
        };
        let err = (r.expert("dqn", "CartPole-v1").unwrap().check)(&args)
            .err()
            .unwrap();
        assert!(err.contains("unknown field `gama`"), "{err}");
        assert!(
            (r.expert("dqn", "CartPole-v1").unwrap().check)(&ExpertArgs {
                params: &none,
                ..args
            })
            .is_ok()
        );
        for id in ["Acrobot-v1", "MountainCar-v0"] {
            let env = (r.env(id).unwrap().make)(&toml::Table::new()).unwrap();
            assert_eq!((env.id(), env.num_actions()), (id, 3));
            assert_eq!(r.experts_for(id), vec!["heuristic", "dqn"]);
        }
        let mut bad = toml::Table::new();
        bad.insert("sharedweights".into(), toml::Value::Boolean(true));
        let empty = toml::Table::new();
        let args = |p| NoiseArgs {
            params: p,
            path: None,
            sandbox: &empty,
            cache_dir: std::path::Path::new("/nonexistent"),
        };
        let err = (r.noise("state-dependent").unwrap().make)(&args(&bad))
            .err()
            .unwrap();
        assert!(err.contains("unknown field `sharedweights`"), "{err}");
        let mut passes = toml::Table::new();
        passes.insert("passes".into(), toml::Value::Integer(1));
        assert!((r.estimator("mc-dropout").unwrap().make)(&passes).is_err());
    }

    /// `*` serves every environment, also one registered after the expert; a prefix pattern
    /// serves its family; the most specific registration of a name wins.
    #[test]
    fn expert_patterns_match_any_env_prefixes_and_exact_ids() {
        let mut r = Registry::builtin();
        r.register_env("Later-v0", "registered after dqn", |_| {
            Ok(Box::new(CartPole::new()))
        });
        assert_eq!(r.experts_for("Later-v0"), vec!["dqn"]);
        assert!(r.expert("dqn", "gym:LunarLander-v3").is_some());
        assert!(r.expert("heuristic", "Later-v0").is_none());
        let ok = |_: &ExpertArgs<'_>| Ok(());
        r.register_expert("x", "family", &["fam:*"], ok, |_| {
            Ok(Box::new(CartPoleHeuristic))
        });
        r.register_expert("x", "exact", &["fam:one"], ok, |_| {
            Ok(Box::new(CartPoleHeuristic))
        });
        r.register_expert("x", "any", &[ANY_ENV], ok, |_| {
            Ok(Box::new(CartPoleHeuristic))
        });
        let summary = |id| r.expert("x", id).map(|e| e.summary.as_str());
        assert_eq!(summary("fam:one"), Some("exact"));
        assert_eq!(summary("fam:two"), Some("family"));
        assert_eq!(summary("Other-v0"), Some("any"));
        assert_eq!(r.experts_for("fam:one"), vec!["dqn", "x"]);
        assert_eq!(
            r.names(Category::Expert),
            vec!["heuristic", "dqn", "x"],
            "each name once"
        );
        let listed: Vec<String> = r
            .listing()
            .into_iter()
            .filter(|(c, n, _)| *c == Category::Expert && n == "dqn")
            .map(|(_, _, s)| s)
            .collect();
        assert_eq!(listed.len(), 1);
        assert!(listed[0].starts_with("[any environment] DQN"), "{listed:?}");
    }

    #[test]
    fn prefix_envs_receive_the_full_id_and_exact_ids_win() {
        let mut r = Registry::builtin();
        r.register_env_prefix("fam:", "a family", |id, _| {
            assert!(id.starts_with("fam:"), "{id}");
            if id == "fam:bad" {
                anyhow::bail!("no such member");
            }
            let mut env = CartPole::new();
            env.reset(id.len() as u64)?;
            Ok(Box::new(env))
        });
        r.register_env("fam:exact", "exact", |_| Ok(Box::new(Acrobot::new())));
        let none = toml::Table::new();
        let e = r.env("fam:CartPole-v1").unwrap();
        assert_eq!(
            (e.name.as_str(), e.summary.as_str()),
            ("fam:CartPole-v1", "a family")
        );
        assert_eq!((e.make)(&none).unwrap().num_actions(), 2);
        assert_eq!(
            (r.env("fam:exact").unwrap().make)(&none)
                .unwrap()
                .num_actions(),
            3
        );
        assert!((r.env("fam:bad").unwrap().make)(&none).is_err());
        assert!(r.env("fam:").is_none());
        assert!(r.env("other:x").is_none());
        assert!(r.names(Category::Env).contains(&"fam:<id>".to_string()));
        assert!(r
            .listing()
            .iter()
            .any(|(c, n, _)| *c == Category::Env && n == "fam:<id>"));
    }
}
