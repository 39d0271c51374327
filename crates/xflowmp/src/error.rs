use thiserror::Error;

/// Why a plan could not be made. Each variant says what is wrong with which input.
#[derive(Debug, Error)]
pub enum PlanError {
    /// The task does not fit the model (wrong dimension, NaN, missing or unknown class id).
    #[error("invalid task: {0}")]
    InvalidTask(String),
    /// The task's start or goal is outside the workspace / joint limits or in collision.
    #[error("invalid {which}: {reason}")]
    InvalidEndpoint {
        /// `"start"` or `"goal"`.
        which: &'static str,
        /// What the environment said.
        reason: String,
    },
    /// A setting that cannot work (zero samples, a stochastic solver without a score net, …).
    #[error("invalid settings: {0}")]
    Settings(String),
    /// Loading the model failed.
    #[error(transparent)]
    Net(#[from] xflowmp_nets::NetError),
    /// The integrator failed (for example a non-finite field).
    #[error(transparent)]
    Integrate(#[from] xflowmp_integrate::IntegrateError),
    /// The dynamic-limit projection could not be set up.
    #[error(transparent)]
    Limits(#[from] xflowmp_limits::LimitsError),
    /// A shape error of the motion vocabulary.
    #[error(transparent)]
    Motion(#[from] xflowmp_motion::MotionError),
    /// An evaluation error (non-finite samples).
    #[error(transparent)]
    Eval(#[from] xflowmp_eval::EvalError),
}
