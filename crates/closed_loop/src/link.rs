//! A noisy communication link (the channel analyses, docs/channel.md): Gaussian noise added to each
//! element of each message the hemispheres read, at every step of an evaluation rollout.

use candle_core::{DType, Device, Tensor};
use controllers::Messages;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::error::RolloutError;

/// Noise on the channel: at each step, c_L(t) gains σ_L[i] ε and c_R(t) gains σ_R[i] ε for every
/// trial and message element i, with ε ~ N(0, 1) i.i.d. Draw order per step: c_L's (B, W) values
/// row-major (trial, element), then c_R's; each one `StandardNormal` f64 sample times σ, cast to the
/// model's dtype. The generator is this link's own, so the rollout's motor and sensory draws are
/// those of the noiseless rollout (common random numbers).
#[derive(Debug, Clone)]
pub struct LinkNoise {
    std_to_left: Vec<f64>,
    std_to_right: Vec<f64>,
    rng: ChaCha8Rng,
}

impl LinkNoise {
    /// Noise of per-element standard deviations `std_to_left` (σ_L, on the messages the left
    /// hemisphere reads) and `std_to_right` (σ_R), in the messages' units, drawn from `rng`.
    ///
    /// # Errors
    /// [`RolloutError::Link`] when the widths differ or a σ is negative or not finite.
    pub fn new(
        std_to_left: Vec<f64>,
        std_to_right: Vec<f64>,
        rng: ChaCha8Rng,
    ) -> Result<Self, RolloutError> {
        if std_to_left.len() != std_to_right.len() {
            return Err(RolloutError::Link(format!(
                "the two directions' noise widths differ ({} vs {})",
                std_to_left.len(),
                std_to_right.len()
            )));
        }
        if let Some(bad) = std_to_left
            .iter()
            .chain(&std_to_right)
            .find(|s| !s.is_finite() || **s < 0.0)
        {
            return Err(RolloutError::Link(format!(
                "a noise standard deviation must be finite and ≥ 0, got {bad}"
            )));
        }
        Ok(Self {
            std_to_left,
            std_to_right,
            rng,
        })
    }

    /// The message width W the noise is for.
    pub fn width(&self) -> usize {
        self.std_to_left.len()
    }

    /// One step's noise, each (`batch`, W) of `dtype`.
    pub(crate) fn draw(
        &mut self,
        batch: usize,
        device: &Device,
        dtype: DType,
    ) -> Result<Messages, RolloutError> {
        let width = self.width();
        let mut one = |std: &[f64]| -> Result<Tensor, RolloutError> {
            let values: Vec<f64> = (0..batch)
                .flat_map(|_| std.iter())
                .map(|s| {
                    let e: f64 = StandardNormal.sample(&mut self.rng);
                    s * e
                })
                .collect();
            Ok(Tensor::from_vec(values, (batch, width), device)?.to_dtype(dtype)?)
        };
        let to_left = one(&self.std_to_left.clone())?;
        let to_right = one(&self.std_to_right.clone())?;
        Ok(Messages { to_left, to_right })
    }
}
