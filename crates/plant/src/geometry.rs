//! Muscle paths of docs/protocol.md §1.2 (MotorNet's `RigidTendonArm26` polynomial geometry):
//! musculotendon lengths, velocities and moment arms from the joint state.
//!
//! With φ = θ − (π/2, 0), for muscle i and joint j:
//! moment arm r_{j,i} = 2 a2_{j,i} φ_j + a1_{j,i},
//! length ℓ_i = a0_i + Σ_j (a1_{j,i} + a2_{j,i} φ_j) φ_j,
//! velocity v_i = Σ_j ω_j r_{j,i} = (ω @ a1)_i + ((ω ∘ φ) @ 2 a2)_i.

use std::sync::Arc;

use candle_core::{DType, Device, Tensor};

use crate::checks;
use crate::error::Result;
use crate::params::{
    GEOMETRY_A0_M, GEOMETRY_A1_M, GEOMETRY_A2_M, GEOMETRY_ANGLE_OFFSET_RAD, JOINTS, MUSCLES,
};
use crate::skeleton::JointState;

/// Musculotendon geometry of a batch of arms (muscles in the order of [`crate::params`]).
#[derive(Debug, Clone)]
pub struct Geometry {
    /// Musculotendon length ℓ (m), shape (N, 6).
    pub mt_length_m: Tensor,
    /// Musculotendon velocity v = dℓ/dt (m/s), shape (N, 6); positive when lengthening.
    pub mt_velocity_m_s: Tensor,
    /// Moment arms r = ∂ℓ/∂θ (m/rad), shape (N, 2, 6): `[:, 0, :]` shoulder, `[:, 1, :]` elbow.
    pub moment_arm_m: Tensor,
}

impl Geometry {
    /// The same geometry cut from the autodiff graph.
    pub fn detach(&self) -> Self {
        Self {
            mt_length_m: self.mt_length_m.detach(),
            mt_velocity_m_s: self.mt_velocity_m_s.detach(),
            moment_arm_m: self.moment_arm_m.detach(),
        }
    }
}

/// The geometry's polynomial coefficients as tensors of one dtype on one device.
#[derive(Debug)]
pub struct GeometryConstants {
    /// (1, 2) angle offset (rad).
    offset: Tensor,
    /// (1, 6) a0 (m).
    a0: Tensor,
    /// (4, 6) `[a1; a2]`, so `[φ, φ²] @ poly = Σ_j (a1 + a2 φ_j) φ_j`.
    poly: Tensor,
    /// (4, 6) `[a1; 2 a2]`, so `[ω, ω ∘ φ] @ rate = Σ_j ω_j r_{j,i}`.
    rate: Tensor,
    /// (1, 2, 6) a1.
    a1: Tensor,
    /// (1, 2, 6) 2 a2.
    two_a2: Tensor,
}

impl GeometryConstants {
    /// Builds the coefficient tensors in `dtype` on `device`.
    ///
    /// # Errors
    /// Candle errors.
    pub fn new(device: &Device, dtype: DType) -> Result<Arc<Self>> {
        let a1: Vec<f64> = GEOMETRY_A1_M.iter().flatten().copied().collect();
        let a2: Vec<f64> = GEOMETRY_A2_M.iter().flatten().copied().collect();
        let two_a2: Vec<f64> = a2.iter().map(|v| 2.0 * v).collect();
        let poly: Vec<f64> = a1.iter().chain(&a2).copied().collect();
        let rate: Vec<f64> = a1.iter().chain(&two_a2).copied().collect();
        let c = |v: &[f64], d: &[usize]| checks::constant(v, d, device, dtype);
        Ok(Arc::new(Self {
            offset: c(&GEOMETRY_ANGLE_OFFSET_RAD, &[1, JOINTS])?,
            a0: c(&GEOMETRY_A0_M, &[1, MUSCLES])?,
            poly: c(&poly, &[2 * JOINTS, MUSCLES])?,
            rate: c(&rate, &[2 * JOINTS, MUSCLES])?,
            a1: c(&a1, &[1, JOINTS, MUSCLES])?,
            two_a2: c(&two_a2, &[1, JOINTS, MUSCLES])?,
        }))
    }
}

/// The geometry of the joint state `joint` (N rows), per the formulas of the module doc.
///
/// # Errors
/// Candle errors on mismatched shapes or dtypes.
pub fn compute(c: &GeometryConstants, joint: &JointState) -> Result<Geometry> {
    let phi = joint.angle_rad.broadcast_sub(&c.offset)?;
    let mt_length_m = Tensor::cat(&[&phi, &phi.sqr()?], 1)?
        .matmul(&c.poly)?
        .broadcast_add(&c.a0)?;
    let w = &joint.velocity_rad_s;
    let mt_velocity_m_s = Tensor::cat(&[w, &(w * &phi)?], 1)?.matmul(&c.rate)?;
    let moment_arm_m = phi
        .unsqueeze(2)?
        .broadcast_mul(&c.two_a2)?
        .broadcast_add(&c.a1)?;
    Ok(Geometry {
        mt_length_m,
        mt_velocity_m_s,
        moment_arm_m,
    })
}

/// Joint torques of the muscle forces, τ_j = −Σ_i force_i r_{j,i} (N·m), shape (N, 2)
/// from `force_n` (N, 6) and the moment arms `moment_arm_m` (N, 2, 6). The minus sign: a
/// muscle pulls to shorten, and r = ∂ℓ/∂θ.
///
/// # Errors
/// Candle errors on mismatched shapes.
pub fn muscle_torque(force_n: &Tensor, moment_arm_m: &Tensor) -> Result<Tensor> {
    Ok(force_n
        .unsqueeze(1)?
        .broadcast_mul(moment_arm_m)?
        .sum(2)?
        .neg()?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_computed_geometry() {
        // θ = (π/2 + 0.2, 0.5), ω = (1, −2): φ = (0.2, 0.5).
        let dev = Device::Cpu;
        let c = GeometryConstants::new(&dev, DType::F64).unwrap();
        let theta = [std::f64::consts::FRAC_PI_2 + 0.2, 0.5];
        let omega = [1.0, -2.0];
        let j = JointState::uniform(1, theta, omega, &dev, DType::F64).unwrap();
        let g = compute(&c, &j).unwrap();
        let flat = |t: &Tensor| t.flatten_all().unwrap().to_vec1::<f64>().unwrap();
        let (len, vel, r) = (
            flat(&g.mt_length_m),
            flat(&g.mt_velocity_m_s),
            flat(&g.moment_arm_m),
        );
        let phi = [0.2, 0.5];
        for i in 0..MUSCLES {
            let mut want_len = GEOMETRY_A0_M[i];
            let mut want_vel = 0.0;
            for j in 0..JOINTS {
                let (a1, a2) = (GEOMETRY_A1_M[j][i], GEOMETRY_A2_M[j][i]);
                want_len += a1 * phi[j] + a2 * phi[j] * phi[j];
                let want_r = a1 + 2.0 * a2 * phi[j];
                assert!((r[j * MUSCLES + i] - want_r).abs() < 1e-15);
                want_vel += omega[j] * want_r;
            }
            assert!((len[i] - want_len).abs() < 1e-15, "length {i}");
            assert!((vel[i] - want_vel).abs() < 1e-15, "velocity {i}");
        }
        // Biceps (index 4) by hand: ℓ = 0.3329 − 0.03·0.2 − 0.016·0.5 − 5.7e−3·0.25.
        assert!((len[4] - (0.3329 - 0.006 - 0.008 - 0.001425)).abs() < 1e-15);
    }

    #[test]
    fn torque_sign_and_sum() {
        let dev = Device::Cpu;
        let force = Tensor::new(&[[1.0f64, 2.0, 3.0, 4.0, 5.0, 6.0]], &dev).unwrap();
        let r = Tensor::new(
            &[[
                [1.0f64, 0.0, 0.0, 0.0, 0.0, 1.0],
                [0.0, 0.0, 1.0, 0.0, 2.0, 0.0],
            ]],
            &dev,
        )
        .unwrap();
        let t = muscle_torque(&force, &r).unwrap().to_vec2::<f64>().unwrap();
        assert_eq!(t, vec![vec![-7.0, -13.0]]);
    }
}
