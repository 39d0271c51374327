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
    /// An error of the planning-time world: an endpoint out of bounds or in collision, a
    /// non-finite input, RRT-Connect without a path, a failed smoothing.
    #[error(transparent)]
    World(#[from] xflowmp_world::WorldError),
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
