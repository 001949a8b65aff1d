//! The protocol choices the sensitivity study varies, which one a run changes, and the
//! default-protocol counterpart of a run.
//!
//! A sensitivity run changes exactly one of [`Choice::ALL`] from the protocol's default
//! ([`experiment::RunConfig::default`]); every other key is whatever the sweep set. Its counterpart
//! is the run whose resolved config is the same with that one key back at its default, so it
//! has the same model, δ, λ, k and seed (and every other key), and its run id is that config's
//! [`experiment::RunConfig::run_id`].

use std::fmt;

use experiment::RunConfig;

use super::error::SensitivityError;

/// One of the protocol choices the sensitivity study varies (docs/protocol.md §3, each marked
/// **choice** there).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Choice {
    /// `hold_force_sampling`: when the hold force is drawn (default `"per_step"`).
    HoldForceSampling,
    /// `loss_normalization`: how the two task losses are scaled (default `"mean"`).
    LossNormalization,
    /// `patience`: validations without improvement before early stopping (default 10).
    Patience,
}

impl Choice {
    /// Every choice, in report order.
    pub const ALL: [Choice; 3] = [
        Choice::HoldForceSampling,
        Choice::LossNormalization,
        Choice::Patience,
    ];

    /// The config key.
    pub fn key(self) -> &'static str {
        match self {
            Choice::HoldForceSampling => "hold_force_sampling",
            Choice::LossNormalization => "loss_normalization",
            Choice::Patience => "patience",
        }
    }

    /// The choice whose config key is `key`.
    pub fn from_key(key: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.key() == key)
    }

    /// This choice's value in `config`, as its config spelling (strings unquoted).
    pub fn value(self, config: &RunConfig) -> String {
        match self {
            Choice::HoldForceSampling => config.hold_force_sampling.as_str().to_string(),
            Choice::LossNormalization => config.loss_normalization.as_str().to_string(),
            Choice::Patience => config.patience.to_string(),
        }
    }

    /// Whether `config` has this choice at the protocol's default.
    pub fn is_default(self, config: &RunConfig) -> bool {
        self.value(config) == self.value(&RunConfig::default())
    }

    /// Sets this choice in `config` back to the protocol's default.
    pub fn reset(self, config: &mut RunConfig) {
        let d = RunConfig::default();
        match self {
            Choice::HoldForceSampling => config.hold_force_sampling = d.hold_force_sampling,
            Choice::LossNormalization => config.loss_normalization = d.loss_normalization,
            Choice::Patience => config.patience = d.patience,
        }
    }

    /// Whether the value is a string in the config (quoted in TOML).
    fn quoted(self) -> bool {
        !matches!(self, Choice::Patience)
    }
}

/// One alternative: a choice and the value a sensitivity run gives it.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Alternative {
    /// The choice changed.
    pub choice: Choice,
    /// Its value in the run's config (config spelling, unquoted).
    pub value: String,
}

impl Alternative {
    /// The alternative from a stored key and value (`sensitivity_runs.parquet`), `None` for a key
    /// that is not one of [`Choice::ALL`].
    pub fn from_key_value(key: &str, value: &str) -> Option<Self> {
        Choice::from_key(key).map(|choice| Self {
            choice,
            value: value.to_string(),
        })
    }

    /// The protocol's default of the same choice, as an alternative (for the report's wording).
    pub fn default_of(choice: Choice) -> Self {
        Self {
            choice,
            value: choice.value(&RunConfig::default()),
        }
    }

    /// What the alternative does, in words, for the report (protocol values from
    /// [`RunConfig::default`]).
    pub fn description(&self) -> String {
        let d = RunConfig::default();
        match self.choice {
            Choice::HoldForceSampling => format!(
                "the hold force drawn `{}` instead of `{}` (in training, validation and the evaluation's id and hold conditions)",
                self.value,
                d.hold_force_sampling.as_str()
            ),
            Choice::LossNormalization => format!(
                "the task losses normalised `{}` instead of `{}` (`initial`: each divided by the untrained controller's loss on one batch)",
                self.value,
                d.loss_normalization.as_str()
            ),
            Choice::Patience => {
                let cap_validations = d.max_updates / d.validate_every;
                let off = self
                    .value
                    .parse::<usize>()
                    .is_ok_and(|p| p > cap_validations);
                format!(
                    "patience {} validations instead of {}{}",
                    self.value,
                    d.patience,
                    if off {
                        format!(
                            " (more than the {cap_validations} validations after update 0 that the cap of {} updates allows at one per {}: early stopping off; the best parameters are still those of the lowest validation loss)",
                            d.max_updates, d.validate_every
                        )
                    } else {
                        String::new()
                    }
                )
            }
        }
    }
}

impl fmt::Display for Alternative {
    /// `key = value` as in a config file (`hold_force_sampling = "per_trial"`, `patience = 101`).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.choice.quoted() {
            write!(f, "{} = \"{}\"", self.choice.key(), self.value)
        } else {
            write!(f, "{} = {}", self.choice.key(), self.value)
        }
    }
}

/// The alternative `config` changes: the one choice of [`Choice::ALL`] not at its default.
///
/// # Errors
/// [`SensitivityError::NoAlternative`] when all three are at their defaults,
/// [`SensitivityError::SeveralAlternatives`] when more than one is changed (naming them).
pub fn identify(config: &RunConfig) -> Result<Alternative, SensitivityError> {
    let changed: Vec<Choice> = Choice::ALL
        .into_iter()
        .filter(|c| !c.is_default(config))
        .collect();
    match changed.as_slice() {
        [choice] => Ok(Alternative {
            choice: *choice,
            value: choice.value(config),
        }),
        [] => Err(SensitivityError::NoAlternative {
            run_id: config.run_id(),
        }),
        several => Err(SensitivityError::SeveralAlternatives {
            run_id: config.run_id(),
            changed: several
                .iter()
                .map(|c| format!("{} = {}", c.key(), c.value(config)))
                .collect::<Vec<_>>()
                .join(", "),
        }),
    }
}

/// The resolved config of the default-protocol counterpart of a run with `config`, which changes
/// `alternative`: the same config with that choice back at its default.
pub fn counterpart_config(config: &RunConfig, alternative: &Alternative) -> RunConfig {
    let mut c = config.clone();
    alternative.choice.reset(&mut c);
    c
}
