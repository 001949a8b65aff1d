//! Times the plant at the trainer's size: B = 128 trials (2B = 256 rows), f32, on both step paths
//! (fused custom op and composed reference). One forward step (median of 200), and forward +
//! backward of a 100-step rollout whose loss is the mean hand distance to a goal (median of 7).
//!
//! Each time is reported as wall time and as on-CPU time of the process (from
//! `/proc/self/task/*/schedstat`, when readable; updated at scheduler ticks, so the step's is a
//! mean over the 200 steps), which is steadier on a shared machine.
//!
//! Run: `RAYON_NUM_THREADS=1 cargo run --release --example step_timing`
//! (optional argument: `fused` or `reference` to time one path only).

use std::time::Instant;

use candle_core::{DType, Device, Tensor, Var};
use plant::{Bimanual, Implementation};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// On-CPU time of the process (s), all threads (candle may run kernels on a rayon worker), if
/// the kernel exposes it.
fn cpu_s() -> Option<f64> {
    let mut ns = 0.0;
    for task in std::fs::read_dir("/proc/self/task").ok()? {
        let text = std::fs::read_to_string(task.ok()?.path().join("schedstat")).ok()?;
        ns += text.split_whitespace().next()?.parse::<f64>().ok()?;
    }
    Some(ns * 1e-9)
}

/// Wall and on-CPU seconds of `f`.
fn timed<T>(f: impl FnOnce() -> T) -> (T, f64, f64) {
    let (c0, t0) = (cpu_s().unwrap_or(0.0), Instant::now());
    let out = f();
    let wall = t0.elapsed().as_secs_f64();
    (out, wall, cpu_s().unwrap_or(0.0) - c0)
}

fn time_path(path: Implementation) -> Result<(), Box<dyn std::error::Error>> {
    let (batch, steps) = (128usize, 100usize);
    let dev = Device::Cpu;
    let zero = Tensor::zeros((batch, 2), DType::F32, &dev)?;
    let command = Tensor::full(0.2f32, (batch, 12), &dev)?;

    let mut state = Bimanual::reset_using(batch, &dev, DType::F32, path)?;
    let (mut wall, mut cpu) = (Vec::new(), 0.0);
    for _ in 0..200 {
        let (s, w, c) = timed(|| Bimanual::step(&state, &command, &zero, &zero));
        state = s?;
        wall.push(w);
        cpu += c;
    }
    let min = wall.iter().copied().fold(f64::INFINITY, f64::min);
    println!(
        "{path:?}: forward step, B={batch}: median {:.1} us wall (minimum {:.1}), mean {:.1} us on-CPU",
        1e6 * median(wall),
        1e6 * min,
        1e6 * cpu / 200.0
    );

    // One step forward + backward (gradient of the sum of the hands, the proprioceptive fields and
    // the activation), minimum of 300: the least disturbed run on a shared machine. Each run
    // frees its graph, so this includes the allocator returning memory to the system.
    let var = Var::from_tensor(&command)?;
    let mut best = f64::INFINITY;
    for _ in 0..300 {
        let t0 = Instant::now();
        let s = Bimanual::step(&state, var.as_tensor(), &zero, &zero)?;
        let loss = (s.hand_world_m().sum_all()?
            + s.arms.muscle.length_m.sum_all()?
            + s.arms.muscle.velocity_m_s.sum_all()?
            + s.arms.muscle.activation.sum_all()?)?;
        let g = loss.backward()?;
        best = best.min(t0.elapsed().as_secs_f64());
        assert!(g.get(var.as_tensor()).is_some());
    }
    println!(
        "{path:?}: one step forward + backward, B={batch}: minimum {:.1} us",
        1e6 * best
    );

    let goal = Tensor::full(0.1f32, (batch, 2), &dev)?;
    let (mut fwd, mut total, mut total_cpu) = (Vec::new(), Vec::new(), Vec::new());
    let mut best_total = f64::INFINITY;
    for _ in 0..7 {
        let vars: Vec<Var> = (0..steps)
            .map(|_| Var::from_tensor(&command))
            .collect::<candle_core::Result<_>>()?;
        let (c0, t0) = (cpu_s().unwrap_or(0.0), Instant::now());
        let mut state = Bimanual::reset_using(batch, &dev, DType::F32, path)?;
        let mut loss = Tensor::zeros((), DType::F32, &dev)?;
        for v in &vars {
            state = Bimanual::step(&state, v.as_tensor(), &zero, &zero)?;
            let (l, r) = state.hand_positions_world_m()?;
            let d = ((l - &goal)?.sqr()?.sum(1)? + (r - &goal)?.sqr()?.sum(1)?)?.sqrt()?;
            loss = (loss + d.mean_all()?)?;
        }
        let t1 = Instant::now();
        let grads = loss.backward()?;
        let t2 = Instant::now();
        let c2 = cpu_s().unwrap_or(0.0);
        assert!(grads.get(vars[0].as_tensor()).is_some());
        fwd.push((t1 - t0).as_secs_f64());
        total.push((t2 - t0).as_secs_f64());
        total_cpu.push(c2 - c0);
        best_total = best_total.min((t2 - t0).as_secs_f64());
    }
    println!(
        "{path:?}: 100-step rollout, B={batch}: forward {:.1} ms, forward + backward {:.1} ms wall (minimum {:.1}), {:.1} ms on-CPU (median of 7)",
        1e3 * median(fwd),
        1e3 * median(total),
        1e3 * best_total,
        1e3 * median(total_cpu)
    );
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let which = std::env::args().nth(1);
    for (name, path) in [
        ("fused", Implementation::Fused),
        ("reference", Implementation::Reference),
    ] {
        if which.as_deref().is_none_or(|w| w == name) {
            time_path(path)?;
        }
    }
    Ok(())
}
