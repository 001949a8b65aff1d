//! Running a sweep's runs: one by index (a SLURM array task), a shard in this process, or all of
//! them on J local worker processes. Finished runs are skipped, so every mode is safe to
//! interrupt and restart; a run directory's lock keeps two processes off the same run, and a run
//! busy in another process is reported as busy (left to that process), not as failed. A stop
//! signal ([`crate::preemption`]) ends the mode cleanly: the current run checkpoints and the
//! remaining runs are not started (a `--jobs` parent passes the signal on to its workers).

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::time::Duration;

use experiment::{RunPaths, RunStatus, SweepRun, SweepSpec};

use crate::error::TrainError;
use crate::finished::metrics_readable;
use crate::lock::RunLock;
use crate::preemption::{self, EXIT_INTERRUPTED};
use crate::run::{run, RunOptions, RunOutcome};

/// The exit code of `trainer` and `trainer sweep --index` when the run is busy: another live
/// process holds its lock, and nothing was done (docs/running.md, "Exit codes").
pub const EXIT_BUSY: u8 = 4;

/// Environment variable through which a sweep parent tells its workers its pid: a worker whose
/// parent dies stops too (its run resumes from the checkpoint when the sweep is restarted).
pub const PARENT_PID_ENV: &str = "BILATERAL_MOTOR_SWEEP_PARENT";

/// A shard `I/N`: the runs whose index is I modulo N (0-based).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// I, in 0..N.
    pub index: usize,
    /// N ≥ 1.
    pub count: usize,
}

impl std::str::FromStr for Shard {
    type Err = String;

    fn from_str(text: &str) -> Result<Self, String> {
        let bad = || format!("shard `{text}` is not of the form I/N with 0 <= I < N");
        let (i, n) = text.split_once('/').ok_or_else(bad)?;
        let index: usize = i.trim().parse().map_err(|_| bad())?;
        let count: usize = n.trim().parse().map_err(|_| bad())?;
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Self { index, count })
    }
}

/// One line of `--list`: the run's index, id and overrides.
pub fn list_line(run: &SweepRun) -> String {
    let overrides: Vec<String> = run
        .overrides
        .iter()
        .map(|(k, v)| format!("{k}={v}"))
        .collect();
    format!("{}\t{}\t{}", run.index, run.run_id, overrides.join(" "))
}

/// Where one run of a sweep stands under an output directory, as `trainer sweep --status`
/// reports it: what a start of the sweep would do with it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum RunState {
    /// Final status and `metrics.parquet` present: skipped by every mode.
    Finished(RunStatus),
    /// A final status without a readable `metrics.parquet` (an interrupted or damaged run
    /// directory): evaluated again from its checkpoint.
    Incomplete(RunStatus),
    /// Unfinished, with a checkpoint: continues from it.
    Resumable,
    /// A run directory without a checkpoint: trains from update 0.
    NoCheckpoint,
    /// No run directory.
    NotStarted,
    /// The directory's `config.toml` is another config (every mode refuses the run).
    Conflict,
    /// The status file cannot be read or names no status.
    Unreadable(String),
}

impl std::fmt::Display for RunState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RunState::Finished(status) => write!(f, "finished ({status})"),
            RunState::Incomplete(status) => {
                write!(
                    f,
                    "incomplete (status {status} but no readable metrics.parquet)"
                )
            }
            RunState::Resumable => write!(f, "resumes from its checkpoint"),
            RunState::NoCheckpoint => write!(f, "started, no checkpoint: trains from update 0"),
            RunState::NotStarted => write!(f, "not started"),
            RunState::Conflict => write!(f, "conflict: its directory holds another config"),
            RunState::Unreadable(why) => write!(f, "unreadable status: {why}"),
        }
    }
}

/// The state of `run` under `out` (reads the run directory, writes nothing).
pub fn run_state(out: &Path, run: &SweepRun) -> RunState {
    let paths = RunPaths::new(out, &run.run_id);
    if !paths.dir.is_dir() {
        return RunState::NotStarted;
    }
    match experiment::read_config_text(&paths.config()) {
        Ok(existing) if existing != run.config.to_toml_string() => return RunState::Conflict,
        Ok(_) => {}
        Err(_) if !paths.status().exists() && !paths.checkpoint().exists() => {
            return RunState::NotStarted
        }
        Err(_) => {}
    }
    match paths.read_status() {
        Err(why) => RunState::Unreadable(why),
        Ok(Some(status)) if status.is_finished() && metrics_readable(&paths) => {
            RunState::Finished(status)
        }
        Ok(Some(status)) if status.is_finished() => RunState::Incomplete(status),
        Ok(_) if paths.checkpoint().exists() => RunState::Resumable,
        Ok(_) => RunState::NoCheckpoint,
    }
}

/// One line of `--status`: the run's index, id and [`RunState`].
pub fn status_line(run: &SweepRun, state: &RunState) -> String {
    format!("{}\t{}\t{state}", run.index, run.run_id)
}

/// Whether a run is finished: its status is final and its results (`metrics.parquet`) exist and
/// are readable.
pub fn is_finished(out: &Path, run: &SweepRun) -> bool {
    let paths = RunPaths::new(out, &run.run_id);
    matches!(paths.read_status(), Ok(Some(status)) if status.is_finished())
        && metrics_readable(&paths)
}

/// Whether every run of `runs` is finished under `out` ([`is_finished`]).
pub fn all_finished(out: &Path, runs: &[SweepRun]) -> bool {
    runs.iter().all(|r| is_finished(out, r))
}

/// The sweep's run at `index`.
///
/// # Errors
/// [`TrainError::IndexOutOfRange`] for an index past the end (a usage error).
pub fn run_at(spec: &SweepSpec, index: usize) -> Result<SweepRun, TrainError> {
    let runs = spec.runs()?;
    let total = runs.len();
    runs.into_iter()
        .nth(index)
        .ok_or(TrainError::IndexOutOfRange { index, total })
}

/// Stops this process when the sweep parent that started it is gone (checked every second).
pub fn exit_with_parent() {
    let Some(parent) = std::env::var(PARENT_PID_ENV)
        .ok()
        .and_then(|p| p.parse::<u32>().ok())
    else {
        return;
    };
    std::thread::spawn(move || loop {
        if std::os::unix::process::parent_id() != parent {
            eprintln!(
                "sweep parent {parent} is gone; stopping (the run resumes from its checkpoint)"
            );
            std::process::exit(3);
        }
        std::thread::sleep(Duration::from_secs(1));
    });
}

/// How [`run_sequentially`] ended.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct SequentialSummary {
    /// Runs that failed, by index.
    pub failed: Vec<usize>,
    /// Runs busy in another process, by index (left to it).
    pub busy: Vec<usize>,
    /// Whether a stop signal ended the sequence (the run it interrupted is checkpointed; later runs
    /// were not started).
    pub interrupted: bool,
    /// Whether every run of the sequence was finished when it ended.
    pub all_finished: bool,
}

impl SequentialSummary {
    /// The process's exit code: [`EXIT_INTERRUPTED`] when a stop signal ended it with a run
    /// unfinished, else 1 when a run failed, else (for a single run) [`EXIT_BUSY`] when it was busy,
    /// else 0. A signal that arrived when every run was finished changes nothing.
    pub fn exit_code(&self, single_run: bool) -> u8 {
        if self.interrupted && !self.all_finished {
            EXIT_INTERRUPTED
        } else if !self.failed.is_empty() {
            1
        } else if single_run && !self.busy.is_empty() {
            EXIT_BUSY
        } else {
            0
        }
    }
}

/// Runs `runs` one after another in this process (errors are printed with the run id, and the
/// next run is tried; a stop signal ends the sequence).
pub fn run_sequentially(runs: &[SweepRun], options: &RunOptions) -> SequentialSummary {
    let mut summary = SequentialSummary::default();
    for sweep_run in runs {
        if preemption::requested().is_some() {
            summary.interrupted = true;
            break;
        }
        // Every line names the run.
        let say = |what: std::fmt::Arguments| {
            eprintln!("run {} {}: {what}", sweep_run.index, sweep_run.run_id)
        };
        match run(&sweep_run.config, options) {
            Ok(RunOutcome::AlreadyFinished(status)) => say(format_args!("already {status}")),
            Ok(RunOutcome::Finished(status)) => say(format_args!("{status}")),
            Ok(RunOutcome::Interrupted { signal, update }) => {
                say(format_args!(
                    "stopped by {signal} at update {update} (checkpointed)"
                ));
                summary.interrupted = true;
                break;
            }
            Err(e) if e.is_busy() => {
                say(format_args!(
                    "busy, left to that process: {}",
                    experiment::error_chain(&e)
                ));
                summary.busy.push(sweep_run.index);
            }
            Err(e) => {
                say(format_args!("FAILED: {}", experiment::error_chain(&e)));
                summary.failed.push(sweep_run.index);
            }
        }
    }
    summary.all_finished = all_finished(&options.out, runs);
    summary
}

/// How a local multi-process sweep ended.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct LocalSummary {
    /// Runs finished before this sweep started.
    pub skipped: usize,
    /// Runs this sweep finished.
    pub finished: usize,
    /// Runs whose worker failed, by index.
    pub failed: Vec<usize>,
    /// Runs busy in another process (their worker found them locked), by index.
    pub busy: Vec<usize>,
    /// Whether a stop signal ended the sweep (passed on to the workers, which checkpointed).
    pub interrupted: bool,
    /// Whether every run of the sweep was finished when it ended.
    pub all_finished: bool,
}

impl LocalSummary {
    /// The process's exit code: [`EXIT_INTERRUPTED`] when a stop signal ended the sweep with a
    /// run unfinished, else 1 when a run failed, else 0. A signal that arrived when every run was
    /// finished changes nothing.
    pub fn exit_code(&self) -> u8 {
        if self.interrupted && !self.all_finished {
            EXIT_INTERRUPTED
        } else if self.failed.is_empty() {
            0
        } else {
            1
        }
    }
}

/// Runs every unfinished run of the sweep in `config` on `jobs` worker processes of this binary
/// (`trainer sweep --config FILE --index N --out DIR --threads 1`, plus `--force` and
/// `--extend-from DIR` as in `options`), each single-threaded.
///
/// # Errors
/// A sweep that cannot be expanded or a worker that cannot be started.
pub fn run_local(
    config: &Path,
    spec: &SweepSpec,
    options: &RunOptions,
    jobs: usize,
) -> Result<LocalSummary, TrainError> {
    let (out, force) = (options.out.as_path(), options.force);
    let runs = spec.runs()?;
    let mut summary = LocalSummary::default();
    let mut queue: VecDeque<&SweepRun> = VecDeque::new();
    for r in &runs {
        if !force && is_finished(out, r) {
            // A worker stopped between writing the final status and releasing its lock leaves a
            // stale lock that no later run of this directory would clear: take it over and drop it
            // (a lock held by a live process is left alone).
            drop(RunLock::acquire(&RunPaths::new(out, &r.run_id).dir));
            summary.skipped += 1;
        } else {
            queue.push_back(r);
        }
    }
    eprintln!(
        "sweep {}: {} runs, {} finished already, {} to run on {jobs} worker(s)",
        config.display(),
        runs.len(),
        summary.skipped,
        queue.len()
    );
    let exe = std::env::current_exe().map_err(|source| TrainError::Io {
        path: PathBuf::from("current executable"),
        source,
    })?;
    let mut workers: Vec<(usize, Child)> = Vec::new();
    let mut signalled = false;
    while !queue.is_empty() || !workers.is_empty() {
        if let (Some(_), false) = (preemption::requested(), signalled) {
            // Stop: no new worker; ask the running ones to checkpoint and stop.
            signalled = true;
            summary.interrupted = true;
            queue.clear();
            for (_, child) in &workers {
                if let Ok(pid) = libc::pid_t::try_from(child.id()) {
                    // SAFETY: kill(2) with a child's pid and a valid signal has no memory effects.
                    unsafe { libc::kill(pid, libc::SIGTERM) };
                }
            }
        }
        while workers.len() < jobs.max(1) {
            let Some(next) = queue.pop_front() else {
                break;
            };
            let mut command = Command::new(&exe);
            command
                .arg("sweep")
                .arg("--config")
                .arg(config)
                .arg("--index")
                .arg(next.index.to_string())
                .arg("--out")
                .arg(out)
                .arg("--threads")
                .arg("1")
                .env(PARENT_PID_ENV, std::process::id().to_string())
                .env("RAYON_NUM_THREADS", "1");
            if force {
                command.arg("--force");
            }
            if let Some(root) = &options.extend_from {
                command.arg("--extend-from").arg(root);
            }
            let child = command.spawn().map_err(|source| TrainError::Io {
                path: exe.clone(),
                source,
            })?;
            workers.push((next.index, child));
        }
        std::thread::sleep(Duration::from_millis(200));
        let mut still_running = Vec::with_capacity(workers.len());
        for (index, mut child) in workers {
            match child.try_wait() {
                Ok(Some(status)) if status.success() => summary.finished += 1,
                Ok(Some(status)) if status.code() == Some(EXIT_BUSY.into()) => {
                    eprintln!("run {index}: busy in another process, left to it");
                    summary.busy.push(index);
                }
                Ok(Some(status)) if status.code() == Some(EXIT_INTERRUPTED.into()) => {
                    eprintln!("run {index}: worker stopped by a signal (checkpointed)");
                    summary.interrupted = true;
                }
                Ok(Some(status)) => {
                    eprintln!("run {index}: worker exited with {status}");
                    summary.failed.push(index);
                }
                Ok(None) => still_running.push((index, child)),
                Err(e) => {
                    eprintln!("run {index}: cannot wait for its worker: {e}");
                    summary.failed.push(index);
                }
            }
        }
        workers = still_running;
    }
    summary.all_finished = all_finished(out, &runs);
    Ok(summary)
}

/// Counts of runs per status under `out` (for the end-of-sweep report); missing runs counted
/// apart.
pub fn status_counts(out: &Path, runs: &[SweepRun]) -> Vec<(String, usize)> {
    let mut counts: Vec<(String, usize)> = RunStatus::NAMES
        .iter()
        .map(|n| (n.to_string(), 0))
        .chain(std::iter::once(("missing".to_string(), 0)))
        .collect();
    for r in runs {
        let key = match RunPaths::new(out, &r.run_id).read_status() {
            Ok(Some(status)) => status.as_str().to_string(),
            _ => "missing".to_string(),
        };
        if let Some(entry) = counts.iter_mut().find(|(k, _)| *k == key) {
            entry.1 += 1;
        }
    }
    counts
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_parse_and_reject_nonsense() {
        assert_eq!("1/4".parse::<Shard>(), Ok(Shard { index: 1, count: 4 }));
        for bad in ["4/4", "1/0", "x/2", "3", "-1/2"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
    }
}
