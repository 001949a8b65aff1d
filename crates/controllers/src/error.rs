//! Errors of the controller crate.

use crate::lesion::Lesion;
use crate::spec::ModelSpec;

use candle_core::DType;

/// Everything that can go wrong while building, stepping, saving or loading a controller.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A tensor operation inside candle failed.
    #[error("candle: {0}")]
    Candle(#[from] candle_core::Error),

    /// A tensor handed to `op` does not have the shape the operation needs.
    #[error("{op}: expected shape {expected}, got {got:?}")]
    Shape {
        /// The operation that checked the shape, e.g. `"Monolithic::step input"`.
        op: &'static str,
        /// The expected shape, in words, e.g. `"(batch, 34)"`.
        expected: String,
        /// The shape that was received.
        got: Vec<usize>,
    },

    /// A lesion other than `none` was asked of a model without hemispheres.
    #[error("lesion `{lesion}` is not defined for the {spec} model: it has no hemispheres")]
    LesionUnsupported {
        /// The model that was asked.
        spec: ModelSpec,
        /// The lesion that was requested.
        lesion: Lesion,
    },

    /// A channel analysis (a channel lesion, link noise) was asked of a model without the channel.
    #[error("{what} is not defined for the {spec} model: it has no communication channel")]
    NoChannel {
        /// The model that was asked.
        spec: ModelSpec,
        /// What was asked (e.g. "lesion `channel_cut`", "link noise").
        what: String,
    },

    /// Contribution taps were requested from a model without hemispheres.
    #[error("contribution taps v_L, v_R requested from the {spec} model: it has no hemispheres")]
    TapsUnsupported {
        /// The model that was asked.
        spec: ModelSpec,
    },

    /// A recurrent state of the wrong kind (or delay) was passed to `step`.
    #[error("{spec} model cannot step a recurrent state of kind {state}")]
    StateMismatch {
        /// The model that was stepped.
        spec: ModelSpec,
        /// A description of the state that was passed.
        state: String,
    },

    /// The model was asked to work in a dtype it does not support (only F32 and F64 are).
    #[error("{op}: unsupported dtype {dtype:?} (use F32 or F64)")]
    UnsupportedDType {
        /// The operation that checked the dtype.
        op: &'static str,
        /// The rejected dtype.
        dtype: candle_core::DType,
    },

    /// A scalar argument is outside its valid range.
    #[error("{op}: {name} = {value} is outside {range}")]
    OutOfRange {
        /// The operation that checked the value.
        op: &'static str,
        /// The argument's name.
        name: &'static str,
        /// The rejected value.
        value: f64,
        /// The allowed range, in words.
        range: &'static str,
    },

    /// A parameter file lacks a tensor the model needs.
    #[error("parameter file {path}: missing tensor `{name}`")]
    MissingTensor {
        /// The file that was read.
        path: String,
        /// The missing parameter name.
        name: String,
    },

    /// A parameter file holds a tensor the model does not have.
    #[error("parameter file {path}: unexpected tensor `{name}` (not a parameter of this model)")]
    UnexpectedTensor {
        /// The file that was read.
        path: String,
        /// The unknown name.
        name: String,
    },

    /// A stored or restored tensor has a different shape than the parameter it replaces.
    #[error("parameter `{name}`: expected shape {expected:?}, got {got:?}")]
    ParameterShape {
        /// The parameter name.
        name: String,
        /// The parameter's shape.
        expected: Vec<usize>,
        /// The shape that was offered.
        got: Vec<usize>,
    },

    /// A snapshot with the wrong number of tensors was restored.
    #[error("restore: expected {expected} tensors, got {got}")]
    SnapshotLength {
        /// The number of parameters of the model.
        expected: usize,
        /// The number of tensors offered.
        got: usize,
    },
}

/// Checks that `dtype` is one the controllers support (F32 or F64).
pub(crate) fn check_dtype(op: &'static str, dtype: DType) -> Result<()> {
    match dtype {
        DType::F32 | DType::F64 => Ok(()),
        other => Err(Error::UnsupportedDType { op, dtype: other }),
    }
}

/// The crate's result type.
pub type Result<T> = std::result::Result<T, Error>;
