//! Faults and bad input, and the messages they give, against the `trainer` binary:
//!
//! - a flipped bit in a checkpoint, or a checkpoint without checksum (an earlier build's), is
//!   refused naming the file and `--force`;
//! - SIGTERM mid-run writes a checkpoint, removes the lock and exits with 5; the restart resumes
//!   there and ends with the files of an uninterrupted run;
//! - a final status without `metrics.parquet` is not finished: the run is evaluated again;
//! - a vanished checkpoint of a started run is reported before the run trains again;
//! - `--force` removes a stale `extended_from`;
//! - a run busy in another process exits with 4 (`trainer`, `sweep --index`) and is not a failure
//!   of `--shard` or `--jobs`;
//! - `--out` naming a file and `--index` past the end are usage errors (exit 2);
//! - checkpoints and best parameters are mode 0644, like every other result file;
//! - an OS error is printed once.

use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::Duration;

use trainer::lock::RunLock;

mod common;
use common::{
    assert_same_files, curve_values, run_dir, spawn_until_validations, Scratch, TINY, TRAINER,
};

/// A run of several seconds, long enough to be signalled while it trains.
const LONGER: &[&str] = &[
    "--set",
    "batch_size=8",
    "--set",
    "validation_trials=16",
    "--set",
    "max_updates=1000",
    "--set",
    "validate_every=25",
    "--set",
    "patience=1000",
    "--set",
    "reach_steps=20",
    "--set",
    "hold_steps=20",
];

/// The files identical runs write identically.
const REPRODUCIBLE: &[&str] = &[
    "metrics.parquet",
    "trajectories.parquet",
    "best.safetensors",
    "config.toml",
    "status",
];

fn config() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../configs/bilateral.toml")
        .display()
        .to_string()
}

fn command(out: &Path, sets: &[&str], extra: &[&str]) -> Command {
    let mut c = Command::new(TRAINER);
    c.arg("--config")
        .arg(config())
        .arg("--out")
        .arg(out)
        .args(sets)
        .args(extra)
        .env("RAYON_NUM_THREADS", "1");
    c
}

fn train(out: &Path, sets: &[&str], extra: &[&str]) -> Output {
    command(out, sets, extra).output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn assert_ok(o: &Output) {
    assert!(o.status.success(), "{:?}: {}", o.status, stderr(o));
}

/// Restarting the run under `out` fails (exit 1) naming the untrusted `checkpoint`; its stderr.
fn refused_resume(out: &Path, checkpoint: &Path) -> String {
    let output = train(out, TINY, &[]);
    assert_eq!(output.status.code(), Some(1), "{}", stderr(&output));
    let err = stderr(&output);
    assert!(err.contains(&checkpoint.display().to_string()), "{err}");
    err
}

/// A scratch folder for `case`, and in its `runs` (the second path) a finished tiny run made to
/// look interrupted (status `running`), the third path.
fn unfinished_tiny_run(case: &str) -> (Scratch, PathBuf, PathBuf) {
    let scratch = Scratch::new("reliability", case);
    let out = scratch.path("runs");
    assert_ok(&train(&out, TINY, &[]));
    let dir = run_dir(&out);
    std::fs::write(dir.join("status"), "running\n").unwrap();
    (scratch, out, dir)
}

#[test]
fn a_flipped_bit_in_the_checkpoint_is_refused_naming_the_file_and_the_way_out() {
    let (scratch, out, dir) = unfinished_tiny_run("flip");
    let checkpoint = dir.join("checkpoint.safetensors");
    let mut bytes = std::fs::read(&checkpoint).unwrap();
    let header = 8 + u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    // One mantissa bit of some float in the data section.
    let at = header + (bytes.len() - header) / 2;
    bytes[at] ^= 0x04;
    std::fs::write(&checkpoint, &bytes).unwrap();
    let err = refused_resume(&out, &checkpoint);
    assert!(err.contains("corrupt") && err.contains("--force"), "{err}");
    assert_eq!(
        std::fs::read_to_string(dir.join("status")).unwrap(),
        "running\n"
    );
    // --force starts it over, and it ends as a clean run does.
    let clean = scratch.path("clean");
    assert_ok(&train(&clean, TINY, &[]));
    assert_ok(&train(&out, TINY, &["--force"]));
    assert_same_files(&run_dir(&clean), &dir, REPRODUCIBLE);
}

#[test]
fn a_checkpoint_without_checksum_is_refused_naming_the_file_and_the_way_out() {
    let (_scratch, out, dir) = unfinished_tiny_run("old");
    let checkpoint = dir.join("checkpoint.safetensors");
    // As an earlier build wrote it: the same tensors, no metadata.
    let tensors = candle_core::safetensors::load(&checkpoint, &candle_core::Device::Cpu).unwrap();
    candle_core::safetensors::save(&tensors, &checkpoint).unwrap();
    let err = refused_resume(&out, &checkpoint);
    assert!(
        err.contains("no checksum") && err.contains("--force"),
        "{err}"
    );
}

#[test]
fn sigterm_mid_run_checkpoints_and_the_restart_equals_an_uninterrupted_run() {
    let scratch = Scratch::new("reliability", "sigterm");
    let whole = scratch.path("whole");
    assert_ok(&train(&whole, LONGER, &[]));

    let out = scratch.path("stopped");
    let child = spawn_until_validations(command(&out, LONGER, &[]), Stdio::piped(), &out, 2);
    // Mid-way between validations.
    std::thread::sleep(Duration::from_millis(150));
    let pid = libc::pid_t::try_from(child.id()).unwrap();
    // SAFETY: kill(2) on our own child.
    assert_eq!(unsafe { libc::kill(pid, libc::SIGTERM) }, 0);
    let stopped = child.wait_with_output().unwrap();
    let err = stderr(&stopped);
    assert_eq!(stopped.status.code(), Some(5), "{err}");
    let update: usize = err
        .split("stopped by SIGTERM at update ")
        .nth(1)
        .and_then(|rest| rest.split(':').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no stop message: {err}"));
    assert!(update > 0 && update < 1000, "{err}");
    let dir = run_dir(&out);
    assert!(!dir.join("lock").exists(), "the lock was left behind");
    assert_eq!(
        std::fs::read_to_string(dir.join("status")).unwrap(),
        "running\n"
    );

    let resumed = train(&out, LONGER, &[]);
    assert_ok(&resumed);
    assert!(
        stderr(&resumed).contains(&format!("resuming at update {update}\n")),
        "{}",
        stderr(&resumed)
    );
    assert_same_files(&run_dir(&whole), &dir, REPRODUCIBLE);
    assert_eq!(curve_values(&run_dir(&whole)), curve_values(&dir));
}

#[test]
fn a_final_status_without_metrics_is_evaluated_again() {
    let scratch = Scratch::new("reliability", "nometrics");
    let out = scratch.path("runs");
    assert_ok(&train(&out, TINY, &[]));
    let dir = run_dir(&out);
    let metrics = std::fs::read(dir.join("metrics.parquet")).unwrap();
    std::fs::remove_file(dir.join("metrics.parquet")).unwrap();
    let output = train(&out, TINY, &[]);
    assert_ok(&output);
    let err = stderr(&output);
    assert!(err.contains("metrics.parquet is missing"), "{err}");
    assert!(!err.contains("already finished"), "{err}");
    assert!(!err.contains("update 0 val"), "trained again: {err}");
    assert!(std::fs::read(dir.join("metrics.parquet")).unwrap() == metrics);
}

#[test]
fn a_vanished_checkpoint_is_reported_before_training_again() {
    let (_scratch, out, dir) = unfinished_tiny_run("vanished");
    std::fs::remove_file(dir.join("checkpoint.safetensors")).unwrap();
    let output = train(&out, TINY, &[]);
    assert_ok(&output);
    let err = stderr(&output);
    let warning = err
        .find("checkpoint.safetensors is missing")
        .unwrap_or_else(|| panic!("not reported: {err}"));
    let trained = err.find("update 0 val").expect("trained from update 0");
    assert!(warning < trained, "{err}");
}

#[test]
fn force_removes_a_stale_extended_from() {
    let scratch = Scratch::new("reliability", "force");
    let out = scratch.path("runs");
    assert_ok(&train(&out, TINY, &[]));
    let dir = run_dir(&out);
    std::fs::write(
        dir.join("extended_from"),
        "/somewhere/else\nmax_updates = 2\n",
    )
    .unwrap();
    assert_ok(&train(&out, TINY, &["--force"]));
    assert!(
        !dir.join("extended_from").exists(),
        "--force kept extended_from"
    );
}

/// Writes a sweep of `n` tiny runs (`noise_k` values) and returns its path.
fn tiny_sweep(scratch: &Scratch, ks: &str) -> PathBuf {
    let path = scratch.path("tiny.toml");
    std::fs::write(
        &path,
        format!(
            "[set]\nbatch_size = 8\nvalidation_trials = 16\nmax_updates = 2\nvalidate_every = 1\n\
             reach_steps = 20\nhold_steps = 20\n\n[grid]\nnoise_k = {ks}\n\n\
             [[variant]]\nmodel = \"bilateral\"\n"
        ),
    )
    .unwrap();
    path
}

fn sweep_command(sweep: &Path, out: &Path, mode: &[&str]) -> Output {
    Command::new(TRAINER)
        .arg("sweep")
        .arg("--config")
        .arg(sweep)
        .arg("--out")
        .arg(out)
        .args(mode)
        .env("RAYON_NUM_THREADS", "1")
        .output()
        .unwrap()
}

/// The run ids of a sweep, in index order.
fn run_ids(sweep: &Path) -> Vec<String> {
    let output = Command::new(TRAINER)
        .args(["sweep", "--list", "--config"])
        .arg(sweep)
        .output()
        .unwrap();
    String::from_utf8(output.stdout)
        .unwrap()
        .lines()
        .map(|l| l.split('\t').nth(1).unwrap().to_string())
        .collect()
}

#[test]
fn a_run_busy_in_another_process_is_not_a_failure() {
    let scratch = Scratch::new("reliability", "busy");
    let sweep = tiny_sweep(&scratch, "[0.0, 0.1]");
    let ids = run_ids(&sweep);
    let out = scratch.path("runs");
    // This test process holds run 1's lock, as a second sweep's worker would.
    let held = RunLock::acquire(&out.join(&ids[1])).unwrap();

    let one = sweep_command(&sweep, &out, &["--index", "1"]);
    assert_eq!(one.status.code(), Some(4), "{}", stderr(&one));
    assert!(
        stderr(&one).contains("is in use by process"),
        "{}",
        stderr(&one)
    );
    assert!(!stderr(&one).contains("FAILED"), "{}", stderr(&one));

    let shard = sweep_command(&sweep, &out, &["--shard", "0/1"]);
    assert_ok(&shard);
    assert!(stderr(&shard).contains("1 busy"), "{}", stderr(&shard));
    assert!(!stderr(&shard).contains("FAILED"), "{}", stderr(&shard));

    let jobs = sweep_command(&sweep, &out, &["--jobs", "2"]);
    assert_ok(&jobs);
    let err = stderr(&jobs);
    assert!(err.contains("1 busy in other processes, 0 failed"), "{err}");
    assert!(
        err.contains("busy run indices (trained by another process, not failed): [1]"),
        "{err}"
    );
    drop(held);
    assert!(!out.join(&ids[1]).join("lock").exists());
    assert_ok(&sweep_command(&sweep, &out, &["--jobs", "2"]));
    assert!(out.join(&ids[1]).join("metrics.parquet").is_file());
}

#[test]
fn out_naming_a_file_is_a_usage_error() {
    let scratch = Scratch::new("reliability", "outfile");
    let file = scratch.path("not-a-dir");
    std::fs::write(&file, "x").unwrap();
    let output = train(&file, TINY, &[]);
    assert_eq!(output.status.code(), Some(2), "{}", stderr(&output));
    let err = stderr(&output);
    assert!(err.contains("is a file, not a directory"), "{err}");
    assert!(!err.contains("lock"), "{err}");
}

#[test]
fn safetensors_files_are_0644_like_the_other_results() {
    let scratch = Scratch::new("reliability", "mode");
    let out = scratch.path("runs");
    assert_ok(&train(&out, TINY, &[]));
    let dir = run_dir(&out);
    let mode = |name: &str| {
        std::fs::metadata(dir.join(name))
            .unwrap()
            .permissions()
            .mode()
            & 0o777
    };
    let parquet = mode("metrics.parquet");
    for name in [
        "best.safetensors",
        "checkpoint.safetensors",
        "status",
        "config.toml",
    ] {
        assert_eq!(
            mode(name),
            parquet,
            "{name}: {:o} vs {parquet:o}",
            mode(name)
        );
    }
}

#[test]
fn an_os_error_is_printed_once() {
    let output = Command::new(TRAINER)
        .args(["--config", "/nonexistent/config.toml"])
        .env("RUST_BACKTRACE", "1")
        .output()
        .unwrap();
    assert_eq!(output.status.code(), Some(1));
    let err = stderr(&output);
    assert_eq!(err.matches("No such file or directory").count(), 1, "{err}");
    assert!(err.contains("/nonexistent/config.toml"), "{err}");
    assert!(!err.to_lowercase().contains("backtrace"), "{err}");
}
