//! Fused CPU kernel of [`crate::muscle::contraction_reference`]: the Hill muscle's forward pass
//! and its analytic backward as one candle custom op.
//!
//! The composed version builds ~50 tensor operations per call, and candle's backward of each
//! allocates and walks again; this kernel does one pass over the (N, 6) elements forward and one
//! backward, in f64 internally for f32 and f64 tensors. The formulas, the branch conditions and the
//! gradient conventions at the kinks (gradient on the `≥` side of every `relu`, through `x` where
//! `floor_at(x, lo)` keeps `x`) are those of the reference; `tests` assert that both agree in
//! values and gradients on every branch.
//!
//! Output: one (5, N, 6) tensor, blocks [force (N), f_pe, f_ce, active, length (m)].

use candle_core::{CpuStorage, Layout, Shape, Tensor, WithDType};
use fused::op::{self, CpuOp3, Float, Inputs3};

use crate::fused::lanes::Num;
use crate::params::{
    FL_MIN, FL_WIDTH, FV_A_REL, FV_B_REL, FV_B_REL_REDUCTION, FV_ECCENTRIC_ASYMPTOTE, FV_Q_CRIT,
    FV_Q_LOW, FV_SLOPE_AS, F_MAX_N, L_CE_OPT_M, L_SE_M, MUSCLES, PE_SLACK_RATIO, PE_STIFFNESS,
    V_MAX_PER_L_CE_PER_S,
};

/// Number of output blocks.
pub(crate) const BLOCKS: usize = 5;
/// Block index of the force.
pub(crate) const FORCE: usize = 0;
/// Block index of f_pe.
pub(crate) const F_PE: usize = 1;
/// Block index of f_ce.
pub(crate) const F_CE: usize = 2;
/// Block index of the active force.
pub(crate) const ACTIVE: usize = 3;
/// Block index of the contractile length.
pub(crate) const LENGTH: usize = 4;

/// Outputs of one element (or of [`crate::fused::lanes::LANES`] elements) and their partial
/// derivatives with respect to (activation, musculotendon length, musculotendon velocity).
pub(crate) struct Element<T = f64> {
    /// Outputs, per block index.
    pub(crate) out: [T; BLOCKS],
    /// `d[k] = [∂out_k/∂a, ∂out_k/∂ℓ, ∂out_k/∂v]`.
    pub(crate) d: [[T; 3]; BLOCKS],
}

/// 1 / l_ce per muscle (1/m): divisions by constants become multiplications.
const INV_L_CE: [f64; MUSCLES] = {
    let mut v = [0.0; MUSCLES];
    let mut i = 0;
    while i < MUSCLES {
        v[i] = 1.0 / L_CE_OPT_M[i];
        i += 1;
    }
    v
};
/// 1 / v_max per muscle (s/m).
const INV_V_MAX: [f64; MUSCLES] = {
    let mut v = [0.0; MUSCLES];
    let mut i = 0;
    while i < MUSCLES {
        v[i] = 1.0 / (V_MAX_PER_L_CE_PER_S * L_CE_OPT_M[i]);
        i += 1;
    }
    v
};
/// 1 / 0.66² of the force–length parabola (1).
const INV_FL_WIDTH_SQ: f64 = 1.0 / (FL_WIDTH * FL_WIDTH);

/// The Hill model of docs/protocol.md §1.3 for muscle `m` at activation `a`, musculotendon length
/// `l` (m) and velocity `v` (m/s), with its partial derivatives (forward-mode, by hand), on one
/// value or on [`crate::fused::lanes::LANES`] values of the same muscle at once (the same IEEE operations
/// per lane). Every branch is a select of both sides.
#[inline(always)]
pub(crate) fn element<T: Num>(m: usize, a: T, l: T, v: T) -> Element<T> {
    let c = T::splat;
    let (zero, one) = (c(0.0), c(1.0));
    let (l_se, l_ce, f_max) = (c(L_SE_M[m]), c(L_CE_OPT_M[m]), c(F_MAX_N[m]));
    let l_pe = c(PE_SLACK_RATIO) * l_ce;
    let (inv_l_ce, inv_v_max) = (c(INV_L_CE[m]), c(INV_V_MAX[m]));
    // Derivatives are carried as [∂/∂a, ∂/∂ℓ, ∂/∂v].
    let stretch = l - l_se;
    let taut = stretch.ge(zero);
    let len = T::select(taut, stretch, zero);
    let d_len = T::select(taut, one, zero);
    let len_n = len * inv_l_ce;
    let d_len_n = d_len * inv_l_ce;
    let vel_n = v * inv_v_max;
    let d_vel_n = inv_v_max;
    let over = len - l_pe;
    let stretched = over.ge(zero);
    let strain = T::select(stretched, over * inv_l_ce, zero);
    let d_strain = T::select(stretched, d_len * inv_l_ce, zero);
    let f_pe = c(PE_STIFFNESS) * strain * strain;
    let d_f_pe = c(2.0 * PE_STIFFNESS) * strain * d_strain;
    let x = one - (len_n - one) * (len_n - one) * c(INV_FL_WIDTH_SQ);
    let floored = x.lt(c(FL_MIN));
    let f_ce = T::select(floored, c(FL_MIN), x);
    let d_f_ce = T::select(
        floored,
        zero,
        c(-2.0) * (len_n - one) * c(INV_FL_WIDTH_SQ) * d_len_n,
    );
    let long = len_n.gt(one);
    let a_rel = T::select(long, c(FV_A_REL) * f_ce, c(FV_A_REL));
    let d_a_rel = T::select(long, c(FV_A_REL) * d_f_ce, zero);
    let b_slope = -FV_B_REL_REDUCTION / (FV_Q_LOW - FV_Q_CRIT);
    let low = a.lt(c(FV_Q_CRIT));
    let u = one + c(b_slope) * (a - c(FV_Q_CRIT));
    let b_rel = T::select(low, c(FV_B_REL) * u * u, c(FV_B_REL));
    let d_b_rel = T::select(low, c(2.0 * FV_B_REL) * u * c(b_slope), zero);
    // ∂/∂a and ∂/∂ℓ of the intermediate quantities (none depends on v).
    let f_iso = f_ce * a;
    let df_iso = [f_ce, d_f_ce * a];
    let inv_b = one / b_rel;
    let d0 = a * (f_ce + a_rel) * inv_b;
    let dd0 = [
        (f_ce + a_rel) * inv_b - d0 * d_b_rel * inv_b,
        a * (d_f_ce + d_a_rel) * inv_b,
    ];
    let pn = c(0.5) * f_iso;
    let pd = c(FV_SLOPE_AS) - c(2.0) * d0;
    let inv_pd = one / pd;
    let p1 = -pn * inv_pd;
    let p2 = pn * pn * inv_pd;
    let p3 = c(-FV_ECCENTRIC_ASYMPTOTE) * f_iso;
    let mut dp1 = [zero; 2];
    let mut dp2 = [zero; 2];
    let mut dp3 = [zero; 2];
    for k in 0..2 {
        let (dpn, dpd) = (c(0.5) * df_iso[k], c(-2.0) * dd0[k]);
        dp1[k] = -(dpn * pd - pn * dpd) * inv_pd * inv_pd;
        dp2[k] = (c(2.0) * pn * dpn * pd - pn * pn * dpd) * inv_pd * inv_pd;
        dp3[k] = c(-FV_ECCENTRIC_ASYMPTOTE) * df_iso[k];
    }
    let d_b = [d_b_rel, zero];
    let d_a_rel2 = [zero, d_a_rel];
    // Shortening (vel_n < 0): num, den and their derivatives [∂/∂a, ∂/∂ℓ, ∂/∂vel_n].
    let num_s = vel_n * a * a_rel + f_iso * b_rel;
    let den_s = b_rel - vel_n;
    let dnum_s = [
        vel_n * a_rel + vel_n * a * d_a_rel2[0] + df_iso[0] * b_rel + f_iso * d_b[0],
        vel_n * a * d_a_rel2[1] + df_iso[1] * b_rel + f_iso * d_b[1],
        a * a_rel,
    ];
    let dden_s = [d_b[0], d_b[1], c(-1.0)];
    // Lengthening.
    let s_as = c(FV_SLOPE_AS);
    let num_l = -p1 * p3 + s_as * p1 * vel_n + p2 - p3 * vel_n + s_as * vel_n * vel_n;
    let den_l = p1 + vel_n;
    let dn =
        |k: usize| -dp1[k] * p3 - p1 * dp3[k] + s_as * dp1[k] * vel_n + dp2[k] - dp3[k] * vel_n;
    let dnum_l = [dn(0), dn(1), s_as * p1 - p3 + c(2.0) * s_as * vel_n];
    let dden_l = [dp1[0], dp1[1], one];
    let shortening = vel_n.lt(zero);
    let num = T::select(shortening, num_s, num_l);
    let den = T::select(shortening, den_s, den_l);
    let dnum: [T; 3] = std::array::from_fn(|k| T::select(shortening, dnum_s[k], dnum_l[k]));
    let dden: [T; 3] = std::array::from_fn(|k| T::select(shortening, dden_s[k], dden_l[k]));
    let inv_den = one / den;
    let f_v = num * inv_den;
    let df_v: [T; 3] = std::array::from_fn(|k| (dnum[k] * den - num * dden[k]) * inv_den * inv_den);
    let pulling = f_v.ge(zero);
    let active = T::select(pulling, f_v, zero);
    let d_active = [
        T::select(pulling, df_v[0], zero),
        T::select(pulling, df_v[1], zero),
        T::select(pulling, df_v[2] * d_vel_n, zero),
    ];
    let force = (active + f_pe) * f_max;
    let d_force = [
        d_active[0] * f_max,
        (d_active[1] + d_f_pe) * f_max,
        d_active[2] * f_max,
    ];
    let mut d = [[zero; 3]; BLOCKS];
    d[FORCE] = d_force;
    d[F_PE] = [zero, d_f_pe, zero];
    d[F_CE] = [zero, d_f_ce, zero];
    d[ACTIVE] = d_active;
    d[LENGTH] = [zero, d_len, zero];
    let mut out = [zero; BLOCKS];
    out[FORCE] = force;
    out[F_PE] = f_pe;
    out[F_CE] = f_ce;
    out[ACTIVE] = active;
    out[LENGTH] = len;
    Element { out, d }
}

/// The op's name in errors.
const OP: &str = "hill-muscle";

/// The contiguous values of the three inputs, as `T`.
fn values<'a, T: WithDType>(inputs: Inputs3<'a>) -> candle_core::Result<[&'a [T]; 3]> {
    let [(sa, la), (sl, ll), (sv, lv)] = inputs;
    Ok([
        op::contiguous(OP, "activation", sa, la)?,
        op::contiguous(OP, "mt_length", sl, ll)?,
        op::contiguous(OP, "mt_velocity", sv, lv)?,
    ])
}

/// The (5, N, 6) output in dtype `T` (computed in f64).
fn forward<T: WithDType>(inputs: Inputs3<'_>) -> candle_core::Result<CpuStorage> {
    let [a, l, v] = values::<T>(inputs)?;
    let n = a.len();
    let mut out = vec![T::zero(); BLOCKS * n];
    for i in 0..n {
        let e = element(i % MUSCLES, a[i].to_f64(), l[i].to_f64(), v[i].to_f64());
        for k in 0..BLOCKS {
            out[k * n + i] = T::from_f64(e.out[k]);
        }
    }
    Ok(T::to_cpu_storage_owned(out))
}

/// The gradients of the tracked `tensors` (activation, mt_length, mt_velocity) in dtype `T`
/// (computed in f64), from their storages `inputs` and the output gradient.
fn backward<T: WithDType>(
    inputs: Inputs3<'_>,
    (grad, grad_layout): (&CpuStorage, &Layout),
    tensors: [&Tensor; 3],
) -> candle_core::Result<[Option<Tensor>; 3]> {
    let [av, lv, vv] = values::<T>(inputs)?;
    let g = op::contiguous::<T>(OP, "grad", grad, grad_layout)?;
    let n = av.len();
    let mut ga = vec![0.0; n];
    let mut gl = vec![0.0; n];
    let mut gv = vec![0.0; n];
    for i in 0..n {
        let e = element(i % MUSCLES, av[i].to_f64(), lv[i].to_f64(), vv[i].to_f64());
        for k in 0..BLOCKS {
            let gk = g[k * n + i].to_f64();
            if gk != 0.0 {
                ga[i] += gk * e.d[k][0];
                gl[i] += gk * e.d[k][1];
                gv[i] += gk * e.d[k][2];
            }
        }
    }
    let [a, l, v] = tensors;
    let back = |x: Vec<f64>, like: &Tensor| {
        op::if_tracked(like, || {
            op::tensor_like(x.into_iter().map(T::from_f64).collect(), like)
        })
    };
    Ok([back(ga, a)?, back(gl, l)?, back(gv, v)?])
}

/// The custom op: (activation, mt_length, mt_velocity), each contiguous (N, 6) → (5, N, 6).
pub(crate) struct HillMuscle;

impl CpuOp3 for HillMuscle {
    const NAME: &'static str = OP;

    fn forward(&self, inputs: Inputs3<'_>) -> candle_core::Result<(CpuStorage, Shape)> {
        let [(s1, l1), (s2, l2), (s3, l3)] = inputs;
        let n = l1.shape().elem_count();
        if l2.shape().elem_count() != n || l3.shape().elem_count() != n || n % MUSCLES != 0 {
            return Err(op::error(
                OP,
                format!("shapes {:?}, {:?}, {:?}", l1.dims(), l2.dims(), l3.dims()),
            ));
        }
        let storage = match op::float_dtype(OP, &[s1, s2, s3])? {
            Float::F32 => forward::<f32>(inputs)?,
            Float::F64 => forward::<f64>(inputs)?,
        };
        Ok((storage, Shape::from((BLOCKS, n / MUSCLES, MUSCLES))))
    }

    fn backward(&self, inputs: [&Tensor; 3], _res: &Tensor, grad: &Tensor) -> op::Gradients3 {
        let [a, l, v] = inputs;
        let grad = grad.contiguous()?;
        op::with_cpu(
            OP,
            [a, l, v, &grad],
            |[sa, sl, sv, g]| match op::float_dtype(OP, &[sa.0, sl.0, sv.0, g.0])? {
                Float::F32 => backward::<f32>([sa, sl, sv], g, [a, l, v]),
                Float::F64 => backward::<f64>([sa, sl, sv], g, [a, l, v]),
            },
        )
    }
}

/// The (5, N, 6) output of [`HillMuscle`] for activation, musculotendon length (m) and velocity
/// (m/s), each (N, 6) on the CPU in one float dtype (f32 or f64).
///
/// # Errors
/// candle errors naming the op for mismatched shapes or dtypes.
pub(crate) fn apply(
    activation: &Tensor,
    mt_length_m: &Tensor,
    mt_velocity_m_s: &Tensor,
) -> candle_core::Result<Tensor> {
    op::apply3([activation, mt_length_m, mt_velocity_m_s], HillMuscle)
}
