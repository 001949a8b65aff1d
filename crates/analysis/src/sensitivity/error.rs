//! What can go wrong reading the sensitivity study's inputs.

use std::path::PathBuf;

use crate::error::{SchemaError, TableError};

/// Reading run directories, pairing runs, the evaluation draws; each variant names the run or
/// file.
#[derive(Debug, thiserror::Error)]
pub enum SensitivityError {
    /// Reading or writing a Parquet file.
    #[error(transparent)]
    Schema(#[from] SchemaError),
    /// The paired test failed.
    #[error(transparent)]
    Stat(#[from] TableError),
    /// A run's `config.toml` does not parse or check.
    #[error("reading the run config {path}")]
    Config {
        path: PathBuf,
        source: experiment::ConfigError,
    },
    /// A sweep file does not parse or expand.
    #[error("reading the sweep {path}")]
    Sweep {
        path: PathBuf,
        source: experiment::ConfigError,
    },
    /// A sensitivity run with every varied choice at its default.
    #[error("run {run_id} changes none of hold_force_sampling, loss_normalization, patience from the protocol's default: it is not a sensitivity run (is it a default-protocol run in the sensitivity directory?)")]
    NoAlternative { run_id: String },
    /// A sensitivity run that changes more than one choice.
    #[error("run {run_id} changes more than one choice from the protocol's default ({changed}): a sensitivity run changes exactly one")]
    SeveralAlternatives { run_id: String, changed: String },
    /// A status file that cannot be read or parsed.
    #[error("run status: {0}")]
    Status(String),
    /// A run's files disagree with its config.
    #[error("run directory {dir}: {detail}")]
    RunDir { dir: PathBuf, detail: String },
    /// One run id in two directories.
    #[error("run {run_id} is in both {first} and {second}")]
    DuplicateRun {
        run_id: String,
        first: PathBuf,
        second: PathBuf,
    },
    /// A run's evaluation draws do not fit its metrics or the other runs' draws.
    #[error("evaluation draws of run {run_id}: {detail}")]
    Draws { run_id: String, detail: String },
    /// No metrics or no evaluation draws where some were needed.
    #[error("{what} in or under {path}")]
    Nothing { what: &'static str, path: PathBuf },
    /// Reading or writing a text file, listing a directory.
    #[error("{op} {path}")]
    Io {
        op: &'static str,
        path: PathBuf,
        source: std::io::Error,
    },
}
