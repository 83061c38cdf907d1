//! `usn`: run, validate and list.
//!
//! - `usn run recipe.toml` — run every trial of a recipe not yet recorded, then print and write
//!   the summary table;
//! - `usn validate recipe.toml` — check a recipe without running it;
//! - `usn report <output dir>` — rebuild the tables and figures from `trials.jsonl`;
//! - `usn list` — everything registered, with a one-line summary.

use anyhow::Context;
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;
use usn_framework::recipe::{Recipe, RecipeError};
use usn_framework::runner::{self, RunOptions};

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
        /// Worker threads (default: the recipe's `threads`, else every core).
        #[arg(long)]
        threads: Option<usize>,
        /// Run at most this many of the missing trials, then stop.
        #[arg(long)]
        max_trials: Option<usize>,
        /// Hide the progress bar.
        #[arg(long)]
        no_progress: bool,
    },
    /// Check a recipe (keys, types, names, ranges) without running anything.
    Validate {
        /// The recipe file.
        recipe: PathBuf,
    },
    /// Rebuild summary.md, summary.csv and the figures of an output folder from its
    /// trials.jsonl alone (no training).
    Report {
        /// The output folder of a run.
        dir: PathBuf,
    },
    /// List every registered environment, expert, noise model, estimator, loss and learner.
    List,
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
        } => {
            let r = Recipe::load(&recipe, &registry)?;
            let start = std::time::Instant::now();
            let opts = RunOptions {
                threads,
                max_trials,
                progress: !no_progress,
            };
            let report =
                runner::run(&r, &opts).with_context(|| format!("running {}", recipe.display()))?;
            out(&report.summary);
            eprintln!(
                "{} trials run ({} failed), {} already recorded, {} left; demonstrations {}; {:.1} s. Results in {}",
                report.executed,
                report.failed,
                report.skipped,
                report.remaining,
                if report.demos_cached { "from the cache" } else { "collected" },
                start.elapsed().as_secs_f64(),
                report.output.display()
            );
            if report.failed > 0 {
                anyhow::bail!(
                    "{} trials failed (recorded in {}/trials.jsonl; re-run to retry them)",
                    report.failed,
                    report.output.display()
                );
            }
        }
        Command::Report { dir } => {
            let md = runner::report(&dir).with_context(|| format!("reporting {}", dir.display()))?;
            out(&md);
            eprintln!("wrote {0}/summary.md, {0}/summary.csv and {0}/figures/", dir.display());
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
            println!("  {:<18} softmax cross-entropy (SPEC §5)", "ce");
            println!(
                "  {:<18} generalised cross-entropy (1 − p_a^q)/q, q = 0.7 (SPEC §5)",
                "gce"
            );
            println!("  {:<18} USN: positive loss + soft negative learning on the B·(1−U) largest losses (SPEC §4)", "usn");
        }
    }
    Ok(())
}
