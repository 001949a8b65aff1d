//! The study's tables from many runs' `metrics.parquet` rows (docs/protocol.md §6).
//!
//! - [`table1`]: columns Bi w/ CC d>0 (per matched setting (λ, k, seed) the mean over the
//!   δ ∈ {5, 10, 20} present; a setting with fewer is a flagged partial cell), Bi w/ CC d=0,
//!   Bi w/o CC, Monolithic; each tested against d>0, Bonferroni ×3.
//! - [`table_delta`]: each δ ∈ {0, 5, 10, 20} its own column, tested against Bi w/o CC,
//!   Bonferroni ×4.
//! - [`table_ci_ddi`]: CI and DDI at δ = 0, Bi w/ CC against Bi w/o CC (one comparison).
//! - [`table_ood`]: Table 1 at an out-of-distribution condition ([`OOD_CONDITIONS`]: `reach16`,
//!   `hold2`), from the runs' (condition, `none`) rows: `table_reach16`, `table_hold2`.
//! - [`table_lambda`]: per model variant, each energy cost λ > the lowest against the lowest
//!   (λ = 0), paired by (k, seed): success rate and energy (module [`lambda`]).
//!
//! Every table but the OOD ones uses the runs' (`id`, `none`) rows. A cell is mean ± sample sd over the matched
//! settings with a value; the test of a column is the paired two-sided Wilcoxon signed-rank test
//! over the settings where both it and the reference have a value; a setting missing from either
//! is excluded from that test and named in the table's notes. `*` marks Bonferroni-adjusted
//! p < 0.05; bold marks the best mean (highest `success_rate`, lowest otherwise). The header
//! counts runs, diverged runs and (given the sweep's run ids) missing runs.

mod lambda;
mod paired;
mod render;
mod runs;
mod spec;
mod study;

#[cfg(test)]
mod tests;

pub use lambda::LAMBDA_TABLE_NAME;

pub(crate) use lambda::{table_lambda, LambdaCellRow};
pub use paired::{PairedTest, TestColumns};
pub(crate) use render::TableCellRow;
pub use runs::MatchedSetting;
pub(crate) use runs::RunSet;
pub use spec::POOLED;
pub(crate) use spec::{
    metric_spec, ColumnKind, MetricSpec, ALL_DELAYS, OOD_CONDITIONS, POSITIVE_DELAYS,
    SIGNIFICANCE_LEVEL,
};
pub(crate) use study::{table1, table_ci_ddi, table_delta, table_ood};
pub use study::{CellStats, Table};
