//! The weight gradients of the affine ops, accumulated in place during one backward pass instead
//! of formed and added once per step: [`backward`], the backward the trainer runs.
//!
//! A rollout applies each weight W (out, in) at every one of its T = 100 steps. candle's own
//! backward computes each step's ∂W_t = g_tᵀ x_t into a freshly allocated (zeroed) tensor, then
//! adds it into W's gradient slot, which allocates again and makes another pass over W: per
//! step and weight, two allocations and three passes over a (out, in) array besides the
//! product. Inside [`backward`] the fused affine op (`linear.rs`) instead hands (g_t, x_t) to a
//! tape and returns no weight or bias gradient; the tape accumulates into one buffer per weight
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
use candle_core::{CpuStorage, Layout, Result, Storage, Tensor, WithDType};
use gemm::Parallelism;

/// A gradient sum in the dtype of its parameter.
enum Buffer {
    F32(Vec<f32>),
    F64(Vec<f64>),
}

impl Buffer {
    fn into_tensor(self, like: &Tensor) -> Result<Tensor> {
        match self {
            Buffer::F32(v) => Tensor::from_vec(v, like.dims(), like.device()),
            Buffer::F64(v) => Tensor::from_vec(v, like.dims(), like.device()),
        }
    }
}

/// One affine op's parameters on the tape: W and its optional bias with their running sums.
struct Entry {
    weight: Tensor,
    bias: Option<Tensor>,
    weight_grad: Buffer,
    bias_grad: Option<Buffer>,
}

impl Entry {
    fn matches(&self, weight: &Tensor, bias: Option<&Tensor>) -> bool {
        self.weight.id() == weight.id()
            && self.bias.as_ref().map(Tensor::id) == bias.map(Tensor::id)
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

/// The (row, column) strides and start offset of a 2-D layout.
fn strides_2d(layout: &Layout) -> Option<(isize, isize, usize)> {
    match layout.stride() {
        &[rs, cs] => Some((rs as isize, cs as isize, layout.start_offset())),
        _ => None,
    }
}

/// dw (out, in, row-major) += gᵀ x and db (out) += column sums of g, with g (B, out) and
/// x (B, in) read through their strides.
#[allow(clippy::too_many_arguments)]
fn accumulate<T: WithDType + std::ops::AddAssign>(
    dw: &mut [T],
    db: Option<&mut [T]>,
    g: &[T],
    g_layout: (isize, isize, usize),
    x: &[T],
    x_layout: (isize, isize, usize),
    (batch, input, out): (usize, usize, usize),
) {
    let (g_rs, g_cs, g_off) = g_layout;
    let (x_rs, x_cs, x_off) = x_layout;
    assert_eq!(dw.len(), out * input);
    let parallelism = match candle_core::utils::get_num_threads() {
        n if n > 1 => Parallelism::Rayon(n),
        _ => Parallelism::None,
    };
    // SAFETY: dw is a contiguous (out, in) buffer (row stride in, column stride 1); the lhs gᵀ
    // (out, B) reads g[b, i] at g_off + b·g_rs + i·g_cs and the rhs x (B, in) reads
    // x_off + b·x_rs + j·x_cs, all inside the storages because the layouts describe tensors of
    // exactly these shapes over them (checked by the caller).
    unsafe {
        gemm::gemm(
            out,
            input,
            batch,
            dw.as_mut_ptr(),
            1,
            input as isize,
            true,
            g.as_ptr().add(g_off),
            g_rs,
            g_cs,
            x.as_ptr().add(x_off),
            x_cs,
            x_rs,
            T::from_f64(1.0),
            T::from_f64(1.0),
            false,
            false,
            false,
            parallelism,
        );
    }
    if let Some(db) = db {
        for b in 0..batch {
            let row = g_off as isize + b as isize * g_rs;
            for (i, d) in db.iter_mut().enumerate() {
                *d += g[(row + i as isize * g_cs) as usize];
            }
        }
    }
}

/// Adds gᵀ x (and 1ᵀ g) into `entry`. Returns `false`, touching nothing, for anything but 2-D
/// CPU tensors of one float dtype matching the entry.
fn add_pair(entry: &mut Entry, g: &Tensor, x: &Tensor) -> Result<bool> {
    let (Ok((batch, out)), Ok((xb, input))) = (g.dims2(), x.dims2()) else {
        return Ok(false);
    };
    if xb != batch || entry.weight.dims() != [out, input] {
        return Ok(false);
    }
    let (g_storage, g_layout) = g.storage_and_layout();
    let (x_storage, x_layout) = x.storage_and_layout();
    let (Some(gl), Some(xl)) = (strides_2d(g_layout), strides_2d(x_layout)) else {
        return Ok(false);
    };
    let shape = (batch, input, out);
    match (&*g_storage, &*x_storage, &mut entry.weight_grad) {
        (Storage::Cpu(CpuStorage::F32(g)), Storage::Cpu(CpuStorage::F32(x)), Buffer::F32(dw)) => {
            let db = match &mut entry.bias_grad {
                Some(Buffer::F32(db)) => Some(db.as_mut_slice()),
                None => None,
                Some(_) => return Ok(false),
            };
            accumulate(dw, db, g, gl, x, xl, shape);
        }
        (Storage::Cpu(CpuStorage::F64(g)), Storage::Cpu(CpuStorage::F64(x)), Buffer::F64(dw)) => {
            let db = match &mut entry.bias_grad {
                Some(Buffer::F64(db)) => Some(db.as_mut_slice()),
                None => None,
                Some(_) => return Ok(false),
            };
            accumulate(dw, db, g, gl, x, xl, shape);
        }
        _ => return Ok(false),
    }
    Ok(true)
}

/// A zero sum shaped like `t` in its dtype, or `None` for a dtype the tape does not handle.
fn zero_buffer(t: &Tensor) -> Option<Buffer> {
    let n = t.elem_count();
    match t.dtype() {
        candle_core::DType::F32 => Some(Buffer::F32(vec![0.0; n])),
        candle_core::DType::F64 => Some(Buffer::F64(vec![0.0; n])),
        _ => None,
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
    TAPE.with(|cell| {
        let mut guard = cell.borrow_mut();
        let Some(tape) = guard.as_mut() else {
            return Ok(false);
        };
        if !weight.device().is_cpu() {
            return Ok(false);
        }
        let index = match tape.entries.iter().position(|e| e.matches(weight, bias)) {
            Some(i) => i,
            None => {
                let Some(weight_grad) = zero_buffer(weight) else {
                    return Ok(false);
                };
                let bias_grad = match bias {
                    Some(b) => match zero_buffer(b) {
                        Some(buffer) => Some(buffer),
                        None => return Ok(false),
                    },
                    None => None,
                };
                tape.entries.push(Entry {
                    weight: weight.clone(),
                    bias: bias.cloned(),
                    weight_grad,
                    bias_grad,
                });
                tape.entries.len() - 1
            }
        };
        add_pair(&mut tape.entries[index], output_grad, input)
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
        let dw = entry.weight_grad.into_tensor(&entry.weight)?;
        add_into(&mut store, &entry.weight, dw)?;
        if let (Some(bias), Some(db)) = (&entry.bias, entry.bias_grad) {
            let db = db.into_tensor(bias)?;
            add_into(&mut store, bias, db)?;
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
    use crate::linear::linear;
    use candle_core::{DType, Device, Var};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Uniform};

    fn random(rng: &mut ChaCha8Rng, shape: &[usize], dtype: DType) -> Tensor {
        let n: usize = shape.iter().product();
        let d = Uniform::new(-1.0f64, 1.0).unwrap();
        let v: Vec<f64> = (0..n).map(|_| d.sample(rng)).collect();
        Tensor::from_vec(v, shape, &Device::Cpu)
            .unwrap()
            .to_dtype(dtype)
            .unwrap()
    }

    fn values(t: &Tensor) -> Vec<f64> {
        t.to_dtype(DType::F64)
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1()
            .unwrap()
    }

    fn max_rel(a: &Tensor, b: &Tensor) -> f64 {
        let (a, b) = (values(a), values(b));
        let scale = b.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-300);
        a.iter()
            .zip(&b)
            .fold(0.0, |m, (x, y)| m.max((x - y).abs() / scale))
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
            let (batch, input, hidden, steps) = (5, 4, 3, 7);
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
