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
use fused::op::{self, Float};

/// The element types the ops support, with the exponential they use (the standard library's).
trait Real: WithDType {
    /// e^x.
    fn exp(self) -> Self;
}

impl Real for f32 {
    fn exp(self) -> Self {
        f32::exp(self)
    }
}

impl Real for f64 {
    fn exp(self) -> Self {
        f64::exp(self)
    }
}

fn shape_error(name: &str, a: &Layout, b: &Layout) -> candle_core::Error {
    op::error(
        name,
        format!("incompatible shapes {:?} and {:?}", a.dims(), b.dims()),
    )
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

fn sigmoid_rows<T: Real>(v: &[T], b: &[T]) -> Vec<T> {
    let mut out = Vec::with_capacity(v.len());
    for row in v.chunks_exact(b.len()) {
        out.extend(
            row.iter()
                .zip(b)
                .map(|(&x, &c)| T::one() / (T::one() + (T::zero() - (x + c)).exp())),
        );
    }
    out
}

/// The name of [`SigmoidBias`], in errors.
const SIGMOID_BIAS: &str = "sigmoid-bias";

/// A storage and its layout.
type Input<'a> = (&'a CpuStorage, &'a Layout);

/// σ(v + b) in dtype `T`.
fn sigmoid_forward<T: Real>(
    (sv, lv): Input<'_>,
    (sb, lb): Input<'_>,
) -> candle_core::Result<CpuStorage> {
    let v = op::contiguous(SIGMOID_BIAS, "v", sv, lv)?;
    let b = op::contiguous(SIGMOID_BIAS, "b", sb, lb)?;
    Ok(T::to_cpu_storage_owned(sigmoid_rows::<T>(v, b)))
}

/// (∂v, ∂b) in dtype `T` from the result u (`like`'s storage, (B, cols)) and ∂u.
fn sigmoid_backward<T: Real>(
    (su, lu): Input<'_>,
    (sg, lg): Input<'_>,
    cols: usize,
    like: &Tensor,
) -> candle_core::Result<(Tensor, Tensor)> {
    let u = op::contiguous::<T>(SIGMOID_BIAS, "result", su, lu)?;
    let g = op::contiguous::<T>(SIGMOID_BIAS, "grad", sg, lg)?;
    let dv: Vec<T> = u
        .iter()
        .zip(g)
        .map(|(&u, &g)| g * u * (T::one() - u))
        .collect();
    let mut db = vec![T::zero(); cols];
    for row in dv.chunks_exact(cols) {
        for (s, &d) in db.iter_mut().zip(row) {
            *s += d;
        }
    }
    Ok((
        op::tensor_like(dv, like)?,
        Tensor::from_vec(db, cols, like.device())?,
    ))
}

impl CustomOp2 for SigmoidBias {
    fn name(&self) -> &'static str {
        SIGMOID_BIAS
    }

    fn cpu_fwd(
        &self,
        sv: &CpuStorage,
        lv: &Layout,
        sb: &CpuStorage,
        lb: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (rows, cols) = lv.shape().dims2()?;
        if lb.dims() != [cols] {
            return Err(shape_error(SIGMOID_BIAS, lv, lb));
        }
        let out = match op::float_dtype(SIGMOID_BIAS, &[sv, sb])? {
            Float::F32 => sigmoid_forward::<f32>((sv, lv), (sb, lb))?,
            Float::F64 => sigmoid_forward::<f64>((sv, lv), (sb, lb))?,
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
        let cols = b.elem_count();
        let grad = grad.contiguous()?;
        let (dv, db) = op::with_cpu(SIGMOID_BIAS, [res, &grad], |[u, g]| match op::float_dtype(
            SIGMOID_BIAS,
            &[u.0, g.0],
        )? {
            Float::F32 => sigmoid_backward::<f32>(u, g, cols, res),
            Float::F64 => sigmoid_backward::<f64>(u, g, cols, res),
        })?;
        Ok((v.track_op().then_some(dv), b.track_op().then_some(db)))
    }
}

#[derive(Debug, Clone, Copy)]
struct NoiseClip {
    k: f64,
}

/// (1 + k ε) as candle's `affine(k, 1)` computes it: ε · k + 1 in T.
#[inline(always)]
fn gain<T: Real>(eps: T, k: T) -> T {
    eps * k + T::one()
}

fn noise_forward<T: Real>(u: &[T], eps: &[T], k: T) -> Vec<T> {
    u.iter()
        .zip(eps)
        .map(|(&u, &e)| {
            // candle's maximum then minimum, comparison for comparison (NaN propagates, −0 stays).
            let y = u * gain(e, k);
            let m = if y < T::zero() { T::zero() } else { y };
            if m > T::one() {
                T::one()
            } else {
                m
            }
        })
        .collect()
}

fn noise_backward<T: Real>(u: &[T], eps: &[T], g: &[T], k: T) -> Vec<T> {
    u.iter()
        .zip(eps)
        .zip(g)
        .map(|((&u, &e), &g)| {
            let gn = gain(e, k);
            let y = u * gn;
            // candle's maximum(y, 0) then minimum(·, 1) backward, ties split in half.
            let a = if y > T::zero() {
                T::one()
            } else if y == T::zero() {
                T::from_f64(0.5)
            } else {
                T::zero()
            };
            let m = if y < T::zero() { T::zero() } else { y };
            let b = if m < T::one() {
                T::one()
            } else if m == T::one() {
                T::from_f64(0.5)
            } else {
                T::zero()
            };
            g * gn * a * b
        })
        .collect()
}

/// The name of [`NoiseClip`], in errors.
const NOISE_CLIP: &str = "motor-noise-clip";

impl NoiseClip {
    /// ũ in dtype `T`.
    fn forward<T: Real>(
        &self,
        (su, lu): Input<'_>,
        (se, le): Input<'_>,
    ) -> candle_core::Result<CpuStorage> {
        let u = op::contiguous(NOISE_CLIP, "u", su, lu)?;
        let eps = op::contiguous(NOISE_CLIP, "eps", se, le)?;
        Ok(T::to_cpu_storage_owned(noise_forward::<T>(
            u,
            eps,
            T::from_f64(self.k),
        )))
    }

    /// ∂u in dtype `T`, shaped like `like` (u).
    fn backward<T: Real>(
        &self,
        [(su, lu), (se, le), (sg, lg)]: [Input<'_>; 3],
        like: &Tensor,
    ) -> candle_core::Result<Tensor> {
        let u = op::contiguous(NOISE_CLIP, "u", su, lu)?;
        let eps = op::contiguous(NOISE_CLIP, "eps", se, le)?;
        let g = op::contiguous(NOISE_CLIP, "grad", sg, lg)?;
        op::tensor_like(noise_backward::<T>(u, eps, g, T::from_f64(self.k)), like)
    }
}

impl CustomOp2 for NoiseClip {
    fn name(&self) -> &'static str {
        NOISE_CLIP
    }

    fn cpu_fwd(
        &self,
        su: &CpuStorage,
        lu: &Layout,
        se: &CpuStorage,
        le: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        if lu.dims() != le.dims() {
            return Err(shape_error(NOISE_CLIP, lu, le));
        }
        let out = match op::float_dtype(NOISE_CLIP, &[su, se])? {
            Float::F32 => self.forward::<f32>((su, lu), (se, le))?,
            Float::F64 => self.forward::<f64>((su, lu), (se, le))?,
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
        let grad = grad.contiguous()?;
        let du = op::with_cpu(NOISE_CLIP, [u, eps, &grad], |inputs| match op::float_dtype(
            NOISE_CLIP,
            &inputs.map(|(s, _)| s),
        )? {
            Float::F32 => self.backward::<f32>(inputs, u),
            Float::F64 => self.backward::<f64>(inputs, u),
        })?;
        Ok((Some(du), None))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};

    use crate::test_support::{assert_central_differences, values};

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
            let label = format!("input {which}");
            assert_central_differences(&label, &analytic, eps, 1e-8, |i, d| {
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
            });
        }
    }
}
