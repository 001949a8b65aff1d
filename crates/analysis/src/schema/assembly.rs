//! A run's `metrics.parquet` rows from its evaluation rollouts, by docs/protocol.md §5's rules.

use std::collections::BTreeMap;

use controllers::{Lesion, ModelSpec};
use experiment::RunStatus;

use super::condition::{lesion_index, lesions_for, Condition};
use super::metrics::MetricsRow;
use super::run_key::RunKey;
use crate::error::MetricError;
use crate::metric::{effort, hemisphere, kinematics, success};
use crate::record::RolloutRecord;
use plant::Task;

/// The run whose rows are assembled: its identity columns and its status.
#[derive(Debug, Clone, PartialEq)]
pub struct RunInfo {
    /// Identity columns.
    pub key: RunKey,
    /// Status column.
    pub status: RunStatus,
}

/// The evaluation rollouts of one run, keyed by (condition, lesion, task).
#[derive(Debug, Clone, Default)]
pub struct EvaluationRecords {
    records: BTreeMap<(Condition, usize, Task), RolloutRecord>,
}

impl EvaluationRecords {
    /// An empty set.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds the rollout of (`condition`, `lesion`, `record.task`), returning any it replaces.
    pub fn insert(
        &mut self,
        condition: Condition,
        lesion: Lesion,
        record: RolloutRecord,
    ) -> Option<RolloutRecord> {
        self.records
            .insert((condition, lesion_index(lesion), record.task), record)
    }

    /// Removes and returns the rollout of (`condition`, `lesion`, `task`), if present.
    pub fn remove(
        &mut self,
        condition: Condition,
        lesion: Lesion,
        task: Task,
    ) -> Option<RolloutRecord> {
        self.records
            .remove(&(condition, lesion_index(lesion), task))
    }

    /// The rollout of (`condition`, `lesion`, `task`), if present.
    pub fn get(&self, condition: Condition, lesion: Lesion, task: Task) -> Option<&RolloutRecord> {
        self.records.get(&(condition, lesion_index(lesion), task))
    }
}

/// Every rollout §5 needs for a run of `model`, in row order: for each condition its own rollouts
/// (`id`: reach and hold; `reach16`: reach; `hold*`: hold), under each lesion of
/// [`Lesion::for_model`]. The rollout code runs exactly these, all with the same seeded noise and
/// force draws (common random numbers); bilateral `id`/`none` rollouts must carry taps.
pub fn required_rollouts(model: ModelSpec) -> Vec<(Condition, Lesion, Task)> {
    let mut out = Vec::new();
    for condition in Condition::ALL {
        for &lesion in lesions_for(model) {
            for task in [Task::Reach, Task::Hold] {
                if condition.has_rollout(task) {
                    out.push((condition, lesion, task));
                }
            }
        }
    }
    out
}

/// A non-finite value is undefined: null, never NaN.
fn finite(v: Option<f64>) -> Option<f64> {
    v.filter(|x| x.is_finite())
}

/// Builds the run's rows, one per (condition, lesion) in [`Condition::ALL`] × [`Lesion::for_model`]
/// order, by docs/protocol.md §5:
/// - reach columns (`p_reach_*`, `endpoint_error_m`, `trajectory_error_m`, `movement_variance`,
///   `rest_drift_reach_m`) from the row's reach rollout, hold columns (`p_hold_*`,
///   `hold_variance_m2`, `rest_drift_hold_m`) from its hold rollout, both under the row's lesion;
///   `reach16` rows use `id`'s hold rollout, `hold*` rows `id`'s reach rollout;
/// - `success_rate` from the row's four rates; `energy` the mean of the two rollouts' energies;
///   `cci` pooled over both; `e_arm_*` from the row's two rollouts;
/// - `ci` (from the taps of the `id`/`none` rollouts) and `ddi` (from `id`'s e_arm under the three
///   lesions) on the (`id`, `none`) row of bilateral models only, null elsewhere;
/// - every undefined or non-finite value null.
///
/// `movement_variance_scale` is the config's scale (docs/protocol.md default 0.1).
///
/// # Errors
/// [`MetricError::MissingRollout`] / [`MetricError::UnexpectedRollout`] if the
/// set is not exactly [`required_rollouts`]; [`MetricError::Metric`] if a metric rejects a rollout
/// (wrong task, malformed record, no taps for CI).
pub fn assemble_rows(
    run: &RunInfo,
    records: &EvaluationRecords,
    movement_variance_scale: f64,
) -> Result<Vec<MetricsRow>, MetricError> {
    let model = run.key.model;
    let required = required_rollouts(model);
    for &(condition, li, task) in records.records.keys() {
        let lesion = Lesion::ALL[li];
        if !required.contains(&(condition, lesion, task)) {
            return Err(MetricError::UnexpectedRollout {
                condition: condition.as_str(),
                lesion: lesion.as_str(),
                task,
                model: model.name(),
            });
        }
    }
    let get = |condition: Condition, lesion: Lesion, task: Task| {
        records
            .get(condition, lesion, task)
            .ok_or(MetricError::MissingRollout {
                condition: condition.as_str(),
                lesion: lesion.as_str(),
                task,
            })
    };
    for &(c, l, t) in &required {
        get(c, l, t)?;
    }

    // DDI needs e_arm of `id` under every lesion.
    let ddi = if model.is_bilateral() {
        let e = |lesion: Lesion| -> Result<_, MetricError> {
            let reach = get(Condition::Id, lesion, Task::Reach)?;
            let hold = get(Condition::Id, lesion, Task::Hold)?;
            hemisphere::arm_error(reach, hold).map_err(|source| MetricError::InRow {
                condition: Condition::Id.as_str(),
                lesion: lesion.as_str(),
                source: Box::new(source),
            })
        };
        hemisphere::dissociation_index(e(Lesion::None)?, e(Lesion::Left)?, e(Lesion::Right)?)
    } else {
        None
    };

    let mut rows = Vec::new();
    for condition in Condition::ALL {
        for &lesion in lesions_for(model) {
            let reach = get(condition.source_of(Task::Reach), lesion, Task::Reach)?;
            let hold = get(condition.source_of(Task::Hold), lesion, Task::Hold)?;
            let headline =
                condition == Condition::Id && lesion == Lesion::None && model.is_bilateral();
            let row = metrics_of(
                run,
                condition,
                lesion,
                reach,
                hold,
                movement_variance_scale,
                headline,
            )
            .map_err(|source| MetricError::InRow {
                condition: condition.as_str(),
                lesion: lesion.as_str(),
                source: Box::new(source),
            })?;
            rows.push(MetricsRow {
                ddi: if headline { finite(ddi) } else { None },
                ..row
            });
        }
    }
    Ok(rows)
}

/// The row's columns from its two rollouts (`ddi` left null; `ci` computed when `with_ci`).
pub(crate) fn metrics_of(
    run: &RunInfo,
    condition: Condition,
    lesion: Lesion,
    reach: &RolloutRecord,
    hold: &RolloutRecord,
    movement_variance_scale: f64,
    with_ci: bool,
) -> Result<MetricsRow, MetricError> {
    let p_reach = success::reach_success_rate_per_side(reach)?;
    let p_hold = success::hold_success_rate_per_side(hold)?;
    let e_arm = hemisphere::arm_error(reach, hold)?;
    let energy = 0.5 * (effort::energy_sum_u2(reach)? + effort::energy_sum_u2(hold)?);
    let ci = if with_ci {
        hemisphere::contralaterality_index(&[reach, hold])?
    } else {
        None
    };
    Ok(MetricsRow {
        key: run.key.clone(),
        condition,
        lesion,
        status: run.status,
        p_reach_left: finite(p_reach.left),
        p_reach_right: finite(p_reach.right),
        p_hold_left: finite(p_hold.left),
        p_hold_right: finite(p_hold.right),
        success_rate: finite(success::success_rate(p_reach, p_hold)),
        endpoint_error_m: finite(kinematics::endpoint_error_m(reach)?),
        trajectory_error_m: finite(kinematics::trajectory_error_m(reach)?),
        movement_variance: finite(kinematics::movement_variance_m2_s2(
            reach,
            movement_variance_scale,
        )?),
        hold_variance_m2: finite(kinematics::hold_variance_m2(hold)?),
        energy: finite(Some(energy)),
        cci: finite(effort::cci(&[reach, hold])?),
        e_arm_left: finite(e_arm.left),
        e_arm_right: finite(e_arm.right),
        ci: finite(ci),
        ddi: None,
        rest_drift_reach_m: finite(kinematics::rest_drift_m(reach)?),
        rest_drift_hold_m: finite(kinematics::rest_drift_m(hold)?),
    })
}
