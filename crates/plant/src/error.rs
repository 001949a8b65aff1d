//! Errors of the plant crate.

use candle_core::DType;

/// Everything that can go wrong in the plant, the sensory buffers and the trial generators.
///
/// Bad inputs (wrong shape, wrong dtype, NaN or infinite values) are reported before they reach
/// any state, so a caller can turn them into a `diverged` run instead of a crash.
#[derive(Debug, thiserror::Error)]
pub enum PlantError {
    /// A tensor argument has the wrong shape.
    #[error("{op}: `{input}` has shape {got:?}, expected {expected:?}")]
    Shape {
        /// The operation that rejected the input, e.g. `"Bimanual::step"`.
        op: &'static str,
        /// The argument's name.
        input: &'static str,
        /// The expected dimensions.
        expected: Vec<usize>,
        /// The dimensions received.
        got: Vec<usize>,
    },
    /// A tensor argument has a different dtype than the state it acts on.
    #[error("{op}: `{input}` has dtype {got:?}, expected {expected:?}")]
    DType {
        /// The operation that rejected the input.
        op: &'static str,
        /// The argument's name.
        input: &'static str,
        /// The state's dtype.
        expected: DType,
        /// The dtype received.
        got: DType,
    },
    /// A tensor argument contains NaN or an infinite value (detected by one pass over it).
    #[error("{op}: `{input}` of shape {shape:?} contains NaN or infinite values")]
    NonFinite {
        /// The operation that rejected the input.
        op: &'static str,
        /// The argument's name.
        input: &'static str,
        /// The argument's shape.
        shape: Vec<usize>,
    },
    /// A scalar parameter is outside its valid range.
    #[error("{op}: parameter `{name}` = {value} is invalid, expected {expected}")]
    Parameter {
        /// The operation that rejected the parameter.
        op: &'static str,
        /// The parameter's name.
        name: &'static str,
        /// The value received.
        value: f64,
        /// The valid range in words, e.g. `"an even number > 0"`.
        expected: &'static str,
    },
    /// An error raised by candle inside an operation.
    #[error("candle: {0}")]
    Candle(#[from] candle_core::Error),
}

/// The crate's result type.
pub type Result<T> = std::result::Result<T, PlantError>;
