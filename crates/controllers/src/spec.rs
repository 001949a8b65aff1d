//! Which controller to build ([`ModelSpec`]), the architecture constants of docs/protocol.md §2,
//! and [`build`].

use std::fmt;

use candle_core::{DType, Device};
use rand_chacha::ChaCha8Rng;

use crate::bilateral::Bilateral;
use crate::error::{Error, Result};
use crate::monolithic::Monolithic;
use crate::Controller;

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
/// Initial value of the readout bias b (logit units; σ(−5) ≈ 0.0067) **[choice, MotorNet's GRU
/// policy]**.
pub const OUTPUT_BIAS_INIT: f64 = -5.0;

/// Which implementation of a step's arithmetic a model runs. Both compute the same function
/// (the tests assert values and gradients agree); [`Kernels::Fused`] is the default and the one
/// training uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Kernels {
    /// Fused CPU custom ops with hand-written backwards: the whole GRU step
    /// ([`crate::GruCell::step`], `gru_step.rs`), the affine maps of readouts and channel
    /// (`linear.rs`), σ(v + b) and the motor-noise clip. Differentiate with [`crate::backward`]
    /// (the GRU step's weight gradients exist only through it).
    #[default]
    Fused,
    /// The readable composed candle ops: [`crate::GruCell::step_reference`] (per-gate matmuls,
    /// `broadcast_add` biases, candle's tanh) and `x.matmul(&w.t())` readouts and channel maps.
    Reference,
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
    /// The config spelling of the family: `"monolithic"`, `"bilateral"`, `"bilateral_cc"`.
    pub fn name(self) -> &'static str {
        match self {
            ModelSpec::Monolithic => "monolithic",
            ModelSpec::Bilateral => "bilateral",
            ModelSpec::BilateralCc { .. } => "bilateral_cc",
        }
    }

    /// Builds a spec from the config keys `model` and `delay_steps` (the delay is ignored unless
    /// the model is `bilateral_cc`).
    ///
    /// # Errors
    /// [`Error::Parse`] for an unknown model name.
    pub fn from_config(model: &str, delay_steps: usize) -> Result<Self> {
        match model {
            "monolithic" => Ok(ModelSpec::Monolithic),
            "bilateral" => Ok(ModelSpec::Bilateral),
            "bilateral_cc" => Ok(ModelSpec::BilateralCc { delay_steps }),
            other => Err(Error::Parse {
                what: "a model name",
                expected: "monolithic, bilateral, bilateral_cc",
                got: other.to_string(),
            }),
        }
    }

    /// Whether the model has two hemispheres (and therefore lesions and taps).
    pub fn is_bilateral(self) -> bool {
        !matches!(self, ModelSpec::Monolithic)
    }

    /// The channel lag ℓ = max(δ, 1) in steps, or `None` for models without a channel.
    pub fn channel_lag(self) -> Option<usize> {
        match self {
            ModelSpec::BilateralCc { delay_steps } => Some(delay_steps.max(1)),
            _ => None,
        }
    }

    /// The number of trainable scalars with `inputs` sensory inputs and PyTorch's GRU layout
    /// (two bias vectors per GRU), from the architecture alone. With 34 inputs: 64,524 /
    /// 39,948 / 72,716.
    pub fn parameter_count(self, inputs: usize) -> usize {
        let gru = |input: usize, hidden: usize| 3 * hidden * (input + hidden) + 2 * 3 * hidden;
        match self {
            ModelSpec::Monolithic => {
                gru(inputs, MONOLITHIC_HIDDEN) + COMMANDS * MONOLITHIC_HIDDEN + COMMANDS
            }
            ModelSpec::Bilateral => {
                2 * gru(inputs, HEMISPHERE_HIDDEN) + 2 * COMMANDS * HEMISPHERE_HIDDEN + COMMANDS
            }
            ModelSpec::BilateralCc { .. } => {
                2 * gru(inputs + HEMISPHERE_HIDDEN, HEMISPHERE_HIDDEN)
                    + 2 * COMMANDS * HEMISPHERE_HIDDEN
                    + COMMANDS
                    + 2 * HEMISPHERE_HIDDEN * HEMISPHERE_HIDDEN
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

/// Builds and initialises a controller (docs/protocol.md §2 init), drawing every initial value from
/// `rng` in the documented parameter order (see [`crate::Parameters`]).
///
/// `inputs` is the sensory input width ([`SENSORY_INPUTS`] = 34 in this project).
///
/// # Errors
/// [`Error::UnsupportedDType`] unless `dtype` is F32 or F64; [`Error::OutOfRange`] for
/// `inputs == 0`; candle errors from tensor creation.
pub fn build(
    spec: ModelSpec,
    inputs: usize,
    rng: &mut ChaCha8Rng,
    device: &Device,
    dtype: DType,
) -> Result<Box<dyn Controller>> {
    build_with(spec, inputs, rng, device, dtype, Kernels::Fused)
}

/// As [`build`], running the given implementation: [`Kernels::Fused`] (what [`build`] returns)
/// or [`Kernels::Reference`] (the composed ops the fused kernels are tested against). The same
/// seed gives the same parameters either way.
///
/// # Errors
/// As [`build`].
pub fn build_with(
    spec: ModelSpec,
    inputs: usize,
    rng: &mut ChaCha8Rng,
    device: &Device,
    dtype: DType,
    kernels: Kernels,
) -> Result<Box<dyn Controller>> {
    Ok(match spec {
        ModelSpec::Monolithic => {
            Box::new(Monolithic::new(inputs, rng, device, dtype)?.with_kernels(kernels))
        }
        ModelSpec::Bilateral => {
            Box::new(Bilateral::new(None, inputs, rng, device, dtype)?.with_kernels(kernels))
        }
        ModelSpec::BilateralCc { delay_steps } => Box::new(
            Bilateral::new(Some(delay_steps), inputs, rng, device, dtype)?.with_kernels(kernels),
        ),
    })
}

/// Checks that `dtype` is one the controllers support (F32 or F64).
pub(crate) fn check_dtype(op: &'static str, dtype: DType) -> Result<()> {
    match dtype {
        DType::F32 | DType::F64 => Ok(()),
        other => Err(Error::UnsupportedDType { op, dtype: other }),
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
            ModelSpec::from_config("bilateral_cc", 0).unwrap(),
            ModelSpec::BilateralCc { delay_steps: 0 }
        );
        assert_eq!(
            ModelSpec::from_config("monolithic", 7).unwrap(),
            ModelSpec::Monolithic
        );
        assert!(ModelSpec::from_config("mono", 0).is_err());
        assert_eq!(
            ModelSpec::BilateralCc { delay_steps: 0 }.channel_lag(),
            Some(1)
        );
        assert_eq!(
            ModelSpec::BilateralCc { delay_steps: 20 }.channel_lag(),
            Some(20)
        );
        assert_eq!(ModelSpec::Bilateral.channel_lag(), None);
        assert!(!ModelSpec::Monolithic.is_bilateral());
    }
}
