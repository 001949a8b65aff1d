//! The reach and hold trials of docs/protocol.md §3 and §5, one definition shared by training,
//! validation and evaluation.
//!
//! A batch of B trials (B even): trials 0..B/2 have the left hand active, B/2..B the right.
//! - **Reach**: the active hand's target is one of 8 targets evenly spaced on a circle of radius
//!   r around its start (target k at angle k · 45°, k = 0 pointing to +x in the world), shown from
//!   t = 0; the resting hand's target is its own start; no loads.
//! - **Hold**: both targets are the starts; the active hand receives an endpoint force drawn
//!   i.i.d. from N(0, σ² I) in the world frame, redrawn every step ([`ForceSampling::PerStep`]) or
//!   once per trial ([`ForceSampling::PerTrial`]); the resting hand receives none.
//!
//! Context (B, 2) = [is_hold, left_is_active] as 0/1.
//!
//! Randomness (so that evaluation can use common random numbers):
//! - [`reach_training`] draws exactly B `u32` from the generator (`next_u32`), one per trial in
//!   trial order; the target index is its top 3 bits (exactly uniform over the 8 targets).
//! - [`reach_evaluation`] draws nothing.
//! - [`hold`] draws standard normals (`rand_distr::StandardNormal`, f64) in the order
//!   step-major, then trial, then (x, y): 2·B·T values for `PerStep`, 2·B for `PerTrial`, and
//!   scales them by σ (so the same seed gives the same force directions at every σ, also at σ = 0).
//!   Each standard normal takes one `u64` from the generator except for rare ziggurat rejections.

use candle_core::{DType, Device, Tensor};
use rand::Rng;
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::bimanual::{start_hand_world_m, Side};
use crate::checks;
use crate::error::{PlantError, Result};
use crate::params::TARGET_COUNT;

/// Which task a batch of trials (and a rollout of it) belongs to (docs/protocol.md §3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Task {
    /// Point-to-point reach to one of eight targets.
    Reach,
    /// Posture hold under random endpoint forces.
    Hold,
}

impl Task {
    /// The name used in Parquet columns: `"reach"` or `"hold"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Task::Reach => "reach",
            Task::Hold => "hold",
        }
    }
}

/// How the hold forces are drawn (config key `hold_force_sampling`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum ForceSampling {
    /// A new force every step (`"per_step"`, the protocol's default).
    #[default]
    PerStep,
    /// One constant force per trial (`"per_trial"`).
    PerTrial,
}

impl ForceSampling {
    /// The config spelling of every variant, in order.
    pub const NAMES: &'static [&'static str] = &["per_step", "per_trial"];

    /// The config spelling: `"per_step"` or `"per_trial"`.
    pub fn as_str(self) -> &'static str {
        match self {
            ForceSampling::PerStep => "per_step",
            ForceSampling::PerTrial => "per_trial",
        }
    }

    /// The variant spelled `name`, if any.
    pub fn from_name(name: &str) -> Option<Self> {
        [ForceSampling::PerStep, ForceSampling::PerTrial]
            .into_iter()
            .find(|f| f.as_str() == name)
    }
}

impl std::fmt::Display for ForceSampling {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A batch of B trials of one task, with every tensor the plant and the loss need.
#[derive(Debug, Clone)]
pub struct TrialBatch {
    /// The task.
    pub kind: Task,
    /// Number of trials B (even).
    pub batch: usize,
    /// Number of steps T of every trial.
    pub steps: usize,
    /// Per trial: is the left hand the active one (true for the first half).
    pub left_active: Vec<bool>,
    /// Per trial: the active hand's target index 0..8 (reach), `None` (hold).
    pub target_index: Vec<Option<usize>>,
    /// World goal of the left hand (m), (B, 2).
    pub goal_left_m: Tensor,
    /// World goal of the right hand (m), (B, 2).
    pub goal_right_m: Tensor,
    /// [is_hold, left_is_active] (1), (B, 2).
    pub context: Tensor,
    /// 1 where the left hand is active, else 0, (B, 1): select the active hand as
    /// `left ∘ mask + right ∘ (1 − mask)`.
    pub left_active_mask: Tensor,
    /// Host copy of `goal_left_m`, per trial (m).
    pub goal_left_host_m: Vec<[f64; 2]>,
    /// Host copy of `goal_right_m`, per trial (m).
    pub goal_right_host_m: Vec<[f64; 2]>,
    /// Reach radius (m) for reach batches.
    pub radius_m: Option<f64>,
    /// Force std σ (N) for hold batches.
    pub force_std_n: Option<f64>,
    /// Force sampling for hold batches.
    pub force_sampling: Option<ForceSampling>,
    /// World force on the active hand (N) per (step, trial): index `t * B + b` (`PerStep`) or `b`
    /// (`PerTrial`); empty for reach.
    active_force_host_n: Vec<[f64; 2]>,
    /// Per distinct load: (left (B, 2), right (B, 2)); one entry unless `PerStep`.
    loads: Vec<(Tensor, Tensor)>,
}

impl TrialBatch {
    /// World endpoint loads (N) at step t: (left (B, 2), right (B, 2)); zero for the resting hand
    /// and for reach trials.
    ///
    /// # Panics
    /// If `t >= steps`.
    pub fn load_world_n(&self, t: usize) -> (Tensor, Tensor) {
        assert!(
            t < self.steps,
            "load_world_n: step {t} of a {}-step trial",
            self.steps
        );
        let (l, r) = if self.loads.len() == 1 {
            &self.loads[0]
        } else {
            &self.loads[t]
        };
        (l.clone(), r.clone())
    }

    /// World force on the active hand of trial `b` at step `t` (N); [0, 0] for reach.
    pub fn active_force_world_n(&self, t: usize, b: usize) -> [f64; 2] {
        match (self.kind, self.force_sampling) {
            (Task::Reach, _) => [0.0, 0.0],
            (_, Some(ForceSampling::PerTrial)) => self.active_force_host_n[b],
            _ => self.active_force_host_n[t * self.batch + b],
        }
    }

    /// World goal of the active hand of trial `b` (m).
    pub fn active_goal_m(&self, b: usize) -> [f64; 2] {
        if self.left_active[b] {
            self.goal_left_host_m[b]
        } else {
            self.goal_right_host_m[b]
        }
    }
}

/// World position of reach target `index` (0..8) at `radius_m` around the start of `side` (m).
pub fn target_world_m(side: Side, index: usize, radius_m: f64) -> [f64; 2] {
    let start = start_hand_world_m(side);
    let angle = index as f64 * std::f64::consts::TAU / TARGET_COUNT as f64;
    [
        start[0] + radius_m * angle.cos(),
        start[1] + radius_m * angle.sin(),
    ]
}

fn check_batch(op: &'static str, batch: usize, steps: usize) -> Result<()> {
    if batch == 0 || !batch.is_multiple_of(2) {
        return Err(PlantError::Parameter {
            op,
            name: "batch",
            value: batch as f64,
            expected: "an even number > 0 (half left-active, half right-active)",
        });
    }
    if steps == 0 {
        return Err(PlantError::Parameter {
            op,
            name: "steps",
            value: 0.0,
            expected: "at least 1",
        });
    }
    Ok(())
}

fn check_positive(
    op: &'static str,
    name: &'static str,
    value: f64,
    allow_zero: bool,
) -> Result<()> {
    let ok = value.is_finite() && (value > 0.0 || (allow_zero && value == 0.0));
    if !ok {
        return Err(PlantError::Parameter {
            op,
            name,
            value,
            expected: if allow_zero {
                "finite and >= 0"
            } else {
                "finite and > 0"
            },
        });
    }
    Ok(())
}

fn pairs_tensor(values: &[[f64; 2]], device: &Device, dtype: DType) -> Result<Tensor> {
    let flat: Vec<f64> = values.iter().flatten().copied().collect();
    checks::constant(&flat, &[values.len(), 2], device, dtype)
}

/// Shared constructor: goals from the target indices, loads from the active forces.
#[allow(clippy::too_many_arguments)]
fn build(
    kind: Task,
    steps: usize,
    target_index: Vec<Option<usize>>,
    radius_m: Option<f64>,
    force: Option<(f64, ForceSampling, Vec<[f64; 2]>)>,
    device: &Device,
    dtype: DType,
) -> Result<TrialBatch> {
    let batch = target_index.len();
    let left_active: Vec<bool> = (0..batch).map(|b| b < batch / 2).collect();
    let radius = radius_m.unwrap_or(0.0);
    let goal = |side: Side, b: usize| match target_index[b] {
        Some(k) if left_active[b] == (side == Side::Left) => target_world_m(side, k, radius),
        _ => start_hand_world_m(side),
    };
    let goal_left_host_m: Vec<[f64; 2]> = (0..batch).map(|b| goal(Side::Left, b)).collect();
    let goal_right_host_m: Vec<[f64; 2]> = (0..batch).map(|b| goal(Side::Right, b)).collect();
    let is_hold = if kind == Task::Hold { 1.0 } else { 0.0 };
    let mask: Vec<f64> = left_active
        .iter()
        .map(|&l| if l { 1.0 } else { 0.0 })
        .collect();
    let context: Vec<[f64; 2]> = mask.iter().map(|&m| [is_hold, m]).collect();

    let split = |forces: &[[f64; 2]]| -> Result<(Tensor, Tensor)> {
        let left: Vec<[f64; 2]> = (0..batch)
            .map(|b| {
                if left_active[b] {
                    forces[b]
                } else {
                    [0.0, 0.0]
                }
            })
            .collect();
        let right: Vec<[f64; 2]> = (0..batch)
            .map(|b| {
                if left_active[b] {
                    [0.0, 0.0]
                } else {
                    forces[b]
                }
            })
            .collect();
        Ok((
            pairs_tensor(&left, device, dtype)?,
            pairs_tensor(&right, device, dtype)?,
        ))
    };
    let (force_std_n, force_sampling, active_force_host_n, loads) = match force {
        None => (
            None,
            None,
            Vec::new(),
            vec![split(&vec![[0.0, 0.0]; batch])?],
        ),
        Some((std, sampling, forces)) => {
            let loads = forces
                .chunks(batch)
                .map(split)
                .collect::<Result<Vec<_>>>()?;
            (Some(std), Some(sampling), forces, loads)
        }
    };
    Ok(TrialBatch {
        kind,
        batch,
        steps,
        goal_left_m: pairs_tensor(&goal_left_host_m, device, dtype)?,
        goal_right_m: pairs_tensor(&goal_right_host_m, device, dtype)?,
        context: pairs_tensor(&context, device, dtype)?,
        left_active_mask: checks::constant(&mask, &[batch, 1], device, dtype)?,
        left_active,
        target_index,
        goal_left_host_m,
        goal_right_host_m,
        radius_m,
        force_std_n,
        force_sampling,
        active_force_host_n,
        loads,
    })
}

/// A training batch of reach trials: each trial's target drawn uniformly from the 8 (exactly B
/// `next_u32` draws, see the module doc), at `radius_m` around the active hand's start.
///
/// # Errors
/// [`PlantError::Parameter`] unless `batch` is even and > 0, `steps` > 0 and `radius_m` finite > 0.
pub fn reach_training(
    rng: &mut ChaCha8Rng,
    batch: usize,
    steps: usize,
    radius_m: f64,
    device: &Device,
    dtype: DType,
) -> Result<TrialBatch> {
    const OP: &str = "task::reach_training";
    check_batch(OP, batch, steps)?;
    check_positive(OP, "radius_m", radius_m, false)?;
    let target_index = (0..batch)
        .map(|_| Some((rng.next_u32() >> 29) as usize))
        .collect();
    reach_batch(steps, target_index, radius_m, device, dtype)
}

/// The fixed reach evaluation set: every target × both sides × `repetitions`, B = 16 ·
/// repetitions trials (256 for 16 repetitions), no randomness. Trial i of the left-active half
/// (i < 8 · repetitions) has target i mod 8 (repetition i div 8); the right-active half repeats
/// the same order.
///
/// # Errors
/// [`PlantError::Parameter`] unless `repetitions` > 0, `steps` > 0 and `radius_m` finite > 0.
pub fn reach_evaluation(
    steps: usize,
    radius_m: f64,
    repetitions: usize,
    device: &Device,
    dtype: DType,
) -> Result<TrialBatch> {
    const OP: &str = "task::reach_evaluation";
    if repetitions == 0 {
        return Err(PlantError::Parameter {
            op: OP,
            name: "repetitions",
            value: 0.0,
            expected: "at least 1",
        });
    }
    let half = TARGET_COUNT * repetitions;
    check_batch(OP, 2 * half, steps)?;
    check_positive(OP, "radius_m", radius_m, false)?;
    let target_index = (0..2 * half)
        .map(|i| Some((i % half) % TARGET_COUNT))
        .collect();
    reach_batch(steps, target_index, radius_m, device, dtype)
}

/// Reach trials to the targets `target_index` (one per trial, all `Some`) at `radius_m`.
fn reach_batch(
    steps: usize,
    target_index: Vec<Option<usize>>,
    radius_m: f64,
    device: &Device,
    dtype: DType,
) -> Result<TrialBatch> {
    build(
        Task::Reach,
        steps,
        target_index,
        Some(radius_m),
        None,
        device,
        dtype,
    )
}

/// A batch of hold trials with forces of std `force_std_n` (N) on the active hand, drawn as in
/// the module doc (2·B·T or 2·B standard normals).
///
/// # Errors
/// [`PlantError::Parameter`] unless `batch` is even and > 0, `steps` > 0 and `force_std_n` finite ≥ 0.
pub fn hold(
    rng: &mut ChaCha8Rng,
    batch: usize,
    steps: usize,
    force_std_n: f64,
    sampling: ForceSampling,
    device: &Device,
    dtype: DType,
) -> Result<TrialBatch> {
    const OP: &str = "task::hold";
    check_batch(OP, batch, steps)?;
    check_positive(OP, "force_std_n", force_std_n, true)?;
    let draws = match sampling {
        ForceSampling::PerStep => batch * steps,
        ForceSampling::PerTrial => batch,
    };
    let forces: Vec<[f64; 2]> = (0..draws)
        .map(|_| {
            let x: f64 = rng.sample(StandardNormal);
            let y: f64 = rng.sample(StandardNormal);
            [force_std_n * x, force_std_n * y]
        })
        .collect();
    build(
        Task::Hold,
        steps,
        vec![None; batch],
        None,
        Some((force_std_n, sampling, forces)),
        device,
        dtype,
    )
}
