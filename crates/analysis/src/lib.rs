//! A run's evaluation records, the metrics, the metrics / evaluation draws / curves / trajectories
//! Parquet schemas, statistics and the study's tables (docs/protocol.md §5–§6).
//!
//! The closed loop itself is the `closed_loop` crate; [`evaluate`] runs it on the fixed
//! evaluation sets and turns each rollout into a [`RolloutRecord`], from which [`assemble_rows`]
//! builds a run's [`MetricsRow`]s.
//!
//! - [`evaluate`]: the evaluation rollouts of a run, as records and trajectory rows.
//! - [`channel`]: the channel analyses of a run with the channel (lesions, delay, link noise, probe).
//! - [`record`]: the plain-data record of one evaluation rollout.
//! - [`metric`]: one function per metric of §5.
//! - [`schema`]: `metrics.parquet`, `evaluation_draws.parquet`, `curves.parquet`,
//!   `trajectories.parquet`; row assembly.
//! - [`statistic`]: paired Wilcoxon signed-rank test, Bonferroni, mean and sample sd.
//! - [`table`]: Table 1, the per-δ table and the CI/DDI table, as Markdown and Parquet.
//! - [`sensitivity`]: protocol sensitivity (issue 15): each alternative run against its
//!   default-protocol counterpart, the evaluation-noise table, draw means, `docs/sensitivity.md`.

pub mod channel;
pub mod commands;
pub mod error;
pub mod evaluate;
pub mod metric;
pub mod record;
pub mod schema;
pub mod sensitivity;
pub mod statistic;
pub mod table;

pub use error::{
    AssemblyError, CommandError, MetricError, RecordError, SchemaError, StatError, TableError,
};
pub use metric::PerSide;
pub use record::{RolloutRecord, StepInput, TapRecord, TrialLayout};
pub use schema::{
    assemble_rows, read_parquet, read_parquet_under, required_rollouts, write_parquet, ChannelRow,
    Condition, CurveRow, EvaluationDrawRow, EvaluationRecords, MetricsRow, ProbeRow, RunInfo,
    RunKey, TrajectoryRow,
};
