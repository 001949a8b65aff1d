//! Small private helpers: constant tensors and input validation.

use candle_core::{CpuStorage, DType, Device, Storage, Tensor};

use crate::error::{PlantError, Result};

/// A constant tensor of shape `dims` built from f64 values, converted to `dtype` on `device`.
pub(crate) fn constant(
    values: &[f64],
    dims: &[usize],
    device: &Device,
    dtype: DType,
) -> Result<Tensor> {
    Ok(Tensor::from_slice(values, dims, device)?.to_dtype(dtype)?)
}

/// Fails with [`PlantError::Shape`] unless `t` has exactly the dimensions `expected`.
pub(crate) fn shape(
    op: &'static str,
    input: &'static str,
    t: &Tensor,
    expected: &[usize],
) -> Result<()> {
    if t.dims() != expected {
        return Err(PlantError::Shape {
            op,
            input,
            expected: expected.to_vec(),
            got: t.dims().to_vec(),
        });
    }
    Ok(())
}

/// Fails with [`PlantError::DType`] unless `t` has dtype `expected`.
pub(crate) fn dtype(
    op: &'static str,
    input: &'static str,
    t: &Tensor,
    expected: DType,
) -> Result<()> {
    if t.dtype() != expected {
        return Err(PlantError::DType {
            op,
            input,
            expected,
            got: t.dtype(),
        });
    }
    Ok(())
}

/// Fails with [`PlantError::NonFinite`] if `t` holds a NaN or an infinity.
///
/// A contiguous f32/f64 CPU tensor is scanned in place (one pass over its values, no tensor
/// operation); any other tensor is checked with one reduction (a sum of the detached tensor, read
/// back as f64: NaN and ±inf propagate into the sum, inf − inf is NaN; a finite input whose sum
/// overflows, |values| near 1e38 in f32, is also reported, which no physical command or load
/// comes near).
pub(crate) fn finite(op: &'static str, input: &'static str, t: &Tensor) -> Result<()> {
    let ok = match scan_finite(t) {
        Some(ok) => ok,
        None => t
            .detach()
            .sum_all()?
            .to_dtype(DType::F64)?
            .to_scalar::<f64>()?
            .is_finite(),
    };
    if !ok {
        return Err(PlantError::NonFinite {
            op,
            input,
            shape: t.dims().to_vec(),
        });
    }
    Ok(())
}

/// Whether every value of a contiguous f32/f64 CPU tensor is finite; `None` for other tensors.
fn scan_finite(t: &Tensor) -> Option<bool> {
    let (storage, layout) = t.storage_and_layout();
    let (start, end) = layout.contiguous_offsets()?;
    match &*storage {
        Storage::Cpu(CpuStorage::F32(v)) => Some(v[start..end].iter().all(|x| x.is_finite())),
        Storage::Cpu(CpuStorage::F64(v)) => Some(v[start..end].iter().all(|x| x.is_finite())),
        _ => None,
    }
}

/// Shape, dtype and finiteness of one input, in that order.
pub(crate) fn input(
    op: &'static str,
    name: &'static str,
    t: &Tensor,
    dims: &[usize],
    dt: DType,
) -> Result<()> {
    shape(op, name, t, dims)?;
    dtype(op, name, t, dt)?;
    finite(op, name, t)
}

/// A view of the scalar `value` with the shape, dtype and device of `like` (no allocation of
/// the full shape: a broadcast of one element).
pub(crate) fn full_like(value: f64, like: &Tensor) -> Result<Tensor> {
    Ok(Tensor::new(value, like.device())?
        .to_dtype(like.dtype())?
        .broadcast_as(like.shape())?)
}

/// max(x, lo) elementwise, with the gradient of x where x ≥ lo and none elsewhere.
///
/// Written with `where_cond` instead of `Tensor::maximum`: candle's backward of `maximum`
/// builds equality masks for both operands (about a dozen kernels, and half the gradient at
/// ties), `where_cond`'s is two selects.
pub(crate) fn floor_at(x: &Tensor, lo: f64) -> Result<Tensor> {
    Ok(x.lt(lo)?.where_cond(&full_like(lo, x)?, x)?)
}

/// min(max(x, lo), hi) elementwise, with the gradient of x where lo ≤ x ≤ hi and none
/// elsewhere (see [`floor_at`] for why not `Tensor::clamp`).
pub(crate) fn clip(x: &Tensor, lo: f64, hi: f64) -> Result<Tensor> {
    let floored = floor_at(x, lo)?;
    Ok(x.gt(hi)?.where_cond(&full_like(hi, x)?, &floored)?)
}
