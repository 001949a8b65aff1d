//! Helpers shared by the crate's unit tests (the integration tests have `tests/common`).

use candle_core::{DType, Device, Tensor};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Uniform};

/// A tensor of `shape` with entries uniform in [−`bound`, `bound`), drawn in f64 then cast to
/// `dtype`.
pub(crate) fn uniform(rng: &mut ChaCha8Rng, shape: &[usize], bound: f64, dtype: DType) -> Tensor {
    let n: usize = shape.iter().product();
    let d = Uniform::new(-bound, bound).expect("a valid range");
    let v: Vec<f64> = (0..n).map(|_| d.sample(rng)).collect();
    Tensor::from_vec(v, shape, &Device::Cpu)
        .and_then(|t| t.to_dtype(dtype))
        .expect("a CPU tensor")
}

/// All entries as f64, flattened.
pub(crate) fn values(t: &Tensor) -> Vec<f64> {
    t.to_dtype(DType::F64)
        .and_then(|t| t.flatten_all())
        .and_then(|t| t.to_vec1())
        .expect("a float tensor")
}

/// max |a − b| / max |b| over the tensor (b's scale floored at 1e−300).
pub(crate) fn max_rel(a: &Tensor, b: &Tensor) -> f64 {
    let (a, b) = (values(a), values(b));
    assert_eq!(a.len(), b.len(), "tensors of different sizes");
    let scale = b.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-300);
    a.iter()
        .zip(&b)
        .fold(0.0, |m, (x, y)| m.max((x - y).abs() / scale))
}

/// Asserts that every entry i of `analytic` matches the central difference
/// (loss(i, +eps) − loss(i, −eps)) / (2 eps), where `loss(i, δ)` is the loss with entry i of the
/// input shifted by δ: |numeric − analytic| < `tol` · (1 + |numeric|). `label` names the input
/// in the failure message.
pub(crate) fn assert_central_differences(
    label: &str,
    analytic: &[f64],
    eps: f64,
    tol: f64,
    mut loss: impl FnMut(usize, f64) -> f64,
) {
    for (i, &a) in analytic.iter().enumerate() {
        let numeric = (loss(i, eps) - loss(i, -eps)) / (2.0 * eps);
        assert!(
            (numeric - a).abs() < tol * (1.0 + numeric.abs()),
            "{label} entry {i}: analytic {a} vs numeric {numeric}"
        );
    }
}
