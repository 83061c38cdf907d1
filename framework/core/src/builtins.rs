//! The framework's own registrations: the native environments and their heuristic experts,
//! the DQN expert, the noise models of method §2, the estimators of method §3 and the `npy` dataset.

use crate::env::{Acrobot, CartPole, CartPoleV0, MountainCar};
use crate::expert::{dqn, AcrobotHeuristic, CartPoleHeuristic, MountainCarHeuristic};
use crate::noise::inverse_dynamics::InverseDynamicsParams;
use crate::noise::{PairFlip, StateDependent, Symmetric};
use crate::params::{no_params, params_from_table, ParamError};
use crate::registry::{Registry, ANY_ENV};
use crate::uncertainty::{
    Ece, EceDebiased, EceMass, EceParams, EceSweep, Entropy, MaxProb, McDropout,
};
use std::sync::Arc;

/// The most stochastic forward passes MC dropout may make per batch.
pub const MAX_DROPOUT_PASSES: usize = 10_000;

impl Registry {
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
        r.register_env(
            "CartPole-v0",
            "native CartPole-v0 (CartPole-v1's dynamics, 200-step limit; the paper's Table 17)",
            |p| {
                no_params("CartPole-v0", p).map_err(anyhow::Error::msg)?;
                Ok(Box::new(CartPoleV0::new()))
            },
        );
        r.register_expert(
            "heuristic",
            "CartPole: push towards the pole's fall, action = 1 if θ + 0.5·θ̇ > 0",
            &["CartPole-v1", "CartPole-v0"],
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
        r.register_dataset(crate::dataset::NpyDataset);
        r.register_noise(
            "symmetric",
            "keep a w.p. 1−ε, else uniform over the other actions (method §2)",
            |a| {
                no_params("symmetric noise", a.builtin("symmetric noise")?)?;
                Ok(Arc::new(Symmetric))
            },
        );
        r.register_noise(
            "pair-flip",
            "keep a w.p. 1−ε, else a+1 mod |A| (method §2)",
            |a| {
                no_params("pair-flip noise", a.builtin("pair-flip noise")?)?;
                Ok(Arc::new(PairFlip))
            },
        );
        r.register_noise("state-dependent", "per-sample rate ~ TruncN(ε, 0.1²), destination from s·W_a (method §2); params: shared_weights", |a| {
            Ok(Arc::new(params_from_table::<StateDependent>(a.builtin("state-dependent noise")?)?))
        });
        r.register_noise(
            "inverse-dynamics",
            "CIL's noisy commands: an inverse-dynamics model I(c | s, s') trained on a labelled fraction ρ = 1 − ε labels the rest (method §6); params: conv, hidden, updates, batch_size, lr",
            |a| {
                Ok(Arc::new(
                    params_from_table::<InverseDynamicsParams>(a.builtin("inverse-dynamics noise")?)?
                        .check()?,
                ))
            },
        );
        r.register_estimator(
            "ece",
            "expected calibration error, 15 equal-width bins (method §3; default); params: bins, scope = batch|window|epoch, window",
            |p| {
                let (scope, bins) = params_from_table::<EceParams>(p)?.check(Some(15))?;
                Ok(Arc::new(Ece { bins, scope }))
            },
        );
        r.register_estimator(
            "ece-mass",
            "ECE with equal-mass bins (15); params: bins, scope, window",
            |p| {
                let (scope, bins) = params_from_table::<EceParams>(p)?.check(Some(15))?;
                Ok(Arc::new(EceMass { bins, scope }))
            },
        );
        r.register_estimator(
            "ece-sweep",
            "ECE_sweep (Roelofs et al. 2022): the most equal-mass bins that keep accuracy monotone; params: scope, window",
            |p| {
                let (scope, _) = params_from_table::<EceParams>(p)?.check(None)?;
                Ok(Arc::new(EceSweep { scope }))
            },
        );
        r.register_estimator(
            "ece-debiased",
            "debiased squared calibration error (Kumar et al. 2019; Bröcker 2012), equal-mass bins (15); params: bins, scope, window",
            |p| {
                let (scope, bins) = params_from_table::<EceParams>(p)?.check(Some(15))?;
                Ok(Arc::new(EceDebiased { bins, scope }))
            },
        );
        r.register_estimator(
            "entropy",
            "mean normalised predictive entropy H(p)/ln|A| (method §3)",
            |p| {
                no_params("entropy", p)?;
                Ok(Arc::new(Entropy))
            },
        );
        r.register_estimator("max-prob", "mean of 1 − max_k p_k (method §3)", |p| {
            no_params("max-prob", p)?;
            Ok(Arc::new(MaxProb))
        });
        r.register_estimator(
            "mc-dropout",
            "4 × mean variance over T dropout passes (method §3); params: passes (10); needs dropout",
            |p| {
                let est = params_from_table::<McDropout>(p)?;
                if !(2..=MAX_DROPOUT_PASSES).contains(&est.passes) {
                    return Err(ParamError::param(
                        "passes",
                        format!(
                            "`passes` must be in 2..={MAX_DROPOUT_PASSES}, got {}",
                            est.passes
                        ),
                    ));
                }
                Ok(Arc::new(est))
            },
        );
        r.register_expert(
            "dqn",
            "DQN (Mnih et al. 2015) trained when its demonstrations are first collected (not at \
             validation), cached under <cache_dir>/experts; params: see examples/recipes/README.md",
            &[ANY_ENV],
            |args| dqn::params_of(args).map(|_| ()),
            dqn::build,
        );
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::Env;
    use crate::expert::ExpertArgs;
    use crate::registry::{Category, NoiseArgs};

    #[test]
    fn builtins_are_registered_and_params_are_checked() {
        let r = Registry::builtin();
        assert_eq!(
            r.names(Category::Noise),
            vec![
                "inverse-dynamics",
                "pair-flip",
                "state-dependent",
                "symmetric"
            ]
        );
        assert_eq!(
            r.names(Category::Estimator),
            vec![
                "ece",
                "ece-debiased",
                "ece-mass",
                "ece-sweep",
                "entropy",
                "max-prob",
                "mc-dropout"
            ]
        );
        let scoped = |name: &str, t: &str| {
            (r.estimator(name).unwrap().make)(&t.parse::<toml::Table>().unwrap()).map(|e| e.scope())
        };
        use crate::uncertainty::Scope;
        assert_eq!(scoped("ece", "").unwrap(), Scope::Batch);
        assert_eq!(
            scoped("ece-mass", "scope = \"window\"\nwindow = 8").unwrap(),
            Scope::Window { batches: 8 }
        );
        assert_eq!(
            scoped("ece-debiased", "scope = \"epoch\"").unwrap(),
            Scope::Epoch
        );
        assert_eq!(
            scoped("ece-sweep", "bins = 4").unwrap_err().key.to_string(),
            "params.bins"
        );
        assert!(scoped("entropy", "scope = \"epoch\"").is_err());
        assert!(r.expert("heuristic", "CartPole-v1").is_some());
        assert!(r.expert("heuristic", "Other-v0").is_none());
        assert!(r.expert("dqn", "CartPole-v1").is_some());
        let mut typo = toml::Table::new();
        typo.insert("gama".into(), toml::Value::Float(0.9));
        let none = toml::Table::new();
        let cartpole = crate::env::EnvBuilder {
            id: "CartPole-v1".into(),
            params: none.clone(),
            factory: r.env("CartPole-v1").unwrap().make,
        };
        let args = ExpertArgs {
            env: &cartpole,
            cache_dir: std::path::Path::new("/nonexistent"),
            params: &typo,
        };
        let err = (r.expert("dqn", "CartPole-v1").unwrap().check)(&args)
            .err()
            .unwrap();
        assert!(err.message.contains("unknown field `gama`"), "{err}");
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
        let mut zero = toml::Table::new();
        zero.insert("updates".into(), toml::Value::Integer(0));
        let err = (r.noise("inverse-dynamics").unwrap().make)(&args(&zero))
            .err()
            .unwrap();
        assert_eq!(err.key.to_string(), "params.updates");
        assert!((r.noise("inverse-dynamics").unwrap().make)(&args(&empty))
            .unwrap()
            .needs_transitions());
        let err = (r.noise("state-dependent").unwrap().make)(&args(&bad))
            .err()
            .unwrap();
        assert!(
            err.message.contains("unknown field `sharedweights`"),
            "{err}"
        );
        let mut passes = toml::Table::new();
        passes.insert("passes".into(), toml::Value::Integer(1));
        assert!((r.estimator("mc-dropout").unwrap().make)(&passes).is_err());
        passes.insert("passes".into(), toml::Value::Integer(1_000_000_000));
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
