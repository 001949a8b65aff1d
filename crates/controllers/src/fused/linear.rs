//! The fused affine op y = x Wᵀ (+ b) behind [`crate::linear`]'s fast path (shapes, backward
//! and why in that module's docs): two candle custom ops, without and with the bias, whose
//! backward hands the weight's share to the deferred tape (`deferred.rs`) inside
//! [`crate::backward`].

use candle_core::backend::BackendStorage;
use candle_core::{CpuStorage, CustomOp2, Layout, Shape, Tensor, WithDType};
use fused::op::{self, CpuOp3, Float, Op3};

use crate::fused::deferred;

/// y = x Wᵀ (+ b): x (B, in), W (out, in), b (out) → y (B, out), one custom op on CPU tensors.
///
/// # Errors
/// candle errors naming `linear` or `linear-bias` and the shapes for mismatched inputs.
pub(crate) fn apply(x: &Tensor, w: &Tensor, b: Option<&Tensor>) -> candle_core::Result<Tensor> {
    match b {
        None => x.apply_op2(w, Linear),
        Some(b) => x.apply_op3(w, b, Op3(LinearBias)),
    }
}

/// Checks x (B, in) against W (out, in); returns (B, in, out).
fn check(name: &str, lx: &Layout, lw: &Layout) -> candle_core::Result<(usize, usize, usize)> {
    let dims_error = || {
        op::error(
            name,
            format!(
                "expected x (batch, in) and weight (out, in), got x {:?} and weight {:?}",
                lx.dims(),
                lw.dims()
            ),
        )
    };
    let (&[batch, input], &[out, w_in]) = (lx.dims(), lw.dims()) else {
        return Err(dims_error());
    };
    if input != w_in {
        return Err(dims_error());
    }
    Ok((batch, input, out))
}

/// x Wᵀ through candle's own CPU matmul (the weight read through a transposed layout, no copy).
fn forward(
    sx: &CpuStorage,
    lx: &Layout,
    sw: &CpuStorage,
    lw: &Layout,
    name: &str,
) -> candle_core::Result<(CpuStorage, Shape)> {
    let (batch, input, out) = check(name, lx, lw)?;
    let wt = lw.transpose(0, 1)?;
    let y = sx.matmul(sw, (1, batch, out, input), lx, &wt)?;
    Ok((y, Shape::from((batch, out))))
}

/// The name of the op with the bias, in errors.
const LINEAR_BIAS: &str = "linear-bias";

/// `y` (B, out) with the contiguous bias row `b` (out) under `lb` added to every row, in dtype `T`.
fn add_rows<T: WithDType>(
    y: CpuStorage,
    b: &CpuStorage,
    lb: &Layout,
) -> candle_core::Result<CpuStorage> {
    let mut y = T::cpu_storage_data(y)?;
    let b = op::contiguous::<T>(LINEAR_BIAS, "bias", b, lb)?;
    for row in y.chunks_exact_mut(b.len()) {
        for (v, &c) in row.iter_mut().zip(b) {
            *v += c;
        }
    }
    Ok(T::to_cpu_storage_owned(y))
}

/// (∂x, ∂W, ∂b) of y = x Wᵀ (+ b) for the tracked inputs. Inside [`crate::backward`] the
/// weight's (and bias's) share goes to the deferred tape (`deferred.rs`) and comes back as
/// `None` here.
fn backward_xwb(
    x: &Tensor,
    w: &Tensor,
    b: Option<&Tensor>,
    grad: &Tensor,
) -> candle_core::Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
    let dx = if x.track_op() {
        Some(grad.matmul(w)?)
    } else {
        None
    };
    let bias = b.filter(|b| b.track_op());
    if w.track_op() && deferred::record(w, bias, grad, x)? {
        return Ok((dx, None, None));
    }
    let dw = if w.track_op() {
        Some(grad.t()?.matmul(x)?)
    } else {
        None
    };
    let db = match bias {
        Some(b) => {
            let batch = grad.dim(0)?;
            let ones = Tensor::ones((1, batch), grad.dtype(), grad.device())?;
            Some(ones.matmul(grad)?.reshape(b.dims())?)
        }
        None => None,
    };
    Ok((dx, dw, db))
}

/// The op y = x Wᵀ: (x (B, in), W (out, in)) → (B, out).
#[derive(Debug, Clone, Copy)]
struct Linear;

impl CustomOp2 for Linear {
    fn name(&self) -> &'static str {
        "linear"
    }

    fn cpu_fwd(
        &self,
        sx: &CpuStorage,
        lx: &Layout,
        sw: &CpuStorage,
        lw: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        forward(sx, lx, sw, lw, "linear")
    }

    fn bwd(
        &self,
        x: &Tensor,
        w: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>)> {
        let (dx, dw, _) = backward_xwb(x, w, None, grad)?;
        Ok((dx, dw))
    }
}

/// The op y = x Wᵀ + b: (x (B, in), W (out, in), b (out)) → (B, out).
#[derive(Debug, Clone, Copy)]
struct LinearBias;

impl CpuOp3 for LinearBias {
    const NAME: &'static str = LINEAR_BIAS;

    fn forward(&self, inputs: op::Inputs3<'_>) -> candle_core::Result<(CpuStorage, Shape)> {
        let [(sx, lx), (sw, lw), (sb, lb)] = inputs;
        let (y, shape) = forward(sx, lx, sw, lw, LINEAR_BIAS)?;
        let out = shape.dims()[1];
        if lb.dims() != [out] {
            return Err(op::error(
                LINEAR_BIAS,
                format!("expected a contiguous bias ({out}), got {:?}", lb.dims()),
            ));
        }
        let y = match op::float_dtype(LINEAR_BIAS, &[&y, sb])? {
            Float::F32 => add_rows::<f32>(y, sb, lb)?,
            Float::F64 => add_rows::<f64>(y, sb, lb)?,
        };
        Ok((y, shape))
    }

    fn backward(&self, inputs: [&Tensor; 3], _res: &Tensor, grad: &Tensor) -> op::Gradients3 {
        let [x, w, b] = inputs;
        let (dx, dw, db) = backward_xwb(x, w, Some(b), grad)?;
        Ok([dx, dw, db])
    }
}
