//! Rolls both arms out for 1 s (100 steps of 10 ms) from the start posture under a constant
//! command and prints the world hand paths every 50 ms.
//!
//! The command is a mild co-contraction of all six muscles (6–10 % excitation), the same for
//! both arms, so the two hands trace mirror-image paths (here a slow drift down and inwards).
//!
//! Run: `cargo run --release --example rollout`

use candle_core::{DType, Device, Tensor};
use plant::params::{DT_S, MUSCLES};
use plant::Bimanual;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dev = Device::Cpu;
    let (batch, steps) = (1usize, 100usize);
    // [pectoralis, deltoid, brachioradialis, triceps lat., biceps, triceps long] per arm.
    let arm = [0.10f32, 0.06, 0.08, 0.10, 0.06, 0.06];
    let command: Vec<f32> = arm.iter().chain(arm.iter()).copied().collect();
    let command = Tensor::from_vec(command, (batch, 2 * MUSCLES), &dev)?;
    let no_load = Tensor::zeros((batch, 2), DType::F32, &dev)?;

    let mut state = Bimanual::reset(batch, &dev, DType::F32)?;
    println!("constant command per arm {arm:?}, no load");
    println!(
        "{:>7} {:>9} {:>9} {:>9} {:>9}",
        "t (s)", "left x", "left y", "right x", "right y"
    );
    for t in 0..=steps {
        if t % 5 == 0 {
            let (l, r) = state.hand_positions_world_m()?;
            let (l, r) = (l.to_vec2::<f32>()?, r.to_vec2::<f32>()?);
            println!(
                "{:>7.2} {:>9.4} {:>9.4} {:>9.4} {:>9.4}",
                t as f64 * DT_S,
                l[0][0],
                l[0][1],
                r[0][0],
                r[0][1]
            );
        }
        if t < steps {
            state = Bimanual::step(&state, &command, &no_load, &no_load)?;
        }
    }
    Ok(())
}
