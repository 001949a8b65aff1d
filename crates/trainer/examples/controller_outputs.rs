//! A trained controller's commands for a fixed input sequence, for checking `best.safetensors`
//! outside this project (scripts/check_pytorch_weights.sh replays the same inputs through
//! PyTorch's documented `GRUCell` equations in numpy and compares).
//!
//! Run: `cargo run --release --example controller_outputs -- RUN_DIR OUT.json [STEPS]`
//!
//! Loads `RUN_DIR/config.toml` and `RUN_DIR/best.safetensors` into the run's model (float32, the
//! fused kernels training uses), feeds it the deterministic inputs
//! x_t[b][i] = 0.5 sin(0.3 t + 0.7 i + 1.3 b) for t = 0 … STEPS−1 (default 40), batch 3, from the
//! zero state, no motor noise, no lesion, and writes JSON: `model`, `delay_steps` (null without a
//! channel), `inputs` [STEPS][3][34] and `commands` u(t) [STEPS][3][12] ∈ (0, 1), muscles
//! ordered [left arm 6, right arm 6].

use std::path::PathBuf;

use candle_core::{DType, Device, Tensor};
use controllers::{build_with, Implementation, Lesion, SENSORY_INPUTS};
use experiment::{RunConfig, RunPaths};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Trials fed side by side.
const BATCH: usize = 3;

fn input(t: usize) -> Vec<Vec<f32>> {
    (0..BATCH)
        .map(|b| {
            (0..SENSORY_INPUTS)
                .map(|i| (0.5 * (0.3 * t as f64 + 0.7 * i as f64 + 1.3 * b as f64).sin()) as f32)
                .collect()
        })
        .collect()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [run_dir, out, rest @ ..] = args.as_slice() else {
        return Err("usage: controller_outputs RUN_DIR OUT.json [STEPS]".into());
    };
    let steps: usize = match rest {
        [] => 40,
        [n] => n.parse()?,
        _ => return Err("usage: controller_outputs RUN_DIR OUT.json [STEPS]".into()),
    };
    let run_dir = PathBuf::from(run_dir);
    let (Some(out_dir), Some(run_id)) = (run_dir.parent(), run_dir.file_name()) else {
        return Err(format!("{} is not a run directory", run_dir.display()).into());
    };
    let paths = RunPaths::new(out_dir, &run_id.to_string_lossy());
    let config = RunConfig::load(&paths.config())?;
    let device = Device::Cpu;
    // The initial values are overwritten by the load; any seed will do.
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let controller = build_with(
        config.model,
        config.build_options(Implementation::Fused),
        SENSORY_INPUTS,
        &mut rng,
        &device,
        DType::F32,
    )?;
    let best = paths.best();
    controller.load_safetensors(&best)?;

    let mut state = controller.zero_state(BATCH)?;
    let (mut inputs, mut commands) = (Vec::new(), Vec::new());
    for t in 0..steps {
        let x = input(t);
        let flat: Vec<f32> = x.iter().flatten().copied().collect();
        let x_tensor = Tensor::from_vec(flat, (BATCH, SENSORY_INPUTS), &device)?;
        let out = controller.step(&x_tensor, &state, Lesion::None)?;
        commands.push(out.command.to_vec2::<f32>()?);
        inputs.push(x);
        state = out.state;
    }
    let json = serde_json::json!({
        "model": config.model.name(),
        "delay_steps": config.model.delay_steps(),
        "inputs": inputs,
        "commands": commands,
    });
    std::fs::write(out, serde_json::to_string(&json)?)?;
    eprintln!(
        "{}: {steps} steps × {BATCH} trials of {} -> {out}",
        best.display(),
        controller.spec()
    );
    Ok(())
}
