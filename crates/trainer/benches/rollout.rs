//! Evaluation throughput without gradients: trials per second of the closed loop in
//! evaluation mode ([`closed_loop::Gradients::None`]: everything detached every step).
//!
//! ```text
//! cargo bench -p trainer --bench rollout -- --model M --delay D --repeats N --threads T
//! ```
//!
//! Two measurements per repeat, on the run config `experiment::RunConfig` defaults to (only
//! `model` and `delay_steps` set), with a freshly initialised controller (the cost of a rollout
//! does not depend on the weights' values):
//! - `closed loop`: [`closed_loop::run`] on the 256-trial reach evaluation set
//!   (100 steps), `record_details = false`;
//! - `evaluate_run`: the whole evaluation of a run ([`analysis::evaluate_run`]: every
//!   condition × lesion rollout of docs/protocol.md §5 with details, records and trajectory rows),
//!   as trials per second summed over its rollouts.
//!
//! After one untimed warm-up of each it prints every repeat and the medians, the line
//! `model=… delay=… threads=… trials_per_s=<median closed loop> eval_trials_per_s=<median
//! evaluate_run>` and the peak resident set (`VmHWM`). `--threads T` sets `RAYON_NUM_THREADS`
//! before the first tensor op; `cargo bench` appends `--bench`, which is accepted and ignored.

mod common;

use std::time::Instant;

use analysis::{evaluate_run, required_rollouts, RunKey, HOLD_TRIALS, REACH_REPETITIONS};
use anyhow::Result;
use candle_core::{DType, Device};
use clap::Parser;
use closed_loop::LoopSettings;
use common::{median, print_peak_rss, BenchArgs};
use controllers::{build, Controller, SENSORY_INPUTS};
use experiment::{evaluation_generators, generator, RngStream, RunConfig};
use plant::params::REACH_RADIUS_M;
use plant::task;
use plant::Task;

#[derive(Parser, Debug)]
#[command(about = "Evaluation throughput in trials per second.")]
struct Args {
    #[command(flatten)]
    common: BenchArgs,
    /// Timed repeats of each measurement.
    #[arg(long, default_value_t = 3)]
    repeats: usize,
}

/// Trials per second of one closed-loop evaluation rollout of the 256-trial reach set.
fn closed_loop(controller: &dyn Controller, config: &RunConfig) -> Result<f64> {
    let trials = task::reach_evaluation(
        config.reach_steps,
        REACH_RADIUS_M,
        REACH_REPETITIONS,
        controller.device(),
        controller.dtype(),
    )?;
    let settings = LoopSettings {
        record_details: false,
        ..config.validation_loop()
    };
    let (mut rng, _) = evaluation_generators(config.seed, 0);
    let start = Instant::now();
    let trajectory = closed_loop::run(controller, &trials, &settings, &mut rng)?;
    // Force the last values (candle's CPU ops are eager; this only touches the result).
    let _ = trajectory.hand_left_m.sum_all()?.to_vec0::<f32>()?;
    Ok(trials.batch as f64 / start.elapsed().as_secs_f64())
}

/// Trials per second of a whole run evaluation; returns (trials/s, trials, rollouts).
fn whole_evaluation(
    controller: &dyn Controller,
    config: &RunConfig,
) -> Result<(f64, usize, usize)> {
    let settings = config.evaluation_settings();
    let key = RunKey::from_config(config);
    let rollouts = required_rollouts(config.model);
    // Every reach rollout has 8 × 2 × REACH_REPETITIONS trials and every hold rollout
    // HOLD_TRIALS (analysis::evaluate).
    let trials: usize = rollouts
        .iter()
        .map(|(_, _, task)| match task {
            Task::Reach => 16 * REACH_REPETITIONS,
            Task::Hold => HOLD_TRIALS,
        })
        .sum();
    let start = Instant::now();
    let evaluation = evaluate_run(controller, &key, &settings)?;
    let seconds = start.elapsed().as_secs_f64();
    drop(evaluation);
    Ok((trials as f64 / seconds, trials, rollouts.len()))
}

fn main() -> Result<()> {
    let args = Args::parse();
    args.common.set_threads();
    anyhow::ensure!(args.repeats > 0, "--repeats must be at least 1");
    let config = args.common.config(None, "the rollout bench")?;
    let mut init_rng = generator(config.seed, RngStream::Init);
    let controller = build(
        config.model,
        SENSORY_INPUTS,
        &mut init_rng,
        &Device::Cpu,
        DType::F32,
    )?;
    let controller = controller.as_ref();
    closed_loop(controller, &config)?;
    let mut loop_rates = Vec::new();
    for i in 0..args.repeats {
        let rate = closed_loop(controller, &config)?;
        println!(
            "closed loop {i}: {rate:.0} trials/s (256 reach trials × {} steps)",
            config.reach_steps
        );
        loop_rates.push(rate);
    }
    whole_evaluation(controller, &config)?;
    let mut eval_rates = Vec::new();
    for i in 0..args.repeats {
        let (rate, trials, rollouts) = whole_evaluation(controller, &config)?;
        println!(
            "evaluate_run {i}: {rate:.0} trials/s ({rollouts} rollouts, {trials} trials, {:.2} s)",
            trials as f64 / rate
        );
        eval_rates.push(rate);
    }
    print_peak_rss();
    println!(
        "{} trials_per_s={:.0} eval_trials_per_s={:.0}",
        args.common.summary(&config),
        median(&loop_rates),
        median(&eval_rates)
    );
    Ok(())
}
