//! [`build`]: a controller of any family from its [`ModelSpec`], initialised from a seeded
//! generator; [`BuildOptions`]: what else a model is built with.

use candle_core::{DType, Device};
use rand_chacha::ChaCha8Rng;

use crate::bilateral::Bilateral;
use crate::controller::Controller;
use crate::error::Result;
use crate::init::Init;
use crate::monolithic::Monolithic;
use crate::spec::{ModelSpec, DEFAULT_CHANNEL_WIDTH};
use fused::Implementation;

/// How a controller is built beyond its family: the channel's message width, the initialisation
/// and the implementation it runs. `Default` is the protocol's: W = 64, MotorNet's init, the fused
/// kernels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BuildOptions {
    /// Values per message W (config key `channel_width`; ignored by the models without the
    /// channel).
    pub channel_width: usize,
    /// Where the parameters start (config key `init`).
    pub init: Init,
    /// [`Implementation::Fused`] (the fast path) or [`Implementation::Reference`] (the composed ops
    /// the fused kernels are tested against); the same seed gives the same parameters either way.
    pub kernels: Implementation,
}

impl Default for BuildOptions {
    fn default() -> Self {
        Self {
            channel_width: DEFAULT_CHANNEL_WIDTH,
            init: Init::MotorNet,
            kernels: Implementation::Fused,
        }
    }
}

/// Builds and initialises a controller with the default [`BuildOptions`] (docs/protocol.md §2
/// init), drawing every initial value from `rng` in the documented parameter order (see
/// [`crate::Parameters`]).
///
/// `inputs` is the sensory input width ([`crate::SENSORY_INPUTS`] = 34 in this project).
///
/// # Errors
/// [`crate::Error::UnsupportedDType`] unless `dtype` is F32 or F64; [`crate::Error::OutOfRange`] for
/// `inputs == 0`; candle errors from tensor creation.
pub fn build(
    spec: ModelSpec,
    inputs: usize,
    rng: &mut ChaCha8Rng,
    device: &Device,
    dtype: DType,
) -> Result<Box<dyn Controller>> {
    build_with(spec, BuildOptions::default(), inputs, rng, device, dtype)
}

/// As [`build`], with the given [`BuildOptions`].
///
/// # Errors
/// As [`build`]; [`crate::Error::OutOfRange`] for a zero width on `bilateral_cc`.
pub fn build_with(
    spec: ModelSpec,
    options: BuildOptions,
    inputs: usize,
    rng: &mut ChaCha8Rng,
    device: &Device,
    dtype: DType,
) -> Result<Box<dyn Controller>> {
    let BuildOptions {
        channel_width,
        init,
        kernels,
    } = options;
    Ok(match spec {
        ModelSpec::Monolithic => Box::new(
            Monolithic::new(inputs, init, rng, device, dtype)?.with_implementation(kernels),
        ),
        ModelSpec::Bilateral => Box::new(
            Bilateral::new(None, inputs, init, rng, device, dtype)?.with_implementation(kernels),
        ),
        ModelSpec::BilateralCc { delay_steps } => Box::new(
            Bilateral::with_channel_width(
                Some(delay_steps),
                channel_width,
                inputs,
                init,
                rng,
                device,
                dtype,
            )?
            .with_implementation(kernels),
        ),
    })
}
