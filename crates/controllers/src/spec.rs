//! Which controller to build ([`ModelSpec`]) and the architecture constants of docs/protocol.md
//! §2. Imports nothing of the crate: every other file may use it.

use std::fmt;

/// Number of sensory inputs x(t) (docs/protocol.md §1.6: goals 4, vision 4, proprioception 24,
/// context 2).
pub const SENSORY_INPUTS: usize = 34;
/// Muscles per arm (MotorNet `RigidTendonArm26`).
pub const MUSCLES_PER_ARM: usize = 6;
/// Length of the command u: [left arm's 6 muscles, right arm's 6 muscles].
pub const COMMANDS: usize = 2 * MUSCLES_PER_ARM;
/// Hidden units of the monolithic GRU **\[paper\]**.
pub const MONOLITHIC_HIDDEN: usize = 128;
/// Hidden units of each hemisphere's GRU **\[paper\]**.
pub const HEMISPHERE_HIDDEN: usize = 64;
/// The channel's default message width W: the hemisphere's hidden size, as in the study (config key
/// `channel_width`; a smaller W makes the channel a bottleneck).
pub const DEFAULT_CHANNEL_WIDTH: usize = HEMISPHERE_HIDDEN;
/// Initial value of the readout bias b (logit units; σ(−5) ≈ 0.0067) **[choice, MotorNet's GRU
/// policy]**.
pub const OUTPUT_BIAS_INIT: f64 = -5.0;

/// The lag ℓ = max(δ, 1) of the communication channel in steps, for a delay of δ = `delay_steps`
/// steps (docs/protocol.md §2): at δ = 0 the freshest state a hemisphere can read is the other's
/// previous one. The one place this rule is written.
pub fn channel_lag_steps(delay_steps: usize) -> usize {
    delay_steps.max(1)
}

/// The three controller families of docs/protocol.md §2.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ModelSpec {
    /// One GRU of 128 units, u = σ(W h + b).
    Monolithic,
    /// Two GRUs of 64 units both fed x(t), u = σ(W_L h_L + W_R h_R + b), no communication.
    Bilateral,
    /// As [`ModelSpec::Bilateral`], plus the delayed learned channel: hemisphere L at step t also
    /// receives W_{R→L} h_R(t − ℓ), ℓ = max(`delay_steps`, 1) steps of 10 ms; R symmetric.
    BilateralCc {
        /// δ, the communication delay in plant steps (0, 5, 10, 20 in the sweep).
        delay_steps: usize,
    },
}

impl ModelSpec {
    /// The config spelling of every family (config key `model`), in order.
    pub const NAMES: &'static [&'static str] = &["monolithic", "bilateral", "bilateral_cc"];

    /// The spec of the family spelled `name`, with δ = `delay_steps` for `bilateral_cc` (the delay
    /// is ignored otherwise); `None` for an unknown name.
    pub fn named(name: &str, delay_steps: usize) -> Option<Self> {
        match name {
            "monolithic" => Some(ModelSpec::Monolithic),
            "bilateral" => Some(ModelSpec::Bilateral),
            "bilateral_cc" => Some(ModelSpec::BilateralCc { delay_steps }),
            _ => None,
        }
    }

    /// The channel delay δ in steps (config key `delay_steps`), `None` for models without a
    /// channel.
    pub fn delay_steps(self) -> Option<usize> {
        match self {
            ModelSpec::BilateralCc { delay_steps } => Some(delay_steps),
            _ => None,
        }
    }

    /// The config spelling of the family: `"monolithic"`, `"bilateral"`, `"bilateral_cc"`.
    pub fn name(self) -> &'static str {
        match self {
            ModelSpec::Monolithic => "monolithic",
            ModelSpec::Bilateral => "bilateral",
            ModelSpec::BilateralCc { .. } => "bilateral_cc",
        }
    }

    /// Whether the model has two hemispheres (and therefore lesions and taps).
    pub fn is_bilateral(self) -> bool {
        !matches!(self, ModelSpec::Monolithic)
    }

    /// The channel lag ℓ = max(δ, 1) in steps, or `None` for models without a channel.
    pub fn channel_lag(self) -> Option<usize> {
        self.delay_steps().map(channel_lag_steps)
    }

    /// The number of trainable scalars with `inputs` sensory inputs and PyTorch's GRU layout
    /// (two bias vectors per GRU), from the architecture alone. With 34 inputs: 64,524 /
    /// 39,948 / 72,716.
    pub fn parameter_count(self, inputs: usize) -> usize {
        self.parameter_count_with_channel_width(inputs, DEFAULT_CHANNEL_WIDTH)
    }

    /// As [`ModelSpec::parameter_count`], with messages of `channel_width` values (W): each GRU
    /// then reads inputs + W values and each channel map is (W × 64). Models without the channel
    /// ignore W.
    pub fn parameter_count_with_channel_width(self, inputs: usize, channel_width: usize) -> usize {
        let gru = |input: usize, hidden: usize| 3 * hidden * (input + hidden) + 2 * 3 * hidden;
        match self {
            ModelSpec::Monolithic => {
                gru(inputs, MONOLITHIC_HIDDEN) + COMMANDS * MONOLITHIC_HIDDEN + COMMANDS
            }
            ModelSpec::Bilateral => {
                2 * gru(inputs, HEMISPHERE_HIDDEN) + 2 * COMMANDS * HEMISPHERE_HIDDEN + COMMANDS
            }
            ModelSpec::BilateralCc { .. } => {
                2 * gru(inputs + channel_width, HEMISPHERE_HIDDEN)
                    + 2 * COMMANDS * HEMISPHERE_HIDDEN
                    + COMMANDS
                    + 2 * channel_width * HEMISPHERE_HIDDEN
            }
        }
    }
}

impl fmt::Display for ModelSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ModelSpec::BilateralCc { delay_steps } => {
                write!(f, "bilateral_cc (delay_steps = {delay_steps})")
            }
            other => f.write_str(other.name()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn architecture_counts_match_the_protocol() {
        assert_eq!(
            ModelSpec::Monolithic.parameter_count(SENSORY_INPUTS),
            64_524
        );
        assert_eq!(ModelSpec::Bilateral.parameter_count(SENSORY_INPUTS), 39_948);
        assert_eq!(
            ModelSpec::BilateralCc { delay_steps: 5 }.parameter_count(SENSORY_INPUTS),
            72_716
        );
    }

    #[test]
    fn spec_names_and_lags() {
        assert_eq!(
            ModelSpec::BilateralCc { delay_steps: 0 }.channel_lag(),
            Some(1)
        );
        assert_eq!(
            ModelSpec::BilateralCc { delay_steps: 20 }.channel_lag(),
            Some(20)
        );
        assert_eq!(ModelSpec::Bilateral.channel_lag(), None);
        for name in ModelSpec::NAMES {
            assert_eq!(ModelSpec::named(name, 3).unwrap().name(), *name);
        }
        assert_eq!(
            ModelSpec::named("monolithic", 3).unwrap().delay_steps(),
            None
        );
        assert!(ModelSpec::named("mono", 0).is_none());
        assert!(!ModelSpec::Monolithic.is_bilateral());
    }
}
