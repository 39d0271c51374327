use thiserror::Error;
use xflowmp_motion::MotionError;

/// Errors of the bridge layer. Each says which argument is wrong.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum BridgeError {
    /// A layout or shape error from the motion vocabulary.
    #[error(transparent)]
    Motion(#[from] MotionError),
    /// Two inputs whose sizes must agree do not.
    #[error("shape mismatch: {what} has {got}, expected {expected}")]
    ShapeMismatch {
        /// Which argument.
        what: &'static str,
        /// The size that was needed.
        expected: usize,
        /// The size that was given.
        got: usize,
    },
    /// A batch with no motion where at least one is needed.
    #[error("empty batch: {0}")]
    EmptyBatch(&'static str),
    /// Flow time outside `[0, 1]` (or NaN).
    #[error("flow time s = {0} is outside [0, 1]")]
    FlowTimeOutOfRange(f64),
    /// A NaN or infinite value in an input.
    #[error("non-finite value in {0}")]
    NonFinite(&'static str),
    /// A parameter outside its admissible range (σ < 0, order k ∉ {1,2,3}, reg ≤ 0, …).
    #[error("invalid parameter {name} = {value}: {why}")]
    InvalidParameter {
        /// Parameter name as in the paper.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What it must satisfy.
        why: &'static str,
    },
    /// A method name that is none of the four.
    #[error("unknown method '{0}': expected one of fm, otcfm, si, xflowmp")]
    UnknownMethod(String),
    /// The assignment solver failed (only on invalid costs; kept for completeness).
    #[error("assignment problem failed: {0}")]
    Assignment(String),
}
