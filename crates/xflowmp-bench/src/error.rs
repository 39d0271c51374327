//! The crate's error type and the small helpers that attach context to it.

use std::path::Path;

/// Everything that can go wrong in an experiment: a layer's own error, a file that cannot be
/// read or written, or inputs that do not fit together (weights of another benchmark, stored
/// rows of another grid, runs on other tasks). Messages name the file or option at fault.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BenchError {
    /// An error with what was being done when it happened (`{context}: {source}` in a chain).
    #[error("{context}")]
    Context {
        /// What was being done.
        context: String,
        /// The error itself.
        #[source]
        source: Box<BenchError>,
    },
    /// Reading or writing a file.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// Any other input/output error (a worker process, a pipe).
    #[error(transparent)]
    Os(#[from] std::io::Error),
    /// JSON that does not parse or serialise.
    #[error(transparent)]
    Json(#[from] serde_json::Error),
    /// The planner.
    #[error(transparent)]
    Plan(#[from] xflowmp::PlanError),
    /// The networks, their files and training.
    #[error(transparent)]
    Nets(#[from] xflowmp_nets::NetError),
    /// Data sets, the expert planner and their plots.
    #[error(transparent)]
    Data(#[from] xflowmp_data::DataError),
    /// Motions, tasks and the normaliser.
    #[error(transparent)]
    Motion(#[from] xflowmp_motion::MotionError),
    /// The metrics.
    #[error(transparent)]
    Eval(#[from] xflowmp_eval::EvalError),
    /// Dynamic limits and their projection.
    #[error(transparent)]
    Limits(#[from] xflowmp_limits::LimitsError),
    /// The planning-time world.
    #[error(transparent)]
    World(#[from] xflowmp_world::WorldError),
    /// The arm's kinematics, scene and exports.
    #[error(transparent)]
    Kinova(#[from] xflowmp_kinova::KinError),
    /// The bridges.
    #[error(transparent)]
    Bridge(#[from] xflowmp_bridge::BridgeError),
    /// The integrators and their time grids.
    #[error(transparent)]
    Integrate(#[from] xflowmp_integrate::IntegrateError),
    /// A weights file trained on one benchmark asked to plan another.
    #[error("the weights were trained on --bench {trained}, not --bench {asked}")]
    OtherBenchmark {
        /// The benchmark of the weights' training record.
        trained: String,
        /// The benchmark asked for.
        asked: &'static str,
    },
    /// A benchmark key that is none of `rpm`, `lasa`, `kinova`.
    #[error("unknown benchmark {0:?} (expected rpm, lasa or kinova)")]
    UnknownBenchmark(String),
    /// Something required is absent (a normaliser, tasks, samples, a record).
    #[error("{0}")]
    Missing(String),
    /// Inputs that do not fit together, with what to do about it.
    #[error("{0}")]
    Invalid(String),
    /// Drawing a chart.
    #[error("plotting: {0}")]
    Plot(String),
}

/// Results of this crate.
pub type Result<T, E = BenchError> = std::result::Result<T, E>;

impl BenchError {
    /// A read or write of `path` that failed.
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        Self::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// Context for a failed result, as `anyhow::Context` gives it, keeping the typed error.
pub trait ResultExt<T> {
    /// Wraps the error in [`BenchError::Context`] with `context`.
    fn context(self, context: impl Into<String>) -> Result<T>;
    /// Wraps the error in [`BenchError::Context`] with the text `f` makes (only on failure).
    fn with_context<S: Into<String>>(self, f: impl FnOnce() -> S) -> Result<T>;
}

impl<T, E: Into<BenchError>> ResultExt<T> for std::result::Result<T, E> {
    fn context(self, context: impl Into<String>) -> Result<T> {
        self.map_err(|e| BenchError::Context {
            context: context.into(),
            source: Box::new(e.into()),
        })
    }
    fn with_context<S: Into<String>>(self, f: impl FnOnce() -> S) -> Result<T> {
        self.map_err(|e| BenchError::Context {
            context: f().into(),
            source: Box::new(e.into()),
        })
    }
}

/// An absent value as [`BenchError::Missing`].
pub trait OptionExt<T> {
    /// `Some(v)` → `Ok(v)`, `None` → [`BenchError::Missing`] with `what`.
    fn or_missing(self, what: impl Into<String>) -> Result<T>;
    /// As [`OptionExt::or_missing`] (the name `anyhow::Context` gives it).
    fn context(self, what: impl Into<String>) -> Result<T>;
    /// As [`OptionExt::or_missing`] with the text `f` makes (only when absent).
    fn with_context<S: Into<String>>(self, f: impl FnOnce() -> S) -> Result<T>;
}

impl<T> OptionExt<T> for Option<T> {
    fn or_missing(self, what: impl Into<String>) -> Result<T> {
        self.ok_or_else(|| BenchError::Missing(what.into()))
    }
    fn context(self, what: impl Into<String>) -> Result<T> {
        self.or_missing(what)
    }
    fn with_context<S: Into<String>>(self, f: impl FnOnce() -> S) -> Result<T> {
        self.ok_or_else(|| BenchError::Missing(f().into()))
    }
}

/// Returns [`BenchError::Invalid`] with the formatted message unless the condition holds.
macro_rules! ensure {
    ($cond:expr, $($msg:tt)+) => {
        if !$cond {
            return Err($crate::BenchError::Invalid(format!($($msg)+)));
        }
    };
}

/// Returns [`BenchError::Invalid`] with the formatted message.
macro_rules! bail {
    ($($msg:tt)+) => {
        return Err($crate::BenchError::Invalid(format!($($msg)+)))
    };
}

pub(crate) use {bail, ensure};

/// Reads a text file, the error naming it.
pub fn read_text(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|e| BenchError::io(path, e))
}

/// Writes `bytes` to `path` atomically ([`xflowmp_io::write_atomic`]), the error naming it.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    xflowmp_io::write_atomic(path, bytes).map_err(|e| BenchError::io(path, e))
}

/// Creates a folder and its parents, the error naming it.
pub fn create_dir_all(path: &Path) -> Result<()> {
    std::fs::create_dir_all(path).map_err(|e| BenchError::io(path, e))
}

/// The error and its sources, `outer: inner: …`, as a command line prints them.
pub fn chain(err: &dyn std::error::Error) -> String {
    let mut text = err.to_string();
    let mut source = err.source();
    while let Some(s) = source {
        text.push_str(": ");
        text.push_str(&s.to_string());
        source = s.source();
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failed_write_leaves_no_temporary_file() {
        let dir = std::env::temp_dir().join(format!("xflowmp-bench-write-{}", std::process::id()));
        // The target is a folder, so the rename over it fails after the temporary file exists.
        let target = dir.join("plan.json");
        std::fs::create_dir_all(&target).unwrap();
        let err = write_atomic(&target, b"{}").unwrap_err();
        assert!(err.to_string().contains("plan.json"), "{err}");
        // Nothing but the target is left in its folder.
        let left: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(left, vec![std::ffi::OsString::from("plan.json")]);
        assert!(target.is_dir());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
