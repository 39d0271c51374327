use thiserror::Error;

/// Errors of data generation, storage and reading. Every message says what is wrong and, where
/// the user can act, what to do.
#[derive(Debug, Error)]
pub enum DataError {
    /// A configuration value outside what the generator can work with.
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
    /// Not a single expert survived smoothing for a task.
    #[error("no collision-free expert for the task after {attempts} attempts: {reason}")]
    NoExpert {
        /// Routes tried.
        attempts: usize,
        /// The last failure.
        reason: String,
    },
    /// Sampling tasks failed (environment too cluttered for the distance asked).
    #[error("could not sample a task: {0}")]
    TaskSampling(String),
    /// The trajectory optimiser failed.
    #[error("smoothing failed: {0}")]
    Smoothing(String),
    /// A dataset or MAT file whose content is not what it must be.
    #[error("malformed {what}: {reason}")]
    Malformed {
        /// Which file or object.
        what: String,
        /// What is wrong with it.
        reason: String,
    },
    /// Fetching the LASA data failed; the message says what to run.
    #[error("LASA data unavailable: {0}")]
    Fetch(String),
    /// An I/O error, with the path it concerned.
    #[error("i/o error on {path}: {source}")]
    Io {
        /// The file or directory.
        path: String,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// An error of the motion vocabulary (layouts, normaliser, tasks).
    #[error(transparent)]
    Motion(#[from] xflowmp_motion::MotionError),
    /// Plotting failed.
    #[error("plotting failed: {0}")]
    Plot(String),
}

impl DataError {
    /// Wraps an I/O error with the path it concerns.
    pub(crate) fn io(path: impl AsRef<std::path::Path>, source: std::io::Error) -> Self {
        DataError::Io {
            path: path.as_ref().display().to_string(),
            source,
        }
    }

    /// A malformed-file error.
    pub(crate) fn malformed(what: impl Into<String>, reason: impl Into<String>) -> Self {
        DataError::Malformed {
            what: what.into(),
            reason: reason.into(),
        }
    }
}
