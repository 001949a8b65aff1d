//! Kinematic metrics of the active and the resting hand (docs/protocol.md §5), averaged over
//! trials.

use super::{distance, expect_task, mean, planar_variance, trial_series};
use crate::error::MetricError;
use crate::record::RolloutRecord;
use plant::Task;

/// Endpoint error (m): ‖p(s_T) − target‖ of the active hand, mean over all reach trials.
///
/// # Errors
/// [`MetricError::WrongTask`] unless `rec` is a reach rollout; record shape errors.
pub(crate) fn endpoint_error_m(rec: &RolloutRecord) -> Result<Option<f64>, MetricError> {
    expect_task(rec, Task::Reach, "endpoint_error_m")?;
    let last = rec.steps - 1;
    Ok(mean((0..rec.trials).map(|b| {
        distance(
            rec.active_position_m[rec.index(last, b)],
            rec.layout.active_target_m[b],
        )
    })))
}

/// Perpendicular distance (m) from `p` to the infinite line through `a` and `b` (`a ≠ b`):
/// |(b − a) × (p − a)| / ‖b − a‖.
pub(crate) fn distance_to_line_m(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    (dx * (p[1] - a[1]) - dy * (p[0] - a[0])).abs() / dx.hypot(dy)
}

/// Trajectory error (m): the perpendicular distance of the active hand from the infinite line
/// through its start and its target, mean over the samples s_1 … s_T of a trial, then over all
/// reach trials [choice: line, all samples; docs/protocol.md §5].
///
/// # Errors
/// [`MetricError::DegenerateLine`] if a trial's target is at its start;
/// [`MetricError::WrongTask`] unless `rec` is a reach rollout; record shape errors.
pub(crate) fn trajectory_error_m(rec: &RolloutRecord) -> Result<Option<f64>, MetricError> {
    expect_task(rec, Task::Reach, "trajectory_error_m")?;
    let mut per_trial = Vec::with_capacity(rec.trials);
    for b in 0..rec.trials {
        let (a, t) = (rec.layout.active_start_m[b], rec.layout.active_target_m[b]);
        if a == t {
            return Err(MetricError::DegenerateLine {
                trial: b,
                start_m: a,
            });
        }
        let d = mean(
            rec.trial_samples(&rec.active_position_m, b)
                .map(|&p| distance_to_line_m(p, a, t)),
        );
        per_trial.extend(d);
    }
    Ok(mean(per_trial))
}

/// Movement variance (m²/s²): `scale` · (Var_t(vx) + Var_t(vy)) of the active hand's velocity
/// (from the plant state) over the samples s_1 … s_T of a reach trial, mean over trials.
/// `scale` is `movement_variance_scale`, [`MOVEMENT_VARIANCE_SCALE`] = 0.1 by default [paper].
///
/// # Errors
/// [`MetricError::WrongTask`] unless `rec` is a reach rollout; record shape errors.
pub(crate) fn movement_variance_m2_s2(
    rec: &RolloutRecord,
    scale: f64,
) -> Result<Option<f64>, MetricError> {
    expect_task(rec, Task::Reach, "movement_variance_m2_s2")?;
    Ok(mean((0..rec.trials).map(|b| {
        scale * planar_variance(&trial_series(rec, &rec.active_velocity_m_s, b))
    })))
}

/// Hold variance (m²): Var_t(x) + Var_t(y) of the active hand over the samples s_1 … s_T of a
/// hold trial, mean over trials.
///
/// # Errors
/// [`MetricError::WrongTask`] unless `rec` is a hold rollout; record shape errors.
pub(crate) fn hold_variance_m2(rec: &RolloutRecord) -> Result<Option<f64>, MetricError> {
    expect_task(rec, Task::Hold, "hold_variance_m2")?;
    Ok(mean((0..rec.trials).map(|b| {
        planar_variance(&trial_series(rec, &rec.active_position_m, b))
    })))
}

/// Resting-hand drift (m): ‖p_rest − start_rest‖ averaged over the samples s_1 … s_T and the
/// trials, in either task (beyond the study: columns `rest_drift_reach_m`, `rest_drift_hold_m`).
///
/// # Errors
/// Record shape errors.
pub(crate) fn rest_drift_m(rec: &RolloutRecord) -> Result<Option<f64>, MetricError> {
    rec.check()?;
    Ok(mean((0..rec.trials).filter_map(|b| {
        let start = rec.layout.rest_start_m[b];
        mean(
            rec.trial_samples(&rec.rest_position_m, b)
                .map(|&p| distance(p, start)),
        )
    })))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metric::testutil::{assert_close, RecordBuilder};

    #[test]
    fn straight_reach_with_known_perpendicular_error() {
        // One trial along +x from (0.1, 0.4) to (0.18, 0.4); samples 1, 3, 2 cm off the line
        // (one below it) -> mean 2 cm. The final sample (0.20, 0.42) is 0.02·√2 m from the target.
        let mut b = RecordBuilder::new(Task::Reach, vec![false], 3);
        b.start = vec![[0.1, 0.4]];
        b.target = vec![[0.18, 0.4]];
        let mut rec = b.zeros();
        rec.active_position_m = vec![[0.12, 0.41], [0.14, 0.37], [0.20, 0.42]];
        assert_close(trajectory_error_m(&rec).unwrap().unwrap(), 0.02);
        assert_close(endpoint_error_m(&rec).unwrap().unwrap(), 0.02 * 2f64.sqrt());
    }

    #[test]
    fn diagonal_line_distance_and_beyond_the_target() {
        // Line through (0,0) and (1,1): (1,0) is 1/√2 away; (3,3), past the target, is on the line.
        assert_close(
            distance_to_line_m([1.0, 0.0], [0.0, 0.0], [1.0, 1.0]),
            0.5f64.sqrt(),
        );
        assert_close(distance_to_line_m([3.0, 3.0], [0.0, 0.0], [1.0, 1.0]), 0.0);
        // Two trials with different lines: trial 0 along y (distance 0.03), trial 1 along the
        // diagonal (distance 1/√2 · 0.02): mean of the two.
        let mut b = RecordBuilder::new(Task::Reach, vec![true, false], 1);
        b.start = vec![[0.0, 0.0], [0.0, 0.0]];
        b.target = vec![[0.0, 0.08], [0.05, 0.05]];
        let mut rec = b.zeros();
        rec.active_position_m = vec![[0.03, 0.02], [0.02, 0.0]];
        let want = 0.5 * (0.03 + 0.02 * 0.5f64.sqrt());
        assert_close(trajectory_error_m(&rec).unwrap().unwrap(), want);
    }

    #[test]
    fn degenerate_line_is_an_error() {
        let rec = RecordBuilder::new(Task::Reach, vec![true], 1).zeros();
        assert!(matches!(
            trajectory_error_m(&rec),
            Err(MetricError::DegenerateLine { trial: 0, .. })
        ));
    }

    #[test]
    fn movement_variance_by_hand() {
        // vx = 0, 0.2, 0.4, 0.2 m/s: mean 0.2, Var = (0.04 + 0 + 0.04 + 0)/4 = 0.02 m²/s²;
        // vy = 0.1, 0.1, −0.1, −0.1: Var = 0.01. Scaled by 0.1: 0.003; by 1: 0.03.
        let mut rec = RecordBuilder::new(Task::Reach, vec![true], 4).zeros();
        rec.active_velocity_m_s = vec![[0.0, 0.1], [0.2, 0.1], [0.4, -0.1], [0.2, -0.1]];
        assert_close(movement_variance_m2_s2(&rec, 0.1).unwrap().unwrap(), 0.003);
        assert_close(movement_variance_m2_s2(&rec, 1.0).unwrap().unwrap(), 0.03);
    }

    #[test]
    fn hold_variance_is_a_population_variance() {
        // Trial 0: x = 0, 2, 4, 6 mm, y fixed: 5e-6 m² (the sample variance would be 6.67e-6).
        // Trial 1: still: 0. Mean over trials: 2.5e-6 m².
        let mut rec = RecordBuilder::new(Task::Hold, vec![true, false], 4).zeros();
        for (t, x) in [0.0, 0.002, 0.004, 0.006].into_iter().enumerate() {
            rec.active_position_m[2 * t] = [x, 0.45];
            rec.active_position_m[2 * t + 1] = [0.18, 0.45];
        }
        assert_close(hold_variance_m2(&rec).unwrap().unwrap(), 2.5e-6);
    }

    #[test]
    fn rest_drift_by_hand() {
        // Trial 0 rests at (−0.18, 0.45): samples 3 mm and 5 mm away (3-4-5 triangle) -> 4 mm.
        // Trial 1 rests at (0.18, 0.45) and never moves -> 0. Mean 2 mm.
        let mut b = RecordBuilder::new(Task::Hold, vec![false, true], 2);
        b.rest_start = vec![[-0.18, 0.45], [0.18, 0.45]];
        let mut rec = b.zeros();
        rec.rest_position_m = vec![[-0.18, 0.453], [0.18, 0.45], [-0.177, 0.454], [0.18, 0.45]];
        assert_close(rest_drift_m(&rec).unwrap().unwrap(), 0.002);
    }
}
