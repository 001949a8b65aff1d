//! `trainer channel RUNS_DIR --out DIR`: the channel analyses (docs/channel.md) of every finished
//! bilateral w/ CC run under RUNS_DIR, from its `best.safetensors`, without training.
//!
//! Each run's rows are written first to `DIR/runs/RUN_ID/channel.parquet` and
//! `DIR/runs/RUN_ID/channel_probe.parquet` (atomically; a run whose two files exist and belong to it,
//! derived from the weights it has now, is skipped, so a stopped command resumes; the weights are
//! named by `DIR/runs/RUN_ID/channel.best_sha256`, [`crate::finished::weights_key_path`]), then all runs' rows are merged into
//! `DIR/channel.parquet` and `DIR/channel_probe.parquet` and the report `DIR/channel.md` is
//! rendered from them ([`analysis::channel_markdown`]). Runs of the other models are skipped and
//! counted.

use std::path::{Path, PathBuf};

use analysis::{
    analyse_channel, channel_markdown, read_parquet, write_parquet, ChannelResults, ChannelRow,
    ChannelRun, ParquetTable, ProbeRow, RunInfo, RunKey,
};
use controllers::ModelSpec;

use crate::error::TrainError;
use crate::finished::{finished_run_dirs, FinishedRun};
use crate::preemption;

/// What [`channel_all`] did.
#[derive(Debug, Default)]
pub struct ChannelSummary {
    /// Runs analysed now.
    pub analysed: usize,
    /// Runs whose rows were already in `DIR/runs/`.
    pub kept: usize,
    /// Finished runs without the channel, skipped.
    pub without_channel: usize,
    /// The stop signal that ended the command early, if any (nothing was merged then).
    pub interrupted: Option<&'static str>,
}

/// The rows of the run in `dir`, from `cache` when they are there and belong to it, else analysed
/// now and written there. `Ok(None)`: the run has no channel.
fn run_rows(dir: &Path, cache: &Path) -> Result<Option<(ChannelResults, bool)>, TrainError> {
    let run = FinishedRun::open(dir)?;
    if run.config.model.delay_steps().is_none() {
        return Ok(None);
    }
    let key = RunKey::from_config(&run.config);
    let out = cache.join(&key.run_id);
    let (rows_path, probes_path) = (
        out.join(ChannelRow::FILE_NAME),
        out.join(ProbeRow::FILE_NAME),
    );
    if let (true, Ok(rows), Ok(probes)) = (
        run.weights_match(&rows_path),
        read_parquet::<ChannelRow>(&rows_path),
        read_parquet::<ProbeRow>(&probes_path),
    ) {
        let ours = !rows.is_empty()
            && rows.iter().all(|r| {
                r.metrics.key == key
                    && r.metrics.status == run.status
                    && r.parameters_verified == run.verified
            })
            && probes.iter().all(|p| p.key == key);
        if ours {
            return Ok(Some((ChannelResults { rows, probes }, true)));
        }
    }
    let controller = run.controller()?;
    let mut at_delay = |delay_steps: usize| {
        run.controller_as(ModelSpec::BilateralCc { delay_steps })
            .map_err(|e| e.to_string())
    };
    let analysed = analyse_channel(
        controller.as_ref(),
        &mut at_delay,
        &ChannelRun {
            run: RunInfo {
                key,
                status: run.status,
            },
            settings: run.config.evaluation_settings(),
            movement_variance_scale: run.config.movement_variance_scale,
            parameters_verified: run.verified,
        },
    )?;
    std::fs::create_dir_all(&out).map_err(|source| TrainError::Io {
        path: out.clone(),
        source,
    })?;
    write_parquet(&rows_path, &analysed.rows)?;
    write_parquet(&probes_path, &analysed.probes)?;
    run.write_weights_key(&rows_path)?;
    Ok(Some((analysed, false)))
}

/// The channel analyses of every finished run under `root`, into `out` (see the module docs),
/// calling `report_line` once per run.
///
/// # Errors
/// [`TrainError::NoFinishedRuns`] when `root` holds no finished run, [`TrainError::NoChannelRuns`]
/// when none has the channel; loading, evaluation and write failures (the first one stops the
/// command; the runs done so far stay in `out/runs/`).
pub fn channel_all(
    root: &Path,
    out: &Path,
    mut report_line: impl FnMut(&str),
) -> Result<ChannelSummary, TrainError> {
    let dirs = finished_run_dirs(root)?;
    if dirs.is_empty() {
        return Err(TrainError::NoFinishedRuns {
            root: root.to_path_buf(),
        });
    }
    let cache = out.join("runs");
    let mut summary = ChannelSummary::default();
    let mut all = ChannelResults::default();
    for dir in &dirs {
        if let Some(signal) = preemption::requested() {
            summary.interrupted = Some(signal);
            return Ok(summary);
        }
        match run_rows(dir, &cache)? {
            None => summary.without_channel += 1,
            Some((rows, kept)) => {
                let verified = rows.rows.first().is_some_and(|r| r.parameters_verified);
                report_line(&format!(
                    "{}: {} ({} rows, {} probe rows, parameters {})",
                    dir.display(),
                    if kept { "kept" } else { "analysed" },
                    rows.rows.len(),
                    rows.probes.len(),
                    if verified {
                        "verified"
                    } else {
                        "unverified (no checksum)"
                    }
                ));
                if kept {
                    summary.kept += 1;
                } else {
                    summary.analysed += 1;
                }
                all.rows.extend(rows.rows);
                all.probes.extend(rows.probes);
            }
        }
    }
    if all.rows.is_empty() {
        return Err(TrainError::NoChannelRuns {
            root: root.to_path_buf(),
        });
    }
    write_report(out, &all)?;
    Ok(summary)
}

/// Writes `out/channel.parquet`, `out/channel_probe.parquet` and `out/channel.md` from `results`.
///
/// # Errors
/// Write failures.
pub fn write_report(out: &Path, results: &ChannelResults) -> Result<PathBuf, TrainError> {
    write_parquet(&out.join(ChannelRow::FILE_NAME), &results.rows)?;
    write_parquet(&out.join(ProbeRow::FILE_NAME), &results.probes)?;
    let md = out.join("channel.md");
    let text = channel_markdown(&results.rows, &results.probes, None, None);
    experiment::atomic_write(&md, text.as_bytes()).map_err(|source| TrainError::Io {
        path: md.clone(),
        source,
    })?;
    Ok(md)
}
