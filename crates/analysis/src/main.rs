//! `analysis`: the study's tables from runs' metrics, and the merge of many runs' outputs.
//!
//! ```text
//! analysis table DIR [--sweep FILE]          # DIR/table1.{md,parquet}, table_delta.*, table_ci_ddi.*,
//!                                            # table_reach16.*, table_hold2.*, table_lambda.*
//! analysis channel-report DIR [--out FILE] [--note FILE] [--figures REL]
//!                                            # the channel report from DIR/channel.parquet and
//!                                            # DIR/channel_probe.parquet (default FILE DIR/channel.md)
//! analysis merge SRC... --out DST [--sweep FILE] [--allow-empty]
//!                                            # DST/metrics.parquet, curves.parquet, trajectories.parquet,
//!                                            # evaluation_draws.parquet (when a SRC has any)
//! analysis sensitivity SENS_RUNS DEFAULT_RUNS --out DIR [--draws RUNS_OR_MERGED] [--sweep FILE]
//!                                            # DIR/sensitivity_{runs,alternatives,noise}.parquet
//! analysis draw-means RUNS_OR_MERGED --out DIR
//!                                            # DIR/metrics.parquet: each run's mean over 1 + E draws
//! analysis report [--root DIR] [--check]      # every generated page (docs/reproduction.md,
//!                                            # docs/sensitivity.md, docs/channel.md, docs/regime.md) and the
//!                                            # verdicts.parquet beside the committed tables
//! analysis reproduction-report RESULTS --out FILE [--runs FILE] [--sweep FILE] [--figures DIR]
//!     [--trained-by FILE] [--capped DIR] [--subset DIR] [--study FILE]
//!                                            # the reproduction page of any results directory
//! analysis verdicts DIR [--label NAME] [--study FILE]
//!                                            # DIR/verdicts.parquet: the study's claims judged on DIR
//! analysis sensitivity-report DIR [--out FILE] [--verdicts SINGLE MEAN] [--study FILE]
//!                                            # docs/sensitivity.md from DIR's three tables
//! analysis open-loop --out DIR               # DIR/open_loop.parquet: constant zero-torque
//!                                            # posture commands held open-loop, per energy and k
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
    /// Merge every run's metrics, curves and trajectories under each SRC into DST, and its extra
    /// evaluation draws (evaluation_draws.parquet, from `trainer evaluate`) when any run has them.
    /// Several SRC make one set (e.g. two sweeps that together cover a grid); none may hold
    /// another, and a run may be under one only.
    Merge {
        /// Directories holding the runs (each searched recursively).
        #[arg(required = true, num_args = 1..)]
        srcs: Vec<PathBuf>,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
        /// Sweep file: runs it expects that the sources lack are reported as missing, runs it
        /// does not expect as unexpected.
        #[arg(long)]
        sweep: Option<PathBuf>,
        /// Write the merged files even when a SRC holds no run (they then have only the other
        /// sources' rows, or none); without it an empty source is refused and DST is left as it is.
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
    /// Regenerate every generated page and the committed results' verdicts.parquet from the
    /// committed Parquet files: docs/reproduction.md, docs/sensitivity.md, docs/channel.md, docs/regime.md.
    Report {
        /// The repository's root.
        #[arg(long, default_value = ".")]
        root: PathBuf,
        /// Write nothing; exit 1 when a file differs from what would be written.
        #[arg(long)]
        check: bool,
    },
    /// Render the reproduction page (docs/reproduction.md's layout) of any results directory with
    /// metrics.parquet and the table files; links are relative to FILE.
    ReproductionReport {
        /// The results directory.
        results: PathBuf,
        /// Where to write the page.
        #[arg(long)]
        out: PathBuf,
        /// The sweep's run list (`trainer sweep --config FILE --list`): runs without results are
        /// counted as missing.
        #[arg(long)]
        runs: Option<PathBuf>,
        /// The sweep file, for its update cap.
        #[arg(long)]
        sweep: Option<PathBuf>,
        /// The figures' directory (default RESULTS/figures).
        #[arg(long)]
        figures: Option<PathBuf>,
        /// The build ledger (run_id<TAB>commit per line).
        #[arg(long)]
        trained_by: Option<PathBuf>,
        /// The same runs at a lower update cap (section "What the cap changed").
        #[arg(long)]
        capped: Option<PathBuf>,
        /// A results directory of part of these runs, judged beside them (section "What the
        /// grid changed").
        #[arg(long)]
        subset: Option<PathBuf>,
        /// The study's numbers.
        #[arg(long, default_value = "docs/study_numbers.toml")]
        study: PathBuf,
    },
    /// Judge the study's orderings and claims on DIR's metrics.parquet and tables (written by
    /// `analysis table`): DIR/verdicts.parquet, one row per claim.
    Verdicts {
        /// A results directory with metrics.parquet and the table files.
        dir: PathBuf,
        /// The results set's name in the file (default: DIR as given).
        #[arg(long)]
        label: Option<String>,
        /// The study's numbers.
        #[arg(long, default_value = "docs/study_numbers.toml")]
        study: PathBuf,
    },
    // ---- protocol sensitivity, crate::sensitivity ----
    /// Pair each sensitivity run under SENS_RUNS with its default-protocol counterpart under
    /// DEFAULT_RUNS; write DIR/sensitivity_runs.parquet, sensitivity_alternatives.parquet and
    /// sensitivity_noise.parquet (the within-run vs between-seed SD of the runs under --draws).
    Sensitivity {
        /// Directory of the sensitivity runs (searched recursively; may not exist yet).
        sensitivity: PathBuf,
        /// Directory of the default-protocol runs (searched recursively).
        defaults: PathBuf,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
        /// Runs (or a merged directory) with evaluation_draws.parquet, for the noise table.
        #[arg(long)]
        draws: Option<PathBuf>,
        /// The sensitivity sweep file: its runs not found are listed as not evaluated.
        #[arg(long)]
        sweep: Option<PathBuf>,
    },
    /// Write DIR/metrics.parquet: every run's metrics as the mean over its 1 + E evaluation draws
    /// (metrics.parquet and evaluation_draws.parquet), in the schema of metrics.parquet.
    DrawMeans {
        /// Runs directory or merged directory.
        input: PathBuf,
        /// Output directory (not the input nor inside it).
        #[arg(long)]
        out: PathBuf,
    },
    /// Render docs/sensitivity.md from the tables `analysis sensitivity` wrote into DIR.
    SensitivityReport {
        /// The directory `analysis sensitivity --out` wrote.
        dir: PathBuf,
        /// Where to write the report (default DIR/sensitivity.md).
        #[arg(long)]
        out: Option<PathBuf>,
        /// The verdicts.parquet of the single-draw results and of the draw-mean results.
        #[arg(long, num_args = 2, value_names = ["SINGLE_DRAW", "DRAW_MEAN"])]
        verdicts: Option<Vec<PathBuf>>,
        /// The study's numbers.
        #[arg(long, default_value = "docs/study_numbers.toml")]
        study: PathBuf,
    },
    // ---- end protocol sensitivity ----
    /// Write DIR/open_loop.parquet: constant zero-torque posture commands at each energy of the
    /// open-loop table, held through the evaluation's hold sets under motor noise (no controller).
    OpenLoop {
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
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
        Command::OpenLoop { out } => {
            let rows = analysis::regime::open_loop_table()?;
            std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
            let path = out.join(analysis::regime::OpenLoopRow::FILE_NAME);
            analysis::write_parquet(&path, &rows)?;
            println!("{} rows -> {}", rows.len(), path.display());
        }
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
        Command::Report { root, check } => {
            let outcomes = analysis::report(&root, check)?;
            for o in &outcomes {
                let state = match (o.changed, check) {
                    (false, _) => "unchanged",
                    (true, false) => "written",
                    (true, true) => "differs",
                };
                println!("{state}: {}", o.path);
            }
            if check && outcomes.iter().any(|o| o.changed) {
                anyhow::bail!("generated files differ from the committed results; run `cargo run --release -p analysis -- report`");
            }
        }
        Command::ReproductionReport {
            results,
            out,
            runs,
            sweep,
            figures,
            trained_by,
            capped,
            subset,
            study,
        } => {
            let cwd = std::env::current_dir().context("the working directory")?;
            let abs = |p: &Path| cwd.join(p).to_string_lossy().into_owned();
            let sources = analysis::Sources {
                figures: figures
                    .as_deref()
                    .map_or_else(|| abs(&results.join("figures")), abs),
                results: abs(&results),
                runs: runs.as_deref().map(abs),
                sweep: sweep.as_deref().map(abs),
                trained_by: trained_by.as_deref().map(abs),
                capped: capped.as_deref().map(abs),
                subset: subset.as_deref().map(abs),
                study: abs(&study),
                page: abs(&out),
            };
            let text = analysis::render_reproduction(Path::new("/"), sources)?;
            if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
                std::fs::create_dir_all(parent)
                    .with_context(|| format!("creating {}", parent.display()))?;
            }
            experiment::atomic_write(&out, text.as_bytes())
                .with_context(|| format!("writing {}", out.display()))?;
            println!("-> {}", out.display());
        }
        Command::Verdicts { dir, label, study } => {
            let study = analysis::Study::load(&study)?;
            let label = label.unwrap_or_else(|| dir.display().to_string());
            let rows = analysis::write_verdicts(&dir, &label, &study)?;
            for r in &rows {
                println!("({}) {}: {} ({})", r.number, r.title, r.verdict, r.parts);
            }
            println!("-> {}", dir.join(analysis::VerdictRow::FILE_NAME).display());
        }
        Command::Merge {
            srcs,
            out,
            sweep,
            allow_empty,
        } => {
            let expected = expected(sweep.as_deref())?;
            let r = merge(&srcs, &out, expected.as_deref(), allow_empty)?;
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
                None => println!("evaluation draws: none under the sources (no evaluation_draws.parquet written)"),
            }
            let per_source: Vec<String> = r
                .runs_per_source
                .iter()
                .map(|(src, n)| format!("{n} from {}", src.display()))
                .collect();
            println!("runs: {} ({})", r.runs, per_source.join(", "));
            println!("{}", counted("diverged runs", &r.diverged));
            match &r.missing {
                Some(m) => println!("{}", counted("missing runs (expected by the sweep)", m)),
                None => println!("missing runs: unknown (no --sweep given)"),
            }
            if let Some(u) = &r.unexpected {
                println!("{}", counted("unexpected runs (not in the sweep)", u));
            }
            if !r.without_curves.is_empty() {
                println!(
                    "{}",
                    counted("runs with metrics but no curves", &r.without_curves)
                );
            }
        }
        // ---- protocol sensitivity ----
        command @ (Command::Sensitivity { .. }
        | Command::DrawMeans { .. }
        | Command::SensitivityReport { .. }) => run_sensitivity(command)?,
    }
    Ok(())
}

/// The sensitivity commands, see `analysis::sensitivity::command`.
fn run_sensitivity(command: Command) -> anyhow::Result<()> {
    use analysis::sensitivity::command as sc;
    match command {
        Command::Sensitivity {
            sensitivity,
            defaults,
            out,
            draws,
            sweep,
        } => {
            let s = sc::write_sensitivity_tables(
                &sensitivity,
                &defaults,
                draws.as_deref(),
                sweep.as_deref(),
                &out,
            )?;
            println!(
                "sensitivity runs: {} found, {} listed (found or expected), {} paired; default runs: {}",
                s.sensitivity_runs, s.runs, s.paired, s.default_runs
            );
            match s.draws {
                Some((with, without)) => println!(
                    "evaluation draws: {with} run(s) with extra draws, {without} with metrics only"
                ),
                None => println!("evaluation draws: none given (--draws), empty noise table"),
            }
            println!(
                "wrote {} ({} rows), {} ({} rows), {} ({} rows)",
                out.join("sensitivity_runs.parquet").display(),
                s.runs,
                out.join("sensitivity_alternatives.parquet").display(),
                s.alternative_rows,
                out.join("sensitivity_noise.parquet").display(),
                s.noise_rows
            );
        }
        Command::DrawMeans { input, out } => {
            let s = sc::write_draw_means(&input, &out)?;
            println!(
                "{} runs, {} rows, means over {} draws -> {}",
                s.runs,
                s.rows,
                s.draws,
                s.path.display()
            );
        }
        Command::SensitivityReport {
            dir,
            out,
            verdicts,
            study,
        } => {
            let verdicts = verdicts
                .as_deref()
                .map(|v| (v[0].as_path(), v[1].as_path()));
            let text = analysis::render_sensitivity(&dir, &study, verdicts)?;
            let out = out.unwrap_or_else(|| dir.join("sensitivity.md"));
            experiment::atomic_write(&out, text.as_bytes())
                .with_context(|| format!("writing {}", out.display()))?;
            println!("-> {}", out.display());
        }
        _ => unreachable!("run_sensitivity is called for the sensitivity commands only"),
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
