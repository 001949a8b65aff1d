//! A fused CPU kernel for the element-wise part of a GRU step (PyTorch `GRUCell` equations),
//! as a candle [`CustomOp3`] with a hand-written backward.
//!
//! Inputs: the input projection gi = x W_ihᵀ + b_ih (B, 3H), the recurrent projection
//! gh = h W_hhᵀ + b_hh (B, 3H), both gate-stacked (r, z, n), and h (B, H). Output h' (B, H):
//!
//! ```text
//! r = σ(gi_r + gh_r),  z = σ(gi_z + gh_z),  n = tanh(gi_n + r ⊙ gh_n),  h' = n + z ⊙ (h − n)
//! ```
//!
//! Backward, with g = ∂L/∂h' (r, z, n recomputed from the saved inputs):
//!
//! ```text
//! ∂n = g (1 − z),  ∂z = g (h − n),  ∂h = g z
//! ∂a_n = ∂n (1 − n²),  ∂a_r = ∂a_n gh_n r (1 − r),  ∂a_z = ∂z z (1 − z)
//! ∂gi = [∂a_r, ∂a_z, ∂a_n],  ∂gh = [∂a_r, ∂a_z, ∂a_n r]
//! ```
//!
//! One pass over memory instead of ~12 candle ops (each allocating and each with its own
//! backward). The composed-op path ([`crate::GruCell::step_composed`]) stays beside it and the
//! tests assert both agree in values and gradients. F32 and F64 only, CPU only.

use candle_core::backend::BackendStorage;
use candle_core::{CpuStorage, CustomOp3, DType, Layout, Shape, Storage, Tensor};

/// The floating-point operations the kernel needs, for f32 and f64.
trait GateFloat:
    Copy
    + std::ops::Add<Output = Self>
    + std::ops::Sub<Output = Self>
    + std::ops::Mul<Output = Self>
    + std::ops::Div<Output = Self>
    + candle_core::WithDType
{
    const ONE: Self;
    const ZERO: Self;
    /// e^x (f32: [`exp_f32`]; f64: `f64::exp`).
    fn exp(self) -> Self;
    /// σ(x) = 1 / (1 + e^(−x)).
    #[inline(always)]
    fn sigmoid(self) -> Self {
        Self::ONE / (Self::ONE + (Self::ZERO - self).exp())
    }
    /// tanh(x) = 1 − 2 / (e^(2x) + 1) (libm's tanh is ~5× slower than exp).
    #[inline(always)]
    fn tanh(self) -> Self {
        Self::ONE - (Self::ONE + Self::ONE) / ((self + self).exp() + Self::ONE)
    }
}

impl GateFloat for f32 {
    const ONE: Self = 1.0;
    const ZERO: Self = 0.0;
    #[inline(always)]
    fn exp(self) -> Self {
        exp_f32(self)
    }
}

impl GateFloat for f64 {
    const ONE: Self = 1.0;
    const ZERO: Self = 0.0;
    #[inline(always)]
    fn exp(self) -> Self {
        f64::exp(self)
    }
}

/// e^x for f32 without a libm call, so that loops over it vectorise: Cephes' `expf`
/// (range reduction x = k ln 2 + r, |r| ≤ ln 2 / 2, degree-6 polynomial, 2^k built from the
/// exponent bits). Inputs are clamped to [−87, 88] (the normal range of f32). Relative error
/// ≤ 2e-7 against `f64::exp` (tested).
#[inline(always)]
pub(crate) fn exp_f32(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    // ln 2 split in a part exact in f32 and a correction (Cephes C1, C2).
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    // 1.5 · 2^23: adding and subtracting it rounds to the nearest integer.
    const ROUND: f32 = 12_582_912.0;
    let x = x.clamp(-87.0, 88.0);
    // kr's low mantissa bits hold k = round(x log2 e) (|k| ≤ 126), so 2^k can be assembled with
    // integer ops only (a float-to-int cast would not vectorise).
    let kr = x * LOG2E + ROUND;
    let k = kr - ROUND;
    let r = x - k * LN2_HI - k * LN2_LO;
    let p = 1.987_569_1e-4_f32;
    let p = p * r + 1.398_199_9e-3;
    let p = p * r + 8.333_452e-3;
    let p = p * r + 4.166_579_6e-2;
    let p = p * r + 0.166_666_65;
    let p = p * r + 0.5;
    let p = p * r * r + r + 1.0;
    let k_bits = kr.to_bits().wrapping_sub(ROUND.to_bits());
    let scale = f32::from_bits(k_bits.wrapping_add(127) << 23);
    p * scale
}

/// h' for every row; see the module docs. Loops run over contiguous slices of equal length so
/// that they vectorise.
#[inline(always)]
fn forward<T: GateFloat>(gi: &[T], gh: &[T], h: &[T], hs: usize) -> Vec<T> {
    let mut out = vec![T::ZERO; h.len()];
    let mut rz = vec![T::ZERO; 2 * hs];
    for (((gi, gh), h), out) in gi
        .chunks_exact(3 * hs)
        .zip(gh.chunks_exact(3 * hs))
        .zip(h.chunks_exact(hs))
        .zip(out.chunks_exact_mut(hs))
    {
        let (gi_rz, gi_n) = gi.split_at(2 * hs);
        let (gh_rz, gh_n) = gh.split_at(2 * hs);
        for ((g, &a), &b) in rz.iter_mut().zip(gi_rz).zip(gh_rz) {
            *g = (a + b).sigmoid();
        }
        let (r, z) = rz.split_at(hs);
        for (((((o, &hj), &r), &z), &a), &b) in
            out.iter_mut().zip(h).zip(r).zip(z).zip(gi_n).zip(gh_n)
        {
            let n = (a + r * b).tanh();
            *o = n + z * (hj - n);
        }
    }
    out
}

/// Returns (∂gi, ∂gh, ∂h), row-major (B, 3H), (B, 3H), (B, H).
#[inline(always)]
fn backward<T: GateFloat>(gi: &[T], gh: &[T], h: &[T], g: &[T], hs: usize) -> [Vec<T>; 3] {
    let mut dgi = vec![T::ZERO; gi.len()];
    let mut dgh = vec![T::ZERO; gh.len()];
    let mut dh = vec![T::ZERO; h.len()];
    let mut rz = vec![T::ZERO; 2 * hs];
    let mut n = vec![T::ZERO; hs];
    let rows = gi
        .chunks_exact(3 * hs)
        .zip(gh.chunks_exact(3 * hs))
        .zip(h.chunks_exact(hs).zip(g.chunks_exact(hs)))
        .zip(
            dgi.chunks_exact_mut(3 * hs)
                .zip(dgh.chunks_exact_mut(3 * hs)),
        )
        .zip(dh.chunks_exact_mut(hs));
    for ((((gi, gh), (h, g)), (dgi, dgh)), dh) in rows {
        let (gi_rz, gi_n) = gi.split_at(2 * hs);
        let (gh_rz, gh_n) = gh.split_at(2 * hs);
        for ((s, &a), &c) in rz.iter_mut().zip(gi_rz).zip(gh_rz) {
            *s = (a + c).sigmoid();
        }
        let (r, z) = rz.split_at(hs);
        let (dgi_r, dgi_zn) = dgi.split_at_mut(hs);
        let (dgi_z, dgi_n) = dgi_zn.split_at_mut(hs);
        let (dgh_r, dgh_zn) = dgh.split_at_mut(hs);
        let (dgh_z, dgh_n) = dgh_zn.split_at_mut(hs);
        // One output per loop, so that each loop vectorises (LLVM gives up on loops writing
        // several slices it cannot prove disjoint).
        for (((n, &a), &rj), &b) in n.iter_mut().zip(gi_n).zip(r).zip(gh_n) {
            *n = (a + rj * b).tanh();
        }
        for ((d, &gj), &zj) in dh.iter_mut().zip(g).zip(z) {
            *d = gj * zj;
        }
        // ∂a_n = g (1 − z)(1 − n²)
        for (((d, &gj), &zj), &nj) in dgi_n.iter_mut().zip(g).zip(z).zip(n.iter()) {
            *d = gj * (T::ONE - zj) * (T::ONE - nj * nj);
        }
        // ∂gh_n = ∂a_n r
        for ((d, &da), &rj) in dgh_n.iter_mut().zip(dgi_n.iter()).zip(r) {
            *d = da * rj;
        }
        // ∂a_r = ∂a_n gh_n r (1 − r)
        for (((d, &da), &b), &rj) in dgi_r.iter_mut().zip(dgi_n.iter()).zip(gh_n).zip(r) {
            *d = da * b * rj * (T::ONE - rj);
        }
        // ∂a_z = g (h − n) z (1 − z)
        for ((((d, &gj), &hj), &nj), &zj) in dgi_z.iter_mut().zip(g).zip(h).zip(n.iter()).zip(z) {
            *d = gj * (hj - nj) * zj * (T::ONE - zj);
        }
        dgh_r.copy_from_slice(dgi_r);
        dgh_z.copy_from_slice(dgi_z);
    }
    [dgi, dgh, dh]
}

/// [`forward`] compiled for AVX2 when the CPU has it (identical results: no FMA contraction,
/// element-wise IEEE operations do not depend on the vector width).
fn forward_dispatch<T: GateFloat>(gi: &[T], gh: &[T], h: &[T], hs: usize) -> Vec<T> {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2, checked just above.
        return unsafe { forward_avx2(gi, gh, h, hs) };
    }
    forward(gi, gh, h, hs)
}

/// [`backward`] compiled for AVX2 when the CPU has it (identical results).
fn backward_dispatch<T: GateFloat>(gi: &[T], gh: &[T], h: &[T], g: &[T], hs: usize) -> [Vec<T>; 3] {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2, checked just above.
        return unsafe { backward_avx2(gi, gh, h, g, hs) };
    }
    backward(gi, gh, h, g, hs)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn forward_avx2<T: GateFloat>(gi: &[T], gh: &[T], h: &[T], hs: usize) -> Vec<T> {
    forward(gi, gh, h, hs)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn backward_avx2<T: GateFloat>(
    gi: &[T],
    gh: &[T],
    h: &[T],
    g: &[T],
    hs: usize,
) -> [Vec<T>; 3] {
    backward(gi, gh, h, g, hs)
}

fn contiguous<'a, T: GateFloat>(s: &'a CpuStorage, l: &Layout) -> candle_core::Result<&'a [T]> {
    match l.contiguous_offsets() {
        Some((start, end)) => Ok(&s.as_slice::<T>()?[start..end]),
        None => Err(candle_core::Error::RequiresContiguous { op: "gru-gates" }.bt()),
    }
}

/// The fused GRU gate op: (gi (B, 3H), gh (B, 3H), h (B, H)) → h' (B, H).
#[derive(Debug, Clone, Copy)]
pub(crate) struct GruGates {
    pub hidden: usize,
}

impl GruGates {
    fn check(&self, l1: &Layout, l2: &Layout, l3: &Layout) -> candle_core::Result<usize> {
        let hs = self.hidden;
        let (b, h3) = l1.shape().dims2()?;
        let ok =
            h3 == 3 * hs && l2.shape().dims2()? == (b, 3 * hs) && l3.shape().dims2()? == (b, hs);
        if !ok {
            return Err(candle_core::Error::Msg(format!(
                "gru-gates: expected gi ({b}, {}), gh ({b}, {}), h ({b}, {hs}), got {:?}, {:?}, {:?}",
                3 * hs,
                3 * hs,
                l1.dims(),
                l2.dims(),
                l3.dims()
            )));
        }
        Ok(b)
    }
}

impl CustomOp3 for GruGates {
    fn name(&self) -> &'static str {
        "gru-gates"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let b = self.check(l1, l2, l3)?;
        let hs = self.hidden;
        let out = match (s1, s2, s3) {
            (CpuStorage::F32(_), CpuStorage::F32(_), CpuStorage::F32(_)) => {
                CpuStorage::F32(forward_dispatch::<f32>(
                    contiguous(s1, l1)?,
                    contiguous(s2, l2)?,
                    contiguous(s3, l3)?,
                    hs,
                ))
            }
            (CpuStorage::F64(_), CpuStorage::F64(_), CpuStorage::F64(_)) => {
                CpuStorage::F64(forward_dispatch::<f64>(
                    contiguous(s1, l1)?,
                    contiguous(s2, l2)?,
                    contiguous(s3, l3)?,
                    hs,
                ))
            }
            _ => {
                return Err(candle_core::Error::Msg(format!(
                    "gru-gates: F32 or F64 inputs of one dtype required, got {:?}, {:?}, {:?}",
                    s1.dtype(),
                    s2.dtype(),
                    s3.dtype()
                )))
            }
        };
        Ok((out, Shape::from((b, hs))))
    }

    fn bwd(
        &self,
        gi: &Tensor,
        gh: &Tensor,
        h: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let hs = self.hidden;
        let (b, _) = h.dims2()?;
        let dev = h.device();
        // Read the four inputs in place (no host copies); all are contiguous op outputs, and
        // `contiguous` is a no-op for them.
        let (gi, gh, h, grad) = (
            gi.contiguous()?,
            gh.contiguous()?,
            h.contiguous()?,
            grad.contiguous()?,
        );
        let guards = [&gi, &gh, &h, &grad].map(|t| t.storage_and_layout());
        let cpu = |i: usize| -> candle_core::Result<(&CpuStorage, &Layout)> {
            match &*guards[i].0 {
                Storage::Cpu(s) => Ok((s, guards[i].1)),
                _ => Err(candle_core::Error::Msg(
                    "gru-gates backward: CPU tensors required".to_string(),
                )
                .bt()),
            }
        };
        let [(s1, l1), (s2, l2), (s3, l3), (s4, l4)] = [cpu(0)?, cpu(1)?, cpu(2)?, cpu(3)?];
        fn run<T: GateFloat>(
            ins: [(&CpuStorage, &Layout); 4],
            hs: usize,
            dev: &candle_core::Device,
        ) -> candle_core::Result<[Tensor; 3]> {
            let [a, b, c, d] = ins.map(|(s, l)| contiguous::<T>(s, l));
            let out = backward_dispatch::<T>(a?, b?, c?, d?, hs);
            let [x, y, z] = out.map(|v| {
                let n = v.len();
                Tensor::from_vec(v, n, dev)
            });
            Ok([x?, y?, z?])
        }
        let ins = [(s1, l1), (s2, l2), (s3, l3), (s4, l4)];
        let [dgi, dgh, dh] = match h.dtype() {
            DType::F32 => run::<f32>(ins, hs, dev)?,
            DType::F64 => run::<f64>(ins, hs, dev)?,
            other => {
                return Err(candle_core::Error::Msg(format!(
                    "gru-gates backward: unsupported dtype {other:?}"
                )))
            }
        };
        Ok((
            Some(dgi.reshape((b, 3 * hs))?),
            Some(dgh.reshape((b, 3 * hs))?),
            Some(dh.reshape((b, hs))?),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_exp_matches_f64_exp() {
        let mut worst = 0.0f64;
        let n = 200_000;
        for i in 0..=n {
            let x = -87.0 + 175.0 * i as f64 / n as f64;
            let got = exp_f32(x as f32) as f64;
            let want = (x as f32 as f64).exp();
            worst = worst.max((got / want - 1.0).abs());
        }
        assert!(worst < 2e-7, "max relative error {worst}");
        assert_eq!(exp_f32(0.0), 1.0);
        assert!(exp_f32(-1000.0) > 0.0 && exp_f32(1000.0).is_finite());
    }

    /// The AVX2 build of the kernel (if the CPU has it) gives bit-identical results to the
    /// portable one.
    #[test]
    fn dispatched_kernel_is_bit_identical_to_the_portable_one() {
        let hs = 7;
        let batch = 5;
        let val = |i: usize, s: f32| (i as f32 * 0.37 + s).sin() * 3.0;
        let gi: Vec<f32> = (0..batch * 3 * hs).map(|i| val(i, 0.1)).collect();
        let gh: Vec<f32> = (0..batch * 3 * hs).map(|i| val(i, 0.7)).collect();
        let h: Vec<f32> = (0..batch * hs).map(|i| val(i, 1.3) / 3.0).collect();
        let g: Vec<f32> = (0..batch * hs).map(|i| val(i, 2.1)).collect();
        let same = |a: &[f32], b: &[f32]| a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits());
        assert!(same(
            &forward_dispatch(&gi, &gh, &h, hs),
            &forward(&gi, &gh, &h, hs)
        ));
        let a = backward_dispatch(&gi, &gh, &h, &g, hs);
        let b = backward(&gi, &gh, &h, &g, hs);
        for (x, y) in a.iter().zip(&b) {
            assert!(same(x, y));
        }
    }
}
