//! Helpers shared by the trainer's integration tests (each test file includes this module and
//! uses what it needs).
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use analysis::{read_parquet, CurveRow};

/// The binary under test (built by cargo for integration tests).
pub const TRAINER: &str = env!("CARGO_BIN_EXE_trainer");

/// `--set` overrides of a tiny run (about a second): a few updates of a small batch of short
/// trials.
pub const TINY: &[&str] = &[
    "--set",
    "batch_size=8",
    "--set",
    "validation_trials=16",
    "--set",
    "max_updates=4",
    "--set",
    "validate_every=2",
    "--set",
    "reach_steps=30",
    "--set",
    "hold_steps=30",
];

/// A scratch folder under the system's temporary directory, named for the test file, the case and
/// the process, removed when dropped.
pub struct Scratch(pub PathBuf);

impl Scratch {
    /// A fresh, empty folder `trainer-{suite}-{name}-{pid}`.
    pub fn new(suite: &str, name: &str) -> Self {
        let dir =
            std::env::temp_dir().join(format!("trainer-{suite}-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        Self(dir)
    }

    /// A path inside the folder.
    pub fn path(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The one run directory under `out` (asserts there is exactly one).
pub fn run_dir(out: &Path) -> PathBuf {
    let dirs: Vec<PathBuf> = std::fs::read_dir(out)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_dir())
        .collect();
    assert_eq!(dirs.len(), 1, "{dirs:?}");
    dirs.into_iter().next().unwrap()
}

/// The trainer binary with `args` and one tensor thread, not started yet.
pub fn trainer_command(args: &[&str]) -> Command {
    let mut command = Command::new(TRAINER);
    command.args(args).env("RAYON_NUM_THREADS", "1");
    command
}

/// Runs the trainer binary with `args`, one tensor thread, and returns its output.
pub fn trainer(args: &[&str]) -> Output {
    trainer_command(args).output().expect("trainer runs")
}

/// Process output as text.
pub fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// The repository's `configs/` directory.
pub fn configs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs")
}

/// The trainer's output for a [`TINY`] run of `configs/CONFIG` at `seed` under `out`, with the
/// `extra` arguments (e.g. `--set` overrides).
pub fn tiny_train(config: &str, seed: &str, out: &Path, extra: &[&str]) -> Output {
    let config = configs().join(config);
    let mut args = vec![
        "--config",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--seed",
        seed,
    ];
    args.extend_from_slice(TINY);
    args.extend_from_slice(extra);
    trainer(&args)
}

/// A finished [`TINY`] run of `configs/CONFIG` at `seed` under `out`, with the `extra` arguments
/// (e.g. `--set` overrides), and its directory (asserts the training succeeded and is the only
/// run under `out`).
pub fn tiny_run(config: &str, seed: &str, out: &Path, extra: &[&str]) -> PathBuf {
    let output = tiny_train(config, seed, out, extra);
    assert!(output.status.success(), "{}", text(&output.stderr));
    run_dir(out)
}

/// The files a resumed or extended run writes byte for byte as the uninterrupted run does.
pub const RESULTS: &[&str] = &[
    "metrics.parquet",
    "best.safetensors",
    "trajectories.parquet",
];

/// Asserts that each of `files` is byte-identical in the run directories `a` and `b`.
pub fn assert_same_files(a: &Path, b: &Path, files: &[&str]) {
    let bytes =
        |path: PathBuf| std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    for file in files {
        assert!(
            bytes(a.join(file)) == bytes(b.join(file)),
            "{file} differs between {} and {}",
            a.display(),
            b.display()
        );
    }
}

/// The validation curve of the run in `dir` without the wall clock (the one column that may
/// differ between identical runs).
pub fn curve_values(dir: &Path) -> Vec<CurveRow> {
    read_parquet::<CurveRow>(&dir.join("curves.parquet"))
        .unwrap()
        .into_iter()
        .map(|r| CurveRow {
            wall_seconds: 0.0,
            ..r
        })
        .collect()
}

/// Asserts that `dir` holds no temporary file (`*.tmp`) and no `lock`.
pub fn assert_no_leftovers(dir: &Path) {
    let leftovers: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp") || n == "lock")
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

/// Starts `command` (stdout discarded, stderr to `stderr`), a run training under `out`, and returns
/// the child once the run has written `validations` curve rows (asserts that this takes less than
/// 300 s and that the child is still running).
pub fn spawn_until_validations(
    mut command: Command,
    stderr: Stdio,
    out: &Path,
    validations: usize,
) -> Child {
    let mut child = command
        .stdout(Stdio::null())
        .stderr(stderr)
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(300);
    loop {
        let written = std::fs::read_dir(out)
            .ok()
            .and_then(|mut d| d.next())
            .and_then(|e| read_parquet::<CurveRow>(&e.ok()?.path().join("curves.parquet")).ok())
            .map_or(0, |rows| rows.len());
        if written >= validations {
            return child;
        }
        assert!(
            Instant::now() < deadline,
            "fewer than {validations} validations in 300 s"
        );
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before its validation {validations}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}
