//! The run lock under simultaneous starts: the same run is started in
//! [`PROCESSES`] processes at the same instant, [`ROUNDS`] times, each round in a fresh output
//! directory. Each time exactly one process trains the run; every other one either finds it busy
//! (exit code 4, naming the holder) or, if it starts after the trainer has finished, already
//! finished (exit 0). The final files are byte-identical across rounds and no lock or temporary file
//! is left.
//!
//! The processes wait at a FIFO: each opens it for reading, which blocks until the test opens it for
//! writing, and then they all `exec` the trainer at once.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::{run_dir, TINY, TRAINER};

/// Processes started together in one round.
const PROCESSES: usize = 16;
/// Rounds of simultaneous starts.
const ROUNDS: usize = 20;
/// The exit code of a trainer whose run is busy in another process (docs/running.md, "Exit codes").
const EXIT_BUSY: i32 = 4;
/// How long one round may take before it is declared hung.
const ROUND_TIMEOUT: Duration = Duration::from_secs(300);

/// The files of a finished run that identical runs write identically (curves and the checkpoint
/// hold wall-clock seconds).
const REPRODUCIBLE: &[&str] = &[
    "config.toml",
    "status",
    "metrics.parquet",
    "trajectories.parquet",
    "best.safetensors",
];

struct Scratch(PathBuf);

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// One round: `PROCESSES` trainers of the same run released together; returns the run directory.
fn round(scratch: &Path, n: usize) -> PathBuf {
    let out = scratch.join(format!("round-{n}"));
    let fifo = scratch.join(format!("start-{n}"));
    let made = Command::new("mkfifo").arg(&fifo).status().unwrap();
    assert!(made.success(), "mkfifo {}", fifo.display());
    let config = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/bilateral.toml");
    let mut children = Vec::new();
    for _ in 0..PROCESSES {
        let mut command = Command::new("sh");
        command
            .arg("-c")
            .arg(r#"exec 3<"$0"; exec "$@""#)
            .arg(&fifo)
            .arg(TRAINER)
            .arg("--config")
            .arg(&config)
            .arg("--out")
            .arg(&out)
            .args(TINY)
            .env("RAYON_NUM_THREADS", "1")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        children.push(command.spawn().unwrap());
    }
    // Let every shell reach its blocking open, then release them all at once (the writer stays
    // open until the round ends, so a shell that was late does not block).
    std::thread::sleep(Duration::from_millis(300));
    let start = std::fs::OpenOptions::new().write(true).open(&fifo).unwrap();
    let deadline = Instant::now() + ROUND_TIMEOUT;
    let mut outputs = Vec::new();
    for mut child in children {
        while child.try_wait().unwrap().is_none() {
            assert!(Instant::now() < deadline, "round {n} hung");
            std::thread::sleep(Duration::from_millis(20));
        }
        outputs.push(child.wait_with_output().unwrap());
    }
    drop(start);
    let stderr: Vec<String> = outputs
        .iter()
        .map(|o| String::from_utf8_lossy(&o.stderr).into_owned())
        .collect();
    let everything = stderr.join("\n--- next process ---\n");
    // A process trained the run if it validated update 0 (log lines: stderr is not a terminal).
    let trainers = stderr
        .iter()
        .filter(|e| e.contains(": update 0 val"))
        .count();
    assert_eq!(
        trainers, 1,
        "round {n}: {trainers} processes trained the run:\n{everything}"
    );
    for (output, err) in outputs.iter().zip(&stderr) {
        if err.contains(": update 0 val") {
            assert!(
                output.status.success(),
                "round {n}: the trainer failed:\n{err}"
            );
        } else if output.status.success() {
            assert!(err.contains("already finished"), "round {n}: {err}");
        } else {
            assert_eq!(
                output.status.code(),
                Some(EXIT_BUSY),
                "round {n}: a process that did not train failed:\n{err}"
            );
            assert!(err.contains("is in use by"), "round {n}: {err}");
        }
    }
    let dir = run_dir(&out);
    let leftovers: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|name| name == "lock" || name.ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "round {n}: {leftovers:?} left");
    dir
}

#[test]
fn simultaneous_starts_of_one_run_train_it_exactly_once() {
    let scratch =
        Scratch(std::env::temp_dir().join(format!("trainer-lock-{}", std::process::id())));
    let _ = std::fs::remove_dir_all(&scratch.0);
    std::fs::create_dir_all(&scratch.0).unwrap();
    let first = round(&scratch.0, 0);
    for n in 1..ROUNDS {
        let dir = round(&scratch.0, n);
        for file in REPRODUCIBLE {
            let (a, b) = (first.join(file), dir.join(file));
            assert!(
                std::fs::read(&a).unwrap() == std::fs::read(&b).unwrap(),
                "round {n}: {file} differs from round 0's"
            );
        }
    }
}
