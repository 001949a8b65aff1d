//! `evaluation_draws.parquet`: a finished run re-evaluated under extra evaluation draws
//! (`trainer evaluate RUNS_DIR --draws E`, docs/protocol.md §5), one [`MetricsRow`] per
//! (draw, condition, lesion), beside the run's `metrics.parquet` (which is draw 0).

use std::path::Path;

use arrow_array::RecordBatch;

use super::column::ColumnList;
use super::io::ParquetTable;
use super::metrics::MetricsRow;
use super::read::Columns;
use crate::error::SchemaError;

/// One row of `evaluation_draws.parquet`: the columns of `metrics.parquet` in its order, then
/// `draw` (Int64, 1..=E) and `parameters_verified` (bool).
///
/// Rows come in draw order, each draw's rows in `metrics.parquet`'s (condition, lesion) order.
#[derive(Debug, Clone, PartialEq)]
pub struct EvaluationDrawRow {
    /// The metrics of this draw (the columns of `metrics.parquet`, same meaning and units).
    pub metrics: MetricsRow,
    /// The evaluation draw (≥ 1; 0, the protocol's draw, is `metrics.parquet` and not repeated
    /// here). Its trials and noise depend on (seed, draw) only (`experiment::evaluation_streams`).
    pub draw: u32,
    /// Whether the `best.safetensors` evaluated carried a SHA-256 and matched it; `false` for
    /// files written before checksums, which were evaluated unverified.
    pub parameters_verified: bool,
}

impl ParquetTable for EvaluationDrawRow {
    const FILE_NAME: &'static str = "evaluation_draws.parquet";

    fn columns() -> ColumnList<Self> {
        ColumnList::<Self>::new()
            .metrics(|r: &Self| &r.metrics)
            .column("draw", |r| i64::from(r.draw))
            .column("parameters_verified", |r| r.parameters_verified)
    }

    fn from_batch(batch: &RecordBatch, path: &Path) -> Result<Vec<Self>, SchemaError> {
        // The metrics columns are read by name; the two extra ones do not disturb them.
        let metrics = MetricsRow::from_batch(batch, path)?;
        let c = Columns::new(batch, path);
        let draw = c.u32("draw")?;
        let verified = c.bool("parameters_verified")?;
        Ok(metrics
            .into_iter()
            .enumerate()
            .map(|(i, metrics)| EvaluationDrawRow {
                metrics,
                draw: draw[i],
                parameters_verified: verified[i],
            })
            .collect())
    }
}
