//! The fused arm step: one candle custom op per plant step, CPU kernels over the rows in f32 and
//! f64 (f64 arithmetic inside), with the hand-derived backward of `step_kernel`.
//!
//! The composed step ([`crate::StepPath::Reference`]) builds about 150 tensor operations per step
//! and candle's backward walks each of them again; this op reads the state, the command and the
//! loads once and writes every field of the new state in one (14, N, 6) tensor, and its backward
//! is one pass over the rows. The fields of [`crate::ArmState`] and [`crate::BimanualState`] are
//! views of that tensor (no copies), and the next step reads the tensor itself.
//!
//! Kernel structure (forward and backward alike): a per-row pass for the activation dynamics,
//! the skeleton and the new geometry, and a per-muscle pass over all rows for the Hill muscle,
//! four rows at a time ([`crate::lanes::F64x4`]); both compiled for AVX2 when the CPU has it
//! (runtime detection). The backward recomputes the forward tape per row instead of storing it
//! (measured faster: 75 vs 88 µs at 256 rows). At 256 rows, f32, one thread: forward 29 µs,
//! backward 75 µs (`cargo test --release -p plant kernel_timing -- --ignored --nocapture`).
//! A version with every per-row pass on four lanes as well was tried and was slower (45 / 116 µs:
//! the four-lane tape spills); it is not kept.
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
//! (built from the fields after a reset; slots 4 and 5 of the joint block are not read). With the
//! full layout the step reads the trigonometry block instead of recomputing it; its backward turns
//! every gradient into gradients of the angles, velocities, activations and forces, and returns
//! zeros for the derived blocks.

use candle_core::{CpuStorage, CustomOp3, Device, Layout, Shape, Storage, Tensor, WithDType};

use crate::geometry::Geometry;
use crate::lanes::{F64x4, LANES};
use crate::muscle::MuscleState;
use crate::muscle_fused;
use crate::params::{JOINTS, MUSCLES, SHOULDER_LEFT_WORLD_M, SHOULDER_RIGHT_WORLD_M};
use crate::skeleton::JointState;
use crate::step_kernel::{self, Bounds, MuscleGrad, Precision, RowGradOut, RowIn, Trig};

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
const W: usize = MUSCLES;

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
struct RowIo {
    /// Offset of the row's 6 excitations in the command.
    command: usize,
    /// Offset of the row's (Fx, Fy) in the load tensor.
    load: usize,
    /// x sign of the arm's frame in the world (and of the load's x component).
    sign: f64,
    /// The shoulder's world position (m).
    offset: [f64; 2],
}

impl RowLayout {
    fn command_dims(self, rows: usize) -> [usize; 2] {
        match self {
            RowLayout::Arms => [rows, MUSCLES],
            RowLayout::Bimanual => [rows / 2, 2 * MUSCLES],
        }
    }

    fn load_dims(self, rows: usize) -> [usize; 2] {
        match self {
            RowLayout::Arms => [rows, 2],
            RowLayout::Bimanual => [rows / 2, 4],
        }
    }

    #[inline(always)]
    fn row(self, r: usize, rows: usize) -> RowIo {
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

/// f32 and f64 storage access.
trait Float: Copy + Send + Sync + 'static {
    const PRECISION: Precision;
    fn get(self) -> f64;
    fn put(x: f64) -> Self;
    fn slice(s: &CpuStorage) -> Option<&[Self]>;
    fn storage(v: Vec<Self>) -> CpuStorage;
}

impl Float for f32 {
    const PRECISION: Precision = Precision::F32;
    #[inline(always)]
    fn get(self) -> f64 {
        self as f64
    }
    #[inline(always)]
    fn put(x: f64) -> Self {
        x as f32
    }
    fn slice(s: &CpuStorage) -> Option<&[Self]> {
        match s {
            CpuStorage::F32(v) => Some(v),
            _ => None,
        }
    }
    fn storage(v: Vec<Self>) -> CpuStorage {
        CpuStorage::F32(v)
    }
}

impl Float for f64 {
    const PRECISION: Precision = Precision::F64;
    #[inline(always)]
    fn get(self) -> f64 {
        self
    }
    #[inline(always)]
    fn put(x: f64) -> Self {
        x
    }
    fn slice(s: &CpuStorage) -> Option<&[Self]> {
        match s {
            CpuStorage::F64(v) => Some(v),
            _ => None,
        }
    }
    fn storage(v: Vec<Self>) -> CpuStorage {
        CpuStorage::F64(v)
    }
}

fn op_error(msg: String) -> candle_core::Error {
    candle_core::Error::Msg(format!("fused arm step: {msg}"))
}

/// The contiguous elements of `s` under `l`.
fn elements<'a, T: Float>(
    s: &'a CpuStorage,
    l: &Layout,
    what: &str,
) -> candle_core::Result<&'a [T]> {
    let (start, end) = l
        .contiguous_offsets()
        .ok_or_else(|| op_error(format!("`{what}` is not contiguous")))?;
    let v = T::slice(s).ok_or_else(|| op_error(format!("`{what}` has another dtype")))?;
    Ok(&v[start..end])
}

/// Rows N of a state tensor (K, N, 6) with K = 3 or 14, after checking its shape.
fn state_rows(dims: &[usize]) -> candle_core::Result<usize> {
    match dims {
        [k, n, w] if (*k == STATE_BLOCKS || *k == BLOCKS) && *w == W && *n > 0 => Ok(*n),
        _ => Err(op_error(format!(
            "state has shape {dims:?}, expected ({STATE_BLOCKS} or {BLOCKS}, N, {W})"
        ))),
    }
}

/// Checks the command and load shapes against the layout.
fn check_io(
    layout: RowLayout,
    n: usize,
    command: &[usize],
    load: &[usize],
) -> candle_core::Result<()> {
    if layout == RowLayout::Bimanual && !n.is_multiple_of(2) {
        return Err(op_error(format!(
            "bimanual layout with an odd row count {n}"
        )));
    }
    if command != layout.command_dims(n) || load != layout.load_dims(n) {
        return Err(op_error(format!(
            "command {command:?} / load {load:?} do not fit {n} rows of {layout:?} (expected {:?} / {:?})",
            layout.command_dims(n),
            layout.load_dims(n)
        )));
    }
    Ok(())
}

/// Reads row `r`'s inputs.
#[inline(always)]
fn row_in<T: Float>(
    state: &[T],
    full: bool,
    n: usize,
    command: &[T],
    load: &[T],
    io: &RowIo,
    r: usize,
) -> RowIn {
    let at = |k: usize, c: usize| state[(k * n + r) * W + c].get();
    let th = [at(JOINT, 0), at(JOINT, 1)];
    let trig = if full {
        Trig::from_array(std::array::from_fn(|c| at(TRIG, c)))
    } else {
        Trig::of(th)
    };
    RowIn {
        th,
        w: [at(JOINT, 2), at(JOINT, 3)],
        a: std::array::from_fn(|i| at(ACTIVATION, i)),
        f: std::array::from_fn(|i| at(FORCE, i)),
        trig,
        u: std::array::from_fn(|i| command[io.command + i].get()),
        load: [io.sign * load[io.load].get(), load[io.load + 1].get()],
    }
}

/// The five muscle blocks of the output, per block index of `muscle_fused`.
const MUSCLE_BLOCKS: [usize; muscle_fused::BLOCKS] = {
    let mut b = [0; muscle_fused::BLOCKS];
    b[muscle_fused::FORCE] = FORCE;
    b[muscle_fused::F_PE] = F_PE;
    b[muscle_fused::F_CE] = F_CE;
    b[muscle_fused::ACTIVE] = ACTIVE;
    b[muscle_fused::LENGTH] = LENGTH;
    b
};

/// The muscle's inputs (a', ℓ, v) of every row, muscle-major (`[m * n + r]`), so the muscle runs
/// as one loop over rows per muscle with loop-invariant constants (vectorisable).
struct MuscleInputs {
    a_new: Vec<f64>,
    l: Vec<f64>,
    v: Vec<f64>,
}

impl MuscleInputs {
    fn new(n: usize) -> Self {
        Self {
            a_new: vec![0.0; MUSCLES * n],
            l: vec![0.0; MUSCLES * n],
            v: vec![0.0; MUSCLES * n],
        }
    }

    #[inline(always)]
    fn set(&mut self, n: usize, r: usize, t: &step_kernel::Tape) {
        for m in 0..MUSCLES {
            self.a_new[m * n + r] = t.a_new[m];
            self.l[m * n + r] = t.paths.l[m];
            self.v[m * n + r] = t.paths.v[m];
        }
    }
}

#[inline(always)]
fn forward<T: Float>(
    layout: RowLayout,
    state: &[T],
    state_dims: &[usize],
    command: &[T],
    load: &[T],
) -> Vec<T> {
    let n = state_dims[1];
    let full = state_dims[0] == BLOCKS;
    let bounds = Bounds::new(T::PRECISION);
    let mut out = vec![T::put(0.0); BLOCKS * n * W];
    let mut mi = MuscleInputs::new(n);
    // Stages 1, 2, 4, 5 per row.
    for r in 0..n {
        let io = layout.row(r, n);
        let x = row_in(state, full, n, command, load, &io, r);
        let t = step_kernel::forward(&x, &bounds, T::PRECISION);
        mi.set(n, r, &t);
        let d = step_kernel::derived(&t);
        let mut put = |k: usize, values: &[f64; W]| {
            let base = (k * n + r) * W;
            for (o, &v) in out[base..base + W].iter_mut().zip(values) {
                *o = T::put(v);
            }
        };
        let [x_own, y_own] = d.hand_new;
        let [vx, vy] = d.hand_velocity_new;
        put(
            JOINT,
            &[
                t.th_new[0],
                t.th_new[1],
                t.w_new[0],
                t.w_new[1],
                x_own,
                y_own,
            ],
        );
        put(ACTIVATION, &t.a_new);
        put(TRIG, &d.trig_new.to_array());
        put(VELOCITY, &t.paths.v);
        put(MT_LENGTH, &d.paths_new.l);
        put(MT_VELOCITY, &d.paths_new.v);
        put(MOMENT_ARM, &d.paths_new.r[0]);
        put(MOMENT_ARM + 1, &d.paths_new.r[1]);
        put(
            HAND,
            &[
                io.offset[0] + io.sign * x_own,
                io.offset[1] + y_own,
                vx,
                vy,
                io.sign * vx,
                vy,
            ],
        );
    }
    // Stage 3's muscle state, per muscle over all rows, LANES rows at a time.
    for m in 0..MUSCLES {
        let base = m * n;
        let mut put =
            |r: usize, k: usize, v: f64| out[(MUSCLE_BLOCKS[k] * n + r) * W + m] = T::put(v);
        let mut r = 0;
        while r + LANES <= n {
            let ld = |v: &[f64]| F64x4(std::array::from_fn(|i| v[base + r + i]));
            let e = muscle_fused::element(m, ld(&mi.a_new), ld(&mi.l), ld(&mi.v));
            for k in 0..muscle_fused::BLOCKS {
                for i in 0..LANES {
                    put(r + i, k, e.out[k].0[i]);
                }
            }
            r += LANES;
        }
        for r in r..n {
            let i = base + r;
            let e = muscle_fused::element(m, mi.a_new[i], mi.l[i], mi.v[i]);
            for k in 0..muscle_fused::BLOCKS {
                put(r, k, e.out[k]);
            }
        }
    }
    out
}

/// Gradients of (state, command, load), each `None` when not wanted.
type Grads<T> = (Option<Vec<T>>, Option<Vec<T>>, Option<Vec<T>>);

#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn backward<T: Float>(
    layout: RowLayout,
    state: &[T],
    state_dims: &[usize],
    command: &[T],
    load: &[T],
    res: &[T],
    grad: &[T],
    want: [bool; 3],
) -> Grads<T> {
    let n = state_dims[1];
    let full = state_dims[0] == BLOCKS;
    let bounds = Bounds::new(T::PRECISION);
    let zero = T::put(0.0);
    let mut g_state = want[0].then(|| vec![zero; state.len()]);
    let mut g_command = want[1].then(|| vec![zero; command.len()]);
    let mut g_load = want[2].then(|| vec![zero; load.len()]);
    let g_at = |k: usize, r: usize, c: usize| grad[(k * n + r) * W + c].get();
    // Forward stages 1–4 again, per row, for the muscle's inputs (the tapes are recomputed
    // below rather than stored: cheaper than moving ~1 kB per row through memory).
    let mut mi = MuscleInputs::new(n);
    for r in 0..n {
        let io = layout.row(r, n);
        let x = row_in(state, full, n, command, load, &io, r);
        let t = step_kernel::forward(&x, &bounds, T::PRECISION);
        mi.set(n, r, &t);
    }
    // The muscle's gradients, per muscle over all rows, LANES rows at a time (in place of its
    // inputs).
    for m in 0..MUSCLES {
        let base = m * n;
        let mut r = 0;
        while r + LANES <= n {
            let ld = |v: &[f64]| F64x4(std::array::from_fn(|i| v[base + r + i]));
            let gl = |k: usize| F64x4(std::array::from_fn(|i| g_at(k, r + i, m)));
            let out = step_kernel::muscle_grad(
                m,
                ld(&mi.a_new),
                ld(&mi.l),
                ld(&mi.v),
                MUSCLE_BLOCKS.map(gl),
                gl(ACTIVATION),
                gl(VELOCITY),
            );
            for (dst, o) in [&mut mi.a_new, &mut mi.l, &mut mi.v].into_iter().zip(out) {
                dst[base + r..base + r + LANES].copy_from_slice(&o.0);
            }
            r += LANES;
        }
        for r in r..n {
            let i = base + r;
            let [ga, gl, gv] = step_kernel::muscle_grad(
                m,
                mi.a_new[i],
                mi.l[i],
                mi.v[i],
                MUSCLE_BLOCKS.map(|b| g_at(b, r, m)),
                g_at(ACTIVATION, r, m),
                g_at(VELOCITY, r, m),
            );
            mi.a_new[i] = ga;
            mi.l[i] = gl;
            mi.v[i] = gv;
        }
    }
    // Everything else in reverse, per row.
    for r in 0..n {
        let io = layout.row(r, n);
        let x = &row_in(state, full, n, command, load, &io, r);
        let t = &step_kernel::forward(x, &bounds, T::PRECISION);
        let trig_new = Trig::from_array(std::array::from_fn(|c| res[(TRIG * n + r) * W + c].get()));
        let blk = |k: usize| -> [f64; W] { std::array::from_fn(|c| g_at(k, r, c)) };
        let joint = blk(JOINT);
        let hand = blk(HAND);
        let g = RowGradOut {
            th: [joint[0], joint[1]],
            w: [joint[2], joint[3]],
            trig: blk(TRIG),
            l_new: blk(MT_LENGTH),
            v_new: blk(MT_VELOCITY),
            r_new: [blk(MOMENT_ARM), blk(MOMENT_ARM + 1)],
            hand: [joint[4] + io.sign * hand[0], joint[5] + hand[1]],
            hand_velocity: [hand[2] + io.sign * hand[4], hand[3] + hand[5]],
        };
        let gm = MuscleGrad {
            a_new: std::array::from_fn(|m| mi.a_new[m * n + r]),
            l: std::array::from_fn(|m| mi.l[m * n + r]),
            v: std::array::from_fn(|m| mi.v[m * n + r]),
        };
        let gi = step_kernel::backward(x, t, &trig_new, &g, &gm);
        if let Some(gs) = g_state.as_mut() {
            let mut set = |k: usize, c: usize, v: f64| gs[(k * n + r) * W + c] = T::put(v);
            for j in 0..JOINTS {
                set(JOINT, j, gi.th[j]);
                set(JOINT, 2 + j, gi.w[j]);
            }
            for i in 0..MUSCLES {
                set(ACTIVATION, i, gi.a[i]);
                set(FORCE, i, gi.f[i]);
            }
        }
        if let Some(gc) = g_command.as_mut() {
            for i in 0..MUSCLES {
                gc[io.command + i] = T::put(gi.u[i]);
            }
        }
        if let Some(gl) = g_load.as_mut() {
            gl[io.load] = T::put(io.sign * gi.load[0]);
            gl[io.load + 1] = T::put(gi.load[1]);
        }
    }
    (g_state, g_command, g_load)
}

/// [`forward`], compiled for AVX2 + FMA when the CPU has them (same arithmetic: no contraction
/// into fused multiply-adds, so the results are bit-identical to the baseline build).
fn forward_dispatch<T: Float>(
    layout: RowLayout,
    state: &[T],
    state_dims: &[usize],
    command: &[T],
    load: &[T],
) -> Vec<T> {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        // SAFETY: the target features were detected at run time.
        return unsafe { forward_avx2(layout, state, state_dims, command, load) };
    }
    forward(layout, state, state_dims, command, load)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn forward_avx2<T: Float>(
    layout: RowLayout,
    state: &[T],
    state_dims: &[usize],
    command: &[T],
    load: &[T],
) -> Vec<T> {
    forward(layout, state, state_dims, command, load)
}

/// [`backward`], compiled for AVX2 + FMA when the CPU has them (as [`forward_dispatch`]).
#[allow(clippy::too_many_arguments)]
fn backward_dispatch<T: Float>(
    layout: RowLayout,
    state: &[T],
    state_dims: &[usize],
    command: &[T],
    load: &[T],
    res: &[T],
    grad: &[T],
    want: [bool; 3],
) -> Grads<T> {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        // SAFETY: the target features were detected at run time.
        return unsafe { backward_avx2(layout, state, state_dims, command, load, res, grad, want) };
    }
    backward(layout, state, state_dims, command, load, res, grad, want)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
unsafe fn backward_avx2<T: Float>(
    layout: RowLayout,
    state: &[T],
    state_dims: &[usize],
    command: &[T],
    load: &[T],
    res: &[T],
    grad: &[T],
    want: [bool; 3],
) -> Grads<T> {
    backward(layout, state, state_dims, command, load, res, grad, want)
}

/// A gradient tensor shaped like `like` (on the CPU), or `None`.
fn make<T: WithDType>(v: Option<Vec<T>>, like: &Tensor) -> candle_core::Result<Option<Tensor>> {
    v.map(|v| Tensor::from_vec(v, like.shape(), &Device::Cpu))
        .transpose()
}

/// The custom op: (state (K, N, 6), command, load) → the packed new state (14, N, 6).
pub(crate) struct FusedStep {
    pub(crate) layout: RowLayout,
}

impl CustomOp3 for FusedStep {
    fn name(&self) -> &'static str {
        "fused-arm-step"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let n = state_rows(l1.dims())?;
        check_io(self.layout, n, l2.dims(), l3.dims())?;
        let shape = Shape::from((BLOCKS, n, W));
        let storage = match s1 {
            CpuStorage::F32(_) => f32::storage(forward_dispatch::<f32>(
                self.layout,
                elements(s1, l1, "state")?,
                l1.dims(),
                elements(s2, l2, "command")?,
                elements(s3, l3, "load")?,
            )),
            CpuStorage::F64(_) => f64::storage(forward_dispatch::<f64>(
                self.layout,
                elements(s1, l1, "state")?,
                l1.dims(),
                elements(s2, l2, "command")?,
                elements(s3, l3, "load")?,
            )),
            _ => return Err(op_error("only f32 and f64".into())),
        };
        Ok((storage, shape))
    }

    fn bwd(
        &self,
        state: &Tensor,
        command: &Tensor,
        load: &Tensor,
        res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let want = [state.track_op(), command.track_op(), load.track_op()];
        let grad = grad.contiguous()?;
        let (ss, sl) = state.storage_and_layout();
        let (cs, cl) = command.storage_and_layout();
        let (ls, ll) = load.storage_and_layout();
        let (gs, gl) = grad.storage_and_layout();
        let (rs, rl) = res.storage_and_layout();
        let (
            Storage::Cpu(ss),
            Storage::Cpu(cs),
            Storage::Cpu(ls),
            Storage::Cpu(gs),
            Storage::Cpu(rs),
        ) = (&*ss, &*cs, &*ls, &*gs, &*rs)
        else {
            return Err(op_error("backward needs CPU tensors".into()));
        };
        match ss {
            CpuStorage::F32(_) => {
                let (a, b, c) = backward_dispatch::<f32>(
                    self.layout,
                    elements(ss, sl, "state")?,
                    sl.dims(),
                    elements(cs, cl, "command")?,
                    elements(ls, ll, "load")?,
                    elements(rs, rl, "result")?,
                    elements(gs, gl, "grad")?,
                    want,
                );
                Ok((make(a, state)?, make(b, command)?, make(c, load)?))
            }
            CpuStorage::F64(_) => {
                let (a, b, c) = backward_dispatch::<f64>(
                    self.layout,
                    elements(ss, sl, "state")?,
                    sl.dims(),
                    elements(cs, cl, "command")?,
                    elements(ls, ll, "load")?,
                    elements(rs, rl, "result")?,
                    elements(gs, gl, "grad")?,
                    want,
                );
                Ok((make(a, state)?, make(b, command)?, make(c, load)?))
            }
            _ => Err(op_error("only f32 and f64".into())),
        }
    }
}

/// The packed new state (14, N, 6) of the packed `state` under `command` and `load`, laid out as
/// `layout` says. Every input must be a CPU tensor of one float dtype (f32 or f64).
pub(crate) fn apply(
    layout: RowLayout,
    state: &Tensor,
    command: &Tensor,
    load: &Tensor,
) -> crate::Result<Tensor> {
    Ok(state.contiguous()?.apply_op3(
        &command.contiguous()?,
        &load.contiguous()?,
        FusedStep { layout },
    )?)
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Kernel-only timing at the trainer's size (256 rows, f32), minimum of 300 calls:
    /// `cargo test --release -p plant kernel_timing -- --ignored --nocapture`.
    #[test]
    #[ignore = "timing, not a check"]
    fn kernel_timing() {
        let n = 256;
        let mut state = vec![0.0f32; BLOCKS * n * W];
        for r in 0..n {
            let th = [0.7 + 0.001 * r as f64, 1.4];
            state[r * W] = th[0] as f32;
            state[r * W + 1] = th[1] as f32;
            state[r * W + 2] = 0.3;
            state[r * W + 3] = -0.2;
            for m in 0..MUSCLES {
                state[(ACTIVATION * n + r) * W + m] = 0.2;
                state[(FORCE * n + r) * W + m] = 50.0;
            }
            let t = Trig::of(th).to_array();
            for c in 0..W {
                state[(TRIG * n + r) * W + c] = t[c] as f32;
            }
        }
        let dims = [BLOCKS, n, W];
        let command = vec![0.3f32; n / 2 * 12];
        let load = vec![0.1f32; n / 2 * 4];
        let grad = vec![0.01f32; BLOCKS * n * W];
        let time = |f: &mut dyn FnMut()| {
            let mut best = f64::INFINITY;
            for _ in 0..300 {
                let t0 = std::time::Instant::now();
                f();
                best = best.min(t0.elapsed().as_secs_f64());
            }
            best
        };
        let res = forward_dispatch(RowLayout::Bimanual, &state, &dims, &command, &load);
        let f = time(&mut || {
            std::hint::black_box(forward_dispatch(
                RowLayout::Bimanual,
                &state,
                &dims,
                &command,
                &load,
            ));
        });
        let b = time(&mut || {
            std::hint::black_box(backward_dispatch(
                RowLayout::Bimanual,
                &state,
                &dims,
                &command,
                &load,
                &res,
                &grad,
                [true, true, false],
            ));
        });
        println!(
            "fused step kernel, {n} rows f32: forward {:.1} us, backward {:.1} us (minimum of 300)",
            1e6 * f,
            1e6 * b
        );
    }
}
