//! The two-link planar skeleton of docs/protocol.md §1.1 (MotorNet's `TwoDofArm`): rigid-body
//! dynamics, joint limits, explicit Euler integration and the hand's forward kinematics.
//!
//! The skeleton knows joint angles, joint torques and endpoint forces; it never sees a muscle.
//! Every function works on a batch of N rows, in the arm's own (shoulder) frame, in the dtype and
//! on the device of its inputs.
//!
//! Notation: θ = (θ1, θ2) with θ2 relative to the upper arm, ω = θ̇, link angles
//! (θ1, θ1 + θ2) with sines/cosines (s1, s12) and (c1, c12).

use std::sync::Arc;

use candle_core::{DType, Device, Tensor};

use crate::checks;
use crate::error::Result;
use crate::params::{
    DT_S, INERTIA_C11_KG_M2, INERTIA_C12_KG_M2, INERTIA_D11_KG_M2, INERTIA_D12_KG_M2, JOINTS,
    JOINT_MAX_RAD, JOINT_MIN_RAD, JOINT_VELOCITY_LIMIT_RAD_S, L1_M, L2_M,
};

/// Joint state of a batch of arms.
#[derive(Debug, Clone)]
pub struct JointState {
    /// Joint angles [shoulder, elbow] (rad), shape (N, 2); the elbow angle is relative to the upper arm.
    pub angle_rad: Tensor,
    /// Joint angular velocities [shoulder, elbow] (rad/s), shape (N, 2).
    pub velocity_rad_s: Tensor,
}

impl JointState {
    /// A joint state from angles (N, 2) and velocities (N, 2) of the same dtype.
    ///
    /// # Errors
    /// [`crate::PlantError::Shape`] / [`crate::PlantError::DType`] if the two tensors are not
    /// both (N, 2) of one dtype, [`crate::PlantError::NonFinite`] for NaN or infinite values.
    pub fn new(angle_rad: Tensor, velocity_rad_s: Tensor) -> Result<Self> {
        const OP: &str = "JointState::new";
        let n = angle_rad.dims().first().copied().unwrap_or(0);
        checks::shape(OP, "angle_rad", &angle_rad, &[n, JOINTS])?;
        checks::input(
            OP,
            "velocity_rad_s",
            &velocity_rad_s,
            &[n, JOINTS],
            angle_rad.dtype(),
        )?;
        checks::finite(OP, "angle_rad", &angle_rad)?;
        Ok(Self {
            angle_rad,
            velocity_rad_s,
        })
    }

    /// A resting joint state (ω = 0) from angles (N, 2).
    ///
    /// # Errors
    /// As [`JointState::new`].
    pub fn at_rest(angle_rad: Tensor) -> Result<Self> {
        let velocity = angle_rad.zeros_like()?;
        Self::new(angle_rad, velocity)
    }

    /// N rows all at the same joint state: angles and velocities given as [shoulder, elbow].
    ///
    /// # Errors
    /// [`crate::PlantError::NonFinite`] for NaN or infinite values, candle errors.
    pub fn uniform(
        rows: usize,
        angle_rad: [f64; JOINTS],
        velocity_rad_s: [f64; JOINTS],
        device: &Device,
        dtype: DType,
    ) -> Result<Self> {
        let a = checks::constant(&angle_rad, &[1, JOINTS], device, dtype)?;
        let v = checks::constant(&velocity_rad_s, &[1, JOINTS], device, dtype)?;
        Self::new(
            a.broadcast_as((rows, JOINTS))?.contiguous()?,
            v.broadcast_as((rows, JOINTS))?.contiguous()?,
        )
    }

    /// Number of rows N.
    pub fn rows(&self) -> usize {
        self.angle_rad.dims()[0]
    }

    /// The same state cut from the autodiff graph.
    pub fn detach(&self) -> Self {
        Self {
            angle_rad: self.angle_rad.detach(),
            velocity_rad_s: self.velocity_rad_s.detach(),
        }
    }
}

/// The skeleton's constants as small tensors of one dtype on one device, built once and shared.
#[derive(Debug)]
pub struct SkeletonConstants {
    /// (2, 2): θ ↦ link angles, `θ @ link = [θ1, θ1 + θ2]`.
    link: Tensor,
    /// (4, 2): `[c1, c12, s1, s12] @ position = [x, y]` (m).
    position: Tensor,
    /// (4, 2): `[c1 ω1, c12 (ω1+ω2), s1 ω1, s12 (ω1+ω2)] @ velocity = [vx, vy]` (m/s).
    velocity: Tensor,
    /// (2, 4): `F @ load_spread = [Fy, Fy, −Fx, −Fx]`.
    load_spread: Tensor,
    /// (4, 2): `([c1, c12, s1, s12] ∘ [Fy, Fy, −Fx, −Fx]) @ load_torque = Jᵀ F` (N·m per N).
    load_torque: Tensor,
    /// (2, 2): `ω @ coriolis_p = D12 [2ω1 + ω2, ω1]`.
    coriolis_p: Tensor,
    /// (2, 2): `ω @ coriolis_q = [−ω2, ω1]`.
    coriolis_q: Tensor,
    /// (2, 2): constant part of adj(M) (symmetric), [[C12, −C12], [−C12, C11]] (kg·m²).
    adjugate_const: Tensor,
    /// (2, 2): cos θ2 part of adj(M) (symmetric), [[0, −D12], [−D12, D11]] (kg·m²).
    adjugate_cos: Tensor,
    /// (1, 2): upper joint limits (rad).
    angle_max: Tensor,
    dtype: DType,
    device: Device,
}

impl SkeletonConstants {
    /// Builds the constant tensors in `dtype` on `device`.
    ///
    /// # Errors
    /// Candle errors (e.g. an unsupported dtype).
    pub fn new(device: &Device, dtype: DType) -> Result<Arc<Self>> {
        let c = |v: &[f64], d: &[usize]| checks::constant(v, d, device, dtype);
        let (c11, c12, d11, d12) = (
            INERTIA_C11_KG_M2,
            INERTIA_C12_KG_M2,
            INERTIA_D11_KG_M2,
            INERTIA_D12_KG_M2,
        );
        Ok(Arc::new(Self {
            link: c(&[1.0, 1.0, 0.0, 1.0], &[2, 2])?,
            position: c(&[L1_M, 0.0, L2_M, 0.0, 0.0, L1_M, 0.0, L2_M], &[4, 2])?,
            velocity: c(&[0.0, L1_M, 0.0, L2_M, -L1_M, 0.0, -L2_M, 0.0], &[4, 2])?,
            load_spread: c(&[0.0, 0.0, -1.0, -1.0, 1.0, 1.0, 0.0, 0.0], &[2, 4])?,
            load_torque: c(&[L1_M, 0.0, L2_M, L2_M, L1_M, 0.0, L2_M, L2_M], &[4, 2])?,
            coriolis_p: c(&[2.0 * d12, d12, d12, 0.0], &[2, 2])?,
            coriolis_q: c(&[0.0, 1.0, -1.0, 0.0], &[2, 2])?,
            adjugate_const: c(&[c12, -c12, -c12, c11], &[2, 2])?,
            adjugate_cos: c(&[0.0, -d12, -d12, d11], &[2, 2])?,
            angle_max: c(&JOINT_MAX_RAD, &[1, JOINTS])?,
            dtype,
            device: device.clone(),
        }))
    }

    /// The dtype of the constants.
    pub fn dtype(&self) -> DType {
        self.dtype
    }

    /// The device of the constants.
    pub fn device(&self) -> &Device {
        &self.device
    }
}

/// cos and sin of the link angles, `[c1, c12, s1, s12]`, shape (N, 4).
fn link_trig(c: &SkeletonConstants, angle_rad: &Tensor) -> Result<Tensor> {
    let link = angle_rad.matmul(&c.link)?;
    Ok(Tensor::cat(&[link.cos()?, link.sin()?], 1)?)
}

/// Hand position in the shoulder frame (m), shape (N, 2):
/// x = L1 c1 + L2 c12, y = L1 s1 + L2 s12.
///
/// # Errors
/// Candle errors (shape mismatch if `joint` is not (N, 2)).
pub fn hand_position(c: &SkeletonConstants, joint: &JointState) -> Result<Tensor> {
    Ok(link_trig(c, &joint.angle_rad)?.matmul(&c.position)?)
}

/// Hand velocity in the shoulder frame (m/s), shape (N, 2):
/// vx = −(L1 s1 + L2 s12) ω1 − L2 s12 ω2, vy = (L1 c1 + L2 c12) ω1 + L2 c12 ω2.
///
/// # Errors
/// Candle errors.
pub fn hand_velocity(c: &SkeletonConstants, joint: &JointState) -> Result<Tensor> {
    let trig = link_trig(c, &joint.angle_rad)?;
    let link_velocity = joint.velocity_rad_s.matmul(&c.link)?;
    let spread = Tensor::cat(&[&link_velocity, &link_velocity], 1)?;
    Ok((trig * spread)?.matmul(&c.velocity)?)
}

/// Joint acceleration α = M(θ)⁻¹ (τ + Jᵀ F − c(θ, ω)) (rad/s²), shape (N, 2).
///
/// `torque_nm` (N, 2) are the joint torques (N·m) of the muscles, `load_n` (N, 2) the endpoint
/// force (N) in the arm's own frame. M = C + cos θ2 D is inverted as adj(M) / det(M);
/// the Coriolis/centripetal vector is c = D12 sin θ2 [−(2ω1 + ω2) ω2, ω1²] and the load enters
/// through Jᵀ with J = [[−L1 s1 − L2 s12, −L2 s12], [L1 c1 + L2 c12, L2 c12]].
///
/// # Errors
/// Candle errors on mismatched shapes.
pub fn acceleration(
    c: &SkeletonConstants,
    joint: &JointState,
    torque_nm: &Tensor,
    load_n: &Tensor,
) -> Result<Tensor> {
    let trig = link_trig(c, &joint.angle_rad)?;
    // Jᵀ F = ([c1, c12, s1, s12] ∘ [Fy, Fy, −Fx, −Fx]) @ [[L1, 0], [L2, L2], [L1, 0], [L2, L2]].
    let load_torque = (trig * load_n.matmul(&c.load_spread)?)?.matmul(&c.load_torque)?;
    let elbow = joint.angle_rad.narrow(1, 1, 1)?;
    let (sin2, cos2) = (elbow.sin()?, elbow.cos()?);
    let w = &joint.velocity_rad_s;
    let coriolis = (w.matmul(&c.coriolis_p)? * w.matmul(&c.coriolis_q)?)?.broadcast_mul(&sin2)?;
    let rhs = ((torque_nm + load_torque)? - coriolis)?;
    // adj(M) rhs, with adj(M) = A0 + cos θ2 A1 symmetric, so rhs @ adj(M) = adj(M) rhs row-wise.
    let adj_rhs =
        (rhs.matmul(&c.adjugate_const)? + rhs.matmul(&c.adjugate_cos)?.broadcast_mul(&cos2)?)?;
    // det M = C12 (C11 + D11 cos θ2) − (C12 + D12 cos θ2)².
    let m11_m22 = cos2.affine(
        INERTIA_C12_KG_M2 * INERTIA_D11_KG_M2,
        INERTIA_C12_KG_M2 * INERTIA_C11_KG_M2,
    )?;
    let m12 = cos2.affine(INERTIA_D12_KG_M2, INERTIA_C12_KG_M2)?;
    let det = (m11_m22 - m12.sqr()?)?;
    Ok(adj_rhs.broadcast_div(&det)?)
}

/// One explicit Euler step with joint limits (docs/protocol.md §1.1), from `joint` and its
/// acceleration `acceleration_rad_s2` (N, 2):
///
/// 1. ω' = ω + α dt, θ' = θ + ω dt (the *old* velocity);
/// 2. ω' clipped to ±[`JOINT_VELOCITY_LIMIT_RAD_S`];
/// 3. ω' = 0 where (ω' < 0 and θ' ≤ lower limit) or (ω' > 0 and θ' ≥ upper limit);
/// 4. θ' clipped to [[`JOINT_MIN_RAD`], [`JOINT_MAX_RAD`]].
///
/// # Errors
/// Candle errors on mismatched shapes.
pub fn integrate(
    c: &SkeletonConstants,
    joint: &JointState,
    acceleration_rad_s2: &Tensor,
) -> Result<JointState> {
    debug_assert!(
        JOINT_MIN_RAD == [0.0, 0.0],
        "lower limits are applied as the scalar 0"
    );
    let velocity = checks::clip(
        &(&joint.velocity_rad_s + acceleration_rad_s2.affine(DT_S, 0.0)?)?,
        -JOINT_VELOCITY_LIMIT_RAD_S,
        JOINT_VELOCITY_LIMIT_RAD_S,
    )?;
    let angle = (&joint.angle_rad + joint.velocity_rad_s.affine(DT_S, 0.0)?)?;
    let below = angle.le(JOINT_MIN_RAD[0])?;
    let above = angle.broadcast_ge(&c.angle_max)?;
    let blocked = ((velocity.lt(0.0)? * &below)? + (velocity.gt(0.0)? * &above)?)?;
    let velocity = blocked.where_cond(&checks::full_like(0.0, &velocity)?, &velocity)?;
    // Clip θ' with selects rather than maximum/minimum: cheaper backward (see `checks::clip`).
    let angle = below.where_cond(&checks::full_like(JOINT_MIN_RAD[0], &angle)?, &angle)?;
    let angle = above.where_cond(&c.angle_max.broadcast_as(angle.shape())?, &angle)?;
    Ok(JointState {
        angle_rad: angle,
        velocity_rad_s: velocity,
    })
}

/// Hand position (m) in the shoulder frame of joint angles [θ1, θ2] (rad), on the host in f64.
pub fn hand_position_f64(angle_rad: [f64; JOINTS]) -> [f64; 2] {
    let (t1, t12) = (angle_rad[0], angle_rad[0] + angle_rad[1]);
    [
        L1_M * t1.cos() + L2_M * t12.cos(),
        L1_M * t1.sin() + L2_M * t12.sin(),
    ]
}

/// Joint angles [θ1, θ2] (rad) that put the hand at `position_m` (shoulder frame), with the
/// elbow flexed (θ2 ∈ [0, π], the arm's elbow range), on the host in f64.
/// `None` if the point is out of the arm's reach. The angles are not checked against the limits.
pub fn inverse_kinematics_f64(position_m: [f64; 2]) -> Option<[f64; JOINTS]> {
    let [x, y] = position_m;
    let cos2 = (x * x + y * y - L1_M * L1_M - L2_M * L2_M) / (2.0 * L1_M * L2_M);
    if !(-1.0..=1.0).contains(&cos2) {
        return None;
    }
    let t2 = cos2.acos();
    let t1 = y.atan2(x) - (L2_M * t2.sin()).atan2(L1_M + L2_M * t2.cos());
    Some([t1, t2])
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    fn joint(angle: [f64; 2], velocity: [f64; 2]) -> JointState {
        JointState::uniform(1, angle, velocity, &Device::Cpu, DType::F64).unwrap()
    }

    fn row(t: &Tensor) -> Vec<f64> {
        t.flatten_all().unwrap().to_vec1::<f64>().unwrap()
    }

    #[test]
    fn kinematics_hand_computed() {
        let c = SkeletonConstants::new(&Device::Cpu, DType::F64).unwrap();
        // Upper arm straight up, forearm horizontal pointing left: hand at (−L2, L1).
        let j = joint([FRAC_PI_2, FRAC_PI_2], [1.0, 0.0]);
        let p = row(&hand_position(&c, &j).unwrap());
        assert!(
            (p[0] + L2_M).abs() < 1e-12 && (p[1] - L1_M).abs() < 1e-12,
            "{p:?}"
        );
        // Rotating the whole arm about the shoulder at 1 rad/s: v = ω × p = (−y, x).
        let v = row(&hand_velocity(&c, &j).unwrap());
        assert!(
            (v[0] + L1_M).abs() < 1e-12 && (v[1] + L2_M).abs() < 1e-12,
            "{v:?}"
        );
        let h = hand_position_f64([FRAC_PI_2, FRAC_PI_2]);
        assert!((h[0] + L2_M).abs() < 1e-12 && (h[1] - L1_M).abs() < 1e-12);
    }

    #[test]
    fn inverse_kinematics_round_trip() {
        let q = [0.7, 1.3];
        let back = inverse_kinematics_f64(hand_position_f64(q)).unwrap();
        assert!((back[0] - q[0]).abs() < 1e-12 && (back[1] - q[1]).abs() < 1e-12);
        assert!(inverse_kinematics_f64([1.0, 0.0]).is_none());
    }

    #[test]
    fn acceleration_hand_computed_straight_arm() {
        // θ = 0, ω = 0, a pure shoulder torque τ1 = 1 N·m: cos θ2 = 1, M11 = C11 + D11,
        // M12 = C12 + D12, M22 = C12, α = M⁻¹ [1, 0].
        let c = SkeletonConstants::new(&Device::Cpu, DType::F64).unwrap();
        let j = joint([0.0, 0.0], [0.0, 0.0]);
        let tau = Tensor::new(&[[1.0f64, 0.0]], &Device::Cpu).unwrap();
        let load = Tensor::new(&[[0.0f64, 0.0]], &Device::Cpu).unwrap();
        let a = row(&acceleration(&c, &j, &tau, &load).unwrap());
        let (m11, m12, m22) = (
            INERTIA_C11_KG_M2 + INERTIA_D11_KG_M2,
            INERTIA_C12_KG_M2 + INERTIA_D12_KG_M2,
            INERTIA_C12_KG_M2,
        );
        let det = m11 * m22 - m12 * m12;
        assert!(
            (a[0] - m22 / det).abs() < 1e-12 && (a[1] + m12 / det).abs() < 1e-12,
            "{a:?}"
        );
        // An upward endpoint force Fy on the straight arm: Jᵀ F = [(L1 + L2) Fy, L2 Fy].
        let zero = Tensor::new(&[[0.0f64, 0.0]], &Device::Cpu).unwrap();
        let up = Tensor::new(&[[0.0f64, 2.0]], &Device::Cpu).unwrap();
        let a = row(&acceleration(&c, &j, &zero, &up).unwrap());
        let (t1, t2) = (2.0 * (L1_M + L2_M), 2.0 * L2_M);
        let want = [(m22 * t1 - m12 * t2) / det, (-m12 * t1 + m11 * t2) / det];
        assert!((a[0] - want[0]).abs() < 1e-12 && (a[1] - want[1]).abs() < 1e-12);
    }

    #[test]
    fn coriolis_hand_computed() {
        // θ2 = π/2 (cos θ2 = 0, sin θ2 = 1), ω = (1, 0), no torque: c = [0, D12],
        // so α = −M⁻¹ [0, D12] with M = [[C11, C12], [C12, C12]].
        let c = SkeletonConstants::new(&Device::Cpu, DType::F64).unwrap();
        let j = joint([0.3, FRAC_PI_2], [1.0, 0.0]);
        let zero = Tensor::new(&[[0.0f64, 0.0]], &Device::Cpu).unwrap();
        let a = row(&acceleration(&c, &j, &zero, &zero).unwrap());
        let (m11, m12, m22) = (INERTIA_C11_KG_M2, INERTIA_C12_KG_M2, INERTIA_C12_KG_M2);
        let det = m11 * m22 - m12 * m12;
        let d = INERTIA_D12_KG_M2;
        let want = [-(-m12 * d) / det, -(m11 * d) / det];
        assert!(
            (a[0] - want[0]).abs() < 1e-9 && (a[1] - want[1]).abs() < 1e-9,
            "{a:?} {want:?}"
        );
    }

    #[test]
    fn limits_stop_and_clip() {
        let c = SkeletonConstants::new(&Device::Cpu, DType::F64).unwrap();
        // Shoulder at 0.001 rad moving down at −1 rad/s, elbow near its upper limit moving up.
        let j = joint([0.001, JOINT_MAX_RAD[1] - 0.001], [-1.0, 1.0]);
        let acc = Tensor::new(&[[-5.0f64, 5.0]], &Device::Cpu).unwrap();
        let out = integrate(&c, &j, &acc).unwrap();
        assert_eq!(row(&out.angle_rad), vec![0.0, JOINT_MAX_RAD[1]]);
        assert_eq!(row(&out.velocity_rad_s), vec![0.0, 0.0]);
        // Away from the limits: plain Euler with the old velocity.
        let j = joint([1.0, 1.0], [0.5, -0.5]);
        let acc = Tensor::new(&[[2.0f64, 4.0]], &Device::Cpu).unwrap();
        let out = integrate(&c, &j, &acc).unwrap();
        let a = row(&out.angle_rad);
        let v = row(&out.velocity_rad_s);
        assert!((a[0] - 1.005).abs() < 1e-15 && (a[1] - 0.995).abs() < 1e-15);
        assert!((v[0] - 0.52).abs() < 1e-15 && (v[1] + 0.46).abs() < 1e-15);
    }
}
