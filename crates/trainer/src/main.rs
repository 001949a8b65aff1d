//! `trainer`: train and evaluate one configuration, or the runs of a sweep.
//!
//! ```text
//! trainer [--config FILE] [--out DIR] [--seed N] [--set KEY=VALUE]... [--dry-run] [--force]
//!         [--extend-from DIR] [--threads T]
//! trainer sweep --config FILE (--list | --status | --index N | --jobs J | --shard I/N) [--out DIR] [--force]
//!         [--extend-from DIR]
//! trainer evaluate RUNS_DIR --draws E [--threads T]
//! ```
//! With no arguments it trains the embedded default (`configs/smoke.toml`, compiled in) into
//! `results/smoke/`; every other run and sweep goes to `results/runs/` unless `--out` says otherwise.
//!
//! Exit codes (docs/running.md, "Exit codes"): 0 finished, 1 an error, 2 a usage error, 3 a sweep worker
//! whose parent is gone, 4 the run is busy in another process, 5 stopped by SIGTERM or SIGUSR1
//! after writing a checkpoint.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use clap::{Args, CommandFactory, Parser, Subcommand};
use experiment::{apply_override, load_table, parse_table, RunConfig, SweepSpec};
use trainer::preemption::{self, EXIT_INTERRUPTED};
use trainer::redraw;
use trainer::run::{run, ProgressMode, RunOptions, RunOutcome};
use trainer::sweep::{self, Shard, EXIT_BUSY};
use trainer::TrainError;

/// The embedded default config, run when `--config` is not given.
const EMBEDDED_CONFIG: &str = include_str!("../../../configs/smoke.toml");
const EMBEDDED_ORIGIN: &str = "the embedded default config (configs/smoke.toml)";
/// Where run directories go without `--out`.
const DEFAULT_OUT: &str = "results/runs";
/// Where the embedded default's run goes without `--out`: a folder of its own, because its table
/// cell (bilateral_cc, δ = 5, λ = 1e-3, k = 0.1, seed 0) is that of `configs/bilateral_cc.toml`,
/// and `analysis table` refuses two runs in one cell.
const EMBEDDED_OUT: &str = "results/smoke";

#[derive(Parser, Debug)]
#[command(
    name = "trainer",
    version,
    about = "Train and evaluate bilateral and monolithic motor controllers (docs/protocol.md).",
    args_conflicts_with_subcommands = true
)]
struct Cli {
    #[command(flatten)]
    run: RunArgs,
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Args, Debug)]
struct RunArgs {
    /// The run's TOML config (default: the embedded smoke config).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Override the config's seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Override a config key (repeatable), e.g. `--set noise_k=0.2 --set truncate=all`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Validate and print the resolved config and the parameter count; write nothing.
    #[arg(long)]
    dry_run: bool,
    #[command(flatten)]
    start: StartArgs,
    #[command(flatten)]
    threads: Threads,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run or list the runs of a sweep file (configs/sweeps/*.toml).
    Sweep(SweepArgs),
    /// Re-evaluate every finished run under RUNS_DIR from its best.safetensors under E extra
    /// evaluation draws (no training): writes evaluation_draws.parquet beside each metrics.parquet.
    Evaluate(EvaluateArgs),
    /// The channel analyses (docs/channel.md) of every finished bilateral_cc run under RUNS_DIR,
    /// from its best.safetensors (no training): DIR/channel.parquet, channel_probe.parquet and
    /// channel.md, with each run's rows kept under DIR/runs/ so a stopped command resumes.
    Channel(ChannelArgs),
}

#[derive(Args, Debug)]
struct ChannelArgs {
    /// The directory holding the run directories (searched recursively for finished runs).
    #[arg(value_name = "RUNS_DIR")]
    runs_dir: PathBuf,
    /// The output directory.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    #[command(flatten)]
    threads: Threads,
}

#[derive(Args, Debug)]
struct EvaluateArgs {
    /// The directory holding the run directories (searched recursively for finished runs).
    #[arg(value_name = "RUNS_DIR")]
    runs_dir: PathBuf,
    /// Extra evaluation draws 1..=E to evaluate (1..=64); draw 0 is the run's own metrics.parquet.
    #[arg(long, value_name = "E")]
    draws: u32,
    #[command(flatten)]
    threads: Threads,
}

#[derive(Args, Debug)]
#[command(group(clap::ArgGroup::new("mode").required(true).args(["list", "status", "index", "jobs", "shard"])))]
struct SweepArgs {
    /// The sweep file.
    #[arg(long, value_name = "FILE")]
    config: PathBuf,
    /// Print one line per run (index, run id, overrides) on stdout.
    #[arg(long)]
    list: bool,
    /// Print one line per run (index, run id, what a start would do with it: finished, resumes
    /// from its checkpoint, not started, …) for the run directories under --out, then a summary
    /// on stderr. Writes nothing.
    #[arg(long)]
    status: bool,
    /// Run the N-th run (0-based, as SLURM_ARRAY_TASK_ID).
    #[arg(long, value_name = "N")]
    index: Option<usize>,
    /// Run every unfinished run on J local single-threaded worker processes.
    #[arg(long, value_name = "J", value_parser = clap::value_parser!(u16).range(1..))]
    jobs: Option<u16>,
    /// Run the runs whose index is I modulo N, one after another in this process.
    #[arg(long, value_name = "I/N")]
    shard: Option<Shard>,
    #[command(flatten)]
    start: StartArgs,
    #[command(flatten)]
    threads: Threads,
}

/// Where runs are written and how an existing one is started (training and sweeps).
#[derive(Args, Debug)]
struct StartArgs {
    /// Directory holding the run directories [default: results/runs; the embedded default config's
    /// run: results/smoke].
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Start runs over even if they exist (finished or not).
    #[arg(long)]
    force: bool,
    /// A directory of run directories holding these runs trained with a lower max_updates: new
    /// runs continue from there (the same results as training them from the start).
    #[arg(long, value_name = "DIR")]
    extend_from: Option<PathBuf>,
}

impl StartArgs {
    /// The directory holding the run directories: `--out`, else [`DEFAULT_OUT`].
    fn out(&self) -> PathBuf {
        self.out.clone().unwrap_or_else(|| DEFAULT_OUT.into())
    }

    /// The options of starting runs, reporting progress as `progress`.
    fn options(&self, progress: ProgressMode) -> RunOptions {
        RunOptions {
            out: self.out(),
            force: self.force,
            progress,
            extend_from: self.extend_from.clone(),
        }
    }
}

/// `--threads T`, the tensor thread count of every command.
#[derive(Args, Debug)]
struct Threads {
    /// CPU threads for tensor ops, per run (results are bit-identical for a given count).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..))]
    threads: u16,
}

impl Threads {
    /// Sets the tensor thread count before candle's thread pool starts.
    fn set(&self) {
        // SAFETY: called first thing in `main`, before any other thread exists.
        unsafe { std::env::set_var("RAYON_NUM_THREADS", self.threads.to_string()) };
    }
}

fn resolve_config(args: &RunArgs) -> Result<RunConfig> {
    let (mut table, origin) = match &args.config {
        Some(path) => (load_table(path)?, path.display().to_string()),
        None => (
            parse_table(EMBEDDED_CONFIG, EMBEDDED_ORIGIN)?,
            EMBEDDED_ORIGIN.to_string(),
        ),
    };
    for text in &args.set {
        apply_override(&mut table, text)?;
    }
    if let Some(seed) = args.seed {
        apply_override(&mut table, &format!("seed={seed}"))?;
    }
    Ok(RunConfig::from_table(&table, &origin)?)
}

fn main_run(mut args: RunArgs) -> Result<ExitCode> {
    let config = resolve_config(&args)?;
    if args.config.is_none() && args.start.out.is_none() {
        args.start.out = Some(EMBEDDED_OUT.into());
    }
    if args.dry_run {
        print!("{}", config.to_toml_string());
        println!("run_id = \"{}\"", config.run_id());
        println!(
            "parameters = {}",
            config.model.parameter_count_with_channel_width(
                controllers::SENSORY_INPUTS,
                config.channel_width
            )
        );
        return Ok(ExitCode::SUCCESS);
    }
    let options = args.start.options(ProgressMode::Auto);
    let dir = args.start.out().join(config.run_id());
    match run(&config, &options)? {
        RunOutcome::AlreadyFinished(status) => {
            eprintln!(
                "{} is already finished ({status}); use --force to run it again",
                dir.display()
            )
        }
        RunOutcome::Finished(status) => eprintln!("{}: {status}", dir.display()),
        // The reporter has said where it stopped.
        RunOutcome::Interrupted { .. } => return Ok(ExitCode::from(EXIT_INTERRUPTED)),
    }
    println!("{}", dir.display());
    Ok(ExitCode::SUCCESS)
}

fn main_sweep(args: SweepArgs) -> Result<ExitCode> {
    let spec = SweepSpec::load(&args.config)?;
    let runs = spec.runs()?;
    if args.list {
        for r in &runs {
            println!("{}", sweep::list_line(r));
        }
        eprintln!("{}: {} runs", args.config.display(), runs.len());
        return Ok(ExitCode::SUCCESS);
    }
    if args.status {
        let mut counts: std::collections::BTreeMap<String, usize> = Default::default();
        for r in &runs {
            let state = sweep::run_state(&args.start.out(), r);
            println!("{}", sweep::status_line(r, &state));
            let kind = match &state {
                sweep::RunState::Finished(_) => "finished".to_string(),
                other => other.to_string(),
            };
            *counts.entry(kind).or_default() += 1;
        }
        let summary: Vec<String> = counts.iter().map(|(k, n)| format!("{n} {k}")).collect();
        eprintln!(
            "{} under {}: {} runs: {}",
            args.config.display(),
            args.start.out().display(),
            runs.len(),
            summary.join(", ")
        );
        return Ok(ExitCode::SUCCESS);
    }
    trainer::run::check_out_dir(&args.start.out())?;
    let options = args.start.options(ProgressMode::Lines);
    if let Some(index) = args.index {
        sweep::exit_with_parent();
        let chosen = sweep::run_at(&spec, index)?;
        let summary = sweep::run_sequentially(std::slice::from_ref(&chosen), &options);
        return Ok(ExitCode::from(summary.exit_code(true)));
    }
    if let Some(shard) = args.shard {
        let mine: Vec<_> = runs
            .into_iter()
            .filter(|r| r.index % shard.count == shard.index)
            .collect();
        eprintln!("shard {}/{}: {} runs", shard.index, shard.count, mine.len());
        let summary = sweep::run_sequentially(&mine, &options);
        eprintln!(
            "shard {}/{} ended: {} failed, {} busy in other processes{}",
            shard.index,
            shard.count,
            summary.failed.len(),
            summary.busy.len(),
            if summary.interrupted && !summary.all_finished {
                "; stopped by a signal"
            } else {
                ""
            }
        );
        return Ok(ExitCode::from(summary.exit_code(false)));
    }
    let Some(jobs) = args.jobs else {
        bail!("one of --list, --status, --index, --jobs, --shard is required");
    };
    let summary = sweep::run_local(&args.config, &spec, &options, jobs.into())
        .with_context(|| format!("sweep {}", args.config.display()))?;
    let counts = sweep::status_counts(&args.start.out(), &runs);
    let described: Vec<String> = counts
        .iter()
        .filter(|(_, n)| *n > 0)
        .map(|(k, n)| format!("{k} {n}"))
        .collect();
    eprintln!(
        "sweep {}: {} run now, {} already finished, {} busy in other processes, {} failed; \
         statuses: {}",
        if summary.interrupted && !summary.all_finished {
            "stopped by a signal"
        } else {
            "finished"
        },
        summary.finished,
        summary.skipped,
        summary.busy.len(),
        summary.failed.len(),
        described.join(", ")
    );
    if !summary.busy.is_empty() {
        eprintln!(
            "busy run indices (trained by another process, not failed): {:?}",
            summary.busy
        );
    }
    if !summary.failed.is_empty() {
        eprintln!("failed run indices: {:?}", summary.failed);
    }
    Ok(ExitCode::from(summary.exit_code()))
}

fn main_evaluate(args: EvaluateArgs) -> Result<ExitCode> {
    let summary = redraw::evaluate_all(&args.runs_dir, args.draws, |line| println!("{line}"))?;
    eprintln!(
        "evaluate {} --draws {}: {} written, {} skipped (already held the draws), {} busy in \
         other processes, {} failed{}",
        args.runs_dir.display(),
        args.draws,
        summary.written,
        summary.skipped,
        summary.busy.len(),
        summary.failed.len(),
        match summary.interrupted {
            Some(signal) => format!("; stopped by {signal} (starting again resumes)"),
            None => String::new(),
        }
    );
    Ok(ExitCode::from(if summary.interrupted.is_some() {
        EXIT_INTERRUPTED
    } else if summary.failed.is_empty() {
        0
    } else {
        1
    }))
}

fn main_channel(args: ChannelArgs) -> Result<ExitCode> {
    trainer::run::check_out_dir(&args.out)?;
    let summary =
        trainer::channel::channel_all(&args.runs_dir, &args.out, |line| println!("{line}"))?;
    match summary.interrupted {
        Some(signal) => {
            eprintln!(
                "channel {}: stopped by {signal} after {} run(s); starting again resumes",
                args.runs_dir.display(),
                summary.analysed + summary.kept
            );
            Ok(ExitCode::from(EXIT_INTERRUPTED))
        }
        None => {
            eprintln!(
                "channel {}: {} run(s) analysed, {} kept from {}, {} without the channel skipped; \
                 wrote {}",
                args.runs_dir.display(),
                summary.analysed,
                summary.kept,
                args.out.join("runs").display(),
                summary.without_channel,
                args.out.join("channel.md").display()
            );
            Ok(ExitCode::SUCCESS)
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let threads = match &cli.command {
        Some(Command::Sweep(args)) => &args.threads,
        Some(Command::Evaluate(args)) => &args.threads,
        Some(Command::Channel(args)) => &args.threads,
        None => &cli.run.threads,
    };
    threads.set();
    if let Err(e) = preemption::install() {
        eprintln!("error: cannot install the SIGTERM and SIGUSR1 handlers: {e}");
        return ExitCode::FAILURE;
    }
    let result = match cli.command {
        Some(Command::Sweep(args)) => main_sweep(args),
        Some(Command::Evaluate(args)) => main_evaluate(args),
        Some(Command::Channel(args)) => main_channel(args),
        None => main_run(cli.run),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            // The message chain once, never a backtrace.
            let message = experiment::error_chain(e.as_ref());
            match e.downcast_ref::<TrainError>() {
                Some(t) if t.is_usage() => Cli::command()
                    .error(clap::error::ErrorKind::ValueValidation, message)
                    .exit(),
                Some(t) if t.is_busy() => {
                    eprintln!("busy: {message}; nothing done");
                    ExitCode::from(EXIT_BUSY)
                }
                _ => {
                    eprintln!("error: {message}");
                    ExitCode::FAILURE
                }
            }
        }
    }
}
