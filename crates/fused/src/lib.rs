//! What the fused kernels of `plant` and `controllers` share. Both crates keep, beside every fused
//! custom op with a hand-written backward, the readable composed candle ops it is tested against;
//! [`Implementation`] chooses between the two, for a plant state, a controller, or a whole run.
//! [`op`] holds the boilerplate every such CPU custom op needs around its arithmetic (reading the
//! inputs' storage, dtype dispatch, building the output and gradient tensors). The two crates do
//! not depend on each other, so both live in this crate below both.

pub mod op;
pub mod simd;

/// Which implementation of the arithmetic runs. Both compute the same function (the tests assert
/// values and gradients agree); [`Implementation::Fused`] is the default and the one training and
/// evaluation use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Implementation {
    /// The fused CPU custom ops with hand-written backwards (f32/f64 on the CPU; elsewhere the
    /// plant falls back to the reference ops). Differentiate controllers with
    /// `controllers::backward` (the fused GRU step's weight gradients exist only through it).
    #[default]
    Fused,
    /// The readable composed candle ops, on any device.
    Reference,
}
