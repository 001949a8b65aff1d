//! `analysis`: the study's tables from runs' metrics, and the merge of many runs' outputs.
//!
//! ```text
//! analysis table DIR [--sweep FILE]          # DIR/table1.{md,parquet}, table_delta.*, table_ci_ddi.*,
//!                                            # table_reach16.*, table_hold2.*, table_lambda.*
//! analysis channel-report DIR [--out FILE] [--note FILE] [--figures REL]
//!                                            # the channel report from DIR/channel.parquet and
//!                                            # DIR/channel_probe.parquet (default FILE DIR/channel.md)
//! analysis merge SRC --out DST [--sweep FILE] [--allow-empty]
//!                                            # DST/metrics.parquet, curves.parquet, trajectories.parquet,
//!                                            # evaluation_draws.parquet (when SRC has any)
//! ```
//! Exit codes: 0 success, 1 an error (its message and each cause once, on stderr), 2 usage.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use analysis::{load_metrics, merge, sweep_run_ids, write_tables, ParquetTable};
use anyhow::Context;
use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "analysis",
    about = "Tables and merged results of the bilateral-motor study"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Table 1, the per-δ table, the CI/DDI table, Table 1 at reach16 and hold2, and the λ table
    /// from DIR/metrics.parquet (merged) or, when absent, from every DIR/**/metrics.parquet.
    Table {
        /// Results directory.
        dir: PathBuf,
        /// Sweep file: runs it expects that DIR lacks are counted as missing.
        #[arg(long)]
        sweep: Option<PathBuf>,
    },
    /// Merge every run's metrics, curves and trajectories under SRC into DST, and its extra
    /// evaluation draws (evaluation_draws.parquet, from `trainer evaluate`) when any run has them.
    Merge {
        /// Directory holding the runs (searched recursively).
        src: PathBuf,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
        /// Sweep file: runs it expects that SRC lacks are reported as missing.
        #[arg(long)]
        sweep: Option<PathBuf>,
        /// Write the merged files even when SRC holds no run (they then have no rows); without it
        /// an empty source is refused and DST is left as it is.
        #[arg(long)]
        allow_empty: bool,
    },
    /// Render the channel analyses' report (docs/channel.md) from DIR/channel.parquet and
    /// DIR/channel_probe.parquet, written by `trainer channel`.
    ChannelReport {
        /// The directory `trainer channel --out` wrote.
        dir: PathBuf,
        /// Where to write the report (default DIR/channel.md).
        #[arg(long)]
        out: Option<PathBuf>,
        /// A Markdown file whose text goes under the title (which runs these are).
        #[arg(long)]
        note: Option<PathBuf>,
        /// The figures' directory relative to the report (adds the figure section).
        #[arg(long)]
        figures: Option<String>,
    },
}

fn expected(sweep: Option<&Path>) -> anyhow::Result<Option<Vec<String>>> {
    sweep
        .map(|p| sweep_run_ids(p).with_context(|| format!("reading sweep {}", p.display())))
        .transpose()
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // The message chain once, never a backtrace (whatever RUST_BACKTRACE says).
            eprintln!("error: {}", experiment::error_chain(e.as_ref()));
            ExitCode::FAILURE
        }
    }
}

fn run(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Table { dir, sweep } => {
            let expected = expected(sweep.as_deref())?;
            let (files, rows) = load_metrics(&dir)?;
            println!(
                "read {} rows from {} metrics file(s)",
                rows.len(),
                files.len()
            );
            let tables = write_tables(&dir, rows, expected.as_deref())?;
            for t in &tables {
                println!("\n{}: {}", t.name, t.title);
                for note in t.summarised_notes() {
                    println!("  {note}");
                }
                println!(
                    "  wrote {} and {}",
                    dir.join(format!("{}.md", t.name)).display(),
                    dir.join(format!("{}.parquet", t.name)).display()
                );
            }
            let lambda = analysis::LAMBDA_TABLE_NAME;
            println!(
                "\n{lambda}: λ effect per variant\n  wrote {} and {}",
                dir.join(format!("{lambda}.md")).display(),
                dir.join(format!("{lambda}.parquet")).display()
            );
        }
        Command::ChannelReport {
            dir,
            out,
            note,
            figures,
        } => {
            let note = note
                .map(|p| {
                    std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))
                })
                .transpose()?;
            let rows: Vec<analysis::ChannelRow> =
                analysis::read_parquet(&dir.join(analysis::ChannelRow::FILE_NAME))?;
            let probes: Vec<analysis::ProbeRow> =
                analysis::read_parquet(&dir.join(analysis::ProbeRow::FILE_NAME))?;
            if rows.is_empty() {
                anyhow::bail!("{} holds no channel rows", dir.display());
            }
            let text =
                analysis::channel_markdown(&rows, &probes, note.as_deref(), figures.as_deref());
            let out = out.unwrap_or_else(|| dir.join("channel.md"));
            experiment::atomic_write(&out, text.as_bytes())
                .with_context(|| format!("writing {}", out.display()))?;
            println!(
                "{} channel rows, {} probe rows -> {}",
                rows.len(),
                probes.len(),
                out.display()
            );
        }
        Command::Merge {
            src,
            out,
            sweep,
            allow_empty,
        } => {
            let expected = expected(sweep.as_deref())?;
            let r = merge(&src, &out, expected.as_deref(), allow_empty)?;
            let kinds = ["metrics", "curves", "trajectories"];
            for (i, kind) in kinds.iter().enumerate() {
                println!(
                    "{kind}: {} rows from {} file(s) -> {}",
                    r.rows[i],
                    r.files[i],
                    out.join(format!("{kind}.parquet")).display()
                );
            }
            match r.evaluation_draws {
                Some([files, rows]) => println!(
                    "evaluation draws: {rows} rows from {files} file(s) -> {}",
                    out.join(analysis::EvaluationDrawRow::FILE_NAME).display()
                ),
                None => println!(
                    "evaluation draws: none under {} (no evaluation_draws.parquet written)",
                    src.display()
                ),
            }
            println!("runs: {}", r.runs);
            println!("{}", counted("diverged runs", &r.diverged));
            match &r.missing {
                Some(m) => println!("{}", counted("missing runs (expected by the sweep)", m)),
                None => println!("missing runs: unknown (no --sweep given)"),
            }
            if !r.without_curves.is_empty() {
                println!(
                    "{}",
                    counted("runs with metrics but no curves", &r.without_curves)
                );
            }
        }
    }
    Ok(())
}

/// `label: N` when the list is empty, `label: N: a, b, …` otherwise.
fn counted(label: &str, items: &[String]) -> String {
    if items.is_empty() {
        format!("{label}: 0")
    } else {
        format!("{label}: {}: {}", items.len(), items.join(", "))
    }
}
