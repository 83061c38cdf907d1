//! `usn`: run, validate and list.
//!
//! - `usn run recipe.toml` — run every trial of a recipe not yet recorded, then print and write
//!   the summary table;
//! - `usn run recipe.toml --shard K/N` (or `--shards N` under Slurm / Kubernetes) — one shard
//!   of a sweep; `usn prepare recipe.toml` collects its demonstrations (and trains its expert)
//!   once beforehand, and `usn merge OUT DIR…` combines the shards' results;
//! - `usn validate recipe.toml` — check a recipe without running it;
//! - `usn study recipe.toml` — the correlation study of the uncertainty estimators;
//! - `usn report <output dir>` — rebuild the tables and figures from `trials.jsonl`;
//! - `usn noise new NAME` / `usn noise inspect X.wasm` — write and check a WebAssembly noise plugin;
//! - `usn demos export recipe.toml --noise N --epsilon E --seed S --dataset-id ID` — a recipe's
//!   demonstrations with clean and noisy labels as a Minari dataset (`--features gym`);
//! - `usn list` — everything registered, with a one-line summary.

use anyhow::Context;
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;
use usn_experiment::recipe::{Recipe, RecipeError};
use usn_experiment::runner::shard::Shard;
use usn_experiment::runner::{self, RunOptions};

#[derive(Parser)]
#[command(
    name = "usn",
    version,
    about = "Imitation learning from demonstrations with noisy action labels (USN)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a recipe (resumes: trials already in <output>/trials.jsonl are skipped).
    Run {
        /// The recipe file.
        recipe: PathBuf,
        /// Worker threads, 1 to 1024 (default: the recipe's `threads`, else every core).
        #[arg(long, value_parser = threads)]
        threads: Option<usize>,
        /// Run at most this many of the missing trials, then stop.
        #[arg(long)]
        max_trials: Option<usize>,
        /// Hide the progress bar.
        #[arg(long)]
        no_progress: bool,
        /// Run only shard K of N (shards numbered 1..=N; a trial's shard follows from its
        /// stable key). Output: <output>/shards/shard-K-of-N unless --output is given.
        #[arg(long, value_parser = shard, conflicts_with = "shards", value_name = "K/N")]
        shard: Option<Shard>,
        /// Run this process's shard of N, read from the scheduler: $JOB_COMPLETION_INDEX
        /// (Kubernetes Indexed Job, 0-based) or $SLURM_ARRAY_TASK_ID (Slurm job array, offset
        /// by $SLURM_ARRAY_TASK_MIN).
        #[arg(long, value_name = "N")]
        shards: Option<usize>,
        /// Write the results here instead of the recipe's `experiment.output`.
        #[arg(long)]
        output: Option<PathBuf>,
    },
    /// Collect a recipe's demonstrations (training its expert if it must) into its cache_dir,
    /// once, before the shards of a sweep start (they then only read the cache).
    Prepare {
        /// The recipe file.
        recipe: PathBuf,
    },
    /// Merge the output folders of a recipe's shards (or of any runs of it) into OUT and
    /// report it: identical records of a trial are kept once, conflicting ones are refused,
    /// missing trials are listed (and make the exit status 1 unless --allow-missing).
    Merge {
        /// The merged output folder (its own trials.jsonl, if any, is merged too).
        out: PathBuf,
        /// The folders to merge (e.g. runs/x/shards/*).
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// The recipe whose trials are merged (default: the first folder's recipe.toml).
        #[arg(long)]
        recipe: Option<PathBuf>,
        /// Succeed even when trials are missing (the report shows those finished).
        #[arg(long)]
        allow_missing: bool,
    },
    /// Check a recipe (keys, types, names, ranges) without running anything.
    Validate {
        /// The recipe file.
        recipe: PathBuf,
    },
    /// Run the correlation study of a recipe's `[study]` section (method §8).
    Study {
        /// The recipe file.
        recipe: PathBuf,
    },
    /// Rebuild summary.md, summary.csv and the figures of an output folder from its
    /// trials.jsonl alone (no training).
    Report {
        /// The output folder of a run.
        dir: PathBuf,
        /// Report the trials of this recipe (default: the folder's own `recipe.toml`, as the
        /// run saved it); records of other trials are listed and left out.
        #[arg(long)]
        recipe: Option<PathBuf>,
    },
    /// Noise-model plugins (WebAssembly): scaffold one, or inspect a built one.
    Noise {
        #[command(subcommand)]
        command: NoiseCommand,
    },
    /// Demonstrations: export a recipe's as a Minari dataset.
    Demos {
        #[command(subcommand)]
        command: DemosCommand,
    },
    /// List every registered environment, expert, noise model, estimator, loss, learner and
    /// dataset.
    List,
}

#[derive(Subcommand)]
enum DemosCommand {
    /// Write a recipe's demonstrations (collected, or read from its dataset) as a Minari
    /// dataset: `actions` are the clean labels, `infos["noisy_actions"]` the noisy labels of
    /// one noise setting, exactly as the recipe's trial with that noise, ε and seed corrupts
    /// them (needs --features gym).
    Export(usn::demos_export::ExportArgs),
}

#[derive(Subcommand)]
enum NoiseCommand {
    /// Create a plugin crate `<name>/` (Cargo.toml, src/lib.rs, README.md).
    New {
        /// The crate's name.
        name: String,
        /// Where to create it.
        #[arg(long, default_value = ".")]
        dir: PathBuf,
    },
    /// Load a plugin, check its ABI, run it on synthetic data and print its realised flip rate
    /// and empirical transition matrix.
    Inspect {
        /// The `.wasm` (or `.wat`) file.
        plugin: PathBuf,
        /// Number of actions |A|.
        #[arg(long, default_value_t = 4)]
        actions: usize,
        /// State dimension |S|.
        #[arg(long, default_value_t = 8)]
        state_dim: usize,
        /// Noise rate ε.
        #[arg(long, default_value_t = 0.3)]
        epsilon: f64,
        /// Number of synthetic samples.
        #[arg(long, default_value_t = 20_000)]
        samples: usize,
        /// Seed of the data and of the noise instance.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// The plugin's params, as JSON.
        #[arg(long, default_value = "{}")]
        params: String,
    },
}

/// `--threads`: checked as a recipe's `threads` is, with the same words.
fn threads(text: &str) -> Result<usize, String> {
    let n: u64 = text
        .parse()
        .map_err(|_| format!("expected a number of threads, got `{text}`"))?;
    usn_experiment::recipe::limits::check_threads(n)
}

/// `--shard K/N`.
fn shard(text: &str) -> Result<Shard, String> {
    Shard::parse(text)
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            match e.downcast_ref::<RecipeError>() {
                Some(re) => eprint!("error: {re}"),
                None => eprintln!("error: {e:#}"),
            }
            ExitCode::FAILURE
        }
    }
}

/// Print to stdout; a closed pipe (`usn report dir | head`) is not an error.
fn out(text: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stdout().lock(), "{text}");
}

fn run(cli: Cli) -> anyhow::Result<()> {
    let registry = usn::registry();
    match cli.command {
        Command::Validate { recipe } => {
            let r = Recipe::load(&recipe, &registry)?;
            println!(
                "{}: ok — {} trials ({} noise settings × {} methods × {} seeds), output {}",
                recipe.display(),
                r.trial_count(),
                r.noise.iter().map(|n| n.rates.len()).sum::<usize>(),
                r.methods.len(),
                r.seeds.len(),
                r.output.display()
            );
        }
        Command::Run {
            recipe,
            threads,
            max_trials,
            no_progress,
            shard,
            shards,
            output,
        } => {
            let mut r = Recipe::load(&recipe, &registry)?;
            let shard = match shards {
                Some(n) => Some(
                    Shard::from_env(n, |v| std::env::var(v).ok()).map_err(anyhow::Error::msg)?,
                ),
                None => shard,
            };
            match (output, shard) {
                (Some(o), _) => r.output = o,
                (None, Some(s)) => r.output = r.output.join("shards").join(s.dir_name()),
                (None, None) => {}
            }
            let start = std::time::Instant::now();
            // Every finished trial is already on disk (trials.jsonl is synced per trial), so an
            // interrupted run only has to say so; a line being written is dropped on resume.
            let (journal, command) = (
                r.output.join("trials.jsonl"),
                std::env::args().collect::<Vec<_>>().join(" "),
            );
            ctrlc::set_handler(move || {
                eprintln!(
                    "\ninterrupted: every finished trial is kept in {}; run `{command}` again to \
                     resume with the missing ones",
                    journal.display()
                );
                std::process::exit(130);
            })
            .context("installing the interrupt handler")?;
            let opts = RunOptions {
                threads,
                max_trials,
                progress: !no_progress,
                shard,
            };
            let report =
                runner::run(&r, &opts).with_context(|| format!("running {}", recipe.display()))?;
            out(&report.summary);
            if let Some(s) = shard {
                eprintln!(
                    "shard {s}: {} of the recipe's {} trials",
                    report.trials,
                    r.trial_count()
                );
                if !report.demos_cached {
                    eprintln!(
                        "note: this shard collected the demonstrations itself; run `usn prepare \
                         {}` once before starting the shards so that they only read {}",
                        recipe.display(),
                        r.cache_dir.display()
                    );
                }
            }
            eprintln!(
                "{} trials run ({} failed), {} already recorded, {} left; demonstrations {}; {:.1} s. Results in {}",
                report.executed,
                report.failed,
                report.skipped,
                report.remaining,
                match (report.demos_cached, r.dataset().is_some()) {
                    (true, _) => "from the cache",
                    (false, true) => "read from the dataset",
                    (false, false) => "collected",
                },
                start.elapsed().as_secs_f64(),
                report.output.display()
            );
            if report.failed > 0 {
                use usn_experiment::report::table::count as plural;
                eprintln!(
                    "{} failed, with {}:",
                    plural(report.failed, "trial"),
                    plural(report.errors.len(), "distinct error")
                );
                for (e, n) in &report.errors {
                    eprintln!(
                        "  {}: {}",
                        plural(*n, "trial"),
                        usn_core::text::printable(e)
                    );
                }
                anyhow::bail!(
                    "{} failed (recorded in {}/trials.jsonl, listed in its summary.md). A trial's \
                     result is deterministic: re-running retries them, and repeats these errors \
                     unless what caused them (a plugin, its params, the recipe, a full disk) has \
                     changed",
                    plural(report.failed, "trial"),
                    report.output.display()
                );
            }
        }
        Command::Prepare { recipe } => {
            let r = Recipe::load(&recipe, &registry)?;
            let start = std::time::Instant::now();
            let (demos, origin, dir) = runner::demonstrations_at(&r)
                .with_context(|| format!("preparing {}", recipe.display()))?;
            let from = match &demos.meta.source {
                Some(source) => source.clone(),
                None => format!("expert `{}`", demos.meta.expert_id),
            };
            println!(
                "{}: {} demonstration steps of {from} {} {} ({:.1} s); shards of this \
                 recipe now only read them",
                recipe.display(),
                demos.meta.steps,
                match (origin, r.dataset().is_some()) {
                    (usn_core::demos::cache::DemosOrigin::Cached, _) => "already in",
                    (usn_core::demos::cache::DemosOrigin::Collected, true) => "read into",
                    (usn_core::demos::cache::DemosOrigin::Collected, false) => "collected into",
                },
                dir.display(),
                start.elapsed().as_secs_f64()
            );
        }
        Command::Merge {
            out: dest,
            dirs,
            recipe,
            allow_missing,
        } => {
            let path = recipe.unwrap_or_else(|| dirs[0].join("recipe.toml"));
            let r = Recipe::load(&path, &registry)
                .context("reading the recipe to merge by (pass --recipe)")?;
            let m = runner::merge::merge(&dest, &dirs, &r)
                .with_context(|| format!("merging into {}", dest.display()))?;
            out(&m.summary);
            for (dir, n) in &m.sources {
                eprintln!(
                    "read {n} records from {}",
                    dir.join("trials.jsonl").display()
                );
            }
            if m.foreign > 0 {
                eprintln!(
                    "note: {} record(s) are not trials of {} and were left out",
                    m.foreign,
                    path.display()
                );
            }
            eprintln!(
                "merged {} of the recipe's {} trials ({} repeated record(s) dropped) into {}",
                m.merged,
                m.trials,
                m.duplicates,
                dest.display()
            );
            if !m.missing.is_empty() {
                eprintln!("{} trial(s) missing:", m.missing.len());
                for t in m.missing.iter().take(20) {
                    eprintln!(
                        "  {} ε={} {} seed {}{}{}",
                        t.noise,
                        t.epsilon,
                        t.method,
                        t.seed,
                        t.shard.map(|s| format!(" (shard {s})")).unwrap_or_default(),
                        t.error
                            .as_ref()
                            .map(|e| format!(": failed: {e}"))
                            .unwrap_or_default()
                    );
                }
                if m.missing.len() > 20 {
                    eprintln!("  … and {} more", m.missing.len() - 20);
                }
                let shards: std::collections::BTreeSet<String> = m
                    .missing
                    .iter()
                    .filter_map(|t| t.shard.map(|s| s.to_string()))
                    .collect();
                if !shards.is_empty() {
                    eprintln!(
                        "re-run (it resumes) with `usn run {} --shard K/N` for K/N in: {}",
                        path.display(),
                        shards.into_iter().collect::<Vec<_>>().join(", ")
                    );
                }
                if !allow_missing {
                    anyhow::bail!(
                        "{} of {} trials are missing (the report in {} shows the others; \
                         --allow-missing accepts that)",
                        m.missing.len(),
                        m.trials,
                        dest.display()
                    );
                }
            }
        }
        Command::Study { recipe } => {
            let r = Recipe::load(&recipe, &registry)?;
            let start = std::time::Instant::now();
            let result = usn_experiment::study::run(&r)
                .with_context(|| format!("studying {}", recipe.display()))?;
            let dir = usn_experiment::study::write(&r, &result)?;
            out(&usn_experiment::study::markdown(&result));
            eprintln!(
                "{} batches in {:.1} s; wrote {}/study.md, study.csv and figures/",
                result.batches.len(),
                start.elapsed().as_secs_f64(),
                dir.display()
            );
        }
        Command::Report { dir, recipe } => {
            // Exactly the trials of the recipe given, else of the one the run saved.
            let path = recipe.unwrap_or_else(|| dir.join("recipe.toml"));
            let recipe = match Recipe::load(&path, &registry) {
                Ok(r) => Some(r),
                Err(e) => {
                    eprintln!(
                        "warning: {} cannot be read as a recipe, so every record in {} is \
                         reported: {e:#}",
                        path.display(),
                        dir.join("trials.jsonl").display()
                    );
                    None
                }
            };
            let md = runner::report(&dir, recipe.as_ref())
                .with_context(|| format!("reporting {}", dir.display()))?;
            out(&md);
            eprintln!(
                "wrote {0}/summary.md, {0}/summary.csv and {0}/figures/",
                dir.display()
            );
        }
        Command::Demos {
            command: DemosCommand::Export(args),
        } => {
            let e = usn::demos_export::export(&registry, &args).with_context(|| {
                format!("exporting the demonstrations of {}", args.recipe.display())
            })?;
            println!(
                "wrote {} transitions to the Minari dataset `{}` at {} (noisy labels in \
                 infos[\"noisy_actions\"], realised flip rate {:.4})",
                e.steps,
                args.dataset_id,
                e.path.display(),
                e.flip_rate
            );
            if !e.in_recipe {
                eprintln!(
                    "note: ({}, ε = {}, seed {}) is not one of the recipe's trials; the noisy \
                     labels are what such a trial would train on",
                    args.noise, args.epsilon, args.seed
                );
            }
        }
        Command::Noise {
            command: NoiseCommand::New { name, dir },
        } => {
            let made = usn::noise_plugin::scaffold(&dir, &name)?;
            println!("created {0}; build it with: cd {0} && cargo build --release --target wasm32-unknown-unknown", made.display());
        }
        Command::Noise {
            command:
                NoiseCommand::Inspect {
                    plugin,
                    actions,
                    state_dim,
                    epsilon,
                    samples,
                    seed,
                    params,
                },
        } => {
            let o = usn::noise_plugin::Inspect {
                path: plugin,
                actions,
                state_dim,
                epsilon,
                samples,
                seed,
                params,
            };
            out(&usn::noise_plugin::inspect(&o)?);
        }
        Command::List => {
            let mut last = None;
            for (cat, name, summary) in registry.listing() {
                if last != Some(cat) {
                    println!("{}{cat}:", if last.is_some() { "\n" } else { "" });
                    last = Some(cat);
                }
                println!("  {name:<18} {summary}");
            }
            println!("\nlosses:");
            for kind in usn_core::loss::LossKind::ALL {
                println!("  {:<18} {}", kind.name(), kind.summary());
            }
        }
    }
    Ok(())
}
