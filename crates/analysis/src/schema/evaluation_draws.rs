//! `evaluation_draws.parquet`: a finished run re-evaluated under extra evaluation draws
//! (`trainer evaluate RUNS_DIR --draws E`, docs/protocol.md §5), one [`MetricsRow`] per
//! (draw, condition, lesion), beside the run's `metrics.parquet` (which is draw 0).

use std::path::Path;
use std::sync::Arc;

use arrow_array::{ArrayRef, BooleanArray, Int64Array, RecordBatch};
use arrow_schema::{DataType, Field, Schema, SchemaRef};

use super::column::{int64, Columns};
use super::io::ParquetTable;
use super::metrics::MetricsRow;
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

    fn schema() -> SchemaRef {
        let metrics = MetricsRow::schema();
        let mut fields: Vec<Field> = metrics
            .fields()
            .iter()
            .map(|f| f.as_ref().clone())
            .collect();
        fields.push(int64("draw", false));
        fields.push(Field::new("parameters_verified", DataType::Boolean, false));
        Arc::new(Schema::new(fields))
    }

    fn to_batch(rows: &[Self]) -> Result<RecordBatch, SchemaError> {
        let metrics: Vec<MetricsRow> = rows.iter().map(|r| r.metrics.clone()).collect();
        let mut cols: Vec<ArrayRef> = MetricsRow::to_batch(&metrics)?.columns().to_vec();
        cols.push(Arc::new(Int64Array::from_iter_values(
            rows.iter().map(|r| i64::from(r.draw)),
        )));
        cols.push(Arc::new(BooleanArray::from_iter(
            rows.iter().map(|r| Some(r.parameters_verified)),
        )));
        RecordBatch::try_new(Self::schema(), cols).map_err(|source| SchemaError::Arrow {
            op: "evaluation draws batch",
            source,
        })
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
