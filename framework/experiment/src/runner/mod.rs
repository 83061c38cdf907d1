//! The runner: expands a recipe into trials (noise × ε × method × seed), runs the missing
//! ones in parallel, appends each finished trial to `<output>/trials.jsonl`, and writes
//! `summary.md` and `summary.csv`. Re-running a recipe skips every trial already recorded.
//!
//! Determinism: each trial's generators derive from the master seed and its coordinates, and
//! each trial runs on a one-thread pool (so the tensor backend never splits a matrix product
//! differently), hence a parallel run gives bit-identical numbers to a serial one.

pub mod journal;
pub mod log_progress;
pub mod merge;
pub mod shard;
pub mod trial;

use crate::files::{write_atomic, DirLock};
use crate::recipe::{DemoSource, Recipe};
use crate::record::{Status, TrialRecord};
use crate::report::ResultSet;
use anyhow::Context;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use journal::Journal;
use std::collections::BTreeSet;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use usn_core::demos::DemoMeta;
use usn_core::demos::{cache, Demonstrations};

/// How to run a recipe.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Worker threads; overrides the recipe's `threads` (None: the recipe's, else all cores).
    pub threads: Option<usize>,
    /// Run at most this many of the missing trials, then stop (the rest stay missing).
    pub max_trials: Option<usize>,
    /// Show a progress bar on the terminal.
    pub progress: bool,
    /// Run only this shard of the recipe's trials (`--shard K/N`; see [`shard`]).
    pub shard: Option<shard::Shard>,
}

/// What a run did.
#[derive(Debug, Clone)]
pub struct RunReport {
    /// Trials run now.
    pub executed: usize,
    /// Trials found already recorded.
    pub skipped: usize,
    /// Trials run now that failed.
    pub failed: usize,
    /// The distinct errors of the trials run now that failed, with their counts.
    pub errors: Vec<(String, usize)>,
    /// Trials still missing (not run because of `max_trials`).
    pub remaining: usize,
    /// Whether the demonstrations came from the cache.
    pub demos_cached: bool,
    /// The trials of this run: the recipe's, or its shard's.
    pub trials: usize,
    /// The Markdown summary.
    pub summary: String,
    /// The output directory.
    pub output: PathBuf,
}

/// Shows a running trial's progress (epochs, updates) on the progress bar's message line.
struct TrialProgress<'a> {
    bar: &'a ProgressBar,
    label: String,
}

impl usn_core::learner::Progress for TrialProgress<'_> {
    fn update(&self, done: u64, total: u64) {
        self.bar
            .set_message(format!("{}: training {done}/{total}", self.label));
    }
}

/// Load (or collect and cache) the recipe's demonstrations. The expert is built only on a
/// cache miss (building it may train it, e.g. `dqn`); a dataset is read only on a miss.
pub fn demonstrations(recipe: &Recipe) -> anyhow::Result<(Demonstrations, cache::DemosOrigin)> {
    let (demos, source, _) = demonstrations_at(recipe)?;
    Ok((demos, source))
}

/// [`demonstrations`], and the cache entry they are stored in (what `usn prepare` does: the
/// expert trained and the demonstrations collected once, so that shards only read them).
pub fn demonstrations_at(
    recipe: &Recipe,
) -> anyhow::Result<(Demonstrations, cache::DemosOrigin, PathBuf)> {
    // A learned expert trains in the recipe's arithmetic (its cache key and the
    // demonstrations' description say which), so portable recipes are CPU-independent from
    // the expert on.
    usn_core::nn::with_arithmetic(recipe.arithmetic, || demonstrations_in_mode(recipe))
}

fn demonstrations_in_mode(
    recipe: &Recipe,
) -> anyhow::Result<(Demonstrations, cache::DemosOrigin, PathBuf)> {
    let description = recipe.demos_description();
    match &recipe.demos {
        DemoSource::Expert {
            expert,
            budget,
            seed,
        } => cache::load_or_collect(&recipe.cache_dir, &description, || {
            let mut env = recipe.env()?.build()?;
            let mut policy = recipe.build_expert()?;
            Demonstrations::collect(env.as_mut(), policy.as_mut(), &expert.kind, *budget, *seed)
        }),
        DemoSource::Dataset(d) => {
            // Remember the files' hashes validation computed (it writes nothing), so that the
            // next validation need not read the files again.
            d.fingerprint.remember();
            cache::load_or_collect(&recipe.cache_dir, &description, || {
                let mut demos = d
                    .plugin
                    .load(&d.params, &recipe.dataset_context(d))
                    .with_context(|| format!("reading dataset `{}` ({})", d.name, d.info.source))?;
                d.info.check_loaded(&demos).with_context(|| {
                    format!("dataset `{}` ({}) cannot be used", d.name, d.info.source)
                })?;
                demos.meta.source = Some(format!("dataset `{}`: {}", d.name, d.info.source));
                Ok(demos)
            })
        }
    }
}

/// The largest `demonstrations.json` read from an output folder.
const MAX_DEMOS_JSON_BYTES: u64 = usn_core::demos::MAX_META_BYTES;

/// Read an output folder's `demonstrations.json` (a regular file of bounded size, with usn's
/// fields): its text and what it says.
pub(crate) fn read_demos_meta(path: &std::path::Path) -> anyhow::Result<(String, DemoMeta)> {
    let text = usn_core::files::read_text_bounded(
        path,
        MAX_DEMOS_JSON_BYTES,
        "a run's demonstrations.json",
    )?;
    let meta = serde_json::from_str(&text)
        .with_context(|| format!("{}: not usn's demonstrations.json", path.display()))?;
    Ok((text, meta))
}

/// The report's title and context line. The names in it come from files (a dataset's
/// `meta.json`): they are written escaped ([`usn_core::text`]), so that they can neither drive
/// a terminal nor start a heading of their own in `summary.md`.
pub fn header(name: &str, demos: &DemoMeta, metric: &str, eval_episodes: usize) -> String {
    use usn_core::text::{markdown_inline, printable};
    let name = printable(name);
    let expert = demos
        .expert_return_mean
        .map(|m| format!(", return {m:.1}"))
        .unwrap_or_default();
    let what = if metric == usn_core::learner::RETURN {
        format!("a policy's mean return over {eval_episodes} evaluation episodes")
    } else {
        format!("each trial's `{metric}`")
    };
    let from = match &demos.source {
        Some(source) => format!(
            "{} demonstration steps from {}{}",
            demos.steps,
            printable(source),
            demos
                .expert_return_mean
                .map(|m| format!("; mean return of its episodes {m:.1}"))
                .unwrap_or_default()
        ),
        None => format!(
            "Environment `{}`, {} demonstration steps from expert `{}`{expert}",
            markdown_inline(&demos.env_id),
            demos.steps,
            markdown_inline(&demos.expert_id)
        ),
    };
    format!(
        "# {name}\n\n{from}. Each cell: mean ± std over seeds (n = seeds finished) of {what}.\n\n"
    )
}

/// Rebuild the report of an output folder from its `trials.jsonl` (and its
/// `demonstrations.json` for the context line, when present). No training. With `recipe`
/// (usually the folder's own `recipe.toml`), exactly that recipe's trials are reported and
/// every other record (an older configuration, a line pasted from elsewhere) is listed as
/// skipped; without, every record is.
pub fn report(out: &std::path::Path, recipe: Option<&Recipe>) -> anyhow::Result<String> {
    let journal_path = out.join("trials.jsonl");
    let mut records = journal::read(&journal_path)?;
    if let Some(recipe) = recipe {
        let trials = trial::expand(recipe);
        let keys: BTreeSet<&str> = trials.iter().map(|t| t.key.as_str()).collect();
        let (mine, others): (Vec<TrialRecord>, Vec<TrialRecord>) = records
            .into_iter()
            .partition(|r| keys.contains(r.key.as_str()));
        if !others.is_empty() {
            eprintln!(
                "note: {}: {} record(s) are not trials of {} and are left out of the report:",
                journal_path.display(),
                others.len(),
                recipe.file.display()
            );
            for r in others.iter().take(10) {
                eprintln!(
                    "  {}",
                    usn_core::text::printable(&format!(
                        "{} ε={} {} seed {} (key {})",
                        r.noise, r.epsilon, r.method, r.seed, r.key
                    ))
                );
            }
            if others.len() > 10 {
                eprintln!("  … and {} more", others.len() - 10);
            }
        }
        records = mine;
        trial::restamp(recipe, &trials, &mut records);
    }
    anyhow::ensure!(
        !records.is_empty(),
        "{}: no trial records{}",
        journal_path.display(),
        if recipe.is_some() {
            " of this recipe"
        } else {
            ""
        }
    );
    let mut results = ResultSet::from_records(&records);
    results.master_seed = recipe.map(|r| r.master_seed);
    let header = match read_demos_meta(&out.join("demonstrations.json")).ok() {
        Some((_, meta)) => header(
            &results.title,
            &meta,
            &results.metric,
            records.iter().map(|r| r.returns.len()).max().unwrap_or(0),
        ),
        None => format!("# {}\n\n", results.title),
    };
    crate::report::write(out, &results, &header)
}

/// Run `recipe`: every trial (of `opts.shard`, when set) not yet in `<output>/trials.jsonl`.
/// A sharded run also writes `<output>/shard.json` (`{"index": K, "count": N}`), which
/// `usn merge` reads to say which shard to re-run for a missing trial.
pub fn run(recipe: &Recipe, opts: &RunOptions) -> anyhow::Result<RunReport> {
    let out = &crate::files::without_missing_parents(&recipe.output);
    let all = trial::expand(recipe);
    let trials: Vec<trial::Trial> = match opts.shard {
        None => all.clone(),
        Some(s) => {
            anyhow::ensure!(
                s.count <= all.len(),
                "--shard {s}: {} has {} trials, so it can be split into at most {} shards \
                 (N = {} would leave shards without trials)",
                recipe.file.display(),
                all.len(),
                all.len(),
                s.count
            );
            s.select(&all).into_iter().cloned().collect()
        }
    };
    crate::files::create_output_dir(out)?;
    // One run per output folder: a second one fails here, before it writes anything.
    let _lock = DirLock::acquire(out)?;
    let (journal, mut records) = Journal::open(&out.join("trials.jsonl"))?;
    // A shard's folder holds its own trials only.
    let foreign = match opts.shard {
        None => 0,
        Some(_) => {
            let mine: BTreeSet<&str> = trials.iter().map(|t| t.key.as_str()).collect();
            let recipe_keys: BTreeSet<&str> = all.iter().map(|t| t.key.as_str()).collect();
            records
                .iter()
                .filter(|r| recipe_keys.contains(r.key.as_str()) && !mine.contains(r.key.as_str()))
                .count()
        }
    };
    shard::check_output(out, opts.shard, foreign)?;
    recipe.save_copy(out)?;
    if let Some(s) = opts.shard {
        write_atomic(
            &out.join(merge::SHARD_FILE),
            serde_json::to_string(&s)? + "\n",
        )?;
    }
    let (demos, source) = demonstrations(recipe)?;
    write_atomic(
        &out.join("demonstrations.json"),
        serde_json::to_string_pretty(&demos.meta)? + "\n",
    )?;

    let done: BTreeSet<String> = records
        .iter()
        .filter(|r| r.status == Status::Ok)
        .map(|r| r.key.clone())
        .collect();
    let missing: Vec<&trial::Trial> = trials.iter().filter(|t| !done.contains(&t.key)).collect();
    let skipped = trials.len() - missing.len();
    let todo = &missing[..opts.max_trials.unwrap_or(usize::MAX).min(missing.len())];

    let bar = if opts.progress {
        ProgressBar::new(todo.len() as u64)
    } else {
        ProgressBar::with_draw_target(Some(todo.len() as u64), ProgressDrawTarget::hidden())
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} trials (eta {eta}) {msg}",
        )
        .expect("valid template"),
    );
    // Standard error not a terminal (a cluster job's log): plain lines instead of the bar.
    let log = (opts.progress && !std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .then(|| Mutex::new(log_progress::LogProgress::new(todo.len())));
    let say = |line: String| {
        if log.is_some() {
            eprintln!("{line}");
        } else {
            bar.println(line);
        }
    };
    let started = std::time::Instant::now();
    if skipped > 0 {
        say(format!(
            "resuming: {skipped} of {} trials already in {}",
            trials.len(),
            out.join("trials.jsonl").display()
        ));
    }
    let threads = match opts.threads.or(recipe.threads).unwrap_or(0) {
        0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
        n => n,
    };
    let journal = Mutex::new(journal);
    let finished = Mutex::new(Vec::new());
    let write_error = Mutex::new(None);
    let next = AtomicUsize::new(0);
    // `threads` plain worker threads take the trials in order. Each runs its trials inside a
    // one-thread rayon pool of its own, so whatever a trial parallelises internally stays on
    // its thread and results do not depend on the thread count. (Installing such pools from
    // the workers of a rayon pool would not do: a rayon worker waiting on another pool keeps
    // taking work from its own, so every trial would start at once.)
    std::thread::scope(|scope| {
        for _ in 0..threads.min(todo.len()) {
            scope.spawn(|| {
                let one = rayon::ThreadPoolBuilder::new()
                    .num_threads(1)
                    .build()
                    .expect("a one-thread pool");
                while let Some(t) = todo.get(next.fetch_add(1, Ordering::Relaxed)) {
                    // A trial that cannot be recorded (a full disk) is not worth running.
                    if write_error.lock().expect("lock").is_some() {
                        break;
                    }
                    let progress = TrialProgress {
                        bar: &bar,
                        label: format!(
                            "{} ε={} {} seed {}",
                            recipe.noise[t.noise].label,
                            t.epsilon,
                            recipe.methods[t.method].name,
                            t.seed
                        ),
                    };
                    let record = one.install(|| trial::run(recipe, &demos, t, &progress));
                    if let Err(e) = journal.lock().expect("journal lock").append(&record) {
                        write_error.lock().expect("lock").get_or_insert(e);
                    }
                    if let Some(score) = record.score {
                        bar.set_message(format!(
                            "{}: {} {score:.3}",
                            progress.label, record.metric
                        ));
                    }
                    if let Some(err) = &record.error {
                        say(format!(
                            "trial {} ε={} {} seed {} failed: {}",
                            record.noise,
                            record.epsilon,
                            record.method,
                            record.seed,
                            usn_core::text::printable(err)
                        ));
                    }
                    bar.inc(1);
                    if let Some(log) = &log {
                        let line = log
                            .lock()
                            .expect("lock")
                            .finished(record.status == Status::Failed, started.elapsed());
                        if let Some(line) = line {
                            eprintln!("{line}");
                        }
                    }
                    finished.lock().expect("lock").push(record);
                }
            });
        }
    });
    bar.finish_and_clear();
    if let Some(e) = write_error.into_inner().expect("lock") {
        return Err(e);
    }
    let finished: Vec<TrialRecord> = finished.into_inner().expect("lock");
    let failed = finished
        .iter()
        .filter(|r| r.status == Status::Failed)
        .count();
    let executed = finished.len();
    let errors = crate::report::distinct_errors(&finished);
    records.extend(finished);

    // Only this recipe's trials: an output folder reused by an edited recipe keeps old lines.
    let keys: BTreeSet<&str> = trials.iter().map(|t| t.key.as_str()).collect();
    records.retain(|r| keys.contains(r.key.as_str()));
    trial::restamp(recipe, &trials, &mut records);
    let mut results = ResultSet::from_records(&records);
    results.master_seed = Some(recipe.master_seed);
    let md = crate::report::write(
        out,
        &results,
        &header(
            &recipe.name,
            &demos.meta,
            &recipe.metric,
            recipe.eval_seeds.len(),
        ),
    )?;
    Ok(RunReport {
        executed,
        skipped,
        failed,
        errors,
        remaining: missing.len() - todo.len(),
        demos_cached: source == cache::DemosOrigin::Cached,
        trials: trials.len(),
        summary: md,
        output: out.clone(),
    })
}
