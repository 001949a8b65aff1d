//! `trajectories.parquet`: joint and hand positions of evaluation trials, for figures.

use super::row::{parquet_row, stored_as_text};
use super::run_key::RunKey;
use plant::Task;

/// Which hand a trajectory row describes, column `hand` (`"left"` / `"right"`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Hand {
    /// The left arm (shoulder at (−0.2, 0) m).
    Left,
    /// The right arm (shoulder at (+0.2, 0) m).
    Right,
}

impl Hand {
    /// The column value.
    pub fn as_str(self) -> &'static str {
        match self {
            Hand::Left => "left",
            Hand::Right => "right",
        }
    }

    /// Parses a column value.
    pub fn parse(s: &str) -> Option<Self> {
        [Hand::Left, Hand::Right]
            .into_iter()
            .find(|h| h.as_str() == s)
    }
}

stored_as_text! {
    Hand => Hand::parse,
}

parquet_row! {
    /// One row of `trajectories.parquet`: one hand of one trial at one step. Columns `run_id, model,
    /// delay_steps, energy_lambda, noise_k, seed, task, trial, left_active, target_index, step, hand,
    /// shoulder_x_m, shoulder_y_m, elbow_x_m, elbow_y_m, hand_x_m, hand_y_m, target_x_m, target_y_m`,
    /// all positions in the world frame (m).
    #[derive(Debug, Clone, PartialEq)]
    pub struct TrajectoryRow in "trajectories.parquet" {
        /// The run's identity columns (the file's first six).
        key: RunKey,
        /// `"reach"` or `"hold"`.
        task: Task,
        /// Trial index b within the rollout.
        trial: u32,
        /// Whether the left hand is the active one in this trial.
        left_active: bool,
        /// Index 0..8 of the active hand's reach target; null in hold trials.
        target_index: Option<u32>,
        /// Step: 0 = s_0 (after reset), t = s_t.
        step: u32,
        /// Which hand this row describes.
        hand: Hand,
        /// Shoulder x (m).
        shoulder_x_m: f64,
        /// Shoulder y (m).
        shoulder_y_m: f64,
        /// Elbow x (m).
        elbow_x_m: f64,
        /// Elbow y (m).
        elbow_y_m: f64,
        /// Hand x (m).
        hand_x_m: f64,
        /// Hand y (m).
        hand_y_m: f64,
        /// This hand's target x (m) (its start for the resting hand and in hold trials).
        target_x_m: f64,
        /// This hand's target y (m).
        target_y_m: f64,
    }
}
