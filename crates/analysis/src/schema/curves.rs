//! `curves.parquet`: the trainer's learning curve, one row per recorded update.

use std::path::Path;

use arrow_array::RecordBatch;

use super::column::ColumnList;
use super::io::ParquetTable;
use super::read::Columns;
use super::run_key::RunKey;
use crate::error::SchemaError;

/// One row of `curves.parquet`: columns `run_id, model, delay_steps, energy_lambda, noise_k, seed,
/// update, train_reach_loss, train_hold_loss, val_reach_loss, val_hold_loss, val_loss,
/// val_success_rate, energy, wall_seconds`. Losses are the un-normalised task losses (m per step
/// plus the weighted terms, docs/protocol.md §3); a column is null where the update has no such
/// value (e.g. no training loss at update 0, no validation between validations).
#[derive(Debug, Clone, PartialEq)]
pub struct CurveRow {
    /// The run's identity columns (the file's first six).
    pub key: RunKey,
    /// Number of updates applied before this row's values (0 = untrained).
    pub update: u32,
    /// L_reach of the update's training batch.
    pub train_reach_loss: Option<f64>,
    /// L_hold of the update's training batch.
    pub train_hold_loss: Option<f64>,
    /// L_reach on the validation set.
    pub val_reach_loss: Option<f64>,
    /// L_hold on the validation set.
    pub val_hold_loss: Option<f64>,
    /// L_reach + L_hold on the validation set (the early-stopping criterion).
    pub val_loss: Option<f64>,
    /// Validation SR (0..1).
    pub val_success_rate: Option<f64>,
    /// Energy E of the update's training batches (mean u² over steps, muscles and trials).
    pub energy: Option<f64>,
    /// Wall-clock seconds since the run started (s); the one non-reproducible column.
    pub wall_seconds: f64,
}

impl ParquetTable for CurveRow {
    const FILE_NAME: &'static str = "curves.parquet";

    fn columns() -> ColumnList<Self> {
        ColumnList::<Self>::new()
            .run_key(|r: &Self| &r.key)
            .column("update", |r| i64::from(r.update))
            .column("train_reach_loss", |r| r.train_reach_loss)
            .column("train_hold_loss", |r| r.train_hold_loss)
            .column("val_reach_loss", |r| r.val_reach_loss)
            .column("val_hold_loss", |r| r.val_hold_loss)
            .column("val_loss", |r| r.val_loss)
            .column("val_success_rate", |r| r.val_success_rate)
            .column("energy", |r| r.energy)
            .column("wall_seconds", |r| r.wall_seconds)
    }

    fn from_batch(batch: &RecordBatch, path: &Path) -> Result<Vec<Self>, SchemaError> {
        let c = Columns::new(batch, path);
        let keys = c.run_keys()?;
        let update = c.u32("update")?;
        let train_reach = c.opt_f64("train_reach_loss")?;
        let train_hold = c.opt_f64("train_hold_loss")?;
        let val_reach = c.opt_f64("val_reach_loss")?;
        let val_hold = c.opt_f64("val_hold_loss")?;
        let val_loss = c.opt_f64("val_loss")?;
        let val_success = c.opt_f64("val_success_rate")?;
        let energy = c.opt_f64("energy")?;
        let wall = c.f64("wall_seconds")?;
        Ok(keys
            .into_iter()
            .enumerate()
            .map(|(i, k)| CurveRow {
                key: k,
                update: update[i],
                train_reach_loss: train_reach[i],
                train_hold_loss: train_hold[i],
                val_reach_loss: val_reach[i],
                val_hold_loss: val_hold[i],
                val_loss: val_loss[i],
                val_success_rate: val_success[i],
                energy: energy[i],
                wall_seconds: wall[i],
            })
            .collect())
    }
}
