//! The weight gradients of the affine ops, accumulated in place during one backward pass instead
//! of formed and added once per step: [`backward`], the backward the trainer runs.
//!
//! A rollout applies each weight W (out, in) at every one of its T = 100 steps. candle's own
//! backward computes each step's ∂W_t = g_tᵀ x_t into a freshly allocated (zeroed) tensor, then
//! adds it into W's gradient slot, which allocates again and makes another pass over W: per
//! step and weight, two allocations and three passes over a (out, in) array besides the
//! product. Inside [`backward`] the fused affine op (`linear.rs`) and the fused GRU step
//! (`gru.rs`, for both its projections) instead hand (g_t, x_t) to a tape and return no
//! weight or bias gradient; the tape accumulates into one buffer per weight
//! with the same gemm kernel candle uses, in place (dst ← dst + gᵀ x, `read_dst`):
//!
//! ```text
//! ∂W += g_tᵀ x_t     (out, B)·(B, in), one buffer in W's (out, in) layout for the whole pass
//! ∂b += 1ᵀ g_t       a column sum into one (out) buffer
//! ```
//!
//! After candle's backward the sums are added into the [`GradStore`] (to whatever gradient the
//! weight got along other paths, none in these models). Only the order in which the per-step
//! products are summed differs from candle's own backward (f32 rounding ~1e−7 relative; the
//! tests compare both and check finite differences). Every other gradient, and
//! `loss.backward()` outside this function, is untouched: the tape exists only on the calling
//! thread for the duration of the call (candle's backward is sequential on that thread).

use std::cell::RefCell;

use candle_core::backprop::GradStore;
use candle_core::{CpuStorage, Layout, Result, Tensor, WithDType};

use fused::op::{self, Float};

use crate::fused::gemm::{gemm_into, Operand};

/// A gradient sum in the dtype of its parameter.
pub(crate) enum Buffer {
    F32(Vec<f32>),
    F64(Vec<f64>),
}

impl Buffer {
    /// A zero sum of `n` entries in `t`'s dtype, or `None` for a dtype the tape does not handle.
    fn zeros_like(t: &Tensor) -> Option<Self> {
        let n = t.elem_count();
        match t.dtype() {
            candle_core::DType::F32 => Some(Buffer::F32(vec![0.0; n])),
            candle_core::DType::F64 => Some(Buffer::F64(vec![0.0; n])),
            _ => None,
        }
    }

    /// The sum as a tensor of `dims` (row-major).
    fn into_tensor(self, dims: &[usize], like: &Tensor) -> Result<Tensor> {
        match self {
            Buffer::F32(v) => Tensor::from_vec(v, dims, like.device()),
            Buffer::F64(v) => Tensor::from_vec(v, dims, like.device()),
        }
    }
}

/// Rows of the gemm kernel's tile along the destination's contiguous dimension (gemm 0.19's
/// f32 AVX2 kernel is 16 × 6).
const TILE_ROWS: usize = 16;

/// Fraction of a dimension of `d` entries lost to padding to whole tiles of [`TILE_ROWS`].
fn tile_waste(d: usize) -> f64 {
    let padded = d.div_ceil(TILE_ROWS) * TILE_ROWS;
    (padded - d) as f64 / padded as f64
}

/// A parameter and its gradient.
type TensorGradient = (Tensor, Tensor);

/// One affine map's parameters on the tape: W (out, in), its optional bias, and the running
/// sums. ∂W is kept transposed, as (in, out) row-major, when `out` fills the kernel's tiles better
/// than `in` (the kernel's 16-row tile runs along the destination's contiguous dimension:
/// W_ih of the monolithic model, (384, 34), accumulates at ~100 GFLOP/s transposed and ~67 as
/// is, measured with gemm at B = 128).
struct Entry {
    weight: Tensor,
    bias: Option<Tensor>,
    transposed: bool,
    weight_grad: Buffer,
    bias_grad: Option<Buffer>,
}

impl Entry {
    fn new(weight: &Tensor, bias: Option<&Tensor>) -> Option<Self> {
        let (out, input) = weight.dims2().ok()?;
        let bias_grad = match bias {
            Some(b) => Some(Buffer::zeros_like(b)?),
            None => None,
        };
        Some(Self {
            weight: weight.clone(),
            bias: bias.cloned(),
            transposed: tile_waste(out) < tile_waste(input),
            weight_grad: Buffer::zeros_like(weight)?,
            bias_grad,
        })
    }

    fn matches(&self, weight: &Tensor, bias: Option<&Tensor>) -> bool {
        self.weight.id() == weight.id()
            && self.bias.as_ref().map(Tensor::id) == bias.map(Tensor::id)
    }

    /// (W, ∂W) with ∂W in W's (out, in) layout, and (b, ∂b) when there is a bias.
    fn into_gradients(self) -> Result<(TensorGradient, Option<TensorGradient>)> {
        let (out, input) = self.weight.dims2()?;
        let dw = if self.transposed {
            self.weight_grad
                .into_tensor(&[input, out], &self.weight)?
                .t()?
                .contiguous()?
        } else {
            self.weight_grad.into_tensor(&[out, input], &self.weight)?
        };
        let db = match (self.bias, self.bias_grad) {
            (Some(b), Some(sum)) => {
                let db = sum.into_tensor(b.dims(), &b)?;
                Some((b, db))
            }
            _ => None,
        };
        Ok(((self.weight, dw), db))
    }
}

/// The sums of one [`backward`], in the order the weights were first met (so the store they go
/// into is built deterministically).
#[derive(Default)]
struct Tape {
    entries: Vec<Entry>,
}

thread_local! {
    static TAPE: RefCell<Option<Tape>> = const { RefCell::new(None) };
}

/// dw += gᵀ x (dw (out, in) row-major, or (in, out) row-major when `transposed`) and
/// db += column sums of g, with g (B, out) and x (B, in).
fn accumulate<T: Summed>(
    dw: &mut [T],
    transposed: bool,
    db: Option<&mut [T]>,
    g: Operand<'_, T>,
    x: Operand<'_, T>,
) {
    let (out, input) = (g.cols, x.cols);
    let (row_stride, col_stride) = if transposed { (1, out) } else { (input, 1) };
    gemm_into(dw, row_stride, col_stride, true, g.t(), x);
    if let Some(db) = db {
        for b in 0..g.rows {
            let row = g.offset + b * g.row_stride;
            if g.col_stride == 1 {
                // Contiguous rows (every gradient the ops produce): a vectorised add.
                for (d, &v) in db.iter_mut().zip(&g.data[row..row + out]) {
                    *d += v;
                }
            } else {
                for (i, d) in db.iter_mut().enumerate() {
                    *d += g.data[row + i * g.col_stride];
                }
            }
        }
    }
}

/// The dtypes a [`Buffer`] holds.
pub(crate) trait Summed: WithDType + std::ops::AddAssign {
    /// The buffer's values when it holds this dtype.
    fn values(buffer: &mut Buffer) -> Option<&mut [Self]>;
}

impl Summed for f32 {
    fn values(buffer: &mut Buffer) -> Option<&mut [Self]> {
        match buffer {
            Buffer::F32(v) => Some(v),
            Buffer::F64(_) => None,
        }
    }
}

impl Summed for f64 {
    fn values(buffer: &mut Buffer) -> Option<&mut [Self]> {
        match buffer {
            Buffer::F64(v) => Some(v),
            Buffer::F32(_) => None,
        }
    }
}

/// [`add_pair`] for one dtype: `false` when the entry's buffers hold another.
fn add_pair_typed<T: Summed>(entry: &mut Entry, g: Operand<'_, T>, x: Operand<'_, T>) -> bool {
    let transposed = entry.transposed;
    let Some(dw) = T::values(&mut entry.weight_grad) else {
        return false;
    };
    let db = match &mut entry.bias_grad {
        Some(buffer) => match T::values(buffer) {
            Some(db) => Some(db),
            None => return false,
        },
        None => None,
    };
    accumulate(dw, transposed, db, g, x);
    true
}

/// Adds gᵀ x (and 1ᵀ g) into `entry`. Returns `false`, touching nothing, for anything but 2-D
/// CPU tensors of the entry's dtype and matching shapes.
fn add_pair(entry: &mut Entry, g: &Tensor, x: &Tensor) -> Result<bool> {
    let (Ok((batch, out)), Ok((xb, input))) = (g.dims2(), x.dims2()) else {
        return Ok(false);
    };
    if xb != batch || entry.weight.dims() != [out, input] {
        return Ok(false);
    }
    if !g.device().is_cpu() || !x.device().is_cpu() {
        return Ok(false);
    }
    op::with_cpu("deferred tape", [g, x], |[g, x]| {
        Ok(match op::float_dtype("deferred tape", &[g.0, x.0]) {
            Ok(Float::F32) => add_pair_from::<f32>(entry, g, x),
            Ok(Float::F64) => add_pair_from::<f64>(entry, g, x),
            Err(_) => false,
        })
    })
}

/// [`add_pair_typed`] on the storages of g and x in dtype `T` (2-D, any strides): `false` for
/// another rank.
fn add_pair_from<T: Summed>(
    entry: &mut Entry,
    (g, g_layout): (&CpuStorage, &Layout),
    (x, x_layout): (&CpuStorage, &Layout),
) -> bool {
    let (Ok(g), Ok(x)) = (T::cpu_storage_as_slice(g), T::cpu_storage_as_slice(x)) else {
        return false;
    };
    match (
        Operand::from_layout(g, g_layout),
        Operand::from_layout(x, x_layout),
    ) {
        (Some(g), Some(x)) => add_pair_typed(entry, g, x),
        _ => false,
    }
}

/// Called by the affine op's backward with g = ∂L/∂y (B, out) and its input x (B, in). Returns
/// `Ok(true)` when a tape is recording and took the pair (the op then returns no weight or bias
/// gradient), `Ok(false)` outside [`backward`] or for tensors it does not handle (the op computes
/// the gradients itself).
pub(crate) fn record(
    weight: &Tensor,
    bias: Option<&Tensor>,
    output_grad: &Tensor,
    input: &Tensor,
) -> Result<bool> {
    if !weight.device().is_cpu() {
        return Ok(false);
    }
    with_entry(weight, bias, |entry| add_pair(entry, output_grad, input))
}

/// `f` on the tape's entry of (`weight`, `bias`), made when the weight is new: `Ok(false)`
/// without a tape, or for a weight the tape cannot hold.
fn with_entry(
    weight: &Tensor,
    bias: Option<&Tensor>,
    f: impl FnOnce(&mut Entry) -> Result<bool>,
) -> Result<bool> {
    TAPE.with(|cell| {
        let mut guard = cell.borrow_mut();
        let Some(tape) = guard.as_mut() else {
            return Ok(false);
        };
        let index = match tape.entries.iter().position(|e| e.matches(weight, bias)) {
            Some(i) => i,
            None => {
                let Some(entry) = Entry::new(weight, bias) else {
                    return Ok(false);
                };
                tape.entries.push(entry);
                tape.entries.len() - 1
            }
        };
        f(&mut tape.entries[index])
    })
}

/// [`record`] with g given as values, (B, out) row-major (a buffer of the caller's, not a
/// tensor), and its input x (B, in).
///
/// # Errors
/// None beyond [`record`]'s; `Ok(false)` as there.
pub(crate) fn record_values<T: Summed>(
    weight: &Tensor,
    bias: Option<&Tensor>,
    output_grad: &[T],
    input: &Tensor,
) -> Result<bool> {
    if !input.device().is_cpu() {
        return Ok(false);
    }
    op::with_cpu("deferred tape", [input], |[(x, x_layout)]| {
        let Ok(x) = T::cpu_storage_as_slice(x) else {
            return Ok(false);
        };
        match Operand::from_layout(x, x_layout) {
            Some(x) => record_operand(weight, bias, output_grad, x),
            None => Ok(false),
        }
    })
}

/// [`record_values`] with the input x (B, in) given as an operand over values (a buffer of the
/// caller's, such as a split GRU step's packed input).
///
/// # Errors
/// None beyond [`record`]'s; `Ok(false)` as there.
pub(crate) fn record_operand<T: Summed>(
    weight: &Tensor,
    bias: Option<&Tensor>,
    output_grad: &[T],
    input: Operand<'_, T>,
) -> Result<bool> {
    let Ok((out, in_dim)) = weight.dims2() else {
        return Ok(false);
    };
    let batch = input.rows;
    if input.cols != in_dim || output_grad.len() != batch * out {
        return Ok(false);
    }
    with_entry(weight, bias, |entry| {
        Ok(add_pair_typed(
            entry,
            Operand::row_major(output_grad, batch, out),
            input,
        ))
    })
}

/// Removes the thread's tape when dropped, also when the backward fails or panics.
struct Recording;

impl Recording {
    fn start() -> Result<Self> {
        TAPE.with(|cell| {
            let mut guard = cell.borrow_mut();
            if guard.is_some() {
                candle_core::bail!(
                    "controllers::backward: already inside a backward on this thread"
                );
            }
            *guard = Some(Tape::default());
            Ok(Recording)
        })
    }

    fn finish(self) -> Tape {
        TAPE.with(|cell| cell.borrow_mut().take())
            .unwrap_or_default()
    }
}

impl Drop for Recording {
    fn drop(&mut self) {
        TAPE.with(|cell| cell.borrow_mut().take());
    }
}

/// Adds `grad` into `tensor`'s slot of `store`.
fn add_into(store: &mut GradStore, tensor: &Tensor, grad: Tensor) -> Result<()> {
    let sum = match store.remove(tensor) {
        Some(existing) => (existing + grad)?,
        None => grad,
    };
    store.insert(tensor, sum);
    Ok(())
}

/// `loss.backward()` with the affine ops' weight and bias gradients accumulated in place (module
/// docs). The store holds the same entries as candle's own backward would; the parameters'
/// gradients are summed in another order.
///
/// # Errors
/// candle errors of the backward pass; a call from inside another [`backward`] on the same
/// thread.
pub fn backward(loss: &Tensor) -> Result<GradStore> {
    Ok(backward_counted(loss)?.0)
}

/// [`backward`], also returning how many affine ops' (weight, bias) pairs were accumulated on
/// the tape (the tests check the tape was used).
fn backward_counted(loss: &Tensor) -> Result<(GradStore, usize)> {
    let recording = Recording::start()?;
    let mut store = loss.backward()?;
    let tape = recording.finish();
    let deferred = tape.entries.len();
    for entry in tape.entries {
        let ((weight, dw), bias) = entry.into_gradients()?;
        add_into(&mut store, &weight, dw)?;
        if let Some((bias, db)) = bias {
            add_into(&mut store, &bias, db)?;
        }
    }
    Ok((store, deferred))
}

/// Whether a tape is recording on this thread (only inside [`backward`]).
#[cfg(test)]
pub(crate) fn recording() -> bool {
    TAPE.with(|cell| cell.borrow().is_some())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fused::linear::apply as linear;
    use candle_core::{DType, Device, Var};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    use crate::test_support::{max_rel, uniform};

    fn random(rng: &mut ChaCha8Rng, shape: &[usize], dtype: DType) -> Tensor {
        uniform(rng, shape, 1.0, dtype)
    }

    /// A recurrence h ← tanh(linear(x_t, W, b) + linear(h, U)) over `steps` steps, with x_t read
    /// through a transposed (strided) layout at odd steps, and a loss that also uses W outside
    /// the affine op (so W's store slot gets a gradient from candle too).
    fn recurrence_loss(w: &Var, u: &Var, b: &Var, xs: &[Tensor], batch: usize) -> Tensor {
        let hidden = u.dims()[0];
        let mut h = Tensor::zeros((batch, hidden), w.dtype(), &Device::Cpu).unwrap();
        let mut terms = Vec::new();
        for (t, x) in xs.iter().enumerate() {
            let x = if t % 2 == 1 {
                x.t().unwrap().contiguous().unwrap().t().unwrap()
            } else {
                x.clone()
            };
            let pre = (linear(&x, w, Some(b)).unwrap() + linear(&h, u, None).unwrap()).unwrap();
            h = pre.tanh().unwrap();
            terms.push(h.sqr().unwrap().sum_all().unwrap());
            if t == 3 {
                h = h.detach();
            }
        }
        let outside = w.as_tensor().sqr().unwrap().sum_all().unwrap();
        (Tensor::stack(&terms, 0).unwrap().sum_all().unwrap() + outside).unwrap()
    }

    /// The deferred backward gives candle's gradients for the weights, the bias and every other
    /// tensor (f64: 1e-12; f32: 1e-5), leaves no tape behind, and a second call works.
    #[test]
    fn deferred_and_candle_backward_agree() {
        for (dtype, tol) in [(DType::F64, 1e-12), (DType::F32, 1e-5)] {
            let mut rng = ChaCha8Rng::seed_from_u64(9);
            // W (16, 4) accumulates transposed (16 fills the kernel's tiles), U (16, 16) as is.
            let (batch, input, hidden, steps) = (5, 4, 16, 7);
            assert!(tile_waste(hidden) < tile_waste(input));
            let w = Var::from_tensor(&random(&mut rng, &[hidden, input], dtype)).unwrap();
            let u = Var::from_tensor(&random(&mut rng, &[hidden, hidden], dtype)).unwrap();
            let b = Var::from_tensor(&random(&mut rng, &[hidden], dtype)).unwrap();
            let xs: Vec<Tensor> = (0..steps)
                .map(|_| {
                    Var::from_tensor(&random(&mut rng, &[batch, input], dtype))
                        .unwrap()
                        .as_tensor()
                        .clone()
                })
                .collect();
            let loss = recurrence_loss(&w, &u, &b, &xs, batch);
            let plain = loss.backward().unwrap();
            for _ in 0..2 {
                let (deferred, count) = backward_counted(&loss).unwrap();
                assert_eq!(count, 2, "(W, b) and U accumulated on the tape");
                assert!(!recording());
                for (name, t) in [
                    ("w", w.as_tensor()),
                    ("u", u.as_tensor()),
                    ("b", b.as_tensor()),
                ] {
                    let e = max_rel(deferred.get(t).unwrap(), plain.get(t).unwrap());
                    assert!(e < tol, "{dtype:?} {name}: {e:e}");
                }
                for (t, x) in xs.iter().enumerate() {
                    let e = max_rel(deferred.get(x).unwrap(), plain.get(x).unwrap());
                    assert!(e < tol, "{dtype:?} x({t}): {e:e}");
                }
            }
        }
    }

    /// Outside [`backward`] nothing records, and a backward inside a backward is refused.
    #[test]
    fn the_tape_exists_only_inside_backward() {
        assert!(!recording());
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let w = Var::from_tensor(&random(&mut rng, &[2, 3], DType::F64)).unwrap();
        let x = random(&mut rng, &[4, 3], DType::F64);
        let g = random(&mut rng, &[4, 2], DType::F64);
        assert!(!record(w.as_tensor(), None, &g, &x).unwrap());
        let _outer = Recording::start().unwrap();
        assert!(recording());
        let loss = linear(&x, &w, None).unwrap().sum_all().unwrap();
        let err = backward(&loss).unwrap_err().to_string();
        assert!(err.contains("already inside a backward"), "{err}");
    }
}
