//! Checkpoints: everything a killed run needs to continue exactly where it stopped, in one
//! safetensors file written atomically and carrying the SHA-256 of its tensors
//! ([`crate::integrity`]), verified when it is read.
//!
//! Tensors: `param.<name>` (current parameters, PyTorch names), `best.<name>` (best parameters so
//! far), `adam_m.<name>` and `adam_v.<name>` (Adam's moments), and `progress_json`, the UTF-8 JSON
//! of [`Progress`] as a U8 tensor (update count, early stopping, loss scales, the training
//! generator's position, the learning curve so far, and the resolved config it belongs to).

use std::collections::HashMap;
use std::path::Path;

use candle_core::{DType, Device, Tensor};
use experiment::RngState;
use serde::{Deserialize, Serialize};

use crate::integrity::{self, IntegrityError};

use crate::early_stopping::EarlyStopping;

/// Why a checkpoint could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// candle failed to convert a tensor.
    #[error("checkpoint {path}")]
    Candle {
        path: String,
        #[source]
        source: candle_core::Error,
    },
    /// The file cannot be trusted: torn, corrupt (its checksum does not match) or without a
    /// checksum (written by an earlier build).
    #[error(transparent)]
    Untrusted(IntegrityError),
    /// A tensor the checkpoint must hold is absent.
    #[error("checkpoint {path} lacks tensor `{name}`")]
    Missing { path: String, name: String },
    /// The progress record is not valid JSON of the expected shape.
    #[error("checkpoint {path}: progress record unreadable: {message}")]
    Progress { path: String, message: String },
    /// I/O failure.
    #[error("checkpoint {path}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
}

/// Each task loss's divisor under `loss_normalization` (1 under `"mean"`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LossScales {
    /// Divisor of L_reach.
    pub reach: f64,
    /// Divisor of L_hold.
    pub hold: f64,
    /// Whether the scales have been set (by the initial batch or the first running value).
    pub initialised: bool,
}

impl Default for LossScales {
    fn default() -> Self {
        Self {
            reach: 1.0,
            hold: 1.0,
            initialised: false,
        }
    }
}

/// One validation's row of the learning curve.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CurvePoint {
    /// Updates applied before this validation.
    pub update: usize,
    /// L_reach of the last training batch, un-normalised (`None` at update 0).
    pub train_reach_loss: Option<f64>,
    /// L_hold of the last training batch, un-normalised (`None` at update 0).
    pub train_hold_loss: Option<f64>,
    /// L_reach on the validation set.
    pub val_reach_loss: f64,
    /// L_hold on the validation set.
    pub val_hold_loss: f64,
    /// L_reach + L_hold on the validation set (what early stopping watches).
    pub val_loss: f64,
    /// SR of docs/protocol.md §5 on the validation set.
    pub val_success_rate: f64,
    /// Energy E on the validation set, mean of the reach and hold rollouts.
    pub energy: f64,
    /// Wall-clock seconds of training so far, across resumes.
    pub wall_seconds: f64,
}

/// The scalar state of a run, saved as JSON inside the checkpoint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Progress {
    /// The resolved config (`RunConfig::to_toml_string`) the checkpoint belongs to.
    pub config_toml: String,
    /// Updates applied.
    pub update: usize,
    /// `running`, or the status training ended with (`done`, `early_stopped`, `diverged`).
    pub training_status: String,
    /// Adam's step count.
    pub adam_steps: u64,
    /// Early-stopping state.
    pub early_stopping: EarlyStopping,
    /// Loss scales of `loss_normalization`.
    pub loss_scales: LossScales,
    /// Position of the training generator.
    pub training_rng: RngState,
    /// L_reach and L_hold of the last training update, un-normalised.
    pub last_train_losses: Option<(f64, f64)>,
    /// The learning curve so far.
    pub curve: Vec<CurvePoint>,
}

/// A whole checkpoint in memory.
#[derive(Clone, Debug)]
pub struct Checkpoint {
    /// Scalar state.
    pub progress: Progress,
    /// Current parameters, by name, in the controller's order.
    pub params: Vec<(String, Tensor)>,
    /// Best parameters so far, same order.
    pub best: Vec<Tensor>,
    /// Adam's (m, v) per parameter, same order.
    pub moments: Vec<(Tensor, Tensor)>,
}

const PROGRESS: &str = "progress_json";

impl Checkpoint {
    /// Writes the checkpoint to `path` atomically.
    ///
    /// # Errors
    /// [`CheckpointError`] on serialisation or I/O failure.
    pub fn save(&self, path: &Path) -> Result<(), CheckpointError> {
        let where_ = path.display().to_string();
        let candle = |source| CheckpointError::Candle {
            path: where_.clone(),
            source,
        };
        let mut tensors: HashMap<String, Tensor> = HashMap::new();
        for (((name, value), best), (m, v)) in self.params.iter().zip(&self.best).zip(&self.moments)
        {
            tensors.insert(format!("param.{name}"), value.clone());
            tensors.insert(format!("best.{name}"), best.clone());
            tensors.insert(format!("adam_m.{name}"), m.clone());
            tensors.insert(format!("adam_v.{name}"), v.clone());
        }
        let json = serde_json::to_vec(&self.progress).map_err(|e| CheckpointError::Progress {
            path: where_.clone(),
            message: e.to_string(),
        })?;
        let bytes = json.len();
        tensors.insert(
            PROGRESS.to_string(),
            Tensor::from_vec(json, bytes, &Device::Cpu).map_err(candle)?,
        );
        integrity::save(path, &tensors).map_err(|e| match e {
            IntegrityError::Io { source, .. } => CheckpointError::Io {
                path: where_.clone(),
                source,
            },
            other => CheckpointError::Untrusted(other),
        })
    }

    /// Reads a checkpoint; `names` are the controller's parameter names in order.
    ///
    /// # Errors
    /// [`CheckpointError::Untrusted`] when the file is torn, corrupt or has no checksum;
    /// [`CheckpointError`] when it is unreadable or lacks a tensor.
    pub fn load(path: &Path, names: &[&str], device: &Device) -> Result<Self, CheckpointError> {
        let where_ = path.display().to_string();
        let mut tensors = integrity::load(path, device).map_err(|e| match e {
            IntegrityError::Io { source, .. } => CheckpointError::Io {
                path: where_.clone(),
                source,
            },
            other => CheckpointError::Untrusted(other),
        })?;
        let mut take = |name: String| {
            tensors
                .remove(&name)
                .ok_or_else(|| CheckpointError::Missing {
                    path: where_.clone(),
                    name,
                })
        };
        let json = take(PROGRESS.to_string())?
            .to_dtype(DType::U8)
            .and_then(|t| t.to_vec1::<u8>())
            .map_err(|source| CheckpointError::Candle {
                path: where_.clone(),
                source,
            })?;
        let progress: Progress =
            serde_json::from_slice(&json).map_err(|e| CheckpointError::Progress {
                path: where_.clone(),
                message: e.to_string(),
            })?;
        let mut params = Vec::with_capacity(names.len());
        let mut best = Vec::with_capacity(names.len());
        let mut moments = Vec::with_capacity(names.len());
        for name in names {
            params.push((name.to_string(), take(format!("param.{name}"))?));
            best.push(take(format!("best.{name}"))?);
            moments.push((
                take(format!("adam_m.{name}"))?,
                take(format!("adam_v.{name}"))?,
            ));
        }
        Ok(Self {
            progress,
            params,
            best,
            moments,
        })
    }
}
