//! Every run-config key with its allowed range, and the readers that check a TOML value against it
//! (errors name the key and its allowed values).

use std::fmt;
use std::str::FromStr;

use toml::Value;

use controllers::{Init, ModelSpec};
use plant::ForceSampling;

use closed_loop::Truncation;

use super::choice::{quoted_list, LossNormalization};
use crate::error::ConfigError;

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
    multiple(min, max, 1)
}

/// The multiples of `of` in `min..=max`.
const fn multiple(min: i64, max: i64, of: i64) -> Range {
    Range::Int {
        min,
        max,
        multiple_of: of,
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
    ("model", Range::Choice(ModelSpec::NAMES)),
    ("delay_steps", int(0, 200)),
    // A bottleneck: at most the hemisphere's hidden size (the study's width, the default).
    ("channel_width", int(1, 64)),
    ("init", Range::Choice(Init::NAMES)),
    ("energy_lambda", float(0.0, 100.0)),
    ("noise_k", float(0.0, 5.0)),
    ("seed", int(0, i64::MAX)),
    ("batch_size", multiple(2, 65_536, 2)),
    ("reach_steps", int(1, 10_000)),
    ("hold_steps", int(1, 10_000)),
    (
        // The validation set is built like §5's evaluation: 8 targets × 2 sides × repetitions.
        "validation_trials",
        multiple(16, 65_536, 16),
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
    ("hold_force_sampling", Range::Choice(ForceSampling::NAMES)),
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

/// [`ConfigError::WrongType`]: `key` holds `value` where `expected` was expected.
fn wrong_type(key: &str, expected: &'static str, value: &Value) -> ConfigError {
    ConfigError::WrongType {
        key: key.to_string(),
        expected,
        found: type_name(value),
    }
}

fn type_name(value: &Value) -> String {
    match value {
        Value::String(s) => format!("the string {s:?}"),
        Value::Integer(i) => format!("the integer {i}"),
        Value::Float(x) => format!("the float {x:?}"),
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
pub(super) fn get_int(key: &str, value: &Value) -> Result<i64, ConfigError> {
    let Value::Integer(i) = *value else {
        return Err(wrong_type(key, "an integer", value));
    };
    check_int(key, i)
}

/// `value` if the range of `key` `admits` it, else [`ConfigError::OutOfRange`] naming the range.
fn check_in<T: fmt::Display + Copy>(
    key: &str,
    value: T,
    admits: impl FnOnce(Range) -> bool,
) -> Result<T, ConfigError> {
    let range = range_of(key).expect("key listed in KEYS");
    if admits(range) {
        Ok(value)
    } else {
        Err(out_of_range(key, value, range))
    }
}

/// Checks the integer `i` against the range of `key`.
pub(super) fn check_int(key: &str, i: i64) -> Result<i64, ConfigError> {
    check_in(key, i, |range| match range {
        Range::Int {
            min,
            max,
            multiple_of,
        } => min <= i && i <= max && i % multiple_of == 0,
        _ => unreachable!("{key} is not an integer key"),
    })
}

/// Checks an unsigned value (a `usize` or `u64` field) against the range of `key`.
pub(super) fn check_unsigned(
    key: &str,
    n: impl TryInto<i64> + fmt::Display + Copy,
) -> Result<(), ConfigError> {
    match n.try_into() {
        Ok(i) => check_int(key, i).map(|_| ()),
        Err(_) => Err(out_of_range(key, n, range_of(key).expect("listed"))),
    }
}

pub(super) fn get_usize(key: &str, value: &Value) -> Result<usize, ConfigError> {
    let i = get_int(key, value)?;
    usize::try_from(i).map_err(|_| out_of_range(key, i, range_of(key).expect("listed")))
}

/// Checks `value` against the range of `key`; integers are accepted for float keys.
pub(super) fn get_float(key: &str, value: &Value) -> Result<f64, ConfigError> {
    let x = match *value {
        Value::Float(x) => x,
        Value::Integer(i) => i as f64,
        _ => return Err(wrong_type(key, "a number", value)),
    };
    check_float(key, x)
}

/// Checks the number `x` against the range of `key`. A refused value is shown in Rust's shortest
/// round-trip form (`1e300`, not its 301 digits).
pub(super) fn check_float(key: &str, x: f64) -> Result<f64, ConfigError> {
    check_in(key, ShortFloat(x), |range| match range {
        Range::Float {
            min,
            max,
            min_exclusive,
        } => {
            let above_min = if min_exclusive { x > min } else { x >= min };
            x.is_finite() && above_min && x <= max
        }
        _ => unreachable!("{key} is not a float key"),
    })
    .map(|ShortFloat(x)| x)
}

/// A float displayed in its shortest round-trip form (`1e300`, `0.001`, `inf`).
#[derive(Clone, Copy)]
struct ShortFloat(f64);

impl fmt::Display for ShortFloat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:?}", self.0)
    }
}

pub(super) fn get_choice<T: FromStr<Err = ConfigError>>(
    key: &str,
    value: &Value,
) -> Result<T, ConfigError> {
    match value {
        Value::String(s) => s.parse(),
        other => Err(wrong_type(key, "a string", other)),
    }
}

/// Checks that `value` is one of the strings `names` (the range of `key`) and returns it.
pub(super) fn get_name<'a>(
    key: &str,
    value: &'a Value,
    names: &[&str],
) -> Result<&'a str, ConfigError> {
    match value {
        Value::String(s) if names.contains(&s.as_str()) => Ok(s),
        Value::String(s) => Err(ConfigError::OutOfRange {
            key: key.to_string(),
            value: format!("{s:?}"),
            allowed: quoted_list(names),
        }),
        other => Err(wrong_type(key, "a string", other)),
    }
}
