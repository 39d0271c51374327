use std::sync::Arc;

use thiserror::Error;
use xflowmp_eval::SampleVerdict;
use xflowmp_world::WorldError;

use crate::DriftForm;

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
    /// Settings that cannot work together (zero samples, an SDE without a stochastic solver,
    /// an environment of another dimension, …).
    #[error("invalid settings: {0}")]
    Settings(#[from] SettingsError),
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

/// Settings of a planner that cannot work together, or a record in a weights file that does
/// not parse ([`PlanError::Settings`]).
#[derive(Debug, Error)]
pub enum SettingsError {
    /// A JSON record of the weights file's metadata (sampler settings, limits) is malformed.
    #[error("{key} in the weights file: {source}")]
    BadRecord {
        /// The metadata key.
        key: String,
        /// What the JSON parser said.
        #[source]
        source: serde_json::Error,
    },
    /// The environment's dimension is not the model's.
    #[error("environment '{environment}' has d = {environment_dof}, the model d = {model_dof}")]
    DimensionMismatch {
        /// The environment's name.
        environment: String,
        /// Its dimension.
        environment_dof: usize,
        /// The model's dimension.
        model_dof: usize,
    },
    /// A plan of zero samples was asked for.
    #[error("n_samples = 0")]
    NoSamples,
    /// `projection_space = spline` on a model over grid motions.
    #[error("projection_space = spline needs a spline model; this one is a grid model")]
    SplineProjectionOfGridModel,
    /// The SDE form with a deterministic solver.
    #[error("the SDE form needs a stochastic solver (euler_maruyama, stochastic_heun)")]
    SdeNeedsStochasticSolver,
    /// A stochastic solver with a deterministic form.
    #[error("a stochastic solver needs the SDE form")]
    StochasticSolverNeedsSde,
    /// A form whose drift `v_θ ± ½g² s_θ` needs the score, on a model without a score network
    /// and a bridge with diffusion `g ≠ 0`.
    #[error(
        "the {form:?} form needs a score network at diffusion g = {diffusion}; this model has none"
    )]
    NoScoreNetwork {
        /// The drift form asked for.
        form: DriftForm,
        /// The bridge's diffusion `g`.
        diffusion: f64,
    },
    /// Velocity limits of the wrong length, or not all positive.
    #[error("velocity limits {given:?}: need {dof} values > 0")]
    VelocityLimits {
        /// The limits given.
        given: Vec<f64>,
        /// The environment's dimension.
        dof: usize,
    },
}

/// Why the repair of a colliding sample failed ([`crate::Environment::repair`],
/// [`crate::Plan::repair_errors`]).
#[derive(Debug, Clone, Error)]
pub enum RepairError {
    /// The SQP from the sample stalled, and no RRT detour of its colliding stretches was found
    /// from any of the seeds tried.
    #[error(
        "the SQP from the sample failed ({sqp}) and no RRT detour was found in {seeds} seeds{}",
        detour.as_ref().map_or(String::new(), |e| format!(" (the last: {e})"))
    )]
    NoRoute {
        /// Why the SQP from the sample failed.
        #[source]
        sqp: Arc<WorldError>,
        /// Why the last detour failed (`None` when no seed was tried).
        detour: Option<Arc<WorldError>>,
        /// How many detour seeds were tried.
        seeds: u64,
    },
    /// The repaired positions do not make a motion (the finite differences of `q̇, q̈` failed).
    #[error("the repaired positions do not make a motion: {0}")]
    Motion(#[from] xflowmp_motion::MotionError),
    /// A repair was found but fails the checks (still in collision, or outside the limits,
    /// e.g. too fast where no velocity-limited repair cleared it).
    #[error(
        "the repair fails the checks (collision free: {}, within limits: {}, goal error {:.2e})",
        verdict.collision_free, verdict.within_limits, verdict.goal_error
    )]
    Rejected {
        /// The repaired motion's verdict.
        verdict: SampleVerdict,
    },
}
