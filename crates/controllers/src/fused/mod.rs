//! The fused fast path of the controllers: CPU custom ops with hand-written backwards for
//! [`crate::Implementation::Fused`], each beside the composed candle ops of the model files it is
//! tested against. Every op's storage handling (contiguous inputs, f32/f64 dispatch, output
//! tensors) is the shared helper `fused::op` of the `fused` crate.
//!
//! From the bottom up (each file uses only those above it):
//! - `gemm`: matrix products written into existing buffers, overwriting or accumulating;
//! - `deferred`: [`crate::backward`], the backward that accumulates the affine ops' weight
//!   gradients over all steps in place (on a tape);
//! - `linear`: the affine op y = x Wᵀ (+ b) of the readouts and channel maps;
//! - `gates`: the GRU's gate arithmetic over rows, forward and backward;
//! - `gru`: one whole GRU step (both projections and the gates) as one op;
//! - `pointwise`: σ(v + b) of the readout and the motor noise's clip.

pub(crate) mod deferred;
pub(crate) mod gates;
pub(crate) mod gemm;
pub(crate) mod gru;
pub(crate) mod linear;
pub(crate) mod pointwise;
