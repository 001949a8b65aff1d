//! [`build`]: a controller of any family from its [`ModelSpec`], initialised from a seeded
//! generator.

use candle_core::{DType, Device};
use rand_chacha::ChaCha8Rng;

use crate::bilateral::Bilateral;
use crate::controller::Controller;
use crate::error::Result;
use crate::monolithic::Monolithic;
use crate::spec::ModelSpec;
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
    build_with(spec, inputs, rng, device, dtype, Implementation::Fused)
}

/// As [`build`], running the given implementation: [`Implementation::Fused`] (what [`build`] returns)
/// or [`Implementation::Reference`] (the composed ops the fused kernels are tested against). The same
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
            Bilateral::new(Some(delay_steps), inputs, rng, device, dtype)?
                .with_implementation(kernels),
        ),
    })
}
