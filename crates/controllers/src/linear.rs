//! The affine map y = x Wᵀ (+ b) of the readouts and channel maps (the GRU's projections are
//! inside its fused step, `fused/gru.rs`), as one candle custom op (`fused/linear.rs`) with a hand-written backward,
//! and its composed-op reference.
//!
//! Shapes: x (B, in), W (out, in) in PyTorch's `Linear` layout, b (out), y (B, out).
//! Backward, with g = ∂L/∂y (B, out):
//!
//! ```text
//! ∂x = g W        (B, out)·(out, in)
//! ∂W = gᵀ x       (out, B)·(B, in), produced directly in W's (out, in) layout
//! ∂b = 1ᵀ g       (1, B)·(B, out), as a matmul
//! ```
//!
//! Why: the composed form the models used before, `x.matmul(&w.t()) + ones.matmul(&b)` (still
//! in [`crate::GruCell::step_composed`]), costs per call five graph nodes (transpose, matmul,
//! unsqueeze, bias matmul, add) and, in the backward, a transposed (in, out) weight gradient that
//! candle adds into W's (out, in) gradient with a strided scalar loop, once per step and weight
//! (200 steps per task batch). Here it is one node whose weight gradient is contiguous in W's
//! layout, so the accumulation over steps is a vectorised add; gradients are only computed for
//! inputs that are tracked (a detached hidden state at a truncation boundary gets none, a
//! parameter always does). Inside [`crate::backward`] the weight and bias gradients are not
//! formed per call: the pair (g, x) goes to the deferred tape, which accumulates gᵀ x into one
//! buffer per weight in place (`fused/deferred.rs`). [`linear_reference`] is the plainest composed form
//! (`x.matmul(&w.t())`, `broadcast_add`), the one the tests compare against.
//!
//! CPU, F32/F64 only; on another device [`linear`] falls back to the composed ops. The tests
//! assert that both agree in values and gradients and check the gradients against central finite
//! differences.

use candle_core::Tensor;

use crate::error::Result;
use crate::fused::linear as fused_linear;

/// y = x Wᵀ (+ b): x (B, in), W (out, in), b (out) → y (B, out). Fused custom op on the CPU
/// (see the module docs), composed ops elsewhere.
///
/// # Errors
/// candle errors naming `linear` and the shapes for mismatched inputs.
pub(crate) fn linear(x: &Tensor, w: &Tensor, b: Option<&Tensor>) -> Result<Tensor> {
    if !x.device().is_cpu() {
        return linear_reference(x, w, b);
    }
    Ok(fused_linear::apply(x, w, b)?)
}

/// The composed reference of [`linear`]: `x.matmul(&w.t())`, plus `b` with `broadcast_add`.
///
/// # Errors
/// candle errors for mismatched shapes.
pub(crate) fn linear_reference(x: &Tensor, w: &Tensor, b: Option<&Tensor>) -> Result<Tensor> {
    let y = x.matmul(&w.t()?)?;
    Ok(match b {
        None => y,
        Some(b) => y.broadcast_add(b)?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device, Var};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    use crate::test_support::{assert_central_differences, max_rel, uniform, values};

    fn random(rng: &mut ChaCha8Rng, shape: &[usize], dtype: DType) -> Tensor {
        uniform(rng, shape, 1.5, dtype)
    }

    /// Loss Σ c ⊙ tanh(y) (non-linear, so the gradient of y differs from c).
    fn loss(y: &Tensor, c: &Tensor) -> Tensor {
        (y.tanh().unwrap() * c).unwrap().sum_all().unwrap()
    }

    /// Fused and composed paths agree in values and in every gradient (x, W, b), with and
    /// without bias, in f64 (1e-12 relative to the largest entry) and f32 (1e-5).
    #[test]
    fn fused_and_reference_agree_in_values_and_gradients() {
        for (dtype, tol) in [(DType::F64, 1e-12), (DType::F32, 1e-5)] {
            let mut rng = ChaCha8Rng::seed_from_u64(3);
            let x = Var::from_tensor(&random(&mut rng, &[7, 5], dtype)).unwrap();
            let w = Var::from_tensor(&random(&mut rng, &[9, 5], dtype)).unwrap();
            let b = Var::from_tensor(&random(&mut rng, &[9], dtype)).unwrap();
            let c = random(&mut rng, &[7, 9], dtype);
            for bias in [None, Some(b.as_tensor())] {
                let yf = linear(&x, &w, bias).unwrap();
                let yr = linear_reference(&x, &w, bias).unwrap();
                assert!(max_rel(&yf, &yr) < tol, "{dtype:?} values");
                let gf = loss(&yf, &c).backward().unwrap();
                let gr = loss(&yr, &c).backward().unwrap();
                let mut vars = vec![("x", &x), ("w", &w)];
                if bias.is_some() {
                    vars.push(("b", &b));
                }
                for (name, v) in vars {
                    let e = max_rel(gf.get(v).unwrap(), gr.get(v).unwrap());
                    assert!(e < tol, "{dtype:?} gradient of {name}: {e}");
                }
                if bias.is_none() {
                    assert!(gf.get(&b).is_none());
                }
            }
        }
    }

    /// The fused op's gradients against central differences of the loss, every entry of x, W
    /// and b (f64, step 1e-6).
    #[test]
    fn gradients_match_finite_differences() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let x0 = random(&mut rng, &[3, 4], DType::F64);
        let w0 = random(&mut rng, &[2, 4], DType::F64);
        let b0 = random(&mut rng, &[2], DType::F64);
        let c = random(&mut rng, &[3, 2], DType::F64);
        let (x, w, b) = (
            Var::from_tensor(&x0).unwrap(),
            Var::from_tensor(&w0).unwrap(),
            Var::from_tensor(&b0).unwrap(),
        );
        let grads = loss(&linear(&x, &w, Some(&b)).unwrap(), &c)
            .backward()
            .unwrap();
        let eval = |x: &Tensor, w: &Tensor, b: &Tensor| -> f64 {
            loss(&linear(x, w, Some(b)).unwrap(), &c)
                .to_scalar::<f64>()
                .unwrap()
        };
        let eps = 1e-6;
        for which in 0..3 {
            let (base, var) = match which {
                0 => (&x0, &x),
                1 => (&w0, &w),
                _ => (&b0, &b),
            };
            let analytic = values(grads.get(var).unwrap());
            let flat = values(base);
            let label = format!("input {which}");
            assert_central_differences(&label, &analytic, eps, 1e-8, |i, d| {
                let mut v = flat.clone();
                v[i] += d;
                let t = Tensor::from_vec(v, base.dims(), &Device::Cpu).unwrap();
                match which {
                    0 => eval(&t, &w0, &b0),
                    1 => eval(&x0, &t, &b0),
                    _ => eval(&x0, &w0, &t),
                }
            });
        }
    }

    /// Strided inputs (a transposed x) give the same values; untracked inputs get no gradient;
    /// mismatched shapes are refused.
    #[test]
    fn strided_untracked_and_bad_inputs() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let xt = random(&mut rng, &[5, 6], DType::F64).t().unwrap(); // (6, 5), strided
        let w = Var::from_tensor(&random(&mut rng, &[3, 5], DType::F64)).unwrap();
        let y = linear(&xt, &w, None).unwrap();
        assert!(max_rel(&y, &linear_reference(&xt, &w, None).unwrap()) < 1e-14);
        let grads = y.sum_all().unwrap().backward().unwrap();
        assert!(
            grads.get(&xt).is_none(),
            "a constant input gets no gradient"
        );
        assert!(grads.get(&w).is_some());
        let bad = random(&mut rng, &[6, 4], DType::F64);
        assert!(linear(&bad, &w, None).is_err());
        let bad_bias = random(&mut rng, &[4], DType::F64);
        assert!(linear(&xt, &w, Some(&bad_bias)).is_err());
    }
}
