//! One run end to end: its directory, resume or fresh start, the training loop with checkpoints,
//! evaluation with the best parameters, and the results on disk (layout in `experiment::RunPaths`).
//!
//! Order of writes, so that a run killed at any point resumes correctly:
//! 1. `config.toml`, `status = running` (a fresh run).
//! 2. At every validation: `curves.parquet`, `best.safetensors` (when improved), then
//!    `checkpoint.safetensors` (which alone decides where a resumed run continues).
//! 3. When training ends: the checkpoint with the final training status.
//! 4. `metrics.parquet`, `trajectories.parquet`, then `status` = the final status: a run counts as
//!    finished only once its results exist (a final status without `metrics.parquet` is evaluated
//!    again from the checkpoint, which holds the final training status).
//!
//! A stop signal ([`crate::preemption`]) is obeyed between updates: the checkpoint of the update
//! just finished is written, the lock released, and [`RunOutcome::Interrupted`] returned.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

use analysis::{evaluate_run, RunKey};
use candle_core::{DType, Device};
use experiment::{atomic_write, RunConfig, RunPaths, RunStatus};
use indicatif::{ProgressBar, ProgressStyle};

use crate::checkpoint::CheckpointError;
use crate::checkpoint::{Checkpoint, CurvePoint};
use crate::error::TrainError;
use crate::lock::RunLock;
use crate::output;
use crate::preemption;
use crate::train::Trainer;

/// How one run is carried out.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// The directory holding run directories.
    pub out: PathBuf,
    /// Start over even if the run exists (finished or not).
    pub force: bool,
    /// How progress is shown.
    pub progress: ProgressMode,
    /// A directory of run directories (as `out`) where this run may exist trained with a lower
    /// `max_updates`: a fresh run then continues from that run's last checkpoint (see
    /// [`Trainer::resume`]) instead of from the start. A run without such a counterpart trains
    /// from the start.
    pub extend_from: Option<PathBuf>,
}

/// How training progress is shown.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ProgressMode {
    /// A progress bar when stderr is a terminal, log lines otherwise.
    Auto,
    /// Log lines on stderr at every validation (cluster logs).
    Lines,
    /// Nothing (tests).
    Quiet,
}

/// What a call to [`run`] did.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum RunOutcome {
    /// The run was already finished; nothing was done.
    AlreadyFinished(RunStatus),
    /// The run was trained (from scratch or resumed) and evaluated.
    Finished(RunStatus),
    /// A stop signal arrived: the checkpoint of `update` was written and the lock released;
    /// running it again resumes there.
    Interrupted {
        /// The signal's name (`SIGTERM`, `SIGUSR1`).
        signal: &'static str,
        /// Updates applied (where the run resumes).
        update: usize,
    },
}

/// Prints `message` on stderr unless progress is [`ProgressMode::Quiet`].
fn note(options: &RunOptions, message: &str) {
    if options.progress != ProgressMode::Quiet {
        eprintln!("{message}");
    }
}

/// Trains and evaluates the run of `config` under `options.out` (see the module docs).
///
/// # Errors
/// A config out of range ([`RunConfig::check`], so one built in code is refused as its TOML
/// would be), a run directory holding another config, a locked directory, I/O, tensor and plant
/// failures. Non-finite values during training are not errors: the run ends as `diverged`.
pub fn run(config: &RunConfig, options: &RunOptions) -> Result<RunOutcome, TrainError> {
    config.check()?;
    check_out_dir(&options.out)?;
    let run_id = config.run_id();
    let paths = RunPaths::new(&options.out, &run_id);
    let _lock = RunLock::acquire(&paths.dir)?;
    remove_stale_temporaries(&paths)?;
    let config_text = config.to_toml_string();
    if options.force {
        clear_run_dir(&paths)?;
    } else if let Some(existing) = read_config_optional(&paths.config())? {
        if existing != config_text {
            return Err(TrainError::RunDirConflict {
                dir: paths.dir.clone(),
                existing: first_difference(&existing, &config_text),
                requested: run_id,
            });
        }
        let status = paths.read_status().map_err(TrainError::Corrupt)?;
        match status {
            Some(status) if status.is_finished() && crate::finished::metrics_readable(&paths) => {
                return Ok(RunOutcome::AlreadyFinished(status));
            }
            Some(status) if status.is_finished() => note(
                options,
                &format!(
                    "{run_id}: status is {status} but metrics.parquet is {}: the run is not \
                     finished; evaluating it again from its checkpoint",
                    if paths.metrics().exists() {
                        "unreadable (torn or not Parquet)"
                    } else {
                        "missing"
                    }
                ),
            ),
            _ => {}
        }
        if !paths.checkpoint().exists() && paths.curves().exists() {
            note(
                options,
                &format!(
                    "{run_id}: warning: {} is missing although the run had validated (curves.parquet \
                     exists): training it again from update 0",
                    paths.checkpoint().display()
                ),
            );
        }
    }
    write(&paths.config(), config_text.as_bytes())?;
    paths
        .write_status(RunStatus::Running)
        .map_err(|source| io(&paths.status(), source))?;

    if let (Some(root), false) = (&options.extend_from, paths.checkpoint().exists()) {
        match seed_from_shorter_run(root, config, &paths)? {
            Some(note) if options.progress != ProgressMode::Quiet => eprintln!("{run_id}: {note}"),
            Some(_) => {}
            None if options.progress != ProgressMode::Quiet => eprintln!(
                "{run_id}: no shorter run of this config under {}; training from the start",
                root.display()
            ),
            None => {}
        }
    }
    let device = Device::Cpu;
    let dtype = DType::F32;
    let mut trainer = if paths.checkpoint().exists() {
        let names: Vec<String> = Trainer::new(config, &device, dtype)?
            .controller()
            .parameters()
            .names()
            .into_iter()
            .map(String::from)
            .collect();
        let names: Vec<&str> = names.iter().map(String::as_str).collect();
        let checkpoint =
            Checkpoint::load(&paths.checkpoint(), &names, &device).map_err(|e| match e {
                CheckpointError::Untrusted(reason) => TrainError::UntrustedCheckpoint { reason },
                other => TrainError::Checkpoint(other),
            })?;
        Trainer::resume(config, checkpoint, &device, dtype)?
    } else {
        Trainer::new(config, &device, dtype)?
    };

    let mut reporter = Reporter::new(options.progress, config, &run_id, &trainer);
    let started = Instant::now();
    let wall_offset = trainer.recorded_wall_seconds();
    let wall = |start: Instant| wall_offset + start.elapsed().as_secs_f64();
    if trainer.progress().curve.is_empty() {
        let validation = trainer.validate(wall(started))?;
        save_progress(&trainer, &paths, config, true)?;
        reporter.validation(&validation.point);
    }
    while trainer.training_status() == RunStatus::Running {
        if let Some(signal) = preemption::requested() {
            return interrupted(&trainer, &paths, config, &mut reporter, signal);
        }
        if trainer.progress().update >= config.max_updates {
            trainer.finish(RunStatus::Done);
            break;
        }
        if !trainer.update()? {
            break; // diverged: the status is set, the update was not applied
        }
        reporter.update(trainer.progress());
        if trainer.validation_due() {
            let best_before = trainer.progress().early_stopping.best_update;
            let validation = trainer.validate(wall(started))?;
            let improved = trainer.progress().early_stopping.best_update != best_before;
            if validation.stop {
                trainer.finish(RunStatus::EarlyStopped);
            } else if trainer.progress().update >= config.max_updates {
                trainer.finish(RunStatus::Done);
            }
            save_progress(&trainer, &paths, config, improved)?;
            reporter.validation(&validation.point);
        }
    }
    let status = trainer.training_status();
    save_progress(&trainer, &paths, config, false)?;
    reporter.finish(status);
    if let Some(signal) = preemption::requested() {
        // Training is over and checkpointed; the next start goes straight to evaluation.
        return interrupted(&trainer, &paths, config, &mut reporter, signal);
    }

    trainer.load_best()?;
    let evaluation = evaluate_run(
        trainer.controller(),
        &RunKey::from_config(config),
        &config.evaluation_settings(),
    )?;
    output::write_metrics(&paths, config, status, &evaluation)?;
    output::write_trajectories(&paths, &evaluation)?;
    paths
        .write_status(status)
        .map_err(|source| io(&paths.status(), source))?;
    Ok(RunOutcome::Finished(status))
}

/// Writes the checkpoint of the current update after a stop signal and says so.
fn interrupted(
    trainer: &Trainer,
    paths: &RunPaths,
    config: &RunConfig,
    reporter: &mut Reporter,
    signal: &'static str,
) -> Result<RunOutcome, TrainError> {
    save_progress(trainer, paths, config, false)?;
    let update = trainer.progress().update;
    reporter.stopped(signal, update);
    Ok(RunOutcome::Interrupted { signal, update })
}

/// Seeds the fresh run directory `paths` from the finished run under `root` that has `config`
/// with the highest lower `max_updates`: copies its best parameters, then its checkpoint, and
/// records where they came from (`extended_from`). Returns a note saying so, or `None` when
/// `root` holds no such run.
///
/// # Errors
/// [`TrainError::CannotExtend`] when that run is unfinished or its cap is not a multiple of
/// `validate_every`; I/O failures.
fn seed_from_shorter_run(
    root: &Path,
    config: &RunConfig,
    paths: &RunPaths,
) -> Result<Option<String>, TrainError> {
    let run_id = config.run_id();
    // The id's readable part (model, δ, λ, k, seed) is shared by every cap; the hash is not.
    let readable = &run_id[..run_id.rfind('-').map_or(run_id.len(), |i| i + 1)];
    let entries = std::fs::read_dir(root).map_err(|source| io(root, source))?;
    let mut best: Option<(usize, RunPaths)> = None;
    for entry in entries {
        let entry = entry.map_err(|source| io(root, source))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if !name.starts_with(readable) || name == run_id {
            continue;
        }
        let candidate = RunPaths::new(root, &name);
        let Some(text) = read_config_optional(&candidate.config())? else {
            continue;
        };
        let Ok(other) = RunConfig::from_toml_str(&text, &candidate.config().display().to_string())
        else {
            continue;
        };
        if let Some(cap) = crate::train::lower_cap(&other, config) {
            if best.as_ref().is_none_or(|(best_cap, _)| cap > *best_cap) {
                best = Some((cap, candidate));
            }
        }
    }
    let Some((cap, source)) = best else {
        return Ok(None);
    };
    let from = source.dir.display().to_string();
    let status = source.read_status().map_err(TrainError::Corrupt)?;
    if !status.is_some_and(RunStatus::is_finished) {
        let status = status.map_or("no status".to_string(), |s| s.to_string());
        return Err(TrainError::CannotExtend {
            from,
            reason: format!("it is not finished ({status}); finish it first"),
        });
    }
    if !cap.is_multiple_of(config.validate_every) {
        return Err(TrainError::CannotExtend {
            from,
            reason: crate::train::not_a_validation_update(cap, config.validate_every),
        });
    }
    // The checkpoint last: it alone decides where the run continues. Both are verified first, so
    // that a corrupt source is named as such. The best parameters are bound to the source's config
    // and written again bound to this one, as a run trained with this cap from the start has them.
    let cannot = |e: crate::integrity::IntegrityError| TrainError::CannotExtend {
        from: from.clone(),
        reason: format!("{e}; train that run again (--force there)"),
    };
    let best = source.best();
    let bytes = std::fs::read(&best).map_err(|source| io(&best, source))?;
    let source_config = read_config_optional(&source.config())?.unwrap_or_default();
    crate::integrity::verify_bound(&best, &bytes, Some(&source_config)).map_err(cannot)?;
    let tensors = candle_core::safetensors::load_buffer(&bytes, &Device::Cpu)?;
    output::save_best(&paths.best(), config, &tensors)?;
    let checkpoint = source.checkpoint();
    let bytes = std::fs::read(&checkpoint).map_err(|source| io(&checkpoint, source))?;
    crate::integrity::verify(&checkpoint, &bytes).map_err(cannot)?;
    write(&paths.checkpoint(), &bytes)?;
    let note = format!(
        "extending {from} (max_updates = {cap}, finished {}) to max_updates = {}",
        status.map_or_else(String::new, |s| s.to_string()),
        config.max_updates
    );
    write(
        &paths.extended_from(),
        format!("{from}\nmax_updates = {cap}\n").as_bytes(),
    )?;
    Ok(Some(note))
}

/// Writes the curve, the best parameters (when `best_changed`), then the checkpoint.
fn save_progress(
    trainer: &Trainer,
    paths: &RunPaths,
    config: &RunConfig,
    best_changed: bool,
) -> Result<(), TrainError> {
    output::write_curves(paths, config, &trainer.progress().curve)?;
    let checkpoint = trainer.checkpoint()?;
    if best_changed {
        output::write_best(paths, config, &checkpoint)?;
    }
    checkpoint.save(&paths.checkpoint())?;
    Ok(())
}

/// Removes every file of the run directory but its `lock` (held by the caller): the run's own
/// files, `extended_from`, and what was derived from them (`evaluation_draws.parquet`, …), so that
/// nothing of the old run outlives `--force`.
fn clear_run_dir(paths: &RunPaths) -> Result<(), TrainError> {
    let entries = std::fs::read_dir(&paths.dir).map_err(|source| io(&paths.dir, source))?;
    for entry in entries {
        let entry = entry.map_err(|source| io(&paths.dir, source))?;
        let file = entry.path();
        let is_file = entry
            .file_type()
            .map_err(|source| io(&file, source))?
            .is_file();
        if !is_file || entry.file_name() == "lock" {
            continue;
        }
        match std::fs::remove_file(&file) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(io(&file, e)),
        }
    }
    Ok(())
}

/// Refuses an `--out` that is, or lies under, something other than a directory: the nearest
/// existing one of `out` and its ancestors must be a directory (a usage error otherwise, before
/// anything is created).
///
/// # Errors
/// [`TrainError::OutIsAFile`] naming `out`.
pub fn check_out_dir(out: &Path) -> Result<(), TrainError> {
    let existing = out
        .ancestors()
        .find(|a| !a.as_os_str().is_empty() && std::fs::symlink_metadata(a).is_ok());
    match existing {
        Some(a) if !a.is_dir() => Err(TrainError::OutIsAFile {
            out: out.to_path_buf(),
            file: a.to_path_buf(),
        }),
        _ => Ok(()),
    }
}

/// Removes the temporary files (`NAME.<pid>.tmp`, `experiment::temporary_path`) that a writer killed
/// mid-write left in the run directory. Only the lock holder writes there, so with the lock held
/// every such file is stale.
fn remove_stale_temporaries(paths: &RunPaths) -> Result<(), TrainError> {
    remove_stale_temporaries_in(&paths.dir)
}

/// Removes the temporary files (`NAME.PID.tmp`) that killed writers left in the run directory
/// `dir`; call it holding the run's lock.
pub(crate) fn remove_stale_temporaries_in(dir: &Path) -> Result<(), TrainError> {
    let entries = std::fs::read_dir(dir).map_err(|source| io(dir, source))?;
    for entry in entries {
        let entry = entry.map_err(|source| io(dir, source))?;
        let name = entry.file_name();
        let is_temporary = name.to_str().is_some_and(|n| {
            n.strip_suffix(".tmp")
                .and_then(|stem| stem.rsplit_once('.'))
                .is_some_and(|(_, pid)| !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit()))
        });
        if is_temporary {
            let path = entry.path();
            match std::fs::remove_file(&path) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => return Err(io(&path, e)),
            }
        }
    }
    Ok(())
}

/// The text of a run's `config.toml` (bounded as every config is, [`experiment::read_config_text`]),
/// or `None` when there is none.
fn read_config_optional(path: &Path) -> Result<Option<String>, TrainError> {
    match experiment::read_config_text(path) {
        Ok(text) => Ok(Some(text)),
        Err(experiment::ConfigError::Io { source, .. })
            if source.kind() == std::io::ErrorKind::NotFound =>
        {
            Ok(None)
        }
        Err(e) => Err(e.into()),
    }
}

fn first_difference(existing: &str, requested: &str) -> String {
    existing
        .lines()
        .zip(requested.lines())
        .find(|(a, b)| a != b)
        .map(|(a, b)| format!("it has `{a}` where this config has `{b}`"))
        .unwrap_or_else(|| "its config.toml differs".to_string())
}

fn write(path: &Path, bytes: &[u8]) -> Result<(), TrainError> {
    atomic_write(path, bytes).map_err(|source| io(path, source))
}

fn io(path: &Path, source: std::io::Error) -> TrainError {
    TrainError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Progress display: an indicatif bar on a terminal, plain lines otherwise.
struct Reporter {
    bar: Option<ProgressBar>,
    lines: bool,
    run_id: String,
    /// The last validation's summary, shown beside the training loss.
    validation: String,
}

impl Reporter {
    fn new(mode: ProgressMode, config: &RunConfig, run_id: &str, trainer: &Trainer) -> Self {
        let terminal = std::io::stderr().is_terminal();
        let (bar, lines) = match mode {
            ProgressMode::Quiet => (None, false),
            ProgressMode::Lines => (None, true),
            ProgressMode::Auto if terminal => {
                let bar = ProgressBar::new(config.max_updates as u64);
                bar.set_style(
                    ProgressStyle::with_template(
                        "{prefix} [{bar:30}] {pos}/{len} updates, {msg} (ETA {eta})",
                    )
                    .expect("valid template")
                    .progress_chars("=> "),
                );
                bar.set_prefix(run_id.to_string());
                bar.set_position(trainer.progress().update as u64);
                (Some(bar), false)
            }
            ProgressMode::Auto => (None, true),
        };
        if lines && trainer.progress().update > 0 {
            eprintln!("{run_id}: resuming at update {}", trainer.progress().update);
        }
        Self {
            bar,
            lines,
            run_id: run_id.to_string(),
            validation: String::new(),
        }
    }

    fn update(&mut self, progress: &crate::checkpoint::Progress) {
        if let Some(bar) = &self.bar {
            bar.set_position(progress.update as u64);
            if let Some((reach, hold)) = progress.last_train_losses {
                bar.set_message(format!(
                    "loss {:.4} (reach {reach:.4}, hold {hold:.4}); {}",
                    reach + hold,
                    self.validation
                ));
            }
        }
    }

    fn validation(&mut self, point: &CurvePoint) {
        let message = format!(
            "val loss {:.4}, val SR {:.3}",
            point.val_loss, point.val_success_rate
        );
        if let Some(bar) = &self.bar {
            bar.set_message(message.clone());
            self.validation = message;
        } else if self.lines {
            eprintln!(
                "{}: update {} {message}, {:.0} s",
                self.run_id, point.update, point.wall_seconds
            );
        }
    }

    /// A stop signal was obeyed (always said, whatever the mode but quiet: a cluster log must
    /// show why the run stopped).
    fn stopped(&mut self, signal: &str, update: usize) {
        let had_bar = self.bar.take().map(|bar| bar.abandon()).is_some();
        if self.lines || had_bar {
            eprintln!(
                "{}: stopped by {signal} at update {update}: checkpoint written; the lock is released and \
                 starting the run again resumes it there",
                self.run_id
            );
        }
    }

    fn finish(&mut self, status: RunStatus) {
        if let Some(bar) = self.bar.take() {
            bar.finish_with_message(format!("{status}"));
        } else if self.lines {
            eprintln!("{}: training ended: {status}; evaluating", self.run_id);
        }
    }
}
