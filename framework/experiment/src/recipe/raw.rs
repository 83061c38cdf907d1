//! The recipe as written: the TOML document (parsed by `toml_edit`, which keeps the span of
//! every key and value) read key by key into the `Raw*` structs. Every unknown key, wrong type
//! and missing key is reported with its line (see `read`), and whatever could be read is
//! kept, so that validation still checks the rest of the recipe: every problem is reported at
//! once. Only [`super::Recipe`] (validated) reaches the runner.

use super::error::Issues;
use serde::de::IntoDeserializer;
use serde::Deserialize;
use std::ops::Range;
use toml::Spanned;
use toml_edit::{Item, TableLike, Value};
use usn_core::params::clip;

/// A whole recipe file. A section that is missing or of the wrong type was reported by
/// `read`; its fields are then all `None` (or its `Option` is).
#[derive(Debug, Default)]
pub struct RawRecipe {
    pub experiment: RawExperiment,
    /// `None`: no `[env]` table (a recipe reading a dataset may have none).
    pub env: Option<Spanned<RawEnv>>,
    /// `None`: no `[expert]` table (a recipe reading a dataset has none).
    pub expert: Option<Spanned<RawExpert>>,
    pub demonstrations: Option<Spanned<RawDemonstrations>>,
    pub noise: Option<Spanned<Vec<RawNoise>>>,
    pub methods: Option<Spanned<Vec<RawMethod>>>,
    pub evaluation: RawEvaluation,
    pub study: Option<Spanned<RawStudy>>,
}

/// `[study]`: the correlation study (method §8), run by `usn study`.
#[derive(Debug, Default)]
pub struct RawStudy {
    pub method: Option<Spanned<String>>,
    pub estimators: Option<Spanned<Vec<Spanned<String>>>>,
    pub batch_size: Option<Spanned<u64>>,
}

/// `[experiment]`. A required key that is `None` was reported missing or mistyped.
#[derive(Debug, Default)]
pub struct RawExperiment {
    pub name: Option<Spanned<String>>,
    pub seeds: Option<Spanned<Vec<u64>>>,
    pub output: Option<Spanned<String>>,
    pub seed: u64,
    pub threads: Option<Spanned<u64>>,
    pub cache_dir: Option<Spanned<String>>,
    /// `arithmetic`: native (the default) or portable (a misspelt one is reported and read as
    /// the default).
    pub arithmetic: usn_core::nn::Arithmetic,
}

/// `[env]`.
#[derive(Debug, Default)]
pub struct RawEnv {
    pub id: Option<Spanned<String>>,
    pub params: Option<Spanned<toml::Table>>,
    /// The params were given but unreadable (reported): the environment is not built.
    pub broken: bool,
}

/// `[expert]`.
#[derive(Debug, Default)]
pub struct RawExpert {
    pub kind: Option<Spanned<String>>,
    pub params: Option<Spanned<toml::Table>>,
    /// The params were given but unreadable (reported): they are not checked.
    pub broken: bool,
}

/// `[demonstrations]`: collected from the expert (`steps` / `episodes`), or read from a
/// dataset (`dataset` with `params`, or the shorthand `minari`).
#[derive(Debug, Default)]
pub struct RawDemonstrations {
    pub steps: Option<Spanned<u64>>,
    pub episodes: Option<Spanned<u64>>,
    pub seed: u64,
    pub dataset: Option<Spanned<String>>,
    pub minari: Option<Spanned<String>>,
    pub params: Option<Spanned<toml::Table>>,
    /// A key was given but unreadable (reported).
    pub broken: bool,
}

/// One `[[noise]]` entry.
#[derive(Debug, Default)]
pub struct RawNoise {
    /// The entry's own span (its header), for problems about the whole entry.
    pub span: Range<usize>,
    pub kind: Option<Spanned<String>>,
    pub name: Option<Spanned<String>>,
    pub rates: Option<Spanned<Vec<Spanned<f64>>>>,
    pub params: Option<Spanned<toml::Table>>,
    pub path: Option<Spanned<String>>,
    pub sandbox: Option<Spanned<toml::Table>>,
    /// A key the model reads was given but unreadable (reported): the model is not built.
    pub broken: bool,
}

/// One `[[methods]]` entry.
#[derive(Debug, Default)]
pub struct RawMethod {
    /// The entry's own span (its header).
    pub span: Range<usize>,
    pub name: Option<Spanned<String>>,
    pub learner: Option<Spanned<String>>,
    pub loss: Option<Spanned<String>>,
    pub q: Option<Spanned<f64>>,
    pub positive: Option<Spanned<String>>,
    pub estimator: Option<Spanned<String>>,
    pub estimator_params: Option<Spanned<toml::Table>>,
    pub lambda_neg: Option<Spanned<f64>>,
    pub alpha: Option<Spanned<f64>>,
    pub selection: Option<Spanned<String>>,
    pub negative: Option<Spanned<String>>,
    pub forget_epochs: Option<Spanned<u64>>,
    pub labels: Option<Spanned<String>>,
    pub beta: Option<Spanned<f64>>,
    pub clip: Option<Spanned<f64>>,
    pub mode: Option<Spanned<String>>,
    pub smoothing: Option<Spanned<f64>>,
    pub transition: Option<Spanned<String>>,
    pub anchor_epochs: Option<Spanned<u64>>,
    pub params: Option<Spanned<toml::Table>>,
    /// A key was given but unreadable (reported): the method is not built.
    pub broken: bool,
}

/// `[evaluation]`.
#[derive(Debug)]
pub struct RawEvaluation {
    pub episodes: Spanned<u64>,
    pub seed: u64,
    pub policy: usn_core::eval::EvalPolicy,
    pub metric: Option<Spanned<String>>,
}

/// The default number of evaluation episodes.
const DEFAULT_EPISODES: u64 = 10;

/// The default seed of the first evaluation episode.
const DEFAULT_EVAL_SEED: u64 = 1_000_000;

impl Default for RawEvaluation {
    fn default() -> Self {
        Self {
            episodes: Spanned::new(0..0, DEFAULT_EPISODES),
            seed: DEFAULT_EVAL_SEED,
            policy: Default::default(),
            metric: None,
        }
    }
}

/// The sections of a recipe and what each must be, in the words of the messages.
const SECTIONS: [(&str, &str); 8] = [
    ("experiment", "a table with `name`, `seeds` and `output`"),
    ("env", "a table with `id = \"…\"`"),
    ("expert", "a table with `kind = \"…\"`"),
    (
        "demonstrations",
        "a table with `steps` or `episodes` (collected from the expert), or `dataset` or `minari`",
    ),
    ("noise", "an array of tables (`[[noise]]` entries)"),
    ("methods", "an array of tables (`[[methods]]` entries)"),
    ("evaluation", "a table"),
    ("study", "a table"),
];

/// Read a parsed recipe into a [`RawRecipe`], reporting every unknown key, wrong type and
/// missing key in `v`.
pub(crate) fn read(doc: &dyn TableLike, v: &mut Issues<'_>) -> RawRecipe {
    let mut r = Reader { v };
    let root = Table {
        path: String::new(),
        table: doc,
        span: 0..0,
    };
    r.unknown(&root, &SECTIONS.map(|(name, _)| name));
    let mut raw = RawRecipe::default();
    if let Some(t) = r.section(&root, "experiment", true) {
        raw.experiment = r.experiment(&t);
    }
    // `[env]` and `[expert]` may be missing (a recipe reading a dataset); validation says
    // when they are needed.
    if let Some(t) = r.section(&root, "env", false) {
        let span = t.span.clone();
        raw.env = Some(Spanned::new(span, r.env(&t)));
    }
    if let Some(t) = r.section(&root, "expert", false) {
        let span = t.span.clone();
        raw.expert = Some(Spanned::new(span, r.expert(&t)));
    }
    if let Some(t) = r.section(&root, "demonstrations", true) {
        let span = t.span.clone();
        raw.demonstrations = Some(Spanned::new(span, r.demonstrations(&t)));
    }
    if let Some((span, entries)) = r.entries(&root, "noise") {
        let list = entries.iter().map(|e| r.noise(e)).collect();
        raw.noise = Some(Spanned::new(span, list));
    }
    if let Some((span, entries)) = r.entries(&root, "methods") {
        let list = entries.iter().map(|e| r.method(e)).collect();
        raw.methods = Some(Spanned::new(span, list));
    }
    if let Some(t) = r.section(&root, "evaluation", false) {
        raw.evaluation = r.evaluation(&t);
    }
    if let Some(t) = r.section(&root, "study", false) {
        let span = t.span.clone();
        raw.study = Some(Spanned::new(span, r.study(&t)));
    }
    raw
}

/// A table being read: where it is (`noise[1]`), its keys, its span.
struct Table<'a> {
    path: String,
    table: &'a dyn TableLike,
    span: Range<usize>,
}

impl<'a> Table<'a> {
    /// The full key of `name` in this table (`noise[1].rates`); a name that is not a bare
    /// TOML key is quoted (`experiment."a b"`) and clipped.
    fn key(&self, name: &str) -> String {
        let bare = !name.is_empty()
            && name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
        let name = if bare {
            clip(name)
        } else {
            format!("\"{}\"", clip(name))
        };
        if self.path.is_empty() {
            name
        } else {
            format!("{}.{name}", self.path)
        }
    }

    /// The item at `name`, with the span of its value (else its key, else the table's).
    fn get(&self, name: &str) -> Option<(Range<usize>, &'a Item)> {
        let (key, item) = self.table.get_key_value(name)?;
        let span = item
            .span()
            .or_else(|| key.span())
            .unwrap_or_else(|| self.span.clone());
        Some((span, item))
    }
}

/// What a TOML item is, in a message's words.
fn what(item: &Item) -> &'static str {
    match item {
        Item::None => "nothing",
        Item::Value(v) => what_value(v),
        Item::Table(_) => "a table",
        Item::ArrayOfTables(_) => "an array of tables",
    }
}

/// What a TOML value is, in a message's words.
fn what_value(v: &Value) -> &'static str {
    match v {
        Value::String(_) => "a string",
        Value::Integer(_) => "an integer",
        Value::Float(_) => "a float",
        Value::Boolean(_) => "a boolean",
        Value::Datetime(_) => "a date-time",
        Value::Array(_) => "an array",
        Value::InlineTable(_) => "a table",
    }
}

/// The table an item is (a `[table]`, a dotted key's implicit table or an inline table).
fn as_table(item: &Item) -> Option<&dyn TableLike> {
    item.as_table_like()
}

/// Reads items into typed values, reporting what does not fit.
struct Reader<'r, 'a> {
    v: &'r mut Issues<'a>,
}

impl Reader<'_, '_> {
    /// Report every key of `t` not in `known`.
    fn unknown(&mut self, t: &Table<'_>, known: &[&str]) {
        for (name, item) in t.table.iter() {
            if known.contains(&name) {
                continue;
            }
            let span = t
                .table
                .key(name)
                .and_then(|k| k.span())
                .or_else(|| item.span())
                .unwrap_or_else(|| t.span.clone());
            let expected = known
                .iter()
                .map(|k| format!("`{k}`"))
                .collect::<Vec<_>>()
                .join(", ");
            let hint = super::error::did_you_mean(name, known.iter().copied());
            let message = if t.path.is_empty() {
                format!(
                    "unknown key `{}`{hint}; a recipe has the tables {expected}",
                    clip(name)
                )
            } else {
                // A section is `[experiment]`, an entry of an array of tables `noise[1]`.
                let table = if t.path.contains('[') {
                    format!("`{}`", t.path)
                } else {
                    format!("`[{}]`", t.path)
                };
                format!(
                    "unknown key `{}` in {table}{hint}; expected one of {expected}",
                    clip(name)
                )
            };
            self.v.at(&span, t.key(name), message);
        }
    }

    /// The top-level section `name` as a table: reported when it is of another type, or
    /// missing while `required`.
    fn section<'a>(&mut self, root: &Table<'a>, name: &str, required: bool) -> Option<Table<'a>> {
        let must = SECTIONS
            .iter()
            .find(|(n, _)| *n == name)
            .map_or("", |s| s.1);
        match root.get(name) {
            None => {
                if required {
                    self.v
                        .at(&(0..0), name, format!("missing table `[{name}]` ({must})"));
                }
                None
            }
            Some((span, item)) => match as_table(item) {
                Some(table) => Some(Table {
                    path: name.to_string(),
                    table,
                    span,
                }),
                None => {
                    self.v.at(
                        &span,
                        name,
                        format!("`{name}` must be {must}, got {}", what(item)),
                    );
                    None
                }
            },
        }
    }

    /// The entries of an array of tables (`[[noise]]`, or `noise = [{ … }, …]`), each a
    /// table; an entry that is not is reported and read as an empty table (so that the
    /// indices of the others stay right).
    fn entries<'a>(
        &mut self,
        root: &Table<'a>,
        name: &str,
    ) -> Option<(Range<usize>, Vec<Option<Table<'a>>>)> {
        let must = SECTIONS
            .iter()
            .find(|(n, _)| *n == name)
            .map_or("", |s| s.1);
        let Some((span, item)) = root.get(name) else {
            self.v.at(
                &(0..0),
                name,
                format!("missing `[[{name}]]` entries (at least one is needed)"),
            );
            return None;
        };
        let entry = |i: usize, table: &'a dyn TableLike, span: Range<usize>| Table {
            path: format!("{name}[{i}]"),
            table,
            span,
        };
        match item {
            Item::ArrayOfTables(list) => Some((
                span.clone(),
                list.iter()
                    .enumerate()
                    .map(|(i, t)| {
                        Some(entry(
                            i,
                            t as &dyn TableLike,
                            t.span().unwrap_or(span.clone()),
                        ))
                    })
                    .collect(),
            )),
            Item::Value(Value::Array(list)) => {
                let mut out = Vec::new();
                for (i, e) in list.iter().enumerate() {
                    let at = e.span().unwrap_or(span.clone());
                    match e {
                        Value::InlineTable(t) => out.push(Some(entry(i, t as &dyn TableLike, at))),
                        other => {
                            self.v.at(
                                &at,
                                format!("{name}[{i}]"),
                                format!("`{name}[{i}]` must be a table, got {}", what_value(other)),
                            );
                            out.push(None);
                        }
                    }
                }
                Some((span, out))
            }
            other => {
                self.v.at(
                    &span,
                    name,
                    format!("`{name}` must be {must}, got {}", what(other)),
                );
                None
            }
        }
    }

    /// Report a value of the wrong type.
    fn wrong(&mut self, span: &Range<usize>, key: String, expected: &str, got: &str) {
        self.v
            .at(span, key, format!("expected {expected}, got {got}"));
    }

    /// Report a required key that is missing.
    fn missing(&mut self, t: &Table<'_>, name: &str, what: &str) {
        let key = t.key(name);
        self.v.at(
            &t.span,
            key.clone(),
            format!("missing key `{key}` ({what})"),
        );
    }

    /// A string value.
    fn string_value(
        &mut self,
        span: Range<usize>,
        key: String,
        v: &Value,
    ) -> Option<Spanned<String>> {
        match v {
            Value::String(s) => Some(Spanned::new(span, s.value().clone())),
            other => {
                self.wrong(&span, key, "a string", what_value(other));
                None
            }
        }
    }

    /// A non-negative integer value.
    fn uint_value(&mut self, span: Range<usize>, key: String, v: &Value) -> Option<Spanned<u64>> {
        match v {
            Value::Integer(i) => match u64::try_from(*i.value()) {
                Ok(n) => Some(Spanned::new(span, n)),
                Err(_) => {
                    self.v.at(
                        &span,
                        key,
                        format!("expected a non-negative integer, got {}", i.value()),
                    );
                    None
                }
            },
            other => {
                self.wrong(&span, key, "a non-negative integer", what_value(other));
                None
            }
        }
    }

    /// A number (a float, or an integer taken as one).
    fn float_value(&mut self, span: Range<usize>, key: String, v: &Value) -> Option<Spanned<f64>> {
        match v {
            Value::Float(f) => Some(Spanned::new(span, *f.value())),
            Value::Integer(i) => Some(Spanned::new(span, *i.value() as f64)),
            other => {
                self.wrong(&span, key, "a number", what_value(other));
                None
            }
        }
    }

    /// The value at `name` read by `f`: `None` when it is missing (then `broken` is left
    /// alone), `None` with `broken` set when it is there but unreadable (reported).
    fn field<T>(
        &mut self,
        t: &Table<'_>,
        name: &str,
        expected: &str,
        broken: &mut bool,
        f: impl FnOnce(&mut Self, Range<usize>, String, &Value) -> Option<T>,
    ) -> Option<T> {
        let (span, item) = t.get(name)?;
        let key = t.key(name);
        let got = match item.as_value() {
            Some(v) => f(self, span, key, v),
            None => {
                self.wrong(&span, key, expected, what(item));
                None
            }
        };
        *broken |= got.is_none();
        got
    }

    fn string(&mut self, t: &Table<'_>, name: &str, broken: &mut bool) -> Option<Spanned<String>> {
        self.field(t, name, "a string", broken, |r, s, k, v| {
            r.string_value(s, k, v)
        })
    }

    fn uint(&mut self, t: &Table<'_>, name: &str, broken: &mut bool) -> Option<Spanned<u64>> {
        self.field(t, name, "a non-negative integer", broken, |r, s, k, v| {
            r.uint_value(s, k, v)
        })
    }

    fn float(&mut self, t: &Table<'_>, name: &str, broken: &mut bool) -> Option<Spanned<f64>> {
        self.field(t, name, "a number", broken, |r, s, k, v| {
            r.float_value(s, k, v)
        })
    }

    /// An array, each element read by `f` (an unreadable element is reported by `f` and
    /// makes the whole array unreadable).
    fn array<T>(
        &mut self,
        t: &Table<'_>,
        name: &str,
        expected: &str,
        broken: &mut bool,
        mut f: impl FnMut(&mut Self, Range<usize>, String, &Value) -> Option<T>,
    ) -> Option<Spanned<Vec<T>>> {
        self.field(t, name, expected, broken, |r, span, key, v| {
            let Value::Array(list) = v else {
                r.wrong(&span, key, expected, what_value(v));
                return None;
            };
            let mut out = Vec::new();
            let mut ok = true;
            for (i, e) in list.iter().enumerate() {
                let at = e.span().unwrap_or(span.clone());
                match f(r, at, format!("{key}[{i}]"), e) {
                    Some(x) => out.push(x),
                    None => ok = false,
                }
            }
            ok.then(|| Spanned::new(span, out))
        })
    }

    /// A table of plugin parameters (`params`, `sandbox`, `estimator_params`), as
    /// `toml::Table` (what the plugins receive).
    fn params(
        &mut self,
        t: &Table<'_>,
        name: &str,
        broken: &mut bool,
    ) -> Option<Spanned<toml::Table>> {
        let (span, item) = t.get(name)?;
        let key = t.key(name);
        if as_table(item).is_none() {
            self.wrong(&span, key, "a table", what(item));
            *broken = true;
            return None;
        }
        // `into_value` turns a `[table]` into an inline one; the conversion is the one
        // `toml::from_str` makes.
        let table = item
            .clone()
            .into_value()
            .ok()
            .and_then(|v| toml::Table::deserialize(v.into_deserializer()).ok());
        match table {
            Some(table) => Some(Spanned::new(span, table)),
            None => {
                self.v.at(&span, key, "expected a table of parameters");
                *broken = true;
                None
            }
        }
    }

    fn experiment(&mut self, t: &Table<'_>) -> RawExperiment {
        self.unknown(
            t,
            &[
                "name",
                "seeds",
                "output",
                "seed",
                "threads",
                "cache_dir",
                "arithmetic",
            ],
        );
        let mut broken = false;
        let name = self.string(t, "name", &mut broken);
        let seeds = self.array(
            t,
            "seeds",
            "an array of non-negative integers",
            &mut broken,
            |r, s, k, v| r.uint_value(s, k, v).map(Spanned::into_inner),
        );
        let output = self.string(t, "output", &mut broken);
        for (key, what, present) in [
            ("name", "the report's title", t.get("name").is_some()),
            (
                "seeds",
                "the trial seeds, e.g. `[0, 1, 2]`",
                t.get("seeds").is_some(),
            ),
            ("output", "the output folder", t.get("output").is_some()),
        ] {
            if !present {
                self.missing(t, key, what);
            }
        }
        RawExperiment {
            name,
            seeds,
            output,
            seed: self
                .uint(t, "seed", &mut broken)
                .map_or(0, |s| s.into_inner()),
            threads: self.uint(t, "threads", &mut broken),
            cache_dir: self.string(t, "cache_dir", &mut broken),
            arithmetic: self
                .string(t, "arithmetic", &mut broken)
                .and_then(|a| {
                    let parsed = usn_core::nn::Arithmetic::from_name(a.get_ref());
                    if parsed.is_none() {
                        self.v.at(
                            &a.span(),
                            "experiment.arithmetic",
                            format!("expected `native` or `portable`, got `{}`", a.get_ref()),
                        );
                    }
                    parsed
                })
                .unwrap_or_default(),
        }
    }

    fn env(&mut self, t: &Table<'_>) -> RawEnv {
        self.unknown(t, &["id", "params"]);
        // A mistyped `id` (reported) is `None`: the environment is not built either way.
        let id = self.string(t, "id", &mut false);
        if t.get("id").is_none() {
            self.missing(t, "id", "a registered environment, e.g. `\"CartPole-v1\"`");
        }
        let mut broken = false;
        let params = self.params(t, "params", &mut broken);
        RawEnv { id, params, broken }
    }

    fn expert(&mut self, t: &Table<'_>) -> RawExpert {
        self.unknown(t, &["kind", "params"]);
        let kind = self.string(t, "kind", &mut false);
        if t.get("kind").is_none() {
            self.missing(t, "kind", "a registered expert, e.g. `\"heuristic\"`");
        }
        let mut broken = false;
        let params = self.params(t, "params", &mut broken);
        RawExpert {
            kind,
            params,
            broken,
        }
    }

    fn demonstrations(&mut self, t: &Table<'_>) -> RawDemonstrations {
        self.unknown(
            t,
            &["steps", "episodes", "seed", "dataset", "minari", "params"],
        );
        let mut broken = false;
        let steps = self.uint(t, "steps", &mut broken);
        let episodes = self.uint(t, "episodes", &mut broken);
        let seed = self
            .uint(t, "seed", &mut false)
            .map_or(0, |s| s.into_inner());
        RawDemonstrations {
            steps,
            episodes,
            seed,
            dataset: self.string(t, "dataset", &mut broken),
            minari: self.string(t, "minari", &mut broken),
            params: self.params(t, "params", &mut broken),
            broken,
        }
    }

    fn noise(&mut self, e: &Option<Table<'_>>) -> RawNoise {
        let Some(t) = e else {
            return RawNoise {
                broken: true,
                ..RawNoise::default()
            };
        };
        self.unknown(t, &["kind", "name", "rates", "params", "path", "sandbox"]);
        let mut broken = false;
        let kind = self.string(t, "kind", &mut broken);
        if t.get("kind").is_none() {
            self.missing(t, "kind", "a registered noise model, e.g. `\"symmetric\"`");
            broken = true;
        }
        let rates = self.array(
            t,
            "rates",
            "an array of numbers",
            &mut broken,
            |r, s, k, v| r.float_value(s, k, v),
        );
        if t.get("rates").is_none() {
            self.missing(t, "rates", "the noise rates ε, e.g. `[0.1, 0.2]`");
            broken = true;
        }
        RawNoise {
            span: t.span.clone(),
            kind,
            name: self.string(t, "name", &mut broken),
            rates,
            params: self.params(t, "params", &mut broken),
            path: self.string(t, "path", &mut broken),
            sandbox: self.params(t, "sandbox", &mut broken),
            broken,
        }
    }

    fn method(&mut self, e: &Option<Table<'_>>) -> RawMethod {
        let Some(t) = e else {
            return RawMethod {
                broken: true,
                ..RawMethod::default()
            };
        };
        self.unknown(
            t,
            &[
                "name",
                "learner",
                "loss",
                "q",
                "positive",
                "estimator",
                "estimator_params",
                "lambda_neg",
                "alpha",
                "selection",
                "negative",
                "forget_epochs",
                "labels",
                "beta",
                "clip",
                "mode",
                "smoothing",
                "transition",
                "anchor_epochs",
                "params",
            ],
        );
        // A method without a name is still checked (it is not built either way).
        let mut broken = false;
        for (key, what) in [
            ("name", "the method's row label"),
            ("learner", "a registered learner, e.g. `\"bc\"`"),
            (
                "loss",
                "`\"ce\"`, `\"gce\"`, `\"usn\"`, `\"sce\"`, `\"bootstrap\"`, \
                 `\"label-smoothing\"` or `\"forward\"`",
            ),
        ] {
            if t.get(key).is_none() {
                self.missing(t, key, what);
                broken = true;
            }
        }
        RawMethod {
            span: t.span.clone(),
            name: self.string(t, "name", &mut broken),
            learner: self.string(t, "learner", &mut broken),
            loss: self.string(t, "loss", &mut broken),
            q: self.float(t, "q", &mut broken),
            positive: self.string(t, "positive", &mut broken),
            estimator: self.string(t, "estimator", &mut broken),
            estimator_params: self.params(t, "estimator_params", &mut broken),
            lambda_neg: self.float(t, "lambda_neg", &mut broken),
            alpha: self.float(t, "alpha", &mut broken),
            selection: self.string(t, "selection", &mut broken),
            negative: self.string(t, "negative", &mut broken),
            forget_epochs: self.uint(t, "forget_epochs", &mut broken),
            labels: self.string(t, "labels", &mut broken),
            beta: self.float(t, "beta", &mut broken),
            clip: self.float(t, "clip", &mut broken),
            mode: self.string(t, "mode", &mut broken),
            smoothing: self.float(t, "smoothing", &mut broken),
            transition: self.string(t, "transition", &mut broken),
            anchor_epochs: self.uint(t, "anchor_epochs", &mut broken),
            params: self.params(t, "params", &mut broken),
            broken,
        }
    }

    fn evaluation(&mut self, t: &Table<'_>) -> RawEvaluation {
        self.unknown(t, &["episodes", "seed", "policy", "metric"]);
        // A mistyped key (reported) is read as its default.
        let mut other = false;
        let episodes = self
            .uint(t, "episodes", &mut other)
            .unwrap_or_else(|| Spanned::new(0..0, DEFAULT_EPISODES));
        let seed = self
            .uint(t, "seed", &mut other)
            .map_or(DEFAULT_EVAL_SEED, |s| s.into_inner());
        let policy = self
            .string(t, "policy", &mut other)
            .and_then(|p| {
                let parsed = usn_core::eval::EvalPolicy::deserialize(
                    p.get_ref().as_str().into_deserializer(),
                );
                parsed
                    .map_err(|e: serde::de::value::Error| {
                        self.v.at(&p.span(), "evaluation.policy", e.to_string())
                    })
                    .ok()
            })
            .unwrap_or_default();
        RawEvaluation {
            episodes,
            seed,
            policy,
            metric: self.string(t, "metric", &mut other),
        }
    }

    fn study(&mut self, t: &Table<'_>) -> RawStudy {
        self.unknown(t, &["method", "estimators", "batch_size"]);
        let mut broken = false;
        RawStudy {
            method: self.string(t, "method", &mut broken),
            estimators: self.array(
                t,
                "estimators",
                "an array of strings",
                &mut broken,
                |r, s, k, v| r.string_value(s, k, v),
            ),
            batch_size: self.uint(t, "batch_size", &mut broken),
        }
    }
}
