//! The configuration of one training run: every key PROTOCOL.md names, its default (the protocol's
//! value), its allowed range, and the checked [`RunConfig`] built from a TOML table.
//!
//! Loading is two-staged so that command-line overrides can be applied to the raw table before
//! validation: [`load_table`] (file → TOML table), [`apply_override`] (`key=value`), then
//! [`RunConfig::from_table`] (table → checked config; unknown keys, wrong types and out-of-range
//! values are refused with the key's name and its allowed values).

use std::fmt;
use std::path::Path;
use std::str::FromStr;

use toml::{Table, Value};

use crate::error::ConfigError;

/// The controller family of PROTOCOL §2 (config key `model`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ModelKind {
    /// One GRU of 128 units.
    Monolithic,
    /// Two GRUs of 64 units, no communication channel.
    Bilateral,
    /// Two GRUs of 64 units joined by a learned, delayed channel.
    BilateralCc,
}

/// What is detached at every 10-step chunk boundary (config key `truncate`, PROTOCOL §3).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Truncation {
    /// The controller's recurrent state only (GRU hidden states and the channel's delay buffer).
    Controller,
    /// Also the plant state and the sensory delay buffers (the literal reading).
    All,
}

/// How the two task losses are scaled before they are summed (config key `loss_normalization`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum LossNormalization {
    /// Each task loss is its per-step, per-trial mean; the two are summed unscaled.
    Mean,
    /// Each task loss is divided by the untrained controller's loss on one batch.
    Initial,
    /// Each task loss is divided by an exponential moving average (decay 0.9) of its own value.
    Running,
}

/// How the hold task's endpoint force is drawn (config key `hold_force_sampling`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum HoldForceSampling {
    /// A new force every step.
    PerStep,
    /// One constant force per trial.
    PerTrial,
}

macro_rules! named_enum {
    ($ty:ty, $key:literal, { $($variant:path => $name:literal),+ $(,)? }) => {
        impl $ty {
            /// The config spelling of every variant, in order.
            pub const NAMES: &'static [&'static str] = &[$($name),+];

            /// The config spelling of this variant.
            pub fn as_str(self) -> &'static str {
                match self { $($variant => $name),+ }
            }
        }

        impl fmt::Display for $ty {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(self.as_str())
            }
        }

        impl FromStr for $ty {
            type Err = ConfigError;

            fn from_str(text: &str) -> Result<Self, ConfigError> {
                match text {
                    $($name => Ok($variant),)+
                    other => Err(ConfigError::OutOfRange {
                        key: $key.to_string(),
                        value: format!("{other:?}"),
                        allowed: quoted_list(Self::NAMES),
                    }),
                }
            }
        }
    };
}

named_enum!(ModelKind, "model", {
    ModelKind::Monolithic => "monolithic",
    ModelKind::Bilateral => "bilateral",
    ModelKind::BilateralCc => "bilateral_cc",
});
named_enum!(Truncation, "truncate", {
    Truncation::Controller => "controller",
    Truncation::All => "all",
});
named_enum!(LossNormalization, "loss_normalization", {
    LossNormalization::Mean => "mean",
    LossNormalization::Initial => "initial",
    LossNormalization::Running => "running",
});
named_enum!(HoldForceSampling, "hold_force_sampling", {
    HoldForceSampling::PerStep => "per_step",
    HoldForceSampling::PerTrial => "per_trial",
});

fn quoted_list(names: &[&str]) -> String {
    names
        .iter()
        .map(|n| format!("\"{n}\""))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The inter-hemispheric delay of the shipped `bilateral_cc` config, in steps (PROTOCOL §4).
pub const DEFAULT_DELAY_STEPS: usize = 5;

/// One checked run configuration. `Default` is the protocol's single-run default (PROTOCOL §3–§4):
/// bilateral w/ CC, δ = 5, λ = 1e−3, k = 0.1, seed 0.
#[derive(Clone, Debug, PartialEq)]
pub struct RunConfig {
    /// Controller family (`model`).
    pub model: ModelKind,
    /// Inter-hemispheric delay in steps of 10 ms (`delay_steps`); `Some` exactly for
    /// [`ModelKind::BilateralCc`].
    pub delay_steps: Option<usize>,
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
    pub hold_force_sampling: HoldForceSampling,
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
            model: ModelKind::BilateralCc,
            delay_steps: Some(DEFAULT_DELAY_STEPS),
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
            hold_force_sampling: HoldForceSampling::PerStep,
            vision_delay_steps: 5,
            proprio_delay_steps: 2,
            sensory_noise_std: 0.0,
            movement_variance_scale: 0.1,
        }
    }
}

/// The allowed values of one key, used for checking and for error messages.
#[derive(Clone, Copy, Debug)]
enum Range {
    /// An integer in `min..=max`, optionally a multiple of `step`.
    Int {
        min: i64,
        max: i64,
        multiple_of: i64,
    },
    /// A finite float in `[min, max]`, or `(min, max]` when `min_exclusive`.
    Float {
        min: f64,
        max: f64,
        min_exclusive: bool,
    },
    /// One of the listed strings.
    Choice(&'static [&'static str]),
}

impl fmt::Display for Range {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Range::Int {
                min,
                max,
                multiple_of,
            } => {
                write!(f, "an integer in {min}..={max}")?;
                if multiple_of > 1 {
                    write!(f, " and a multiple of {multiple_of}")?;
                }
                Ok(())
            }
            Range::Float {
                min,
                max,
                min_exclusive,
            } => {
                let open = if min_exclusive { "(" } else { "[" };
                write!(f, "a finite number in {open}{min}, {max}]")
            }
            Range::Choice(names) => write!(f, "one of {}", quoted_list(names)),
        }
    }
}

const fn int(min: i64, max: i64) -> Range {
    Range::Int {
        min,
        max,
        multiple_of: 1,
    }
}

const fn float(min: f64, max: f64) -> Range {
    Range::Float {
        min,
        max,
        min_exclusive: false,
    }
}

const fn positive(max: f64) -> Range {
    Range::Float {
        min: 0.0,
        max,
        min_exclusive: true,
    }
}

/// Every key of a run config, in the order the resolved `config.toml` lists them, with its range.
const KEYS: &[(&str, Range)] = &[
    ("model", Range::Choice(ModelKind::NAMES)),
    ("delay_steps", int(0, 200)),
    ("energy_lambda", float(0.0, 100.0)),
    ("noise_k", float(0.0, 5.0)),
    ("seed", int(0, i64::MAX)),
    (
        "batch_size",
        Range::Int {
            min: 2,
            max: 65_536,
            multiple_of: 2,
        },
    ),
    ("reach_steps", int(1, 10_000)),
    ("hold_steps", int(1, 10_000)),
    (
        // The validation set is built like §5's evaluation: 8 targets × 2 sides × repetitions.
        "validation_trials",
        Range::Int {
            min: 16,
            max: 65_536,
            multiple_of: 16,
        },
    ),
    ("max_updates", int(0, 10_000_000)),
    ("validate_every", int(1, 10_000_000)),
    ("patience", int(1, 1_000_000)),
    ("grad_clip_norm", positive(1e6)),
    ("truncate", Range::Choice(Truncation::NAMES)),
    (
        "loss_normalization",
        Range::Choice(LossNormalization::NAMES),
    ),
    ("rest_hand_weight", float(0.0, 1000.0)),
    (
        "hold_force_sampling",
        Range::Choice(HoldForceSampling::NAMES),
    ),
    ("vision_delay_steps", int(0, 100)),
    ("proprio_delay_steps", int(0, 100)),
    ("sensory_noise_std", float(0.0, 1.0)),
    ("movement_variance_scale", positive(1e6)),
];

/// The names of every run-config key, in canonical order.
pub fn key_names() -> impl Iterator<Item = &'static str> {
    KEYS.iter().map(|(name, _)| *name)
}

fn range_of(key: &str) -> Option<Range> {
    KEYS.iter().find(|(name, _)| *name == key).map(|(_, r)| *r)
}

fn type_name(value: &Value) -> String {
    match value {
        Value::String(s) => format!("the string {s:?}"),
        Value::Integer(i) => format!("the integer {i}"),
        Value::Float(x) => format!("the float {x}"),
        Value::Boolean(b) => format!("the boolean {b}"),
        Value::Datetime(d) => format!("the datetime {d}"),
        Value::Array(_) => "an array".to_string(),
        Value::Table(_) => "a table".to_string(),
    }
}

fn out_of_range(key: &str, value: impl fmt::Display, range: Range) -> ConfigError {
    ConfigError::OutOfRange {
        key: key.to_string(),
        value: value.to_string(),
        allowed: range.to_string(),
    }
}

/// Checks `value` against the range of `key` and returns it as a checked integer.
fn get_int(key: &str, value: &Value) -> Result<i64, ConfigError> {
    let range = range_of(key).expect("integer key listed in KEYS");
    let Range::Int {
        min,
        max,
        multiple_of,
    } = range
    else {
        unreachable!("{key} is not an integer key")
    };
    let Value::Integer(i) = *value else {
        return Err(ConfigError::WrongType {
            key: key.to_string(),
            expected: "an integer",
            found: type_name(value),
        });
    };
    if i < min || i > max || i % multiple_of != 0 {
        return Err(out_of_range(key, i, range));
    }
    Ok(i)
}

fn get_usize(key: &str, value: &Value) -> Result<usize, ConfigError> {
    let i = get_int(key, value)?;
    usize::try_from(i).map_err(|_| out_of_range(key, i, range_of(key).expect("listed")))
}

/// Checks `value` against the range of `key`; integers are accepted for float keys.
fn get_float(key: &str, value: &Value) -> Result<f64, ConfigError> {
    let range = range_of(key).expect("float key listed in KEYS");
    let Range::Float {
        min,
        max,
        min_exclusive,
    } = range
    else {
        unreachable!("{key} is not a float key")
    };
    let x = match *value {
        Value::Float(x) => x,
        Value::Integer(i) => i as f64,
        _ => {
            return Err(ConfigError::WrongType {
                key: key.to_string(),
                expected: "a number",
                found: type_name(value),
            })
        }
    };
    let below = if min_exclusive { x <= min } else { x < min };
    if !x.is_finite() || below || x > max {
        return Err(out_of_range(key, x, range));
    }
    Ok(x)
}

fn get_choice<T: FromStr<Err = ConfigError>>(key: &str, value: &Value) -> Result<T, ConfigError> {
    match value {
        Value::String(s) => s.parse(),
        other => Err(ConfigError::WrongType {
            key: key.to_string(),
            expected: "a string",
            found: type_name(other),
        }),
    }
}

/// Reads a TOML file into a table (no validation yet).
///
/// # Errors
/// [`ConfigError::Io`] when the file cannot be read, [`ConfigError::Parse`] when it is not TOML.
pub fn load_table(path: &Path) -> Result<Table, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_table(&text, &path.display().to_string())
}

/// Parses TOML text into a table; `origin` names the text in errors (a path, or "the embedded
/// default config").
///
/// # Errors
/// [`ConfigError::Parse`] when the text is not TOML.
pub fn parse_table(text: &str, origin: &str) -> Result<Table, ConfigError> {
    text.parse::<Table>().map_err(|e| ConfigError::Parse {
        origin: origin.to_string(),
        message: e.to_string().trim().to_string(),
    })
}

/// Applies a command-line override `key=value` to a raw config table. The value is read as a TOML
/// value (`noise_k=0.2`, `truncate="all"`); a bare word that is not TOML is taken as a string
/// (`model=bilateral`). The key is checked later, by [`RunConfig::from_table`].
///
/// # Errors
/// [`ConfigError::BadOverride`] when the text has no `=` or an empty key.
pub fn apply_override(table: &mut Table, text: &str) -> Result<(), ConfigError> {
    let (key, raw) = text
        .split_once('=')
        .map(|(k, v)| (k.trim(), v.trim()))
        .filter(|(k, _)| !k.is_empty())
        .ok_or_else(|| ConfigError::BadOverride {
            text: text.to_string(),
        })?;
    let value = format!("value = {raw}")
        .parse::<Table>()
        .ok()
        .and_then(|mut t| t.remove("value"))
        .unwrap_or_else(|| Value::String(raw.to_string()));
    table.insert(key.to_string(), value);
    Ok(())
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
        config.model = get_choice("model", model)?;
        config.delay_steps = None;
        for (key, value) in table {
            match key.as_str() {
                "model" => {}
                "delay_steps" => config.delay_steps = Some(get_usize(key, value)?),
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
                "truncate" => config.truncate = get_choice(key, value)?,
                "loss_normalization" => config.loss_normalization = get_choice(key, value)?,
                "rest_hand_weight" => config.rest_hand_weight = get_float(key, value)?,
                "hold_force_sampling" => config.hold_force_sampling = get_choice(key, value)?,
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
        match (config.model, config.delay_steps) {
            (ModelKind::BilateralCc, None) => config.delay_steps = Some(DEFAULT_DELAY_STEPS),
            (ModelKind::BilateralCc, Some(_)) => {}
            (other, Some(_)) => {
                return Err(ConfigError::Conflict {
                    key: "delay_steps".to_string(),
                    message: format!(
                        "applies only to model = \"bilateral_cc\", not to model = \"{other}\""
                    ),
                })
            }
            (_, None) => {}
        }
        Ok(config)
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

    /// The lag of the communication channel in steps, `max(δ, 1)` (PROTOCOL §2); `None` without a
    /// channel.
    pub fn channel_lag_steps(&self) -> Option<usize> {
        self.delay_steps.map(|d| d.max(1))
    }

    /// The resolved config as TOML: every key, in canonical order, `model` first on its own
    /// unindented line; `delay_steps` only for `bilateral_cc`. The text is stable across versions
    /// of the `toml` crate (written here, not by a serializer), because run ids hash it.
    pub fn to_toml_string(&self) -> String {
        let mut out = String::new();
        for key in key_names() {
            let value = match key {
                "model" => Some(quote(self.model.as_str())),
                "delay_steps" => self.delay_steps.map(|d| d.to_string()),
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

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<RunConfig, ConfigError> {
        RunConfig::from_toml_str(text, "test")
    }

    #[test]
    fn defaults_are_the_protocols() {
        let c = parse("model = \"bilateral_cc\"").unwrap();
        assert_eq!(c, RunConfig::default());
        assert_eq!(c.delay_steps, Some(5));
        assert_eq!(c.channel_lag_steps(), Some(5));
        let c = parse("model = \"bilateral_cc\"\ndelay_steps = 0").unwrap();
        assert_eq!(c.channel_lag_steps(), Some(1));
        let m = parse("model = \"monolithic\"").unwrap();
        assert_eq!(m.delay_steps, None);
        assert_eq!(m.energy_lambda, 1e-3);
        assert_eq!(m.noise_k, 0.1);
    }

    #[test]
    fn resolved_toml_round_trips() {
        let mut c = RunConfig {
            energy_lambda: 1e-4,
            noise_k: 0.05,
            seed: 7,
            truncate: Truncation::All,
            loss_normalization: LossNormalization::Running,
            hold_force_sampling: HoldForceSampling::PerTrial,
            sensory_noise_std: 0.001,
            ..RunConfig::default()
        };
        let text = c.to_toml_string();
        assert!(text.starts_with("model = \"bilateral_cc\"\n"), "{text}");
        assert_eq!(parse(&text).unwrap(), c);
        c.model = ModelKind::Bilateral;
        c.delay_steps = None;
        let text = c.to_toml_string();
        assert!(
            !text.lines().any(|l| l.starts_with("delay_steps")),
            "{text}"
        );
        assert_eq!(parse(&text).unwrap(), c);
    }

    #[test]
    fn errors_name_the_key_and_range() {
        let cases = [
            ("model = \"transformer\"", "`model`", "\"monolithic\""),
            (
                "model = \"bilateral\"\nnoise_k = -0.1",
                "`noise_k`",
                "[0, 5]",
            ),
            (
                "model = \"monolithic\"\ndelay_steps = 5",
                "`delay_steps`",
                "bilateral_cc",
            ),
            (
                "model = \"bilateral\"\nnoise_kk = 0.1",
                "`noise_kk`",
                "noise_k",
            ),
            (
                "model = \"bilateral\"\nbatch_size = 7",
                "`batch_size`",
                "multiple of 2",
            ),
            (
                "model = \"bilateral\"\nseed = \"zero\"",
                "`seed`",
                "an integer",
            ),
            (
                "model = \"bilateral\"\ntruncate = \"none\"",
                "`truncate`",
                "\"controller\"",
            ),
            (
                "model = \"bilateral\"\nvalidation_trials = 100",
                "`validation_trials`",
                "16",
            ),
            (
                "model = \"bilateral\"\ngrad_clip_norm = 0",
                "`grad_clip_norm`",
                "(0, ",
            ),
            ("noise_k = 0.1", "`model`", "required"),
        ];
        for (text, key, allowed) in cases {
            let message = parse(text).unwrap_err().to_string();
            assert!(message.contains(key), "{text:?} gave {message:?}");
            assert!(message.contains(allowed), "{text:?} gave {message:?}");
        }
        let message = parse("model = [").unwrap_err().to_string();
        assert!(message.contains("not valid TOML"), "{message}");
    }

    #[test]
    fn overrides_apply_before_validation() {
        let mut table = parse_table("model = \"bilateral_cc\"", "test").unwrap();
        apply_override(&mut table, "noise_k=0.2").unwrap();
        apply_override(&mut table, "truncate = \"all\"").unwrap();
        apply_override(&mut table, "model=bilateral_cc").unwrap();
        apply_override(&mut table, "delay_steps=10").unwrap();
        let c = RunConfig::from_table(&table, "test").unwrap();
        assert_eq!(c.noise_k, 0.2);
        assert_eq!(c.truncate, Truncation::All);
        assert_eq!(c.delay_steps, Some(10));
        assert!(matches!(
            apply_override(&mut table, "noise_k"),
            Err(ConfigError::BadOverride { .. })
        ));
        apply_override(&mut table, "bogus=1").unwrap();
        let message = RunConfig::from_table(&table, "test")
            .unwrap_err()
            .to_string();
        assert!(message.contains("`bogus`"), "{message}");
    }

    #[test]
    fn integers_are_accepted_for_float_keys() {
        let c = parse("model = \"bilateral\"\nenergy_lambda = 0\nrest_hand_weight = 2").unwrap();
        assert_eq!(c.energy_lambda, 0.0);
        assert_eq!(c.rest_hand_weight, 2.0);
    }
}
