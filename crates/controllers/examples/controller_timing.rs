//! Times 100 controller steps forward + backward at B = 128 in f32 for each model (the shape
//! of half a training update: docs/protocol.md §3 runs 200 steps per update), with the recurrent
//! state detached every 10 steps as in training and a loss of mean u² (the energy term).
//!
//! Run on one thread for comparable numbers:
//! `RAYON_NUM_THREADS=1 cargo run --release --example controller_timing`
//! Takes a few seconds. Besides wall time it reports the thread's on-CPU time from
//! `/proc/thread-self/schedstat` (Linux), which is less disturbed by other processes on a shared
//! machine.

use std::time::Instant;

use candle_core::{DType, Device, Tensor};
use controllers::{build, Lesion, ModelSpec, SENSORY_INPUTS};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Uniform};

const BATCH: usize = 128;
const STEPS: usize = 100;
const TRUNCATE_EVERY: usize = 10;
const REPEATS: usize = 7;

/// Nanoseconds this thread has spent on a CPU (Linux `schedstat`), if available.
fn thread_cpu_ns() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    s.split_whitespace().next()?.parse().ok()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let device = Device::Cpu;
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let dist = Uniform::new(-1.0f32, 1.0)?;
    let xs: Vec<Tensor> = (0..STEPS)
        .map(|_| {
            let v: Vec<f32> = (0..BATCH * SENSORY_INPUTS)
                .map(|_| dist.sample(&mut rng))
                .collect();
            Tensor::from_vec(v, (BATCH, SENSORY_INPUTS), &device)
        })
        .collect::<candle_core::Result<_>>()?;
    for spec in [
        ModelSpec::Monolithic,
        ModelSpec::Bilateral,
        ModelSpec::BilateralCc { delay_steps: 5 },
    ] {
        let ctrl = build(spec, SENSORY_INPUTS, &mut rng, &device, DType::F32)?;
        let mut times = Vec::new();
        let mut fwd_times = Vec::new();
        let mut cpu_times = Vec::new();
        for _ in 0..REPEATS + 1 {
            let start = Instant::now();
            let cpu_start = thread_cpu_ns();
            let mut state = ctrl.zero_state(BATCH)?;
            let mut energy = Vec::with_capacity(STEPS);
            for (t, x) in xs.iter().enumerate() {
                if t % TRUNCATE_EVERY == 0 {
                    state = state.detach();
                }
                let out = ctrl.step(x, &state, Lesion::None)?;
                energy.push(out.command.sqr()?.mean_all()?);
                state = out.state;
            }
            let loss = (Tensor::stack(&energy, 0)?.sum_all()? / STEPS as f64)?;
            let forward = start.elapsed();
            let grads = controllers::backward(&loss)?;
            let total = start.elapsed();
            if let (Some(a), Some(b)) = (cpu_start, thread_cpu_ns()) {
                cpu_times.push((b - a) as f64 / 1e6);
            }
            drop(grads);
            times.push(total.as_secs_f64() * 1e3);
            fwd_times.push(forward.as_secs_f64() * 1e3);
        }
        // Drop the warm-up run and report the minimum of the rest (the machine is shared: the
        // minimum is the least disturbed run) and the median.
        let stats = |v: &mut Vec<f64>| {
            v.remove(0);
            v.sort_by(f64::total_cmp);
            (v[0], v[v.len() / 2])
        };
        let (fwd_min, fwd_med) = stats(&mut fwd_times);
        let (all_min, all_med) = stats(&mut times);
        let cpu = if cpu_times.len() == REPEATS + 1 {
            let (cpu_min, cpu_med) = stats(&mut cpu_times);
            format!("; on-CPU forward + backward {cpu_min:.1} ms (median {cpu_med:.1})")
        } else {
            String::new()
        };
        println!(
            "{spec}: {} parameters, {STEPS} steps at B = {BATCH}, f32: forward {fwd_min:.1} ms \
             (median {fwd_med:.1}), forward + backward {all_min:.1} ms (median {all_med:.1}); \
             min and median of {REPEATS} runs{cpu}",
            ctrl.parameter_count(),
        );
    }
    Ok(())
}
