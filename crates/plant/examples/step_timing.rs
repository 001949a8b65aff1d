//! Times the plant at the trainer's size: B = 128 trials (2B = 256 rows), f32.
//! One forward step (median of 200), and forward + backward of a 100-step rollout whose
//! loss is the mean hand distance to a goal (median of 5).
//!
//! Run: `RAYON_NUM_THREADS=1 cargo run --release -p plant --example step_timing`

use std::time::Instant;

use candle_core::{DType, Device, Tensor, Var};
use plant::Bimanual;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (batch, steps) = (128usize, 100usize);
    let dev = Device::Cpu;
    let zero = Tensor::zeros((batch, 2), DType::F32, &dev)?;
    let command = Tensor::full(0.2f32, (batch, 12), &dev)?;

    let mut state = Bimanual::reset(batch, &dev, DType::F32)?;
    let mut times = Vec::new();
    for _ in 0..200 {
        let t0 = Instant::now();
        state = Bimanual::step(&state, &command, &zero, &zero)?;
        times.push(t0.elapsed().as_secs_f64());
    }
    println!(
        "forward step, B={batch}: median {:.1} us",
        1e6 * median(times)
    );

    let goal = Tensor::full(0.1f32, (batch, 2), &dev)?;
    let mut fwd = Vec::new();
    let mut total = Vec::new();
    for _ in 0..5 {
        let vars: Vec<Var> = (0..steps)
            .map(|_| Var::from_tensor(&command))
            .collect::<candle_core::Result<_>>()?;
        let t0 = Instant::now();
        let mut state = Bimanual::reset(batch, &dev, DType::F32)?;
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
        assert!(grads.get(vars[0].as_tensor()).is_some());
        fwd.push((t1 - t0).as_secs_f64());
        total.push((t2 - t0).as_secs_f64());
    }
    println!(
        "100-step rollout, B={batch}: forward {:.1} ms, forward + backward {:.1} ms (median of 5)",
        1e3 * median(fwd),
        1e3 * median(total)
    );
    Ok(())
}
