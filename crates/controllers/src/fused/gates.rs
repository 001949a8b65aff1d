//! The element-wise part of a GRU step (PyTorch `GRUCell` equations) and its hand-written
//! backward, as loops over rows for the fused step op (`gru.rs`).
//!
//! Inputs: the products x W_ihᵀ and h W_hhᵀ (B, 3H) without their biases, the biases b_ih and
//! b_hh (3H), all gate-stacked (r, z, n), and h (B, H). The forward adds each bias to its product
//! first, gi = x W_ihᵀ + b_ih and gh = h W_hhᵀ + b_hh (the rounding of a product accumulated onto
//! its bias row, so the values are those of the composed ops), then, output h' (B, H):
//!
//! ```text
//! r = σ(gi_r + gh_r),  z = σ(gi_z + gh_z),  n = tanh(gi_n + r ⊙ gh_n),  h' = n + z ⊙ (h − n)
//! ```
//!
//! Backward, with g = ∂L/∂h', from r, z, n and gh_n saved by the forward (no σ or tanh
//! recomputed):
//!
//! ```text
//! ∂n = g (1 − z),  ∂z = g (h − n),  ∂h = g z
//! ∂a_n = ∂n (1 − n²),  ∂a_r = ∂a_n gh_n r (1 − r),  ∂a_z = ∂z z (1 − z)
//! ∂gi = [∂a_r, ∂a_z, ∂a_n],  ∂gh = [∂a_r, ∂a_z, ∂a_n r]
//! ```
//!
//! One pass over memory instead of ~12 candle ops (each allocating and each with its own
//! backward). The composed-op paths ([`crate::GruCell::step_composed`],
//! [`crate::GruCell::step_reference`]) stay beside it and the tests assert they agree in values
//! and gradients. F32 and F64 only.

/// The floating-point operations the kernel needs, for f32 and f64.
pub(crate) trait GateFloat:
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

/// Per row, the gate values the backward needs, 4H wide: [r, z, n, gh_n].
pub(crate) const SAVED_PER_UNIT: usize = 4;

/// The two projections of one step without their biases, x W_ihᵀ and h W_hhᵀ (B, 3H) each: the
/// scratch the GRU op's products are written into, reused from step to step. The forward adds the
/// biases into them in place.
pub(crate) struct Products<'a, T> {
    pub(crate) input: &'a mut [T],
    pub(crate) recurrent: &'a mut [T],
}

/// h' for every row, and the gate values [r, z, n, gh_n] per row for the backward (so it
/// recomputes no σ or tanh) written into `saved` (B, 4H; every entry overwritten, so any
/// contents will do), from the bias-free products (biased in place: gi, gh), the biases b_ih,
/// b_hh (3H) and h; see the module docs. Loops run over contiguous slices of equal length so that
/// they vectorise.
///
/// The products arrive as two slice arguments (not inside a struct) so that LLVM knows they alias
/// nothing else and vectorises the gate loops (behind a struct the σ loop ran scalar, 3× slower).
#[inline(always)]
fn forward<T: GateFloat>(
    gi_all: &mut [T],
    gh_all: &mut [T],
    [b_ih, b_hh]: [&[T]; 2],
    h: &[T],
    hs: usize,
    saved: &mut [T],
) -> Vec<T> {
    assert_eq!(saved.len(), SAVED_PER_UNIT * h.len(), "saved gate buffer");
    let mut out = vec![T::ZERO; h.len()];
    for (((gi, gh), h), (out, saved)) in gi_all
        .chunks_exact_mut(3 * hs)
        .zip(gh_all.chunks_exact_mut(3 * hs))
        .zip(h.chunks_exact(hs))
        .zip(
            out.chunks_exact_mut(hs)
                .zip(saved.chunks_exact_mut(SAVED_PER_UNIT * hs)),
        )
    {
        for (g, &b) in gi.iter_mut().zip(b_ih) {
            *g += b;
        }
        for (g, &b) in gh.iter_mut().zip(b_hh) {
            *g += b;
        }
        let (gi_rz, gi_n) = gi.split_at(2 * hs);
        let (gh_rz, gh_n) = gh.split_at(2 * hs);
        let (rz, n_ghn) = saved.split_at_mut(2 * hs);
        let (n, saved_gh_n) = n_ghn.split_at_mut(hs);
        for ((g, &a), &b) in rz.iter_mut().zip(gi_rz).zip(gh_rz) {
            *g = (a + b).sigmoid();
        }
        let (r, z) = rz.split_at(hs);
        for (((n, &a), &rj), &b) in n.iter_mut().zip(gi_n).zip(r).zip(gh_n) {
            *n = (a + rj * b).tanh();
        }
        for (((o, &hj), &zj), &nj) in out.iter_mut().zip(h).zip(z).zip(n.iter()) {
            *o = nj + zj * (hj - nj);
        }
        saved_gh_n.copy_from_slice(gh_n);
    }
    out
}

/// Returns ∂h (B, H) and writes ∂gi and ∂gh (B, 3H each, row-major; every entry overwritten, so
/// any contents will do) from the forward's saved [r, z, n, gh_n] rows, h and g = ∂L/∂h'.
#[inline(always)]
fn backward<T: GateFloat>(
    saved: &[T],
    h: &[T],
    g: &[T],
    hs: usize,
    dgi: &mut [T],
    dgh: &mut [T],
) -> Vec<T> {
    assert!(
        dgi.len() == 3 * h.len() && dgh.len() == 3 * h.len(),
        "gate gradient buffers"
    );
    let mut dh = vec![T::ZERO; h.len()];
    let rows = saved
        .chunks_exact(SAVED_PER_UNIT * hs)
        .zip(h.chunks_exact(hs).zip(g.chunks_exact(hs)))
        .zip(
            dgi.chunks_exact_mut(3 * hs)
                .zip(dgh.chunks_exact_mut(3 * hs)),
        )
        .zip(dh.chunks_exact_mut(hs));
    for (((saved, (h, g)), (dgi, dgh)), dh) in rows {
        let (r, rest) = saved.split_at(hs);
        let (z, rest) = rest.split_at(hs);
        let (n, gh_n) = rest.split_at(hs);
        let (dgi_r, dgi_zn) = dgi.split_at_mut(hs);
        let (dgi_z, dgi_n) = dgi_zn.split_at_mut(hs);
        let (dgh_r, dgh_zn) = dgh.split_at_mut(hs);
        let (dgh_z, dgh_n) = dgh_zn.split_at_mut(hs);
        // One output per loop, so that each loop vectorises (LLVM gives up on loops writing
        // several slices it cannot prove disjoint).
        for ((d, &gj), &zj) in dh.iter_mut().zip(g).zip(z) {
            *d = gj * zj;
        }
        // ∂a_n = g (1 − z)(1 − n²)
        for (((d, &gj), &zj), &nj) in dgi_n.iter_mut().zip(g).zip(z).zip(n) {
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
        for ((((d, &gj), &hj), &nj), &zj) in dgi_z.iter_mut().zip(g).zip(h).zip(n).zip(z) {
            *d = gj * (hj - nj) * zj * (T::ONE - zj);
        }
        dgh_r.copy_from_slice(dgi_r);
        dgh_z.copy_from_slice(dgi_z);
    }
    dh
}

/// [`forward`] of the two products, compiled as [`simd_forward`] is.
pub(crate) fn forward_dispatch<T: GateFloat>(
    products: Products<'_, T>,
    biases: [&[T]; 2],
    h: &[T],
    hs: usize,
    saved: &mut [T],
) -> Vec<T> {
    let Products { input, recurrent } = products;
    simd_forward(input, recurrent, biases, h, hs, saved)
}

fused::simd_dispatch!(
    /// [`forward`], compiled for the widest of AVX-512F and AVX2 (+ FMA) the CPU has (identical
    /// results: no FMA contraction, element-wise IEEE operations do not depend on the vector
    /// width). The products stay two slice arguments: inside a struct LLVM could no longer prove
    /// them disjoint from the outputs and ran the σ/tanh loops scalar.
    fn simd_forward<T: GateFloat>(
        gi: &mut [T],
        gh: &mut [T],
        biases: [&[T]; 2],
        h: &[T],
        hs: usize,
        saved: &mut [T],
    ) -> Vec<T> => forward
);

fused::simd_dispatch!(
    /// [`backward`], compiled as [`simd_forward`] is.
    pub(crate) fn backward_dispatch<T: GateFloat>(
        saved: &[T],
        h: &[T],
        g: &[T],
        hs: usize,
        dgi: &mut [T],
        dgh: &mut [T],
    ) -> Vec<T> => backward
);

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
    /// portable one, and the forward overwrites every entry of its saved-gate buffer whatever it
    /// held before (NaN in one, zeros in the other).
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
        let b_ih: Vec<f32> = (0..3 * hs).map(|i| val(i, 3.1)).collect();
        let b_hh: Vec<f32> = (0..3 * hs).map(|i| val(i, 4.3)).collect();
        let biases = [b_ih.as_slice(), b_hh.as_slice()];
        let (mut gi_d, mut gh_d) = (gi.clone(), gh.clone());
        let (mut gi_p, mut gh_p) = (gi.clone(), gh.clone());
        let products = |input, recurrent| Products { input, recurrent };
        let mut saved_d = vec![f32::NAN; SAVED_PER_UNIT * batch * hs];
        let mut saved_p = vec![0.0; SAVED_PER_UNIT * batch * hs];
        let out_d = forward_dispatch(products(&mut gi_d, &mut gh_d), biases, &h, hs, &mut saved_d);
        let out_p = forward(&mut gi_p, &mut gh_p, biases, &h, hs, &mut saved_p);
        assert!(same(&out_d, &out_p) && same(&saved_d, &saved_p));
        let (mut dgi_d, mut dgh_d) = (
            vec![f32::NAN; 3 * batch * hs],
            vec![f32::NAN; 3 * batch * hs],
        );
        let (mut dgi_p, mut dgh_p) = (vec![0.0; 3 * batch * hs], vec![0.0; 3 * batch * hs]);
        let dh_d = backward_dispatch(&saved_d, &h, &g, hs, &mut dgi_d, &mut dgh_d);
        let dh_p = backward(&saved_p, &h, &g, hs, &mut dgi_p, &mut dgh_p);
        assert!(same(&dh_d, &dh_p) && same(&dgi_d, &dgi_p) && same(&dgh_d, &dgh_p));
    }
}
