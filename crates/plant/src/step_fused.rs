//! The fused arm step: one candle custom op per plant step, CPU kernels over the rows in f32 and
//! f64 (f64 arithmetic inside), with the hand-derived backward of `step_kernel`.
//!
//! The composed step ([`crate::Implementation::Reference`]) builds about 150 tensor operations per step
//! and candle's backward walks each of them again; this op reads the state, the command and the
//! loads once and writes every field of the new state in one (14, N, 6) tensor, and its backward
//! is one pass over the rows. The fields of [`crate::ArmState`] and [`crate::BimanualState`] are
//! views of that tensor (no copies), and the next step reads the tensor itself.
//!
//! The loops over rows are in `step_rows`. Kernel structure (forward and backward alike): a
//! per-row pass for the activation dynamics, the skeleton and the new geometry, and a per-muscle
//! pass over all rows for the Hill muscle, four rows at a time ([`crate::lanes::F64x4`]); both
//! compiled for AVX2 when the CPU has it (runtime detection). The backward recomputes the
//! forward tape per row instead of storing it (measured faster: 75 vs 88 µs at 256 rows). At 256
//! rows, f32, one thread: forward 29 µs, backward 75 µs
//! (`cargo test --release --workspace kernel_timing -- --ignored --nocapture`). A version with every
//! per-row pass on four lanes as well was tried and was slower (45 / 116 µs: the four-lane tape
//! spills); it is not kept.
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
use crate::muscle::MuscleState;
use crate::params::{JOINTS, MUSCLES, SHOULDER_LEFT_WORLD_M, SHOULDER_RIGHT_WORLD_M};
use crate::skeleton::JointState;
use crate::step_rows::{self, Float, StepInputs};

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

pub(crate) fn op_error(msg: String) -> candle_core::Error {
    candle_core::Error::Msg(format!("fused arm step: {msg}"))
}

/// The contiguous elements of `s` under `l`.
pub(crate) fn elements<'a, T: Float>(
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
            CpuStorage::F32(_) => f32::storage(step_rows::forward_dispatch(
                self.inputs::<f32>(s1, l1, s2, l2, s3, l3)?,
            )),
            CpuStorage::F64(_) => f64::storage(step_rows::forward_dispatch(
                self.inputs::<f64>(s1, l1, s2, l2, s3, l3)?,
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
        let storages = [(ss, sl), (cs, cl), (ls, ll), (rs, rl), (gs, gl)];
        let inputs = [state, command, load];
        match ss {
            CpuStorage::F32(_) => self.gradients::<f32>(storages, want, inputs),
            CpuStorage::F64(_) => self.gradients::<f64>(storages, want, inputs),
            _ => Err(op_error("only f32 and f64".into())),
        }
    }
}

impl FusedStep {
    /// The row kernels' view of the op's three inputs (state, command, load).
    fn inputs<'a, T: Float>(
        &self,
        state: &'a CpuStorage,
        state_layout: &'a Layout,
        command: &'a CpuStorage,
        command_layout: &Layout,
        load: &'a CpuStorage,
        load_layout: &Layout,
    ) -> candle_core::Result<StepInputs<'a, T>> {
        Ok(StepInputs {
            layout: self.layout,
            state: elements(state, state_layout, "state")?,
            state_dims: state_layout.dims(),
            command: elements(command, command_layout, "command")?,
            load: elements(load, load_layout, "load")?,
        })
    }

    /// The gradients of the op's inputs (state, command, load; `None` where `want` is false),
    /// from the storages of (state, command, load, result, output gradient), in dtype `T`.
    fn gradients<T: Float + WithDType>(
        &self,
        storages: [(&CpuStorage, &Layout); 5],
        want: [bool; 3],
        inputs: [&Tensor; 3],
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let [(ss, sl), (cs, cl), (ls, ll), (rs, rl), (gs, gl)] = storages;
        let (g_state, g_command, g_load) = step_rows::backward_dispatch(
            self.inputs::<T>(ss, sl, cs, cl, ls, ll)?,
            elements(rs, rl, "result")?,
            elements(gs, gl, "grad")?,
            want,
        );
        let [state, command, load] = inputs;
        Ok((
            make(g_state, state)?,
            make(g_command, command)?,
            make(g_load, load)?,
        ))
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
