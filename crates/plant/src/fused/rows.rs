//! The CPU kernels of the fused step (`step`): the loops over the rows of a batch that
//! call `arm_row`'s per-row arithmetic forward and backward, the per-muscle passes of the
//! Hill muscle over four rows at a time, and their AVX2 builds (runtime detection).

use candle_core::WithDType;

use crate::fused::arm_row::{self, Bounds, MuscleGrad, Precision, RowGradOut, RowIn, Trig};
use crate::fused::lanes::{F64x4, LANES};
use crate::fused::muscle;
use crate::fused::packed::{
    RowIo, RowLayout, ACTIVATION, ACTIVE, BLOCKS, FORCE, F_CE, F_PE, HAND, JOINT, LENGTH,
    MOMENT_ARM, MT_LENGTH, MT_VELOCITY, TRIG, VELOCITY, W,
};
use crate::params::{JOINTS, MUSCLES};

/// The storage types of the kernels, f32 and f64, read as and written from f64.
pub(crate) trait Float: WithDType {
    /// The precision the kernel rounds to.
    const PRECISION: Precision;
    /// The value as f64.
    fn get(self) -> f64;
    /// An f64 rounded to this type.
    fn put(x: f64) -> Self;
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
}

/// The inputs of the row kernels: the packed state (K, N, 6) with K = 3 or 14 (row-major,
/// `state_dims` = [K, N, 6]) and the command and load laid out as `layout` says.
#[derive(Clone, Copy)]
pub(crate) struct StepInputs<'a, T> {
    /// How rows map to arms, commands and loads.
    pub(crate) layout: RowLayout,
    /// The packed state, [K, N, 6] row-major.
    pub(crate) state: &'a [T],
    /// [K, N, 6].
    pub(crate) state_dims: &'a [usize],
    /// Excitations in [0, 1], per `layout.command_dims(N)`.
    pub(crate) command: &'a [T],
    /// External hand loads (N), per `layout.load_dims(N)`.
    pub(crate) load: &'a [T],
}

impl<T> StepInputs<'_, T> {
    /// N, the rows (arms) of the batch.
    fn rows(&self) -> usize {
        self.state_dims[1]
    }

    /// Whether the state holds all 14 blocks (trig and paths included), not just the 3 of a reset.
    fn has_derived_blocks(&self) -> bool {
        self.state_dims[0] == BLOCKS
    }
}

/// Reads row `r`'s inputs.
#[inline(always)]
fn row_in<T: Float>(inputs: StepInputs<'_, T>, io: &RowIo, r: usize) -> RowIn {
    let StepInputs {
        state,
        command,
        load,
        ..
    } = inputs;
    let n = inputs.rows();
    let at = |k: usize, c: usize| state[(k * n + r) * W + c].get();
    let th = [at(JOINT, 0), at(JOINT, 1)];
    let trig = if inputs.has_derived_blocks() {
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

/// Row `r`'s place in the command, load and output, and its arm's forward tape
/// ([`arm_row::forward`]), as the forward and the backward pass both compute them.
#[inline(always)]
fn arm_stages<T: Float>(
    inputs: StepInputs<'_, T>,
    bounds: &Bounds,
    r: usize,
) -> (RowIo, arm_row::Tape) {
    let io = inputs.layout.row(r, inputs.rows());
    let x = row_in(inputs, &io, r);
    let t = arm_row::forward(&x, bounds, T::PRECISION);
    (io, t)
}

/// The five muscle blocks of the output, per block index of the fused muscle (`muscle`).
const MUSCLE_BLOCKS: [usize; muscle::BLOCKS] = {
    let mut b = [0; muscle::BLOCKS];
    b[muscle::FORCE] = FORCE;
    b[muscle::F_PE] = F_PE;
    b[muscle::F_CE] = F_CE;
    b[muscle::ACTIVE] = ACTIVE;
    b[muscle::LENGTH] = LENGTH;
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
    fn set(&mut self, n: usize, r: usize, t: &arm_row::Tape) {
        for m in 0..MUSCLES {
            self.a_new[m * n + r] = t.a_new[m];
            self.l[m * n + r] = t.paths.l[m];
            self.v[m * n + r] = t.paths.v[m];
        }
    }
}

#[inline(always)]
fn forward<T: Float>(inputs: StepInputs<'_, T>) -> Vec<T> {
    let n = inputs.rows();
    let bounds = Bounds::new(T::PRECISION);
    let mut out = vec![T::put(0.0); BLOCKS * n * W];
    let mut mi = MuscleInputs::new(n);
    // Stages 1, 2, 4, 5 per row.
    for r in 0..n {
        let (io, t) = arm_stages(inputs, &bounds, r);
        mi.set(n, r, &t);
        let d = arm_row::derived(&t);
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
            let e = muscle::element(m, ld(&mi.a_new), ld(&mi.l), ld(&mi.v));
            for k in 0..muscle::BLOCKS {
                for i in 0..LANES {
                    put(r + i, k, e.out[k].0[i]);
                }
            }
            r += LANES;
        }
        for r in r..n {
            let i = base + r;
            let e = muscle::element(m, mi.a_new[i], mi.l[i], mi.v[i]);
            for k in 0..muscle::BLOCKS {
                put(r, k, e.out[k]);
            }
        }
    }
    out
}

/// Gradients of (state, command, load), each `None` when not wanted.
pub(crate) type Grads<T> = (Option<Vec<T>>, Option<Vec<T>>, Option<Vec<T>>);

#[inline(always)]
fn backward<T: Float>(
    inputs: StepInputs<'_, T>,
    res: &[T],
    grad: &[T],
    want: [bool; 3],
) -> Grads<T> {
    let n = inputs.rows();
    let bounds = Bounds::new(T::PRECISION);
    let zero = T::put(0.0);
    let mut g_state = want[0].then(|| vec![zero; inputs.state.len()]);
    let mut g_command = want[1].then(|| vec![zero; inputs.command.len()]);
    let mut g_load = want[2].then(|| vec![zero; inputs.load.len()]);
    let g_at = |k: usize, r: usize, c: usize| grad[(k * n + r) * W + c].get();
    // Forward stages 1–4 again, per row, for the muscle's inputs (the tapes are recomputed
    // below rather than stored: cheaper than moving ~1 kB per row through memory).
    let mut mi = MuscleInputs::new(n);
    for r in 0..n {
        mi.set(n, r, &arm_stages(inputs, &bounds, r).1);
    }
    // The muscle's gradients, per muscle over all rows, LANES rows at a time (in place of its
    // inputs).
    for m in 0..MUSCLES {
        let base = m * n;
        let mut r = 0;
        while r + LANES <= n {
            let ld = |v: &[f64]| F64x4(std::array::from_fn(|i| v[base + r + i]));
            let gl = |k: usize| F64x4(std::array::from_fn(|i| g_at(k, r + i, m)));
            let out = arm_row::muscle_grad(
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
            let [ga, gl, gv] = arm_row::muscle_grad(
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
        let io = inputs.layout.row(r, n);
        let x = &row_in(inputs, &io, r);
        let t = &arm_row::forward(x, &bounds, T::PRECISION);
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
        let gi = arm_row::backward(x, t, &trig_new, &g, &gm);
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

fused::simd_dispatch!(
    /// [`forward`], compiled for the widest of AVX-512F and AVX2 (+ FMA) the CPU has (the same
    /// arithmetic, no contraction into fused multiply-adds: bit-identical to the baseline build).
    pub(crate) fn forward_dispatch<T: Float>(inputs: StepInputs<'_, T>) -> Vec<T> => forward
);

fused::simd_dispatch!(
    /// [`backward`], compiled as [`forward_dispatch`] is.
    pub(crate) fn backward_dispatch<T: Float>(
        inputs: StepInputs<'_, T>,
        res: &[T],
        grad: &[T],
        want: [bool; 3],
    ) -> Grads<T> => backward
);

#[cfg(test)]
mod tests {
    use super::*;

    /// Kernel-only timing at the trainer's size (256 rows, f32), minimum of 300 calls:
    /// `cargo test --release --workspace kernel_timing -- --ignored --nocapture`.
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
        let inputs = StepInputs {
            layout: RowLayout::Bimanual,
            state: &state,
            state_dims: &dims,
            command: &command,
            load: &load,
        };
        let res = forward_dispatch(inputs);
        let f = time(&mut || {
            std::hint::black_box(forward_dispatch(inputs));
        });
        let b = time(&mut || {
            std::hint::black_box(backward_dispatch(inputs, &res, &grad, [true, true, false]));
        });
        println!(
            "fused step kernel, {n} rows f32: forward {:.1} us, backward {:.1} us (minimum of 300)",
            1e6 * f,
            1e6 * b
        );
    }
}
