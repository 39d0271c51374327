use thiserror::Error;

/// Errors of the planning-time world: checks, planning and repair. Every message says what is
/// wrong and, where the user can act, what to do.
#[derive(Debug, Error)]
pub enum WorldError {
    /// A configuration value or an input shape outside what the world can work with.
    #[error("invalid configuration: {0}")]
    InvalidConfig(String),
    /// A point of a task given with the wrong number of coordinates.
    #[error("{what} has {got} coordinates, the environment has {expected}")]
    DimensionMismatch {
        /// Which point.
        what: &'static str,
        /// The environment's dimension.
        expected: usize,
        /// What was given.
        got: usize,
    },
    /// A start or goal outside the workspace (or joint) bounds.
    #[error("{what} {point:?} lies outside the bounds {lower:?} … {upper:?}")]
    OutOfBounds {
        /// `"start"` or `"goal"`.
        what: &'static str,
        /// The offending point.
        point: Vec<f64>,
        /// Lower bounds.
        lower: Vec<f64>,
        /// Upper bounds.
        upper: Vec<f64>,
    },
    /// A start or goal whose clearance is not above the collision margin.
    #[error("{what} {point:?} is in collision: clearance {clearance:.4} ≤ margin {margin}")]
    InCollision {
        /// `"start"` or `"goal"`.
        what: &'static str,
        /// The offending point.
        point: Vec<f64>,
        /// Its signed distance to the nearest obstacle.
        clearance: f64,
        /// The margin it had to exceed.
        margin: f64,
    },
    /// A non-finite number in an input.
    #[error("non-finite value in {0}")]
    NonFinite(&'static str),
    /// RRT-Connect found no path within its iteration budget.
    #[error("no collision-free path found after {iterations} RRT-Connect iterations")]
    NoPath {
        /// The budget that was exhausted.
        iterations: usize,
    },
    /// The trajectory optimiser failed.
    #[error("smoothing failed: {0}")]
    Smoothing(String),
}
