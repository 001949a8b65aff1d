//! The arithmetic of one fused arm step for one row, forward and reverse, in f64.
//!
//! This is [`crate::arm::step`] (docs/protocol.md §1.4) written out per arm instead of as tensor
//! operations: [`forward`] records every intermediate value in a [`Tape`], [`backward`] replays the
//! chain rule through it by hand (reverse mode). The custom op of `step` calls both (over the rows, in `rows`) over the
//! rows of a batch. Formulas, branch conditions and gradient conventions at the kinks are those of
//! the composed reference ([`crate::arm::step`] with [`crate::Implementation::Reference`]):
//!
//! - `clip(x, lo, hi)` passes the gradient where lo ≤ x ≤ hi (the reference's two selects);
//! - τ = τ_act s where e > â (strict), else τ_deact / s;
//! - a clipped joint angle (θ' ≤ lower or θ' ≥ upper limit) and a blocked joint velocity get no
//!   gradient; the velocity bound passes the gradient where |ω'| ≤ bound;
//! - the muscle is [`crate::fused::muscle`]'s element, whose conventions match
//!   [`crate::muscle::contraction_reference`].
//!
//! The clip bounds are rounded to the storage precision first ([`Precision::round`]), as the
//! reference compares f32 values with f32 bounds; the new joint state and activation are rounded
//! too before the geometry and hand of the new state are computed from them, so every derived
//! output is a function of the stored state, as in the reference.

// The per-muscle and per-joint loops index several parallel arrays at once, as the formulas do.
#![allow(clippy::needless_range_loop)]

use crate::fused::lanes::Num;
use crate::fused::muscle::{self, element};
use crate::params::{
    A_MIN, DT_S, GEOMETRY_A0_M, GEOMETRY_A1_M, GEOMETRY_A2_M, GEOMETRY_ANGLE_OFFSET_RAD,
    INERTIA_C11_KG_M2, INERTIA_C12_KG_M2, INERTIA_D11_KG_M2, INERTIA_D12_KG_M2, JOINTS,
    JOINT_MAX_RAD, JOINT_MIN_RAD, JOINT_VELOCITY_LIMIT_RAD_S, L1_M, L2_M, MUSCLES, TAU_ACT_S,
    TAU_DEACT_S, TAU_SCALE_OFFSET, TAU_SCALE_SLOPE,
};

const C11: f64 = INERTIA_C11_KG_M2;
const C12: f64 = INERTIA_C12_KG_M2;
const D11: f64 = INERTIA_D11_KG_M2;
const D12: f64 = INERTIA_D12_KG_M2;

/// The storage precision of the tensors the kernel reads and writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Precision {
    /// f32 tensors (values rounded to f32 where the reference rounds them).
    F32,
    /// f64 tensors (no rounding).
    F64,
}

impl Precision {
    /// `x` rounded to the storage precision.
    #[inline(always)]
    pub(crate) fn round(self, x: f64) -> f64 {
        match self {
            Precision::F32 => x as f32 as f64,
            Precision::F64 => x,
        }
    }
}

/// Cosines and sines of the link angles and of the elbow angle of one joint state:
/// `[c1, s1, c12, s12, c2, s2]` with c1 = cos θ1, c12 = cos(θ1 + θ2), c2 = cos θ2.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Trig {
    pub c1: f64,
    pub s1: f64,
    pub c12: f64,
    pub s12: f64,
    pub c2: f64,
    pub s2: f64,
}

impl Trig {
    /// The trigonometry of angles θ (rad).
    #[inline(always)]
    pub(crate) fn of(th: [f64; JOINTS]) -> Self {
        let (s1, c1) = th[0].sin_cos();
        let (s2, c2) = th[1].sin_cos();
        // Angle addition instead of a third sin_cos (same values to ~1e-16).
        Self {
            c1,
            s1,
            c12: c1 * c2 - s1 * s2,
            s12: s1 * c2 + c1 * s2,
            c2,
            s2,
        }
    }

    /// As stored in a block: `[c1, s1, c12, s12, c2, s2]`.
    pub(crate) fn to_array(self) -> [f64; 6] {
        [self.c1, self.s1, self.c12, self.s12, self.c2, self.s2]
    }

    /// From a stored block `[c1, s1, c12, s12, c2, s2]`.
    pub(crate) fn from_array(v: [f64; 6]) -> Self {
        Self {
            c1: v[0],
            s1: v[1],
            c12: v[2],
            s12: v[3],
            c2: v[4],
            s2: v[5],
        }
    }

    /// Hand position (m): x = L1 c1 + L2 c12, y = L1 s1 + L2 s12.
    #[inline(always)]
    fn hand(&self) -> [f64; 2] {
        [
            L1_M * self.c1 + L2_M * self.c12,
            L1_M * self.s1 + L2_M * self.s12,
        ]
    }

    /// Hand velocity (m/s) at joint velocity ω: vx = −L1 s1 ω1 − L2 s12 (ω1 + ω2),
    /// vy = L1 c1 ω1 + L2 c12 (ω1 + ω2).
    #[inline(always)]
    fn hand_velocity(&self, w: [f64; JOINTS]) -> [f64; 2] {
        let w12 = w[0] + w[1];
        [
            -L1_M * self.s1 * w[0] - L2_M * self.s12 * w12,
            L1_M * self.c1 * w[0] + L2_M * self.c12 * w12,
        ]
    }
}

/// Gradients with respect to the six trigonometric values of a [`Trig`].
#[derive(Debug, Clone, Copy, Default)]
struct TrigGrad {
    c1: f64,
    s1: f64,
    c12: f64,
    s12: f64,
    c2: f64,
    s2: f64,
}

impl TrigGrad {
    /// Chain rule into the joint angles: θ1 moves link 1 and link 12, θ2 link 12 and the elbow.
    #[inline(always)]
    fn into_angles(self, t: &Trig) -> [f64; JOINTS] {
        let link1 = -t.s1 * self.c1 + t.c1 * self.s1;
        let link12 = -t.s12 * self.c12 + t.c12 * self.s12;
        let elbow = -t.s2 * self.c2 + t.c2 * self.s2;
        [link1 + link12, link12 + elbow]
    }

    /// Adds the gradient of the hand position (gx, gy) and velocity (gvx, gvy) at ω.
    #[inline(always)]
    fn add_hand(&mut self, w: [f64; JOINTS], g_pos: [f64; 2], g_vel: [f64; 2]) {
        let w12 = w[0] + w[1];
        self.c1 += L1_M * (g_pos[0] + w[0] * g_vel[1]);
        self.c12 += L2_M * (g_pos[0] + w12 * g_vel[1]);
        self.s1 += L1_M * (g_pos[1] - w[0] * g_vel[0]);
        self.s12 += L2_M * (g_pos[1] - w12 * g_vel[0]);
    }
}

/// Musculotendon geometry of one arm (§1.2): moment arms r (m/rad), lengths ℓ (m), velocities v (m/s).
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Paths {
    pub r: [[f64; MUSCLES]; JOINTS],
    pub l: [f64; MUSCLES],
    pub v: [f64; MUSCLES],
}

impl Paths {
    /// With φ = θ − offset: r = a1 + 2 a2 φ, ℓ = a0 + Σ_j (a1 + a2 φ_j) φ_j, v = Σ_j ω_j r_j.
    #[inline(always)]
    pub(crate) fn of(th: [f64; JOINTS], w: [f64; JOINTS]) -> Self {
        let phi = [
            th[0] - GEOMETRY_ANGLE_OFFSET_RAD[0],
            th[1] - GEOMETRY_ANGLE_OFFSET_RAD[1],
        ];
        let mut p = Paths::default();
        for i in 0..MUSCLES {
            let mut l = GEOMETRY_A0_M[i];
            let mut v = 0.0;
            for j in 0..JOINTS {
                let (a1, a2) = (GEOMETRY_A1_M[j][i], GEOMETRY_A2_M[j][i]);
                p.r[j][i] = a1 + 2.0 * a2 * phi[j];
                l += (a1 + a2 * phi[j]) * phi[j];
                v += w[j] * p.r[j][i];
            }
            p.l[i] = l;
            p.v[i] = v;
        }
        p
    }

    /// Chain rule of gradients on (ℓ, v, r) into (θ, ω): ∂ℓ_i/∂θ_j = r_ji, ∂v_i/∂ω_j = r_ji,
    /// ∂v_i/∂θ_j = 2 a2_ji ω_j, ∂r_ji/∂θ_j = 2 a2_ji. Adds to `g_th`, `g_w`.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn backward(
        &self,
        w: [f64; JOINTS],
        g_l: &[f64; MUSCLES],
        g_v: &[f64; MUSCLES],
        g_r: Option<&[[f64; MUSCLES]; JOINTS]>,
        g_th: &mut [f64; JOINTS],
        g_w: &mut [f64; JOINTS],
    ) {
        for j in 0..JOINTS {
            let (mut gt, mut gw) = (0.0, 0.0);
            for i in 0..MUSCLES {
                let two_a2 = 2.0 * GEOMETRY_A2_M[j][i];
                gt += g_l[i] * self.r[j][i] + g_v[i] * w[j] * two_a2;
                if let Some(g_r) = g_r {
                    gt += g_r[j][i] * two_a2;
                }
                gw += g_v[i] * self.r[j][i];
            }
            g_th[j] += gt;
            g_w[j] += gw;
        }
    }
}

/// Inputs of one row: the state s_t, the excitation and the endpoint load (arm frame).
#[derive(Debug, Clone, Copy)]
pub(crate) struct RowIn {
    /// Joint angles (rad).
    pub th: [f64; JOINTS],
    /// Joint velocities (rad/s).
    pub w: [f64; JOINTS],
    /// Activation (1).
    pub a: [f64; MUSCLES],
    /// Muscle force of s_t (N).
    pub f: [f64; MUSCLES],
    /// Trigonometry of `th` (computed, or read from the previous step's output).
    pub trig: Trig,
    /// Excitation before clipping (1).
    pub u: [f64; MUSCLES],
    /// Endpoint load in the arm's frame (N).
    pub load: [f64; 2],
}

/// Every intermediate of stages 1–4 of one row's forward pass, as [`backward`] needs it.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Tape {
    // ---- activation dynamics
    e: [f64; MUSCLES],
    e_pass: [bool; MUSCLES],
    ah: [f64; MUSCLES],
    ah_pass: [bool; MUSCLES],
    s: [f64; MUSCLES],
    act: [bool; MUSCLES],
    inv_tau: [f64; MUSCLES],
    a_pass: [bool; MUSCLES],
    // ---- current geometry and skeleton
    /// Geometry of the current state (its velocities are the muscle state's velocity output).
    pub paths: Paths,
    rhs: [f64; JOINTS],
    inv_det: f64,
    alpha: [f64; JOINTS],
    th_pass: [bool; JOINTS],
    w_pass: [bool; JOINTS],
    blocked: [bool; JOINTS],
    // ---- the new state (stored precision)
    /// New joint angles (rad), velocities (rad/s) and activation (1).
    pub th_new: [f64; JOINTS],
    pub w_new: [f64; JOINTS],
    pub a_new: [f64; MUSCLES],
}

/// The outputs of stage 5 of one row (the muscle state of stage 3 is computed per muscle over
/// all rows, see `step`).
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Derived {
    /// Trigonometry, geometry, hand position and velocity of the new state (own frame).
    pub trig_new: Trig,
    pub paths_new: Paths,
    pub hand_new: [f64; 2],
    pub hand_velocity_new: [f64; 2],
}

/// Clip bounds in the storage precision.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Bounds {
    a_min: f64,
    one: f64,
    th_min: [f64; JOINTS],
    th_max: [f64; JOINTS],
    w_max: f64,
}

impl Bounds {
    /// The protocol's bounds rounded to `p`.
    pub(crate) fn new(p: Precision) -> Self {
        Self {
            a_min: p.round(A_MIN),
            one: 1.0,
            th_min: JOINT_MIN_RAD.map(|x| p.round(x)),
            th_max: JOINT_MAX_RAD.map(|x| p.round(x)),
            w_max: p.round(JOINT_VELOCITY_LIMIT_RAD_S),
        }
    }
}

/// `clip(x, lo, hi)` and whether the gradient passes (lo ≤ x ≤ hi).
#[inline(always)]
fn clip(x: f64, lo: f64, hi: f64) -> (f64, bool) {
    if x < lo {
        (lo, false)
    } else if x > hi {
        (hi, false)
    } else {
        (x, true)
    }
}

/// adj(M) = [[C12, −(C12 + D12 c2)], [·, C11 + D11 c2]] and det M, at cos θ2 = `c2`.
#[inline(always)]
fn inertia(c2: f64) -> (f64, f64, f64, f64) {
    let adj12 = -(C12 + D12 * c2);
    let adj22 = C11 + D11 * c2;
    let det = C12 * adj22 - adj12 * adj12;
    (C12, adj12, adj22, det)
}

/// Stages 1–4 of one row's forward pass (the order of [`crate::arm::step`]), without the
/// muscle's outputs (see [`derived`]).
#[inline(always)]
pub(crate) fn forward(x: &RowIn, b: &Bounds, p: Precision) -> Tape {
    let mut t = Tape::default();
    // 1. Activation rate from the current activation and the clipped excitation.
    let mut rate = [0.0; MUSCLES];
    for i in 0..MUSCLES {
        (t.e[i], t.e_pass[i]) = clip(x.u[i], b.a_min, b.one);
        (t.ah[i], t.ah_pass[i]) = clip(x.a[i], b.a_min, b.one);
        t.s[i] = TAU_SCALE_OFFSET + TAU_SCALE_SLOPE * t.ah[i];
        t.act[i] = t.e[i] > t.ah[i];
        t.inv_tau[i] = if t.act[i] {
            1.0 / (TAU_ACT_S * t.s[i])
        } else {
            t.s[i] * (1.0 / TAU_DEACT_S)
        };
        rate[i] = (t.e[i] - t.ah[i]) * t.inv_tau[i];
    }
    // 2. Joint acceleration from the current forces, moment arms and load.
    t.paths = Paths::of(x.th, x.w);
    let tr = &x.trig;
    let (fx, fy) = (x.load[0], x.load[1]);
    let mut rhs = [0.0; JOINTS];
    for (j, r) in rhs.iter_mut().enumerate() {
        let mut tau = 0.0;
        for i in 0..MUSCLES {
            tau -= x.f[i] * t.paths.r[j][i];
        }
        *r = tau;
    }
    let hand = tr.hand();
    rhs[0] += hand[0] * fy - hand[1] * fx;
    rhs[1] += L2_M * (tr.c12 * fy - tr.s12 * fx);
    let (w1, w2) = (x.w[0], x.w[1]);
    rhs[0] += D12 * tr.s2 * (2.0 * w1 + w2) * w2;
    rhs[1] -= D12 * tr.s2 * w1 * w1;
    let (adj11, adj12, adj22, det) = inertia(tr.c2);
    t.rhs = rhs;
    t.inv_det = 1.0 / det;
    t.alpha = [
        (adj11 * rhs[0] + adj12 * rhs[1]) * t.inv_det,
        (adj12 * rhs[0] + adj22 * rhs[1]) * t.inv_det,
    ];
    // 3. New activation (its muscle state is in [`derived`]).
    for i in 0..MUSCLES {
        let (a_new, pass) = clip(x.a[i] + rate[i] * DT_S, b.a_min, b.one);
        t.a_pass[i] = pass;
        t.a_new[i] = p.round(a_new);
    }
    // 4. Euler step of the skeleton with joint limits.
    for j in 0..JOINTS {
        let (w_clip, w_pass) = clip(x.w[j] + t.alpha[j] * DT_S, -b.w_max, b.w_max);
        let th_pre = x.th[j] + x.w[j] * DT_S;
        let below = th_pre <= b.th_min[j];
        let above = th_pre >= b.th_max[j];
        t.w_pass[j] = w_pass;
        t.blocked[j] = (w_clip < 0.0 && below) || (w_clip > 0.0 && above);
        t.th_pass[j] = !(below || above);
        t.w_new[j] = p.round(if t.blocked[j] { 0.0 } else { w_clip });
        t.th_new[j] = p.round(if above {
            b.th_max[j]
        } else if below {
            b.th_min[j]
        } else {
            th_pre
        });
    }
    t
}

/// The geometry, trigonometry and hand of the new joint state (stage 5), from the tape `t`.
#[inline(always)]
pub(crate) fn derived(t: &Tape) -> Derived {
    let mut d = Derived::default();
    d.trig_new = Trig::of(t.th_new);
    d.paths_new = Paths::of(t.th_new, t.w_new);
    d.hand_new = d.trig_new.hand();
    d.hand_velocity_new = d.trig_new.hand_velocity(t.w_new);
    d
}

/// Gradients of a loss with respect to every output of one row (own frame; the caller maps the
/// world-frame hand outputs into `hand` and `hand_velocity` first). The muscle outputs enter
/// through [`MuscleGrad`].
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct RowGradOut {
    pub th: [f64; JOINTS],
    pub w: [f64; JOINTS],
    pub trig: [f64; 6],
    pub l_new: [f64; MUSCLES],
    pub v_new: [f64; MUSCLES],
    pub r_new: [[f64; MUSCLES]; JOINTS],
    pub hand: [f64; 2],
    pub hand_velocity: [f64; 2],
}

/// Gradients of a loss with respect to the muscle's inputs of one row: the new activation a'
/// (including the activation output itself), the current musculotendon lengths ℓ and velocities
/// v (including the muscle velocity output), as [`muscle_grad`] computes them.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct MuscleGrad {
    pub a_new: [f64; MUSCLES],
    pub l: [f64; MUSCLES],
    pub v: [f64; MUSCLES],
}

/// Gradients of (a', ℓ, v) of muscle `m` from the gradients `g` of the five muscle outputs
/// (per block of [`crate::fused::muscle`]) plus `g_activation` (the activation output) and `g_velocity`
/// (the muscle velocity output); on one row or on [`crate::fused::lanes::LANES`] rows at once.
#[inline(always)]
pub(crate) fn muscle_grad<T: Num>(
    m: usize,
    a_new: T,
    l: T,
    v: T,
    g: [T; muscle::BLOCKS],
    g_activation: T,
    g_velocity: T,
) -> [T; 3] {
    let e = element(m, a_new, l, v);
    let mut out = [g_activation, T::splat(0.0), g_velocity];
    for k in 0..muscle::BLOCKS {
        for (o, d) in out.iter_mut().zip(e.d[k]) {
            *o = *o + g[k] * d;
        }
    }
    out
}

/// Gradients with respect to the inputs of one row.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct RowGradIn {
    pub th: [f64; JOINTS],
    pub w: [f64; JOINTS],
    pub a: [f64; MUSCLES],
    pub f: [f64; MUSCLES],
    pub u: [f64; MUSCLES],
    pub load: [f64; 2],
}

/// Reverse-mode pass of one row: the gradients of the inputs `x` from the gradients `g` of the
/// outputs, through the forward tape `t` of `x`; `trig_new` is the trigonometry of the new angles
/// as the forward pass wrote it.
#[inline(always)]
pub(crate) fn backward(
    x: &RowIn,
    t: &Tape,
    trig_new: &Trig,
    g: &RowGradOut,
    gm: &MuscleGrad,
) -> RowGradIn {
    let mut out = RowGradIn::default();
    // 5. New geometry, trigonometry and hand → new joint state.
    let mut g_th_new = g.th;
    let mut g_w_new = g.w;
    Paths::of(t.th_new, t.w_new).backward(
        t.w_new,
        &g.l_new,
        &g.v_new,
        Some(&g.r_new),
        &mut g_th_new,
        &mut g_w_new,
    );
    let tn = trig_new;
    let mut gt = TrigGrad {
        c1: g.trig[0],
        s1: g.trig[1],
        c12: g.trig[2],
        s12: g.trig[3],
        c2: g.trig[4],
        s2: g.trig[5],
    };
    gt.add_hand(t.w_new, g.hand, g.hand_velocity);
    let [gh1, gh2] = gt.into_angles(tn);
    g_th_new[0] += gh1;
    g_th_new[1] += gh2;
    // ∂v/∂ω of the hand velocity.
    let [gvx, gvy] = g.hand_velocity;
    g_w_new[0] += -(L1_M * tn.s1 + L2_M * tn.s12) * gvx + (L1_M * tn.c1 + L2_M * tn.c12) * gvy;
    g_w_new[1] += -L2_M * tn.s12 * gvx + L2_M * tn.c12 * gvy;
    // 4. Joint limits and Euler.
    let mut g_alpha = [0.0; JOINTS];
    for j in 0..JOINTS {
        let g_th_pre = if t.th_pass[j] { g_th_new[j] } else { 0.0 };
        let g_w_pre = if !t.blocked[j] && t.w_pass[j] {
            g_w_new[j]
        } else {
            0.0
        };
        out.th[j] += g_th_pre;
        out.w[j] += DT_S * g_th_pre + g_w_pre;
        g_alpha[j] = DT_S * g_w_pre;
    }
    // 3. Muscle on the current geometry (gradients in `gm`), and the activation update.
    let (g_l, g_v) = (gm.l, gm.v);
    let mut g_rate = [0.0; MUSCLES];
    for i in 0..MUSCLES {
        let g_pre = if t.a_pass[i] { gm.a_new[i] } else { 0.0 };
        out.a[i] += g_pre;
        g_rate[i] = DT_S * g_pre;
    }
    // 2. Acceleration α = adj(M) rhs / det M.
    let tr = &x.trig;
    let (adj11, adj12, adj22, det) = inertia(tr.c2);
    let _ = det;
    let g_rhs = [
        (adj11 * g_alpha[0] + adj12 * g_alpha[1]) * t.inv_det,
        (adj12 * g_alpha[0] + adj22 * g_alpha[1]) * t.inv_det,
    ];
    let rhs = t.rhs;
    let d_det = C12 * D11 - 2.0 * (C12 + D12 * tr.c2) * D12;
    let d_alpha_c2 = [
        (-D12 * rhs[1] - t.alpha[0] * d_det) * t.inv_det,
        (-D12 * rhs[0] + D11 * rhs[1] - t.alpha[1] * d_det) * t.inv_det,
    ];
    let mut gtc = TrigGrad {
        c2: g_alpha[0] * d_alpha_c2[0] + g_alpha[1] * d_alpha_c2[1],
        ..TrigGrad::default()
    };
    let mut g_r = [[0.0; MUSCLES]; JOINTS];
    for i in 0..MUSCLES {
        for j in 0..JOINTS {
            out.f[i] -= t.paths.r[j][i] * g_rhs[j];
            g_r[j][i] = -x.f[i] * g_rhs[j];
        }
    }
    // Load torque: rhs1 += (L1 c1 + L2 c12) Fy − (L1 s1 + L2 s12) Fx, rhs2 += L2 (c12 Fy − s12 Fx).
    let (fx, fy) = (x.load[0], x.load[1]);
    let hand = tr.hand();
    out.load[0] = -hand[1] * g_rhs[0] - L2_M * tr.s12 * g_rhs[1];
    out.load[1] = hand[0] * g_rhs[0] + L2_M * tr.c12 * g_rhs[1];
    gtc.c1 += L1_M * fy * g_rhs[0];
    gtc.s1 -= L1_M * fx * g_rhs[0];
    gtc.c12 += L2_M * fy * (g_rhs[0] + g_rhs[1]);
    gtc.s12 -= L2_M * fx * (g_rhs[0] + g_rhs[1]);
    // Coriolis: rhs1 += D12 s2 (2ω1 + ω2) ω2, rhs2 −= D12 s2 ω1².
    let (w1, w2) = (x.w[0], x.w[1]);
    gtc.s2 += D12 * ((2.0 * w1 + w2) * w2 * g_rhs[0] - w1 * w1 * g_rhs[1]);
    out.w[0] += D12 * tr.s2 * (2.0 * w2 * g_rhs[0] - 2.0 * w1 * g_rhs[1]);
    out.w[1] += D12 * tr.s2 * (2.0 * w1 + 2.0 * w2) * g_rhs[0];
    // Current geometry → current joint state (lengths and velocities of the muscle, moment arms of
    // the torque).
    t.paths
        .backward(x.w, &g_l, &g_v, Some(&g_r), &mut out.th, &mut out.w);
    let [gc1, gc2] = gtc.into_angles(tr);
    out.th[0] += gc1;
    out.th[1] += gc2;
    // 1. Activation rate ȧ = (e − â) / τ.
    for i in 0..MUSCLES {
        let gr = g_rate[i];
        // ȧ = (e − â) / τ(â): ∂ȧ/∂e = 1/τ, ∂ȧ/∂â = −1/τ − (e − â) τ'(â) / τ².
        let inv_tau = t.inv_tau[i];
        let d_tau = if t.act[i] {
            TAU_ACT_S * TAU_SCALE_SLOPE
        } else {
            -TAU_DEACT_S * TAU_SCALE_SLOPE / (t.s[i] * t.s[i])
        };
        let g_e = gr * inv_tau;
        let g_ah = -gr * inv_tau - gr * (t.e[i] - t.ah[i]) * inv_tau * inv_tau * d_tau;
        if t.e_pass[i] {
            out.u[i] = g_e;
        }
        if t.ah_pass[i] {
            out.a[i] += g_ah;
        }
    }
    out
}
