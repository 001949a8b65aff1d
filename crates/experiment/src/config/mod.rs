//! The configuration of one training run: every key docs/protocol.md names, its default (the
//! protocol's value), its allowed range, and the checked [`RunConfig`] built from a TOML table.
//!
//! Loading is two-staged so that command-line overrides can be applied to the raw table before
//! validation: [`load_table`] (file → TOML table), [`apply_override`] (`key=value`), then
//! [`RunConfig::from_table`] (table → checked config; unknown keys, wrong types and out-of-range
//! values are refused with the key's name and its allowed values).
//!
//! `choice` holds the named choices (`model`, `truncate`, …), `key` every key's range and the
//! checked readers of its values, `table` the raw tables and overrides; this file the checked
//! [`RunConfig`], its defaults and its resolved TOML form.

mod choice;
mod key;
mod table;
#[cfg(test)]
mod tests;

use std::path::Path;

use toml::Table;

pub use choice::LossNormalization;
pub use key::key_names;
pub use table::{apply_override, load_table, parse_table, read_config_text, MAX_CONFIG_BYTES};

use closed_loop::Truncation;
use controllers::{BuildOptions, Implementation, Init, ModelSpec, DEFAULT_CHANNEL_WIDTH};
use plant::ForceSampling;

use key::{check_float, check_unsigned, get_choice, get_float, get_int, get_name, get_usize};

use crate::error::ConfigError;

/// The inter-hemispheric delay of the shipped `bilateral_cc` config, in steps
/// (docs/protocol.md §4).
pub const DEFAULT_DELAY_STEPS: usize = 5;

/// One checked run configuration. `Default` is the protocol's single-run default
/// (docs/protocol.md §3–§4): bilateral w/ CC, δ = 5, λ = 1e−3, k = 0.1, seed 0.
#[derive(Clone, Debug, PartialEq)]
pub struct RunConfig {
    /// Controller family (`model`) and, for `bilateral_cc`, the inter-hemispheric delay δ in
    /// steps of 10 ms (`delay_steps`, which no other family has).
    pub model: ModelSpec,
    /// Values per message of the channel, W (`channel_width`, 1–64; default 64, the hidden size,
    /// as in the study). Only `bilateral_cc` has a channel; the key is refused for the others. A
    /// width other than the default appears in the run id (`-wW`) and the resolved config; the
    /// default is written nowhere, so runs from before the key keep their ids.
    pub channel_width: usize,
    /// Where every parameter starts (`init`): `"motornet"` (MotorNet's GRU policy, readout bias
    /// −5; the default) or `"pytorch"` (PyTorch's module defaults, commands near 0.5 at the
    /// start); see [`Init`]. Like `channel_width`, the resolved config and the run id name it only
    /// when it is not the default, so runs from before the key keep their ids.
    pub init: Init,
    /// Weight λ of the energy term (`energy_lambda`, dimensionless).
    pub energy_lambda: f64,
    /// Gain k of the signal-dependent motor noise (`noise_k`, dimensionless).
    pub noise_k: f64,
    /// Seed of every generator the run owns (`seed`).
    pub seed: u64,
    /// Trials per task batch, half left-active and half right-active (`batch_size`).
    pub batch_size: usize,
    /// Steps of 10 ms in a reach trial (`reach_steps`).
    pub reach_steps: usize,
    /// Steps of 10 ms in a hold trial (`hold_steps`).
    pub hold_steps: usize,
    /// Trials per task in the fixed validation set (`validation_trials`).
    pub validation_trials: usize,
    /// Update cap (`max_updates`).
    pub max_updates: usize,
    /// Updates between validations (`validate_every`).
    pub validate_every: usize,
    /// Validations without sufficient improvement before early stopping (`patience`).
    pub patience: usize,
    /// Global gradient-norm clipping threshold (`grad_clip_norm`).
    pub grad_clip_norm: f64,
    /// What truncated BPTT detaches (`truncate`).
    pub truncate: Truncation,
    /// How task losses are scaled before summing (`loss_normalization`).
    pub loss_normalization: LossNormalization,
    /// Weight of the resting hand's distance term (`rest_hand_weight`, dimensionless).
    pub rest_hand_weight: f64,
    /// How hold forces are drawn (`hold_force_sampling`).
    pub hold_force_sampling: ForceSampling,
    /// Vision delay in steps (`vision_delay_steps`; 5 = 50 ms).
    pub vision_delay_steps: usize,
    /// Proprioceptive delay in steps (`proprio_delay_steps`; 2 = 20 ms).
    pub proprio_delay_steps: usize,
    /// Std of the Gaussian sensory noise on vision (m) and proprioception (normalised units)
    /// (`sensory_noise_std`).
    pub sensory_noise_std: f64,
    /// Scale of the movement-variance metric (`movement_variance_scale`; unrelated to `noise_k`).
    pub movement_variance_scale: f64,
}

impl Default for RunConfig {
    fn default() -> Self {
        Self {
            model: ModelSpec::BilateralCc {
                delay_steps: DEFAULT_DELAY_STEPS,
            },
            channel_width: DEFAULT_CHANNEL_WIDTH,
            init: Init::MotorNet,
            energy_lambda: 1e-3,
            noise_k: 0.1,
            seed: 0,
            batch_size: 128,
            reach_steps: 100,
            hold_steps: 100,
            validation_trials: 256,
            max_updates: 5000,
            validate_every: 50,
            patience: 10,
            grad_clip_norm: 1.0,
            truncate: Truncation::Controller,
            loss_normalization: LossNormalization::Mean,
            rest_hand_weight: 1.0,
            hold_force_sampling: ForceSampling::PerStep,
            vision_delay_steps: 5,
            proprio_delay_steps: 2,
            sensory_noise_std: 0.0,
            movement_variance_scale: 0.1,
        }
    }
}

impl RunConfig {
    /// Builds a checked config from a raw table: the protocol's defaults, overridden by every key
    /// present. `origin` names the table's source in errors.
    ///
    /// # Errors
    /// [`ConfigError::UnknownKey`], [`ConfigError::WrongType`], [`ConfigError::OutOfRange`], and
    /// [`ConfigError::Conflict`] for `delay_steps` on a model without a channel. A table without
    /// `model` is [`ConfigError::Missing`].
    pub fn from_table(table: &Table, origin: &str) -> Result<Self, ConfigError> {
        let mut config = RunConfig::default();
        let model = table.get("model").ok_or_else(|| ConfigError::Missing {
            key: "model".to_string(),
            origin: origin.to_string(),
        })?;
        let model = get_name("model", model, ModelSpec::NAMES)?;
        let mut delay_steps = None;
        let mut channel_width = None;
        for (key, value) in table {
            match key.as_str() {
                "model" => {}
                "delay_steps" => delay_steps = Some(get_usize(key, value)?),
                "channel_width" => channel_width = Some(get_usize(key, value)?),
                "init" => {
                    config.init = Init::named(get_name(key, value, Init::NAMES)?).expect("listed")
                }
                "energy_lambda" => config.energy_lambda = get_float(key, value)?,
                "noise_k" => config.noise_k = get_float(key, value)?,
                "seed" => config.seed = get_int(key, value)? as u64,
                "batch_size" => config.batch_size = get_usize(key, value)?,
                "reach_steps" => config.reach_steps = get_usize(key, value)?,
                "hold_steps" => config.hold_steps = get_usize(key, value)?,
                "validation_trials" => config.validation_trials = get_usize(key, value)?,
                "max_updates" => config.max_updates = get_usize(key, value)?,
                "validate_every" => config.validate_every = get_usize(key, value)?,
                "patience" => config.patience = get_usize(key, value)?,
                "grad_clip_norm" => config.grad_clip_norm = get_float(key, value)?,
                "truncate" => {
                    let name = get_name(key, value, Truncation::NAMES)?;
                    config.truncate = Truncation::from_name(name).expect("listed");
                }
                "loss_normalization" => config.loss_normalization = get_choice(key, value)?,
                "rest_hand_weight" => config.rest_hand_weight = get_float(key, value)?,
                "hold_force_sampling" => {
                    let name = get_name(key, value, ForceSampling::NAMES)?;
                    config.hold_force_sampling = ForceSampling::from_name(name).expect("listed");
                }
                "vision_delay_steps" => config.vision_delay_steps = get_usize(key, value)?,
                "proprio_delay_steps" => config.proprio_delay_steps = get_usize(key, value)?,
                "sensory_noise_std" => config.sensory_noise_std = get_float(key, value)?,
                "movement_variance_scale" => {
                    config.movement_variance_scale = get_float(key, value)?
                }
                unknown => {
                    return Err(ConfigError::UnknownKey {
                        key: unknown.to_string(),
                        origin: origin.to_string(),
                        allowed: key_names().collect::<Vec<_>>().join(", "),
                    })
                }
            }
        }
        config.model = match (model, delay_steps) {
            ("bilateral_cc", delay) => ModelSpec::BilateralCc {
                delay_steps: delay.unwrap_or(DEFAULT_DELAY_STEPS),
            },
            (other, Some(_)) => {
                return Err(ConfigError::Conflict {
                    key: "delay_steps".to_string(),
                    message: format!(
                        "applies only to model = \"bilateral_cc\", not to model = \"{other}\""
                    ),
                })
            }
            (other, None) => ModelSpec::named(other, 0).expect("a listed model name"),
        };
        match (config.model, channel_width) {
            (ModelSpec::BilateralCc { .. }, Some(width)) => config.channel_width = width,
            (_, Some(_)) => {
                return Err(ConfigError::Conflict {
                    key: "channel_width".to_string(),
                    message: format!(
                        "applies only to model = \"bilateral_cc\", not to model = \"{model}\""
                    ),
                })
            }
            (_, None) => {}
        }
        Ok(config)
    }

    /// Checks every value against its key's range, as [`RunConfig::from_table`] does for a parsed
    /// config: a config built or changed in code (a sweep point, a test, a bench) is refused
    /// exactly as its TOML would be.
    ///
    /// # Errors
    /// [`ConfigError::OutOfRange`] naming the first key (in canonical order) out of range.
    pub fn check(&self) -> Result<(), ConfigError> {
        if let Some(delay) = self.model.delay_steps() {
            check_unsigned("delay_steps", delay)?;
            check_unsigned("channel_width", self.channel_width)?;
        }
        check_float("energy_lambda", self.energy_lambda)?;
        check_float("noise_k", self.noise_k)?;
        check_unsigned("seed", self.seed)?;
        check_unsigned("batch_size", self.batch_size)?;
        check_unsigned("reach_steps", self.reach_steps)?;
        check_unsigned("hold_steps", self.hold_steps)?;
        check_unsigned("validation_trials", self.validation_trials)?;
        check_unsigned("max_updates", self.max_updates)?;
        check_unsigned("validate_every", self.validate_every)?;
        check_unsigned("patience", self.patience)?;
        check_float("grad_clip_norm", self.grad_clip_norm)?;
        check_float("rest_hand_weight", self.rest_hand_weight)?;
        check_unsigned("vision_delay_steps", self.vision_delay_steps)?;
        check_unsigned("proprio_delay_steps", self.proprio_delay_steps)?;
        check_float("sensory_noise_std", self.sensory_noise_std)?;
        check_float("movement_variance_scale", self.movement_variance_scale)?;
        Ok(())
    }

    /// Parses and checks TOML text (see [`RunConfig::from_table`]).
    ///
    /// # Errors
    /// As [`parse_table`] and [`RunConfig::from_table`].
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ConfigError> {
        Self::from_table(&parse_table(text, origin)?, origin)
    }

    /// Reads, parses and checks a config file.
    ///
    /// # Errors
    /// As [`load_table`] and [`RunConfig::from_table`].
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        Self::from_table(&load_table(path)?, &path.display().to_string())
    }

    /// The channel width when the model has a channel and the width is not the default (64), the
    /// only case in which the resolved config and the run id name it.
    pub fn non_default_channel_width(&self) -> Option<usize> {
        (self.model.delay_steps().is_some() && self.channel_width != DEFAULT_CHANNEL_WIDTH)
            .then_some(self.channel_width)
    }

    /// How the run's controller is built: its channel width and init, running `kernels`.
    pub fn build_options(&self, kernels: Implementation) -> BuildOptions {
        BuildOptions {
            channel_width: self.channel_width,
            init: self.init,
            kernels,
        }
    }

    /// The init when it is not the default (MotorNet's), the only case in which the resolved
    /// config and the run id name it.
    pub fn non_default_init(&self) -> Option<Init> {
        (self.init != Init::default()).then_some(self.init)
    }

    /// The resolved config as TOML: every key, in canonical order, `model` first on its own
    /// unindented line; `delay_steps` only for `bilateral_cc`, `channel_width` only for
    /// `bilateral_cc` at a width other than 64, `init` only when it is not `"motornet"`. The text is stable across versions
    /// of the `toml` crate (written here, not by a serializer), because run ids hash it.
    pub fn to_toml_string(&self) -> String {
        let mut out = String::new();
        for key in key_names() {
            let value = match key {
                "model" => Some(quote(self.model.name())),
                "delay_steps" => self.model.delay_steps().map(|d| d.to_string()),
                "channel_width" => self.non_default_channel_width().map(|w| w.to_string()),
                "init" => self.non_default_init().map(|i| quote(i.name())),
                "energy_lambda" => Some(number(self.energy_lambda)),
                "noise_k" => Some(number(self.noise_k)),
                "seed" => Some(self.seed.to_string()),
                "batch_size" => Some(self.batch_size.to_string()),
                "reach_steps" => Some(self.reach_steps.to_string()),
                "hold_steps" => Some(self.hold_steps.to_string()),
                "validation_trials" => Some(self.validation_trials.to_string()),
                "max_updates" => Some(self.max_updates.to_string()),
                "validate_every" => Some(self.validate_every.to_string()),
                "patience" => Some(self.patience.to_string()),
                "grad_clip_norm" => Some(number(self.grad_clip_norm)),
                "truncate" => Some(quote(self.truncate.as_str())),
                "loss_normalization" => Some(quote(self.loss_normalization.as_str())),
                "rest_hand_weight" => Some(number(self.rest_hand_weight)),
                "hold_force_sampling" => Some(quote(self.hold_force_sampling.as_str())),
                "vision_delay_steps" => Some(self.vision_delay_steps.to_string()),
                "proprio_delay_steps" => Some(self.proprio_delay_steps.to_string()),
                "sensory_noise_std" => Some(number(self.sensory_noise_std)),
                "movement_variance_scale" => Some(number(self.movement_variance_scale)),
                other => unreachable!("key {other} has no writer"),
            };
            if let Some(value) = value {
                out.push_str(key);
                out.push_str(" = ");
                out.push_str(&value);
                out.push('\n');
            }
        }
        out
    }
}

fn quote(text: &str) -> String {
    format!("\"{text}\"")
}

/// A float as TOML: Rust's shortest round-trip form (`0.001`, `1e-10`, `1.0`), always valid TOML.
fn number(x: f64) -> String {
    format!("{x:?}")
}
