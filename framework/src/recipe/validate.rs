//! Validation of a parsed recipe into a [`Recipe`]: names resolved in the registry, values
//! range-checked, every problem collected with its line and key.

use super::error::Issues;
use super::raw::{RawMethod, RawRecipe};
use super::{DemoSpec, EnvSpec, ExpertSpec, MethodSpec, NoiseSpec, Recipe, RecipeError};
use crate::demos::Budget;
use crate::loss::{ActionLoss, PositiveKind, UsnConfig};
use crate::registry::{Category, NoiseArgs, Registry};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use toml::Spanned;

fn table(t: &Option<Spanned<toml::Table>>) -> toml::Table {
    t.as_ref().map(|t| t.get_ref().clone()).unwrap_or_default()
}

fn one_of(names: &[String]) -> String {
    names
        .iter()
        .map(|n| format!("`{n}`"))
        .collect::<Vec<_>>()
        .join(", ")
}

pub(super) fn validate(
    file: &Path,
    source: &str,
    raw: RawRecipe,
    registry: &Registry,
) -> Result<Recipe, RecipeError> {
    let mut v = Issues::new(file, source);

    // [experiment]
    let ex = &raw.experiment;
    if ex.name.get_ref().trim().is_empty() {
        v.at(
            &ex.name.span(),
            "experiment.name",
            "expected a non-empty name",
        );
    }
    if ex.seeds.get_ref().is_empty() {
        v.at(
            &ex.seeds.span(),
            "experiment.seeds",
            "expected at least one seed, got an empty list",
        );
    }
    if ex.seeds.get_ref().iter().collect::<BTreeSet<_>>().len() != ex.seeds.get_ref().len() {
        v.at(
            &ex.seeds.span(),
            "experiment.seeds",
            "expected distinct seeds, got a repeated one",
        );
    }
    if ex.output.get_ref().trim().is_empty() {
        v.at(
            &ex.output.span(),
            "experiment.output",
            "expected an output directory",
        );
    }
    if let Some(t) = &ex.threads {
        if *t.get_ref() == 0 {
            v.at(
                &t.span(),
                "experiment.threads",
                "expected at least 1 thread (leave it out to use every core)",
            );
        }
    }

    // [env]
    let env_id = raw.env.id.get_ref().clone();
    let env_params = table(&raw.env.params);
    let env = match registry.env(&env_id) {
        None => {
            v.at(
                &raw.env.id.span(),
                "env.id",
                format!(
                    "unknown environment `{env_id}`; registered: {}",
                    one_of(&registry.names(Category::Env))
                ),
            );
            None
        }
        Some(entry) => match (entry.make)(&env_params) {
            Err(e) => {
                let span = raw
                    .env
                    .params
                    .as_ref()
                    .map(|p| p.span())
                    .unwrap_or(raw.env.id.span());
                v.at(&span, "env.params", format!("{e:#}"));
                None
            }
            Ok(instance) => Some(EnvSpec {
                id: env_id.clone(),
                params: env_params,
                make: entry.make.clone(),
                state_dim: instance.observation_dim(),
                num_actions: instance.num_actions(),
            }),
        },
    };

    let cache_dir = ex
        .cache_dir
        .clone()
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("USN_CACHE_DIR").map(PathBuf::from))
        .unwrap_or_else(|| PathBuf::from(".usn-cache"));

    // [expert]: its parameters are checked, it is not built (building may train it; the
    // runner builds it when the demonstrations are not cached).
    let kind = raw.expert.kind.get_ref().clone();
    let expert_params = table(&raw.expert.params);
    let expert = match (&env, registry.expert(&kind, &env_id)) {
        // The environment is unknown or failed to build (reported above): its experts are not
        // looked up or checked, which would mostly repeat that error (e.g. a missing package).
        (None, _) => None,
        (Some(_), None) => {
            v.at(
                &raw.expert.kind.span(),
                "expert.kind",
                format!(
                    "no expert `{kind}` for `{env_id}`; experts for it: {}",
                    one_of(&registry.experts_for(&env_id))
                ),
            );
            None
        }
        (Some(env), Some(e)) => match (e.check)(&crate::registry::ExpertArgs {
            env_id: &env_id,
            env_params: &env.params,
            make_env: &env.make,
            cache_dir: &cache_dir,
            params: &expert_params,
        }) {
            Err(msg) => {
                let span = raw
                    .expert
                    .params
                    .as_ref()
                    .map(|p| p.span())
                    .unwrap_or(raw.expert.kind.span());
                v.at(&span, "expert.params", msg);
                None
            }
            Ok(()) => Some(ExpertSpec {
                kind: kind.clone(),
                params: expert_params,
                make: e.make.clone(),
            }),
        },
    };

    // [demonstrations]
    let d = raw.demonstrations.get_ref();
    let budget = match (&d.steps, &d.episodes) {
        (Some(s), None) if *s.get_ref() > 0 => Some(Budget::Steps(*s.get_ref())),
        (None, Some(e)) if *e.get_ref() > 0 => Some(Budget::Episodes(*e.get_ref())),
        (Some(s), None) => {
            v.at(
                &s.span(),
                "demonstrations.steps",
                "expected at least 1 step",
            );
            None
        }
        (None, Some(e)) => {
            v.at(
                &e.span(),
                "demonstrations.episodes",
                "expected at least 1 episode",
            );
            None
        }
        _ => {
            v.at(
                &raw.demonstrations.span(),
                "demonstrations",
                "expected exactly one of `steps` or `episodes`",
            );
            None
        }
    };

    // [[noise]]
    if raw.noise.get_ref().is_empty() {
        v.at(
            &raw.noise.span(),
            "noise",
            "expected at least one [[noise]] entry",
        );
    }
    let mut noise = Vec::new();
    let mut labels = BTreeSet::new();
    for (i, n) in raw.noise.get_ref().iter().enumerate() {
        let key = |k: &str| format!("noise[{i}].{k}");
        let kind = n.kind.get_ref();
        let label = n
            .name
            .as_ref()
            .map(|s| s.get_ref().clone())
            .unwrap_or_else(|| kind.clone());
        if !labels.insert(label.clone()) {
            let span = n.name.as_ref().map(|s| s.span()).unwrap_or(n.kind.span());
            v.at(
                &span,
                key("name"),
                format!("two noise entries are both called `{label}`; give one a distinct `name`"),
            );
        }
        let rates = n.rates.get_ref();
        if rates.is_empty() {
            v.at(
                &n.rates.span(),
                key("rates"),
                "expected at least one noise rate",
            );
        }
        for (j, r) in rates.iter().enumerate() {
            let eps = *r.get_ref();
            if !(0.0..1.0).contains(&eps) {
                v.at(
                    &r.span(),
                    format!("noise[{i}].rates[{j}]"),
                    format!("expected a noise rate ε in [0, 1), got {eps}"),
                );
            }
        }
        if rates
            .iter()
            .map(|r| r.get_ref().to_bits())
            .collect::<BTreeSet<_>>()
            .len()
            != rates.len()
        {
            v.at(
                &n.rates.span(),
                key("rates"),
                "expected distinct rates, got a repeated one",
            );
        }
        let params = table(&n.params);
        match registry.noise(kind) {
            None => v.at(
                &n.kind.span(),
                key("kind"),
                format!(
                    "unknown noise model `{kind}`; registered: {}",
                    one_of(&registry.names(Category::Noise))
                ),
            ),
            Some(entry) => match (entry.make)(&NoiseArgs {
                params: &params,
                path: n
                    .path
                    .as_ref()
                    .map(|p| std::path::Path::new(p.get_ref().as_str())),
                sandbox: &table(&n.sandbox),
                cache_dir: &cache_dir,
            }) {
                Err(msg) => {
                    // Point at the key the message is about.
                    let (span, k) = if msg.contains("path") {
                        (
                            n.path.as_ref().map(|p| p.span()).unwrap_or(n.kind.span()),
                            "path",
                        )
                    } else if msg.contains("sandbox") {
                        (
                            n.sandbox
                                .as_ref()
                                .map(|p| p.span())
                                .unwrap_or(n.kind.span()),
                            "sandbox",
                        )
                    } else {
                        (
                            n.params.as_ref().map(|p| p.span()).unwrap_or(n.kind.span()),
                            "params",
                        )
                    };
                    v.at(&span, key(k), msg)
                }
                Ok(model) => noise.push(NoiseSpec {
                    label,
                    kind: kind.clone(),
                    params,
                    rates: rates.iter().map(|r| *r.get_ref()).collect(),
                    model,
                }),
            },
        }
    }

    // [[methods]]
    if raw.methods.get_ref().is_empty() {
        v.at(
            &raw.methods.span(),
            "methods",
            "expected at least one [[methods]] entry",
        );
    }
    let mut methods = Vec::new();
    let mut names = BTreeSet::new();
    for (i, m) in raw.methods.get_ref().iter().enumerate() {
        if !names.insert(m.name.get_ref().clone()) {
            v.at(
                &m.name.span(),
                format!("methods[{i}].name"),
                format!("two methods are both called `{}`", m.name.get_ref()),
            );
        }
        if let Some(spec) = method(&mut v, i, m, registry) {
            methods.push(spec);
        }
    }

    // [evaluation]
    let episodes = *raw.evaluation.episodes.get_ref();
    if episodes == 0 {
        v.at(
            &raw.evaluation.episodes.span(),
            "evaluation.episodes",
            "expected at least 1 evaluation episode",
        );
    }
    let eval_seeds = (0..episodes as u64)
        .map(|k| raw.evaluation.seed + k)
        .collect();

    let study = raw
        .study
        .as_ref()
        .and_then(|st| study(&mut v, st, &raw.methods, &methods, registry));

    let ex = raw.experiment;
    v.into_result(|| Recipe {
        file: file.to_path_buf(),
        source: source.to_string(),
        name: ex.name.into_inner(),
        seeds: ex.seeds.into_inner(),
        master_seed: ex.seed,
        output: PathBuf::from(ex.output.into_inner()),
        threads: ex.threads.map(|t| t.into_inner()),
        cache_dir,
        env: env.expect("no issue ⇒ env resolved"),
        expert: expert.expect("no issue ⇒ expert resolved"),
        demos: DemoSpec {
            budget: budget.expect("no issue ⇒ budget"),
            seed: d.seed,
        },
        noise,
        methods,
        eval_seeds,
        eval_policy: raw.evaluation.policy,
        study,
    })
}

/// Validate the `[study]` section against the methods it names.
fn study(
    v: &mut Issues<'_>,
    st: &Spanned<super::raw::RawStudy>,
    raw_methods: &Spanned<Vec<RawMethod>>,
    methods: &[MethodSpec],
    registry: &Registry,
) -> Option<super::StudySpec> {
    let s = st.get_ref();
    let start = v.list.len();
    let method = match &s.method {
        None => 0,
        Some(name) => match raw_methods
            .get_ref()
            .iter()
            .position(|m| m.name.get_ref() == name.get_ref())
        {
            Some(i) => i,
            None => {
                let names: Vec<String> = raw_methods
                    .get_ref()
                    .iter()
                    .map(|m| m.name.get_ref().clone())
                    .collect();
                v.at(
                    &name.span(),
                    "study.method",
                    format!(
                        "no method called `{}`; methods: {}",
                        name.get_ref(),
                        one_of(&names)
                    ),
                );
                0
            }
        },
    };
    let spec = methods.iter().find(|m| {
        raw_methods
            .get_ref()
            .get(method)
            .is_some_and(|r| r.name.get_ref() == &m.name)
    });
    let defaults = ["ece", "entropy", "max-prob", "mc-dropout"];
    let names: Vec<(String, std::ops::Range<usize>)> = match &s.estimators {
        Some(list) => {
            if list.get_ref().is_empty() {
                v.at(
                    &list.span(),
                    "study.estimators",
                    "expected at least one estimator",
                );
            }
            list.get_ref()
                .iter()
                .map(|e| (e.get_ref().clone(), e.span()))
                .collect()
        }
        None => defaults
            .iter()
            .filter(|&&d| d != "mc-dropout" || spec.is_some_and(|m| m.learner.target_has_dropout()))
            .map(|d| (d.to_string(), st.span()))
            .collect(),
    };
    let mut estimators = Vec::new();
    for (i, (name, span)) in names.iter().enumerate() {
        match registry.estimator(name) {
            None => v.at(
                span,
                format!("study.estimators[{i}]"),
                format!(
                    "unknown estimator `{name}`; registered: {}",
                    one_of(&registry.names(Category::Estimator))
                ),
            ),
            Some(entry) => match (entry.make)(&toml::Table::new()) {
                Err(msg) => v.at(span, format!("study.estimators[{i}]"), msg),
                Ok(est) => {
                    if est.needs_dropout() && spec.is_some_and(|m| !m.learner.target_has_dropout())
                    {
                        v.at(span, format!("study.estimators[{i}]"), format!("`{name}` needs a target model with dropout; set `dropout` (> 0) in the studied method's `params`"));
                    }
                    estimators.push((name.clone(), est));
                }
            },
        }
    }
    let batch_size = match &s.batch_size {
        Some(b) if *b.get_ref() == 0 => {
            v.at(
                &b.span(),
                "study.batch_size",
                "expected a batch size of at least 1",
            );
            0
        }
        Some(b) => *b.get_ref(),
        None => 64,
    };
    (v.list.len() == start && spec.is_some()).then_some(super::StudySpec {
        method,
        estimators,
        batch_size,
    })
}

/// Validate one `[[methods]]` entry.
fn method(v: &mut Issues<'_>, i: usize, m: &RawMethod, registry: &Registry) -> Option<MethodSpec> {
    let key = |k: &str| format!("methods[{i}].{k}");
    let start = v.list.len();
    let loss_name = m.loss.get_ref().as_str();
    let is_usn = loss_name == "usn";
    if !["ce", "gce", "usn"].contains(&loss_name) {
        v.at(
            &m.loss.span(),
            key("loss"),
            format!("unknown loss `{loss_name}`; expected `ce`, `gce` or `usn`"),
        );
    }
    // Keys that only some losses take.
    for (name, span) in [
        ("positive", m.positive.as_ref().map(|s| s.span())),
        ("estimator", m.estimator.as_ref().map(|s| s.span())),
        (
            "estimator_params",
            m.estimator_params.as_ref().map(|s| s.span()),
        ),
        ("lambda_neg", m.lambda_neg.as_ref().map(|s| s.span())),
        ("alpha", m.alpha.as_ref().map(|s| s.span())),
    ] {
        if let (Some(span), false) = (span, is_usn) {
            v.at(&span, key(name), format!("`{name}` applies only to `loss = \"usn\"`, this method has `loss = \"{loss_name}\"`"));
        }
    }
    let positive_name = m
        .positive
        .as_ref()
        .map(|p| p.get_ref().as_str())
        .unwrap_or("ce");
    if let Some(p) = &m.positive {
        if !["ce", "gce"].contains(&positive_name) {
            v.at(
                &p.span(),
                key("positive"),
                format!("unknown positive loss `{positive_name}`; expected `ce` or `gce`"),
            );
        }
    }
    let uses_gce = loss_name == "gce" || (is_usn && positive_name == "gce");
    let q = match &m.q {
        Some(q) if !uses_gce => {
            v.at(&q.span(), key("q"), "`q` applies only to GCE (`loss = \"gce\"`, or `loss = \"usn\"` with `positive = \"gce\"`)");
            0.7
        }
        Some(q) => {
            let x = *q.get_ref();
            if !(x > 0.0 && x <= 1.0) {
                v.at(
                    &q.span(),
                    key("q"),
                    format!("expected GCE's q in (0, 1], got {x}"),
                );
            }
            x
        }
        None => 0.7,
    };
    let lambda_neg = m.lambda_neg.as_ref().map_or(1.0, |l| {
        let x = *l.get_ref();
        if !(x >= 0.0 && x.is_finite()) {
            v.at(
                &l.span(),
                key("lambda_neg"),
                format!("expected λ_neg ≥ 0 (finite), got {x}"),
            );
        }
        x
    });
    let alpha = m.alpha.as_ref().map_or(0.01, |a| {
        let x = *a.get_ref();
        if !(0.0..1.0).contains(&x) {
            v.at(
                &a.span(),
                key("alpha"),
                format!("expected the smooth rate α in [0, 1), got {x}"),
            );
        }
        x
    });

    let learner_name = m.learner.get_ref();
    let params = table(&m.params);
    let learner = match registry.learner(learner_name) {
        None => {
            v.at(
                &m.learner.span(),
                key("learner"),
                format!(
                    "unknown learner `{learner_name}`; registered: {}",
                    one_of(&registry.names(Category::Learner))
                ),
            );
            None
        }
        Some(plugin) => match plugin.build(&params) {
            Err(msg) => {
                v.at(
                    &m.params
                        .as_ref()
                        .map(|p| p.span())
                        .unwrap_or(m.learner.span()),
                    key("params"),
                    format!("learner `{learner_name}`: {msg}"),
                );
                None
            }
            Ok(l) => Some(l),
        },
    };

    let estimator_name = m
        .estimator
        .as_ref()
        .map(|e| e.get_ref().as_str())
        .unwrap_or("ece");
    let estimator = if is_usn {
        let span = m
            .estimator
            .as_ref()
            .map(|e| e.span())
            .unwrap_or(m.loss.span());
        match registry.estimator(estimator_name) {
            None => {
                v.at(
                    &span,
                    key("estimator"),
                    format!(
                        "unknown estimator `{estimator_name}`; registered: {}",
                        one_of(&registry.names(Category::Estimator))
                    ),
                );
                None
            }
            Some(entry) => match (entry.make)(&table(&m.estimator_params)) {
                Err(msg) => {
                    v.at(
                        &m.estimator_params
                            .as_ref()
                            .map(|p| p.span())
                            .unwrap_or(span.clone()),
                        key("estimator_params"),
                        msg,
                    );
                    None
                }
                Ok(est) => {
                    if let Some(l) = &learner {
                        if est.needs_dropout() && !l.target_has_dropout() {
                            v.at(
                                &span,
                                key("estimator"),
                                format!("`{estimator_name}` needs a target model with dropout; set `dropout` (> 0) in this method's `params`"),
                            );
                        }
                    }
                    Some(est)
                }
            },
        }
    } else {
        None
    };

    if v.list.len() > start {
        return None;
    }
    let positive = if uses_gce {
        PositiveKind::Gce { q: q as f32 }
    } else {
        PositiveKind::Ce
    };
    let loss = match estimator {
        Some(estimator) => ActionLoss::Usn {
            config: UsnConfig {
                positive,
                lambda_neg: lambda_neg as f32,
                alpha: alpha as f32,
            },
            estimator,
        },
        None => ActionLoss::Positive(positive),
    };
    let description = serde_json::json!({
        "learner": learner_name,
        "params": params,
        "loss": loss_name,
        "positive": if is_usn { Some(positive_name) } else { None },
        "q": if uses_gce { Some(q) } else { None },
        "estimator": if is_usn { Some(estimator_name) } else { None },
        "estimator_params": table(&m.estimator_params),
        "lambda_neg": if is_usn { Some(lambda_neg) } else { None },
        "alpha": if is_usn { Some(alpha) } else { None },
    });
    Some(MethodSpec {
        name: m.name.get_ref().clone(),
        learner_name: learner_name.clone(),
        learner: learner.expect("no issue ⇒ learner built").into(),
        loss,
        loss_name: loss_name.to_string(),
        description,
    })
}
