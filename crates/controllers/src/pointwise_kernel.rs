//! Two small fused CPU ops that close every controller step, each replacing a chain of candle ops
//! (and their backwards) on (B, 12) tensors; candle custom ops with hand-written backwards.
//!
//! - [`sigmoid_bias`]: u = σ(v + b), v (B, N), b (N). Replaces the ones-column bias matmul, the
//!   add and the sigmoid (four graph nodes). Backward: ∂v = g u (1 − u), ∂b = Σ_rows ∂v.
//! - [`noise_clip`]: ũ = clip(u (1 + k ε), 0, 1), u and ε (B, N), k a scalar. Replaces the
//!   multiply and candle's clamp (maximum then minimum, whose backward is ~12 element-wise ops).
//!   Backward, as candle's clamp defines it: ∂u = g (1 + k ε) a b with a = 1, ½, 0 for
//!   y = u (1 + k ε) >, =, < 0 and b = 1, ½, 0 for max(y, 0) <, =, > 1 (candle splits the
//!   gradient in half at a tie between the two arguments of a maximum or minimum). ε is data, so
//!   it gets no gradient.
//!
//! The composed forms stay beside them (`ReadoutBias::command_reference`,
//! [`crate::noise::apply_motor_noise_reference`]); the tests assert equal values (bit-identical
//! for the noise, which does the same IEEE operations) and gradients, ties included. F32 and F64,
//! CPU only.

use candle_core::{CpuStorage, CustomOp2, Layout, Shape, Tensor, WithDType};

/// The element types the ops support.
trait Float: WithDType + num_like::Num {}
impl Float for f32 {}
impl Float for f64 {}

/// Minimal arithmetic the kernels need (kept local: no extra dependency).
mod num_like {
    pub trait Num:
        Copy
        + PartialOrd
        + std::ops::Add<Output = Self>
        + std::ops::Sub<Output = Self>
        + std::ops::Mul<Output = Self>
        + std::ops::Div<Output = Self>
        + std::ops::AddAssign
    {
        const ZERO: Self;
        const ONE: Self;
        const HALF: Self;
        fn exp(self) -> Self;
        fn from_f64(v: f64) -> Self;
    }
    impl Num for f32 {
        const ZERO: Self = 0.0;
        const ONE: Self = 1.0;
        const HALF: Self = 0.5;
        fn exp(self) -> Self {
            f32::exp(self)
        }
        fn from_f64(v: f64) -> Self {
            v as f32
        }
    }
    impl Num for f64 {
        const ZERO: Self = 0.0;
        const ONE: Self = 1.0;
        const HALF: Self = 0.5;
        fn exp(self) -> Self {
            f64::exp(self)
        }
        fn from_f64(v: f64) -> Self {
            v
        }
    }
}
use num_like::Num;

fn slice<'a, T: Float>(
    s: &'a CpuStorage,
    l: &Layout,
    op: &'static str,
) -> candle_core::Result<&'a [T]> {
    match l.contiguous_offsets() {
        Some((start, end)) => Ok(&s.as_slice::<T>()?[start..end]),
        None => Err(candle_core::Error::RequiresContiguous { op }.bt()),
    }
}

fn flat<T: Float>(t: &Tensor) -> candle_core::Result<Vec<T>> {
    t.flatten_all()?.to_vec1::<T>()
}

fn shape_error(op: &'static str, a: &Layout, b: &Layout) -> candle_core::Error {
    candle_core::Error::Msg(format!(
        "{op}: incompatible shapes {:?} and {:?}",
        a.dims(),
        b.dims()
    ))
    .bt()
}

/// u = σ(v + b): v (B, N), b (N) → (B, N).
///
/// # Errors
/// Mismatched shapes, unsupported dtype or device.
pub(crate) fn sigmoid_bias(v: &Tensor, b: &Tensor) -> candle_core::Result<Tensor> {
    v.apply_op2(b, SigmoidBias)
}

/// ũ = clip(u (1 + k ε), 0, 1): u, ε (B, N) → (B, N).
///
/// # Errors
/// Mismatched shapes, unsupported dtype or device.
pub(crate) fn noise_clip(u: &Tensor, eps: &Tensor, k: f64) -> candle_core::Result<Tensor> {
    u.apply_op2(eps, NoiseClip { k })
}

#[derive(Debug, Clone, Copy)]
struct SigmoidBias;

fn sigmoid_rows<T: Float>(v: &[T], b: &[T]) -> Vec<T> {
    let mut out = Vec::with_capacity(v.len());
    for row in v.chunks_exact(b.len()) {
        out.extend(
            row.iter()
                .zip(b)
                .map(|(&x, &c)| T::ONE / (T::ONE + (T::ZERO - (x + c)).exp())),
        );
    }
    out
}

impl CustomOp2 for SigmoidBias {
    fn name(&self) -> &'static str {
        "sigmoid-bias"
    }

    fn cpu_fwd(
        &self,
        sv: &CpuStorage,
        lv: &Layout,
        sb: &CpuStorage,
        lb: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        const OP: &str = "sigmoid-bias";
        let (rows, cols) = lv.shape().dims2()?;
        if lb.dims() != [cols] {
            return Err(shape_error(OP, lv, lb));
        }
        let out = match (sv, sb) {
            (CpuStorage::F32(_), CpuStorage::F32(_)) => {
                CpuStorage::F32(sigmoid_rows(slice(sv, lv, OP)?, slice(sb, lb, OP)?))
            }
            (CpuStorage::F64(_), CpuStorage::F64(_)) => {
                CpuStorage::F64(sigmoid_rows(slice(sv, lv, OP)?, slice(sb, lb, OP)?))
            }
            _ => {
                return Err(candle_core::Error::Msg(format!("{OP}: F32 or F64 of one dtype")).bt())
            }
        };
        Ok((out, Shape::from((rows, cols))))
    }

    fn bwd(
        &self,
        v: &Tensor,
        b: &Tensor,
        res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>)> {
        fn run<T: Float>(
            res: &Tensor,
            grad: &Tensor,
            cols: usize,
        ) -> candle_core::Result<(Tensor, Tensor)> {
            let u = flat::<T>(res)?;
            let g = flat::<T>(grad)?;
            let dv: Vec<T> = u
                .iter()
                .zip(&g)
                .map(|(&u, &g)| g * u * (T::ONE - u))
                .collect();
            let mut db = vec![T::ZERO; cols];
            for row in dv.chunks_exact(cols) {
                for (s, &d) in db.iter_mut().zip(row) {
                    *s += d;
                }
            }
            let dev = res.device();
            Ok((
                Tensor::from_vec(dv, res.dims(), dev)?,
                Tensor::from_vec(db, cols, dev)?,
            ))
        }
        let cols = b.elem_count();
        let (dv, db) = match res.dtype() {
            candle_core::DType::F32 => run::<f32>(res, grad, cols)?,
            candle_core::DType::F64 => run::<f64>(res, grad, cols)?,
            other => candle_core::bail!("sigmoid-bias backward: unsupported dtype {other:?}"),
        };
        Ok((v.track_op().then_some(dv), b.track_op().then_some(db)))
    }
}

#[derive(Debug, Clone, Copy)]
struct NoiseClip {
    k: f64,
}

/// (1 + k ε) as candle's `affine(k, 1)` computes it: ε · k + 1 in T.
#[inline(always)]
fn gain<T: Float>(eps: T, k: T) -> T {
    eps * k + T::ONE
}

fn noise_forward<T: Float>(u: &[T], eps: &[T], k: T) -> Vec<T> {
    u.iter()
        .zip(eps)
        .map(|(&u, &e)| {
            // candle's maximum then minimum, comparison for comparison (NaN propagates, −0 stays).
            let y = u * gain(e, k);
            let m = if y < T::ZERO { T::ZERO } else { y };
            if m > T::ONE {
                T::ONE
            } else {
                m
            }
        })
        .collect()
}

fn noise_backward<T: Float>(u: &[T], eps: &[T], g: &[T], k: T) -> Vec<T> {
    u.iter()
        .zip(eps)
        .zip(g)
        .map(|((&u, &e), &g)| {
            let gn = gain(e, k);
            let y = u * gn;
            // candle's maximum(y, 0) then minimum(·, 1) backward, ties split in half.
            let a = if y > T::ZERO {
                T::ONE
            } else if y == T::ZERO {
                T::HALF
            } else {
                T::ZERO
            };
            let m = if y < T::ZERO { T::ZERO } else { y };
            let b = if m < T::ONE {
                T::ONE
            } else if m == T::ONE {
                T::HALF
            } else {
                T::ZERO
            };
            g * gn * a * b
        })
        .collect()
}

impl CustomOp2 for NoiseClip {
    fn name(&self) -> &'static str {
        "motor-noise-clip"
    }

    fn cpu_fwd(
        &self,
        su: &CpuStorage,
        lu: &Layout,
        se: &CpuStorage,
        le: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        const OP: &str = "motor-noise-clip";
        if lu.dims() != le.dims() {
            return Err(shape_error(OP, lu, le));
        }
        let out = match (su, se) {
            (CpuStorage::F32(_), CpuStorage::F32(_)) => CpuStorage::F32(noise_forward(
                slice(su, lu, OP)?,
                slice(se, le, OP)?,
                <f32 as Num>::from_f64(self.k),
            )),
            (CpuStorage::F64(_), CpuStorage::F64(_)) => CpuStorage::F64(noise_forward(
                slice(su, lu, OP)?,
                slice(se, le, OP)?,
                self.k,
            )),
            _ => {
                return Err(candle_core::Error::Msg(format!("{OP}: F32 or F64 of one dtype")).bt())
            }
        };
        Ok((out, lu.shape().clone()))
    }

    fn bwd(
        &self,
        u: &Tensor,
        eps: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>)> {
        if !u.track_op() {
            return Ok((None, None));
        }
        let du = match u.dtype() {
            candle_core::DType::F32 => {
                let v = noise_backward(&flat(u)?, &flat(eps)?, &flat(grad)?, self.k as f32);
                Tensor::from_vec(v, u.dims(), u.device())?
            }
            candle_core::DType::F64 => {
                let v = noise_backward(&flat(u)?, &flat(eps)?, &flat(grad)?, self.k);
                Tensor::from_vec(v, u.dims(), u.device())?
            }
            other => candle_core::bail!("motor-noise-clip backward: unsupported dtype {other:?}"),
        };
        Ok((Some(du), None))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};

    use crate::test_support::values;

    /// σ(v + b) by hand and its gradients against central differences (f64, step 1e-6), for
    /// every entry of v and b, with a loss Σ c ⊙ u² so the gradient depends on u.
    #[test]
    fn sigmoid_bias_matches_hand_values_and_finite_differences() {
        let (rows, cols) = (3, 4);
        let v0: Vec<f64> = (0..rows * cols)
            .map(|i| (i as f64 * 0.7).sin() * 3.0)
            .collect();
        let b0: Vec<f64> = (0..cols).map(|j| j as f64 * 0.5 - 1.0).collect();
        let c = Tensor::from_vec(
            (0..rows * cols).map(|i| 1.0 + i as f64).collect::<Vec<_>>(),
            (rows, cols),
            &Device::Cpu,
        )
        .unwrap();
        let loss = |v: &Tensor, b: &Tensor| {
            (sigmoid_bias(v, b).unwrap().sqr().unwrap() * &c)
                .unwrap()
                .sum_all()
                .unwrap()
        };
        let v = Var::from_vec(v0.clone(), (rows, cols), &Device::Cpu).unwrap();
        let b = Var::from_vec(b0.clone(), cols, &Device::Cpu).unwrap();
        let u = values(&sigmoid_bias(&v, &b).unwrap());
        for (i, got) in u.iter().enumerate() {
            let want = 1.0 / (1.0 + (-(v0[i] + b0[i % cols])).exp());
            assert!((got - want).abs() < 1e-15, "{got} vs {want}");
        }
        let grads = loss(&v, &b).backward().unwrap();
        let eps = 1e-6;
        for (which, base) in [(0usize, &v0), (1, &b0)] {
            let analytic = values(grads.get(if which == 0 { &v } else { &b }).unwrap());
            for i in 0..base.len() {
                let at = |d: f64| {
                    let mut x = base.clone();
                    x[i] += d;
                    let (vv, bb) = if which == 0 {
                        (
                            Tensor::from_vec(x, (rows, cols), &Device::Cpu).unwrap(),
                            Tensor::from_vec(b0.clone(), cols, &Device::Cpu).unwrap(),
                        )
                    } else {
                        (
                            Tensor::from_vec(v0.clone(), (rows, cols), &Device::Cpu).unwrap(),
                            Tensor::from_vec(x, cols, &Device::Cpu).unwrap(),
                        )
                    };
                    loss(&vv, &bb).to_scalar::<f64>().unwrap()
                };
                let numeric = (at(eps) - at(-eps)) / (2.0 * eps);
                assert!(
                    (numeric - analytic[i]).abs() < 1e-8 * (1.0 + numeric.abs()),
                    "input {which} entry {i}: {} vs {numeric}",
                    analytic[i]
                );
            }
        }
    }
}
