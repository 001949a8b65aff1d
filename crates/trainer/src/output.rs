//! A run's result files, written through `analysis`'s schemas (all atomic).

use analysis::{assemble_rows, write_parquet, CurveRow, Evaluation, RunInfo, RunKey};
use experiment::{RunConfig, RunPaths, RunStatus};

use crate::checkpoint::{Checkpoint, CurvePoint};
use crate::error::TrainError;

/// Writes `curves.parquet`: one row per validation so far.
///
/// # Errors
/// Schema or I/O failures.
pub fn write_curves(
    paths: &RunPaths,
    config: &RunConfig,
    curve: &[CurvePoint],
) -> Result<(), TrainError> {
    let key = RunKey::from_config(config);
    let rows: Vec<CurveRow> = curve
        .iter()
        .map(|p| CurveRow {
            key: key.clone(),
            update: p.update as u32,
            train_reach_loss: p.train_reach_loss,
            train_hold_loss: p.train_hold_loss,
            val_reach_loss: Some(p.val_reach_loss).filter(|v| v.is_finite()),
            val_hold_loss: Some(p.val_hold_loss).filter(|v| v.is_finite()),
            val_loss: Some(p.val_loss).filter(|v| v.is_finite()),
            val_success_rate: Some(p.val_success_rate),
            energy: Some(p.energy).filter(|v| v.is_finite()),
            wall_seconds: p.wall_seconds,
        })
        .collect();
    Ok(write_parquet(&paths.curves(), &rows)?)
}

/// Writes `best.safetensors`: the best parameters under their PyTorch names, with their checksum
/// bound to the run's resolved config ([`crate::integrity::save_bound`]).
///
/// # Errors
/// I/O failures.
pub fn write_best(
    paths: &RunPaths,
    config: &RunConfig,
    checkpoint: &Checkpoint,
) -> Result<(), TrainError> {
    let tensors: std::collections::HashMap<String, candle_core::Tensor> = checkpoint
        .params
        .iter()
        .zip(&checkpoint.best)
        .map(|((name, _), best)| (name.clone(), best.clone()))
        .collect();
    save_best(&paths.best(), config, &tensors)
}

/// Writes the best parameters `tensors` to `path`, bound to `config` (as [`write_best`]).
///
/// # Errors
/// I/O failures.
pub fn save_best(
    path: &std::path::Path,
    config: &RunConfig,
    tensors: &std::collections::HashMap<String, candle_core::Tensor>,
) -> Result<(), TrainError> {
    let path = path.to_path_buf();
    let text = config.to_toml_string();
    crate::integrity::save_bound(&path, tensors, Some(&text)).map_err(|e| match e {
        crate::integrity::IntegrityError::Io { source, .. } => TrainError::Io { path, source },
        other => TrainError::Integrity(other),
    })
}

/// Writes `metrics.parquet` from the evaluation, with the run's final status.
///
/// # Errors
/// Assembly, schema or I/O failures.
pub fn write_metrics(
    paths: &RunPaths,
    config: &RunConfig,
    status: RunStatus,
    evaluation: &Evaluation,
) -> Result<(), TrainError> {
    let run = RunInfo {
        key: RunKey::from_config(config),
        status,
    };
    let rows = assemble_rows(&run, &evaluation.records, config.movement_variance_scale)?;
    Ok(write_parquet(&paths.metrics(), &rows)?)
}

/// Writes `trajectories.parquet` (the few trials kept for figures).
///
/// # Errors
/// Schema or I/O failures.
pub fn write_trajectories(paths: &RunPaths, evaluation: &Evaluation) -> Result<(), TrainError> {
    Ok(write_parquet(
        &paths.trajectories(),
        &evaluation.trajectories,
    )?)
}
