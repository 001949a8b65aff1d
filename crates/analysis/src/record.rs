//! The plain-data record of one evaluation rollout, filled step by step by the rollout code and
//! read by every metric (docs/protocol.md §5).
//!
//! # Layout
//! A rollout has `trials` B trials of `steps` T steps. Per-trial vectors have length B, index `b`.
//! Per-step vectors have length T·B, index `t·B + b`, and hold the sample s_{t+1} (the state after
//! step t), so entry `t = 0` is s_1 and entry `t = T − 1` is the final state s_T; s_0 (the reset
//! state) is not stored (its hand positions are the starts). Commands and taps at index `t·B + b`
//! are those emitted at step t (u(t), which moved the plant from s_t to s_{t+1}).
//! Positions and velocities are in the world frame (m, m/s).
//!
//! "Active" and "rest" follow `left_active[b]`: in a left-active trial the active hand is the
//! left one. [`RolloutRecord::push_step`] takes both hands' (B, 2) values in row-major order, as
//! `tensor.flatten_all()?.to_vec1::<f32>()?` gives them, and picks active and rest per trial.

use crate::error::MetricError;

use controllers::COMMANDS;
use plant::Task;

/// Per-trial description of a rollout (everything known before step 0).
#[derive(Debug, Clone, PartialEq)]
pub struct TrialLayout {
    /// `true` where the left hand is active, length B.
    pub left_active: Vec<bool>,
    /// Index 0..8 of the active hand's target on reach trials, `None` on hold trials, length B.
    pub target_index: Vec<Option<usize>>,
    /// Start (s_0 position) of the active hand, world frame (m), length B.
    pub active_start_m: Vec<[f64; 2]>,
    /// Target of the active hand, world frame (m), length B; equals the start in hold trials.
    pub active_target_m: Vec<[f64; 2]>,
    /// Start (and target) of the resting hand, world frame (m), length B.
    pub rest_start_m: Vec<[f64; 2]>,
}

/// Contribution taps of the two hemispheres, for the contralaterality index (docs/protocol.md §2,
/// §5).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TapRecord {
    /// v_L = W_L h_L per step and trial, length T·B, index `t·B + b`, 12 muscles in u's order.
    pub left: Vec<[f64; COMMANDS]>,
    /// v_R = W_R h_R per step and trial, layout as `left`.
    pub right: Vec<[f64; COMMANDS]>,
}

/// One step's values of all B trials, each a row-major (B, ·) slice.
#[derive(Debug, Clone, Copy)]
pub struct StepInput<'a, F> {
    /// Left hand position after the step, world frame (m), (B, 2).
    pub left_hand_m: &'a [F],
    /// Right hand position after the step, world frame (m), (B, 2).
    pub right_hand_m: &'a [F],
    /// Left hand velocity after the step, world frame (m/s), (B, 2).
    pub left_velocity_m_s: &'a [F],
    /// Right hand velocity after the step, world frame (m/s), (B, 2).
    pub right_velocity_m_s: &'a [F],
    /// The command u(t) before motor noise, (B, 12).
    pub command: &'a [F],
    /// The taps (v_L, v_R) of this step, each (B, 12); `None` for the monolithic model. Either
    /// every step of a rollout has taps or none has.
    pub taps: Option<(&'a [F], &'a [F])>,
}

/// The record of one evaluation rollout; see the module documentation for the layout.
#[derive(Debug, Clone, PartialEq)]
pub struct RolloutRecord {
    /// The task of every trial.
    pub task: Task,
    /// Number of trials B.
    pub trials: usize,
    /// Number of steps recorded so far (T once the rollout is finished).
    pub steps: usize,
    /// Per-trial layout (length-B vectors).
    pub layout: TrialLayout,
    /// Active hand position of s_{t+1}, world frame (m), T·B.
    pub active_position_m: Vec<[f64; 2]>,
    /// Resting hand position of s_{t+1}, world frame (m), T·B.
    pub rest_position_m: Vec<[f64; 2]>,
    /// Active hand velocity of s_{t+1} from the plant state, world frame (m/s), T·B.
    pub active_velocity_m_s: Vec<[f64; 2]>,
    /// Command u(t) before motor noise, T·B rows of 12 in u's order.
    pub command: Vec<[f64; COMMANDS]>,
    /// Contribution taps, `None` when the controller has none (monolithic).
    pub taps: Option<TapRecord>,
}

impl RolloutRecord {
    /// An empty record for B = `layout.left_active.len()` trials, with room for `expected_steps`.
    ///
    /// # Errors
    /// [`MetricError::Layout`] if the layout's vectors differ in length or B = 0.
    pub fn new(
        task: Task,
        layout: TrialLayout,
        expected_steps: usize,
        with_taps: bool,
    ) -> Result<Self, MetricError> {
        let trials = layout.left_active.len();
        let lens = [
            ("target_index", layout.target_index.len()),
            ("active_start_m", layout.active_start_m.len()),
            ("active_target_m", layout.active_target_m.len()),
            ("rest_start_m", layout.rest_start_m.len()),
        ];
        if trials == 0 {
            return Err(MetricError::Layout {
                field: "left_active",
                expected: 1,
                actual: 0,
            });
        }
        check_lengths(lens, trials, |field, expected, actual| {
            MetricError::Layout {
                field,
                expected,
                actual,
            }
        })?;
        let n = expected_steps * trials;
        Ok(Self {
            task,
            trials,
            steps: 0,
            layout,
            active_position_m: Vec::with_capacity(n),
            rest_position_m: Vec::with_capacity(n),
            active_velocity_m_s: Vec::with_capacity(n),
            command: Vec::with_capacity(n),
            taps: with_taps.then(|| TapRecord {
                left: Vec::with_capacity(n),
                right: Vec::with_capacity(n),
            }),
        })
    }

    /// Appends one step (the sample s_{t+1} and the command u(t)) of all B trials.
    ///
    /// # Errors
    /// [`MetricError::StepShape`] if a slice is not B·2 or B·12 long, [`MetricError::Taps`] if
    /// taps are given to a record made without them or missing from one made with them.
    pub fn push_step<F: Copy + Into<f64>>(
        &mut self,
        step: StepInput<'_, F>,
    ) -> Result<(), MetricError> {
        let b = self.trials;
        let check = |field: &'static str, slice: &[F], width: usize| {
            if slice.len() == b * width {
                Ok(())
            } else {
                Err(MetricError::StepShape {
                    field,
                    trials: b,
                    width,
                    len: slice.len(),
                })
            }
        };
        check("left_hand_m", step.left_hand_m, 2)?;
        check("right_hand_m", step.right_hand_m, 2)?;
        check("left_velocity_m_s", step.left_velocity_m_s, 2)?;
        check("right_velocity_m_s", step.right_velocity_m_s, 2)?;
        check("command", step.command, COMMANDS)?;
        match (&self.taps, step.taps) {
            (Some(_), Some((l, r))) => {
                check("taps.left", l, COMMANDS)?;
                check("taps.right", r, COMMANDS)?;
            }
            (None, None) => {}
            (has, _) => {
                return Err(MetricError::Taps {
                    record_has_taps: has.is_some(),
                    step: self.steps,
                })
            }
        }
        let pair = |s: &[F], i: usize| [s[2 * i].into(), s[2 * i + 1].into()];
        let row = |s: &[F], i: usize| -> [f64; COMMANDS] {
            std::array::from_fn(|j| s[COMMANDS * i + j].into())
        };
        for i in 0..b {
            let (active, rest, vel) = if self.layout.left_active[i] {
                (step.left_hand_m, step.right_hand_m, step.left_velocity_m_s)
            } else {
                (step.right_hand_m, step.left_hand_m, step.right_velocity_m_s)
            };
            self.active_position_m.push(pair(active, i));
            self.rest_position_m.push(pair(rest, i));
            self.active_velocity_m_s.push(pair(vel, i));
            self.command.push(row(step.command, i));
        }
        if let (Some(taps), Some((l, r))) = (&mut self.taps, step.taps) {
            for i in 0..b {
                taps.left.push(row(l, i));
                taps.right.push(row(r, i));
            }
        }
        self.steps += 1;
        Ok(())
    }

    /// Checks that every per-step vector holds `steps · trials` entries and that T ≥ 1.
    ///
    /// # Errors
    /// [`MetricError::Length`] naming the first inconsistent field, [`MetricError::Empty`] if no
    /// step was recorded.
    pub fn check(&self) -> Result<(), MetricError> {
        if self.steps == 0 {
            return Err(MetricError::Empty);
        }
        let n = self.steps * self.trials;
        let mut lens = vec![
            ("active_position_m", self.active_position_m.len()),
            ("rest_position_m", self.rest_position_m.len()),
            ("active_velocity_m_s", self.active_velocity_m_s.len()),
            ("command", self.command.len()),
        ];
        if let Some(taps) = &self.taps {
            lens.push(("taps.left", taps.left.len()));
            lens.push(("taps.right", taps.right.len()));
        }
        check_lengths(lens, n, |field, expected, actual| MetricError::Length {
            field,
            expected,
            actual,
        })?;
        let layout = [
            ("left_active", self.layout.left_active.len()),
            ("target_index", self.layout.target_index.len()),
            ("active_start_m", self.layout.active_start_m.len()),
            ("active_target_m", self.layout.active_target_m.len()),
            ("rest_start_m", self.layout.rest_start_m.len()),
        ];
        check_lengths(layout, self.trials, |field, expected, actual| {
            MetricError::Layout {
                field,
                expected,
                actual,
            }
        })?;
        Ok(())
    }

    /// Index of trial `b` at step `t` into the per-step vectors: `t·B + b`.
    #[inline]
    pub fn index(&self, t: usize, b: usize) -> usize {
        t * self.trials + b
    }

    /// Iterator over the T samples (index `t·B + b` for t = 0..T) of trial `b` in a per-step vector.
    pub fn trial_samples<'a, X>(&self, values: &'a [X], b: usize) -> impl Iterator<Item = &'a X> {
        let trials = self.trials;
        (0..self.steps).map(move |t| &values[t * trials + b])
    }
}

/// Checks that every `(field, length)` of `lens` has length `expected`; the first that does not
/// gives `error(field, expected, length)`.
fn check_lengths(
    lens: impl IntoIterator<Item = (&'static str, usize)>,
    expected: usize,
    error: fn(&'static str, usize, usize) -> MetricError,
) -> Result<(), MetricError> {
    match lens.into_iter().find(|&(_, len)| len != expected) {
        Some((field, len)) => Err(error(field, expected, len)),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn layout(b: usize) -> TrialLayout {
        TrialLayout {
            left_active: (0..b).map(|i| i < b / 2).collect(),
            target_index: vec![None; b],
            active_start_m: vec![[0.0; 2]; b],
            active_target_m: vec![[0.0; 2]; b],
            rest_start_m: vec![[0.0; 2]; b],
        }
    }

    #[test]
    fn push_step_picks_active_hand_per_trial() {
        let mut rec = RolloutRecord::new(Task::Hold, layout(2), 1, false).unwrap();
        // Trial 0 left-active, trial 1 right-active.
        let left = [1.0f32, 2.0, 3.0, 4.0];
        let right = [5.0f32, 6.0, 7.0, 8.0];
        let lv = [0.1f32, 0.2, 0.3, 0.4];
        let rv = [0.5f32, 0.6, 0.7, 0.8];
        let cmd: Vec<f32> = (0..24).map(|i| i as f32).collect();
        rec.push_step(StepInput {
            left_hand_m: &left,
            right_hand_m: &right,
            left_velocity_m_s: &lv,
            right_velocity_m_s: &rv,
            command: &cmd,
            taps: None,
        })
        .unwrap();
        rec.check().unwrap();
        assert_eq!(rec.active_position_m, vec![[1.0, 2.0], [7.0, 8.0]]);
        assert_eq!(rec.rest_position_m, vec![[5.0, 6.0], [3.0, 4.0]]);
        assert_eq!(rec.active_velocity_m_s[0], [0.1f32 as f64, 0.2f32 as f64]);
        assert_eq!(rec.active_velocity_m_s[1], [0.7f32 as f64, 0.8f32 as f64]);
        assert_eq!(rec.command[1][0], 12.0);
        assert_eq!(rec.command[1][11], 23.0);
    }

    #[test]
    fn push_step_rejects_wrong_shapes_and_taps() {
        let mut rec = RolloutRecord::new(Task::Hold, layout(2), 1, true).unwrap();
        let two = [0.0f64; 4];
        let cmd = [0.0f64; 24];
        let bad = rec.push_step(StepInput {
            left_hand_m: &two[..3],
            right_hand_m: &two,
            left_velocity_m_s: &two,
            right_velocity_m_s: &two,
            command: &cmd,
            taps: Some((&cmd, &cmd)),
        });
        assert!(matches!(bad, Err(MetricError::StepShape { len: 3, .. })));
        let no_taps = rec.push_step(StepInput {
            left_hand_m: &two,
            right_hand_m: &two,
            left_velocity_m_s: &two,
            right_velocity_m_s: &two,
            command: &cmd,
            taps: None,
        });
        assert!(matches!(no_taps, Err(MetricError::Taps { .. })));
        assert!(matches!(rec.check(), Err(MetricError::Empty)));
    }
}
