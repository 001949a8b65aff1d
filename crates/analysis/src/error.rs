//! The crate's errors, one enum per layer: [`MetricError`] (rollout records, the metrics of
//! them and a run's rows assembled from them), [`EvaluationError`] (the evaluation and channel
//! rollouts), [`SchemaError`] (the Parquet files), [`TableError`] (statistics and tables) and
//! [`CommandError`] (the `table` and `merge` commands).

use std::path::PathBuf;

use controllers::ModelSpec;
use plant::Task;

/// Why a rollout record, a metric of it, or a run's metrics rows could not be made: a record
/// whose vectors do not have the documented shapes, a metric applied to a record it is not
/// defined for, or a set of rollouts that does not fit the rows of docs/protocol.md §5.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum MetricError {
    /// A per-trial vector of the layout does not have B entries.
    #[error("record layout: `{field}` has {actual} entries, expected {expected} (one per trial)")]
    Layout {
        field: &'static str,
        expected: usize,
        actual: usize,
    },
    /// A slice handed to `push_step` is not (B, width).
    #[error("push_step: `{field}` has {len} values, expected (B = {trials}) x {width}")]
    StepShape {
        field: &'static str,
        trials: usize,
        width: usize,
        len: usize,
    },
    /// Taps given to a record without taps, or missing from a record with taps.
    #[error("push_step at step {step}: taps {}", if *record_has_taps { "missing from a record made with taps" } else { "given to a record made without taps" })]
    Taps { record_has_taps: bool, step: usize },
    /// A per-step vector does not have T·B entries.
    #[error("record: `{field}` has {actual} entries, expected T*B = {expected}")]
    Length {
        field: &'static str,
        expected: usize,
        actual: usize,
    },
    /// No step recorded.
    #[error("record has no steps (T = 0)")]
    Empty,
    /// The metric needs a record of another task.
    #[error("{metric}: needs a {} rollout, got a {} rollout", expected.as_str(), actual.as_str())]
    WrongTask {
        metric: &'static str,
        expected: Task,
        actual: Task,
    },
    /// The metric needs the contribution taps, which the record lacks.
    #[error("{metric}: the record has no contribution taps")]
    MissingTaps { metric: &'static str },
    /// A reach trial whose target coincides with its start: the line is undefined.
    #[error("trajectory_error_m: trial {trial} has its target at its start ({start_m:?} m)")]
    DegenerateLine { trial: usize, start_m: [f64; 2] },
    /// Two records passed together have different trial counts or sides.
    #[error("{metric}: records disagree: {detail}")]
    Mismatch {
        metric: &'static str,
        detail: String,
    },
    /// A metric failed on a rollout of the row (`condition`, `lesion`).
    #[error("row ({condition}, {lesion})")]
    InRow {
        condition: &'static str,
        lesion: &'static str,
        source: Box<MetricError>,
    },
    /// A rollout §5 needs for some row is not in the set.
    #[error("missing {task} rollout for ({condition}, {lesion})", task = task.as_str())]
    MissingRollout {
        condition: &'static str,
        lesion: &'static str,
        task: Task,
    },
    /// A rollout no row uses (e.g. a hold rollout under `reach16`, or a lesion of a monolithic run).
    #[error("unexpected {task} rollout for ({condition}, {lesion}) of a {model} run", task = task.as_str())]
    UnexpectedRollout {
        condition: &'static str,
        lesion: &'static str,
        task: Task,
        model: &'static str,
    },
}

/// Why an evaluation or channel-analysis rollout failed.
#[derive(Debug, thiserror::Error)]
pub enum EvaluationError {
    /// A rollout failed.
    #[error(transparent)]
    Rollout(#[from] closed_loop::RolloutError),
    /// A trial set could not be made.
    #[error(transparent)]
    Plant(#[from] plant::PlantError),
    /// A record was malformed, or a metric rejected it.
    #[error(transparent)]
    Metric(#[from] MetricError),
    /// A tensor operation failed.
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
    /// The channel analyses were asked of a model without the channel.
    #[error("the channel analyses need a bilateral_cc run; {run_id} is {model}")]
    NoChannel {
        /// The run.
        run_id: String,
        /// Its model.
        model: ModelSpec,
    },
    /// The model at another delay could not be built (the channel's delay analysis).
    #[error("building the model at delay {delay_steps}: {message}")]
    Model {
        /// δ'.
        delay_steps: usize,
        /// Why.
        message: String,
    },
}

/// Reading or writing a Parquet file, or building its rows.
#[derive(Debug, thiserror::Error)]
pub enum SchemaError {
    /// File-system error on `path`.
    #[error("{op} {path}")]
    Io {
        op: &'static str,
        path: PathBuf,
        source: std::io::Error,
    },
    /// Parquet encoder or decoder error on `path`.
    #[error("parquet {op} {path}")]
    Parquet {
        op: &'static str,
        path: PathBuf,
        source: parquet::errors::ParquetError,
    },
    /// Decoding a batch of `path` failed (e.g. a compression codec this build lacks: files must
    /// be written UNCOMPRESSED).
    #[error("reading {path}")]
    Read {
        path: PathBuf,
        source: arrow_schema::ArrowError,
    },
    /// Arrow rejected the columns of a batch of the file `table`.
    #[error("building a record batch of {table}")]
    Arrow {
        table: &'static str,
        source: arrow_schema::ArrowError,
    },
    /// The file's schema is not the expected one.
    #[error("{path}: schema mismatch: {detail}")]
    SchemaMismatch { path: PathBuf, detail: String },
    /// A value that must not be null is null, or a string column holds an unknown value.
    #[error("{path}: column `{column}` row {row}: {detail}")]
    BadValue {
        path: PathBuf,
        column: &'static str,
        row: usize,
        detail: String,
    },
}

/// Why a statistic or a table could not be computed.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum TableError {
    /// Paired samples of different lengths.
    #[error("{op}: paired samples have lengths {x} and {y}")]
    Unpaired {
        op: &'static str,
        x: usize,
        y: usize,
    },
    /// A non-finite value in the input.
    #[error("{op}: non-finite value at index {index}")]
    NonFinite { op: &'static str, index: usize },
    /// Two rows with the same (run_id, condition, lesion).
    #[error("duplicate metrics row for run {run_id} ({condition}, {lesion})")]
    DuplicateRow {
        run_id: String,
        condition: &'static str,
        lesion: &'static str,
    },
    /// Rows of one run disagree on an identity column or the status.
    #[error("run {run_id}: rows disagree on {column}")]
    InconsistentRun {
        run_id: String,
        column: &'static str,
    },
    /// Two runs fall in the same cell (same column, setting and δ): they differ only in keys the
    /// table does not tell apart (a smoke run beside a full run, two update caps).
    #[error(
        "column {column}, {setting}: two runs in one cell ({first}, {second}); a table takes one \
         run per (model, δ, λ, k, seed): keep such runs in separate folders (trainer --out DIR) \
         and merge or table each folder on its own"
    )]
    DuplicateCell {
        column: String,
        setting: String,
        first: String,
        second: String,
    },
    /// An out-of-distribution table was asked for a condition that is not one.
    #[error("no out-of-distribution table for condition {0} (only reach16 and hold2)")]
    NotOod(&'static str),
}

/// The `table` and `merge` commands.
#[derive(Debug, thiserror::Error)]
pub enum CommandError {
    /// Reading or writing a Parquet file.
    #[error(transparent)]
    Schema(#[from] SchemaError),
    /// Building a table.
    #[error(transparent)]
    Table(#[from] TableError),
    /// Writing a Markdown file or listing a directory.
    #[error("{op} {path}")]
    Io {
        op: &'static str,
        path: PathBuf,
        source: std::io::Error,
    },
    /// The same run id in two source files of one kind.
    #[error("run {run_id} appears in both {first} and {second}")]
    DuplicateRun {
        run_id: String,
        first: PathBuf,
        second: PathBuf,
    },
    /// No `metrics.parquet` found.
    #[error("no metrics.parquet in or under {0}")]
    NoMetrics(PathBuf),
    /// Metrics files without a single run: no table to make.
    #[error("the metrics in or under {0} hold no run: no table written")]
    NoRuns(PathBuf),
    /// A merge given no source.
    #[error("no source to merge from")]
    NoSources,
    /// Two merge sources of which one holds the other.
    #[error("the merge sources {first} and {second} overlap (one holds the other): their runs would be read twice")]
    OverlappingSources { first: PathBuf, second: PathBuf },
    /// A merge source without any run (refused unless asked for).
    #[error("no run under {0}: nothing to merge (the merged set is left as it was; --allow-empty writes empty files)")]
    EmptySource(PathBuf),
    /// The output directory names a file.
    #[error("--out {0} is a file, not a directory")]
    OutIsAFile(PathBuf),
}
