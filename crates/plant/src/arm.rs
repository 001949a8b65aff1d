//! One arm: MotorNet's `RigidTendonArm26` effector, composing the skeleton, the muscle geometry
//! and the muscles, and owning the integrator (PROTOCOL.md §1.4).

use std::sync::Arc;

use candle_core::{DType, Device, Tensor};

use crate::checks;
use crate::error::Result;
use crate::geometry::{self, Geometry, GeometryConstants};
use crate::muscle::{self, MuscleConstants, MuscleState};
use crate::params::{JOINTS, MUSCLES};
use crate::skeleton::{self, JointState, SkeletonConstants};

/// All constant tensors of one arm in one dtype on one device, built once per
/// (device, dtype) and shared (behind an `Arc`) by every state derived from a reset.
#[derive(Debug)]
pub struct ArmConstants {
    /// Skeleton constants.
    pub skeleton: Arc<SkeletonConstants>,
    /// Geometry coefficients.
    pub geometry: Arc<GeometryConstants>,
    /// Per-muscle constants.
    pub muscle: Arc<MuscleConstants>,
}

impl ArmConstants {
    /// Builds the constants in `dtype` on `device`.
    ///
    /// # Errors
    /// Candle errors.
    pub fn new(device: &Device, dtype: DType) -> Result<Arc<Self>> {
        Ok(Arc::new(Self {
            skeleton: SkeletonConstants::new(device, dtype)?,
            geometry: GeometryConstants::new(device, dtype)?,
            muscle: MuscleConstants::new(device, dtype)?,
        }))
    }
}

/// The state s_t of a batch of N arms, each in its own shoulder frame.
#[derive(Debug, Clone)]
pub struct ArmState {
    /// Joint angles and velocities, (N, 2) each.
    pub joint: JointState,
    /// Muscle state, (N, 6) per field (computed from the geometry of s_{t−1}, see [`MuscleState`]).
    pub muscle: MuscleState,
    /// Musculotendon geometry of `joint`.
    pub geometry: Geometry,
    /// Hand position of `joint` (m), (N, 2), computed once per state.
    hand_m: Tensor,
    constants: Arc<ArmConstants>,
}

impl ArmState {
    /// Hand position in the shoulder frame (m), shape (N, 2).
    pub fn hand_position_m(&self) -> Tensor {
        self.hand_m.clone()
    }

    /// Hand velocity in the shoulder frame (m/s), shape (N, 2).
    ///
    /// # Errors
    /// Candle errors.
    pub fn hand_velocity_m_s(&self) -> Result<Tensor> {
        skeleton::hand_velocity(&self.constants.skeleton, &self.joint)
    }

    /// Number of rows N.
    pub fn rows(&self) -> usize {
        self.joint.rows()
    }

    /// The dtype of every tensor of the state.
    pub fn dtype(&self) -> DType {
        self.joint.angle_rad.dtype()
    }

    /// The device of every tensor of the state.
    pub fn device(&self) -> &Device {
        self.joint.angle_rad.device()
    }

    /// The shared constants of this arm.
    pub fn constants(&self) -> &Arc<ArmConstants> {
        &self.constants
    }

    /// The same state cut from the autodiff graph (truncated backpropagation).
    pub fn detach(&self) -> Self {
        Self {
            joint: self.joint.detach(),
            muscle: self.muscle.detach(),
            geometry: self.geometry.detach(),
            hand_m: self.hand_m.detach(),
            constants: self.constants.clone(),
        }
    }
}

/// Reset to the joint state `joint` (PROTOCOL §1.4): the joint state as given (including a
/// non-zero velocity), the geometry (and musculotendon velocity) from it, activation a_min and the
/// muscle forces of that geometry. Builds the constants for the joint's dtype and device.
///
/// # Errors
/// Candle errors.
pub fn reset(joint: &JointState) -> Result<ArmState> {
    let constants = ArmConstants::new(joint.angle_rad.device(), joint.angle_rad.dtype())?;
    reset_with(&constants, joint)
}

/// [`reset`] with constants built beforehand (no allocation of constants).
///
/// # Errors
/// [`crate::PlantError::DType`] if the joint state's dtype differs from the constants', candle errors.
pub fn reset_with(constants: &Arc<ArmConstants>, joint: &JointState) -> Result<ArmState> {
    checks::dtype(
        "arm::reset",
        "joint",
        &joint.angle_rad,
        constants.skeleton.dtype(),
    )?;
    let geometry = geometry::compute(&constants.geometry, joint)?;
    let muscle = muscle::reset(
        &constants.muscle,
        &geometry.mt_length_m,
        &geometry.mt_velocity_m_s,
    )?;
    let hand_m = skeleton::hand_position(&constants.skeleton, joint)?;
    Ok(ArmState {
        joint: joint.clone(),
        muscle,
        geometry,
        hand_m,
        constants: constants.clone(),
    })
}

/// One step of dt of N arms (PROTOCOL §1.4), from `state` under `excitation` (N, 6, in [0, 1];
/// clipped to [a_min, 1]) and the endpoint load `load_n` (N, 2) in the arm's own frame (N).
///
/// Stages, in this order (the order matters for the match with MotorNet):
/// 1. activation rate ȧ from the current activation and the clipped excitation;
/// 2. joint acceleration α from the current muscle forces, the current moment arms and the load;
/// 3. new activation a' = clip(a + ȧ dt), and the muscle state of a' on the *current* geometry;
/// 4. Euler step of the skeleton with joint limits;
/// 5. geometry and hand position of the new joint state.
///
/// # Errors
/// [`crate::PlantError::Shape`], [`crate::PlantError::DType`] or [`crate::PlantError::NonFinite`]
/// for a bad `excitation` or `load_n` (checked before anything is computed), candle errors.
pub fn step(state: &ArmState, excitation: &Tensor, load_n: &Tensor) -> Result<ArmState> {
    const OP: &str = "arm::step";
    let (n, dtype) = (state.rows(), state.dtype());
    checks::input(OP, "excitation", excitation, &[n, MUSCLES], dtype)?;
    checks::input(OP, "load_n", load_n, &[n, JOINTS], dtype)?;
    step_unchecked(state, excitation, load_n)
}

/// [`step`] without the input checks, for callers that validated the inputs already.
pub(crate) fn step_unchecked(
    state: &ArmState,
    excitation: &Tensor,
    load_n: &Tensor,
) -> Result<ArmState> {
    let c = &state.constants;
    let rate = muscle::activation_rate(&state.muscle.activation, excitation)?;
    let torque = geometry::muscle_torque(&state.muscle.force_n, &state.geometry.moment_arm_m)?;
    let acceleration = skeleton::acceleration(&c.skeleton, &state.joint, &torque, load_n)?;
    let activation = muscle::next_activation(&state.muscle.activation, &rate)?;
    let muscle = muscle::contraction(
        &c.muscle,
        &activation,
        &state.geometry.mt_length_m,
        &state.geometry.mt_velocity_m_s,
    )?;
    let joint = skeleton::integrate(&c.skeleton, &state.joint, &acceleration)?;
    let geometry = geometry::compute(&c.geometry, &joint)?;
    let hand_m = skeleton::hand_position(&c.skeleton, &joint)?;
    Ok(ArmState {
        joint,
        muscle,
        geometry,
        hand_m,
        constants: c.clone(),
    })
}
