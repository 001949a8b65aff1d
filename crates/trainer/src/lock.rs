//! An exclusive lock on a run directory, so that two processes never train the same run at once
//! (two sweeps started by mistake, an orphaned worker, a SLURM task requeued while its first copy
//! still runs).
//!
//! The lock is an OS advisory lock (`flock(2)`, through [`std::fs::File::try_lock`]) on the file
//! `OUT/<run_id>/lock`, held through an open file for as long as the [`RunLock`] lives. The kernel
//! grants it to one open file at a time, whatever the interleaving of simultaneous starts, and
//! drops it when its owner exits in any way (SIGKILL included): a lock is never stale while its
//! owner lives and never outlives it, so there is no heartbeat and no guessing from pids. The
//! file's content (the owner's pid and host name) is only for the message of a refused start.
//!
//! Release: the owner removes the file while it still holds the lock, then closes it. Another
//! process that opened the file just before the removal can lock it just after, on a file that no
//! longer has a name; so after locking, [`RunLock::acquire`] checks that the path still names the
//! very file it locked (same device and inode) and otherwise starts again. Only the owner removes
//! the file.
//!
//! A run directory that is a symbolic link, or holds one (or a device, FIFO or socket), is refused
//! before anything is opened in it: git stores symbolic links, landed run directories come from
//! git, and a link named `lock` (or `status`, …) would otherwise make the trainer write through it,
//! outside `--out`. The lock file is opened with `O_NOFOLLOW` besides, and every other file is
//! written to a fresh temporary file renamed into place ([`experiment::atomic_write`]), which
//! never writes through a link.
//!
//! On a shared file system the lock is as good as the file system's `flock`: Linux NFS clients
//! map it to NFS byte-range locks, which the server enforces across hosts; a mount without lock
//! support makes [`RunLock::acquire`] fail with the file named rather than run unlocked.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, SeekFrom, Write};
use std::os::unix::fs::{MetadataExt, OpenOptionsExt};
use std::path::{Path, PathBuf};

/// Attempts at locking a file that another process keeps removing (its owner releasing it) before
/// [`RunLock::acquire`] gives up.
const ATTEMPTS: usize = 100;

/// Why a run could not be locked.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    /// Another live process holds the lock.
    #[error("run directory {} is in use by {holder}", dir.display())]
    Held {
        /// The run directory.
        dir: PathBuf,
        /// Who holds it: `process PID on HOST`, or `another process` before it wrote its record.
        holder: String,
    },
    /// The run directory is a symbolic link or holds something that is not a regular file or a
    /// directory: nothing is opened in it.
    #[error("{} is {what}: a run directory and its files must be its own (remove it, or start the run over in another --out)", path.display())]
    Unsafe {
        /// The offending path.
        path: PathBuf,
        /// What it is (`a symbolic link`, `not a regular file`).
        what: &'static str,
    },
    /// The lock file could not be created, locked or written.
    #[error("cannot lock {}", path.display())]
    Io {
        /// The lock file.
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

/// A held lock; released on drop.
#[derive(Debug)]
pub struct RunLock {
    path: PathBuf,
    file: File,
}

/// This machine's host name (Linux), or `unknown`.
fn host_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|h| h.trim().to_string())
        .ok()
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "unknown".to_string())
}

/// The holder named by a lock file's record (`PID HOST`).
fn describe_holder(record: &str) -> String {
    let mut fields = record.split_whitespace();
    match (
        fields.next().and_then(|p| p.parse::<u32>().ok()),
        fields.next(),
    ) {
        (Some(pid), Some(host)) => format!("process {pid} on {host}"),
        (Some(pid), None) => format!("process {pid}"),
        _ => "another process".to_string(),
    }
}

/// Whether `path` names the file `file` is open on.
fn names_file(path: &Path, file: &File) -> std::io::Result<bool> {
    let held = file.metadata()?;
    match std::fs::metadata(path) {
        Ok(named) => Ok(named.dev() == held.dev() && named.ino() == held.ino()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(false),
        Err(e) => Err(e),
    }
}

/// What is wrong with `path` as (part of) a run directory, judged without following links.
fn unsafe_kind(file_type: std::fs::FileType) -> Option<&'static str> {
    if file_type.is_symlink() {
        Some("a symbolic link")
    } else if !file_type.is_file() && !file_type.is_dir() {
        Some("not a regular file")
    } else {
        None
    }
}

/// Refuses a run directory `dir` that is a symbolic link, or any entry of it that is one (or a
/// device, FIFO or socket). A missing `dir` passes.
///
/// # Errors
/// [`LockError::Unsafe`] naming the path; [`LockError::Io`] when `dir` cannot be listed.
pub fn check_run_dir(dir: &Path) -> Result<(), LockError> {
    let io = |source| LockError::Io {
        path: dir.to_path_buf(),
        source,
    };
    match std::fs::symlink_metadata(dir) {
        Ok(meta) if meta.file_type().is_symlink() => {
            return Err(LockError::Unsafe {
                path: dir.to_path_buf(),
                what: "a symbolic link",
            })
        }
        Ok(_) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(io(e)),
    }
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let entry = entry.map_err(io)?;
        if let Some(what) = unsafe_kind(entry.file_type().map_err(io)?) {
            return Err(LockError::Unsafe {
                path: entry.path(),
                what,
            });
        }
    }
    Ok(())
}

impl RunLock {
    /// Takes the lock of run directory `dir` (created if missing).
    ///
    /// # Errors
    /// [`LockError::Unsafe`] for a run directory that is or holds a symbolic link
    /// ([`check_run_dir`]); [`LockError::Held`] when another process holds it; [`LockError::Io`]
    /// otherwise (including a file system without lock support).
    pub fn acquire(dir: &Path) -> Result<Self, LockError> {
        let path = dir.join("lock");
        let io = |source| LockError::Io {
            path: path.clone(),
            source,
        };
        check_run_dir(dir)?;
        std::fs::create_dir_all(dir).map_err(io)?;
        for _ in 0..ATTEMPTS {
            let mut file = OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .custom_flags(libc::O_NOFOLLOW)
                .open(&path)
                .map_err(io)?;
            match file.try_lock() {
                Ok(()) => {}
                Err(TryLockError::WouldBlock) => {
                    let mut record = String::new();
                    let _ = file.read_to_string(&mut record);
                    return Err(LockError::Held {
                        dir: dir.to_path_buf(),
                        holder: describe_holder(&record),
                    });
                }
                Err(TryLockError::Error(e)) => return Err(io(e)),
            }
            // Locked; but if its owner removed the file in between, this is a nameless file.
            if !names_file(&path, &file).map_err(io)? {
                continue;
            }
            let record = format!("{} {}\n", std::process::id(), host_name());
            file.set_len(0).map_err(io)?;
            file.seek(SeekFrom::Start(0)).map_err(io)?;
            file.write_all(record.as_bytes()).map_err(io)?;
            return Ok(Self { path, file });
        }
        Err(io(std::io::Error::other(
            "the lock file kept being removed by its owners while this process tried to take it",
        )))
    }
}

impl Drop for RunLock {
    fn drop(&mut self) {
        // Still ours (nobody else removes a locked file); remove it before the lock goes with the
        // file's closing.
        if names_file(&self.path, &self.file).unwrap_or(false) {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("trainer-lock-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    #[test]
    fn a_held_lock_refuses_and_names_its_holder() {
        let dir = scratch("held");
        let lock = RunLock::acquire(&dir).unwrap();
        match RunLock::acquire(&dir) {
            Err(LockError::Held { holder, .. }) => {
                assert_eq!(
                    holder,
                    format!("process {} on {}", std::process::id(), host_name())
                )
            }
            other => panic!("a second lock was not refused: {other:?}"),
        }
        drop(lock);
        assert!(
            !dir.join("lock").exists(),
            "the lock file outlived its lock"
        );
        drop(RunLock::acquire(&dir).unwrap());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_lock_file_nobody_holds_is_taken_whatever_it_says() {
        let dir = scratch("left");
        std::fs::create_dir_all(&dir).unwrap();
        // Left by a killed owner (the kernel dropped its lock), torn, or from another host.
        for record in [
            format!("4194304999 {}\n", host_name()),
            String::new(),
            "12 other-node\n".into(),
        ] {
            std::fs::write(dir.join("lock"), &record).unwrap();
            let lock = RunLock::acquire(&dir).unwrap();
            assert_eq!(
                std::fs::read_to_string(dir.join("lock")).unwrap(),
                format!("{} {}\n", std::process::id(), host_name())
            );
            drop(lock);
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn dropping_a_lock_never_removes_another_owners_file() {
        let dir = scratch("other");
        let lock = RunLock::acquire(&dir).unwrap();
        // Someone removed the file by hand and another process locked a new one.
        std::fs::remove_file(dir.join("lock")).unwrap();
        let other = RunLock::acquire(&dir).unwrap();
        drop(lock);
        assert!(
            dir.join("lock").exists(),
            "the first owner removed the second's lock"
        );
        assert!(matches!(
            RunLock::acquire(&dir),
            Err(LockError::Held { .. })
        ));
        drop(other);
        assert!(!dir.join("lock").exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_lock_on_a_removed_file_is_not_kept() {
        // A file opened before its owner removed it: locking it must not count as the lock.
        let dir = scratch("removed");
        let lock = RunLock::acquire(&dir).unwrap();
        let early = File::open(dir.join("lock")).unwrap();
        drop(lock);
        early.try_lock().unwrap();
        assert!(!names_file(&dir.join("lock"), &early).unwrap());
        let fresh = RunLock::acquire(&dir).unwrap();
        assert!(names_file(&dir.join("lock"), &fresh.file).unwrap());
        drop(fresh);
        drop(early);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
