use thiserror::Error;
use xflowmp_motion::MotionError;

/// A family of constraints, used to say which limit binds when a problem is infeasible.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum LimitKind {
    /// Position bounds `lower ≤ q ≤ upper`.
    Position,
    /// Velocity limit `|Dq| ≤ v_max`.
    Velocity,
    /// Acceleration limit `|D²q| ≤ a_max`.
    Acceleration,
    /// Jerk limit `|D³q| ≤ j_max`.
    Jerk,
    /// A linear half-space `n·q_l ≥ offset` (linearised obstacle) of a smoothing problem.
    HalfSpace,
}

impl std::fmt::Display for LimitKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            LimitKind::Position => "position bounds",
            LimitKind::Velocity => "velocity limit v_max",
            LimitKind::Acceleration => "acceleration limit a_max",
            LimitKind::Jerk => "jerk limit j_max",
            LimitKind::HalfSpace => "obstacle half-spaces",
        })
    }
}

/// Displays a list of binding limit families as `a, b and c`.
fn list(kinds: &[LimitKind]) -> String {
    if kinds.is_empty() {
        return "no identifiable limit family".into();
    }
    kinds
        .iter()
        .map(|k| k.to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

/// Errors of the limits layer. Every message says which value or limit is wrong and why.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum LimitsError {
    /// A shape or layout error from the motion vocabulary.
    #[error(transparent)]
    Motion(#[from] MotionError),
    /// Two sizes that must agree do not.
    #[error("shape mismatch in {what}: expected {expected}, got {got}")]
    ShapeMismatch {
        /// Which argument.
        what: &'static str,
        /// The size that was needed.
        expected: usize,
        /// The size that was given.
        got: usize,
    },
    /// A NaN or infinite number where a finite one is needed.
    #[error("non-finite value in {what} at index {index}")]
    NonFinite {
        /// Which argument.
        what: &'static str,
        /// Flat index of the first offending entry.
        index: usize,
    },
    /// A limit or parameter that makes no sense (NaN, non-positive maximum, lower > upper, …).
    #[error("invalid {what} for coordinate {coordinate}: {value} ({reason})")]
    InvalidLimit {
        /// Which limit (`"v_max"`, `"position bounds"`, …).
        what: &'static str,
        /// The coordinate (degree of freedom) it belongs to.
        coordinate: usize,
        /// The offending value.
        value: f64,
        /// Why it is rejected.
        reason: &'static str,
    },
    /// A scalar parameter outside its admissible range.
    #[error("{what} = {value} is outside {range}")]
    OutOfRange {
        /// Which parameter.
        what: &'static str,
        /// The offending value.
        value: f64,
        /// The admissible range, as text.
        range: &'static str,
    },
    /// A problem too large to set up: its matrices would need more memory than any motion of
    /// this project (a corrupt layout, e.g. a horizon of 10¹²). Checked before allocating.
    #[error("{what} = {value} is larger than the limit {max}: refusing to build the problem (a corrupt layout?)")]
    TooLarge {
        /// Which size.
        what: &'static str,
        /// The size asked for.
        value: usize,
        /// The largest accepted.
        max: usize,
    },
    /// The start or goal position lies outside the position bounds.
    #[error("{endpoint} of coordinate {coordinate} is {value}, outside the position bounds [{lower}, {upper}]")]
    EndpointOutOfBounds {
        /// `"start"` or `"goal"`.
        endpoint: &'static str,
        /// The coordinate.
        coordinate: usize,
        /// Its value.
        value: f64,
        /// Lower bound.
        lower: f64,
        /// Upper bound.
        upper: f64,
    },
    /// `|goal − start| > v_max·T`: the goal cannot be reached within the horizon.
    #[error("goal of coordinate {coordinate} is unreachable: |goal − start| = {distance} > v_max·T = {v_max}·{horizon} = {reach} (velocity limit binds)")]
    GoalUnreachable {
        /// The coordinate.
        coordinate: usize,
        /// `|goal − start|`.
        distance: f64,
        /// The velocity limit.
        v_max: f64,
        /// Horizon `T = (L − 1)·Δt`.
        horizon: f64,
        /// `v_max·T`.
        reach: f64,
    },
    /// A half-space constraint placed on a fixed endpoint is violated by that endpoint.
    #[error("half-space {index} at fixed endpoint sample {sample} is violated by {amount}")]
    HalfSpaceAtEndpoint {
        /// Index of the half-space in the problem.
        index: usize,
        /// Its sample (0 or L − 1).
        sample: usize,
        /// By how much `n·q_l ≥ offset` fails.
        amount: f64,
    },
    /// The constraints cannot all hold; `binding` lists the families in the solver's
    /// infeasibility certificate (or the family of a violated constant row).
    #[error("infeasible{}: binding {}", coordinate.map(|c| format!(" for coordinate {c}")).unwrap_or_default(), list(binding))]
    Infeasible {
        /// The coordinate, when coordinates are solved apart.
        coordinate: Option<usize>,
        /// Limit families that take part in the infeasibility.
        binding: Vec<LimitKind>,
    },
    /// The QP solver stopped without a solution (iteration limit, numerical error, …).
    #[error("QP solver failed{}: status {status}", coordinate.map(|c| format!(" for coordinate {c}")).unwrap_or_default())]
    Solver {
        /// The coordinate, when coordinates are solved apart.
        coordinate: Option<usize>,
        /// clarabel's status, as text.
        status: String,
    },
}
