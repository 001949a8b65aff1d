//! The [`Controller`] trait every model implements, and what one step returns.

use std::path::Path;

use candle_core::{DType, Device, Tensor, Var};

use crate::channel::Messages;
use crate::error::{Error, Result};
use crate::lesion::Lesion;
use crate::parameters::Parameters;
use crate::spec::ModelSpec;
use crate::state::RecurrentState;

/// Per-step contributions of the hemispheres to the command logits, for the contralaterality
/// index: v_L = W_L h_L and v_R = W_R h_R, each (B, 12) in logit units, muscles ordered
/// [left arm 6, right arm 6]. Under a lesion the lesioned side's tap is zero (the contribution
/// that actually entered u).
#[derive(Debug, Clone)]
pub struct Taps {
    /// v_L (B, 12).
    pub left: Tensor,
    /// v_R (B, 12).
    pub right: Tensor,
}

/// The result of one controller step.
#[derive(Debug, Clone)]
pub struct StepOutput {
    /// u (B, 12) ∈ (0, 1), before motor noise, [left arm 6, right arm 6].
    pub command: Tensor,
    /// The recurrent state after this step.
    pub state: RecurrentState,
    /// v_L, v_R for bilateral models; `None` for the monolithic model (use
    /// [`Controller::step_tapped`] to require them).
    pub taps: Option<Taps>,
    /// The messages the hemispheres read at this step (after lesions and link noise), for the
    /// model with the channel; `None` for the others.
    pub messages: Option<Messages>,
}

/// The result of [`Controller::step_tapped`]: as [`StepOutput`] with the taps guaranteed.
#[derive(Debug, Clone)]
pub struct TappedStepOutput {
    /// u (B, 12) ∈ (0, 1), before motor noise.
    pub command: Tensor,
    /// The recurrent state after this step.
    pub state: RecurrentState,
    /// v_L, v_R, each (B, 12).
    pub taps: Taps,
}

/// A recurrent motor controller: (x(t), state) → (u(t), next state).
///
/// Implemented by [`Monolithic`] and [`Bilateral`]; [`build`] returns a boxed one.
pub trait Controller: Send + Sync + std::fmt::Debug {
    /// Which family (and delay) this is.
    fn spec(&self) -> ModelSpec;

    /// Width of the sensory input x (34 in this project).
    fn input_size(&self) -> usize;

    /// The device holding the parameters.
    fn device(&self) -> &Device;

    /// The parameters' dtype (F32 or F64).
    fn dtype(&self) -> DType;

    /// The state before t = 0: all hidden states (and the delay buffer) zero, batch `batch`.
    ///
    /// # Errors
    /// candle errors.
    fn zero_state(&self, batch: usize) -> Result<RecurrentState>;

    /// One step: x (B, input_size) and the state after step t − 1 → u(t) (B, 12), the state
    /// after step t, and the taps (bilateral models only). Differentiable w.r.t. x, the state and
    /// the parameters, with [`backward`] (the fused kernels' weight gradients need it).
    ///
    /// # Errors
    /// [`Error::LesionUnsupported`] for a lesion other than `none` on the monolithic model;
    /// [`Error::StateMismatch`] for a state of another model or delay; [`Error::Shape`] for a
    /// wrong input width or batch; candle errors.
    fn step(&self, x: &Tensor, state: &RecurrentState, lesion: Lesion) -> Result<StepOutput>;

    /// As [`Controller::step`], with `noise` added to the messages the hemispheres read (after
    /// the lesion): the channel analyses' noisy link. Only the model with the channel has a link.
    ///
    /// # Errors
    /// [`Error::NoChannel`] for the models without the channel; [`Error::Shape`] for noise of
    /// another shape than the messages; the errors of [`Controller::step`].
    fn step_on_noisy_link(
        &self,
        x: &Tensor,
        state: &RecurrentState,
        lesion: Lesion,
        noise: &Messages,
    ) -> Result<StepOutput> {
        let _ = (x, state, lesion, noise);
        Err(Error::NoChannel {
            spec: self.spec(),
            what: "link noise".to_string(),
        })
    }

    /// The named trainable parameters, in their fixed order (see [`Parameters`]).
    fn parameters(&self) -> &Parameters;

    /// As [`Controller::step`], but requires the contribution taps.
    ///
    /// # Errors
    /// [`Error::TapsUnsupported`] for the monolithic model (checked before any work), and the
    /// errors of [`Controller::step`].
    fn step_tapped(
        &self,
        x: &Tensor,
        state: &RecurrentState,
        lesion: Lesion,
    ) -> Result<TappedStepOutput> {
        let spec = self.spec();
        if !spec.is_bilateral() {
            return Err(Error::TapsUnsupported { spec });
        }
        let out = self.step(x, state, lesion)?;
        let taps = out.taps.ok_or(Error::TapsUnsupported { spec })?;
        Ok(TappedStepOutput {
            command: out.command,
            state: out.state,
            taps,
        })
    }

    /// All trainable variables in the fixed parameter order (for the optimizer and
    /// checkpoints).
    fn vars(&self) -> Vec<Var> {
        self.parameters().vars()
    }

    /// Number of trainable scalars: 64,524 / 39,948 / 72,716 with 34 inputs.
    fn parameter_count(&self) -> usize {
        self.parameters().count()
    }

    /// Saves the parameters as safetensors (PyTorch-style names and layouts).
    ///
    /// # Errors
    /// candle I/O errors.
    fn save_safetensors(&self, path: &Path) -> Result<()> {
        self.parameters().save_safetensors(path)
    }

    /// Loads parameters saved by [`Controller::save_safetensors`] into this model in place.
    ///
    /// # Errors
    /// See [`Parameters::load_safetensors`].
    fn load_safetensors(&self, path: &Path) -> Result<()> {
        self.parameters().load_safetensors(path)
    }
}
