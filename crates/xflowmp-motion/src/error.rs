use thiserror::Error;

/// Errors of the motion vocabulary. Every message says which value is wrong and why.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum MotionError {
    /// A horizon or dimension of zero, or a width that does not factor as `L·3d`.
    #[error("invalid layout: {0}")]
    InvalidLayout(String),
    /// Two shapes that must agree do not.
    #[error("shape mismatch in {what}: expected {expected}, got {got}")]
    ShapeMismatch {
        /// Which argument.
        what: &'static str,
        /// The size that was needed.
        expected: usize,
        /// The size that was given.
        got: usize,
    },
    /// A NaN or infinite number in an input.
    #[error("non-finite value in {0}")]
    NonFinite(&'static str),
    /// A value outside the range it must lie in.
    #[error("{what} = {value} is outside {range}")]
    OutOfRange {
        /// Which value.
        what: &'static str,
        /// The offending value.
        value: f64,
        /// The admissible range, as text.
        range: &'static str,
    },
    /// A spline space whose control-point count does not fit its degree or horizon
    /// (`p + 1 ≤ K ≤ L`), or whose least-squares fit is numerically singular.
    #[error("invalid spline space: {0}")]
    InvalidSpline(String),
    /// A spline degree that is not implemented.
    #[error("spline degree {degree} is not supported (supported: {supported})")]
    UnsupportedDegree {
        /// The requested degree.
        degree: usize,
        /// The supported degrees, as text.
        supported: &'static str,
    },
}
