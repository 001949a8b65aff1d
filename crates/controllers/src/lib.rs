//! The controller zoo of docs/protocol.md §2: a monolithic GRU and two bilateral GRU controllers,
//! with and without a delayed learned communication channel, behind one [`Controller`] trait.
//!
//! - [`build`] makes any of them from a [`ModelSpec`], initialised from a seeded
//!   [`rand_chacha::ChaCha8Rng`] under one of two schemes ([`Init`]): MotorNet's GRU policy
//!   (Xavier-uniform input and readout weights, orthogonal stacked recurrent weights, zero GRU
//!   biases, output bias −5; the default) or PyTorch's module defaults (U(−1/√fan_in, 1/√fan_in)).
//! - [`Controller::step`] maps the sensory input x (B, 34) and a [`RecurrentState`] to the
//!   command u (B, 12) ∈ (0, 1)^12, ordered [left arm's 6 muscles, right arm's 6 muscles], the
//!   next state and, for bilateral models, the contribution taps v_L, v_R.
//! - [`RecurrentState::detach`] cuts hidden states and the delay buffer for truncated BPTT.
//! - [`apply_motor_noise`] / [`draw_motor_noise`] implement ũ = clip(u (1 + k ε), 0, 1).
//! - Parameters have PyTorch-style names and layouts ([`Parameters`]) and are saved and loaded
//!   as safetensors.
//!
//! Speed: the fused ops live in the private module `fused/`, each with a hand-written backward:
//! each GRU step (both gate-stacked projections, biases and gates) is one op (`fused/gru.rs`,
//! gate arithmetic in `fused/gates.rs`); readouts and channel maps are one affine op each
//! (`fused/linear.rs`, behind `linear.rs`); the readout's σ(v + b) and the motor noise's clip are
//! fused too (`fused/pointwise.rs`); `fused/gemm.rs` writes products into existing buffers.
//! **Differentiate the models with [`backward`]** (`fused/deferred.rs`): it accumulates each weight's gradient over all steps in place
//! (one buffer, gemm accumulating) instead of a product plus an add per step, and it is the only
//! way to get the fused GRU step's weight gradients (a plain `Tensor::backward` through that op
//! fails, naming [`backward`]). The
//! readable composed-op versions stay beside them, selected by [`Implementation::Reference`], and
//! `tests/fused_paths.rs` asserts both agree (values and gradients over a truncated 30-step
//! rollout, parameters after 3 Adam updates). `examples/controller_timing.rs` times 100 steps
//! forward + backward at B = 128; `examples/matmul_rate.rs` measures candle's matmul rate at these
//! shapes against the core's FMA peak (docs/performance.md).
//!
//! This crate does not depend on the plant; the trainer and the analysis join the two.

pub mod bilateral;
mod build;
pub mod channel;
mod controller;
pub mod error;
mod fused;
pub mod gru;
pub mod init;
pub mod lesion;
mod linear;
pub mod monolithic;
pub mod noise;
pub mod parameters;
pub mod readout;
pub mod spec;
pub mod state;
#[cfg(test)]
mod test_support;

pub use crate::fused::deferred::backward;
pub use ::fused::Implementation;
pub use bilateral::Bilateral;
pub use build::{build, build_with, BuildOptions};
pub use channel::{Channel, DelayLine, Messages};
pub use controller::{Controller, StepOutput, TappedStepOutput, Taps};
pub use error::{Error, Result};
pub use gru::GruCell;
pub use init::Init;
pub use lesion::{Lesion, UnknownLesion};
pub use monolithic::Monolithic;
pub use noise::{
    apply_motor_noise, apply_motor_noise_reference, draw_motor_noise, draw_motor_noise_values,
};
pub use parameters::Parameters;
pub use spec::{
    channel_lag_steps, ModelSpec, COMMANDS, DEFAULT_CHANNEL_WIDTH, HEMISPHERE_HIDDEN,
    MONOLITHIC_HIDDEN, MUSCLES_PER_ARM, OUTPUT_BIAS_INIT, SENSORY_INPUTS,
};
pub use state::RecurrentState;
