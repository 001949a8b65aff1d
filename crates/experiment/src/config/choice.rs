//! The one named choice this crate owns, `loss_normalization` (only training uses it), with its
//! config spellings. The others are the types of the crates that use them, read by name: `model`
//! is a [`controllers::ModelSpec`], `truncate` a [`closed_loop::Truncation`] and
//! `hold_force_sampling` a [`plant::ForceSampling`].

use std::fmt;
use std::str::FromStr;

use crate::error::ConfigError;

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

named_enum!(LossNormalization, "loss_normalization", {
    LossNormalization::Mean => "mean",
    LossNormalization::Initial => "initial",
    LossNormalization::Running => "running",
});
pub(super) fn quoted_list(names: &[&str]) -> String {
    names
        .iter()
        .map(|n| format!("\"{n}\""))
        .collect::<Vec<_>>()
        .join(", ")
}
