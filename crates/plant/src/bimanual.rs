//! Two mirrored arms in one world (docs/protocol.md §1.5), simulated as one batch of 2B rows.
//!
//! Rows 0..B are the left arm, each in its own mirrored frame; rows B..2B are the right arm.
//! Both run the same dynamics in their own frames, so every operation of a step runs once for
//! both arms. The left arm is the mirror image of the right: a point (x, y) of its frame is at
//! (−0.2 − x, y) in the world, velocities map as (−vx, vy), and a world force (Fx, Fy) on the left
//! hand is (−Fx, Fy) in its frame. The right arm's frame is the world shifted by its shoulder
//! (+0.2, 0).

use std::sync::Arc;

use candle_core::{DType, Device, Tensor};

use fused::Implementation;

use crate::arm::{self, ArmConstants, ArmState};
use crate::checks;
use crate::error::{PlantError, Result};
use crate::fused::packed::{self, RowLayout, SensedBlocks, COMPACT_SENSED, PACKED_SENSED};
use crate::params::{
    JOINTS, MUSCLES, SHOULDER_LEFT_WORLD_M, SHOULDER_RIGHT_WORLD_M, START_POSTURE_RAD,
};
use crate::skeleton::{self, JointState};

/// Which arm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Side {
    /// The left arm (rows 0..B), simulated in a mirrored frame.
    Left,
    /// The right arm (rows B..2B).
    Right,
}

impl Side {
    /// Both sides, left first (the row order of the batch).
    pub const BOTH: [Side; 2] = [Side::Left, Side::Right];

    /// The shoulder's world position (m).
    pub fn shoulder_world_m(self) -> [f64; 2] {
        match self {
            Side::Left => SHOULDER_LEFT_WORLD_M,
            Side::Right => SHOULDER_RIGHT_WORLD_M,
        }
    }

    /// Sign of the x axis of the arm's frame in the world: −1 (mirrored) left, +1 right.
    pub fn x_sign(self) -> f64 {
        match self {
            Side::Left => -1.0,
            Side::Right => 1.0,
        }
    }

    /// A point of the arm's own frame (m) in the world frame (m).
    pub fn to_world_m(self, own_m: [f64; 2]) -> [f64; 2] {
        let s = self.shoulder_world_m();
        [s[0] + self.x_sign() * own_m[0], s[1] + own_m[1]]
    }

    /// A world point (m) in the arm's own frame (m).
    pub fn to_own_m(self, world_m: [f64; 2]) -> [f64; 2] {
        let s = self.shoulder_world_m();
        [self.x_sign() * (world_m[0] - s[0]), world_m[1] - s[1]]
    }
}

/// World position (m) of the hand of `side` at the start posture θ = (π/4, π/2):
/// (−0.1830, 0.4540) left and (0.1830, 0.4540) right.
pub fn start_hand_world_m(side: Side) -> [f64; 2] {
    side.to_world_m(skeleton::hand_position_f64(START_POSTURE_RAD))
}

/// Per-row world-frame maps of a batch, (2B, 2) each.
#[derive(Debug)]
struct WorldFrame {
    /// [x_sign, 1] per row.
    sign: Tensor,
    /// The shoulder's world position per row (m).
    offset: Tensor,
    /// (1, 2): [−1, 1], the left load's map into its own frame.
    mirror: Tensor,
}

impl WorldFrame {
    fn new(batch: usize, device: &Device, dtype: DType) -> Result<Self> {
        let mut sign = Vec::with_capacity(4 * batch);
        let mut offset = Vec::with_capacity(4 * batch);
        for side in Side::BOTH {
            for _ in 0..batch {
                sign.extend([side.x_sign(), 1.0]);
                offset.extend(side.shoulder_world_m());
            }
        }
        Ok(Self {
            sign: checks::constant(&sign, &[2 * batch, 2], device, dtype)?,
            offset: checks::constant(&offset, &[2 * batch, 2], device, dtype)?,
            mirror: checks::constant(&[Side::Left.x_sign(), 1.0], &[1, 2], device, dtype)?,
        })
    }
}

/// The state of B trials of the two-arm plant.
#[derive(Debug, Clone)]
pub struct BimanualState {
    /// Both arms as one batch of 2B rows (left rows 0..B in its mirrored frame, right rows B..2B).
    pub arms: ArmState,
    /// Hand positions in the world (m), (2B, 2), rows as `arms`.
    hand_world_m: Tensor,
    /// Hand velocities in the world (m/s), (2B, 2), when the fused step wrote them.
    hand_velocity_world_m_s: Option<Tensor>,
    batch: usize,
    frame: Arc<WorldFrame>,
}

impl BimanualState {
    /// Number of trials B.
    pub fn batch(&self) -> usize {
        self.batch
    }

    /// World hand positions of all rows (m), (2B, 2): rows 0..B left, B..2B right.
    pub fn hand_world_m(&self) -> &Tensor {
        &self.hand_world_m
    }

    /// World hand positions (m): (left (B, 2), right (B, 2)).
    ///
    /// # Errors
    /// Candle errors.
    pub fn hand_positions_world_m(&self) -> Result<(Tensor, Tensor)> {
        let b = self.batch;
        Ok((
            self.hand_world_m.narrow(0, 0, b)?,
            self.hand_world_m.narrow(0, b, b)?,
        ))
    }

    /// World hand velocities (m/s): (left (B, 2), right (B, 2)).
    ///
    /// # Errors
    /// Candle errors.
    pub fn hand_velocities_world_m_s(&self) -> Result<(Tensor, Tensor)> {
        let v = match &self.hand_velocity_world_m_s {
            Some(v) => v.clone(),
            None => self.arms.hand_velocity_m_s()?.mul(&self.frame.sign)?,
        };
        let b = self.batch;
        Ok((v.narrow(0, 0, b)?, v.narrow(0, b, b)?))
    }

    /// What the sensory sample reads, as one (K, 2B, 6) tensor and the blocks holding the world
    /// hands, the lengths and the velocities: the fused step's packed output itself when the
    /// state is its views, else the three fields packed.
    ///
    /// # Errors
    /// Candle errors.
    pub(crate) fn sensed(&self) -> Result<(Tensor, SensedBlocks)> {
        if let Some(packed) = self.arms.fused_packed(RowLayout::Bimanual) {
            return Ok((packed.clone(), PACKED_SENSED));
        }
        let m = &self.arms.muscle;
        let sensed = packed::pack_sensed(&self.hand_world_m, &m.length_m, &m.velocity_m_s)?;
        Ok((sensed, COMPACT_SENSED))
    }

    /// The dtype of the state.
    pub fn dtype(&self) -> DType {
        self.arms.dtype()
    }

    /// The device of the state.
    pub fn device(&self) -> &Device {
        self.arms.device()
    }

    /// The same state cut from the autodiff graph.
    pub fn detach(&self) -> Self {
        let arms = self.arms.detach();
        match arms.fused_hand_world(RowLayout::Bimanual) {
            Some((p, v)) => Self {
                arms,
                hand_world_m: p,
                hand_velocity_world_m_s: Some(v),
                batch: self.batch,
                frame: self.frame.clone(),
            },
            None => Self {
                arms,
                hand_world_m: self.hand_world_m.detach(),
                hand_velocity_world_m_s: None,
                batch: self.batch,
                frame: self.frame.clone(),
            },
        }
    }

    /// The state of the arms `arms` (2B rows): world hands as the fused step wrote them, or
    /// mapped from the arms' own frames.
    fn from_arms(arms: ArmState, batch: usize, frame: Arc<WorldFrame>) -> Result<Self> {
        let (hand_world_m, hand_velocity_world_m_s) =
            match arms.fused_hand_world(RowLayout::Bimanual) {
                Some((p, v)) => (p, Some(v)),
                None => (
                    arms.hand_position_m()
                        .mul(&frame.sign)?
                        .add(&frame.offset)?,
                    None,
                ),
            };
        Ok(Self {
            arms,
            hand_world_m,
            hand_velocity_world_m_s,
            batch,
            frame,
        })
    }
}

/// The two-arm plant: reset and step of [`BimanualState`].
#[derive(Debug, Clone, Copy)]
pub struct Bimanual;

impl Bimanual {
    /// B trials with both arms resting at the start posture θ = (π/4, π/2), ω = 0.
    ///
    /// # Errors
    /// [`PlantError::Parameter`] if `batch` is 0, candle errors.
    pub fn reset(batch: usize, device: &Device, dtype: DType) -> Result<BimanualState> {
        Self::reset_using(batch, device, dtype, Implementation::Fused)
    }

    /// [`Bimanual::reset`] on the step path `path` (the default is [`Implementation::Fused`]).
    ///
    /// # Errors
    /// As [`Bimanual::reset`].
    pub fn reset_using(
        batch: usize,
        device: &Device,
        dtype: DType,
        path: Implementation,
    ) -> Result<BimanualState> {
        Self::check_batch("Bimanual::reset", batch)?;
        let joint =
            JointState::uniform(2 * batch, START_POSTURE_RAD, [0.0; JOINTS], device, dtype)?;
        Self::reset_to_using(batch, &joint, path)
    }

    /// B trials from the joint state `joint` of 2B rows (rows 0..B the left arm in its own
    /// mirrored frame, rows B..2B the right arm), via [`arm::reset`].
    ///
    /// # Errors
    /// [`PlantError::Shape`] unless `joint` has 2B rows, [`PlantError::Parameter`] if `batch` is 0.
    pub fn reset_to(batch: usize, joint: &JointState) -> Result<BimanualState> {
        Self::reset_to_using(batch, joint, Implementation::Fused)
    }

    /// [`Bimanual::reset_to`] on the step path `path`.
    ///
    /// # Errors
    /// As [`Bimanual::reset_to`].
    pub fn reset_to_using(
        batch: usize,
        joint: &JointState,
        path: Implementation,
    ) -> Result<BimanualState> {
        const OP: &str = "Bimanual::reset_to";
        Self::check_batch(OP, batch)?;
        checks::shape(
            OP,
            "joint.angle_rad",
            &joint.angle_rad,
            &[2 * batch, JOINTS],
        )?;
        let (device, dtype) = (joint.angle_rad.device(), joint.angle_rad.dtype());
        let constants = ArmConstants::new(device, dtype)?;
        let frame = Arc::new(WorldFrame::new(batch, device, dtype)?);
        let arms = arm::reset_using(&constants, joint, path)?;
        BimanualState::from_arms(arms, batch, frame)
    }

    /// One step of both arms.
    ///
    /// `command` (B, 12) is the excitation ordered [left arm's 6 muscles, right arm's 6];
    /// `load_left_world_n` and `load_right_world_n` (B, 2) are the endpoint forces on each hand in
    /// the world frame (N). The left load enters its arm's frame as (−Fx, Fy).
    ///
    /// # Errors
    /// [`PlantError::Shape`], [`PlantError::DType`] or [`PlantError::NonFinite`] for a bad input
    /// (one sum per input, before any state is computed), candle errors.
    pub fn step(
        state: &BimanualState,
        command: &Tensor,
        load_left_world_n: &Tensor,
        load_right_world_n: &Tensor,
    ) -> Result<BimanualState> {
        const OP: &str = "Bimanual::step";
        let (b, dtype) = (state.batch, state.dtype());
        checks::input(OP, "command", command, &[b, 2 * MUSCLES], dtype)?;
        checks::input(
            OP,
            "load_left_world_n",
            load_left_world_n,
            &[b, JOINTS],
            dtype,
        )?;
        checks::input(
            OP,
            "load_right_world_n",
            load_right_world_n,
            &[b, JOINTS],
            dtype,
        )?;
        if arm::takes_fused_step(&state.arms) {
            // One custom op reads the command halves and the mirrored left load itself.
            let loads = Tensor::cat(&[load_left_world_n, load_right_world_n], 1)?;
            let arms = arm::step_fused_rows(&state.arms, RowLayout::Bimanual, command, &loads)?;
            return BimanualState::from_arms(arms, b, state.frame.clone());
        }
        let excitation = Tensor::cat(
            &[
                command.narrow(1, 0, MUSCLES)?,
                command.narrow(1, MUSCLES, MUSCLES)?,
            ],
            0,
        )?;
        let load = Tensor::cat(
            &[
                &load_left_world_n.broadcast_mul(&state.frame.mirror)?,
                load_right_world_n,
            ],
            0,
        )?;
        let arms = arm::step_unchecked(&state.arms, &excitation, &load)?;
        BimanualState::from_arms(arms, b, state.frame.clone())
    }

    fn check_batch(op: &'static str, batch: usize) -> Result<()> {
        if batch == 0 {
            return Err(PlantError::Parameter {
                op,
                name: "batch",
                value: 0.0,
                expected: "at least 1",
            });
        }
        Ok(())
    }
}
