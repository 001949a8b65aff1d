//! What can go wrong computing the regime page's inputs.

use crate::error::{EvaluationError, MetricError, SchemaError};

/// The open-loop table's and the regime report's failures.
#[derive(Debug, thiserror::Error)]
pub enum RegimeError {
    /// An evaluation rollout, its trial set, its record or a metric of it failed.
    #[error(transparent)]
    Evaluation(#[from] EvaluationError),
    /// A metric rejected a record.
    #[error(transparent)]
    Metric(#[from] MetricError),
    /// Reading or writing a Parquet file.
    #[error(transparent)]
    Schema(#[from] SchemaError),
    /// The plant's geometry or muscle model failed.
    #[error(transparent)]
    Plant(#[from] plant::PlantError),
    /// A tensor operation failed.
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
    /// A rollout failed.
    #[error(transparent)]
    Rollout(#[from] closed_loop::RolloutError),
    /// No zero-torque command on the co-contraction line has the energy asked for.
    #[error(
        "no zero-torque posture command has energy {energy_target} (below the least on its line)"
    )]
    NoCommand {
        /// The energy asked for.
        energy_target: f64,
    },
}
