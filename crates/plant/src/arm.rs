//! One arm: MotorNet's `RigidTendonArm26` effector, composing the skeleton, the muscle geometry
//! and the muscles, and owning the integrator (docs/protocol.md §1.4).

use std::sync::Arc;

use candle_core::{DType, Device, Tensor, TensorId};

use fused::Implementation;

use crate::checks;
use crate::error::Result;
use crate::fused::packed::{self, RowLayout};
use crate::fused::step as fused_step;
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

/// The packed tensor of a fused step and the ids of the fields read back from it.
#[derive(Debug, Clone)]
struct Packed {
    /// The (14, N, 6) output of the fused step (see `fused/packed.rs`).
    tensor: Tensor,
    /// Ids of θ, ω, a and F as views of `tensor`: a field replaced by the caller is noticed.
    ids: [TensorId; 4],
    /// Row layout the world-frame hand block was written in.
    layout: RowLayout,
    /// World hand position (m) and velocity (m/s), (N, 2) each, views of `tensor`.
    hand_world: (Tensor, Tensor),
}

/// The state s_t of a batch of N arms, each in its own shoulder frame.
///
/// On the fused path every field is a view of one packed tensor written by the step (no copies),
/// and the next fused step reads that tensor. A caller that replaces the joint state, the
/// activation or the force is noticed (tensor ids) and the next step packs the fields instead.
/// The fused step recomputes the geometry and the hand from the joint state: a replaced
/// `geometry` field is not read by it (the reference step reads it).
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
    /// Hand velocity (m/s), (N, 2), when the step produced it (fused path).
    hand_velocity_m_s: Option<Tensor>,
    /// The fused step's output this state was read from.
    packed: Option<Packed>,
    path: Implementation,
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
        match &self.hand_velocity_m_s {
            Some(v) => Ok(v.clone()),
            None => skeleton::hand_velocity(&self.constants.skeleton, &self.joint),
        }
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

    /// The implementation that steps this state.
    pub fn path(&self) -> Implementation {
        self.path
    }

    /// The same state cut from the autodiff graph (truncated backpropagation).
    pub fn detach(&self) -> Self {
        if let Some(p) = self.current_packed() {
            if let Ok(s) = Self::from_packed(&p.tensor.detach(), p.layout, &self.constants) {
                return s;
            }
        }
        Self {
            joint: self.joint.detach(),
            muscle: self.muscle.detach(),
            geometry: self.geometry.detach(),
            hand_m: self.hand_m.detach(),
            hand_velocity_m_s: self.hand_velocity_m_s.as_ref().map(Tensor::detach),
            packed: None,
            path: self.path,
            constants: self.constants.clone(),
        }
    }

    /// World hand position and velocity, (N, 2) each, if the fused step wrote them for `layout`
    /// and the state's fields are still the views of that output.
    pub(crate) fn fused_hand_world(&self, layout: RowLayout) -> Option<(Tensor, Tensor)> {
        self.current_packed()
            .filter(|p| p.layout == layout)
            .map(|p| p.hand_world.clone())
    }

    /// The fused step's packed output (14, N, 6) for `layout`, if the state's fields are still
    /// its views.
    pub(crate) fn fused_packed(&self, layout: RowLayout) -> Option<&Tensor> {
        self.current_packed()
            .filter(|p| p.layout == layout)
            .map(|p| &p.tensor)
    }

    /// The packed output, unless a field read from it was replaced since.
    fn current_packed(&self) -> Option<&Packed> {
        self.packed.as_ref().filter(|p| {
            p.ids
                == [
                    self.joint.angle_rad.id(),
                    self.joint.velocity_rad_s.id(),
                    self.muscle.activation.id(),
                    self.muscle.force_n.id(),
                ]
        })
    }

    /// The state whose fields are the views of a fused step's output `packed` (14, N, 6).
    fn from_packed(
        packed: &Tensor,
        layout: RowLayout,
        constants: &Arc<ArmConstants>,
    ) -> Result<Self> {
        let v = packed::views(packed)?;
        let ids = [
            v.joint.angle_rad.id(),
            v.joint.velocity_rad_s.id(),
            v.muscle.activation.id(),
            v.muscle.force_n.id(),
        ];
        Ok(Self {
            joint: v.joint,
            muscle: v.muscle,
            geometry: v.geometry,
            hand_m: v.hand_m,
            hand_velocity_m_s: Some(v.hand_velocity_m_s),
            packed: Some(Packed {
                tensor: packed.clone(),
                ids,
                layout,
                hand_world: (v.hand_world_m, v.hand_velocity_world_m_s),
            }),
            path: Implementation::Fused,
            constants: constants.clone(),
        })
    }

    /// The fused step's state input: the packed output this state was read from, or the minimal
    /// (3, N, 6) packing of its fields.
    fn fused_input(&self) -> Result<Tensor> {
        match self.current_packed() {
            Some(p) => Ok(p.tensor.clone()),
            None => packed::pack(&self.joint, &self.muscle.activation, &self.muscle.force_n),
        }
    }

    /// Whether this state can take the fused step (its path, device and dtype).
    fn fused(&self) -> bool {
        self.path == Implementation::Fused
            && self.device().is_cpu()
            && matches!(self.dtype(), DType::F32 | DType::F64)
    }
}

/// Reset to the joint state `joint` (docs/protocol.md §1.4): the joint state as given (including a
/// non-zero velocity), the geometry (and musculotendon velocity) from it, activation a_min and the
/// muscle forces of that geometry. Builds the constants for the joint's dtype and device; the
/// state takes the [`Implementation::Fused`] path.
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
    reset_using(constants, joint, Implementation::Fused)
}

/// [`reset_with`] on the step path `path`: [`Implementation::Reference`] also computes the reset
/// forces with [`muscle::contraction_reference`], so that path is composed operations throughout.
///
/// # Errors
/// [`crate::PlantError::DType`] if the joint state's dtype differs from the constants', candle errors.
pub fn reset_using(
    constants: &Arc<ArmConstants>,
    joint: &JointState,
    path: Implementation,
) -> Result<ArmState> {
    checks::dtype(
        "arm::reset",
        "joint",
        &joint.angle_rad,
        constants.skeleton.dtype(),
    )?;
    let geometry = geometry::compute(&constants.geometry, joint)?;
    let muscle = match path {
        Implementation::Fused => muscle::reset(
            &constants.muscle,
            &geometry.mt_length_m,
            &geometry.mt_velocity_m_s,
        )?,
        Implementation::Reference => muscle::reset_reference(
            &constants.muscle,
            &geometry.mt_length_m,
            &geometry.mt_velocity_m_s,
        )?,
    };
    let hand_m = skeleton::hand_position(&constants.skeleton, joint)?;
    Ok(ArmState {
        joint: joint.clone(),
        muscle,
        geometry,
        hand_m,
        hand_velocity_m_s: None,
        packed: None,
        path,
        constants: constants.clone(),
    })
}

/// One step of dt of N arms (docs/protocol.md §1.4), from `state` under `excitation` (N, 6, in [0,
/// 1]; clipped to [a_min, 1]) and the endpoint load `load_n` (N, 2) in the arm's own frame (N).
///
/// Stages, in this order (the order matters for the match with MotorNet):
/// 1. activation rate ȧ from the current activation and the clipped excitation;
/// 2. joint acceleration α from the current muscle forces, the current moment arms and the load;
/// 3. new activation a' = clip(a + ȧ dt), and the muscle state of a' on the *current* geometry;
/// 4. Euler step of the skeleton with joint limits;
/// 5. geometry and hand position of the new joint state.
///
/// On the state's [`Implementation`]: [`Implementation::Fused`] runs all five stages as one custom op
/// (forward and hand-derived backward, see `fused/step.rs`), [`Implementation::Reference`] as composed
/// tensor operations.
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
    if state.fused() {
        step_fused_rows(state, RowLayout::Arms, excitation, load_n)
    } else {
        step_reference(state, excitation, load_n)
    }
}

/// The fused step of all rows of `state`, with commands and loads laid out as `layout` says.
pub(crate) fn step_fused_rows(
    state: &ArmState,
    layout: RowLayout,
    command: &Tensor,
    load: &Tensor,
) -> Result<ArmState> {
    let packed = fused_step::apply(layout, &state.fused_input()?, command, load)?;
    ArmState::from_packed(&packed, layout, &state.constants)
}

/// Whether `state` takes the fused step.
pub(crate) fn takes_fused_step(state: &ArmState) -> bool {
    state.fused()
}

/// The step as composed tensor operations (the readable reference of the fused step).
fn step_reference(state: &ArmState, excitation: &Tensor, load_n: &Tensor) -> Result<ArmState> {
    let c = &state.constants;
    let rate = muscle::activation_rate(&state.muscle.activation, excitation)?;
    let torque = geometry::muscle_torque(&state.muscle.force_n, &state.geometry.moment_arm_m)?;
    let acceleration = skeleton::acceleration(&c.skeleton, &state.joint, &torque, load_n)?;
    let activation = muscle::next_activation(&state.muscle.activation, &rate)?;
    let muscle = muscle::contraction_reference(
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
        hand_velocity_m_s: None,
        packed: None,
        path: state.path,
        constants: c.clone(),
    })
}
