//! `trajectories.parquet`: joint and hand positions of evaluation trials, for figures.

use std::path::Path;
use std::sync::Arc;

use arrow_array::{BooleanArray, Float64Array, Int64Array, RecordBatch, StringArray};
use arrow_schema::{DataType, Field, Schema, SchemaRef};

use super::column::{float64, int64, run_key_arrays, run_key_fields, utf8, Columns};
use super::io::ParquetTable;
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

/// The position columns, in file order.
const POSITION_COLUMNS: [&str; 8] = [
    "shoulder_x_m",
    "shoulder_y_m",
    "elbow_x_m",
    "elbow_y_m",
    "hand_x_m",
    "hand_y_m",
    "target_x_m",
    "target_y_m",
];

impl TrajectoryRow {
    fn positions(&self) -> [f64; 8] {
        [
            self.shoulder_x_m,
            self.shoulder_y_m,
            self.elbow_x_m,
            self.elbow_y_m,
            self.hand_x_m,
            self.hand_y_m,
            self.target_x_m,
            self.target_y_m,
        ]
    }
}

impl ParquetTable for TrajectoryRow {
    const FILE_NAME: &'static str = "trajectories.parquet";

    fn schema() -> SchemaRef {
        let mut fields = run_key_fields();
        fields.push(utf8("task", false));
        fields.push(int64("trial", false));
        fields.push(Field::new("left_active", DataType::Boolean, false));
        fields.push(int64("target_index", true));
        fields.push(int64("step", false));
        fields.push(utf8("hand", false));
        fields.extend(POSITION_COLUMNS.iter().map(|n| float64(n, false)));
        Arc::new(Schema::new(fields))
    }

    fn to_batch(rows: &[Self]) -> Result<RecordBatch, SchemaError> {
        let mut cols = run_key_arrays(rows.iter().map(|r| &r.key));
        cols.push(Arc::new(StringArray::from_iter_values(
            rows.iter().map(|r| r.task.as_str()),
        )));
        cols.push(Arc::new(Int64Array::from_iter_values(
            rows.iter().map(|r| i64::from(r.trial)),
        )));
        cols.push(Arc::new(BooleanArray::from_iter(
            rows.iter().map(|r| Some(r.left_active)),
        )));
        cols.push(Arc::new(Int64Array::from_iter(
            rows.iter().map(|r| r.target_index.map(i64::from)),
        )));
        cols.push(Arc::new(Int64Array::from_iter_values(
            rows.iter().map(|r| i64::from(r.step)),
        )));
        cols.push(Arc::new(StringArray::from_iter_values(
            rows.iter().map(|r| r.hand.as_str()),
        )));
        for i in 0..POSITION_COLUMNS.len() {
            cols.push(Arc::new(Float64Array::from_iter_values(
                rows.iter().map(|r| r.positions()[i]),
            )));
        }
        RecordBatch::try_new(Self::schema(), cols).map_err(|source| SchemaError::Arrow {
            op: "trajectories batch",
            source,
        })
    }

    fn from_batch(batch: &RecordBatch, path: &Path) -> Result<Vec<Self>, SchemaError> {
        let c = Columns::new(batch, path);
        let keys = c.run_keys()?;
        let task = c.parsed("task", parse_task)?;
        let trial = c.u32("trial")?;
        let left_active = c.bool("left_active")?;
        let target_index = c.opt_i64("target_index")?;
        let step = c.u32("step")?;
        let hand = c.parsed("hand", Hand::parse)?;
        let mut pos = Vec::with_capacity(POSITION_COLUMNS.len());
        for name in POSITION_COLUMNS {
            pos.push(c.f64(name)?);
        }
        keys.into_iter()
            .enumerate()
            .map(|(i, k)| {
                let target_index = target_index[i]
                    .map(|v| {
                        u32::try_from(v).map_err(|_| SchemaError::BadValue {
                            path: path.to_path_buf(),
                            column: "target_index",
                            row: i,
                            detail: format!("{v} out of range"),
                        })
                    })
                    .transpose()?;
                Ok(TrajectoryRow {
                    key: k,
                    task: task[i],
                    trial: trial[i],
                    left_active: left_active[i],
                    target_index,
                    step: step[i],
                    hand: hand[i],
                    shoulder_x_m: pos[0][i],
                    shoulder_y_m: pos[1][i],
                    elbow_x_m: pos[2][i],
                    elbow_y_m: pos[3][i],
                    hand_x_m: pos[4][i],
                    hand_y_m: pos[5][i],
                    target_x_m: pos[6][i],
                    target_y_m: pos[7][i],
                })
            })
            .collect()
    }
}
