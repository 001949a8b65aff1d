//! Errors of training a run.

use std::path::PathBuf;

/// Why training, resuming or writing a run failed.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// A tensor operation failed.
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
    /// The controller refused its input or state.
    #[error(transparent)]
    Controller(#[from] controllers::Error),
    /// The plant refused its input (non-finite commands are turned into a `diverged` run).
    #[error(transparent)]
    Plant(#[from] plant::PlantError),
    /// The closed loop failed.
    #[error(transparent)]
    Rollout(#[from] closed_loop::RolloutError),
    /// Evaluation failed.
    #[error(transparent)]
    Evaluation(#[from] analysis::EvaluationError),
    /// A result file could not be written or read.
    #[error(transparent)]
    Schema(#[from] analysis::SchemaError),
    /// A validation record or metric, or the run's metrics rows, could not be made.
    #[error(transparent)]
    Metric(#[from] analysis::MetricError),
    /// A checkpoint could not be read or written.
    #[error(transparent)]
    Checkpoint(#[from] crate::checkpoint::CheckpointError),
    /// The config could not be used.
    #[error(transparent)]
    Config(#[from] experiment::ConfigError),
    /// A checkpoint belongs to another config.
    #[error(
        "the checkpoint belongs to another config:\n--- expected\n{expected}--- found\n{found}"
    )]
    ConfigMismatch { expected: String, found: String },
    /// The run directory holds a different config.
    #[error("{dir} holds a run with another config ({existing}); this config would be {requested}. Use another --out, or --force to start it over")]
    RunDirConflict {
        dir: PathBuf,
        existing: String,
        requested: String,
    },
    /// A shorter run cannot be extended to this config (`--extend-from`).
    #[error("cannot extend {from}: {reason}")]
    CannotExtend { from: String, reason: String },
    /// A saved state is malformed.
    #[error("corrupt saved state: {0}")]
    Corrupt(String),
    /// The run directory is locked by another process.
    #[error(transparent)]
    Locked(#[from] crate::lock::LockError),
    /// A checked safetensors file could not be written.
    #[error(transparent)]
    Integrity(#[from] crate::integrity::IntegrityError),
    /// A checkpoint that cannot be trusted (corrupt, torn, or without a checksum): the run cannot
    /// resume from it.
    #[error("{reason}; the run cannot resume from it: start it over with --force")]
    UntrustedCheckpoint {
        /// Why (names the file).
        reason: crate::integrity::IntegrityError,
    },
    /// `--out` names something that is not a directory.
    #[error("--out {}: {} is a file, not a directory", out.display(), file.display())]
    OutIsAFile {
        /// The `--out` given.
        out: PathBuf,
        /// The file it is or lies under.
        file: PathBuf,
    },
    /// A sweep's run index past its end.
    #[error("run index {index} is out of range: the sweep has {total} runs (0..{})", total.saturating_sub(1))]
    IndexOutOfRange { index: usize, total: usize },
    /// A run directory whose name is not the run id of its `config.toml` (an edited config, or a
    /// renamed directory): its weights cannot be reported under that config.
    #[error("{} holds the config of run {derived}, not of its own name: config.toml was edited or the directory renamed; restore it, or train that config in its own directory", dir.display())]
    RunIdMismatch {
        /// The run directory.
        dir: PathBuf,
        /// The run id of its `config.toml`.
        derived: String,
    },
    /// A finished status whose `metrics.parquet` is missing or unreadable (torn): the run is not
    /// finished until the trainer evaluates it again from its checkpoint.
    #[error("{} is missing or unreadable (torn, or not Parquet): the run is not finished; run the trainer on its config again to evaluate it from its checkpoint", path.display())]
    MetricsUnreadable {
        /// The metrics file.
        path: PathBuf,
    },
    /// A directory that is not a finished run (no finished `status`, `config.toml` or
    /// `best.safetensors`), given to an evaluation-only command.
    #[error("{} is not a finished run (it needs config.toml, a finished status and best.safetensors)", dir.display())]
    NotFinished { dir: PathBuf },
    /// `trainer evaluate --draws` outside 1..=max.
    #[error("--draws {draws}: the number of extra evaluation draws must be 1..={max} (draw 0, the protocol's own, is the run's metrics.parquet)")]
    DrawsOutOfRange { draws: u32, max: u32 },
    /// An evaluation-only command found no finished run under its directory.
    #[error("no finished run under {} (a run directory needs config.toml, a finished status and best.safetensors)", root.display())]
    NoFinishedRuns { root: PathBuf },
    /// `trainer channel` found finished runs but none with the channel.
    #[error("no finished bilateral_cc run under {}: the channel analyses need runs with the channel", root.display())]
    NoChannelRuns { root: PathBuf },
    /// An I/O failure, with the path.
    #[error("{path}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

impl TrainError {
    /// Whether the error is another process holding the run's lock (the run is busy, not failed).
    pub fn is_busy(&self) -> bool {
        matches!(
            self,
            TrainError::Locked(crate::lock::LockError::Held { .. })
        )
    }

    /// Whether the error is a mistake in the command line (exit code 2).
    pub fn is_usage(&self) -> bool {
        matches!(
            self,
            TrainError::OutIsAFile { .. }
                | TrainError::IndexOutOfRange { .. }
                | TrainError::DrawsOutOfRange { .. }
        )
    }

    /// Whether the error is a non-finite value reaching the plant (the run diverged).
    pub fn is_non_finite(&self) -> bool {
        match self {
            TrainError::Plant(e) => matches!(e, plant::PlantError::NonFinite { .. }),
            TrainError::Rollout(e) => e.is_non_finite(),
            _ => false,
        }
    }
}
