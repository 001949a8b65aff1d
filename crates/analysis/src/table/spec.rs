//! What the tables are made of: the metrics (one row each, [`MetricSpec`]), the runs a column
//! holds ([`ColumnKind`]), the sweep's delays and out-of-distribution conditions, and the
//! significance level.

use crate::schema::{Condition, MetricsRow};

/// The `variant` of a row pooled over the model variants (the λ table, the sensitivity tables).
pub const POOLED: &str = "pooled";
/// Significance level on the Bonferroni-adjusted p-value (docs/protocol.md §6).
pub(crate) const SIGNIFICANCE_LEVEL: f64 = 0.05;
/// The channel delays averaged into "Bi w/ CC, d>0" (steps) [paper, docs/protocol.md §6].
pub(crate) const POSITIVE_DELAYS: [usize; 3] = [5, 10, 20];
/// All channel delays of the sweep (steps) [paper, docs/protocol.md §2].
pub(crate) const ALL_DELAYS: [usize; 4] = [0, 5, 10, 20];
/// The out-of-distribution conditions of the study's OOD comparison (docs/protocol.md §5–§6).
pub(crate) const OOD_CONDITIONS: [Condition; 2] = [Condition::Reach16, Condition::Hold2];

/// A metric of the tables: its column name and how it is read from a row.
#[derive(Clone, Copy)]
pub(crate) struct MetricSpec {
    /// The `metrics.parquet` column.
    pub name: &'static str,
    /// Reads the value from a row.
    pub get: fn(&MetricsRow) -> Option<f64>,
    /// Whether the highest mean is the best (else the lowest).
    pub higher_is_better: bool,
}

impl std::fmt::Debug for MetricSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name)
    }
}

/// The [`MetricSpec`] of the `metrics.parquet` column `$name` ([`MetricsRow`]'s field of that
/// name); `$higher`: whether the highest mean is the best.
macro_rules! metric_spec {
    ($name:ident, $higher:expr) => {
        $crate::table::MetricSpec {
            name: stringify!($name),
            get: |r| r.$name,
            higher_is_better: $higher,
        }
    };
}

pub(crate) use metric_spec;

/// The metrics of Table 1 and the per-δ table, in row order.
pub(crate) const TABLE_METRICS: [MetricSpec; 9] = [
    metric_spec!(success_rate, true),
    metric_spec!(endpoint_error_m, false),
    metric_spec!(trajectory_error_m, false),
    metric_spec!(movement_variance, false),
    metric_spec!(hold_variance_m2, false),
    metric_spec!(energy, false),
    metric_spec!(cci, false),
    metric_spec!(rest_drift_reach_m, false),
    metric_spec!(rest_drift_hold_m, false),
];

/// The metrics of the CI/DDI table (no best mean is marked: neither sign is better).
pub(crate) const CI_DDI_METRICS: [MetricSpec; 2] =
    [metric_spec!(ci, true), metric_spec!(ddi, true)];

/// Which runs a table column holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum ColumnKind {
    /// `bilateral_cc` with δ ∈ [`POSITIVE_DELAYS`], averaged per matched setting.
    CcPositiveDelay,
    /// `bilateral_cc` with this δ.
    CcDelay(usize),
    /// `bilateral` (no channel).
    Bilateral,
    /// `monolithic`.
    Monolithic,
}

impl ColumnKind {
    /// The column's label.
    pub fn label(self) -> String {
        match self {
            ColumnKind::CcPositiveDelay => "Bi w/ CC, d>0".to_string(),
            ColumnKind::CcDelay(d) => format!("Bi w/ CC, d={d}"),
            ColumnKind::Bilateral => "Bi w/o CC".to_string(),
            ColumnKind::Monolithic => "Monolithic".to_string(),
        }
    }
}
