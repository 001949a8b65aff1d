//! A stop signal that arrives when every run of a sweep is finished changes nothing: the exit code
//! is 0, not 5 ("stopped by a signal" with nothing left to resume). With a run unfinished it is
//! still 5.
//!
//! The stop flag is process-wide, so this file holds one test and sets it in-process, as the
//! handler would (`preemption::request`), before `sweep --shard`'s loop starts.

use std::path::Path;

use experiment::SweepSpec;
use trainer::preemption::{self, EXIT_INTERRUPTED};
use trainer::run::{ProgressMode, RunOptions};
use trainer::sweep::run_sequentially;

mod common;
use common::{text, trainer, Scratch};

fn tiny_sweep(path: &Path) {
    std::fs::write(
        path,
        "[set]\nbatch_size = 8\nvalidation_trials = 16\nmax_updates = 2\nvalidate_every = 1\n\
         reach_steps = 20\nhold_steps = 20\n\n[grid]\nnoise_k = [0.0, 0.1]\n\n\
         [[variant]]\nmodel = \"bilateral\"\n",
    )
    .unwrap();
}

#[test]
fn a_signal_when_every_run_is_finished_exits_0() {
    let scratch = Scratch::new("signal-after-finish", "shard");
    let sweep = scratch.path("tiny.toml");
    tiny_sweep(&sweep);
    let out = scratch.path("runs");
    let trained = trainer(&[
        "sweep",
        "--config",
        sweep.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--shard",
        "0/1",
    ]);
    assert!(trained.status.success(), "{}", text(&trained.stderr));

    let runs = SweepSpec::load(&sweep).unwrap().runs().unwrap();
    let options = RunOptions {
        out: out.clone(),
        force: false,
        progress: ProgressMode::Quiet,
        extend_from: None,
    };
    preemption::request(libc::SIGUSR1);
    let summary = run_sequentially(&runs, &options);
    assert!(summary.all_finished, "{summary:?}");
    assert_eq!(summary.exit_code(false), 0, "{summary:?}");
    assert_eq!(
        run_sequentially(&runs[1..], &options).exit_code(true),
        0,
        "sweep --index of a finished run"
    );

    // One run not finished (its metrics gone): the signal stops the sequence before it.
    std::fs::remove_file(out.join(&runs[1].run_id).join("metrics.parquet")).unwrap();
    let summary = run_sequentially(&runs, &options);
    assert!(!summary.all_finished, "{summary:?}");
    assert_eq!(summary.exit_code(false), EXIT_INTERRUPTED, "{summary:?}");
}
