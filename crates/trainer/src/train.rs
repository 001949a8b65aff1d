//! The training loop of docs/protocol.md §3: one update = one reach batch + one hold batch through
//! the closed loop with 10-step truncated BPTT, gradients accumulated over both, global-norm
//! clipping, one Adam step; validation on a fixed set every `validate_every` updates (and at update
//! 0), early stopping, best parameters kept, non-finite losses or gradients stop the run as
//! `diverged`.

use std::time::Instant;

use analysis::{
    hold_success_rate_per_side, reach_success_rate_per_side, rollout_record, success_rate,
};
use candle_core::{DType, Device, Tensor};
use closed_loop::Trajectory;
use controllers::{build_with, Controller, Implementation, SENSORY_INPUTS};
use experiment::{generator, LossNormalization, RngState, RngStream, RunConfig, RunStatus};
use plant::params::{HOLD_FORCE_STD_N, REACH_RADIUS_M};
use plant::Task;
use plant::{task, TrialBatch};
use rand_chacha::ChaCha8Rng;

use crate::checkpoint::{Checkpoint, CurvePoint, LossScales, Progress};
use crate::early_stopping::EarlyStopping;
use crate::error::TrainError;
use crate::loss::{self, LossKind, LossWeights, TaskLoss};
use crate::optim::{accumulate, clip_grad_norm, parameter_gradients, Adam};

/// Decay of the running loss scale under `loss_normalization = "running"`.
pub const RUNNING_SCALE_DECAY: f64 = 0.9;
/// Reach trials per repetition of every target × side (8 × 2) in the validation set.
pub const VALIDATION_REACH_GROUP: usize = 16;

/// A live training run: the controller, its optimizer and generator, and the scalar progress.
pub struct Trainer {
    config: RunConfig,
    implementation: Implementation,
    controller: Box<dyn Controller>,
    adam: Adam,
    rng: ChaCha8Rng,
    progress: Progress,
    best: Vec<Tensor>,
    device: Device,
    dtype: DType,
}

/// What a validation found.
#[derive(Clone, Debug)]
pub struct Validation {
    /// The curve row it added.
    pub point: CurvePoint,
    /// Whether training must stop (patience exhausted).
    pub stop: bool,
}

impl Trainer {
    /// A fresh run at update 0, parameters initialised from the run's init generator.
    ///
    /// # Errors
    /// Controller construction failures.
    pub fn new(config: &RunConfig, device: &Device, dtype: DType) -> Result<Self, TrainError> {
        Self::new_with(config, device, dtype, Implementation::default())
    }

    /// As [`Trainer::new`], with the implementation chosen (the same seed gives the same initial
    /// parameters either way).
    ///
    /// # Errors
    /// Controller construction failures.
    pub fn new_with(
        config: &RunConfig,
        device: &Device,
        dtype: DType,
        implementation: Implementation,
    ) -> Result<Self, TrainError> {
        let mut init_rng = generator(config.seed, RngStream::Init);
        let controller = build_with(
            config.model,
            config.build_options(implementation),
            SENSORY_INPUTS,
            &mut init_rng,
            device,
            dtype,
        )?;
        let adam = Adam::new(controller.vars())?;
        let best = controller.parameters().snapshot()?;
        let rng = generator(config.seed, RngStream::Training);
        let progress = Progress {
            config_toml: config.to_toml_string(),
            update: 0,
            training_status: RunStatus::Running.to_string(),
            adam_steps: 0,
            early_stopping: EarlyStopping::new(config.patience),
            loss_scales: LossScales::default(),
            training_rng: RngState::capture(&rng),
            last_train_losses: None,
            curve: Vec::new(),
        };
        Ok(Self {
            config: config.clone(),
            implementation,
            controller,
            adam,
            rng,
            progress,
            best,
            device: device.clone(),
            dtype,
        })
    }

    /// A run restored from a checkpoint of the same resolved config, or of the same config with a
    /// lower `max_updates` (a shorter run being extended, `--extend-from`): then the progress is
    /// relabelled with this config and a run that had stopped at its cap (`done`) trains on. Since
    /// the cap only decides where training stops (and a validation at the cap, so it must be a
    /// multiple of `validate_every`), the extended run equals one trained with the higher cap from
    /// the start.
    ///
    /// # Errors
    /// [`TrainError::ConfigMismatch`] when the checkpoint belongs to another config,
    /// [`TrainError::CannotExtend`] when its lower cap is not a multiple of `validate_every`; load
    /// failures.
    pub fn resume(
        config: &RunConfig,
        checkpoint: Checkpoint,
        device: &Device,
        dtype: DType,
    ) -> Result<Self, TrainError> {
        let mut trainer = Self::new(config, device, dtype)?;
        let extending = checkpoint.progress.config_toml != trainer.progress.config_toml;
        if extending {
            let Some(lower_cap) = lower_cap_of(&checkpoint.progress.config_toml, config) else {
                return Err(TrainError::ConfigMismatch {
                    expected: trainer.progress.config_toml.clone(),
                    found: checkpoint.progress.config_toml.clone(),
                });
            };
            if !lower_cap.is_multiple_of(config.validate_every) {
                return Err(TrainError::CannotExtend {
                    from: format!("a checkpoint of max_updates = {lower_cap}"),
                    reason: not_a_validation_update(lower_cap, config.validate_every),
                });
            }
        }
        let values: Vec<Tensor> = checkpoint.params.into_iter().map(|(_, t)| t).collect();
        trainer.controller.parameters().restore(&values)?;
        trainer.adam = Adam::new(trainer.controller.vars())?;
        trainer
            .adam
            .restore(checkpoint.moments, checkpoint.progress.adam_steps)?;
        trainer.rng = checkpoint
            .progress
            .training_rng
            .restore()
            .ok_or_else(|| TrainError::Corrupt("training generator state".to_string()))?;
        trainer.best = checkpoint.best;
        let config_toml = std::mem::take(&mut trainer.progress.config_toml);
        trainer.progress = checkpoint.progress;
        if extending {
            trainer.progress.config_toml = config_toml;
            if trainer.training_status() == RunStatus::Done {
                trainer.progress.training_status = RunStatus::Running.to_string();
            }
        }
        Ok(trainer)
    }

    /// The controller (current parameters).
    pub fn controller(&self) -> &dyn Controller {
        self.controller.as_ref()
    }

    /// The scalar progress.
    pub fn progress(&self) -> &Progress {
        &self.progress
    }

    /// The checkpoint of the current state.
    ///
    /// # Errors
    /// Snapshot failures.
    pub fn checkpoint(&self) -> Result<Checkpoint, TrainError> {
        let mut progress = self.progress.clone();
        progress.adam_steps = self.adam.steps_taken();
        progress.training_rng = RngState::capture(&self.rng);
        let params = self
            .controller
            .parameters()
            .iter()
            .map(|(name, var)| Ok((name.to_string(), var.as_tensor().copy()?)))
            .collect::<candle_core::Result<Vec<_>>>()?;
        let moments = self
            .adam
            .moments()
            .map(|(m, v)| (m.clone(), v.clone()))
            .collect();
        Ok(Checkpoint {
            progress,
            params,
            best: self.best.clone(),
            moments,
        })
    }

    /// Loads the best parameters into the controller (for evaluation).
    ///
    /// # Errors
    /// Restore failures.
    pub fn load_best(&self) -> Result<(), TrainError> {
        Ok(self.controller.parameters().restore(&self.best)?)
    }

    fn weights(&self) -> LossWeights {
        LossWeights {
            energy_lambda: self.config.energy_lambda,
            rest_hand_weight: self.config.rest_hand_weight,
        }
    }

    fn task_loss(
        &self,
        kind: LossKind,
        trials: &TrialBatch,
        trajectory: &Trajectory,
    ) -> Result<TaskLoss, TrainError> {
        let roles = trajectory.roles(trials)?;
        Ok(loss::task_loss(
            kind,
            self.weights(),
            &roles.active_m,
            &roles.goal_m,
            &roles.rest_m,
            &roles.rest_goal_m,
            &trajectory.commands,
        )?)
    }

    /// Draws one training batch of `kind` from the training generator.
    fn training_trials(&mut self, kind: LossKind) -> Result<TrialBatch, TrainError> {
        let batch = self.config.batch_size;
        Ok(match kind {
            LossKind::Reach => task::reach_training(
                &mut self.rng,
                batch,
                self.config.reach_steps,
                REACH_RADIUS_M,
                &self.device,
                self.dtype,
            )?,
            LossKind::Hold => task::hold(
                &mut self.rng,
                batch,
                self.config.hold_steps,
                HOLD_FORCE_STD_N,
                self.config.hold_force_sampling,
                &self.device,
                self.dtype,
            )?,
        })
    }

    /// One task batch forward with gradients; returns its loss.
    fn training_batch(&mut self, kind: LossKind) -> Result<TaskLoss, TrainError> {
        let trials = self.training_trials(kind)?;
        let settings = self.config.training_loop();
        let trajectory = closed_loop::run_with_plant_path(
            self.controller.as_ref(),
            &trials,
            &settings,
            &mut self.rng,
            self.implementation,
        )?;
        self.task_loss(kind, &trials, &trajectory)
    }

    /// Sets the loss scales of `loss_normalization = "initial"` from the untrained controller's
    /// loss on one batch of each task (drawn from the training generator, before update 1).
    fn initialise_scales(&mut self) -> Result<(), TrainError> {
        if self.progress.loss_scales.initialised
            || self.config.loss_normalization != LossNormalization::Initial
        {
            return Ok(());
        }
        let reach = scalar(&self.training_batch(LossKind::Reach)?.total.detach())?;
        let hold = scalar(&self.training_batch(LossKind::Hold)?.total.detach())?;
        self.progress.loss_scales = LossScales {
            reach,
            hold,
            initialised: true,
        };
        Ok(())
    }

    /// One update. Returns `Ok(false)` when the loss or the gradient was not finite: the update
    /// was not applied and the run is marked diverged.
    ///
    /// # Errors
    /// Tensor and plant failures other than non-finite values.
    pub fn update(&mut self) -> Result<bool, TrainError> {
        self.initialise_scales()?;
        let params = self.controller.vars();
        let mut grads: Vec<Option<Tensor>> = vec![None; params.len()];
        let mut raw = [0.0f64; 2];
        for (i, kind) in [LossKind::Reach, LossKind::Hold].into_iter().enumerate() {
            let task_loss = match self.training_batch(kind) {
                Ok(l) => l,
                Err(e) if e.is_non_finite() => return self.diverge(),
                Err(e) => return Err(e),
            };
            raw[i] = scalar(&task_loss.total)?;
            if !raw[i].is_finite() {
                return self.diverge();
            }
            let scale = match kind {
                LossKind::Reach => self.progress.loss_scales.reach,
                LossKind::Hold => self.progress.loss_scales.hold,
            };
            // One backward per task batch; only the parameters' gradients are kept, so this
            // batch's graph and the gradients of its intermediates die here.
            let store = controllers::backward(&task_loss.total.affine(1.0 / scale, 0.0)?)?;
            accumulate(&mut grads, parameter_gradients(&params, &store))?;
        }
        let norm = clip_grad_norm(&mut grads, self.config.grad_clip_norm)?;
        if !norm.is_finite() {
            return self.diverge();
        }
        self.adam.step(&grads)?;
        if self.config.loss_normalization == LossNormalization::Running {
            let scales = &mut self.progress.loss_scales;
            if scales.initialised {
                scales.reach =
                    RUNNING_SCALE_DECAY * scales.reach + (1.0 - RUNNING_SCALE_DECAY) * raw[0];
                scales.hold =
                    RUNNING_SCALE_DECAY * scales.hold + (1.0 - RUNNING_SCALE_DECAY) * raw[1];
            } else {
                *scales = LossScales {
                    reach: raw[0],
                    hold: raw[1],
                    initialised: true,
                };
            }
        }
        self.progress.update += 1;
        self.progress.last_train_losses = Some((raw[0], raw[1]));
        Ok(true)
    }

    fn diverge(&mut self) -> Result<bool, TrainError> {
        self.progress.training_status = RunStatus::Diverged.to_string();
        Ok(false)
    }

    /// Validates the current parameters on the fixed validation set, records the curve row,
    /// updates early stopping and the best parameters.
    ///
    /// # Errors
    /// Tensor and plant failures.
    pub fn validate(&mut self, wall_seconds: f64) -> Result<Validation, TrainError> {
        let sets = ValidationSet::build(&self.config, &self.device, self.dtype)?;
        let settings = self.config.validation_loop();
        let rollout = |trials: &TrialBatch, mut rng: ChaCha8Rng| {
            closed_loop::run_with_plant_path(
                self.controller.as_ref(),
                trials,
                &settings,
                &mut rng,
                self.implementation,
            )
        };
        let reach = rollout(
            &sets.reach,
            generator(self.config.seed, RngStream::ValidationReach),
        )?;
        let hold = rollout(&sets.hold, sets.hold_rng.clone())?;
        let reach_loss = self.task_loss(LossKind::Reach, &sets.reach, &reach)?;
        let hold_loss = self.task_loss(LossKind::Hold, &sets.hold, &hold)?;
        let val_reach_loss = scalar(&reach_loss.total)?;
        let val_hold_loss = scalar(&hold_loss.total)?;
        let energy = 0.5 * (scalar(&reach_loss.energy)? + scalar(&hold_loss.energy)?);
        let reach_record = rollout_record(Task::Reach, &sets.reach, &reach)?;
        let hold_record = rollout_record(Task::Hold, &sets.hold, &hold)?;
        let success_rate = success_rate(
            reach_success_rate_per_side(&reach_record)?,
            hold_success_rate_per_side(&hold_record)?,
        )
        .expect("validation sets have trials on both sides");
        let val_loss = val_reach_loss + val_hold_loss;
        let verdict = self
            .progress
            .early_stopping
            .observe(self.progress.update, val_loss);
        if verdict.is_best {
            self.best = self.controller.parameters().snapshot()?;
        }
        let (train_reach_loss, train_hold_loss) = match self.progress.last_train_losses {
            Some((r, h)) => (Some(r), Some(h)),
            None => (None, None),
        };
        let point = CurvePoint {
            update: self.progress.update,
            train_reach_loss,
            train_hold_loss,
            val_reach_loss,
            val_hold_loss,
            val_loss,
            val_success_rate: success_rate,
            energy,
            wall_seconds,
        };
        self.progress.curve.push(point.clone());
        Ok(Validation {
            point,
            stop: verdict.stop,
        })
    }

    /// The status training ended with (or `running`).
    pub fn training_status(&self) -> RunStatus {
        self.progress
            .training_status
            .parse()
            .unwrap_or(RunStatus::Running)
    }

    /// Marks how training ended.
    pub fn finish(&mut self, status: RunStatus) {
        self.progress.training_status = status.to_string();
    }

    /// Whether the next update should be followed by a validation.
    pub fn validation_due(&self) -> bool {
        let update = self.progress.update;
        update.is_multiple_of(self.config.validate_every) || update == self.config.max_updates
    }

    /// Elapsed seconds recorded by the last validation (for resumed wall clocks).
    pub fn recorded_wall_seconds(&self) -> f64 {
        self.progress
            .curve
            .last()
            .map(|p| p.wall_seconds)
            .unwrap_or(0.0)
    }
}

/// The fixed validation set: reach trials at every target × both sides (groups of 16) and hold
/// trials at σ = 0.5 N, drawn from the run's validation streams (so every validation, and every
/// model of the same seed, sees the same trials and noise).
struct ValidationSet {
    reach: TrialBatch,
    hold: TrialBatch,
    /// The hold stream after the forces were drawn: its noise continues from here.
    hold_rng: ChaCha8Rng,
}

impl ValidationSet {
    fn build(config: &RunConfig, device: &Device, dtype: DType) -> Result<Self, TrainError> {
        let repetitions = config.validation_trials / VALIDATION_REACH_GROUP;
        let reach = task::reach_evaluation(
            config.reach_steps,
            REACH_RADIUS_M,
            repetitions,
            device,
            dtype,
        )?;
        let mut hold_rng = generator(config.seed, RngStream::ValidationHold);
        let hold = task::hold(
            &mut hold_rng,
            config.validation_trials,
            config.hold_steps,
            HOLD_FORCE_STD_N,
            config.hold_force_sampling,
            device,
            dtype,
        )?;
        Ok(Self {
            reach,
            hold,
            hold_rng,
        })
    }
}

/// A scalar tensor's value as f64.
///
/// # Errors
/// A tensor that is not a scalar.
pub fn scalar(t: &Tensor) -> candle_core::Result<f64> {
    t.to_dtype(DType::F64)?.to_scalar::<f64>()
}

/// Seconds since `start`.
pub fn seconds_since(start: Instant) -> f64 {
    start.elapsed().as_secs_f64()
}

/// Why a run capped at `cap` cannot be extended when `cap` is not a multiple of `validate_every`.
pub(crate) fn not_a_validation_update(cap: usize, validate_every: usize) -> String {
    format!(
        "its cap max_updates = {cap} is not a multiple of validate_every = {validate_every}, so it \
         validated at its cap where a longer run does not (the two would differ)"
    )
}

/// The cap of `found` (a resolved config's TOML) when it is `config` with a lower `max_updates`,
/// else `None`.
fn lower_cap_of(found: &str, config: &RunConfig) -> Option<usize> {
    lower_cap(
        &RunConfig::from_toml_str(found, "a checkpoint's config").ok()?,
        config,
    )
}

/// `other`'s cap when `other` is `config` with a lower `max_updates` (a shorter run of it), else
/// `None`.
pub(crate) fn lower_cap(other: &RunConfig, config: &RunConfig) -> Option<usize> {
    let same_otherwise = RunConfig {
        max_updates: config.max_updates,
        ..other.clone()
    } == *config;
    (same_otherwise && other.max_updates < config.max_updates).then_some(other.max_updates)
}
