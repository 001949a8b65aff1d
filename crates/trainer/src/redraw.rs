//! `trainer evaluate RUNS_DIR --draws E`: finished runs re-evaluated from their `best.safetensors`
//! under E extra evaluation draws, without training (docs/protocol.md §5).
//!
//! A run's `metrics.parquet` is one draw of the evaluation's trials and noise (draw 0, the
//! protocol's, whose numbers stay the headline). Draws 1..=E are the same evaluation
//! ([`analysis::evaluate_run`], [`analysis::assemble_rows`]) under other trials and noise,
//! from streams that depend on (seed, draw) only (`experiment::evaluation_streams`): the runs of
//! one seed (every model, λ, k, δ) meet the same trials in each draw, as they do in draw 0.
//!
//! Each run gets `evaluation_draws.parquet` beside its `metrics.parquet`
//! ([`analysis::EvaluationDrawRow`]: the metrics rows of draws 1..=E in draw order, with `draw` and
//! `parameters_verified`), written atomically while the run's lock is held. A run whose file already
//! holds draws 1..=E (complete, for this run, status and parameter verification) is skipped and
//! its file left untouched, so a stopped command resumes; a file holding other draws is rewritten
//! with draws 1..=E, keeping the complete draws it had among them (the same bytes as evaluating
//! them again: a draw's rows are a function of the run and the draw alone). The file is keyed by the
//! weights it was evaluated from: `evaluation_draws.best_sha256` holds the SHA-256 of that
//! `best.safetensors`, and a file whose key is missing or names other weights (a replaced
//! `best.safetensors`) holds no draws of this run and is evaluated again.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use analysis::{
    assemble_rows, evaluate_run, lesions_for, read_parquet, write_parquet, Condition,
    EvaluationDrawRow, MetricsRow, ParquetTable, RunInfo, RunKey,
};
use closed_loop::EvaluationSettings;
use controllers::Controller;

use crate::error::TrainError;
use crate::finished::{finished_run_dirs, FinishedRun};
use crate::lock::RunLock;
use crate::preemption;

/// The most extra draws one command evaluates (`--draws` is 1..=`MAX_DRAWS`).
pub const MAX_DRAWS: u32 = 64;

/// Checks a `--draws` value: 1..=[`MAX_DRAWS`].
///
/// # Errors
/// [`TrainError::DrawsOutOfRange`] otherwise (a usage error).
pub fn check_draws(draws: u32) -> Result<(), TrainError> {
    if (1..=MAX_DRAWS).contains(&draws) {
        Ok(())
    } else {
        Err(TrainError::DrawsOutOfRange {
            draws,
            max: MAX_DRAWS,
        })
    }
}

/// The `metrics.parquet` rows of `run` evaluated with `controller` (its best parameters) under
/// evaluation draw `draw` (0: the protocol's draw, which reproduces the run's `metrics.parquet`).
///
/// # Errors
/// Evaluation and assembly failures.
pub fn draw_rows(
    run: &FinishedRun,
    controller: &dyn Controller,
    draw: u32,
) -> Result<Vec<MetricsRow>, TrainError> {
    let key = RunKey::from_config(&run.config);
    let settings = EvaluationSettings {
        draw,
        ..run.config.evaluation_settings()
    };
    let evaluation = evaluate_run(controller, &key, &settings)?;
    let info = RunInfo {
        key,
        status: run.status,
    };
    Ok(assemble_rows(
        &info,
        &evaluation.records,
        run.config.movement_variance_scale,
    )?)
}

/// What [`evaluate_draws`] did with one run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DrawsOutcome {
    /// Its file already held draws 1..=E; nothing was written.
    Skipped,
    /// Wrote draws 1..=E: `evaluated` of them now, `kept` taken from the file it had.
    Written {
        /// Draws evaluated now.
        evaluated: u32,
        /// Complete draws kept from the previous file.
        kept: u32,
        /// Rows written (E × the run's rows per draw).
        rows: usize,
        /// Whether `best.safetensors` carried a checksum and matched it.
        verified: bool,
    },
    /// A stop signal arrived (SIGTERM, SIGUSR1) before the run's draws were complete; nothing was
    /// written for it.
    Interrupted(&'static str),
}

/// The complete draws of the run's previous file that belong to this run as it is now (the same
/// weights, identity columns, status and parameter verification), by draw. A file that cannot be read (a
/// schema from another build) counts as holding none, and is rewritten.
fn previous_draws(
    path: &Path,
    run: &FinishedRun,
    rows_per_draw: usize,
) -> BTreeMap<u32, Vec<EvaluationDrawRow>> {
    let mut by_draw: BTreeMap<u32, Vec<EvaluationDrawRow>> = BTreeMap::new();
    if !run.weights_match(path) {
        return by_draw;
    }
    let Ok(rows) = read_parquet::<EvaluationDrawRow>(path) else {
        return by_draw;
    };
    let key = RunKey::from_config(&run.config);
    for row in rows {
        by_draw.entry(row.draw).or_default().push(row);
    }
    by_draw.retain(|_, rows| {
        rows.len() == rows_per_draw
            && rows.iter().all(|r| {
                r.metrics.key == key
                    && r.metrics.status == run.status
                    && r.parameters_verified == run.verified
            })
    });
    by_draw
}

/// Re-evaluates the finished run in `dir` under draws 1..=`draws` and writes its
/// `evaluation_draws.parquet` (see the module docs), holding the run's lock.
///
/// # Errors
/// [`TrainError::DrawsOutOfRange`]; [`TrainError::Locked`] when another process holds the run;
/// [`TrainError::NotFinished`]; loading, evaluation and write failures.
pub fn evaluate_draws(dir: &Path, draws: u32) -> Result<DrawsOutcome, TrainError> {
    check_draws(draws)?;
    let _lock = RunLock::acquire(dir)?;
    crate::run::remove_stale_temporaries_in(dir)?;
    let run = FinishedRun::open(dir)?;
    let rows_per_draw = lesions_for(run.config.model).len() * Condition::ALL.len();
    let path = dir.join(EvaluationDrawRow::FILE_NAME);
    let mut previous = previous_draws(&path, &run, rows_per_draw);
    if previous.keys().copied().eq(1..=draws) {
        return Ok(DrawsOutcome::Skipped);
    }
    previous.retain(|&d, _| d <= draws);
    let kept = previous.len() as u32;
    let missing: Vec<u32> = (1..=draws).filter(|d| !previous.contains_key(d)).collect();
    let controller = run.controller()?;
    for &draw in &missing {
        if let Some(signal) = preemption::requested() {
            return Ok(DrawsOutcome::Interrupted(signal));
        }
        let rows = draw_rows(&run, controller.as_ref(), draw)?
            .into_iter()
            .map(|metrics| EvaluationDrawRow {
                metrics,
                draw,
                parameters_verified: run.verified,
            })
            .collect();
        previous.insert(draw, rows);
    }
    let rows: Vec<EvaluationDrawRow> = previous.into_values().flatten().collect();
    write_parquet(&path, &rows)?;
    run.write_weights_key(&path)?;
    Ok(DrawsOutcome::Written {
        evaluated: missing.len() as u32,
        kept,
        rows: rows.len(),
        verified: run.verified,
    })
}

/// The runs of [`evaluate_all`] by what happened to them.
#[derive(Debug, Default)]
pub struct DrawsSummary {
    /// Runs whose file was written.
    pub written: usize,
    /// Runs whose file already held the draws.
    pub skipped: usize,
    /// Runs held by another process (left alone, not failed).
    pub busy: Vec<PathBuf>,
    /// Runs that failed, with the message.
    pub failed: Vec<(PathBuf, String)>,
    /// The stop signal that ended the command early, if any.
    pub interrupted: Option<&'static str>,
}

/// [`evaluate_draws`] for every finished run under `root` ([`finished_run_dirs`] order), calling
/// `report` with each run's directory and line (`DIR: …`) as it is done. A failed or busy run is
/// reported and the others go on; a stop signal ends the loop after the run in progress.
///
/// # Errors
/// [`TrainError::DrawsOutOfRange`]; [`TrainError::NoFinishedRuns`] when `root` holds no finished
/// run; a `root` that cannot be listed.
pub fn evaluate_all(
    root: &Path,
    draws: u32,
    mut report: impl FnMut(&str),
) -> Result<DrawsSummary, TrainError> {
    check_draws(draws)?;
    let dirs = finished_run_dirs(root)?;
    if dirs.is_empty() {
        return Err(TrainError::NoFinishedRuns {
            root: root.to_path_buf(),
        });
    }
    let mut summary = DrawsSummary::default();
    for dir in dirs {
        if let Some(signal) = preemption::requested() {
            summary.interrupted = Some(signal);
            break;
        }
        let shown = dir.display();
        match evaluate_draws(&dir, draws) {
            Ok(DrawsOutcome::Skipped) => {
                summary.skipped += 1;
                report(&format!(
                    "{shown}: skipped (already holds draws 1..={draws})"
                ));
            }
            Ok(DrawsOutcome::Written {
                evaluated,
                kept,
                rows,
                verified,
            }) => {
                summary.written += 1;
                let kept = if kept > 0 {
                    format!(", {kept} kept from the previous file")
                } else {
                    String::new()
                };
                let verified = if verified {
                    "verified"
                } else {
                    "unverified: no checksum"
                };
                report(&format!(
                    "{shown}: wrote draws 1..={draws} ({rows} rows; {evaluated} evaluated{kept}; \
                     best.safetensors {verified})"
                ));
            }
            Ok(DrawsOutcome::Interrupted(signal)) => {
                report(&format!("{shown}: stopped by {signal}; nothing written"));
                summary.interrupted = Some(signal);
                break;
            }
            Err(e) if e.is_busy() => {
                report(&format!("{shown}: busy: {e}; left alone"));
                summary.busy.push(dir.clone());
            }
            Err(e) => {
                let message = experiment::error_chain(&e);
                report(&format!("{shown}: failed: {message}"));
                summary.failed.push((dir.clone(), message));
            }
        }
    }
    Ok(summary)
}
