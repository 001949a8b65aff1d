//! One whole GRU step, both gate-stacked projections and the gate arithmetic, as a single candle
//! op with a hand-written backward: the fast path of [`crate::GruCell::step`].
//!
//! Shapes: x (B, in), h (B, H), W_ih (3H, in), W_hh (3H, H), b_ih, b_hh (3H) → h' (B, H).
//!
//! ```text
//! forward:   gi = x W_ihᵀ + b_ih,  gh = h W_hhᵀ + b_hh   (gemm writes the products into scratch
//!            h' = gates(gi, gh, h)        reused by every step; `gates.rs` adds the biases and
//!                                         keeps r, z, n, gh_n for the backward)
//! backward:  (∂gi, ∂gh, ∂h_direct) = gates'(r, z, n, gh_n, h, g)
//!            ∂x = ∂gi W_ih,  ∂h = ∂h_direct + ∂gh W_hh   (gemm accumulating onto ∂h_direct)
//!            ∂W_ih += ∂giᵀ x, ∂b_ih += 1ᵀ ∂gi, ∂W_hh += ∂ghᵀ h, ∂b_hh += 1ᵀ ∂gh   (the tape of
//!            `deferred.rs`)
//! ```
//!
//! Why one op: as three ops (two affine maps and the gate kernel) each step leaves the two
//! (B, 3H) projections as graph nodes, and candle's backward allocates, zero-fills and adds into
//! a gradient slot for each of them, and the gate kernel allocates their gradients again; here
//! they are buffers of the op.
//!
//! The op's graph inputs are x, h and W_ih (candle ops take at most three); W_hh and the biases
//! are held by the op ([`Wiring::Whole`]). An input that arrives in two parts, [x; c] (the
//! channel model's observation and message), is taken as they are instead ([`Wiring::Split`]:
//! graph inputs x, c and h, W_ih held too): the op packs them into one (B, in) buffer, kept for
//! the backward, and returns ∂x and ∂c through W_ih's two column blocks, so no concatenation
//! node, its copy or its gradient's narrow-and-add exists. W_ih is a graph input of the whole
//! wiring so that the step is in the graph even when x and h are constants (a first step from a
//! zero state); [`crate::GruCell::step_split`] uses the split one only when an input is tracked.
//! Their gradients, and W_ih's, therefore exist only through the tape:
//! differentiate a model that uses this op with [`crate::backward`]. A plain `Tensor::backward`
//! fails in this op's backward with an error that says so (never a silently missing gradient).
//! The composed paths ([`crate::GruCell::step_composed`], [`crate::GruCell::step_reference`])
//! work with either backward; the tests compare all of them.

use std::cell::RefCell;
use std::sync::Mutex;

use candle_core::{CpuStorage, DType, Device, Layout, Shape, Tensor, WithDType};
use fused::op::{self, CpuOp3, Float};

use crate::fused::deferred::{self, Summed};
use crate::fused::gates::{
    backward_dispatch, forward_dispatch, GateFloat, Products, SAVED_PER_UNIT,
};
use crate::fused::gemm::{gemm_into, Operand};

/// The op's name, in errors.
const OP: &str = "gru-step";

/// A storage and its layout.
type Input<'a> = (&'a CpuStorage, &'a Layout);

/// The gate values [r, z, n, gh_n] (B, 4H) of one forward, kept for the backward, followed by
/// the packed input [x; c] (B, in) of a [`Wiring::Split`] step (nothing for a whole one).
enum Saved {
    F32(Vec<f32>),
    F64(Vec<f64>),
}

/// Which tensors are the op's three graph inputs.
pub(crate) enum Wiring {
    /// (x, h, W_ih): the input x (B, in) as one tensor.
    Whole,
    /// (x, c, h) with W_ih (3H, in_x + in_c) held: the input [x; c] as its two parts x (B, in_x)
    /// and c (B, in_c).
    Split { weight_ih: Tensor },
}

/// The fused step: graph inputs as its [`Wiring`], with W_hh, b_ih, b_hh held.
pub(crate) struct GruStep {
    wiring: Wiring,
    weight_hh: Tensor,
    bias_ih: Tensor,
    bias_hh: Tensor,
    hidden: usize,
    saved: Mutex<Option<Saved>>,
}

impl GruStep {
    pub(crate) fn new(
        wiring: Wiring,
        weight_hh: &Tensor,
        bias_ih: &Tensor,
        bias_hh: &Tensor,
        hidden: usize,
    ) -> Self {
        Self {
            wiring,
            weight_hh: weight_hh.clone(),
            bias_ih: bias_ih.clone(),
            bias_hh: bias_hh.clone(),
            hidden,
            saved: Mutex::new(None),
        }
    }
}

/// A 2-D input as an [`Operand`] of `T` (any strides; `what` names it in errors).
fn operand<'a, T: WithDType>(
    (storage, layout): Input<'a>,
    what: &str,
) -> candle_core::Result<Operand<'a, T>> {
    let values = T::cpu_storage_as_slice(storage)
        .map_err(|_| op::error(OP, format!("{what} is not {:?}", T::DTYPE)))?;
    Operand::from_layout(values, layout)
        .ok_or_else(|| op::error(OP, format!("{what} must be 2-D, got {:?}", layout.dims())))
}

/// Per thread and dtype, the buffers a step reuses instead of allocating and zero-filling them:
/// the forward's two (B, 3H) product buffers, kept from step to step (gemm overwrites them,
/// nothing is read before it is written), and the saved-gate buffers (B, 4H) of dropped steps,
/// handed to the next forwards (which overwrite every entry).
pub(crate) trait StepBuffers: Sized + Copy + Default + 'static {
    /// Runs `f` on this thread's pair of product buffers of this dtype, each `len` long.
    fn with_scratch<R>(len: usize, f: impl FnOnce(&mut [Self], &mut [Self]) -> R) -> R;
    /// This thread's pool of saved-gate buffers of this dtype.
    fn pool() -> &'static std::thread::LocalKey<RefCell<Vec<Vec<Self>>>>;

    /// A buffer of `len` entries from the pool (its old contents; zeros only where it grew), or
    /// a new one.
    fn take_saved(len: usize) -> Vec<Self> {
        let mut buffer = Self::pool()
            .try_with(|pool| pool.borrow_mut().pop())
            .ok()
            .flatten()
            .unwrap_or_default();
        buffer.resize(len, Self::default());
        buffer
    }

    /// Returns `buffer` to the pool (dropped when the pool is full or the thread is ending).
    fn give_saved(buffer: Vec<Self>) {
        let _ = Self::pool().try_with(|pool| {
            let mut pool = pool.borrow_mut();
            if pool.len() < MAX_POOLED {
                pool.push(buffer);
            }
        });
    }
}

/// At most this many saved-gate buffers wait in a thread's pool (a training update of a
/// bilateral model holds 400 steps' at once: 2 GRUs × 200 plant steps).
const MAX_POOLED: usize = 1024;

thread_local! {
    static SCRATCH_F32: RefCell<(Vec<f32>, Vec<f32>)> = const { RefCell::new((Vec::new(), Vec::new())) };
    static SCRATCH_F64: RefCell<(Vec<f64>, Vec<f64>)> = const { RefCell::new((Vec::new(), Vec::new())) };
    static POOL_F32: RefCell<Vec<Vec<f32>>> = const { RefCell::new(Vec::new()) };
    static POOL_F64: RefCell<Vec<Vec<f64>>> = const { RefCell::new(Vec::new()) };
}

/// `f` on the first `len` entries of both buffers of `cell`, grown when shorter.
fn with_pair<T: Copy + Default, R>(
    cell: &RefCell<(Vec<T>, Vec<T>)>,
    len: usize,
    f: impl FnOnce(&mut [T], &mut [T]) -> R,
) -> R {
    let mut pair = cell.borrow_mut();
    let (a, b) = &mut *pair;
    for buffer in [&mut *a, &mut *b] {
        if buffer.len() < len {
            buffer.resize(len, T::default());
        }
    }
    f(&mut a[..len], &mut b[..len])
}

impl StepBuffers for f32 {
    fn with_scratch<R>(len: usize, f: impl FnOnce(&mut [Self], &mut [Self]) -> R) -> R {
        SCRATCH_F32.with(|cell| with_pair(cell, len, f))
    }
    fn pool() -> &'static std::thread::LocalKey<RefCell<Vec<Vec<Self>>>> {
        &POOL_F32
    }
}

impl StepBuffers for f64 {
    fn with_scratch<R>(len: usize, f: impl FnOnce(&mut [Self], &mut [Self]) -> R) -> R {
        SCRATCH_F64.with(|cell| with_pair(cell, len, f))
    }
    fn pool() -> &'static std::thread::LocalKey<RefCell<Vec<Vec<Self>>>> {
        &POOL_F64
    }
}

/// `dst` ← g W (`accumulate = false`) or `dst` + g W (`accumulate = true`) as a (B, n) tensor,
/// for the gradient g (B, 3H) of a projection with weight W (3H, ·) read at its `n` columns from
/// `first` on (all of them for a whole input, one part's block for a split one; `what` names it).
fn through_weight<T: WithDType>(
    mut dst: Vec<T>,
    accumulate: bool,
    g: &[T],
    (weight, first, n): (&Tensor, usize, usize),
    what: &str,
    device: &Device,
) -> candle_core::Result<Tensor> {
    let width = weight.dims2()?.0;
    let batch = g.len() / width;
    op::with_cpu(OP, [weight], |[w]| {
        let w = operand::<T>(w, what)?;
        let block = Operand {
            offset: w.offset + first * w.col_stride,
            cols: n,
            ..w
        };
        gemm_into(
            &mut dst,
            n,
            1,
            accumulate,
            Operand::row_major(g, batch, width),
            block,
        );
        Ok(())
    })?;
    Tensor::from_vec(dst, (batch, n), device)
}

/// Writes the parts' rows side by side into `packed` (B, Σ cols) row-major.
fn pack<T: Copy>(packed: &mut [T], parts: [Operand<'_, T>; 2]) {
    let width: usize = parts.iter().map(|p| p.cols).sum();
    for (b, row) in packed.chunks_exact_mut(width).enumerate() {
        let mut start = 0;
        for p in &parts {
            let first = p.offset + b * p.row_stride;
            let dst = &mut row[start..start + p.cols];
            if p.col_stride == 1 {
                dst.copy_from_slice(&p.data[first..first + p.cols]);
            } else {
                for (j, v) in dst.iter_mut().enumerate() {
                    *v = p.data[first + j * p.col_stride];
                }
            }
            start += p.cols;
        }
    }
}

impl GruStep {
    /// The batch size and the input's width `in` after checking every shape.
    fn check(&self, layouts: [&Layout; 3]) -> candle_core::Result<(usize, usize)> {
        let hs = self.hidden;
        let (parts, lh, w_ih): (&[&Layout], _, _) = match &self.wiring {
            Wiring::Whole => (&layouts[..1], layouts[1], layouts[2].dims().to_vec()),
            Wiring::Split { weight_ih } => (&layouts[..2], layouts[2], weight_ih.dims().to_vec()),
        };
        let mut widths = Vec::with_capacity(parts.len());
        let mut rows = Vec::with_capacity(parts.len());
        for part in parts {
            let (b, w) = part.shape().dims2()?;
            rows.push(b);
            widths.push(w);
        }
        let batch = rows[0];
        let input: usize = widths.iter().sum();
        let ok = rows.iter().all(|&b| b == batch)
            && lh.shape().dims2()? == (batch, hs)
            && w_ih == [3 * hs, input]
            && self.weight_hh.dims() == [3 * hs, hs]
            && self.bias_ih.dims() == [3 * hs]
            && self.bias_hh.dims() == [3 * hs];
        if !ok {
            let parts: Vec<_> = parts.iter().map(|l| l.dims().to_vec()).collect();
            return Err(op::error(
                OP,
                format!(
                    "expected input parts (B, ·) together (B, in), h (B, {hs}), W_ih ({}, in), \
                     W_hh ({}, {hs}), biases ({}); got parts {parts:?}, h {:?}, W_ih {w_ih:?}, \
                     W_hh {:?}",
                    3 * hs,
                    3 * hs,
                    3 * hs,
                    lh.dims(),
                    self.weight_hh.dims()
                ),
            ));
        }
        Ok((batch, input))
    }

    /// h' and the saved values (gates, then the packed input of a split step) for dtype `T`.
    fn typed_forward<T: GateFloat + StepBuffers>(
        &self,
        inputs: op::Inputs3<'_>,
        batch: usize,
        input: usize,
    ) -> candle_core::Result<(Vec<T>, Vec<T>)> {
        let gates = SAVED_PER_UNIT * batch * self.hidden;
        match &self.wiring {
            Wiring::Whole => {
                let [x, (sh, lh), w_ih] = inputs;
                let h = op::contiguous::<T>(OP, "h", sh, lh)?;
                let mut saved = T::take_saved(gates);
                let x = operand::<T>(x, "x")?;
                let w_ih = operand::<T>(w_ih, "W_ih")?;
                let out = self.project(x, w_ih, h, &mut saved)?;
                Ok((out, saved))
            }
            Wiring::Split { weight_ih } => {
                let [x, c, (sh, lh)] = inputs;
                let h = op::contiguous::<T>(OP, "h", sh, lh)?;
                let mut saved = T::take_saved(gates + batch * input);
                let (gate_values, packed) = saved.split_at_mut(gates);
                pack(packed, [operand::<T>(x, "x")?, operand::<T>(c, "c")?]);
                let x = Operand::row_major(&*packed, batch, input);
                let out = op::with_cpu(OP, [weight_ih], |[w_ih]| {
                    self.project(x, operand::<T>(w_ih, "W_ih")?, h, gate_values)
                })?;
                Ok((out, saved))
            }
        }
    }

    /// h' from the input x (B, in) and W_ih, writing the gate values into `gates` (B, 4H).
    fn project<T: GateFloat + StepBuffers>(
        &self,
        x: Operand<'_, T>,
        w_ih: Operand<'_, T>,
        h: &[T],
        gates: &mut [T],
    ) -> candle_core::Result<Vec<T>> {
        let hs = self.hidden;
        let width = 3 * hs;
        let batch = x.rows;
        let held = [&self.weight_hh, &self.bias_ih, &self.bias_hh];
        op::with_cpu(OP, held, |[w_hh, (sb_ih, lb_ih), (sb_hh, lb_hh)]| {
            let w_hh = operand::<T>(w_hh, "W_hh")?;
            let b_ih = op::contiguous::<T>(OP, "b_ih", sb_ih, lb_ih)?;
            let b_hh = op::contiguous::<T>(OP, "b_hh", sb_hh, lb_hh)?;
            Ok(T::with_scratch(batch * width, |gi, gh| {
                gemm_into(gi, width, 1, false, x, w_ih.t());
                gemm_into(
                    gh,
                    width,
                    1,
                    false,
                    Operand::row_major(h, batch, hs),
                    w_hh.t(),
                );
                let products = Products {
                    input: gi,
                    recurrent: gh,
                };
                forward_dispatch(products, [b_ih, b_hh], h, hs, gates)
            }))
        })
    }
}

impl Drop for GruStep {
    /// The saved gates go back to this thread's pool for the next forwards.
    fn drop(&mut self) {
        match self.saved.get_mut().ok().and_then(Option::take) {
            Some(Saved::F32(buffer)) => f32::give_saved(buffer),
            Some(Saved::F64(buffer)) => f64::give_saved(buffer),
            None => {}
        }
    }
}

impl CpuOp3 for GruStep {
    const NAME: &'static str = OP;

    fn forward(&self, inputs: op::Inputs3<'_>) -> candle_core::Result<(CpuStorage, Shape)> {
        let [(s1, l1), (s2, l2), (s3, l3)] = inputs;
        let (batch, input) = self.check([l1, l2, l3])?;
        let (saved, out) = match op::float_dtype(OP, &[s1, s2, s3])? {
            Float::F32 => {
                let (out, saved) = self.typed_forward::<f32>(inputs, batch, input)?;
                (Saved::F32(saved), CpuStorage::F32(out))
            }
            Float::F64 => {
                let (out, saved) = self.typed_forward::<f64>(inputs, batch, input)?;
                (Saved::F64(saved), CpuStorage::F64(out))
            }
        };
        *self.saved.lock().map_err(|_| op::error(OP, "poisoned"))? = Some(saved);
        Ok((out, Shape::from((batch, self.hidden))))
    }

    fn backward(&self, inputs: [&Tensor; 3], _res: &Tensor, grad: &Tensor) -> op::Gradients3 {
        let saved = self.saved.lock().map_err(|_| op::error(OP, "poisoned"))?;
        let Some(saved) = saved.as_ref() else {
            return Err(op::error(OP, "backward before forward"));
        };
        let (gradients, recorded) = match (saved, inputs[0].dtype()) {
            (Saved::F32(saved), DType::F32) => self.typed_backward::<f32>(saved, inputs, grad)?,
            (Saved::F64(saved), DType::F64) => self.typed_backward::<f64>(saved, inputs, grad)?,
            (_, dtype) => {
                return Err(op::error(
                    OP,
                    format!("dtype {dtype:?} changed since the forward"),
                ))
            }
        };
        if !recorded {
            return Err(op::error(
                OP,
                "the fused GRU step's weight gradients are accumulated by controllers::backward; \
                 differentiate with controllers::backward(&loss) instead of loss.backward()",
            ));
        }
        Ok(gradients)
    }
}

/// The graph inputs' gradients in input order (only for tracked inputs; none for W_ih), and
/// whether the tape took both projections' weight gradients.
type StepGradients = ([Option<Tensor>; 3], bool);

impl GruStep {
    /// The backward in dtype `T`: ∂gi and ∂gh go into the thread's scratch pair (the forward's
    /// product buffers, free again by now), through the weights into the inputs' gradients, and
    /// onto the tape (which accumulates ∂W and ∂b from them at once), so they are never tensors.
    fn typed_backward<T: GateFloat + StepBuffers + Summed>(
        &self,
        saved: &[T],
        inputs: [&Tensor; 3],
        grad: &Tensor,
    ) -> candle_core::Result<StepGradients> {
        let hs = self.hidden;
        let h = match self.wiring {
            Wiring::Whole => inputs[1],
            Wiring::Split { .. } => inputs[2],
        };
        let batch = h.dims2()?.0;
        let dev = h.device();
        let (gates, packed) = saved.split_at(SAVED_PER_UNIT * batch * hs);
        let h = h.contiguous()?;
        let grad = grad.contiguous()?;
        T::with_scratch(batch * 3 * hs, |dgi, dgh| {
            let dh = op::with_cpu(OP, [&h, &grad], |[(sh, lh), (sg, lg)]| {
                let h_values = op::contiguous::<T>(OP, "h", sh, lh)?;
                let g_values = op::contiguous::<T>(OP, "the gradient", sg, lg)?;
                Ok(backward_dispatch(gates, h_values, g_values, hs, dgi, dgh))
            })?;
            let dh = op::if_tracked(&h, || {
                through_weight(dh, true, dgh, (&self.weight_hh, 0, hs), "W_hh", dev)
            })?;
            let through_input = |x: &Tensor, w_ih: &Tensor, first: usize| {
                op::if_tracked(x, || {
                    let n = x.dims2()?.1;
                    let zeros = vec![T::ZERO; batch * n];
                    through_weight(zeros, false, dgi, (w_ih, first, n), "W_ih", dev)
                })
            };
            let (gradients, input_recorded) = match &self.wiring {
                Wiring::Whole => {
                    let [x, _, w_ih] = inputs;
                    let dx = through_input(x, w_ih, 0)?;
                    let recorded = deferred::record_values(w_ih, Some(&self.bias_ih), dgi, x)?;
                    ([dx, dh, None], recorded)
                }
                Wiring::Split { weight_ih } => {
                    let [x, c, _] = inputs;
                    let (in_x, in_c) = (x.dims2()?.1, c.dims2()?.1);
                    let dx = through_input(x, weight_ih, 0)?;
                    let dc = through_input(c, weight_ih, in_x)?;
                    let packed = Operand::row_major(packed, batch, in_x + in_c);
                    let recorded =
                        deferred::record_operand(weight_ih, Some(&self.bias_ih), dgi, packed)?;
                    ([dx, dc, dh], recorded)
                }
            };
            let recurrent_recorded =
                deferred::record_values(&self.weight_hh, Some(&self.bias_hh), dgh, &h)?;
            Ok((gradients, input_recorded && recurrent_recorded))
        })
    }
}
