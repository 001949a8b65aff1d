//! Protocol sensitivity (`docs/sensitivity.md`): do the study's conclusions depend on a
//! choice the protocol fixed where the study left it open, and how large is the evaluation's own
//! draw-to-draw noise?
//!
//! - [`choice`]: the three choices varied (`hold_force_sampling`, `loss_normalization`,
//!   `patience`), which one a run's resolved config changes, and its default-protocol counterpart.
//! - [`run_dir`]: a run directory as this analysis reads it (config, status, (`id`, `none`) row,
//!   updates trained).
//! - [`alternatives`]: each alternative run paired with its counterpart; per alternative × model
//!   and pooled, mean default, mean alternative, mean paired difference and the paired Wilcoxon
//!   test (`sensitivity_runs.parquet`, `sensitivity_alternatives.parquet`).
//! - [`noise`]: the within-run SD across evaluation draws beside the between-seed SD
//!   (`sensitivity_noise.parquet`), and each run's metrics as its mean over 1 + E draws.
//! - [`orderings`]: the two orderings judged under each alternative, on its pairs' means.
//! - [`command`]: the library side of `analysis sensitivity` and `draw-means`.
//!
//! The page, docs/sensitivity.md, is rendered by the report layer (`crate::report`).

pub mod alternatives;
pub mod choice;
pub mod command;
pub mod error;
pub mod noise;
pub(crate) mod orderings;
pub mod run_dir;

#[cfg(test)]
mod tests;

pub use alternatives::{AlternativeRow, SensitivityRunRow};
pub use choice::{Alternative, Choice};
pub use error::SensitivityError;
pub use noise::NoiseRow;

use controllers::ModelSpec;

use crate::schema::MetricsRow;
use crate::table::{metric_spec, ColumnKind, MetricSpec};

/// The `metrics.parquet` columns compared, in report order (then [`UPDATES_TRAINED`]).
pub(crate) const SENSITIVITY_METRICS: [MetricSpec; 9] = [
    metric_spec!(success_rate, true),
    metric_spec!(p_reach_left, true),
    metric_spec!(p_reach_right, true),
    metric_spec!(p_hold_left, true),
    metric_spec!(p_hold_right, true),
    metric_spec!(endpoint_error_m, false),
    metric_spec!(hold_variance_m2, false),
    metric_spec!(energy, false),
    metric_spec!(cci, false),
];

/// The name of the one compared quantity that is not a metrics column: the `update` of the run's
/// last `curves.parquet` row (its last validation).
pub const UPDATES_TRAINED: &str = "updates_trained";

/// The label of a model variant, as the tables' column labels (`Bi w/ CC, d=5`, `Bi w/o CC`,
/// `Monolithic`).
pub fn variant_label(model: ModelSpec) -> String {
    match model {
        ModelSpec::BilateralCc { delay_steps } => ColumnKind::CcDelay(delay_steps).label(),
        ModelSpec::Bilateral => ColumnKind::Bilateral.label(),
        ModelSpec::Monolithic => ColumnKind::Monolithic.label(),
    }
}

/// The order variants are listed in: Bi w/ CC by δ ascending, Bi w/o CC, Monolithic (as the λ
/// table).
pub fn variant_order(model: ModelSpec) -> (u8, usize) {
    match model {
        ModelSpec::BilateralCc { delay_steps } => (0, delay_steps),
        ModelSpec::Bilateral => (1, 0),
        ModelSpec::Monolithic => (2, 0),
    }
}

/// The value of `metric` (a [`SENSITIVITY_METRICS`] name) in `row`, `None` for an unknown name.
pub fn metric_value(row: &MetricsRow, metric: &str) -> Option<f64> {
    SENSITIVITY_METRICS
        .iter()
        .find(|m| m.name == metric)
        .and_then(|m| (m.get)(row))
}
