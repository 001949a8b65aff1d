//! `curves.parquet`: the trainer's learning curve, one row per recorded update.

use std::path::Path;
use std::sync::Arc;

use arrow_array::{Float64Array, Int64Array, RecordBatch};
use arrow_schema::{Schema, SchemaRef};

use super::column::{float64, int64, opt_f64_array, run_key_arrays, run_key_fields, Columns};
use super::io::ParquetTable;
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

/// The optional f64 columns after `update`, in file order.
const CURVE_VALUE_COLUMNS: [&str; 7] = [
    "train_reach_loss",
    "train_hold_loss",
    "val_reach_loss",
    "val_hold_loss",
    "val_loss",
    "val_success_rate",
    "energy",
];

impl CurveRow {
    fn values(&self) -> [Option<f64>; 7] {
        [
            self.train_reach_loss,
            self.train_hold_loss,
            self.val_reach_loss,
            self.val_hold_loss,
            self.val_loss,
            self.val_success_rate,
            self.energy,
        ]
    }
}

impl ParquetTable for CurveRow {
    const FILE_NAME: &'static str = "curves.parquet";

    fn schema() -> SchemaRef {
        let mut fields = run_key_fields();
        fields.push(int64("update", false));
        fields.extend(CURVE_VALUE_COLUMNS.iter().map(|n| float64(n, true)));
        fields.push(float64("wall_seconds", false));
        Arc::new(Schema::new(fields))
    }

    fn to_batch(rows: &[Self]) -> Result<RecordBatch, SchemaError> {
        let mut cols = run_key_arrays(rows.iter().map(|r| &r.key));
        cols.push(Arc::new(Int64Array::from_iter_values(
            rows.iter().map(|r| i64::from(r.update)),
        )));
        for i in 0..CURVE_VALUE_COLUMNS.len() {
            cols.push(opt_f64_array(rows.iter().map(|r| r.values()[i])));
        }
        cols.push(Arc::new(Float64Array::from_iter_values(
            rows.iter().map(|r| r.wall_seconds),
        )));
        RecordBatch::try_new(Self::schema(), cols).map_err(|source| SchemaError::Arrow {
            op: "curves batch",
            source,
        })
    }

    fn from_batch(batch: &RecordBatch, path: &Path) -> Result<Vec<Self>, SchemaError> {
        let c = Columns::new(batch, path);
        let keys = c.run_keys()?;
        let update = c.u32("update")?;
        let mut values = Vec::with_capacity(CURVE_VALUE_COLUMNS.len());
        for name in CURVE_VALUE_COLUMNS {
            values.push(c.opt_f64(name)?);
        }
        let wall = c.f64("wall_seconds")?;
        Ok(keys
            .into_iter()
            .enumerate()
            .map(|(i, k)| CurveRow {
                key: k,
                update: update[i],
                train_reach_loss: values[0][i],
                train_hold_loss: values[1][i],
                val_reach_loss: values[2][i],
                val_hold_loss: values[3][i],
                val_loss: values[4][i],
                val_success_rate: values[5][i],
                energy: values[6][i],
                wall_seconds: wall[i],
            })
            .collect())
    }
}
