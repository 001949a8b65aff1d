//! An exclusive lock on a run directory, so that two processes never train the same run at once
//! (two sweeps started by mistake, an orphaned worker, a SLURM task requeued while its first copy
//! still runs).
//!
//! The lock is a file `OUT/<run_id>/lock` created with `create_new`, holding the owner's pid and
//! host name, and refreshed (rewritten) by the owner every [`HEARTBEAT`]. A lock is stale, and is
//! taken over, when its owner is known to be dead: on the same host, no such process or a zombie
//! (checked through `/proc/<pid>/stat`); on another host (a shared file system), no heartbeat for
//! [`STALE_AFTER`]. The file is removed when the [`RunLock`] is dropped.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, SystemTime};

/// How often the owner rewrites its lock file.
pub const HEARTBEAT: Duration = Duration::from_secs(20);
/// A lock from another host without a heartbeat for this long is stale.
pub const STALE_AFTER: Duration = Duration::from_secs(120);

/// Why a run could not be locked.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    /// Another live process holds the lock.
    #[error("run directory {dir} is in use by process {pid} on {host}")]
    Held {
        dir: PathBuf,
        pid: u32,
        host: String,
    },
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
    stop: Arc<AtomicBool>,
}

/// This machine's host name (Linux), or `unknown`.
fn host_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|h| h.trim().to_string())
        .ok()
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "unknown".to_string())
}

/// Whether process `pid` of this host is running (a zombie, exited but not reaped, is not).
fn process_is_alive(pid: u32) -> bool {
    if pid == std::process::id() {
        return true;
    }
    if !Path::new("/proc/self/stat").exists() {
        // Without /proc we cannot tell; assume alive (refusing is safer than sharing).
        return true;
    }
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        // The state is the first field after the parenthesised command name.
        Ok(stat) => stat
            .rsplit_once(')')
            .and_then(|(_, rest)| rest.split_whitespace().next())
            .is_some_and(|state| state != "Z" && state != "X"),
        Err(_) => false,
    }
}

fn is_stale(path: &Path, contents: &str) -> bool {
    let mut fields = contents.split_whitespace();
    let pid = fields.next().and_then(|p| p.parse::<u32>().ok());
    let host = fields.next();
    match (pid, host) {
        (Some(pid), Some(host)) if host == host_name() => !process_is_alive(pid),
        (Some(_), Some(_)) => std::fs::metadata(path)
            .and_then(|m| m.modified())
            .ok()
            .and_then(|modified| SystemTime::now().duration_since(modified).ok())
            .is_some_and(|age| age > STALE_AFTER),
        // A lock written before host names were recorded: judge the pid locally.
        (Some(pid), None) => !process_is_alive(pid),
        // Torn or empty: its writer died mid-write.
        _ => true,
    }
}

impl RunLock {
    /// Takes the lock of run directory `dir` (created if missing) and starts its heartbeat.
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
        let record = format!("{} {}\n", std::process::id(), host_name());
        for _ in 0..2 {
            match std::fs::File::create_new(&path) {
                Ok(mut file) => {
                    file.write_all(record.as_bytes()).map_err(io)?;
                    let stop = Arc::new(AtomicBool::new(false));
                    spawn_heartbeat(path.clone(), record, stop.clone());
                    return Ok(Self { path, stop });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let contents = std::fs::read_to_string(&path).unwrap_or_default();
                    if !is_stale(&path, &contents) {
                        let mut fields = contents.split_whitespace();
                        return Err(LockError::Held {
                            dir: dir.to_path_buf(),
                            pid: fields.next().and_then(|p| p.parse().ok()).unwrap_or(0),
                            host: fields.next().unwrap_or("this host").to_string(),
                        });
                    }
                    std::fs::remove_file(&path).map_err(io)?;
                }
                Err(e) => return Err(io(e)),
            }
        }
        Err(io(std::io::Error::other(
            "the lock was re-created by another process while taking over a stale one",
        )))
    }
}

/// Rewrites the lock file every [`HEARTBEAT`] until `stop` is set (its mtime is the heartbeat).
fn spawn_heartbeat(path: PathBuf, record: String, stop: Arc<AtomicBool>) {
    std::thread::spawn(move || {
        let tick = Duration::from_millis(500);
        let mut since = Duration::ZERO;
        while !stop.load(Ordering::Relaxed) {
            std::thread::sleep(tick);
            since += tick;
            if since >= HEARTBEAT {
                since = Duration::ZERO;
                if !stop.load(Ordering::Relaxed) {
                    let _ = std::fs::write(&path, &record);
                }
            }
        }
    });
}

impl Drop for RunLock {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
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
        // A pid that cannot be alive (above the kernel's pid_max of 2^22), on this host.
        std::fs::write(dir.join("lock"), format!("4194304999 {}\n", host_name())).unwrap();
        drop(RunLock::acquire(&dir).unwrap());
        // A torn lock.
        std::fs::write(dir.join("lock"), "").unwrap();
        drop(RunLock::acquire(&dir).unwrap());
        // A fresh lock from another host is respected.
        std::fs::write(dir.join("lock"), "12 some-other-node\n").unwrap();
        assert!(matches!(
            RunLock::acquire(&dir),
            Err(LockError::Held { .. })
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_zombie_is_not_alive() {
        // A child that exits and is not yet reaped is a zombie until `wait`.
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let pid = child.id();
        let deadline = std::time::Instant::now() + Duration::from_secs(10);
        while process_is_alive(pid) {
            assert!(
                std::time::Instant::now() < deadline,
                "child {pid} never exited"
            );
            std::thread::sleep(Duration::from_millis(10));
        }
        assert!(
            Path::new(&format!("/proc/{pid}")).exists(),
            "zombie still listed"
        );
        child.wait().unwrap();
        assert!(!process_is_alive(pid));
        assert!(process_is_alive(std::process::id()));
    }
}
