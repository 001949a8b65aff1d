//! A run's evaluation records, the metrics, the Parquet files (metrics, evaluation draws,
//! channel analyses, curves, trajectories), statistics and the study's tables (docs/protocol.md
//! §5–§6).
//!
//! The closed loop itself is the `closed_loop` crate; [`evaluate_run`] runs it on the fixed
//! evaluation sets and turns each rollout into a [`RolloutRecord`], from which [`assemble_rows`]
//! builds a run's [`MetricsRow`]s.
//!
//! Modules (private; what other crates use is re-exported below):
//! - `evaluate`: the evaluation rollouts of a run, as records and trajectory rows.
//! - `channel`: the channel analyses of a run with the channel (lesions, delay, link noise, probe)
//!   and the numbers of their page.
//! - `record`: the plain-data record of one evaluation rollout.
//! - `metric`: one function per metric of §5.
//! - `schema`: the Parquet files ([`ParquetTable`], one row type per file, each listing its
//!   columns once), row assembly, the evaluation conditions.
//! - `statistic`: paired Wilcoxon signed-rank test, Bonferroni, mean and sample sd.
//! - `table`: Table 1, the per-δ, CI/DDI, out-of-distribution and λ tables, as Markdown and
//!   Parquet.
//! - `text`: the one number format and the one Markdown table.
//! - `study`: the study's numbers (docs/study_numbers.toml), read once.
//! - `verdict`: the study's orderings and claims judged on a results set (`verdicts.parquet`).
//! - `report`: the generated pages (docs/reproduction.md, docs/sensitivity.md, docs/channel.md)
//!   and `analysis report`, which regenerates them all.
//! - `commands`: the binary's `table` and `merge` commands.
//! - `error`: one error enum per layer.
//!
//! Public module [`regime`]: the energy regime of each initialisation and the open-loop bound of
//! the plant (`docs/regime.md`).
//!
//! One public module, [`sensitivity`]: protocol sensitivity (docs/sensitivity.md), each
//! alternative run against its default-protocol counterpart, the evaluation-noise table and draw
//! means (its commands, rows and errors are its own).

mod channel;
mod commands;
mod error;
mod evaluate;
mod metric;
mod record;
pub mod regime;
mod report;
mod schema;
pub mod sensitivity;
mod statistic;
mod study;
mod table;
mod text;
mod verdict;

// A run's evaluation and the record of one rollout.
pub use evaluate::{evaluate_run, rollout_record, Evaluation, HOLD_TRIALS, REACH_REPETITIONS};
pub use record::{RolloutRecord, StepInput, TapRecord, TrialLayout};
// The success rate, also used by training's validation.
pub use metric::success::{hold_success_rate_per_side, reach_success_rate_per_side, success_rate};
pub use metric::PerSide;
// The rows, their files and their assembly.
pub use schema::{
    assemble_rows, find_files, lesions_for, read_parquet, required_rollouts, write_parquet,
    ChannelAnalysis, ChannelRow, ColumnList, Condition, CurveRow, EvaluationDrawRow,
    EvaluationRecords, Hand, MetricsRow, ParquetTable, ProbeRow, RunInfo, RunKey, TrajectoryRow,
};
// The channel analyses.
pub use channel::{
    analyse_channel, ChannelResults, ChannelRun, CHANNEL_EVAL_DELAYS, LINK_NOISE_MULTIPLES,
    PROBE_QUANTITIES,
};
// The generated pages.
pub use report::{
    channel_markdown, render_page, render_reproduction, render_sensitivity, report,
    sensitivity_markdown, Outcome, Page, ReportError, ReportInputs, Sources, PAGES, STUDY,
    VERDICT_SETS,
};
pub use study::{Design, MeanSd, Study};
// The verdicts of a results set.
pub use verdict::{compare_verdicts, write_verdicts, Verdict, VerdictChange, VerdictRow};
// Statistics and tables.
pub use statistic::{wilcoxon_signed_rank, Wilcoxon, WilcoxonMethod};
pub use table::{CellStats, MatchedSetting, PairedTest, Table, TestColumns, LAMBDA_TABLE_NAME};
// The binary's commands.
pub use commands::{load_metrics, merge, sweep_run_ids, write_tables, MergeReport};
// Errors, one per layer.
pub use error::{CommandError, EvaluationError, MetricError, SchemaError, TableError};

/// The Arrow schema of every Parquet file this crate writes, by file stem (`metrics`, `curves`,
/// …, the table files, the sensitivity tables), in a fixed order: what `schemas.json` records
/// for the Python scripts (`tests/schemas.rs` checks the committed file against it).
pub fn parquet_schemas() -> Vec<(&'static str, arrow_schema::SchemaRef)> {
    fn of<T: ParquetTable>() -> (&'static str, arrow_schema::SchemaRef) {
        let stem = T::FILE_NAME
            .strip_suffix(".parquet")
            .expect("a Parquet file name ends in .parquet");
        (stem, T::schema())
    }
    vec![
        of::<MetricsRow>(),
        of::<EvaluationDrawRow>(),
        of::<CurveRow>(),
        of::<TrajectoryRow>(),
        of::<ChannelRow>(),
        of::<ProbeRow>(),
        of::<table::TableCellRow>(),
        of::<table::LambdaCellRow>(),
        of::<sensitivity::SensitivityRunRow>(),
        of::<sensitivity::AlternativeRow>(),
        of::<sensitivity::NoiseRow>(),
        of::<VerdictRow>(),
        of::<regime::OpenLoopRow>(),
    ]
}
