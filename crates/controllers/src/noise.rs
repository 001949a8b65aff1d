//! Signal-dependent motor noise (docs/protocol.md §2): ũ_i = clip(u_i (1 + k ε_i), 0, 1),
//! ε ~ N(0, 1) i.i.d., applied after the sigmoid in training and evaluation; ũ drives the plant.
//!
//! The draws are separate from their use so that evaluation can reuse the same ε across lesions
//! and conditions (common random numbers): [`draw_motor_noise`] consumes the generator for one
//! step's (B, 12) matrix in row-major (trial, muscle) order, i.e. trial 0's 12 muscles first
//! ([left arm 6, right arm 6]), then trial 1's, and so on; each value is one
//! `StandardNormal` f64 sample, cast to the model's dtype. The number of draws does not depend
//! on k, the model or the lesion.

use candle_core::{DType, Device, Tensor};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::error::{Error, Result};
use crate::fused::pointwise::noise_clip;
use crate::spec::COMMANDS;

/// One step's ε: `batch · 12` standard-normal values, row-major (trial, muscle).
pub fn draw_motor_noise_values(rng: &mut ChaCha8Rng, batch: usize) -> Vec<f64> {
    (0..batch * COMMANDS)
        .map(|_| StandardNormal.sample(&mut *rng))
        .collect()
}

/// One step's ε as a (batch, 12) tensor of `dtype` (draw order as
/// [`draw_motor_noise_values`]).
///
/// # Errors
/// candle errors from tensor creation.
pub fn draw_motor_noise(
    rng: &mut ChaCha8Rng,
    batch: usize,
    device: &Device,
    dtype: DType,
) -> Result<Tensor> {
    let v = draw_motor_noise_values(rng, batch);
    Ok(Tensor::from_vec(v, (batch, COMMANDS), device)?.to_dtype(dtype)?)
}

/// ũ = clip(u ⊙ (1 + k ε), 0, 1): `u` and `eps` (B, 12) of the same shape and dtype, k ≥ 0 the
/// noise scale (dimensionless). k = 0 returns `u` itself (bit-identical, same graph node).
/// Gradients flow to `u` where the clip is inactive (half of it at an exact tie with a bound, as
/// candle's clamp). On the CPU this is one fused op (`fused/pointwise.rs`) with the same values,
/// bit for bit, as [`apply_motor_noise_reference`] and the same gradients.
///
/// # Errors
/// [`Error::OutOfRange`] for a negative or non-finite k; [`Error::Shape`] if the shapes differ.
pub fn apply_motor_noise(u: &Tensor, k: f64, eps: &Tensor) -> Result<Tensor> {
    check_noise_args(u, k, eps)?;
    if k == 0.0 {
        return Ok(u.clone());
    }
    if !u.device().is_cpu() {
        return apply_motor_noise_reference(u, k, eps);
    }
    Ok(noise_clip(&u.contiguous()?, &eps.contiguous()?, k)?)
}

/// [`apply_motor_noise`] as composed candle ops (`affine`, `mul`, `clamp`): the reference the
/// fused op is tested against.
///
/// # Errors
/// As [`apply_motor_noise`].
pub fn apply_motor_noise_reference(u: &Tensor, k: f64, eps: &Tensor) -> Result<Tensor> {
    check_noise_args(u, k, eps)?;
    if k == 0.0 {
        return Ok(u.clone());
    }
    let gain = eps.affine(k, 1.0)?;
    Ok((u * gain)?.clamp(0.0, 1.0)?)
}

fn check_noise_args(u: &Tensor, k: f64, eps: &Tensor) -> Result<()> {
    if !k.is_finite() || k < 0.0 {
        return Err(Error::OutOfRange {
            op: "apply_motor_noise",
            name: "k",
            value: k,
            range: "[0, inf)",
        });
    }
    if u.dims() != eps.dims() {
        return Err(Error::Shape {
            op: "apply_motor_noise eps",
            expected: format!("{:?} (the shape of u)", u.dims()),
            got: eps.dims().to_vec(),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    use crate::test_support::values;

    /// Draws ε (see [`draw_motor_noise`]) and returns (ũ, ε) for u (B, 12).
    fn sample(u: &Tensor, k: f64, rng: &mut ChaCha8Rng) -> (Tensor, Tensor) {
        let eps = draw_motor_noise(rng, u.dim(0).unwrap(), u.device(), u.dtype()).unwrap();
        (apply_motor_noise(u, k, &eps).unwrap(), eps)
    }

    #[test]
    fn zero_k_leaves_u_bit_identical() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let u = Tensor::from_vec(
            (0..24).map(|i| i as f32 / 23.0 + 1e-7).collect::<Vec<_>>(),
            (2, 12),
            &Device::Cpu,
        )
        .unwrap();
        let eps = draw_motor_noise(&mut rng, 2, &Device::Cpu, DType::F32).unwrap();
        let out = apply_motor_noise(&u, 0.0, &eps).unwrap();
        let a: Vec<f32> = u.flatten_all().unwrap().to_vec1().unwrap();
        let b: Vec<f32> = out.flatten_all().unwrap().to_vec1().unwrap();
        assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()));
        assert!(apply_motor_noise(&u, -0.1, &eps).is_err());
        assert!(apply_motor_noise(&u, f64::NAN, &eps).is_err());
        assert!(apply_motor_noise(&u, 0.1, &eps.narrow(1, 0, 6).unwrap()).is_err());
    }

    /// With u = 0.3 and k = 0.1 clipping needs |ε| > 7, so ũ/u − 1 = k ε exactly in distribution;
    /// its std over 153,600 draws must be within 5% of k (the sampling sd is ~0.2%).
    #[test]
    fn noise_std_matches_k_where_no_clipping_occurs() {
        let mut rng = ChaCha8Rng::seed_from_u64(2024);
        let (batch, steps, u0, k) = (128usize, 100usize, 0.3f64, 0.1f64);
        let u = Tensor::full(u0 as f32, (batch, COMMANDS), &Device::Cpu).unwrap();
        let mut ratios = Vec::with_capacity(batch * steps * COMMANDS);
        for _ in 0..steps {
            let (noisy, _) = sample(&u, k, &mut rng);
            ratios.extend(values(&noisy).into_iter().map(|v| v / u0 - 1.0));
        }
        let n = ratios.len() as f64;
        let mean = ratios.iter().sum::<f64>() / n;
        let sd = (ratios.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        println!("k = {k}: std of ũ/u − 1 over {n} draws = {sd:.5} (mean {mean:.2e})");
        assert!((sd / k - 1.0).abs() < 0.05, "sd {sd} vs k {k}");
        assert!(mean.abs() < 0.01 * k, "mean {mean}");
    }

    #[test]
    fn large_noise_stays_in_the_unit_interval_and_clips_both_ends() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let u = Tensor::full(0.5f64, (256, COMMANDS), &Device::Cpu).unwrap();
        let (noisy, eps) = sample(&u, 3.0, &mut rng);
        let v = values(&noisy);
        let e = values(&eps);
        assert!(v.iter().all(|x| (0.0..=1.0).contains(x)));
        // Hand-computed clip for every entry: 0.5 (1 + 3ε) clipped to [0, 1].
        for (got, eps) in v.iter().zip(&e) {
            let expected = (0.5 * (1.0 + 3.0 * eps)).clamp(0.0, 1.0);
            assert!((got - expected).abs() < 1e-15);
        }
        assert!(v.contains(&0.0) && v.contains(&1.0));
    }

    /// The fused op against the composed reference: values bit-identical, gradients equal,
    /// including exact ties with both bounds (y = 0 and y = 1 exactly, where candle's clamp
    /// passes half the gradient), clipped entries and ordinary ones, in f32 and f64.
    #[test]
    fn fused_noise_matches_the_composed_reference_with_ties() {
        use candle_core::Var;
        let mut rng = ChaCha8Rng::seed_from_u64(31);
        for dtype in [DType::F32, DType::F64] {
            let k = 1.0;
            // Entries 0–3 by hand: y = 0.5 · (1 + 1) = 1 (tie at 1), y = 0.5 · (1 − 1) = 0 (tie at
            // 0), y = 0.8 · 1.5 = 1.2 (clipped at 1), y = 0.4 · (1 − 1.5) < 0 (clipped at 0).
            let mut u_vals = vec![0.5, 0.5, 0.8, 0.4];
            let mut e_vals = vec![1.0, -1.0, 0.5, -1.5];
            u_vals.extend((4..24).map(|i| 0.05 + 0.04 * i as f64));
            e_vals.extend(draw_motor_noise_values(&mut rng, 2).into_iter().take(20));
            let u = Var::from_tensor(
                &Tensor::from_vec(u_vals, (2, COMMANDS), &Device::Cpu)
                    .unwrap()
                    .to_dtype(dtype)
                    .unwrap(),
            )
            .unwrap();
            let eps = Tensor::from_vec(e_vals, (2, COMMANDS), &Device::Cpu)
                .unwrap()
                .to_dtype(dtype)
                .unwrap();
            let c = Tensor::arange(1.0f64, 25.0, &Device::Cpu)
                .unwrap()
                .reshape((2, COMMANDS))
                .unwrap()
                .to_dtype(dtype)
                .unwrap();
            let fused = apply_motor_noise(&u, k, &eps).unwrap();
            let reference = apply_motor_noise_reference(&u, k, &eps).unwrap();
            let (a, b) = (values(&fused), values(&reference));
            assert!(
                a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()),
                "{dtype:?}"
            );
            assert_eq!(&a[..4], &[1.0, 0.0, 1.0, 0.0]);
            let gf = (fused * &c).unwrap().sum_all().unwrap().backward().unwrap();
            let gr = (reference * &c)
                .unwrap()
                .sum_all()
                .unwrap()
                .backward()
                .unwrap();
            let (ga, gb) = (values(gf.get(&u).unwrap()), values(gr.get(&u).unwrap()));
            assert_eq!(ga, gb, "{dtype:?}");
            // By hand: tie at 1 → ½ · c · gain = ½ · 1 · 2; tie at 0 → ½ · 2 · 0; clipped → 0.
            assert_eq!(&ga[..4], &[1.0, 0.0, 0.0, 0.0]);
            // The other entries by hand: c · (1 + k ε) inside (0, 1), 0 where clipped.
            let (uv, ev) = (values(&u), values(&eps));
            let mut inside = 0;
            for i in 4..24 {
                let y = uv[i] * (1.0 + k * ev[i]);
                let want = if y > 0.0 && y < 1.0 {
                    inside += 1;
                    (i + 1) as f64 * (1.0 + k * ev[i])
                } else {
                    0.0
                };
                assert!(
                    (ga[i] - want).abs() <= 1e-6 * want.abs(),
                    "{i}: {} vs {want}",
                    ga[i]
                );
            }
            assert!(inside >= 5, "too few unclipped entries ({inside})");
        }
    }

    #[test]
    fn draws_are_row_major_standard_normals() {
        let mut rng = ChaCha8Rng::seed_from_u64(77);
        let mut replay = rng.clone();
        let eps = draw_motor_noise(&mut rng, 3, &Device::Cpu, DType::F64).unwrap();
        let rows: Vec<Vec<f64>> = eps.to_vec2().unwrap();
        for row in &rows {
            for &v in row {
                let expected: f64 = StandardNormal.sample(&mut replay);
                assert_eq!(v.to_bits(), expected.to_bits());
            }
        }
        // Statistics of the raw draws.
        let v = draw_motor_noise_values(&mut rng, 10_000);
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        assert!(
            mean.abs() < 0.01 && (var - 1.0).abs() < 0.02,
            "{mean} {var}"
        );
    }
}
