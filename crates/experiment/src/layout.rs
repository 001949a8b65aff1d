//! A run's directory on disk, its status, and atomic writes.
//!
//! ```text
//! OUT/<run_id>/
//!   config.toml               the resolved config (RunConfig::to_toml_string)
//!   status                    running | done | early_stopped | diverged (one word and a newline)
//!   checkpoint.safetensors    latest training state (parameters, Adam moments, generators, ...)
//!   best.safetensors          the best parameters so far (PyTorch names and layouts)
//!   curves.parquet            one row per validation
//!   metrics.parquet           one row per (condition, lesion), written once the run is evaluated
//!   trajectories.parquet      a few evaluation trials, for figures
//! ```
//!
//! Every file is written whole to a temporary file in the same directory, synced, renamed over the
//! target, and the directory synced, so a killed run (or a machine that loses power) leaves either
//! the old or the new version, never a torn one.

use std::fmt;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::str::FromStr;

/// The state of a run (docs/protocol.md §3).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum RunStatus {
    /// Training has started and not finished (or the process died).
    Running,
    /// Training reached `max_updates`.
    Done,
    /// Training stopped because the validation loss stopped improving.
    EarlyStopped,
    /// A non-finite loss or gradient stopped training.
    Diverged,
}

impl RunStatus {
    /// Every status's spelling, in order.
    pub const NAMES: &'static [&'static str] = &["running", "done", "early_stopped", "diverged"];

    /// The status's spelling on disk and in the metrics.
    pub fn as_str(self) -> &'static str {
        match self {
            RunStatus::Running => "running",
            RunStatus::Done => "done",
            RunStatus::EarlyStopped => "early_stopped",
            RunStatus::Diverged => "diverged",
        }
    }

    /// Whether training is over (the run is evaluated or to be evaluated, and never retrained).
    pub fn is_finished(self) -> bool {
        self != RunStatus::Running
    }
}

impl fmt::Display for RunStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for RunStatus {
    type Err = String;

    fn from_str(text: &str) -> Result<Self, String> {
        match text.trim() {
            "running" => Ok(RunStatus::Running),
            "done" => Ok(RunStatus::Done),
            "early_stopped" => Ok(RunStatus::EarlyStopped),
            "diverged" => Ok(RunStatus::Diverged),
            other => Err(format!(
                "unknown run status {other:?}; expected one of {}",
                RunStatus::NAMES.join(", ")
            )),
        }
    }
}

/// The paths of one run's files (see the module docs).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RunPaths {
    /// `OUT/<run_id>`.
    pub dir: PathBuf,
}

impl RunPaths {
    /// The directory of run `run_id` under `out`.
    pub fn new(out: &Path, run_id: &str) -> Self {
        Self {
            dir: out.join(run_id),
        }
    }

    /// `config.toml`.
    pub fn config(&self) -> PathBuf {
        self.dir.join("config.toml")
    }
    /// `status`.
    pub fn status(&self) -> PathBuf {
        self.dir.join("status")
    }
    /// `checkpoint.safetensors`.
    pub fn checkpoint(&self) -> PathBuf {
        self.dir.join("checkpoint.safetensors")
    }
    /// `best.safetensors`.
    pub fn best(&self) -> PathBuf {
        self.dir.join("best.safetensors")
    }
    /// `curves.parquet`.
    pub fn curves(&self) -> PathBuf {
        self.dir.join("curves.parquet")
    }
    /// `metrics.parquet`.
    pub fn metrics(&self) -> PathBuf {
        self.dir.join("metrics.parquet")
    }
    /// `trajectories.parquet`.
    pub fn trajectories(&self) -> PathBuf {
        self.dir.join("trajectories.parquet")
    }
    /// `extended_from`: for a run that continued a shorter run's training (`--extend-from`), that
    /// run's directory and the update it had reached.
    pub fn extended_from(&self) -> PathBuf {
        self.dir.join("extended_from")
    }

    /// The status on disk; `Ok(None)` when the run has no status file yet.
    ///
    /// # Errors
    /// An unreadable or malformed status file (the message names the path).
    pub fn read_status(&self) -> Result<Option<RunStatus>, String> {
        match std::fs::read_to_string(self.status()) {
            Ok(text) => text
                .parse()
                .map(Some)
                .map_err(|e| format!("{}: {e}", self.status().display())),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(format!("cannot read {}: {e}", self.status().display())),
        }
    }

    /// Writes the status atomically.
    ///
    /// # Errors
    /// I/O failures.
    pub fn write_status(&self, status: RunStatus) -> std::io::Result<()> {
        atomic_write(&self.status(), format!("{status}\n").as_bytes())
    }
}

/// The temporary sibling a file is written to before it is renamed over `path`.
pub fn temporary_path(path: &Path) -> PathBuf {
    let mut name = path
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    name.push(format!(".{}.tmp", std::process::id()));
    path.with_file_name(name)
}

/// Creates the temporary file `tmp` afresh, never through a symbolic link: whatever has that name
/// (a stale temporary of a killed writer, a symbolic link planted in a run directory) is removed
/// first (a link itself, not its target), and the file is created exclusively (`O_CREAT|O_EXCL`,
/// which does not follow a link), with mode 0666 less the umask.
///
/// # Errors
/// I/O failures, including something created at `tmp` between the removal and the creation.
pub fn create_temporary(tmp: &Path) -> std::io::Result<std::fs::File> {
    match std::fs::remove_file(tmp) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(e),
    }
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(tmp)
}

/// Writes `bytes` to `path` atomically: to a temporary file in the same directory
/// ([`create_temporary`]), flushed to disk, then renamed over `path` (creating the parent
/// directory if needed), then the directory synced. The rename replaces whatever `path` named (a
/// symbolic link included) without writing through it. The file is created with mode 0666 less
/// the umask (0644 under the usual 022).
///
/// # Errors
/// I/O failures; the temporary file is removed on failure.
pub fn atomic_write(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    atomic_write_with(path, |tmp| {
        let mut file = create_temporary(tmp)?;
        file.write_all(bytes)
    })
}

/// Like [`atomic_write`], for writers that need a path (e.g. a library that saves to a file):
/// `write` fills the temporary path, which is then synced, renamed over `path`, and the directory
/// synced.
///
/// # Errors
/// The error of `write`, or I/O failures; the temporary file is removed on failure.
pub fn atomic_write_with<E>(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<(), E>,
) -> Result<(), E>
where
    E: From<std::io::Error>,
{
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)?;
    }
    let tmp = temporary_path(path);
    // A stale temporary or a planted link is removed, so that `write` creates a file of its own.
    match std::fs::remove_file(&tmp) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(E::from(e)),
    }
    let result = write(&tmp).and_then(|()| {
        std::fs::File::open(&tmp)
            .and_then(|f| f.sync_all())
            .and_then(|()| std::fs::rename(&tmp, path))
            .map_err(E::from)
    });
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result?;
    sync_dir(parent_dir(path)).map_err(E::from)
}

/// The directory holding `path` (`.` for a bare file name).
fn parent_dir(path: &Path) -> &Path {
    path.parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

/// Syncs directory `dir`, so that the renames and creations in it survive a crash.
///
/// # Errors
/// I/O failures opening or syncing it.
pub fn sync_dir(dir: &Path) -> std::io::Result<()> {
    std::fs::File::open(dir)?.sync_all()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn status_round_trips_and_rejects_garbage() {
        for name in RunStatus::NAMES {
            let status: RunStatus = name.parse().unwrap();
            assert_eq!(status.as_str(), *name);
        }
        assert!("finished".parse::<RunStatus>().is_err());
        assert!(!RunStatus::Running.is_finished());
        assert!(RunStatus::Diverged.is_finished());
    }

    #[test]
    fn atomic_write_replaces_whole_files_and_leaves_no_temporaries() {
        let dir = std::env::temp_dir().join(format!("experiment-layout-{}", std::process::id()));
        let paths = RunPaths::new(&dir, "run-a");
        assert_eq!(paths.read_status().unwrap(), None);
        paths.write_status(RunStatus::Running).unwrap();
        paths.write_status(RunStatus::EarlyStopped).unwrap();
        assert_eq!(paths.read_status().unwrap(), Some(RunStatus::EarlyStopped));
        let failed: std::io::Result<()> = atomic_write_with(&paths.config(), |tmp| {
            std::fs::write(tmp, b"partial")?;
            Err(std::io::Error::other("killed"))
        });
        assert!(failed.is_err());
        assert!(!paths.config().exists());
        let leftovers: Vec<_> = std::fs::read_dir(&paths.dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .filter(|n| n.to_string_lossy().ends_with(".tmp"))
            .collect();
        assert!(leftovers.is_empty(), "{leftovers:?}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
