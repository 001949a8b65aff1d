//! The Parquet outputs and their schemas: `metrics.parquet` (one row per run × condition ×
//! lesion, docs/protocol.md §5), `evaluation_draws.parquet` (the same rows under extra evaluation
//! draws), `curves.parquet` (the trainer's learning curves) and
//! `trajectories.parquet` (hand paths for figures), with deterministic atomic writes and reads,
//! and the assembly of a run's metrics rows from its rollout records.
//!
//! Every file is written UNCOMPRESSED (the `parquet` crate is built without codecs) by
//! [`write_parquet`] or a streaming [`ParquetSink`]: to a temporary file beside the target, then
//! renamed over it. The bytes depend
//! only on the rows (no timestamps; `created_by` is the fixed `parquet-rs version 60.2.0`), so two
//! writes of the same rows give identical files. Strings are UTF-8, integers Int64 (seed UInt64),
//! reals Float64; a nullable column holds null where a value is undefined, never NaN.
//!
//! A file's row type is declared once by [`parquet_row!`] (module `row`): its fields, in file
//! order, give its columns and its reading; `column.rs` holds [`ColumnList`], the list the schema
//! and the batches are made from.

mod assembly;
mod channel;
mod column;
mod condition;
mod curves;
mod evaluation_draws;
mod io;
mod metrics;
mod read;
mod row;
mod run_key;
mod trajectories;

#[cfg(test)]
mod tests;

pub(crate) use assembly::metrics_of;
pub use assembly::{assemble_rows, required_rollouts, EvaluationRecords, RunInfo};
pub use channel::{ChannelAnalysis, ChannelRow, ProbeRow};
pub use column::ColumnList;
pub(crate) use condition::lesion_index;
pub use condition::{lesions_for, Condition};
pub use curves::CurveRow;
pub use evaluation_draws::EvaluationDrawRow;
pub(crate) use io::ParquetSink;
pub use io::{find_files, read_parquet, write_parquet, ParquetTable};
pub use metrics::MetricsRow;
pub(crate) use metrics::METRICS_COLUMNS;
pub(crate) use read::Columns;
pub(crate) use row::{parquet_row, stored_field, stored_struct, StoredField};
pub use run_key::RunKey;
pub use trajectories::{Hand, TrajectoryRow};
