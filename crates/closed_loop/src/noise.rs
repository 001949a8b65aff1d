//! Where a rollout's per-step noise comes from: drawn from a generator as the loop runs
//! ([`StepNoise::Live`]), or read from tapes drawn beforehand ([`NoiseTape`]), one per batch of a
//! stacked rollout ([`crate::run_stacked`]).
//!
//! A tape holds exactly what a live rollout of its batch would draw, in the same order (per step:
//! the sensory noise when its std is positive, then the motor noise ε), so a batch run inside a
//! stack sees the noise it would see alone, and the generator a tape was drawn from ends where the
//! live rollout would leave it.

use candle_core::{DType, Device, Tensor};
use controllers::{draw_motor_noise, draw_motor_noise_values, COMMANDS};
use plant::{draw_sensory_noise, SensorySettings};
use rand_chacha::ChaCha8Rng;

use crate::error::RolloutError;

/// The noise one batch's rollout draws, drawn ahead of the rollout.
#[derive(Clone, Debug, PartialEq)]
pub struct NoiseTape {
    /// Trials B.
    batch: usize,
    /// Steps T.
    steps: usize,
    /// Per step, B × 28 sensory noise values already scaled by the std (step-major); `None` when
    /// the sensory noise std is 0.
    sensory: Option<Vec<f64>>,
    /// Per step, B × 12 standard normals ε (step-major).
    motor: Vec<f64>,
}

impl NoiseTape {
    /// Draws from `rng` what a rollout of `batch` trials and `steps` steps under `sensory` would:
    /// per step [`draw_sensory_noise`], then [`draw_motor_noise_values`].
    pub fn draw(
        rng: &mut ChaCha8Rng,
        batch: usize,
        steps: usize,
        sensory: &SensorySettings,
    ) -> Self {
        let mut sensory_values: Option<Vec<f64>> = None;
        let mut motor = Vec::with_capacity(steps * batch * COMMANDS);
        for _ in 0..steps {
            if let Some(values) = draw_sensory_noise(sensory, batch, rng) {
                sensory_values.get_or_insert_with(Vec::new).extend(values);
            }
            motor.extend(draw_motor_noise_values(rng, batch));
        }
        Self {
            batch,
            steps,
            sensory: sensory_values,
            motor,
        }
    }

    /// Trials B.
    pub fn batch(&self) -> usize {
        self.batch
    }

    /// Steps T.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Step `t`'s part of `values`, which hold the same number of values at every step.
    fn at<'v>(&self, values: &'v [f64], t: usize) -> &'v [f64] {
        let len = values.len() / self.steps;
        &values[t * len..(t + 1) * len]
    }
}

/// The noise source of one rollout.
pub(crate) enum StepNoise<'a> {
    /// Drawn from the generator at every step.
    Live(&'a mut ChaCha8Rng),
    /// Read from the tapes of the stacked batches, rows in tape order.
    Taped(Vec<&'a NoiseTape>),
}

impl StepNoise<'_> {
    /// Step `t`'s sensory noise for `batch` rows (scaled values, as [`draw_sensory_noise`]).
    pub(crate) fn sensory(
        &mut self,
        t: usize,
        batch: usize,
        settings: &SensorySettings,
    ) -> Option<Vec<f64>> {
        match self {
            StepNoise::Live(rng) => draw_sensory_noise(settings, batch, rng),
            StepNoise::Taped(tapes) => {
                let mut out: Option<Vec<f64>> = None;
                for tape in tapes.iter() {
                    if let Some(values) = &tape.sensory {
                        out.get_or_insert_with(Vec::new)
                            .extend_from_slice(tape.at(values, t));
                    }
                }
                out
            }
        }
    }

    /// Step `t`'s motor noise ε, (`batch`, 12) of `dtype` (values as [`draw_motor_noise`]).
    pub(crate) fn motor(
        &mut self,
        t: usize,
        batch: usize,
        device: &Device,
        dtype: DType,
    ) -> Result<Tensor, RolloutError> {
        match self {
            StepNoise::Live(rng) => Ok(draw_motor_noise(rng, batch, device, dtype)?),
            StepNoise::Taped(tapes) => {
                let mut values = Vec::with_capacity(batch * COMMANDS);
                for tape in tapes.iter() {
                    values.extend_from_slice(tape.at(&tape.motor, t));
                }
                Ok(Tensor::from_vec(values, (batch, COMMANDS), device)?.to_dtype(dtype)?)
            }
        }
    }
}
