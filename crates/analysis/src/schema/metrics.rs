//! `metrics.parquet`: one row per (condition, lesion) of a run (docs/protocol.md §5).

use std::path::Path;

use arrow_array::RecordBatch;

use super::column::ColumnList;
use super::condition::Condition;
use super::io::ParquetTable;
use super::read::Columns;
use super::run_key::RunKey;
use crate::error::SchemaError;
use controllers::Lesion;
use experiment::RunStatus;

macro_rules! metrics_row {
    ($( $(#[$doc:meta])* $field:ident ),* $(,)?) => {
        /// One row of `metrics.parquet`; the fields are the file's columns in order.
        ///
        /// `key.delay_steps` is null for models other than `bilateral_cc`. Every metric column is
        /// nullable: null where the value is undefined (never NaN), and `ci`, `ddi` null except
        /// on the (`id`, `none`) row of a bilateral model. Rates are fractions in 0..1.
        #[derive(Debug, Clone, PartialEq)]
        pub struct MetricsRow {
            /// The run's identity columns (the file's first six).
            pub key: RunKey,
            /// Evaluation condition (`id`, `reach16`, `hold1.5`, `hold2`, `hold4`).
            pub condition: Condition,
            /// Lesion (`none`, `left`, `right`).
            pub lesion: Lesion,
            /// The run's status when it was evaluated.
            pub status: RunStatus,
            $( $(#[$doc])* pub $field: Option<f64>, )*
        }

        /// The metric columns (after `status`), in file order.
        pub(crate) const METRICS_COLUMNS: &[&str] = &[$(stringify!($field)),*];

        impl MetricsRow {
            /// The row of `key` at (`condition`, `lesion`) with `status` and every metric null;
            /// set the known ones with `MetricsRow { success_rate: Some(0.5), ..MetricsRow::empty(…) }`.
            pub fn empty(
                key: RunKey,
                condition: Condition,
                lesion: Lesion,
                status: RunStatus,
            ) -> Self {
                MetricsRow {
                    key,
                    condition,
                    lesion,
                    status,
                    $( $field: None, )*
                }
            }

            /// The rows of a batch holding the run key, `condition`, `lesion`, `status` and the
            /// metric columns (other columns are ignored).
            pub(crate) fn from_columns(c: &Columns<'_>) -> Result<Vec<Self>, SchemaError> {
                let keys = c.run_keys()?;
                let condition = c.parsed("condition", Condition::parse)?;
                let lesion = c.parsed("lesion", |s| s.parse::<Lesion>().ok())?;
                let status = c.parsed("status", |s| s.parse::<RunStatus>().ok())?;
                $( let $field = c.opt_f64(stringify!($field))?; )*
                Ok(keys
                    .into_iter()
                    .enumerate()
                    .map(|(i, k)| MetricsRow {
                        key: k,
                        condition: condition[i],
                        lesion: lesion[i],
                        status: status[i],
                        $( $field: $field[i], )*
                    })
                    .collect())
            }
        }

        impl<R: 'static> ColumnList<R> {
            /// Appends the columns of `metrics.parquet` from `condition` on (condition, lesion,
            /// status, the metrics) of the [`MetricsRow`] that `metrics` finds in a row.
            pub(crate) fn metrics_from_condition(
                self,
                metrics: impl for<'a> Fn(&'a R) -> &'a MetricsRow + Copy + 'static,
            ) -> Self {
                self.text("condition", move |r| metrics(r).condition.as_str())
                    .text("lesion", move |r| metrics(r).lesion.as_str())
                    .text("status", move |r| metrics(r).status.as_str())
                    $( .column(stringify!($field), move |r| metrics(r).$field) )*
            }

            /// Appends every column of `metrics.parquet` (the run key first) of the
            /// [`MetricsRow`] that `metrics` finds in a row.
            pub(crate) fn metrics(
                self,
                metrics: impl for<'a> Fn(&'a R) -> &'a MetricsRow + Copy + 'static,
            ) -> Self {
                self.run_key(move |r| &metrics(r).key)
                    .metrics_from_condition(metrics)
            }
        }
    };
}

metrics_row! {
    /// Reach success rate of the left-active reach trials.
    p_reach_left,
    /// Reach success rate of the right-active reach trials.
    p_reach_right,
    /// Hold success rate of the left-active hold trials.
    p_hold_left,
    /// Hold success rate of the right-active hold trials.
    p_hold_right,
    /// SR = ½ (p_reach_left p_hold_right + p_reach_right p_hold_left).
    success_rate,
    /// Mean final endpoint error of the active hand (m).
    endpoint_error_m,
    /// Mean perpendicular distance from the start–target line (m).
    trajectory_error_m,
    /// 0.1 · (Var_t(vx) + Var_t(vy)) of the active hand in reach trials (m²/s²).
    movement_variance,
    /// Var_t(x) + Var_t(y) of the active hand in hold trials (m²).
    hold_variance_m2,
    /// Σ over 12 muscles of u², mean over steps and trials, averaged over the two rollouts.
    energy,
    /// Co-contraction index of u, pooled over the row's two rollouts (0..1).
    cci,
    /// e_arm of the left arm (dimensionless).
    e_arm_left,
    /// e_arm of the right arm (dimensionless).
    e_arm_right,
    /// Contralaterality index (`id`, `none` row of bilateral models only).
    ci,
    /// Double-dissociation index (`id`, `none` row of bilateral models only).
    ddi,
    /// Mean distance of the resting hand from its start in reach trials (m).
    rest_drift_reach_m,
    /// Mean distance of the resting hand from its start in hold trials (m).
    rest_drift_hold_m,
}

impl ParquetTable for MetricsRow {
    const FILE_NAME: &'static str = "metrics.parquet";

    fn columns() -> ColumnList<Self> {
        ColumnList::new().metrics(|r: &Self| r)
    }

    fn from_batch(batch: &RecordBatch, path: &Path) -> Result<Vec<Self>, SchemaError> {
        Self::from_columns(&Columns::new(batch, path))
    }
}
