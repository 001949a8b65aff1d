//! `metrics.parquet`: one row per (condition, lesion) of a run (issue 4, docs/protocol.md §5).

use std::path::Path;
use std::sync::Arc;

use arrow_array::{ArrayRef, RecordBatch, StringArray};
use arrow_schema::{Schema, SchemaRef};

use super::column::{float64, opt_f64_array, run_key_arrays, run_key_fields, utf8, Columns};
use super::condition::Condition;
use super::io::ParquetTable;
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
        pub const METRICS_COLUMNS: &[&str] = &[$(stringify!($field)),*];

        impl MetricsRow {
            /// The metric columns of `rows`, in file order.
            pub(crate) fn metric_arrays(rows: &[Self]) -> Vec<ArrayRef> {
                vec![$( opt_f64_array(rows.iter().map(|r| r.$field)) ),*]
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

    fn schema() -> SchemaRef {
        let mut fields = run_key_fields();
        fields.push(utf8("condition", false));
        fields.push(utf8("lesion", false));
        fields.push(utf8("status", false));
        fields.extend(METRICS_COLUMNS.iter().map(|n| float64(n, true)));
        Arc::new(Schema::new(fields))
    }

    fn to_batch(rows: &[Self]) -> Result<RecordBatch, SchemaError> {
        let mut cols = run_key_arrays(rows.iter().map(|r| &r.key));
        let strings = |f: fn(&MetricsRow) -> &'static str| -> ArrayRef {
            Arc::new(StringArray::from_iter_values(rows.iter().map(f)))
        };
        cols.push(strings(|r| r.condition.as_str()));
        cols.push(strings(|r| r.lesion.as_str()));
        cols.push(strings(|r| r.status.as_str()));
        cols.extend(Self::metric_arrays(rows));
        RecordBatch::try_new(Self::schema(), cols).map_err(|source| SchemaError::Arrow {
            op: "metrics batch",
            source,
        })
    }

    fn from_batch(batch: &RecordBatch, path: &Path) -> Result<Vec<Self>, SchemaError> {
        Self::from_columns(&Columns::new(batch, path))
    }
}
