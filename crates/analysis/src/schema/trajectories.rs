//! `trajectories.parquet`: joint and hand positions of evaluation trials, for figures.

use std::path::Path;

use arrow_array::RecordBatch;

use super::column::ColumnList;
use super::io::ParquetTable;
use super::read::Columns;
use super::run_key::RunKey;
use crate::error::SchemaError;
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

fn parse_task(s: &str) -> Option<Task> {
    [Task::Reach, Task::Hold]
        .into_iter()
        .find(|t| t.as_str() == s)
}

/// One row of `trajectories.parquet`: one hand of one trial at one step. Columns `run_id, model,
/// delay_steps, energy_lambda, noise_k, seed, task, trial, left_active, target_index, step, hand,
/// shoulder_x_m, shoulder_y_m, elbow_x_m, elbow_y_m, hand_x_m, hand_y_m, target_x_m, target_y_m`,
/// all positions in the world frame (m).
#[derive(Debug, Clone, PartialEq)]
pub struct TrajectoryRow {
    /// The run's identity columns (the file's first six).
    pub key: RunKey,
    /// `"reach"` or `"hold"`.
    pub task: Task,
    /// Trial index b within the rollout.
    pub trial: u32,
    /// Whether the left hand is the active one in this trial.
    pub left_active: bool,
    /// Index 0..8 of the active hand's reach target; null in hold trials.
    pub target_index: Option<u32>,
    /// Step: 0 = s_0 (after reset), t = s_t.
    pub step: u32,
    /// Which hand this row describes.
    pub hand: Hand,
    /// Shoulder x (m).
    pub shoulder_x_m: f64,
    /// Shoulder y (m).
    pub shoulder_y_m: f64,
    /// Elbow x (m).
    pub elbow_x_m: f64,
    /// Elbow y (m).
    pub elbow_y_m: f64,
    /// Hand x (m).
    pub hand_x_m: f64,
    /// Hand y (m).
    pub hand_y_m: f64,
    /// This hand's target x (m) (its start for the resting hand and in hold trials).
    pub target_x_m: f64,
    /// This hand's target y (m).
    pub target_y_m: f64,
}

impl ParquetTable for TrajectoryRow {
    const FILE_NAME: &'static str = "trajectories.parquet";

    fn columns() -> ColumnList<Self> {
        ColumnList::<Self>::new()
            .run_key(|r: &Self| &r.key)
            .text("task", |r| r.task.as_str())
            .column("trial", |r| i64::from(r.trial))
            .column("left_active", |r| r.left_active)
            .column("target_index", |r| r.target_index.map(i64::from))
            .column("step", |r| i64::from(r.step))
            .text("hand", |r| r.hand.as_str())
            .column("shoulder_x_m", |r| r.shoulder_x_m)
            .column("shoulder_y_m", |r| r.shoulder_y_m)
            .column("elbow_x_m", |r| r.elbow_x_m)
            .column("elbow_y_m", |r| r.elbow_y_m)
            .column("hand_x_m", |r| r.hand_x_m)
            .column("hand_y_m", |r| r.hand_y_m)
            .column("target_x_m", |r| r.target_x_m)
            .column("target_y_m", |r| r.target_y_m)
    }

    fn from_batch(batch: &RecordBatch, path: &Path) -> Result<Vec<Self>, SchemaError> {
        let c = Columns::new(batch, path);
        let keys = c.run_keys()?;
        let task = c.parsed("task", parse_task)?;
        let trial = c.u32("trial")?;
        let left_active = c.bool("left_active")?;
        let target_index = c.opt_u32("target_index")?;
        let step = c.u32("step")?;
        let hand = c.parsed("hand", Hand::parse)?;
        let shoulder_x = c.f64("shoulder_x_m")?;
        let shoulder_y = c.f64("shoulder_y_m")?;
        let elbow_x = c.f64("elbow_x_m")?;
        let elbow_y = c.f64("elbow_y_m")?;
        let hand_x = c.f64("hand_x_m")?;
        let hand_y = c.f64("hand_y_m")?;
        let target_x = c.f64("target_x_m")?;
        let target_y = c.f64("target_y_m")?;
        Ok(keys
            .into_iter()
            .enumerate()
            .map(|(i, key)| TrajectoryRow {
                key,
                task: task[i],
                trial: trial[i],
                left_active: left_active[i],
                target_index: target_index[i],
                step: step[i],
                hand: hand[i],
                shoulder_x_m: shoulder_x[i],
                shoulder_y_m: shoulder_y[i],
                elbow_x_m: elbow_x[i],
                elbow_y_m: elbow_y[i],
                hand_x_m: hand_x[i],
                hand_y_m: hand_y[i],
                target_x_m: target_x[i],
                target_y_m: target_y[i],
            })
            .collect())
    }
}
