//! Helpers shared by the trainer's integration tests (each test file includes this module and
//! uses what it needs).
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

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

/// Runs the trainer binary with `args`, one tensor thread, and returns its output.
pub fn trainer(args: &[&str]) -> Output {
    Command::new(TRAINER)
        .args(args)
        .env("RAYON_NUM_THREADS", "1")
        .output()
        .expect("trainer runs")
}

/// Process output as text.
pub fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// The repository's `configs/` directory.
pub fn configs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs")
}

/// A finished [`TINY`] run of `configs/CONFIG` at `seed` under `out`, with the `extra` arguments
/// (e.g. `--set` overrides), and its directory (asserts the training succeeded and is the only
/// run under `out`).
pub fn tiny_run(config: &str, seed: &str, out: &Path, extra: &[&str]) -> PathBuf {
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
    let output = trainer(&args);
    assert!(output.status.success(), "{}", text(&output.stderr));
    run_dir(out)
}
