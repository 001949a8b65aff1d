//! Success rates per side and the factorised success rate SR (docs/protocol.md §5).

use super::{
    distance, expect_task, planar_variance, side_mean, trial_series, PerSide,
    HOLD_VARIANCE_THRESHOLD_M2, REACH_TOLERANCE_M,
};
use crate::error::MetricError;
use crate::record::RolloutRecord;
use plant::Task;

/// Whether reach trial `b` succeeded: ‖p(s_T) − target‖ < [`REACH_TOLERANCE_M`].
pub(crate) fn reach_succeeded(rec: &RolloutRecord, b: usize) -> bool {
    let last = rec.index(rec.steps - 1, b);
    distance(rec.active_position_m[last], rec.layout.active_target_m[b]) < REACH_TOLERANCE_M
}

/// Whether hold trial `b` succeeded: Var_t(x) + Var_t(y) of the active hand over s_1 … s_T
/// below [`HOLD_VARIANCE_THRESHOLD_M2`].
pub(crate) fn hold_succeeded(rec: &RolloutRecord, b: usize) -> bool {
    planar_variance(&trial_series(rec, &rec.active_position_m, b)) < HOLD_VARIANCE_THRESHOLD_M2
}

/// Fraction (0..1) of successful reach trials among the left-active and the right-active trials.
///
/// # Errors
/// [`MetricError::WrongTask`] unless `rec` is a reach rollout; record shape errors.
pub fn reach_success_rate_per_side(rec: &RolloutRecord) -> Result<PerSide, MetricError> {
    success_rate_per_side(
        rec,
        Task::Reach,
        "reach_success_rate_per_side",
        reach_succeeded,
    )
}

/// Fraction (0..1) of successful hold trials among the left-active and the right-active trials.
///
/// # Errors
/// [`MetricError::WrongTask`] unless `rec` is a hold rollout; record shape errors.
pub fn hold_success_rate_per_side(rec: &RolloutRecord) -> Result<PerSide, MetricError> {
    success_rate_per_side(
        rec,
        Task::Hold,
        "hold_success_rate_per_side",
        hold_succeeded,
    )
}

/// Fraction (0..1) of the left-active and of the right-active trials of a `task` rollout that
/// `succeeded` (`op` names the caller in a wrong-task error).
fn success_rate_per_side(
    rec: &RolloutRecord,
    task: Task,
    op: &'static str,
    succeeded: fn(&RolloutRecord, usize) -> bool,
) -> Result<PerSide, MetricError> {
    expect_task(rec, task, op)?;
    let rate = |left| side_mean(rec, left, |b| f64::from(u8::from(succeeded(rec, b))));
    Ok(PerSide {
        left: rate(true),
        right: rate(false),
    })
}

/// SR = ½ (p_reach^L p_hold^R + p_reach^R p_hold^L) (0..1) [paper, docs/protocol.md §5]: a left
/// reach is paired with the right hand's hold and vice versa. `None` if any of the four rates is
/// undefined.
pub fn success_rate(reach: PerSide, hold: PerSide) -> Option<f64> {
    Some(0.5 * (reach.left? * hold.right? + reach.right? * hold.left?))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metric::testutil::{assert_close, RecordBuilder};

    #[test]
    fn reach_rates_per_side_by_hand() {
        // Four trials, two per side, one step each; targets at (0.1, 0): left trial 0 ends 0.019 m
        // away (success), left trial 1 0.021 m (fail), right trials 0 and 0.03 m (1 of 2).
        let mut b = RecordBuilder::new(Task::Reach, vec![true, true, false, false], 1);
        b.target = vec![[0.1, 0.0]; 4];
        let mut rec = b.zeros();
        rec.active_position_m = vec![[0.1, 0.019], [0.121, 0.0], [0.1, 0.0], [0.1, -0.03]];
        let r = reach_success_rate_per_side(&rec).unwrap();
        assert_eq!(r.left, Some(0.5));
        assert_eq!(r.right, Some(0.5));
    }

    #[test]
    fn reach_uses_only_the_final_sample() {
        // Two steps, one trial: s_1 is on the target, s_2 (final) 0.05 m away: failure.
        let mut b = RecordBuilder::new(Task::Reach, vec![true], 2);
        b.target = vec![[0.0, 0.1]];
        let mut rec = b.zeros();
        rec.active_position_m = vec![[0.0, 0.1], [0.05, 0.1]];
        let r = reach_success_rate_per_side(&rec).unwrap();
        assert_eq!(r.left, Some(0.0));
        assert_eq!(r.right, None);
    }

    #[test]
    fn hold_rates_per_side_by_hand() {
        // Two trials, four steps. Trial 0 (left): x = 0, 2, 4, 6 mm -> Var = 5e-6 m² (success).
        // Trial 1 (right): x = 0, 12, 0, 12 mm -> Var = 36e-6 m², above 2.5e-5 (failure).
        let rec = {
            let mut r = RecordBuilder::new(Task::Hold, vec![true, false], 4).zeros();
            let x0 = [0.0, 0.002, 0.004, 0.006];
            let x1 = [0.0, 0.012, 0.0, 0.012];
            for t in 0..4 {
                r.active_position_m[2 * t] = [x0[t], 0.3];
                r.active_position_m[2 * t + 1] = [x1[t], 0.3];
            }
            r
        };
        let h = hold_success_rate_per_side(&rec).unwrap();
        assert_eq!(h.left, Some(1.0));
        assert_eq!(h.right, Some(0.0));
    }

    #[test]
    fn success_rate_pairs_opposite_sides() {
        // ½ (0.5 · 1.0 + 1.0 · 0.25) = 0.375; the unpaired product ½ (0.5·0.25 + 1·1) would be 0.5625.
        let reach = PerSide {
            left: Some(0.5),
            right: Some(1.0),
        };
        let hold = PerSide {
            left: Some(0.25),
            right: Some(1.0),
        };
        assert_close(success_rate(reach, hold).unwrap(), 0.375);
        let partial = PerSide {
            left: None,
            right: Some(1.0),
        };
        assert_eq!(success_rate(reach, partial), None);
    }

    #[test]
    fn wrong_task_is_an_error() {
        let rec = RecordBuilder::new(Task::Hold, vec![true], 1).zeros();
        assert!(matches!(
            reach_success_rate_per_side(&rec),
            Err(MetricError::WrongTask { .. })
        ));
    }
}
