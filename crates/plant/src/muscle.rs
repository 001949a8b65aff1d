//! The rigid-tendon Hill muscle of docs/protocol.md §1.3 (MotorNet's `RigidTendonHillMuscle`,
//! after Kistemaker, Wong & Gribble 2010): first-order activation dynamics and the force of the
//! contractile and parallel elastic elements.
//!
//! The muscle knows musculotendon lengths and velocities; it never sees the skeleton. All
//! tensors are (N, 6), muscles in the order of [`crate::params`].

use std::sync::Arc;

use candle_core::{DType, Device, Tensor};

use crate::checks;
use crate::error::Result;
use crate::fused::muscle as fused_muscle;
use crate::params::{
    A_MIN, DT_S, FL_MIN, FL_WIDTH, FV_A_REL, FV_B_REL, FV_B_REL_REDUCTION, FV_ECCENTRIC_ASYMPTOTE,
    FV_Q_CRIT, FV_Q_LOW, FV_SLOPE_AS, F_MAX_N, L_CE_OPT_M, L_SE_M, MUSCLES, PE_SLACK_RATIO,
    PE_STIFFNESS, TAU_ACT_S, TAU_DEACT_S, TAU_SCALE_OFFSET, TAU_SCALE_SLOPE, V_MAX_PER_L_CE_PER_S,
};

/// State of the six muscles of a batch of arms; every field (N, 6).
///
/// As in MotorNet, the muscle state after a step is computed from the new activation and the
/// geometry *before* that step's skeleton update, so `length_m` and `velocity_m_s` lag the
/// arm's [`crate::Geometry`] by one step (they agree after a reset).
#[derive(Debug, Clone)]
pub struct MuscleState {
    /// Activation a ∈ [a_min, 1] (1).
    pub activation: Tensor,
    /// Contractile-element length max(ℓ − l_se, 0) (m).
    pub length_m: Tensor,
    /// Contractile-element velocity, equal to the musculotendon velocity v (m/s).
    pub velocity_m_s: Tensor,
    /// Passive force–length factor f_pe (1, in units of F_max).
    pub f_pe: Tensor,
    /// Active force–length factor f_ce (1).
    pub f_ce: Tensor,
    /// Active force max(f_v, 0) including activation, force–length and force–velocity (1, units of F_max).
    pub active: Tensor,
    /// Muscle force (active + f_pe) F_max (N).
    pub force_n: Tensor,
}

impl MuscleState {
    /// The same state cut from the autodiff graph.
    pub fn detach(&self) -> Self {
        Self {
            activation: self.activation.detach(),
            length_m: self.length_m.detach(),
            velocity_m_s: self.velocity_m_s.detach(),
            f_pe: self.f_pe.detach(),
            f_ce: self.f_ce.detach(),
            active: self.active.detach(),
            force_n: self.force_n.detach(),
        }
    }
}

/// The per-muscle constants as (1, 6) tensors of one dtype on one device.
#[derive(Debug)]
pub struct MuscleConstants {
    /// Tendon length l_se (m).
    pub l_se_m: Tensor,
    /// Optimal length l_ce (m).
    pub l_ce_m: Tensor,
    /// Passive slack length l_pe = 1.4 l_ce (m).
    pub l_pe_m: Tensor,
    /// Maximum velocity v_max = 10 l_ce (m/s).
    pub v_max_m_s: Tensor,
    /// Maximum isometric force F_max (N).
    pub f_max_n: Tensor,
}

impl MuscleConstants {
    /// Builds the constant tensors in `dtype` on `device`.
    ///
    /// # Errors
    /// Candle errors.
    pub fn new(device: &Device, dtype: DType) -> Result<Arc<Self>> {
        let c = |v: &[f64]| checks::constant(v, &[1, MUSCLES], device, dtype);
        let l_pe: Vec<f64> = L_CE_OPT_M.iter().map(|l| PE_SLACK_RATIO * l).collect();
        let v_max: Vec<f64> = L_CE_OPT_M
            .iter()
            .map(|l| V_MAX_PER_L_CE_PER_S * l)
            .collect();
        Ok(Arc::new(Self {
            l_se_m: c(&L_SE_M)?,
            l_ce_m: c(&L_CE_OPT_M)?,
            l_pe_m: c(&l_pe)?,
            v_max_m_s: c(&v_max)?,
            f_max_n: c(&F_MAX_N)?,
        }))
    }
}

/// Activation rate ȧ = (e − a) / τ (1/s), from `activation` and `excitation` (N, 6):
/// e = clip(excitation, a_min, 1), a = clip(activation, a_min, 1), s = 0.5 + 1.5 a,
/// τ = τ_act s if e > a else τ_deact / s.
///
/// # Errors
/// Candle errors on mismatched shapes.
pub fn activation_rate(activation: &Tensor, excitation: &Tensor) -> Result<Tensor> {
    let e = checks::clip(excitation, A_MIN, 1.0)?;
    let a = checks::clip(activation, A_MIN, 1.0)?;
    let s = a.affine(TAU_SCALE_SLOPE, TAU_SCALE_OFFSET)?;
    let tau = e.gt(&a)?.where_cond(
        &s.affine(TAU_ACT_S, 0.0)?,
        &s.recip()?.affine(TAU_DEACT_S, 0.0)?,
    )?;
    Ok((e - a)?.div(&tau)?)
}

/// Euler update of the activation, a' = clip(a + ȧ dt, a_min, 1), shape (N, 6).
///
/// # Errors
/// Candle errors on mismatched shapes.
pub fn next_activation(activation: &Tensor, rate: &Tensor) -> Result<Tensor> {
    checks::clip(&(activation + rate.affine(DT_S, 0.0)?)?, A_MIN, 1.0)
}

/// The muscle state for activation `activation` at musculotendon length `mt_length_m` (m) and
/// velocity `mt_velocity_m_s` (m/s), all (N, 6), per docs/protocol.md §1.3 (formulas at
/// [`contraction_reference`]).
///
/// On the CPU in f32 or f64 this runs the fused kernel of `fused/muscle.rs` (one custom op forward
/// and one backward: forward + backward about 2× faster than the composed operations, 124 vs
/// 231 µs at 256 rows, f32, one thread); elsewhere it
/// runs [`contraction_reference`]. Tests assert both agree in values and gradients.
///
/// # Errors
/// Candle errors on mismatched shapes.
pub fn contraction(
    c: &MuscleConstants,
    activation: &Tensor,
    mt_length_m: &Tensor,
    mt_velocity_m_s: &Tensor,
) -> Result<MuscleState> {
    let fused = activation.device().is_cpu()
        && matches!(activation.dtype(), DType::F32 | DType::F64)
        && activation.dims().len() == 2
        && activation.dims()[1] == MUSCLES;
    if !fused {
        return contraction_reference(c, activation, mt_length_m, mt_velocity_m_s);
    }
    let packed = fused_muscle::apply(activation, mt_length_m, mt_velocity_m_s)?;
    let block = |k: usize| -> Result<Tensor> { Ok(packed.narrow(0, k, 1)?.squeeze(0)?) };
    Ok(MuscleState {
        activation: activation.clone(),
        length_m: block(fused_muscle::LENGTH)?,
        velocity_m_s: mt_velocity_m_s.clone(),
        f_pe: block(fused_muscle::F_PE)?,
        f_ce: block(fused_muscle::F_CE)?,
        active: block(fused_muscle::ACTIVE)?,
        force_n: block(fused_muscle::FORCE)?,
    })
}

/// The muscle state for activation `activation` at musculotendon length `mt_length_m` (m) and
/// velocity `mt_velocity_m_s` (m/s), all (N, 6), per docs/protocol.md §1.3, as composed tensor
/// operations (the readable reference of the fused kernel, used off the CPU):
///
/// len = max(ℓ − l_se, 0), len_n = len / l_ce, vel_n = v / v_max,
/// f_pe = k_pe max((len − l_pe) / l_ce, 0)², f_ce = max(1 − (len_n − 1)² / 0.66², 0.01),
/// and the force–velocity relation of Kistemaker et al. (2010): Hill's hyperbola with
/// A = 0.41 f_ce (len_n > 1) or 0.41 and activation-dependent B for shortening (vel_n < 0), and a
/// second hyperbola with eccentric asymptote 1.5 a f_ce and isometric slope matched for lengthening.
/// active = max(f_v, 0), force = (active + f_pe) F_max.
///
/// The two branches are selected on numerator and denominator before one division, so the
/// unselected branch never divides and cannot leak a NaN into the gradient.
///
/// # Errors
/// Candle errors on mismatched shapes.
pub fn contraction_reference(
    c: &MuscleConstants,
    activation: &Tensor,
    mt_length_m: &Tensor,
    mt_velocity_m_s: &Tensor,
) -> Result<MuscleState> {
    let a = activation;
    let len = mt_length_m.broadcast_sub(&c.l_se_m)?.relu()?;
    let len_n = len.broadcast_div(&c.l_ce_m)?;
    let vel_n = mt_velocity_m_s.broadcast_div(&c.v_max_m_s)?;
    let strain = len
        .broadcast_sub(&c.l_pe_m)?
        .relu()?
        .broadcast_div(&c.l_ce_m)?;
    let f_pe = strain.sqr()?.affine(PE_STIFFNESS, 0.0)?;
    let f_ce = checks::floor_at(
        &len_n
            .affine(1.0, -1.0)?
            .sqr()?
            .affine(-1.0 / (FL_WIDTH * FL_WIDTH), 1.0)?,
        FL_MIN,
    )?;
    // Hill constants of the concentric branch.
    let a_rel = len_n.gt(1.0)?.where_cond(
        &f_ce.affine(FV_A_REL, 0.0)?,
        &checks::full_like(FV_A_REL, &f_ce)?,
    )?;
    // b_rel = 5.2 (1 − 0.9 (a − 0.3) / (0.005 − 0.3))² below q_crit = 0.3, else 5.2.
    let b_slope = FV_B_REL_REDUCTION / (FV_Q_LOW - FV_Q_CRIT);
    let b_low = a
        .affine(-b_slope, 1.0 + b_slope * FV_Q_CRIT)?
        .sqr()?
        .affine(FV_B_REL, 0.0)?;
    let b_rel = a
        .lt(FV_Q_CRIT)?
        .where_cond(&b_low, &checks::full_like(FV_B_REL, &b_low)?)?;
    // Eccentric branch parameters (MotorNet's p1, p2, p3).
    let f_iso = (&f_ce * a)?;
    let slope_inv = ((&f_ce + &a_rel)? * a)?.div(&b_rel)?; // d0
    let p_num = f_iso.affine(0.5, 0.0)?;
    let p_den = slope_inv.affine(-2.0, FV_SLOPE_AS)?;
    let p1 = p_num.div(&p_den)?.neg()?;
    let p2 = p_num.sqr()?.div(&p_den)?;
    let p3 = f_iso.affine(-FV_ECCENTRIC_ASYMPTOTE, 0.0)?;
    // Shortening: (vel_n a A + f_iso B) / (B − vel_n).
    let num_short = ((&vel_n * a)? * &a_rel + (&f_iso * &b_rel)?)?;
    let den_short = (&b_rel - &vel_n)?;
    // Lengthening: (−p1 p3 + s_as p1 vel_n + p2 − p3 vel_n + s_as vel_n²) / (p1 + vel_n).
    let num_long = ((&p2 - (&p1 * &p3)?)?
        + (&vel_n
            * ((p1.affine(FV_SLOPE_AS, 0.0)? - &p3)? + vel_n.affine(FV_SLOPE_AS, 0.0)?)?)?)?;
    let den_long = (&p1 + &vel_n)?;
    let shortening = vel_n.lt(0.0)?;
    let f_v = shortening
        .where_cond(&num_short, &num_long)?
        .div(&shortening.where_cond(&den_short, &den_long)?)?;
    let active = f_v.relu()?;
    let force_n = (&active + &f_pe)?.broadcast_mul(&c.f_max_n)?;
    Ok(MuscleState {
        activation: a.clone(),
        length_m: len,
        velocity_m_s: mt_velocity_m_s.clone(),
        f_pe,
        f_ce,
        active,
        force_n,
    })
}

/// The muscle state after a reset: activation a_min everywhere and the forces at the given
/// musculotendon length and velocity (N, 6).
///
/// # Errors
/// Candle errors on mismatched shapes.
pub fn reset(
    c: &MuscleConstants,
    mt_length_m: &Tensor,
    mt_velocity_m_s: &Tensor,
) -> Result<MuscleState> {
    contraction(
        c,
        &reset_activation(mt_length_m)?,
        mt_length_m,
        mt_velocity_m_s,
    )
}

/// [`reset`] with the composed [`contraction_reference`] (the reference step path).
///
/// # Errors
/// Candle errors on mismatched shapes.
pub fn reset_reference(
    c: &MuscleConstants,
    mt_length_m: &Tensor,
    mt_velocity_m_s: &Tensor,
) -> Result<MuscleState> {
    contraction_reference(
        c,
        &reset_activation(mt_length_m)?,
        mt_length_m,
        mt_velocity_m_s,
    )
}

/// The activation after a reset: a_min everywhere, shaped as `mt_length_m` (N, 6), detached.
fn reset_activation(mt_length_m: &Tensor) -> Result<Tensor> {
    Ok(mt_length_m.ones_like()?.affine(A_MIN, 0.0)?.detach())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dev() -> Device {
        Device::Cpu
    }

    fn row(values: [f64; MUSCLES]) -> Tensor {
        Tensor::from_slice(&values, (1, MUSCLES), &dev()).unwrap()
    }

    fn vec(t: &Tensor) -> Vec<f64> {
        t.flatten_all().unwrap().to_vec1::<f64>().unwrap()
    }

    /// Musculotendon length that puts the contractile element at `ratio` optimal lengths.
    fn mt_length_at(ratio: f64) -> Tensor {
        row(std::array::from_fn(|i| L_SE_M[i] + ratio * L_CE_OPT_M[i]))
    }

    #[test]
    fn force_length_is_one_at_optimal_length() {
        let c = MuscleConstants::new(&dev(), DType::F64).unwrap();
        let zero = row([0.0; MUSCLES]);
        let m = contraction(&c, &row([1.0; MUSCLES]), &mt_length_at(1.0), &zero).unwrap();
        for f in vec(&m.f_ce) {
            assert!((f - 1.0).abs() < 1e-12, "f_ce at optimum {f}");
        }
        // Isometric (vel = 0) and fully active: active = a f_ce = 1, force = F_max.
        for (i, f) in vec(&m.force_n).iter().enumerate() {
            assert!((f - F_MAX_N[i]).abs() < 1e-9, "force {f}");
        }
        // Half an optimal length shorter: 1 − 0.5² / 0.66².
        let m = contraction(&c, &row([1.0; MUSCLES]), &mt_length_at(0.5), &zero).unwrap();
        for f in vec(&m.f_ce) {
            assert!((f - (1.0 - 0.25 / 0.4356)).abs() < 1e-12);
        }
        // Far from the optimum the active curve is floored at 0.01.
        let m = contraction(&c, &row([1.0; MUSCLES]), &mt_length_at(0.1), &zero).unwrap();
        assert!(vec(&m.f_ce).iter().all(|f| (f - 0.01).abs() < 1e-15));
    }

    #[test]
    fn passive_force_is_zero_below_slack() {
        let c = MuscleConstants::new(&dev(), DType::F64).unwrap();
        let zero = row([0.0; MUSCLES]);
        let a = row([A_MIN; MUSCLES]);
        for ratio in [0.5, 1.0, 1.39] {
            let m = contraction(&c, &a, &mt_length_at(ratio), &zero).unwrap();
            assert!(vec(&m.f_pe).iter().all(|&f| f == 0.0), "f_pe at {ratio}");
        }
        // At 1.53 l_ce the strain is 0.13: f_pe = 0.13² / 0.26² = 0.25.
        let m = contraction(&c, &a, &mt_length_at(1.53), &zero).unwrap();
        assert!(vec(&m.f_pe).iter().all(|f| (f - 0.25).abs() < 1e-12));
        // A musculotendon shorter than its tendon: zero length, no negative lengths.
        let m = contraction(&c, &a, &row([0.0; MUSCLES]), &zero).unwrap();
        assert!(vec(&m.length_m).iter().all(|&l| l == 0.0));
    }

    #[test]
    fn force_velocity_hand_computed() {
        let c = MuscleConstants::new(&dev(), DType::F64).unwrap();
        let a = 0.5;
        let v_max: Vec<f64> = L_CE_OPT_M.iter().map(|l| 10.0 * l).collect();
        // Shortening at −0.2 v_max at optimal length: A = 0.41, B = 5.2 (a ≥ 0.3):
        // f_v = (−0.2 · 0.5 · 0.41 + 0.5 · 5.2) / (5.2 + 0.2).
        let vel = row(std::array::from_fn(|i| -0.2 * v_max[i]));
        let m = contraction(&c, &row([a; MUSCLES]), &mt_length_at(1.0), &vel).unwrap();
        let want = (-0.2 * a * 0.41 + a * 5.2) / 5.4;
        assert!(vec(&m.active).iter().all(|f| (f - want).abs() < 1e-12));
        // Lengthening at +0.1 v_max: d0 = a (1 + 0.41) / 5.2, p's as in docs/protocol.md §1.3.
        let vel = row(std::array::from_fn(|i| 0.1 * v_max[i]));
        let m = contraction(&c, &row([a; MUSCLES]), &mt_length_at(1.0), &vel).unwrap();
        let (fa, d0) = (a, a * 1.41 / 5.2);
        let (pn, pd) = (fa / 2.0, 0.001 - 2.0 * d0);
        let (p1, p2, p3) = (-pn / pd, pn * pn / pd, -1.5 * fa);
        let x = 0.1;
        let want = (-p1 * p3 + 0.001 * p1 * x + p2 - p3 * x + 0.001 * x * x) / (p1 + x);
        assert!(
            want > a && want < 1.5 * a,
            "eccentric force between iso and asymptote"
        );
        assert!(vec(&m.active).iter().all(|f| (f - want).abs() < 1e-12));
        // Isometric: both branches give a f_ce.
        let m = contraction(&c, &row([a; MUSCLES]), &mt_length_at(1.0), &row([0.0; 6])).unwrap();
        assert!(vec(&m.active).iter().all(|f| (f - a).abs() < 1e-12));
    }

    /// Inputs spanning every branch: a below and above q_crit, lengths from slack tendon
    /// (len = 0) through the f_ce floor and the optimum to passive stretch, shortening and
    /// lengthening up to ±v_max (where f_v is clipped at 0).
    fn branch_inputs(rows: usize, dtype: DType) -> (Tensor, Tensor, Tensor) {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(17);
        let mut a = vec![];
        let mut l = vec![];
        let mut v = vec![];
        for _ in 0..rows {
            for m in 0..MUSCLES {
                a.push(rng.random_range(A_MIN..1.0));
                l.push(L_SE_M[m] + rng.random_range(-0.1..1.9) * L_CE_OPT_M[m]);
                v.push(rng.random_range(-1.2..1.2) * V_MAX_PER_L_CE_PER_S * L_CE_OPT_M[m]);
            }
        }
        let t = |x: Vec<f64>| {
            Tensor::from_vec(x, (rows, MUSCLES), &dev())
                .unwrap()
                .to_dtype(dtype)
                .unwrap()
        };
        (t(a), t(l), t(v))
    }

    fn fields(m: &MuscleState) -> [Tensor; 5] {
        [
            m.force_n.clone(),
            m.f_pe.clone(),
            m.f_ce.clone(),
            m.active.clone(),
            m.length_m.clone(),
        ]
    }

    #[test]
    fn fused_kernel_matches_reference_values_and_gradients() {
        use candle_core::Var;
        let c = MuscleConstants::new(&dev(), DType::F64).unwrap();
        let rows = 200;
        let (a, l, v) = branch_inputs(rows, DType::F64);
        let (va, vl, vv) = (
            Var::from_tensor(&a).unwrap(),
            Var::from_tensor(&l).unwrap(),
            Var::from_tensor(&v).unwrap(),
        );
        let fused = contraction(&c, va.as_tensor(), vl.as_tensor(), vv.as_tensor()).unwrap();
        let reference =
            contraction_reference(&c, va.as_tensor(), vl.as_tensor(), vv.as_tensor()).unwrap();
        // Every branch is visited.
        let active = vec(&reference.active);
        assert!(active.contains(&0.0), "f_v clipped somewhere");
        assert!(
            vec(&reference.f_pe).iter().any(|&x| x > 0.0),
            "passive stretch somewhere"
        );
        assert!(
            vec(&reference.f_ce).contains(&FL_MIN),
            "f_ce floor somewhere"
        );
        assert!(vec(&reference.length_m).contains(&0.0), "slack somewhere");
        for (f, r) in fields(&fused).iter().zip(fields(&reference).iter()) {
            for (x, y) in vec(f).iter().zip(vec(r)) {
                assert!((x - y).abs() <= 1e-12 * y.abs().max(1.0), "{x} vs {y}");
            }
        }
        // Gradients of a random weighting of all five outputs.
        let weights: Vec<Tensor> = (0..5)
            .map(|k| {
                let w: Vec<f64> = (0..rows * MUSCLES)
                    .map(|i| ((i * 7 + k * 13) % 17) as f64 / 17.0 - 0.4)
                    .collect();
                Tensor::from_vec(w, (rows, MUSCLES), &dev()).unwrap()
            })
            .collect();
        let loss = |m: &MuscleState| {
            let mut total = Tensor::zeros((), DType::F64, &dev()).unwrap();
            for (f, w) in fields(m).iter().zip(&weights) {
                total = (total + (f * w).unwrap().sum_all().unwrap()).unwrap();
            }
            total
        };
        let gf = loss(&fused).backward().unwrap();
        let gr = loss(&reference).backward().unwrap();
        for var in [&va, &vl, &vv] {
            let x = vec(gf.get(var.as_tensor()).unwrap());
            let y = vec(gr.get(var.as_tensor()).unwrap());
            let scale = y.iter().fold(1.0f64, |m, v| m.max(v.abs()));
            for (i, (x, y)) in x.iter().zip(&y).enumerate() {
                assert!((x - y).abs() <= 1e-10 * scale, "gradient {i}: {x} vs {y}");
            }
        }
        // f32: the fused kernel (f64 inside) and the f32 reference agree to f32 precision.
        let c32 = MuscleConstants::new(&dev(), DType::F32).unwrap();
        let (a, l, v) = branch_inputs(rows, DType::F32);
        let f = contraction(&c32, &a, &l, &v).unwrap();
        let r = contraction_reference(&c32, &a, &l, &v).unwrap();
        let to64 = |t: &Tensor| vec(&t.to_dtype(DType::F64).unwrap());
        for (x, y) in to64(&f.force_n).iter().zip(to64(&r.force_n)) {
            assert!(
                (x - y).abs() <= 1e-4 * y.abs().max(1.0),
                "f32 force {x} vs {y}"
            );
        }
    }

    #[test]
    fn activation_dynamics_hand_computed() {
        // a = 0.2, e = 0.7: τ = 0.015 (0.5 + 0.3) = 0.012, ȧ = 0.5 / 0.012.
        let rate = activation_rate(&row([0.2; 6]), &row([0.7; 6])).unwrap();
        assert!(vec(&rate).iter().all(|r| (r - 0.5 / 0.012).abs() < 1e-9));
        // a = 0.6, e = 0.1: τ = 0.05 / 1.4, ȧ = −0.5 · 1.4 / 0.05 = −14.
        let rate = activation_rate(&row([0.6; 6]), &row([0.1; 6])).unwrap();
        assert!(vec(&rate).iter().all(|r| (r + 14.0).abs() < 1e-9));
        // Excitation is clipped to [a_min, 1] and so is the new activation.
        // a = 0.9, e = 3 → 1: τ = 0.015 (0.5 + 1.35), ȧ = 0.1 / τ.
        let rate = activation_rate(&row([0.9; 6]), &row([3.0; 6])).unwrap();
        assert!(vec(&rate)
            .iter()
            .all(|r| (r - 0.1 / (0.015 * 1.85)).abs() < 1e-9));
        let next = next_activation(&row([0.99; 6]), &row([10.0; 6])).unwrap();
        assert!(vec(&next).iter().all(|&a| a == 1.0));
        let rate = activation_rate(&row([A_MIN; 6]), &row([-1.0; 6])).unwrap();
        assert!(vec(&rate).iter().all(|&r| r == 0.0));
    }
}
