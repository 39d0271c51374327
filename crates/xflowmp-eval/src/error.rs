use thiserror::Error;
use xflowmp_motion::MotionError;

/// Errors of the evaluation layer.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum EvalError {
    /// A layout or width error.
    #[error(transparent)]
    Motion(#[from] MotionError),
    /// A metric over an empty set.
    #[error("empty set: {0}")]
    Empty(&'static str),
    /// A NaN or infinite value.
    #[error("non-finite value in {0}")]
    NonFinite(&'static str),
}
