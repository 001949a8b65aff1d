//! The fused arm step: one candle custom op per plant step, CPU kernels over the rows in f32 and
//! f64 (f64 arithmetic inside), with the hand-derived backward of `arm_row`.
//!
//! The composed step ([`crate::Implementation::Reference`]) builds about 150 tensor operations per step
//! and candle's backward walks each of them again; this op reads the state, the command and the
//! loads once and writes every field of the new state in one (14, N, 6) tensor, and its backward
//! is one pass over the rows. The fields of [`crate::ArmState`] and [`crate::BimanualState`] are
//! views of that tensor (no copies), and the next step reads the tensor itself.
//!
//! The loops over rows are in `rows`. Kernel structure (forward and backward alike): a
//! per-row pass for the activation dynamics, the skeleton and the new geometry, and a per-muscle
//! pass over all rows for the Hill muscle, four rows at a time ([`crate::fused::lanes::F64x4`]); both
//! compiled for AVX2 when the CPU has it (runtime detection). The backward recomputes the
//! forward tape per row instead of storing it (measured faster: 75 vs 88 µs at 256 rows). At 256
//! rows, f32, one thread: forward 29 µs, backward 75 µs
//! (`cargo test --release --workspace kernel_timing -- --ignored --nocapture`). A version with every
//! per-row pass on four lanes as well was tried and was slower (45 / 116 µs: the four-lane tape
//! spills); it is not kept.
//!
//! The state input, the output and the row layouts are those of `packed`.

use candle_core::{CpuStorage, Layout, Shape, Tensor};
use fused::op::{self, CpuOp3, Float as Dtype, Inputs3};

use crate::fused::packed::{RowLayout, BLOCKS, STATE_BLOCKS, W};
use crate::fused::rows::{self, Float, Grads, StepInputs};

/// The op's name in errors.
const OP: &str = "fused-arm-step";

/// Rows N of a state tensor (K, N, 6) with K = 3 or 14, after checking its shape.
fn state_rows(dims: &[usize]) -> candle_core::Result<usize> {
    match dims {
        [k, n, w] if (*k == STATE_BLOCKS || *k == BLOCKS) && *w == W && *n > 0 => Ok(*n),
        _ => Err(op::error(
            OP,
            format!("state has shape {dims:?}, expected ({STATE_BLOCKS} or {BLOCKS}, N, {W})"),
        )),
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
        return Err(op::error(
            OP,
            format!("bimanual layout with an odd row count {n}"),
        ));
    }
    if command != layout.command_dims(n) || load != layout.load_dims(n) {
        return Err(op::error(
            OP,
            format!(
                "command {command:?} / load {load:?} do not fit {n} rows of {layout:?} (expected {:?} / {:?})",
                layout.command_dims(n),
                layout.load_dims(n)
            ),
        ));
    }
    Ok(())
}

/// The custom op: (state (K, N, 6), command, load) → the packed new state (14, N, 6).
pub(crate) struct FusedStep {
    pub(crate) layout: RowLayout,
}

impl CpuOp3 for FusedStep {
    const NAME: &'static str = OP;

    fn forward(&self, inputs: Inputs3<'_>) -> candle_core::Result<(CpuStorage, Shape)> {
        let [(s1, l1), (s2, l2), (s3, l3)] = inputs;
        let n = state_rows(l1.dims())?;
        check_io(self.layout, n, l2.dims(), l3.dims())?;
        let storage = match op::float_dtype(OP, &[s1, s2, s3])? {
            Dtype::F32 => self.typed_forward::<f32>(inputs)?,
            Dtype::F64 => self.typed_forward::<f64>(inputs)?,
        };
        Ok((storage, Shape::from((BLOCKS, n, W))))
    }

    fn backward(&self, tensors: [&Tensor; 3], res: &Tensor, grad: &Tensor) -> op::Gradients3 {
        let grad = grad.contiguous()?;
        let [state, command, load] = tensors;
        op::with_cpu(OP, [state, command, load, res, &grad], |[s, c, l, r, g]| {
            match op::float_dtype(OP, &[s.0, c.0, l.0, r.0, g.0])? {
                Dtype::F32 => self.typed_backward::<f32>([s, c, l], r, g, tensors),
                Dtype::F64 => self.typed_backward::<f64>([s, c, l], r, g, tensors),
            }
        })
    }
}

impl FusedStep {
    /// The row kernels' view of the op's three inputs (state, command, load).
    fn inputs<'a, T: Float>(&self, inputs: Inputs3<'a>) -> candle_core::Result<StepInputs<'a, T>> {
        let [(state, state_layout), (command, command_layout), (load, load_layout)] = inputs;
        Ok(StepInputs {
            layout: self.layout,
            state: op::contiguous(OP, "state", state, state_layout)?,
            state_dims: state_layout.dims(),
            command: op::contiguous(OP, "command", command, command_layout)?,
            load: op::contiguous(OP, "load", load, load_layout)?,
        })
    }

    /// The packed new state in dtype `T`.
    fn typed_forward<T: Float>(&self, inputs: Inputs3<'_>) -> candle_core::Result<CpuStorage> {
        Ok(T::to_cpu_storage_owned(rows::forward_dispatch(
            self.inputs::<T>(inputs)?,
        )))
    }

    /// The gradients of the op's `tensors` (state, command, load; `None` for an untracked one) in
    /// dtype `T`, from their storages `inputs`, the result and the output gradient.
    fn typed_backward<T: Float>(
        &self,
        inputs: Inputs3<'_>,
        (result, result_layout): (&CpuStorage, &Layout),
        (grad, grad_layout): (&CpuStorage, &Layout),
        tensors: [&Tensor; 3],
    ) -> candle_core::Result<[Option<Tensor>; 3]> {
        let (g_state, g_command, g_load): Grads<T> = rows::backward_dispatch(
            self.inputs::<T>(inputs)?,
            op::contiguous(OP, "result", result, result_layout)?,
            op::contiguous(OP, "grad", grad, grad_layout)?,
            tensors.map(Tensor::track_op),
        );
        let [state, command, load] = tensors;
        let like = |g: Option<Vec<T>>, t: &Tensor| g.map(|g| op::tensor_like(g, t)).transpose();
        Ok([
            like(g_state, state)?,
            like(g_command, command)?,
            like(g_load, load)?,
        ])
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
    Ok(op::apply3([state, command, load], FusedStep { layout })?)
}
