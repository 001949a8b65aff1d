//! The f32 matmul rate candle 0.11 reaches at the controllers' shapes (B = 128), against the
//! core's measured FMA peak (docs/performance.md).
//!
//! Run on one pinned core: `RAYON_NUM_THREADS=1 taskset -c 0 cargo run --release -p controllers
//! --example matmul_rate`. Takes ~10 s.
//!
//! - Every matmul of one training step of the bilateral w/ CC model, in the three forms the
//!   forward and backward use: y = x Wᵀ (forward), ∂x = g W and ∂W = gᵀ x (backward), with
//!   x (128, in), W (out, in), g (128, out); reported as GFLOP/s (2·m·n·k flops per product).
//! - The peak: a loop of independent 256-bit (AVX2) fused multiply-adds, 12 accumulators, so the
//!   rate is limited by the FMA units only (flops = 2 per lane). The same loop with 512-bit
//!   AVX-512F vectors measured the same rate on this Zen 4 core (117.5 vs 117.6 GFLOP/s; Zen 4
//!   executes 512-bit FMAs on its 256-bit units); it is not built here because the AVX-512
//!   intrinsics need Rust 1.89 and the workspace's MSRV is 1.88.
//!
//! Each figure is the best of 20 timed repeats (the machine is shared: the best repeat is the least
//! disturbed one). Computing the products transposed ((W xᵀ)ᵀ etc.) and copying back was tried
//! and is 2–10× slower at every shape (candle's strided copy dominates).

use std::hint::black_box;
use std::time::Instant;

use candle_core::{Device, Tensor};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Uniform};

const BATCH: usize = 128;
const REPEATS: usize = 20;

fn random(rng: &mut ChaCha8Rng, rows: usize, cols: usize) -> candle_core::Result<Tensor> {
    let d = Uniform::new(-1.0f32, 1.0).expect("valid range");
    let v: Vec<f32> = (0..rows * cols).map(|_| d.sample(rng)).collect();
    Tensor::from_vec(v, (rows, cols), &Device::Cpu)
}

/// Best-of-`REPEATS` GFLOP/s of `f`, which performs `flops` per call, called `calls` times.
fn rate(flops: f64, calls: usize, mut f: impl FnMut() -> candle_core::Result<Tensor>) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..REPEATS {
        let start = Instant::now();
        for _ in 0..calls {
            black_box(f().expect("matmul"));
        }
        best = best.min(start.elapsed().as_secs_f64() / calls as f64);
    }
    flops / best / 1e9
}

/// FMA peak with 256-bit vectors, GFLOP/s (best of `REPEATS`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn fma_peak_avx2(iterations: usize) -> f64 {
    use std::arch::x86_64::*;
    let mut best = f64::INFINITY;
    for _ in 0..REPEATS {
        let a = _mm256_set1_ps(0.999_999);
        let b = _mm256_set1_ps(1e-7);
        // Twelve named accumulators (kept in registers; an array would go through memory).
        let (mut v0, mut v1, mut v2, mut v3) = (
            _mm256_set1_ps(1.0),
            _mm256_set1_ps(1.1),
            _mm256_set1_ps(1.2),
            _mm256_set1_ps(1.3),
        );
        let (mut v4, mut v5, mut v6, mut v7) = (
            _mm256_set1_ps(1.4),
            _mm256_set1_ps(1.5),
            _mm256_set1_ps(1.6),
            _mm256_set1_ps(1.7),
        );
        let (mut v8, mut v9, mut v10, mut v11) = (
            _mm256_set1_ps(1.8),
            _mm256_set1_ps(1.9),
            _mm256_set1_ps(2.0),
            _mm256_set1_ps(2.1),
        );
        let start = Instant::now();
        for _ in 0..iterations {
            v0 = _mm256_fmadd_ps(v0, a, b);
            v1 = _mm256_fmadd_ps(v1, a, b);
            v2 = _mm256_fmadd_ps(v2, a, b);
            v3 = _mm256_fmadd_ps(v3, a, b);
            v4 = _mm256_fmadd_ps(v4, a, b);
            v5 = _mm256_fmadd_ps(v5, a, b);
            v6 = _mm256_fmadd_ps(v6, a, b);
            v7 = _mm256_fmadd_ps(v7, a, b);
            v8 = _mm256_fmadd_ps(v8, a, b);
            v9 = _mm256_fmadd_ps(v9, a, b);
            v10 = _mm256_fmadd_ps(v10, a, b);
            v11 = _mm256_fmadd_ps(v11, a, b);
        }
        best = best.min(start.elapsed().as_secs_f64());
        black_box([v0, v1, v2, v3, v4, v5, v6, v7, v8, v9, v10, v11]);
    }
    (iterations * 12 * 8 * 2) as f64 / best / 1e9
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    println!(
        "RAYON_NUM_THREADS={}",
        std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "unset".into())
    );
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("fma") {
            // SAFETY: the CPU has AVX2 and FMA (checked).
            let p = unsafe { fma_peak_avx2(1_000_000) };
            println!("FMA peak, 256-bit: {p:.1} GFLOP/s");
        }
    }
    // (name, in, out) of every projection of one bilateral w/ CC step (per hemisphere).
    let shapes = [
        ("GRU input  [x; c] W_ihᵀ", 98, 192),
        ("GRU recur. h W_hhᵀ     ", 64, 192),
        ("channel    h W_RLᵀ     ", 64, 64),
        ("readout    h W_Lᵀ      ", 64, 12),
        ("monolithic x W_ihᵀ     ", 34, 384),
        ("monolithic h W_hhᵀ     ", 128, 384),
    ];
    println!("matmul rates at B = {BATCH}, f32, GFLOP/s (best of {REPEATS}):");
    println!("  projection                 in  out  forward xWᵀ  backward gW  backward gᵀx");
    for (name, input, out) in shapes {
        let x = random(&mut rng, BATCH, input)?;
        let w = random(&mut rng, out, input)?;
        let g = random(&mut rng, BATCH, out)?;
        let flops = 2.0 * (BATCH * input * out) as f64;
        let calls = (2e8 / flops).ceil() as usize;
        let fwd = rate(flops, calls, || x.matmul(&w.t()?));
        let dx = rate(flops, calls, || g.matmul(&w));
        let dw = rate(flops, calls, || g.t()?.matmul(&x));
        println!("  {name} {input:4} {out:4} {fwd:12.1} {dx:12.1} {dw:13.1}");
    }
    Ok(())
}
