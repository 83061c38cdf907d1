//! Validation of a parsed recipe into a [`Recipe`]: names resolved in the registry, values
//! range-checked, every problem collected with its line and key.

use super::error::Issues;
use super::raw::{RawDemonstrations, RawEnv, RawExpert, RawMethod, RawNoise, RawRecipe};
use super::{
    DatasetSpec, DemoSource, EnvSpec, ExpertSpec, MethodSpec, NoiseSpec, Recipe, RecipeError,
    TrainLabels,
};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use toml::Spanned;
use usn_core::dataset::{fingerprint, DatasetContext};
use usn_core::demos::Budget;
use usn_core::env::EnvBuilder;
use usn_core::expert::ExpertArgs;
use usn_core::learner::{LabelKind, Offer, RETURN};
use usn_core::loss::selection::{DEFAULT_FORGET_EPOCHS, MAX_FORGET_EPOCHS};
use usn_core::loss::{ActionLoss, LossKind, NegativeLabel, PositiveKind, Selection, UsnConfig};
use usn_core::params::{clip, ParamError, ParamKey};
use usn_core::registry::{Category, NoiseArgs, Registry};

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

/// The most parameter errors reported for one `params` table.
const MAX_PARAM_ERRORS: usize = 20;

/// `build(params)`, or every error it finds: a plugin's parameters deserialise (and are
/// checked) one error at a time, so after an error about `params.<key>` the key is left out
/// (its default then applies) and the table built again, until it builds or an error is about
/// no key that can be left out (or [`MAX_PARAM_ERRORS`] are found).
fn every_error<T>(
    params: &toml::Table,
    build: impl Fn(&toml::Table) -> Result<T, ParamError>,
) -> Result<T, Vec<ParamError>> {
    let mut table = params.clone();
    let mut errors: Vec<ParamError> = Vec::new();
    loop {
        match build(&table) {
            Ok(built) if errors.is_empty() => return Ok(built),
            Ok(_) => return Err(errors),
            Err(e) => {
                let more = match &e.key {
                    ParamKey::Param(name) => table.remove(name).is_some(),
                    _ => false,
                };
                if !errors.contains(&e) {
                    errors.push(e);
                }
                if !more || errors.len() >= MAX_PARAM_ERRORS {
                    return Err(errors);
                }
            }
        }
    }
}

/// `unknown {what} `{name}`[; did you mean `x`?]; registered: …`.
fn unknown(what: &str, name: &str, registered: &[String]) -> String {
    format!(
        "unknown {what} `{}`{}; registered: {}",
        clip(name),
        super::error::did_you_mean(name, registered.iter().map(String::as_str)),
        one_of(registered)
    )
}

/// The upper bounds of a recipe's counts, checked at validation so that no count a recipe
/// gives can make a run allocate without limit or never end (every one is documented in
/// `examples/recipes/README.md`; a plugin bounds its own parameters).
pub mod limits {
    /// `experiment.seeds`: at most this many seeds (the paper uses 5).
    pub const MAX_SEEDS: usize = 1_000;
    /// `experiment.threads` and `usn run --threads`.
    pub const MAX_THREADS: u64 = 1_024;
    /// `[[noise]]` entries.
    pub const MAX_NOISE_ENTRIES: usize = 100;
    /// `noise[i].rates`: rates per entry.
    pub const MAX_RATES: usize = 100;
    /// `[[methods]]` entries.
    pub const MAX_METHODS: usize = 100;
    /// Trials a recipe expands to (noise settings × methods × seeds).
    pub const MAX_TRIALS: usize = 1_000_000;
    /// `demonstrations.steps`.
    pub const MAX_DEMO_STEPS: u64 = 100_000_000;
    /// `demonstrations.episodes`.
    pub const MAX_DEMO_EPISODES: u64 = 1_000_000;
    /// `evaluation.episodes`.
    pub const MAX_EVAL_EPISODES: u64 = 100_000;
    /// `study.batch_size`.
    pub const MAX_STUDY_BATCH: u64 = 1_000_000;
    /// `study.estimators`.
    pub const MAX_STUDY_ESTIMATORS: usize = 100;

    /// Check a number of worker threads (`experiment.threads`, `usn run --threads`): at least
    /// 1, at most [`MAX_THREADS`]; the message is the same wherever it was given.
    pub fn check_threads(n: u64) -> Result<usize, String> {
        match n {
            0 => Err("expected at least 1 thread (leave it out to use every core)".into()),
            n if n > MAX_THREADS => Err(format!("expected at most {MAX_THREADS} threads, got {n}")),
            n => Ok(n as usize),
        }
    }
}

use limits::*;

/// Report `n` (of `what`, at `key`) when it is more than `max`.
fn at_most(
    v: &mut Issues<'_>,
    span: &std::ops::Range<usize>,
    key: &str,
    n: usize,
    max: usize,
    what: &str,
) -> bool {
    if n > max {
        v.at(span, key, format!("expected at most {max} {what}, got {n}"));
        false
    } else {
        true
    }
}

/// Why `path` cannot be a folder a run writes into, if it cannot: it exists and is not a
/// directory; a folder it would be created in is not one; or nothing can be written where it
/// is, or would be, created. Writability is probed by creating and removing a file in `path`
/// itself when it exists, else in its nearest existing ancestor: no folder is created.
pub(super) fn unusable_folder(path: &Path) -> Option<String> {
    use std::io::ErrorKind;
    let shown = |p: &Path| clip(&p.display().to_string());
    match std::fs::metadata(path) {
        Ok(m) if m.is_dir() => {
            return probe(path)
                .err()
                .map(|e| format!("`{}` is not writable ({e})", shown(path)))
        }
        Ok(_) => return Some(format!("`{}` exists and is not a directory", shown(path))),
        Err(e) if !matches!(e.kind(), ErrorKind::NotFound | ErrorKind::NotADirectory) => {
            return Some(format!("`{}` cannot be used: {e}", shown(path)))
        }
        Err(_) => {}
    }
    for up in path.ancestors().skip(1) {
        let dir = if up.as_os_str().is_empty() {
            Path::new(".")
        } else {
            up
        };
        match std::fs::metadata(dir) {
            Ok(m) if m.is_dir() => {
                return probe(dir).err().map(|e| {
                    format!(
                        "`{}` cannot be created: nothing can be written in `{}` ({e})",
                        shown(path),
                        shown(dir)
                    )
                })
            }
            Ok(_) => {
                return Some(format!(
                    "`{}` cannot be created: `{}` is not a directory",
                    shown(path),
                    shown(dir)
                ))
            }
            Err(e) if matches!(e.kind(), ErrorKind::NotFound | ErrorKind::NotADirectory) => {}
            Err(e) => return Some(format!("`{}` cannot be created: {e}", shown(path))),
        }
    }
    None
}

/// Create and remove a file of a name of its own in `dir`.
fn probe(dir: &Path) -> std::io::Result<()> {
    use std::sync::atomic::{AtomicUsize, Ordering};
    static NEXT: AtomicUsize = AtomicUsize::new(0);
    loop {
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let p = dir.join(format!(".usn-write-probe-{}-{n}", std::process::id()));
        match std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&p)
        {
            Ok(file) => {
                drop(file);
                return std::fs::remove_file(&p);
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && n < 1_000_000 => {}
            Err(e) => return Err(e),
        }
    }
}

pub(super) fn validate(
    mut v: Issues<'_>,
    source: &str,
    raw: RawRecipe,
    registry: &Registry,
    base_dir: &Path,
) -> Result<Recipe, RecipeError> {
    let file = v.file().to_path_buf();

    // [experiment]
    let ex = &raw.experiment;
    if let Some(name) = &ex.name {
        if name.get_ref().trim().is_empty() {
            v.at(&name.span(), "experiment.name", "expected a non-empty name");
        }
    }
    if let Some(seeds) = &ex.seeds {
        let list = seeds.get_ref();
        if list.is_empty() {
            v.at(
                &seeds.span(),
                "experiment.seeds",
                "expected at least one seed, got an empty list",
            );
        }
        if at_most(
            &mut v,
            &seeds.span(),
            "experiment.seeds",
            list.len(),
            MAX_SEEDS,
            "seeds",
        ) && list.iter().collect::<BTreeSet<_>>().len() != list.len()
        {
            v.at(
                &seeds.span(),
                "experiment.seeds",
                "expected distinct seeds, got a repeated one",
            );
        }
    }
    if let Some(output) = &ex.output {
        if output.get_ref().trim().is_empty() {
            v.at(
                &output.span(),
                "experiment.output",
                "expected an output directory",
            );
        } else if let Some(why) = unusable_folder(Path::new(output.get_ref())) {
            v.at(
                &output.span(),
                "experiment.output",
                format!("{why}; the output folder must be a directory usn can create or write in"),
            );
        }
    }
    let threads = ex
        .threads
        .as_ref()
        .and_then(|t| match check_threads(*t.get_ref()) {
            Ok(n) => Some(n),
            Err(e) => {
                v.at(&t.span(), "experiment.threads", e);
                None
            }
        });

    let (cache_dir, cache_from) = match (&ex.cache_dir, std::env::var_os("USN_CACHE_DIR")) {
        (Some(c), _) => (PathBuf::from(c.get_ref()), None),
        (None, Some(env)) => (
            PathBuf::from(env),
            Some(" (`experiment.cache_dir` is not set; this is $USN_CACHE_DIR)"),
        ),
        (None, None) => (
            PathBuf::from(".usn-cache"),
            Some(" (`experiment.cache_dir` is not set; this is the default)"),
        ),
    };
    // An empty `cache_dir` is the current folder (`demos/`, `experts/` directly in it).
    let cache_at = if cache_dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        cache_dir.as_path()
    };
    if let Some(why) = unusable_folder(cache_at) {
        v.at(
            &ex.cache_dir.as_ref().map_or(0..0, |c| c.span()),
            "experiment.cache_dir",
            format!(
                "{why}{}; the cache folder must be a directory usn can create or write in",
                cache_from.unwrap_or("")
            ),
        );
    }

    // [env]: optional (a recipe reading a dataset may have none); needed by the expert, by a
    // learner that steps one, and by the `return` metric (checked below).
    let env_given = raw.env.is_some();
    let env = raw
        .env
        .as_ref()
        .and_then(|e| env_of(&mut v, e.get_ref(), registry));

    // [demonstrations]: from a dataset, or collected by [expert] in [env].
    let demos_raw = raw.demonstrations.as_ref();
    let dataset_at = demos_raw.and_then(|d| {
        let d = d.get_ref();
        match (&d.dataset, &d.minari) {
            (Some(ds), Some(m)) => {
                v.at(
                    &m.span(),
                    "demonstrations.minari",
                    format!(
                        "`minari` is short for `dataset = \"minari\"`; this recipe already has \
                         `dataset = \"{}\"`: keep one",
                        clip(ds.get_ref())
                    ),
                );
                None
            }
            (Some(ds), None) => Some((ds.get_ref().clone(), ds.span(), "demonstrations.dataset")),
            (None, Some(m)) => Some(("minari".to_string(), m.span(), "demonstrations.minari")),
            (None, None) => None,
        }
    });
    let from_dataset = dataset_at.is_some()
        || demos_raw.is_some_and(|d| d.get_ref().dataset.is_some() || d.get_ref().minari.is_some());
    let demo_seed = demos_raw.map_or(0, |d| d.get_ref().seed);
    let mut demo_source = None;
    if from_dataset {
        let d = demos_raw.expect("a dataset key is in [demonstrations]");
        let dr = d.get_ref();
        for (key, span) in [
            ("steps", dr.steps.as_ref().map(|s| s.span())),
            ("episodes", dr.episodes.as_ref().map(|s| s.span())),
        ] {
            if let Some(span) = span {
                v.at(
                    &span,
                    format!("demonstrations.{key}"),
                    format!(
                        "`{key}` sets how many demonstrations the expert collects; with a \
                         dataset the set is read whole (leave `{key}` out)"
                    ),
                );
            }
        }
        if let Some(ex) = &raw.expert {
            v.at(
                &ex.span(),
                "expert",
                "the demonstrations come from a dataset (`[demonstrations] dataset` or \
                 `minari`), so the recipe has no expert: remove `[expert]`, or remove the \
                 dataset to collect demonstrations from the expert",
            );
        }
        if let Some((name, span, key)) = &dataset_at {
            if let Some(m) = &dr.minari {
                if dr.params.is_some() {
                    v.at(
                        &m.span(),
                        "demonstrations.params",
                        "`minari = \"…\"` takes no `[demonstrations.params]`; write \
                         `dataset = \"minari\"` with `params = { id = \"…\" }` to give more",
                    );
                }
            }
            let params = match &dr.minari {
                Some(m) if dr.params.is_none() => toml::Table::from_iter([(
                    "id".to_string(),
                    toml::Value::String(m.get_ref().clone()),
                )]),
                _ => table(&dr.params),
            };
            demo_source = dataset_of(
                &mut v,
                DatasetAt {
                    name,
                    span,
                    key,
                    params,
                    params_span: dr.params.as_ref().map(|p| p.span()),
                    shorthand: dr.minari.is_some(),
                },
                base_dir,
                demo_seed,
                &cache_dir,
                registry,
            );
        }
        // The dataset's states and labels against the environment's, when there is one.
        if let (Some(DemoSource::Dataset(ds)), Some(env)) = (&demo_source, &env) {
            let span = raw.env.as_ref().map_or(0..0, |e| {
                e.get_ref().id.as_ref().map_or(e.span(), |i| i.span())
            });
            let info = &ds.info;
            if info.state_dim() != env.state_dim {
                v.at(
                    &span,
                    "env.id",
                    format!(
                        "`{}` has states of length {}, the dataset's have length {} (shape {:?}); \
                         the environment must be the one the data was recorded in{}",
                        clip(env.id()),
                        env.state_dim,
                        info.state_dim(),
                        info.state_shape,
                        info.env_id.as_ref().map_or(String::new(), |e| format!(
                            " (the dataset says `{}`)",
                            clip(e)
                        ))
                    ),
                );
            }
            if info.labels == LabelKind::Action && info.num_classes != env.num_actions {
                v.at(
                    &span,
                    "env.id",
                    format!(
                        "`{}` has {} actions, the dataset's labels have {} classes",
                        clip(env.id()),
                        env.num_actions,
                        info.num_classes
                    ),
                );
            }
        }
    } else {
        // [expert]: its parameters are checked, it is not built (building may train it; the
        // runner builds it when the demonstrations are not cached).
        if !env_given {
            v.at(
                &(0..0),
                "env",
                "missing table `[env]` (a table with `id = \"…\"`): the expert collects the \
                 demonstrations in it (or read them from a dataset: `[demonstrations] dataset`)",
            );
        }
        let expert = match &raw.expert {
            None => {
                v.at(
                    &(0..0),
                    "expert",
                    "missing table `[expert]` (a table with `kind = \"…\"`), which collects \
                     the demonstrations (or read them from a dataset: `[demonstrations] \
                     dataset = \"…\"` or `minari = \"…\"`)",
                );
                None
            }
            Some(ex) => env
                .as_ref()
                .and_then(|env| expert_of(&mut v, ex.get_ref(), env, &cache_dir, registry)),
        };
        let budget = demos_raw.and_then(|d| budget_of(&mut v, d));
        if let (Some(expert), Some(budget)) = (expert, budget) {
            demo_source = Some(DemoSource::Expert {
                expert,
                budget,
                seed: demo_seed,
            });
        }
    }
    // [[noise]]
    let mut noise = Vec::new();
    // The label classes and state size the noise models will see (to probe plugins with).
    let sizes = match (&demo_source, &env) {
        (Some(DemoSource::Dataset(ds)), _) => Some((ds.info.num_classes, ds.info.state_dim())),
        (_, Some(env)) => Some((env.num_actions, env.state_dim)),
        _ => None,
    };
    // (index, kind, span) of the noise models that read transitions.
    let mut reads_transitions = Vec::new();
    let raw_noise: &[RawNoise] = raw.noise.as_ref().map_or(&[], |n| n.get_ref());
    if let Some(list) = &raw.noise {
        if list.get_ref().is_empty() {
            v.at(
                &list.span(),
                "noise",
                "expected at least one [[noise]] entry",
            );
        }
        at_most(
            &mut v,
            &list.span(),
            "noise",
            list.get_ref().len(),
            MAX_NOISE_ENTRIES,
            "[[noise]] entries",
        );
    }
    let mut labels = BTreeSet::new();
    for (i, n) in raw_noise.iter().enumerate() {
        let key = |k: &str| format!("noise[{i}].{k}");
        let Some(kind_at) = &n.kind else { continue };
        let kind = kind_at.get_ref();
        let label = n
            .name
            .as_ref()
            .map(|s| s.get_ref().clone())
            .unwrap_or_else(|| kind.clone());
        if !labels.insert(label.clone()) {
            let span = n.name.as_ref().map(|s| s.span()).unwrap_or(kind_at.span());
            v.at(
                &span,
                key("name"),
                format!(
                    "two noise entries are both called `{}`; give one a distinct `name`",
                    clip(&label)
                ),
            );
        }
        // An unknown kind is reported whatever else is missing (every problem at once).
        if registry.noise(kind).is_none() {
            v.at(
                &kind_at.span(),
                key("kind"),
                unknown("noise model", kind, &registry.names(Category::Noise)),
            );
            continue;
        }
        let Some(rates_at) = &n.rates else { continue };
        let rates = rates_at.get_ref();
        if rates.is_empty() {
            v.at(
                &rates_at.span(),
                key("rates"),
                "expected at least one noise rate",
            );
        }
        if !at_most(
            &mut v,
            &rates_at.span(),
            &key("rates"),
            rates.len(),
            MAX_RATES,
            "rates",
        ) {
            continue;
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
                &rates_at.span(),
                key("rates"),
                "expected distinct rates, got a repeated one",
            );
        }
        if n.broken {
            continue;
        }
        let params = table(&n.params);
        match registry.noise(kind) {
            None => v.at(
                &kind_at.span(),
                key("kind"),
                unknown("noise model", kind, &registry.names(Category::Noise)),
            ),
            Some(entry) => match (entry.make)(&NoiseArgs {
                params: &params,
                // Relative to the recipe's folder, as dataset paths are (errors name the
                // resolved path).
                path: n
                    .path
                    .as_ref()
                    .map(|p| base_dir.join(p.get_ref().as_str()))
                    .as_deref(),
                sandbox: &table(&n.sandbox),
                cache_dir: &cache_dir,
            }) {
                Err(e) => {
                    let span = match &e.key {
                        ParamKey::Entry("path") => n.path.as_ref().map(|p| p.span()),
                        ParamKey::Entry("sandbox") => n.sandbox.as_ref().map(|p| p.span()),
                        _ => n.params.as_ref().map(|p| p.span()),
                    };
                    v.at(
                        &span.unwrap_or(kind_at.span()),
                        key(&e.key.to_string()),
                        e.message,
                    )
                }
                Ok(model) => {
                    if model.needs_transitions() {
                        reads_transitions.push((i, kind.clone(), kind_at.span()));
                    }
                    // A plugin that rejects its params, or returns an out-of-range label,
                    // would fail every trial: run it on a few samples of this recipe's sizes.
                    if let (true, Some((classes, dim))) = (kind == "wasm", sizes) {
                        let rates: Vec<f64> = rates.iter().map(|r| *r.get_ref()).collect();
                        if let Err(e) = probe_plugin(model.as_ref(), classes, dim, &rates) {
                            v.at(
                                &n.params.as_ref().map_or(kind_at.span(), |p| p.span()),
                                key("params"),
                                e,
                            );
                        }
                    }
                    noise.push(NoiseSpec {
                        label,
                        kind: kind.clone(),
                        params,
                        rates: rates.iter().map(|r| *r.get_ref()).collect(),
                        model,
                    })
                }
            },
        }
    }

    // [[methods]]
    let raw_methods: &[RawMethod] = raw.methods.as_ref().map_or(&[], |m| m.get_ref());
    let methods_span = raw.methods.as_ref().map_or(0..0, |m| m.span());
    if let Some(list) = &raw.methods {
        if list.get_ref().is_empty() {
            v.at(
                &list.span(),
                "methods",
                "expected at least one [[methods]] entry",
            );
        }
        at_most(
            &mut v,
            &list.span(),
            "methods",
            list.get_ref().len(),
            MAX_METHODS,
            "[[methods]] entries",
        );
    }
    let metric = raw
        .evaluation
        .metric
        .as_ref()
        .map_or(RETURN.to_string(), |m| m.get_ref().clone());
    let metric_span = raw
        .evaluation
        .metric
        .as_ref()
        .map_or(methods_span.clone(), |m| m.span());
    // What the demonstrations offer a learner: collected ones come with their environment,
    // transitions and action labels; a dataset says what it has (nothing is checked against
    // a dataset that could not be described, which was reported).
    let offer = match &demo_source {
        Some(DemoSource::Dataset(ds)) => Some(ds.info.offer(env.is_some())),
        None if from_dataset => None,
        _ => Some(Offer {
            environment: true,
            transitions: true,
            side_columns: Vec::new(),
            labels: LabelKind::Action,
        }),
    };
    // Noise models that read next states (inverse-dynamics commands) need transitions.
    if offer.as_ref().is_some_and(|o| !o.transitions) {
        for (i, kind, span) in &reads_transitions {
            v.at(
                span,
                format!("noise[{i}].kind"),
                format!(
                    "noise model `{}` reads transitions (next states), which these \
                     demonstrations do not have",
                    clip(kind)
                ),
            );
        }
    }
    let mut methods = Vec::new();
    let mut names = BTreeSet::new();
    for (i, m) in raw_methods.iter().enumerate() {
        if let Some(name) = &m.name {
            if !names.insert(name.get_ref().clone()) {
                v.at(
                    &name.span(),
                    format!("methods[{i}].name"),
                    format!("two methods are both called `{}`", clip(name.get_ref())),
                );
            }
        }
        // A method with an unreadable key (reported) is still checked; it is not built into
        // the recipe, which has a problem anyway.
        if let Some(spec) = method(&mut v, i, m, registry) {
            let learner_span = m.learner.as_ref().map_or(m.span.clone(), |l| l.span());
            let unmet = offer
                .as_ref()
                .map_or(Vec::new(), |o| spec.learner.needs().unmet(o));
            for unmet in unmet {
                v.at(
                    &learner_span,
                    format!("methods[{i}].learner"),
                    format!(
                        "learner `{}` cannot run on this recipe: {unmet}",
                        spec.learner_name
                    ),
                );
            }
            // Forward correction with the noise model's own T: every noise entry must state
            // one at every rate (method §10).
            if spec.loss.needs_noise_model() {
                let classes = sizes.map_or(2, |(c, _)| c);
                let at = m
                    .transition
                    .as_ref()
                    .or(m.loss.as_ref())
                    .map_or(m.span.clone(), |s| s.span());
                for (j, n) in noise.iter().enumerate() {
                    let Some(eps) = n.rates.iter().find(|&&e| {
                        spec.loss
                            .with_noise_model(n.model.as_ref(), e, classes)
                            .is_err()
                    }) else {
                        continue;
                    };
                    v.at(
                        &at,
                        format!("methods[{i}].transition"),
                        format!(
                            "`loss = \"forward\"` with `transition = \"noise-model\"` trains with the \
                             noise model's own transition matrix T, and `noise[{j}]` (`{}`) has \
                             none at ε = {eps}: {}; use this method only with symmetric or \
                             pair-flip noise, or estimate T with `transition = \"anchors\"`",
                            clip(&n.kind),
                            super::baselines::why_no_matrix(&n.kind)
                        ),
                    );
                }
            }
            let metrics = spec.learner.metrics();
            if !metrics.contains(&metric) {
                v.at(
                    &metric_span,
                    "evaluation.metric",
                    format!(
                        "method `{}` (learner `{}`) cannot be scored by `{}`; it reports {}",
                        clip(&spec.name),
                        spec.learner_name,
                        clip(&metric),
                        one_of(&metrics)
                    ),
                );
            }
            methods.push(spec);
        }
    }

    if from_dataset && !env_given && metric == RETURN {
        v.at(
            &metric_span,
            "env",
            "the metric is `return` (the default): each policy is evaluated in the recipe's \
             environment, and this recipe has no `[env]`; add one (`[env] id = \"…\"`, the \
             environment the dataset was recorded in) or choose a metric the learners report \
             (`[evaluation] metric`)",
        );
    }

    // [evaluation]
    let episodes = *raw.evaluation.episodes.get_ref();
    let episodes_span = raw.evaluation.episodes.span();
    let eval_seeds = match episodes {
        0 => {
            v.at(
                &episodes_span,
                "evaluation.episodes",
                "expected at least 1 evaluation episode",
            );
            Vec::new()
        }
        n if n > MAX_EVAL_EPISODES => {
            v.at(
                &episodes_span,
                "evaluation.episodes",
                format!("expected at most {MAX_EVAL_EPISODES} evaluation episodes, got {n}"),
            );
            Vec::new()
        }
        n => (0..n)
            .map(|k| raw.evaluation.seed.wrapping_add(k))
            .collect(),
    };

    // The whole: noise settings × methods × seeds.
    if let (Some(seeds), Some(_), Some(_)) = (&ex.seeds, &raw.noise, &raw.methods) {
        let settings: usize = raw_noise
            .iter()
            .map(|n| n.rates.as_ref().map_or(0, |r| r.get_ref().len()))
            .sum();
        let trials =
            (settings as u128) * (raw_methods.len() as u128) * (seeds.get_ref().len() as u128);
        if trials > MAX_TRIALS as u128 {
            v.at(
                &seeds.span(),
                "experiment.seeds",
                format!(
                    "the recipe expands to {trials} trials ({settings} noise settings × {} methods × {} seeds), at most {MAX_TRIALS} are allowed",
                    raw_methods.len(),
                    seeds.get_ref().len()
                ),
            );
        }
    }

    let study = raw
        .study
        .as_ref()
        .and_then(|st| study(&mut v, st, raw_methods, &methods, registry));

    let ex = raw.experiment;
    v.into_result(|| Recipe {
        file,
        source: source.to_string(),
        name: ex.name.expect("no issue ⇒ a name").into_inner(),
        seeds: ex.seeds.expect("no issue ⇒ seeds").into_inner(),
        master_seed: ex.seed,
        output: PathBuf::from(ex.output.expect("no issue ⇒ an output").into_inner()),
        threads,
        cache_dir,
        arithmetic: ex.arithmetic,
        base_dir: base_dir.to_path_buf(),
        env,
        demos: demo_source.expect("no issue ⇒ the demonstrations' source resolved"),
        noise,
        methods,
        eval_seeds,
        eval_policy: raw.evaluation.policy,
        metric,
        study,
    })
}

/// Validate `[env]`: the id resolved and the environment built once (for its sizes).
fn env_of(v: &mut Issues<'_>, e: &RawEnv, registry: &Registry) -> Option<EnvSpec> {
    let id = e.id.as_ref()?;
    if e.broken {
        return None;
    }
    let env_id = id.get_ref().clone();
    let env_params = table(&e.params);
    match registry.env(&env_id) {
        None => {
            v.at(
                &id.span(),
                "env.id",
                unknown("environment", &env_id, &registry.names(Category::Env)),
            );
            None
        }
        Some(entry) => match (entry.make)(&env_params) {
            Err(err) => {
                let span = e.params.as_ref().map(|p| p.span()).unwrap_or(id.span());
                v.at(&span, "env.params", format!("{err:#}"));
                None
            }
            Ok(instance) => Some(EnvSpec {
                builder: EnvBuilder {
                    id: env_id.clone(),
                    params: env_params,
                    factory: entry.make.clone(),
                },
                state_dim: instance.observation_dim(),
                num_actions: instance.num_actions(),
            }),
        },
    }
}

/// Validate `[expert]` for `env`: looked up and its params checked, nothing built.
fn expert_of(
    v: &mut Issues<'_>,
    ex: &RawExpert,
    env: &EnvSpec,
    cache_dir: &Path,
    registry: &Registry,
) -> Option<ExpertSpec> {
    let kind_at = ex.kind.as_ref()?;
    if ex.broken {
        return None;
    }
    let expert_params = table(&ex.params);
    let kind = kind_at.get_ref().clone();
    match registry.expert(&kind, env.id()) {
        None => {
            v.at(
                &kind_at.span(),
                "expert.kind",
                format!(
                    "no expert `{}` for `{}`; experts for it: {}",
                    clip(&kind),
                    clip(env.id()),
                    one_of(&registry.experts_for(env.id()))
                ),
            );
            None
        }
        Some(e) => match (e.check)(&ExpertArgs {
            env: &env.builder,
            cache_dir,
            params: &expert_params,
        }) {
            Err(err) => {
                let span = ex
                    .params
                    .as_ref()
                    .map(|p| p.span())
                    .unwrap_or(kind_at.span());
                v.at(&span, format!("expert.{}", err.key), err.message);
                None
            }
            Ok(()) => Some(ExpertSpec {
                kind,
                params: expert_params,
                make: e.make.clone(),
            }),
        },
    }
}

/// Validate the expert's budget: exactly one of `steps` and `episodes`, in range.
fn budget_of(v: &mut Issues<'_>, d: &Spanned<RawDemonstrations>) -> Option<Budget> {
    let span = d.span();
    let d = d.get_ref();
    match (&d.steps, &d.episodes) {
        (Some(s), None) => match *s.get_ref() {
            0 => {
                v.at(
                    &s.span(),
                    "demonstrations.steps",
                    "expected at least 1 step",
                );
                None
            }
            n if n > MAX_DEMO_STEPS => {
                v.at(
                    &s.span(),
                    "demonstrations.steps",
                    format!("expected at most {MAX_DEMO_STEPS} steps, got {n}"),
                );
                None
            }
            n => Some(Budget::Steps(n as usize)),
        },
        (None, Some(e)) => match *e.get_ref() {
            0 => {
                v.at(
                    &e.span(),
                    "demonstrations.episodes",
                    "expected at least 1 episode",
                );
                None
            }
            n if n > MAX_DEMO_EPISODES => {
                v.at(
                    &e.span(),
                    "demonstrations.episodes",
                    format!("expected at most {MAX_DEMO_EPISODES} episodes, got {n}"),
                );
                None
            }
            n => Some(Budget::Episodes(n as usize)),
        },
        // A mistyped `steps` or `episodes` was reported.
        (None, None) if d.broken => None,
        _ => {
            v.at(
                &span,
                "demonstrations",
                "expected exactly one of `steps` or `episodes` (or `dataset` / `minari` to read \
                 the demonstrations from a dataset)",
            );
            None
        }
    }
}

/// Where a recipe names its dataset.
struct DatasetAt<'a> {
    /// The plugin's name.
    name: &'a str,
    /// The span of `dataset` (or `minari`).
    span: &'a std::ops::Range<usize>,
    /// `demonstrations.dataset` or `demonstrations.minari`.
    key: &'a str,
    /// The plugin's params (for the shorthand, `{ id = "…" }`).
    params: toml::Table,
    /// The span of `[demonstrations.params]`, when given.
    params_span: Option<std::ops::Range<usize>>,
    /// Written as `minari = "…"`: a problem with `params.id` is one with `minari`.
    shorthand: bool,
}

/// Validate a dataset: the plugin looked up, its params checked and the set described (not
/// loaded), its files fingerprinted.
fn dataset_of(
    v: &mut Issues<'_>,
    at: DatasetAt<'_>,
    base_dir: &Path,
    seed: u64,
    cache_dir: &Path,
    registry: &Registry,
) -> Option<DemoSource> {
    let Some(plugin) = registry.dataset(at.name) else {
        v.at(
            at.span,
            at.key,
            unknown("dataset", at.name, &registry.names(Category::Dataset)),
        );
        return None;
    };
    let ctx = DatasetContext {
        base_dir,
        seed,
        cache_dir,
    };
    let info = match plugin.describe(&at.params, &ctx) {
        Ok(info) => info,
        Err(e) => {
            let (span, key) = if at.shorthand {
                (at.span.clone(), at.key.to_string())
            } else {
                (
                    at.params_span.clone().unwrap_or(at.span.clone()),
                    format!("demonstrations.{}", e.key),
                )
            };
            v.at(&span, key, format!("dataset `{}`: {}", at.name, e.message));
            return None;
        }
    };
    let fingerprint = match fingerprint::of_files(&info.files, cache_dir) {
        Ok(f) => f,
        Err(e) => {
            v.at(
                at.span,
                at.key,
                format!("dataset `{}`: cannot fingerprint its files: {e:#}", at.name),
            );
            return None;
        }
    };
    Some(DemoSource::Dataset(DatasetSpec {
        name: at.name.to_string(),
        params: at.params,
        plugin: plugin.clone(),
        info,
        fingerprint,
        seed,
        base_dir: base_dir.to_path_buf(),
    }))
}

/// Validate the `[study]` section against the methods it names.
fn study(
    v: &mut Issues<'_>,
    st: &Spanned<super::raw::RawStudy>,
    raw_methods: &[RawMethod],
    methods: &[MethodSpec],
    registry: &Registry,
) -> Option<super::StudySpec> {
    let s = st.get_ref();
    let start = v.list.len();
    let name_of = |m: &RawMethod| m.name.as_ref().map(|n| n.get_ref().clone());
    let method = match &s.method {
        None => 0,
        Some(name) => match raw_methods
            .iter()
            .position(|m| name_of(m).as_ref() == Some(name.get_ref()))
        {
            Some(i) => i,
            None => {
                let names: Vec<String> = raw_methods.iter().filter_map(name_of).collect();
                v.at(
                    &name.span(),
                    "study.method",
                    format!(
                        "no method called `{}`; methods: {}",
                        clip(name.get_ref()),
                        one_of(&names)
                    ),
                );
                0
            }
        },
    };
    let spec = methods.iter().find(|m| {
        raw_methods
            .get(method)
            .is_some_and(|r| name_of(r).as_ref() == Some(&m.name))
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
            let n = list.get_ref().len();
            if !at_most(
                v,
                &list.span(),
                "study.estimators",
                n,
                MAX_STUDY_ESTIMATORS,
                "estimators",
            ) {
                return None;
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
                unknown("estimator", name, &registry.names(Category::Estimator)),
            ),
            Some(entry) => match (entry.make)(&toml::Table::new()) {
                Err(e) => v.at(span, format!("study.estimators[{i}]"), e.message),
                Ok(est) => {
                    if est.needs_dropout() && spec.is_some_and(|m| !m.learner.target_has_dropout())
                    {
                        let dropout = spec.map_or("dropout", |m| m.learner.dropout_key());
                        v.at(span, format!("study.estimators[{i}]"), format!("`{name}` needs a target model with dropout; set `{dropout}` (> 0) in the studied method's `params`"));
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
        Some(b) if *b.get_ref() > MAX_STUDY_BATCH => {
            v.at(
                &b.span(),
                "study.batch_size",
                format!(
                    "expected a batch size of at most {MAX_STUDY_BATCH}, got {}",
                    b.get_ref()
                ),
            );
            0
        }
        Some(b) => *b.get_ref() as usize,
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
    // Missing ones were reported when the recipe was read; without a name the method is
    // still checked, without a learner or a loss there is nothing to check.
    let (Some(learner_at), Some(loss_at)) = (&m.learner, &m.loss) else {
        return None;
    };
    let name = m
        .name
        .as_ref()
        .map_or(String::new(), |n| n.get_ref().clone());
    let start = v.list.len();
    let labels = match &m.labels {
        None => TrainLabels::Noisy,
        Some(l) => TrainLabels::parse(l.get_ref()).unwrap_or_else(|| {
            v.at(
                &l.span(),
                key("labels"),
                format!(
                    "expected `noisy` (the default), `clean` (a clean-label reference) or \
                     `oracle-drop` (the noisy labels without the flipped samples), got `{}`",
                    clip(l.get_ref())
                ),
            );
            TrainLabels::Noisy
        }),
    };
    let loss_name = loss_at.get_ref().as_str();
    let loss_kind = LossKind::parse(loss_name);
    let is_usn = loss_kind == Some(LossKind::Usn);
    if loss_kind.is_none() {
        v.at(
            &loss_at.span(),
            key("loss"),
            format!(
                "unknown loss `{}`; expected {}",
                clip(loss_name),
                LossKind::list(&LossKind::ALL)
            ),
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
        ("selection", m.selection.as_ref().map(|s| s.span())),
        ("negative", m.negative.as_ref().map(|s| s.span())),
        ("forget_epochs", m.forget_epochs.as_ref().map(|s| s.span())),
    ] {
        if let (Some(span), false) = (span, is_usn) {
            v.at(
                &span,
                key(name),
                format!(
                    "`{name}` applies only to `loss = \"usn\"`, this method has `loss = \"{}\"`",
                    clip(loss_name)
                ),
            );
        }
    }
    // `alpha` (USN's and SCE's) and the noisy-label baselines' keys (method §10).
    super::baselines::refuse_foreign_keys(v, m, loss_kind, loss_name, &key);
    let (baseline, baseline_keys) = match loss_kind
        .filter(|k| LossKind::BASELINES.contains(k))
        .and_then(|k| super::baselines::baseline_of(v, m, k, &loss_at.span(), &key))
    {
        Some((b, keys)) => (Some(b), keys),
        None => (None, Vec::new()),
    };
    let positive_name = m
        .positive
        .as_ref()
        .map(|p| p.get_ref().as_str())
        .unwrap_or(LossKind::Ce.name());
    let positive_kind = LossKind::parse(positive_name).filter(|k| LossKind::POSITIVE.contains(k));
    if let Some(p) = &m.positive {
        if positive_kind.is_none() {
            v.at(
                &p.span(),
                key("positive"),
                format!(
                    "unknown positive loss `{}`; expected {}",
                    clip(positive_name),
                    LossKind::list(&LossKind::POSITIVE)
                ),
            );
        }
    }
    let uses_gce =
        loss_kind == Some(LossKind::Gce) || (is_usn && positive_kind == Some(LossKind::Gce));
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
    let alpha = m.alpha.as_ref().filter(|_| is_usn).map_or(0.01, |a| {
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
    let selection = if is_usn {
        selection_of(v, m, &key)
    } else {
        None
    };

    let learner_name = learner_at.get_ref();
    let params = table(&m.params);
    let learner = match registry.learner(learner_name) {
        None => {
            v.at(
                &learner_at.span(),
                key("learner"),
                unknown("learner", learner_name, &registry.names(Category::Learner)),
            );
            None
        }
        Some(plugin) => match every_error(&params, |p| plugin.build(p)) {
            Err(errors) => {
                for e in errors {
                    v.at(
                        &m.params
                            .as_ref()
                            .map(|p| p.span())
                            .unwrap_or(learner_at.span()),
                        key(&e.key.to_string()),
                        format!("learner `{learner_name}`: {}", e.message),
                    );
                }
                None
            }
            Ok(l) => {
                if !l.trains_with_loss() && loss_kind != Some(LossKind::Ce) {
                    v.at(
                        &loss_at.span(),
                        key("loss"),
                        format!(
                            "learner `{learner_name}` trains no network with the recipe's loss \
                             (its networks have objectives of their own), so `loss = \"{}\"` \
                             would change nothing; write `loss = \"ce\"`",
                            clip(loss_name)
                        ),
                    );
                }
                Some(l)
            }
        },
    };

    // Forward correction estimating T from anchors does so in the loss session.
    if let (Some(b), Some(l)) = (&baseline, &learner) {
        if b.anchor_warmup().is_some() && !l.uses_loss_session() {
            v.at(
                &m.transition.as_ref().map_or(loss_at.span(), |t| t.span()),
                key("transition"),
                format!(
                    "learner `{learner_name}` computes its loss batch by batch (it keeps no loss \
                     session), so it cannot estimate T from anchors; use \
                     `transition = \"noise-model\"`"
                ),
            );
        }
    }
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
            .unwrap_or(loss_at.span());
        match registry.estimator(estimator_name) {
            None => {
                v.at(
                    &span,
                    key("estimator"),
                    unknown(
                        "estimator",
                        estimator_name,
                        &registry.names(Category::Estimator),
                    ),
                );
                None
            }
            Some(entry) => match (entry.make)(&table(&m.estimator_params)) {
                Err(e) => {
                    v.at(
                        &m.estimator_params
                            .as_ref()
                            .map(|p| p.span())
                            .unwrap_or(span.clone()),
                        key(&e.key.in_table("estimator_params")),
                        e.message,
                    );
                    None
                }
                Ok(est) => {
                    if let Some(l) = &learner {
                        let needs_session = est.scope() != usn_core::uncertainty::Scope::Batch
                            || selection.is_some_and(|(s, _)| s.needs_session());
                        if needs_session && !l.uses_loss_session() {
                            v.at(
                                &span,
                                key("estimator"),
                                format!(
                                    "learner `{learner_name}` computes its loss batch by batch \
                                     (it keeps no loss session), so it cannot serve `scope = \"{}\"` \
                                     or `selection = \"{}\"`; use `scope = \"batch\"` with the \
                                     `paper` or `suspected` rule",
                                    est.scope().name(),
                                    selection.map_or("paper", |(s, _)| s.name())
                                ),
                            );
                        }
                        if est.needs_dropout() && !l.target_has_dropout() {
                            v.at(
                                &span,
                                key("estimator"),
                                format!("`{estimator_name}` needs a target model with dropout; set `{}` (> 0) in this method's `params`", l.dropout_key()),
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
                selection: selection.map_or(Selection::Paper, |(s, _)| s),
                negative: selection.map_or(NegativeLabel::Uniform, |(_, n)| n),
            },
            estimator,
        },
        None => match baseline {
            Some(b) => ActionLoss::Baseline(b),
            None => ActionLoss::Positive(positive),
        },
    };
    let mut description = serde_json::json!({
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
    // Added only when given, so that methods without them keep their trial keys.
    if let Some(s) = &m.selection {
        description["selection"] = s.get_ref().clone().into();
    }
    if let Some(n) = &m.negative {
        description["negative"] = n.get_ref().clone().into();
    }
    if let Some(t) = &m.forget_epochs {
        description["forget_epochs"] = (*t.get_ref()).into();
    }
    // The baselines' parameters, with their defaults: only these new losses have them.
    for (k, value) in baseline_keys {
        description[k] = value;
    }
    // Added only for a reference, so that `labels = "noisy"` keeps the method's keys.
    if labels.is_reference() {
        description["labels"] = labels.name().into();
    }
    Some(MethodSpec {
        name,
        learner_name: learner_name.clone(),
        learner: learner.expect("no issue ⇒ learner built").into(),
        loss,
        loss_kind: loss_kind.expect("no issue ⇒ a known loss"),
        labels,
        description,
    })
}

/// The method's selection rule and choice of complementary label (`selection`, `negative`,
/// `forget_epochs`), each problem reported; `None` when one is wrong.
fn selection_of(
    v: &mut Issues<'_>,
    m: &RawMethod,
    key: &dyn Fn(&str) -> String,
) -> Option<(Selection, NegativeLabel)> {
    let start = v.list.len();
    let name = m
        .selection
        .as_ref()
        .map_or("paper", |s| s.get_ref().as_str());
    let forget_epochs = m.forget_epochs.as_ref().map(|t| {
        let x = *t.get_ref();
        if name != "small-loss" {
            v.at(
                &t.span(),
                key("forget_epochs"),
                "`forget_epochs` applies only to `selection = \"small-loss\"`",
            );
        } else if !(1..=MAX_FORGET_EPOCHS as u64).contains(&x) {
            v.at(
                &t.span(),
                key("forget_epochs"),
                format!("expected `forget_epochs` in 1..={MAX_FORGET_EPOCHS}, got {x}"),
            );
        }
        x as usize
    });
    let selection = match name {
        "paper" => Selection::Paper,
        "suspected" => Selection::Suspected,
        "small-loss" => Selection::SmallLoss {
            forget_epochs: forget_epochs.unwrap_or(DEFAULT_FORGET_EPOCHS),
        },
        "oracle" => Selection::Oracle,
        "oracle-exact" => Selection::OracleExact,
        other => {
            let span = m
                .selection
                .as_ref()
                .map(|s| s.span())
                .unwrap_or(m.span.clone());
            v.at(
                &span,
                key("selection"),
                format!(
                    "unknown selection rule `{}`; expected {}",
                    clip(other),
                    one_of(&Selection::NAMES.map(String::from))
                ),
            );
            Selection::Paper
        }
    };
    let negative = match &m.negative {
        None => NegativeLabel::Uniform,
        Some(n) => match NegativeLabel::parse(n.get_ref()) {
            None => {
                v.at(
                    &n.span(),
                    key("negative"),
                    format!(
                        "unknown complementary label `{}`; expected `uniform` or `observed`",
                        clip(n.get_ref())
                    ),
                );
                NegativeLabel::Uniform
            }
            Some(NegativeLabel::Observed) if !selection.excludes_positive() => {
                v.at(
                    &n.span(),
                    key("negative"),
                    "`negative = \"observed\"` needs a rule that takes the selected samples out of \
                     the positive term (`suspected`, `small-loss` or `oracle`): with `paper` it \
                     would pull p(ã) towards 1/(1 + λ_neg)",
                );
                NegativeLabel::Observed
            }
            Some(x) => x,
        },
    };
    (v.list.len() == start).then_some((selection, negative))
}

/// Samples a plugin is probed with at validation.
const PROBE_SAMPLES: usize = 32;

/// Run `model` on [`PROBE_SAMPLES`] synthetic samples (states in [−1, 1], every label) of
/// `classes` labels and `dim` state values at each of `rates`: why it fails, if it does.
fn probe_plugin(
    model: &dyn usn_core::noise::NoiseModel,
    classes: usize,
    dim: usize,
    rates: &[f64],
) -> Result<(), String> {
    use usn_core::batch::Labelled;
    use usn_core::noise::{corrupt, NoiseInput};
    let dim = dim.clamp(1, 1 << 20);
    let states: Vec<f32> = (0..PROBE_SAMPLES * dim)
        .map(|i| ((i * 7919 + 13) % 2001) as f32 / 1000.0 - 1.0)
        .collect();
    let labels: Vec<u32> = (0..PROBE_SAMPLES)
        .map(|i| (i % classes.max(1)) as u32)
        .collect();
    for &epsilon in rates {
        let input = NoiseInput {
            samples: Labelled {
                states: usn_core::obs::ObsSlice::f32(&states, dim),
                labels: &labels,
                num_classes: classes,
            },
            epsilon,
            seed: 0,
        };
        if let Err(e) = corrupt(model, &input) {
            return Err(format!(
                "the plugin fails on {PROBE_SAMPLES} synthetic samples of this recipe's sizes \
                 (|A| = {classes}, {dim} state values) at ε = {epsilon}, so every trial of it \
                 would fail: {e:#}"
            ));
        }
    }
    Ok(())
}
