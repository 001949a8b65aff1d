//! Time of one training update (docs/protocol.md §3) at the protocol's full size, the counterpart
//! of the anchors' `torch_reference.py` and `jax_reference.py` (not in this repository;
//! `scripts/bench_anchors.sh` runs all three side by side, docs/performance.md).
//!
//! ```text
//! cargo bench -p trainer --bench update -- --model M --delay D --updates N --threads T
//! ```
//!
//! One update = one reach batch + one hold batch of B = 128 trials, 100 steps each, through the
//! closed loop with 10-step truncated BPTT (`truncate = "controller"`), both backward passes,
//! global-norm clipping and one Adam step: exactly [`trainer::Trainer::update`]. The config is
//! `experiment::RunConfig`'s default (the protocol's values: k = 0.1, λ = 1e−3,
//! `loss_normalization = "mean"`, per-step hold forces) with only `model` and `delay_steps` set,
//! so nothing is re-stated here. No validation and no checkpoint I/O (as in the anchors).
//!
//! After `--warmup` updates (default 2: first-touch allocations, page faults) it times `--updates`
//! updates and prints each one's wall time and this thread's on-CPU time
//! (`/proc/thread-self/schedstat`, less disturbed by other processes on a shared machine), then
//! the anchors' summary line `model=… delay=… threads=… batch=… steps=… ms_per_update=<median
//! wall ms>` and the process's peak resident set (`VmHWM` of `/proc/self/status`).
//!
//! `--threads T` sets `RAYON_NUM_THREADS` before the first tensor op: candle's CPU matmul
//! (gemm) and rayon read it. Pin the process too (`taskset -c 0`) for one-core numbers.
//! `cargo bench` appends `--bench`, which is accepted and ignored.

mod common;

use std::time::Instant;

use anyhow::{Context, Result};
use candle_core::{DType, Device};
use clap::Parser;
use common::{median, print_peak_rss, thread_cpu_ns, BenchArgs};
use trainer::Trainer;

#[derive(Parser, Debug)]
#[command(about = "Time full-size training updates.")]
struct Args {
    #[command(flatten)]
    common: BenchArgs,
    /// Trials per task batch (the protocol's 128 by default; other values for scaling studies).
    #[arg(long)]
    batch: Option<usize>,
    /// Timed updates.
    #[arg(long, default_value_t = 10)]
    updates: usize,
    /// Untimed updates before the timed ones.
    #[arg(long, default_value_t = 2)]
    warmup: usize,
}

fn main() -> Result<()> {
    let args = Args::parse();
    args.common.set_threads();
    let config = args.common.config(args.batch, "the update bench")?;
    // Steps per task batch, as the anchors print them (both tasks have 100).
    let steps = if config.reach_steps == config.hold_steps {
        config.reach_steps.to_string()
    } else {
        format!("{}+{}", config.reach_steps, config.hold_steps)
    };
    let mut trainer = Trainer::new(&config, &Device::Cpu, DType::F32)?;
    eprintln!(
        "{} ({} parameters), B = {}, {} + {} steps, k = {}, λ = {}, truncate = {}, \
         loss_normalization = {}, hold forces {}, f32, {} thread(s)",
        config.model.name(),
        trainer.controller().parameter_count(),
        config.batch_size,
        config.reach_steps,
        config.hold_steps,
        config.noise_k,
        config.energy_lambda,
        config.truncate,
        config.loss_normalization,
        config.hold_force_sampling,
        args.common.threads
    );
    for i in 0..args.warmup {
        let start = Instant::now();
        let applied = trainer.update()?;
        anyhow::ensure!(applied, "warm-up update {i} diverged");
        eprintln!("warm-up {i}: {:.1} ms", start.elapsed().as_secs_f64() * 1e3);
    }
    let mut wall = Vec::with_capacity(args.updates);
    let mut cpu = Vec::with_capacity(args.updates);
    for i in 0..args.updates {
        let cpu_start = thread_cpu_ns();
        let start = Instant::now();
        let applied = trainer.update()?;
        let ms = start.elapsed().as_secs_f64() * 1e3;
        anyhow::ensure!(applied, "update {i} diverged");
        let cpu_ms = match (cpu_start, thread_cpu_ns()) {
            (Some(a), Some(b)) => Some((b - a) as f64 / 1e6),
            _ => None,
        };
        let (reach, hold) = trainer
            .progress()
            .last_train_losses
            .context("an applied update records its losses")?;
        match cpu_ms {
            Some(c) => {
                cpu.push(c);
                println!(
                    "update {i}: {ms:.1} ms (main thread on-CPU {c:.1} ms), loss reach {reach:.5} hold {hold:.5}"
                );
            }
            None => println!("update {i}: {ms:.1} ms, loss reach {reach:.5} hold {hold:.5}"),
        }
        wall.push(ms);
    }
    anyhow::ensure!(!wall.is_empty(), "--updates must be at least 1");
    if cpu.len() == wall.len() {
        println!("main thread on-CPU median {:.1} ms", median(&cpu));
    }
    print_peak_rss();
    println!(
        "{} batch={} steps={steps} ms_per_update={:.1}",
        args.common.summary(&config),
        config.batch_size,
        median(&wall)
    );
    Ok(())
}
