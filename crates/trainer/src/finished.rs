//! Finished runs read back from their directories for evaluation-only analyses (re-evaluation under
//! more evaluation draws, the channel analyses): the run's config and status, and its
//! `best.safetensors` loaded into the model it trained (float32, the fused kernels), or into a
//! variant of it with the same parameters (another channel delay).
//!
//! `best.safetensors` is verified against the SHA-256 in its metadata when it has one. Files written
//! before checksums existed (the builds before issue 20, e.g. the converged sweep's build) have none;
//! they are loaded anyway and [`FinishedRun::verified`] says so, so every output can state it.

use std::path::{Path, PathBuf};

use candle_core::{DType, Device};
use controllers::{build_with, Controller, Implementation, ModelSpec, SENSORY_INPUTS};
use experiment::{RunConfig, RunPaths, RunStatus};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::integrity::{self, IntegrityError};
use crate::TrainError;

/// A finished run and its best parameters.
#[derive(Debug)]
pub struct FinishedRun {
    /// The run's files.
    pub paths: RunPaths,
    /// The run's resolved config (its `config.toml`).
    pub config: RunConfig,
    /// Its status (`done`, `early_stopped` or `diverged`).
    pub status: RunStatus,
    /// Whether `best.safetensors` carried a checksum and matched it (`false`: it had none).
    pub verified: bool,
}

impl FinishedRun {
    /// Reads the run in `dir` (a directory holding `config.toml`, `status` and
    /// `best.safetensors`).
    ///
    /// # Errors
    /// [`TrainError::NotFinished`] when its status is missing or `running`; config errors; an
    /// unreadable status.
    pub fn open(dir: &Path) -> Result<Self, TrainError> {
        let paths = run_paths(dir)?;
        let config = RunConfig::load(&paths.config())?;
        let status = paths
            .read_status()
            .map_err(TrainError::Corrupt)?
            .filter(|s| s.is_finished())
            .ok_or_else(|| TrainError::NotFinished {
                dir: dir.to_path_buf(),
            })?;
        if !paths.best().exists() {
            return Err(TrainError::NotFinished {
                dir: dir.to_path_buf(),
            });
        }
        let mut run = Self {
            paths,
            config,
            status,
            verified: false,
        };
        // Verify once, so that `verified` is known before any controller is built.
        run.verified = match integrity::verify(&run.paths.best(), &read(&run.paths.best())?) {
            Ok(()) => true,
            Err(IntegrityError::NoChecksum { .. }) => false,
            Err(e) => return Err(e.into()),
        };
        Ok(run)
    }

    /// The run's model with its best parameters.
    ///
    /// # Errors
    /// As [`FinishedRun::controller_as`].
    pub fn controller(&self) -> Result<Box<dyn Controller>, TrainError> {
        self.controller_as(self.config.model)
    }

    /// The best parameters in the model `model`, which must have the same parameters as the run's
    /// own (e.g. `bilateral_cc` at another delay: the channel's lag is not a parameter).
    ///
    /// # Errors
    /// [`controllers::Error::MissingTensor`] / `UnexpectedTensor` / `ParameterShape` when `model`
    /// has other parameters; the file's integrity errors.
    pub fn controller_as(&self, model: ModelSpec) -> Result<Box<dyn Controller>, TrainError> {
        // The initial values are overwritten by the load; any seed will do.
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let controller = build_with(
            model,
            self.config.build_options(Implementation::Fused),
            SENSORY_INPUTS,
            &mut rng,
            &Device::Cpu,
            DType::F32,
        )?;
        let best = self.paths.best();
        let tensors = if self.verified {
            integrity::load(&best, &Device::Cpu)?
        } else {
            candle_core::safetensors::load(&best, &Device::Cpu)?
        };
        controller
            .parameters()
            .load_tensors(&tensors, &best.display().to_string())?;
        Ok(controller)
    }
}

/// Every run directory under `root` (recursively; a directory holding a `config.toml` and a
/// finished `status`), sorted by path. Directories of unfinished runs are skipped.
///
/// # Errors
/// A directory that cannot be listed; an unreadable status file.
pub fn finished_run_dirs(root: &Path) -> Result<Vec<PathBuf>, TrainError> {
    let mut out = Vec::new();
    for status in analysis::find_files(root, "status")? {
        let dir = status.parent().expect("a file has a parent").to_path_buf();
        let paths = run_paths(&dir)?;
        let finished = paths
            .read_status()
            .map_err(TrainError::Corrupt)?
            .is_some_and(RunStatus::is_finished);
        if finished && paths.config().exists() && paths.best().exists() {
            out.push(dir);
        }
    }
    Ok(out)
}

fn run_paths(dir: &Path) -> Result<RunPaths, TrainError> {
    match (dir.parent(), dir.file_name()) {
        (Some(parent), Some(name)) => Ok(RunPaths::new(parent, &name.to_string_lossy())),
        _ => Err(TrainError::NotFinished {
            dir: dir.to_path_buf(),
        }),
    }
}

fn read(path: &Path) -> Result<Vec<u8>, TrainError> {
    std::fs::read(path).map_err(|source| TrainError::Io {
        path: path.to_path_buf(),
        source,
    })
}
