//! [`build`]: a controller of any family from its [`ModelSpec`], initialised from a seeded
//! generator.

use candle_core::{DType, Device};
use rand_chacha::ChaCha8Rng;

use crate::bilateral::Bilateral;
use crate::controller::Controller;
use crate::error::Result;
use crate::monolithic::Monolithic;
use crate::spec::{ModelSpec, DEFAULT_CHANNEL_WIDTH};
use fused::Implementation;

/// Builds and initialises a controller (docs/protocol.md §2 init), drawing every initial value from
/// `rng` in the documented parameter order (see [`crate::Parameters`]).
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
    build_with_channel_width(
        spec,
        DEFAULT_CHANNEL_WIDTH,
        inputs,
        rng,
        device,
        dtype,
        Implementation::Fused,
    )
}

/// As [`build`], with the channel's messages `channel_width` values wide (config key
/// `channel_width`, default [`DEFAULT_CHANNEL_WIDTH`]; ignored by the models without the channel),
/// running the given implementation: [`Implementation::Fused`] (what [`build`] returns) or
/// [`Implementation::Reference`] (the composed ops the fused kernels are tested against). The same
/// seed gives the same parameters either way.
///
/// # Errors
/// As [`build`]; [`crate::Error::OutOfRange`] for a zero width on `bilateral_cc`.
pub fn build_with_channel_width(
    spec: ModelSpec,
    channel_width: usize,
    inputs: usize,
    rng: &mut ChaCha8Rng,
    device: &Device,
    dtype: DType,
    kernels: Implementation,
) -> Result<Box<dyn Controller>> {
    Ok(match spec {
        ModelSpec::Monolithic => {
            Box::new(Monolithic::new(inputs, rng, device, dtype)?.with_implementation(kernels))
        }
        ModelSpec::Bilateral => {
            Box::new(Bilateral::new(None, inputs, rng, device, dtype)?.with_implementation(kernels))
        }
        ModelSpec::BilateralCc { delay_steps } => Box::new(
            Bilateral::with_channel_width(
                Some(delay_steps),
                channel_width,
                inputs,
                rng,
                device,
                dtype,
            )?
            .with_implementation(kernels),
        ),
    })
}
