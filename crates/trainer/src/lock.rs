//! An exclusive lock on a run directory, so that two processes never train the same run at once
//! (two sweeps started by mistake, an orphaned worker, a SLURM task requeued while its first copy
//! still runs).
//!
//! The lock is a file `OUT/<run_id>/lock` created with `create_new` and holding the owner's pid. A
//! lock whose owner is no longer alive (checked through `/proc/<pid>` on Linux) is stale and is
//! taken over; the file is removed when the [`RunLock`] is dropped.

use std::io::Write;
use std::path::{Path, PathBuf};

/// Why a run could not be locked.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    /// Another live process holds the lock.
    #[error("run directory {dir} is in use by process {pid}")]
    Held { dir: PathBuf, pid: u32 },
    /// The lock file could not be created or read.
    #[error("cannot lock {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

/// A held lock; released on drop.
#[derive(Debug)]
pub struct RunLock {
    path: PathBuf,
}

fn process_is_alive(pid: u32) -> bool {
    if pid == std::process::id() {
        return true;
    }
    if Path::new("/proc/self").exists() {
        Path::new(&format!("/proc/{pid}")).exists()
    } else {
        // Without /proc we cannot tell; assume alive (refusing is safer than sharing).
        true
    }
}

impl RunLock {
    /// Takes the lock of run directory `dir` (created if missing).
    ///
    /// # Errors
    /// [`LockError::Held`] when a live process holds it; [`LockError::Io`] otherwise.
    pub fn acquire(dir: &Path) -> Result<Self, LockError> {
        let path = dir.join("lock");
        let io = |source| LockError::Io {
            path: path.clone(),
            source,
        };
        std::fs::create_dir_all(dir).map_err(io)?;
        for _ in 0..2 {
            match std::fs::File::create_new(&path) {
                Ok(mut file) => {
                    writeln!(file, "{}", std::process::id()).map_err(io)?;
                    return Ok(Self { path });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let owner = std::fs::read_to_string(&path)
                        .ok()
                        .and_then(|t| t.trim().parse::<u32>().ok());
                    match owner {
                        Some(pid) if process_is_alive(pid) => {
                            return Err(LockError::Held {
                                dir: dir.to_path_buf(),
                                pid,
                            })
                        }
                        // Stale (dead owner) or torn (empty) lock: remove and retry once.
                        _ => std::fs::remove_file(&path).map_err(io)?,
                    }
                }
                Err(e) => return Err(io(e)),
            }
        }
        Err(io(std::io::Error::other(
            "the lock was re-created by another process while taking over a stale one",
        )))
    }
}

impl Drop for RunLock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn held_locks_refuse_and_stale_locks_are_taken_over() {
        let dir = std::env::temp_dir().join(format!("trainer-lock-{}", std::process::id()));
        let lock = RunLock::acquire(&dir).unwrap();
        assert!(matches!(
            RunLock::acquire(&dir),
            Err(LockError::Held { .. })
        ));
        drop(lock);
        assert!(!dir.join("lock").exists());
        // A pid that cannot be alive (above the kernel's pid_max of 2^22).
        std::fs::write(dir.join("lock"), "4194304999\n").unwrap();
        let lock = RunLock::acquire(&dir).unwrap();
        drop(lock);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
