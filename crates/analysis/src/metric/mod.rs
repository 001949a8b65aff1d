//! The metrics of docs/protocol.md §5, each a small function of one or more [`RolloutRecord`]s.
//!
//! Conventions: every variance is the population variance over the samples s_1 … s_T of a trial
//! (divide by T); "final" is s_T; per-trial values are averaged over trials (or over a side's
//! trials). A metric returns `Ok(None)` when it is undefined (no trial on a side), never NaN for
//! finite input; an `Err` means the record does not fit the metric (wrong task, no taps, bad shape).
//!
//! - [`success`]: reach and hold success rates per side, and the factorised success rate SR.
//! - [`kinematics`]: endpoint error, trajectory error, movement variance, hold variance, rest drift.
//! - [`effort`]: energetic cost and the co-contraction index CCI.
//! - [`hemisphere`]: the contralaterality index CI, the per-arm error e_arm and the DDI.

pub(crate) mod effort;
pub(crate) mod hemisphere;
pub(crate) mod kinematics;
pub(crate) mod success;

use crate::error::MetricError;
use crate::record::RolloutRecord;
use plant::Task;

/// Reach success threshold on the final endpoint error ‖p(T) − target‖ (m) [paper,
/// docs/protocol.md §5].
pub(crate) const REACH_TOLERANCE_M: f64 = 0.02;
/// Hold success threshold on Var_t(x) + Var_t(y) of the active hand (m²) [paper,
/// docs/protocol.md §5].
pub(crate) const HOLD_VARIANCE_THRESHOLD_M2: f64 = 2.5e-5;
/// Regulariser of the CCI, CI and DDI ratios' denominators (same unit as the numerator) [§5].
pub(crate) const RATIO_EPS: f64 = 1e-8;

/// A rate or mean computed separately over the left-active and the right-active trials.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PerSide {
    /// Over the trials whose active hand is the left one; `None` if there are none.
    pub left: Option<f64>,
    /// Over the trials whose active hand is the right one; `None` if there are none.
    pub right: Option<f64>,
}

/// Fails unless `rec` is a well-formed record of `task`.
pub(crate) fn expect_task(
    rec: &RolloutRecord,
    task: Task,
    metric: &'static str,
) -> Result<(), MetricError> {
    rec.check()?;
    if rec.task != task {
        return Err(MetricError::WrongTask {
            metric,
            expected: task,
            actual: rec.task,
        });
    }
    Ok(())
}

/// Mean of an iterator, `None` if it is empty.
pub(crate) fn mean(values: impl IntoIterator<Item = f64>) -> Option<f64> {
    let (sum, n) = values
        .into_iter()
        .fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    (n > 0).then(|| sum / n as f64)
}

/// Population variance Var_t(x) + Var_t(y) of 2-vectors (two-pass; divides by the count).
pub(crate) fn planar_variance(samples: &[[f64; 2]]) -> f64 {
    let n = samples.len() as f64;
    let mx = samples.iter().map(|p| p[0]).sum::<f64>() / n;
    let my = samples.iter().map(|p| p[1]).sum::<f64>() / n;
    samples
        .iter()
        .map(|p| (p[0] - mx).powi(2) + (p[1] - my).powi(2))
        .sum::<f64>()
        / n
}

/// Euclidean distance between two points (m).
pub(crate) fn distance(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// The T samples of trial `b` of a per-step vector, copied in step order.
pub(crate) fn trial_series<X: Copy>(rec: &RolloutRecord, values: &[X], b: usize) -> Vec<X> {
    rec.trial_samples(values, b).copied().collect()
}

/// Mean of `per_trial(b)` over the trials with `left_active[b] == left`.
pub(crate) fn side_mean(
    rec: &RolloutRecord,
    left: bool,
    mut per_trial: impl FnMut(usize) -> f64,
) -> Option<f64> {
    mean(
        (0..rec.trials)
            .filter(|&b| rec.layout.left_active[b] == left)
            .map(&mut per_trial),
    )
}

#[cfg(test)]
pub(crate) mod testutil {
    //! Hand-built records for the metric tests.
    use crate::record::{RolloutRecord, TapRecord, TrialLayout};
    use controllers::COMMANDS;
    use plant::Task;

    /// A record with explicit per-trial layout and per-step data (index t·B + b).
    pub struct RecordBuilder {
        pub task: Task,
        pub left_active: Vec<bool>,
        pub start: Vec<[f64; 2]>,
        pub target: Vec<[f64; 2]>,
        pub rest_start: Vec<[f64; 2]>,
        pub steps: usize,
    }

    impl RecordBuilder {
        pub fn new(task: Task, left_active: Vec<bool>, steps: usize) -> Self {
            let b = left_active.len();
            Self {
                task,
                left_active,
                start: vec![[0.0; 2]; b],
                target: vec![[0.0; 2]; b],
                rest_start: vec![[0.0; 2]; b],
                steps,
            }
        }

        /// The record with all per-step data zero (positions at the origin).
        pub fn zeros(&self) -> RolloutRecord {
            let b = self.left_active.len();
            let n = b * self.steps;
            RolloutRecord {
                task: self.task,
                trials: b,
                steps: self.steps,
                layout: TrialLayout {
                    left_active: self.left_active.clone(),
                    target_index: vec![None; b],
                    active_start_m: self.start.clone(),
                    active_target_m: self.target.clone(),
                    rest_start_m: self.rest_start.clone(),
                },
                active_position_m: vec![[0.0; 2]; n],
                rest_position_m: vec![[0.0; 2]; n],
                active_velocity_m_s: vec![[0.0; 2]; n],
                command: vec![[0.0; COMMANDS]; n],
                taps: None,
            }
        }

        /// As [`RecordBuilder::zeros`] but with zero taps.
        pub fn zeros_with_taps(&self) -> RolloutRecord {
            let mut r = self.zeros();
            let n = r.command.len();
            r.taps = Some(TapRecord {
                left: vec![[0.0; COMMANDS]; n],
                right: vec![[0.0; COMMANDS]; n],
            });
            r
        }
    }

    pub fn assert_close(a: f64, b: f64) {
        assert!(
            (a - b).abs() <= 1e-12 * (1.0 + b.abs()),
            "{a} != {b} (diff {})",
            a - b
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn planar_variance_by_hand() {
        // x = 0, 2, 4, 6 mm: mean 3 mm, squared deviations 9, 1, 1, 9 mm² -> 5 mm² = 5e-6 m².
        // y = 1, 1, 3, 3 mm: mean 2 mm, squared deviations all 1 mm² -> 1e-6 m².
        let s = [
            [0.000, 0.001],
            [0.002, 0.001],
            [0.004, 0.003],
            [0.006, 0.003],
        ];
        testutil::assert_close(planar_variance(&s), 6e-6);
    }

    #[test]
    fn mean_of_nothing_is_none() {
        assert_eq!(mean(std::iter::empty()), None);
        assert_eq!(mean([1.0, 2.0, 6.0]), Some(3.0));
    }
}
