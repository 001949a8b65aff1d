//! The packed state of the fused arm step: the block layout of its one (14, N, 6) output tensor,
//! how rows map to arms, commands and loads ([`RowLayout`]), and the fields as views of it.
//!
//! # Packed layout
//! Block-major, (blocks, N, 6), each block (N, 6) contiguous. Own frame unless named:
//!
//! | block | contents |
//! |---|---|
//! | [`JOINT`] | θ1, θ2 (rad), ω1, ω2 (rad/s), hand x, y (m) |
//! | [`ACTIVATION`] | activation a' (1) |
//! | [`FORCE`] | muscle force (N) |
//! | [`TRIG`] | cos θ1, sin θ1, cos(θ1+θ2), sin(θ1+θ2), cos θ2, sin θ2 (read by the next step) |
//! | [`LENGTH`], [`VELOCITY`] | contractile length (m) and velocity (m/s) of the muscle state |
//! | [`F_PE`], [`F_CE`], [`ACTIVE`] | the muscle's force factors (1) |
//! | [`MT_LENGTH`], [`MT_VELOCITY`] | musculotendon length (m) and velocity (m/s) of the new joint state |
//! | [`MOMENT_ARM`], +1 | moment arms (m/rad), shoulder then elbow |
//! | [`HAND`] | world hand x, y (m), own-frame vx, vy (m/s), world vx, vy (m/s) |
//!
//! The op's state input is such a tensor, or a (3, N, 6) one holding only the first three blocks
//! ([`pack`], built from the fields after a reset; slots 4 and 5 of the joint block are not read).
//! With the full layout the step reads the trigonometry block instead of recomputing it; its
//! backward turns every gradient into gradients of the angles, velocities, activations and
//! forces, and returns zeros for the derived blocks.

use candle_core::Tensor;

use crate::geometry::Geometry;
use crate::muscle::MuscleState;
use crate::params::{JOINTS, MUSCLES, SHOULDER_LEFT_WORLD_M, SHOULDER_RIGHT_WORLD_M};
use crate::skeleton::JointState;

/// Block of θ, ω and the hand position.
pub(crate) const JOINT: usize = 0;
/// Block of the activation.
pub(crate) const ACTIVATION: usize = 1;
/// Block of the muscle force.
pub(crate) const FORCE: usize = 2;
/// Block of the joint trigonometry.
pub(crate) const TRIG: usize = 3;
/// Block of the contractile length.
pub(crate) const LENGTH: usize = 4;
/// Block of the contractile velocity.
pub(crate) const VELOCITY: usize = 5;
/// Block of f_pe.
pub(crate) const F_PE: usize = 6;
/// Block of f_ce.
pub(crate) const F_CE: usize = 7;
/// Block of the active force.
pub(crate) const ACTIVE: usize = 8;
/// Block of the musculotendon length.
pub(crate) const MT_LENGTH: usize = 9;
/// Block of the musculotendon velocity.
pub(crate) const MT_VELOCITY: usize = 10;
/// First of the two moment-arm blocks (shoulder, elbow).
pub(crate) const MOMENT_ARM: usize = 11;
/// Block of the world hand position and the hand velocities.
pub(crate) const HAND: usize = 13;
/// Number of blocks of the op's output.
pub(crate) const BLOCKS: usize = 14;
/// Number of blocks of a minimal state input (joint, activation, force).
pub(crate) const STATE_BLOCKS: usize = 3;
/// Values per block row.
pub(crate) const W: usize = MUSCLES;

/// Where the rows' commands and loads are, and where their hands are in the world.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum RowLayout {
    /// N independent arms: excitation (N, 6), load (N, 2) in the arm's frame; world = own frame.
    Arms,
    /// The two mirrored arms of B trials: rows 0..B left, B..2B right; command (B, 12) ordered
    /// [left 6, right 6], loads (B, 4) in the world frame [Fx_L, Fy_L, Fx_R, Fy_R] (N).
    Bimanual,
}

/// Per-row addresses and frame maps.
pub(crate) struct RowIo {
    /// Offset of the row's 6 excitations in the command.
    pub(crate) command: usize,
    /// Offset of the row's (Fx, Fy) in the load tensor.
    pub(crate) load: usize,
    /// x sign of the arm's frame in the world (and of the load's x component).
    pub(crate) sign: f64,
    /// The shoulder's world position (m).
    pub(crate) offset: [f64; 2],
}

impl RowLayout {
    pub(crate) fn command_dims(self, rows: usize) -> [usize; 2] {
        match self {
            RowLayout::Arms => [rows, MUSCLES],
            RowLayout::Bimanual => [rows / 2, 2 * MUSCLES],
        }
    }

    pub(crate) fn load_dims(self, rows: usize) -> [usize; 2] {
        match self {
            RowLayout::Arms => [rows, 2],
            RowLayout::Bimanual => [rows / 2, 4],
        }
    }

    /// Addresses and frame map of row `r` of `rows`.
    #[inline(always)]
    pub(crate) fn row(self, r: usize, rows: usize) -> RowIo {
        match self {
            RowLayout::Arms => RowIo {
                command: r * MUSCLES,
                load: r * 2,
                sign: 1.0,
                offset: [0.0, 0.0],
            },
            RowLayout::Bimanual => {
                let b = rows / 2;
                if r < b {
                    RowIo {
                        command: r * 2 * MUSCLES,
                        load: r * 4,
                        sign: -1.0,
                        offset: SHOULDER_LEFT_WORLD_M,
                    }
                } else {
                    RowIo {
                        command: (r - b) * 2 * MUSCLES + MUSCLES,
                        load: (r - b) * 4 + 2,
                        sign: 1.0,
                        offset: SHOULDER_RIGHT_WORLD_M,
                    }
                }
            }
        }
    }
}

/// The fields of a packed state, as views of it (no copies).
pub(crate) struct Views {
    /// θ, ω (N, 2) each.
    pub joint: JointState,
    /// The muscle state, (N, 6) per field.
    pub muscle: MuscleState,
    /// The geometry of `joint`.
    pub geometry: Geometry,
    /// Own-frame hand position (m) and velocity (m/s), (N, 2) each.
    pub hand_m: Tensor,
    pub hand_velocity_m_s: Tensor,
    /// World hand position (m) and velocity (m/s), (N, 2) each (= own frame in [`RowLayout::Arms`]).
    pub hand_world_m: Tensor,
    pub hand_velocity_world_m_s: Tensor,
}

/// The views of the packed output `packed` (14, N, 6).
pub(crate) fn views(packed: &Tensor) -> crate::Result<Views> {
    let block = |k: usize| -> crate::Result<Tensor> { Ok(packed.narrow(0, k, 1)?.squeeze(0)?) };
    let joint = block(JOINT)?;
    let hand = block(HAND)?;
    let cols = |t: &Tensor, c: usize| -> crate::Result<Tensor> { Ok(t.narrow(1, c, 2)?) };
    let mt_velocity_m_s = block(MT_VELOCITY)?;
    Ok(Views {
        joint: JointState {
            angle_rad: cols(&joint, 0)?,
            velocity_rad_s: cols(&joint, 2)?,
        },
        muscle: MuscleState {
            activation: block(ACTIVATION)?,
            length_m: block(LENGTH)?,
            velocity_m_s: block(VELOCITY)?,
            f_pe: block(F_PE)?,
            f_ce: block(F_CE)?,
            active: block(ACTIVE)?,
            force_n: block(FORCE)?,
        },
        geometry: Geometry {
            mt_length_m: block(MT_LENGTH)?,
            mt_velocity_m_s,
            moment_arm_m: packed.narrow(0, MOMENT_ARM, JOINTS)?.transpose(0, 1)?,
        },
        hand_m: cols(&joint, 4)?,
        hand_velocity_m_s: cols(&hand, 2)?,
        hand_world_m: cols(&hand, 0)?,
        hand_velocity_world_m_s: cols(&hand, 4)?,
    })
}

/// Which blocks of a (K, N, 6) tensor the sensory sample reads (`fused/sensory.rs`): the world
/// hand position (columns 0 and 1 of its block), the contractile lengths and velocities.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct SensedBlocks {
    pub(crate) hand: usize,
    pub(crate) length: usize,
    pub(crate) velocity: usize,
}

/// The sensed blocks of the fused step's packed output (14, N, 6) (world hands in [`HAND`]).
pub(crate) const PACKED_SENSED: SensedBlocks = SensedBlocks {
    hand: HAND,
    length: LENGTH,
    velocity: VELOCITY,
};

/// The sensed blocks of [`pack_sensed`]'s (3, N, 6) tensor.
pub(crate) const COMPACT_SENSED: SensedBlocks = SensedBlocks {
    hand: 0,
    length: 1,
    velocity: 2,
};

/// The (3, N, 6) tensor of [`COMPACT_SENSED`] from fields not read from a packed output (a reset
/// state): blocks [x, y, 0, 0, 0, 0] of the world hand position (N, 2), the lengths and the
/// velocities (N, 6). Differentiable (a concatenation and a stack).
pub(crate) fn pack_sensed(
    hand_world_m: &Tensor,
    length_m: &Tensor,
    velocity_m_s: &Tensor,
) -> crate::Result<Tensor> {
    let n = hand_world_m.dim(0)?;
    let zeros = Tensor::zeros((n, W - 2), hand_world_m.dtype(), hand_world_m.device())?;
    let hand = Tensor::cat(&[hand_world_m, &zeros], 1)?;
    Ok(Tensor::stack(&[&hand, length_m, velocity_m_s], 0)?)
}

/// The minimal packed state (3, N, 6) of a joint state (N, 2 each), activation and force (N, 6):
/// blocks [θ1, θ2, ω1, ω2, 0, 0], a, F. Differentiable (a concatenation and a stack).
pub(crate) fn pack(
    joint: &JointState,
    activation: &Tensor,
    force_n: &Tensor,
) -> crate::Result<Tensor> {
    let n = joint.rows();
    let zeros = Tensor::zeros((n, 2), activation.dtype(), activation.device())?;
    let j = Tensor::cat(&[&joint.angle_rad, &joint.velocity_rad_s, &zeros], 1)?;
    Ok(Tensor::stack(&[&j, activation, force_n], 0)?)
}
