//! Finished runs read back from their directories for evaluation-only analyses (re-evaluation under
//! more evaluation draws, the channel analyses): the run's config and status, and its
//! `best.safetensors` loaded into the model it trained (float32, the fused kernels), or into a
//! variant of it with the same parameters (another channel delay).
//!
//! `best.safetensors` is verified against the SHA-256 in its metadata when it has one (bound to the
//! run's config for files written since the binding, [`crate::integrity`]). Files written before
//! checksums existed (e.g. the converged sweep's build) have none; they are loaded anyway and
//! [`FinishedRun::verified`] says so, so every output can state it.
//!
//! A run is opened only when it is whole and its own: no symbolic link in its directory, the run id
//! derived from its `config.toml` equal to the directory's name (so an edited config is refused
//! even for weights from before the binding), a final status, and a readable `metrics.parquet`
//! ([`metrics_readable`]; a torn one means the run is not finished).

use std::path::{Path, PathBuf};

use candle_core::{DType, Device};
use controllers::{build_with, Controller, Implementation, ModelSpec, SENSORY_INPUTS};
use experiment::{RunConfig, RunPaths, RunStatus};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use parquet::file::reader::{FileReader, SerializedFileReader};
use sha2::{Digest, Sha256};

use crate::integrity::{self, IntegrityError};
use crate::TrainError;

/// Whether the run's `metrics.parquet` is there and readable: a Parquet file whose footer parses
/// and counts at least one row. A torn copy (cut anywhere) has no footer and is not.
pub fn metrics_readable(paths: &RunPaths) -> bool {
    let Ok(file) = std::fs::File::open(paths.metrics()) else {
        return false;
    };
    SerializedFileReader::new(file).is_ok_and(|r| r.metadata().file_metadata().num_rows() > 0)
}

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
    /// The SHA-256 of `best.safetensors`'s bytes (64 hex digits): what results derived from these
    /// weights (evaluation draws, channel analyses) are keyed by.
    pub weights_sha256: String,
}

impl FinishedRun {
    /// Reads the run in `dir` (a directory holding `config.toml`, `status` and
    /// `best.safetensors`).
    ///
    /// # Errors
    /// [`TrainError::Locked`] ([`crate::lock::LockError::Unsafe`]) for a symbolic link in it;
    /// [`TrainError::RunIdMismatch`] when its config is not the one its name says;
    /// [`TrainError::NotFinished`] when its status is missing or `running`;
    /// [`TrainError::MetricsUnreadable`]; config errors; an unreadable status; a `best.safetensors`
    /// that does not match its checksum.
    pub fn open(dir: &Path) -> Result<Self, TrainError> {
        crate::lock::check_run_dir(dir)?;
        let paths = run_paths(dir)?;
        let config = RunConfig::load(&paths.config())?;
        let derived = config.run_id();
        if dir
            .file_name()
            .is_none_or(|name| name.to_string_lossy() != derived)
        {
            return Err(TrainError::RunIdMismatch {
                dir: dir.to_path_buf(),
                derived,
            });
        }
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
        if !metrics_readable(&paths) {
            return Err(TrainError::MetricsUnreadable {
                path: paths.metrics(),
            });
        }
        // Verify once, so that `verified` is known before any controller is built.
        let bytes = read(&paths.best())?;
        let verified =
            match integrity::verify_bound(&paths.best(), &bytes, Some(&config.to_toml_string())) {
                Ok(_) => true,
                Err(IntegrityError::NoChecksum { .. }) => false,
                Err(e) => return Err(e.into()),
            };
        let weights_sha256 = Sha256::digest(&bytes)
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        Ok(Self {
            paths,
            config,
            status,
            verified,
            weights_sha256,
        })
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
        let bytes = read(&best)?;
        if self.verified {
            integrity::verify_bound(&best, &bytes, Some(&self.config.to_toml_string()))?;
        }
        let tensors = candle_core::safetensors::load_buffer(&bytes, &Device::Cpu)?;
        controller
            .parameters()
            .load_tensors(&tensors, &best.display().to_string())?;
        Ok(controller)
    }
}

/// The file beside a cache of results derived from a run's weights that names those weights: the
/// SHA-256 of the `best.safetensors` they came from (`evaluation_draws.parquet` →
/// `evaluation_draws.best_sha256`).
pub fn weights_key_path(cache: &Path) -> PathBuf {
    let mut name = cache
        .file_stem()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    name.push(".best_sha256");
    cache.with_file_name(name)
}

impl FinishedRun {
    /// Whether the cache `cache` (a file derived from this run's weights) was derived from the
    /// weights the run has now: its [`weights_key_path`] names them. A cache without one (written
    /// before the key existed) is not.
    pub fn weights_match(&self, cache: &Path) -> bool {
        std::fs::read_to_string(weights_key_path(cache))
            .is_ok_and(|text| text.trim() == self.weights_sha256)
    }

    /// Records that `cache` was derived from the run's current weights (write it after the cache).
    ///
    /// # Errors
    /// I/O failures.
    pub fn write_weights_key(&self, cache: &Path) -> Result<(), TrainError> {
        let path = weights_key_path(cache);
        experiment::atomic_write(&path, format!("{}\n", self.weights_sha256).as_bytes())
            .map_err(|source| TrainError::Io { path, source })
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
