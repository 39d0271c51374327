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
    /// A sampler setting outside its range, named as in [`crate::SamplerSettings`].
    #[error("invalid setting {name} = {value}: {why}")]
    InvalidSetting {
        /// The setting, e.g. `guidance.strength`.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What it must satisfy.
        why: &'static str,
    },
    /// The world could not evaluate a cost or a push (bad shapes, non-finite positions).
    #[error(transparent)]
    World(#[from] xflowmp_world::WorldError),
    /// The bridge's maps failed (a singular prediction map).
    #[error(transparent)]
    Bridge(#[from] xflowmp_bridge::BridgeError),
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
