//! One whole GRU step, both gate-stacked projections and the gate arithmetic, as a single candle
//! op with a hand-written backward: the fast path of [`crate::GruCell::step`].
//!
//! Shapes: x (B, in), h (B, H), W_ih (3H, in), W_hh (3H, H), b_ih, b_hh (3H) → h' (B, H).
//!
//! ```text
//! forward:   gi = b_ih + x W_ihᵀ,  gh = b_hh + h W_hhᵀ   (gemm accumulating onto the bias rows)
//!            h' = gates(gi, gh, h)        (`gru_kernel.rs`; r, z, n, gh_n kept for the backward)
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
//! are held by the op. Their gradients, and W_ih's, therefore exist only through the tape:
//! differentiate a model that uses this op with [`crate::backward`]. A plain `Tensor::backward`
//! fails in this op's backward with an error that says so (never a silently missing gradient).
//! The composed paths ([`crate::GruCell::step_composed`], [`crate::GruCell::step_reference`])
//! work with either backward; the tests compare all of them.

use std::sync::Mutex;

use candle_core::backend::BackendStorage;

use candle_core::{CpuStorage, CustomOp3, DType, Layout, Shape, Storage, Tensor, WithDType};

use crate::deferred;
use crate::gru_kernel::{backward_dispatch, forward_dispatch, GateFloat};
use crate::product::{gemm_into, Operand};

/// The gate values [r, z, n, gh_n] (B, 4H) of one forward, kept for the backward.
enum Saved {
    F32(Vec<f32>),
    F64(Vec<f64>),
}

/// The fused step: graph inputs (x, h, W_ih), with W_hh, b_ih, b_hh held.
pub(crate) struct GruStep {
    weight_hh: Tensor,
    bias_ih: Tensor,
    bias_hh: Tensor,
    hidden: usize,
    saved: Mutex<Option<Saved>>,
}

impl GruStep {
    pub(crate) fn new(
        weight_hh: &Tensor,
        bias_ih: &Tensor,
        bias_hh: &Tensor,
        hidden: usize,
    ) -> Self {
        Self {
            weight_hh: weight_hh.clone(),
            bias_ih: bias_ih.clone(),
            bias_hh: bias_hh.clone(),
            hidden,
            saved: Mutex::new(None),
        }
    }
}

fn error(message: String) -> candle_core::Error {
    candle_core::Error::Msg(format!("gru-step: {message}")).bt()
}

/// A 2-D CPU tensor's storage as an [`Operand`] (`what` names it in errors).
fn operand<'a, T: WithDType>(
    storage: &'a Storage,
    layout: &Layout,
    what: &str,
) -> candle_core::Result<Operand<'a, T>> {
    let Storage::Cpu(cpu) = storage else {
        return Err(error(format!("{what} must be on the CPU")));
    };
    Operand::from_layout(cpu.as_slice::<T>()?, layout)
        .ok_or_else(|| error(format!("{what} must be 2-D, got {:?}", layout.dims())))
}

/// The values of a contiguous CPU tensor's storage (`what` names it in errors).
fn contiguous_values<'a, T: WithDType>(
    storage: &'a Storage,
    layout: &Layout,
    what: &str,
) -> candle_core::Result<&'a [T]> {
    let Storage::Cpu(cpu) = storage else {
        return Err(error(format!("{what} must be on the CPU")));
    };
    let Some((start, end)) = layout.contiguous_offsets() else {
        return Err(error(format!("{what} must be contiguous")));
    };
    Ok(&cpu.as_slice::<T>()?[start..end])
}

/// `rows` copies of the contiguous vector `bias` (the destination the projection accumulates
/// onto).
fn bias_rows<T: WithDType>(bias: &Tensor, rows: usize) -> candle_core::Result<Vec<T>> {
    let (storage, layout) = bias.storage_and_layout();
    let b = contiguous_values::<T>(&storage, layout, "a bias")?;
    let mut out = Vec::with_capacity(rows * b.len());
    for _ in 0..rows {
        out.extend_from_slice(b);
    }
    Ok(out)
}

impl GruStep {
    fn check(&self, lx: &Layout, lh: &Layout, lw: &Layout) -> candle_core::Result<(usize, usize)> {
        let hs = self.hidden;
        let (batch, input) = lx.shape().dims2()?;
        let ok = lh.shape().dims2()? == (batch, hs)
            && lw.shape().dims2()? == (3 * hs, input)
            && self.weight_hh.dims() == [3 * hs, hs]
            && self.bias_ih.dims() == [3 * hs]
            && self.bias_hh.dims() == [3 * hs];
        if !ok {
            return Err(error(format!(
                "expected x (B, in), h (B, {hs}), W_ih ({}, in), W_hh ({}, {hs}), biases ({}); \
                 got x {:?}, h {:?}, W_ih {:?}, W_hh {:?}",
                3 * hs,
                3 * hs,
                3 * hs,
                lx.dims(),
                lh.dims(),
                lw.dims(),
                self.weight_hh.dims()
            )));
        }
        Ok((batch, input))
    }

    /// h' and the saved gate values for dtype `T`.
    fn forward<T: GateFloat>(
        &self,
        (sx, lx): (&CpuStorage, &Layout),
        (sh, lh): (&CpuStorage, &Layout),
        (sw, lw): (&CpuStorage, &Layout),
        batch: usize,
    ) -> candle_core::Result<(Vec<T>, Vec<T>)> {
        let hs = self.hidden;
        let width = 3 * hs;
        let x = Operand::from_layout(sx.as_slice::<T>()?, lx).ok_or_else(|| error("x".into()))?;
        let w_ih =
            Operand::from_layout(sw.as_slice::<T>()?, lw).ok_or_else(|| error("W_ih".into()))?;
        let Some((h_start, h_end)) = lh.contiguous_offsets() else {
            return Err(candle_core::Error::RequiresContiguous { op: "gru-step" }.bt());
        };
        let h = &sh.as_slice::<T>()?[h_start..h_end];
        let mut gi = bias_rows::<T>(&self.bias_ih, batch)?;
        gemm_into(&mut gi, width, 1, true, x, w_ih.t());
        let mut gh = bias_rows::<T>(&self.bias_hh, batch)?;
        {
            let (whh_storage, whh_layout) = self.weight_hh.storage_and_layout();
            let w_hh = operand::<T>(&whh_storage, whh_layout, "W_hh")?;
            gemm_into(
                &mut gh,
                width,
                1,
                true,
                Operand::row_major(h, batch, hs),
                w_hh.t(),
            );
        }
        Ok(forward_dispatch(&gi, &gh, h, hs))
    }
}

impl CustomOp3 for GruStep {
    fn name(&self) -> &'static str {
        "gru-step"
    }

    fn cpu_fwd(
        &self,
        sx: &CpuStorage,
        lx: &Layout,
        sh: &CpuStorage,
        lh: &Layout,
        sw: &CpuStorage,
        lw: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (batch, _) = self.check(lx, lh, lw)?;
        let (saved, out) = match (sx, sh, sw) {
            (CpuStorage::F32(_), CpuStorage::F32(_), CpuStorage::F32(_)) => {
                let (out, saved) = self.forward::<f32>((sx, lx), (sh, lh), (sw, lw), batch)?;
                (Saved::F32(saved), CpuStorage::F32(out))
            }
            (CpuStorage::F64(_), CpuStorage::F64(_), CpuStorage::F64(_)) => {
                let (out, saved) = self.forward::<f64>((sx, lx), (sh, lh), (sw, lw), batch)?;
                (Saved::F64(saved), CpuStorage::F64(out))
            }
            _ => {
                return Err(error(format!(
                    "F32 or F64 inputs of one dtype required, got {:?}, {:?}, {:?}",
                    sx.dtype(),
                    sh.dtype(),
                    sw.dtype()
                )))
            }
        };
        *self.saved.lock().map_err(|_| error("poisoned".into()))? = Some(saved);
        Ok((out, Shape::from((batch, self.hidden))))
    }

    fn bwd(
        &self,
        x: &Tensor,
        h: &Tensor,
        w_ih: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let saved = self.saved.lock().map_err(|_| error("poisoned".into()))?;
        let Some(saved) = saved.as_ref() else {
            return Err(error("backward before forward".into()));
        };
        let (dx, dh, dgi, dgh) = match (saved, x.dtype()) {
            (Saved::F32(saved), DType::F32) => self.backward::<f32>(saved, x, h, w_ih, grad)?,
            (Saved::F64(saved), DType::F64) => self.backward::<f64>(saved, x, h, w_ih, grad)?,
            (_, dtype) => return Err(error(format!("dtype {dtype:?} changed since the forward"))),
        };
        let recorded = deferred::record(w_ih, Some(&self.bias_ih), &dgi, x)?
            && deferred::record(&self.weight_hh, Some(&self.bias_hh), &dgh, h)?;
        if !recorded {
            return Err(error(
                "the fused GRU step's weight gradients are accumulated by controllers::backward; \
                 differentiate with controllers::backward(&loss) instead of loss.backward()"
                    .into(),
            ));
        }
        Ok((dx, dh, None))
    }
}

/// (∂x, ∂h, ∂gi, ∂gh) as tensors; ∂x and ∂h only for tracked inputs.
type StepGradients = (Option<Tensor>, Option<Tensor>, Tensor, Tensor);

impl GruStep {
    fn backward<T: GateFloat>(
        &self,
        saved: &[T],
        x: &Tensor,
        h: &Tensor,
        w_ih: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<StepGradients> {
        let hs = self.hidden;
        let (batch, input) = x.dims2()?;
        let dev = x.device();
        let h = h.contiguous()?;
        let grad = grad.contiguous()?;
        let [dgi, dgh, mut dh] = {
            let (hs_storage, h_layout) = h.storage_and_layout();
            let (g_storage, g_layout) = grad.storage_and_layout();
            let h_values = contiguous_values::<T>(&hs_storage, h_layout, "h")?;
            let g_values = contiguous_values::<T>(&g_storage, g_layout, "the gradient")?;
            backward_dispatch(saved, h_values, g_values, hs)
        };
        let width = 3 * hs;
        let dx = if x.track_op() {
            let (w_storage, w_layout) = w_ih.storage_and_layout();
            let w = operand::<T>(&w_storage, w_layout, "W_ih")?;
            let mut dx = vec![T::ZERO; batch * input];
            gemm_into(
                &mut dx,
                input,
                1,
                false,
                Operand::row_major(&dgi, batch, width),
                w,
            );
            Some(Tensor::from_vec(dx, (batch, input), dev)?)
        } else {
            None
        };
        let dh = if h.track_op() {
            let (w_storage, w_layout) = self.weight_hh.storage_and_layout();
            let w = operand::<T>(&w_storage, w_layout, "W_hh")?;
            gemm_into(
                &mut dh,
                hs,
                1,
                true,
                Operand::row_major(&dgh, batch, width),
                w,
            );
            Some(Tensor::from_vec(dh, (batch, hs), dev)?)
        } else {
            None
        };
        let dgi = Tensor::from_vec(dgi, (batch, width), dev)?;
        let dgh = Tensor::from_vec(dgh, (batch, width), dev)?;
        Ok((dx, dh, dgi, dgh))
    }
}
