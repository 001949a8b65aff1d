//! Delayed sensory input shared by both hemispheres (docs/protocol.md §1.6).
//!
//! x(t), 34 values per trial in this order:
//! goal_L (2), goal_R (2) (world target of each hand);
//! vision_L (2), vision_R (2) (world hand positions of s_{t−5});
//! proprio_L (12), proprio_R (12) (per arm len/l_ce of the 6 muscles, then v/v_max, of s_{t−2});
//! context (2) = [is_hold, left_is_active].
//!
//! Proprioception reads the arm's [`crate::MuscleState`] (`length_m`, `velocity_m_s`), as
//! MotorNet's environments do: these are the contractile length and velocity the muscle model
//! used for the forces of that state.
//!
//! Each delay d is a queue of d + 1 states filled with s_0 at construction; [`Sensory::push`] after
//! every step appends s_{t+1} and drops the oldest, so the front is always s_{max(t−d, 0)}.
//! Pushing is O(1): it builds the (B, ·) sensory tensors of the new state and moves no others.
//!
//! With [`Implementation::Fused`] (on the CPU, f32/f64) the per-step sampling and the assembly of x are
//! two ops with hand-written backwards (`fused/sensory.rs`; 2 graph nodes per step instead of
//! 12), and both queues hold each state's whole (B, 28) sample; with [`Implementation::Reference`] they
//! are the composed ops below. The values are bit-identical.

use std::collections::VecDeque;

use candle_core::{DType, Tensor};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::bimanual::BimanualState;
use crate::checks;
use crate::error::{PlantError, Result};
use crate::fused::sensory as fused_sensory;
use crate::params::{
    L_CE_OPT_M, MUSCLES, PROPRIO_DELAY_STEPS, SENSORY_NOISE_STD, SENSORY_SIZE, VISION_DELAY_STEPS,
    V_MAX_PER_L_CE_PER_S,
};
use fused::Implementation;

/// Vision values per trial: [vision_L, vision_R].
const VISION_SIZE: usize = 4;
/// Proprioceptive values per trial: [proprio_L, proprio_R].
const PROPRIO_SIZE: usize = 4 * MUSCLES;
/// Noisy values per trial (vision then proprioception).
const NOISY_SIZE: usize = VISION_SIZE + PROPRIO_SIZE;

/// Settings of the sensory input; `Default` is the protocol's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorySettings {
    /// Vision delay (steps of dt); default 5 (50 ms). Config key `vision_delay_steps`.
    pub vision_delay_steps: usize,
    /// Proprioceptive delay (steps of dt); default 2 (20 ms). Config key `proprio_delay_steps`.
    pub proprio_delay_steps: usize,
    /// Std of the i.i.d. Gaussian noise added to every vision (m) and proprioceptive (1) value at
    /// every read; default 0 (no noise, nothing drawn). Config key `sensory_noise_std`.
    pub noise_std: f64,
}

impl Default for SensorySettings {
    fn default() -> Self {
        Self {
            vision_delay_steps: VISION_DELAY_STEPS,
            proprio_delay_steps: PROPRIO_DELAY_STEPS,
            noise_std: SENSORY_NOISE_STD,
        }
    }
}

impl SensorySettings {
    /// Validates the settings.
    ///
    /// # Errors
    /// [`PlantError::Parameter`] if `noise_std` is negative or not finite.
    pub fn check(&self) -> Result<()> {
        if !(self.noise_std.is_finite() && self.noise_std >= 0.0) {
            return Err(PlantError::Parameter {
                op: "SensorySettings::check",
                name: "noise_std",
                value: self.noise_std,
                expected: "finite and >= 0",
            });
        }
        Ok(())
    }
}

/// The delay buffers and the assembly of x(t) for B trials.
#[derive(Debug, Clone)]
pub struct Sensory {
    settings: SensorySettings,
    batch: usize,
    dtype: DType,
    /// (1, 12): [l_ce (6), v_max (6)].
    proprio_scale: Tensor,
    /// The same scale as host values, for the fused ops.
    proprio_scale_values: [f64; 2 * MUSCLES],
    /// Whether the fused sensory ops run (the state's [`Implementation::Fused`] on the CPU in f32/f64):
    /// then both queues hold the whole (B, 28) sample of each state (`fused/sensory.rs`).
    fused: bool,
    /// d_vision + 1 tensors (B, 4), or (B, 28) samples when fused; front = oldest.
    vision: VecDeque<Tensor>,
    /// d_proprio + 1 tensors (B, 24), or (B, 28) samples when fused; front = oldest.
    proprio: VecDeque<Tensor>,
}

impl Sensory {
    /// Buffers filled with d + 1 copies of the reset state `initial` (s_0).
    ///
    /// # Errors
    /// [`PlantError::Parameter`] for invalid settings, candle errors.
    pub fn new(initial: &BimanualState, settings: SensorySettings) -> Result<Self> {
        settings.check()?;
        let mut proprio_scale_values = [0.0; 2 * MUSCLES];
        for (i, &l) in L_CE_OPT_M.iter().enumerate() {
            proprio_scale_values[i] = l;
            proprio_scale_values[MUSCLES + i] = V_MAX_PER_L_CE_PER_S * l;
        }
        let proprio_scale = checks::constant(
            &proprio_scale_values,
            &[1, 2 * MUSCLES],
            initial.device(),
            initial.dtype(),
        )?;
        let fused = initial.arms.path() == Implementation::Fused
            && initial.device().is_cpu()
            && matches!(initial.dtype(), DType::F32 | DType::F64);
        let mut s = Self {
            settings,
            batch: initial.batch(),
            dtype: initial.dtype(),
            proprio_scale,
            proprio_scale_values,
            fused,
            vision: VecDeque::with_capacity(settings.vision_delay_steps + 2),
            proprio: VecDeque::with_capacity(settings.proprio_delay_steps + 2),
        };
        let (v, p) = s.sample(initial)?;
        s.vision
            .extend(std::iter::repeat_n(v, settings.vision_delay_steps + 1));
        s.proprio
            .extend(std::iter::repeat_n(p, settings.proprio_delay_steps + 1));
        Ok(s)
    }

    /// The settings.
    pub fn settings(&self) -> &SensorySettings {
        &self.settings
    }

    /// Vision and proprioception of one state, (B, 4) and (B, 24); when fused, the one (B, 28)
    /// sample twice.
    fn sample(&self, state: &BimanualState) -> Result<(Tensor, Tensor)> {
        checks::shape(
            "Sensory::push",
            "state",
            state.hand_world_m(),
            &[2 * self.batch, 2],
        )?;
        if self.fused {
            let (sensed, blocks) = state.sensed()?;
            let sample = fused_sensory::sample(&sensed, blocks, self.proprio_scale_values)?;
            return Ok((sample.clone(), sample));
        }
        let b = self.batch;
        let side_by_side = |t: &Tensor| -> Result<Tensor> {
            Ok(Tensor::cat(&[t.narrow(0, 0, b)?, t.narrow(0, b, b)?], 1)?)
        };
        let vision = side_by_side(state.hand_world_m())?;
        let m = &state.arms.muscle;
        let proprio =
            Tensor::cat(&[&m.length_m, &m.velocity_m_s], 1)?.broadcast_div(&self.proprio_scale)?;
        Ok((vision, side_by_side(&proprio)?))
    }

    /// Records the state after a step (s_{t+1}); call once after every plant step.
    ///
    /// # Errors
    /// [`PlantError::Shape`] if the state has another batch size, candle errors.
    pub fn push(&mut self, state: &BimanualState) -> Result<()> {
        let (v, p) = self.sample(state)?;
        self.vision.push_back(v);
        self.vision.pop_front();
        self.proprio.push_back(p);
        self.proprio.pop_front();
        Ok(())
    }

    /// The world hand positions of the newest state pushed (s_0 after [`Sensory::new`]),
    /// [hand_L, hand_R] per trial (m), (B, 4): the sample's vision columns, so that the hands a
    /// loss reads and the hands the controller sees are one graph node.
    ///
    /// # Errors
    /// candle errors.
    pub fn newest_hands_world_m(&self) -> Result<Tensor> {
        let back = self.vision.back().expect("the queue holds d + 1 samples");
        Ok(if self.fused {
            back.narrow(1, 0, VISION_SIZE)?
        } else {
            back.clone()
        })
    }

    /// Delayed vision [vision_L, vision_R] (m, world frame), (B, 4), without noise.
    ///
    /// # Errors
    /// candle errors.
    pub fn vision(&self) -> Result<Tensor> {
        let front = &self.vision[0];
        Ok(if self.fused {
            front.narrow(1, 0, VISION_SIZE)?
        } else {
            front.clone()
        })
    }

    /// Delayed proprioception [proprio_L, proprio_R] (1), (B, 24), without noise.
    ///
    /// # Errors
    /// candle errors.
    pub fn proprio(&self) -> Result<Tensor> {
        let front = &self.proprio[0];
        Ok(if self.fused {
            front.narrow(1, VISION_SIZE, PROPRIO_SIZE)?
        } else {
            front.clone()
        })
    }

    /// x(t), (B, 34), in the order of the module doc, from the world goals `goal_left_m`,
    /// `goal_right_m` (B, 2) and the `context` (B, 2).
    ///
    /// With `noise_std > 0`, B × 28 standard normals are drawn from `rng` (trial-major; per trial
    /// vision_L, vision_R, proprio_L, proprio_R, i.e. columns 4..32 of x), scaled by the std and
    /// added; with `noise_std == 0` nothing is drawn.
    ///
    /// # Errors
    /// [`PlantError::Shape`] / [`PlantError::DType`] for bad goals or context, candle errors.
    pub fn observe(
        &self,
        goal_left_m: &Tensor,
        goal_right_m: &Tensor,
        context: &Tensor,
        rng: &mut ChaCha8Rng,
    ) -> Result<Tensor> {
        const OP: &str = "Sensory::observe";
        let b = self.batch;
        for (name, t) in [
            ("goal_left_m", goal_left_m),
            ("goal_right_m", goal_right_m),
            ("context", context),
        ] {
            checks::shape(OP, name, t, &[b, 2])?;
            checks::dtype(OP, name, t, self.dtype)?;
        }
        let noisy = self.settings.noise_std > 0.0;
        let noise = if noisy {
            let std = self.settings.noise_std;
            let noise: Vec<f64> = (0..b * NOISY_SIZE)
                .map(|_| std * rng.sample::<f64, _>(StandardNormal))
                .collect();
            Some(checks::constant(
                &noise,
                &[b, NOISY_SIZE],
                goal_left_m.device(),
                self.dtype,
            )?)
        } else {
            None
        };
        let x = if self.fused {
            // The constant columns (goals, noise or zeros, context) in one untracked tensor; the
            // op places the delayed samples' values on them.
            let sensed = match &noise {
                Some(n) => n.clone(),
                None => Tensor::zeros((b, NOISY_SIZE), self.dtype, goal_left_m.device())?,
            };
            let base = Tensor::cat(&[goal_left_m, goal_right_m, &sensed, context], 1)?.detach();
            fused_sensory::observe(&self.vision[0], &self.proprio[0], &base, noisy)?
        } else {
            match noise {
                Some(noise) => {
                    let noisy = (Tensor::cat(&[self.vision()?, self.proprio()?], 1)? + noise)?;
                    Tensor::cat(&[goal_left_m, goal_right_m, &noisy, context], 1)?
                }
                None => Tensor::cat(
                    &[
                        goal_left_m,
                        goal_right_m,
                        &self.vision()?,
                        &self.proprio()?,
                        context,
                    ],
                    1,
                )?,
            }
        };
        debug_assert_eq!(x.dims(), &[b, SENSORY_SIZE]);
        Ok(x)
    }

    /// The same buffers cut from the autodiff graph.
    pub fn detach(&self) -> Self {
        let mut s = self.clone();
        s.vision.iter_mut().for_each(|t| *t = t.detach());
        s.proprio.iter_mut().for_each(|t| *t = t.detach());
        s
    }
}
