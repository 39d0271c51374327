use crate::FieldError;

/// Everything that can go wrong in a solve. Bad arguments are rejected before the first field
/// call; a failing field, a non-finite value or an exhausted step budget stops the solve.
#[derive(Debug, thiserror::Error)]
pub enum IntegrateError {
    /// A fixed-step solver was asked for zero steps.
    #[error("number of steps must be at least 1, got {0}")]
    ZeroSteps(usize),
    /// A fixed-step solver was asked for more steps than [`crate::MAX_STEPS`]: refused before
    /// integrating, as the run would not end in any useful time.
    #[error("{steps} steps is more than the cap of {max} steps of a fixed-step solver")]
    TooManySteps {
        /// The steps asked for.
        steps: usize,
        /// The cap, [`crate::MAX_STEPS`].
        max: usize,
    },
    /// The flow-time range is reversed, empty or not finite.
    #[error("flow-time range must satisfy s0 < s1 with both finite, got [{s0}, {s1}]")]
    InvalidRange {
        /// Start of the range.
        s0: f64,
        /// End of the range.
        s1: f64,
    },
    /// A solver setting (tolerance, step cap, step size) is out of its domain.
    #[error("invalid solver setting {name} = {value}: {why}")]
    InvalidSetting {
        /// Setting name.
        name: &'static str,
        /// The value given.
        value: f64,
        /// What it must satisfy.
        why: &'static str,
    },
    /// A non-uniform [`crate::TimeGrid`] was given to a solver that chooses its own steps.
    #[error("{solver} chooses its own steps: a time grid applies to the fixed-step solvers only")]
    GridOfAdaptiveSolver {
        /// The adaptive solver's name.
        solver: &'static str,
    },
    /// The initial state has no entries.
    #[error("the initial state is empty")]
    EmptyState,
    /// The initial state holds NaN or ±∞.
    #[error("the initial state has a non-finite entry at index {index}")]
    NonFiniteInitialState {
        /// First offending index.
        index: usize,
    },
    /// A requested snapshot time lies outside `[s0, s1]` or is NaN.
    #[error("snapshot time {s} is outside the flow-time range [{s0}, {s1}]")]
    InvalidSnapshotTime {
        /// The requested time.
        s: f64,
        /// Start of the range.
        s0: f64,
        /// End of the range.
        s1: f64,
    },
    /// The vector field returned an error.
    #[error("vector field failed at s = {s}: {source}")]
    Field {
        /// Flow time of the failing call.
        s: f64,
        /// The field's error.
        source: FieldError,
    },
    /// The vector field returned NaN or ±∞.
    #[error("vector field returned a non-finite value at s = {s}")]
    FieldNonFinite {
        /// Flow time of the call.
        s: f64,
    },
    /// The diffusion returned an error.
    #[error("diffusion failed at s = {s}: {source}")]
    Diffusion {
        /// Flow time of the failing call.
        s: f64,
        /// The diffusion's error.
        source: FieldError,
    },
    /// The diffusion returned NaN or ±∞.
    #[error("diffusion returned a non-finite value at s = {s}")]
    DiffusionNonFinite {
        /// Flow time of the call.
        s: f64,
    },
    /// The step hook returned an error.
    #[error("step hook failed at s = {s}: {source}")]
    Hook {
        /// Flow time of the step.
        s: f64,
        /// The hook's error.
        source: FieldError,
    },
    /// The state overflowed to ±∞ (or the hook wrote a non-finite value) although every field
    /// value was finite: the solve diverged.
    #[error("state became non-finite at s = {s} (diverged)")]
    Diverged {
        /// Flow time reached.
        s: f64,
    },
    /// An SDE solver was called without a diffusion.
    #[error("solver {solver} integrates an SDE and needs a diffusion")]
    MissingDiffusion {
        /// Solver name.
        solver: &'static str,
    },
    /// An ODE solver was handed a diffusion it would silently ignore.
    #[error("solver {solver} integrates an ODE; a diffusion was given and would be ignored")]
    UnusedDiffusion {
        /// Solver name.
        solver: &'static str,
    },
    /// The adaptive stochastic Heun scheme needs additive noise.
    #[error("the adaptive stochastic Heun solver needs additive noise (g independent of x); use Euler–Maruyama for state-dependent noise")]
    NonAdditiveNoise,
    /// The step budget ran out before `s1`.
    #[error("step cap of {max_steps} steps reached at s = {s} before the end of the range")]
    StepCapReached {
        /// The cap.
        max_steps: usize,
        /// Flow time reached.
        s: f64,
    },
    /// The adaptive step size fell below its floor (a stiff or singular field).
    #[error("step size {h} fell below the minimum {h_min} at s = {s}")]
    StepTooSmall {
        /// Flow time reached.
        s: f64,
        /// Step size attempted.
        h: f64,
        /// The floor.
        h_min: f64,
    },
    /// A Brownian path was queried before its earliest retained time.
    #[error("Brownian path queried at s = {s}, before its earliest retained time {earliest}")]
    BrownianPast {
        /// Query time.
        s: f64,
        /// Earliest retained time.
        earliest: f64,
    },
    /// The Brownian path's dimension differs from the state's.
    #[error("Brownian path has dimension {path}, the state has {state}")]
    BrownianDimension {
        /// Path dimension.
        path: usize,
        /// State dimension.
        state: usize,
    },
    /// diffsol reported an error (message kept as text so the public API does not expose
    /// diffsol's types).
    #[error("diffsol: {0}")]
    Diffsol(String),
}
