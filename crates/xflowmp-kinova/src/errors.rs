//! Typed errors of the kinematics, collision and export layers.
//!
//! Every message names the offending item (joint, link, mode, file) and says what is wrong, so a
//! user can fix the input without reading this crate's source.

use std::path::PathBuf;

use thiserror::Error;

/// Everything that can go wrong in `xflowmp-kinova`.
#[derive(Debug, Error)]
pub enum KinError {
    /// The URDF file could not be read from disk.
    #[error("cannot read URDF file {path}: {source}")]
    UrdfIo {
        /// The file that was asked for.
        path: PathBuf,
        /// The operating-system error.
        source: std::io::Error,
    },
    /// The URDF text is not well-formed XML or not a valid URDF document.
    #[error("malformed URDF: {0}")]
    UrdfParse(String),
    /// The URDF does not describe a serial chain we can use (no root, branching, a cycle, …).
    #[error("URDF structure: {0}")]
    Structure(String),
    /// A joint lacks a field the kinematics needs, or the field has an unusable value.
    #[error("joint `{joint}`: {problem}")]
    JointField {
        /// Name of the joint.
        joint: String,
        /// What is missing or wrong, e.g. "revolute joint needs <limit lower < upper>".
        problem: String,
    },
    /// A link or joint name that the chain does not contain.
    #[error("no {kind} named `{name}` in the chain")]
    UnknownName {
        /// "link" or "joint".
        kind: &'static str,
        /// The name asked for.
        name: String,
    },
    /// A configuration or vector of the wrong length.
    #[error("{what}: expected {expected} values, got {got}")]
    Dimension {
        /// Which argument.
        what: &'static str,
        /// Required length.
        expected: usize,
        /// Given length.
        got: usize,
    },
    /// A NaN or infinite number in an input.
    #[error("non-finite value in {0}")]
    NonFinite(&'static str),
    /// A parameter outside its admissible range.
    #[error("{what} = {value} is invalid: {reason}")]
    InvalidParameter {
        /// Which parameter.
        what: &'static str,
        /// The given value.
        value: f64,
        /// The admissible range or rule.
        reason: &'static str,
    },
    /// Inverse kinematics did not reach the pose within tolerance from any seed; the residual of
    /// the best attempt is reported.
    #[error(
        "IK did not reach the pose: best residual {position_error:.3e} m, {rotation_error:.3e} rad \
         after {seeds} seeds (tolerance {position_tolerance:.1e} m, {rotation_tolerance:.1e} rad)"
    )]
    Unreachable {
        /// Position residual `‖p* − p(q)‖` of the best attempt, metres.
        position_error: f64,
        /// Rotation residual `‖log(R* R(q)ᵀ)‖` of the best attempt, radians.
        rotation_error: f64,
        /// How many seeds were tried.
        seeds: usize,
        /// Requested position tolerance.
        position_tolerance: f64,
        /// Requested rotation tolerance.
        rotation_tolerance: f64,
        /// The best configuration found (inside the joint limits).
        best: Vec<f64>,
    },
    /// IK converged from some seeds but the caller's acceptance test rejected every solution.
    #[error("IK converged {converged} times in {seeds} seeds, but every solution was rejected")]
    IkRejected {
        /// Converged solutions that were rejected.
        converged: usize,
        /// Seeds tried.
        seeds: usize,
    },
    /// No collision-free IK solution was found for a planning mode.
    #[error("mode {mode}: no collision-free goal configuration after {seeds} IK seeds ({detail})")]
    NoCollisionFreeGoal {
        /// The planning mode (shelf cell).
        mode: usize,
        /// Seeds tried.
        seeds: usize,
        /// What the best attempt ran into.
        detail: String,
    },
    /// A planning mode index beyond the number of shelf cells.
    #[error("planning mode {mode} does not exist (the scene has {count} modes)")]
    UnknownMode {
        /// The mode asked for.
        mode: usize,
        /// Number of modes.
        count: usize,
    },
    /// The collision model has nothing to check.
    #[error("collision model: {0}")]
    Collision(String),
    /// Writing an output file failed.
    #[error("cannot write {path}: {source}")]
    Write {
        /// Target file.
        path: PathBuf,
        /// The operating-system error.
        source: std::io::Error,
    },
    /// JSON serialisation failed.
    #[error("JSON export: {0}")]
    Json(#[from] serde_json::Error),
    /// Drawing the SVG failed.
    #[error("SVG drawing: {0}")]
    Plot(String),
    /// An error of the shared motion vocabulary (layout, normaliser).
    #[error(transparent)]
    Motion(#[from] xflowmp_motion::MotionError),
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, KinError>;
