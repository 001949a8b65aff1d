//! `evaluation_draws.parquet`: a finished run re-evaluated under extra evaluation draws
//! (`trainer evaluate RUNS_DIR --draws E`, docs/protocol.md §5), one [`MetricsRow`] per
//! (draw, condition, lesion), beside the run's `metrics.parquet` (which is draw 0).

use super::metrics::MetricsRow;
use super::row::parquet_row;

parquet_row! {
    /// One row of `evaluation_draws.parquet`: the columns of `metrics.parquet` in its order, then
    /// `draw` (Int64, 1..=E) and `parameters_verified` (bool).
    ///
    /// Rows come in draw order, each draw's rows in `metrics.parquet`'s (condition, lesion) order.
    #[derive(Debug, Clone, PartialEq)]
    pub struct EvaluationDrawRow in "evaluation_draws.parquet" {
        /// The metrics of this draw (the columns of `metrics.parquet`, same meaning and units).
        metrics: MetricsRow,
        /// The evaluation draw (≥ 1; 0, the protocol's draw, is `metrics.parquet` and not repeated
        /// here). Its trials and noise depend on (seed, draw) only (`experiment::evaluation_streams`).
        draw: u32,
        /// Whether the `best.safetensors` evaluated carried a SHA-256 and matched it; `false` for
        /// files written before checksums, which were evaluated unverified.
        parameters_verified: bool,
    }
}
