//! # xflowmp-limits
//!
//! The post-hoc dynamic-limit step of xflowmp (design §7), and the general smoothing QP the
//! expert planner reuses.
//!
//! * [`Limits`]: per-coordinate position bounds, `v_max`, `a_max`, optional `j_max`, with
//!   [`Limits::normalised`] the one conversion from physical to normalised units (design §2).
//! * [`Projector`]: the post-hoc projection of generated motions (normalised units, step
//!   `Δu`): `q = argmin ‖q − q̂‖²` subject to `q_0 = start`, `q_{L−1} = goal`, the position
//!   bounds and `|D₁q| ≤ v_max`, `|D₂q| ≤ a_max` (optionally `|D₃q| ≤ j_max`), each coordinate a
//!   separate QP solved in parallel; `q̇, q̈` of the result are recomputed with
//!   [`xflowmp_motion::diff`]. [`Projector::project`] works on one flat motion,
//!   [`Projector::project_batch`] on a [`MotionBatch`](xflowmp_motion::MotionBatch), and each
//!   returns a [`ProjectionReport`] (status, iterations, [`Violations`] before and after,
//!   distance moved).
//! * [`StateTracking`]: the projection's optional derivative terms,
//!   `J(q) = ‖q − q̂‖² + w_v‖D₁q − q̂'‖² + w_a‖D₂q − q̂''‖²` with the generated velocity and
//!   acceleration channels as targets ([`Projector::with_tracking`],
//!   [`Projector::project_state`]): the consistent motion closest to the whole generated
//!   state, not just to its positions.
//! * [`SmoothingProblem`]: `min Σ‖Δ²q‖² + w‖q − q_ref‖²` (or `Σ‖Δ²(q − q_ref)‖²`, [`Smoothness`]) with fixed endpoints, optional limits
//!   and linear half-spaces `n·q_l ≥ β` that couple coordinates (linearised obstacles). A
//!   collision-aware smoother is a short sequence of these solves (SQP): linearise the
//!   obstacles at the current iterate, solve, repeat until collision free.
//!
//! All QPs are sparse and solved with [clarabel](https://docs.rs/clarabel) (interior point).
//! The endpoints are eliminated from the variables, so they hold exactly; each two-sided bound
//! `|a·q| ≤ b` becomes two nonnegative-cone rows, as clarabel has no box cone.
//!
//! Infeasible problems are typed errors that say which limit binds: an endpoint outside the
//! bounds, `|goal − start| > v_max·T` ([`LimitsError::GoalUnreachable`], checked before any
//! solve), or clarabel's infeasibility certificate mapped to limit families
//! ([`LimitsError::Infeasible`]). NaN input is an error; nothing panics on user input.
//!
//! ## Example: projecting a generated motion
//!
//! ```
//! use xflowmp_limits::prelude::*;
//! use xflowmp_motion::{diff, Channel, MotionLayout, Normaliser, Task};
//!
//! // A planar robot in a 2 m × 2 m workspace, motions of L = 64 samples over T = 4 s.
//! let layout = MotionLayout::new(64, 2)?;
//! let normaliser = Normaliser::from_bounds(&[-1.0, -1.0], &[1.0, 1.0], 4.0)?;
//! let physical = Limits::uniform(2, -1.0, 1.0, 0.8, 2.0)?; // m, m/s, m/s²
//! let projector = Projector::from_physical(layout, &physical, &normaliser)?;
//!
//! // A "generated" motion: a wobbly line that misses its endpoints slightly.
//! let mut motion = vec![0.0f32; layout.width()];
//! for l in 0..64 {
//!     let u = l as f32 / 63.0;
//!     motion[layout.index(l, Channel::Position, 0)] = -0.5 + u + 0.05 * (40.0 * u).sin();
//!     motion[layout.index(l, Channel::Position, 1)] = 0.02;
//! }
//! diff::fill_derivatives(&layout, &mut motion)?;
//! let task = Task::new(vec![-0.5, 0.0], vec![0.5, 0.0])?;
//! let (projected, report) = projector.project(&motion, &task)?;
//! assert!(report.before.max() > 0.0);
//! assert_eq!(report.after.max(), 0.0);
//! assert_eq!(projected[layout.index(0, Channel::Position, 0)], -0.5);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! ## Example: one SQP step around an obstacle
//!
//! ```
//! use xflowmp_limits::prelude::*;
//!
//! // A 2-D point robot, L = 32 samples over 1 s, from (−0.8, 0) to (0.8, 0), with a circular
//! // obstacle of radius 0.3 at the origin. The reference is the straight line (in collision).
//! let (len, dof) = (32, 2);
//! let dt = 1.0 / (len as f64 - 1.0);
//! let q_ref: Vec<f64> = (0..len)
//!     .flat_map(|l| [-0.8 + 1.6 * l as f64 / (len as f64 - 1.0), 0.0])
//!     .collect();
//! // Linearise the distance to the obstacle at a nudged reference (q̄_y = 0.01): normal
//! // n = q̄/|q̄|, and n·q ≥ 0.3 + margin keeps the sample outside.
//! let halfspaces: Vec<HalfSpace> = (1..len - 1)
//!     .filter_map(|l| {
//!         let (x, y) = (q_ref[2 * l], 0.01);
//!         let r = (x * x + y * y).sqrt();
//!         (r < 0.35).then(|| HalfSpace { sample: l, normal: vec![x / r, y / r], offset: 0.32 })
//!     })
//!     .collect();
//! let problem = SmoothingProblem {
//!     len,
//!     dof,
//!     dt,
//!     q_ref: q_ref.clone(),
//!     weight: 1e-2,
//!     endpoints: Endpoints { start: vec![-0.8, 0.0], goal: vec![0.8, 0.0] },
//!     limits: Some(Limits::uniform(dof, -1.0, 1.0, 5.0, 100.0)?),
//!     halfspaces: halfspaces.clone(),
//!     smoothness: Smoothness::Absolute,
//!     forward_velocity: false,
//! };
//! let q = problem.solve()?; // L·d positions, sample-major
//! assert_eq!(&q[..2], &[-0.8, 0.0]); // endpoints are exact
//! for h in &halfspaces {
//!     let p = &q[2 * h.sample..2 * h.sample + 2];
//!     assert!(h.normal[0] * p[0] + h.normal[1] * p[1] >= h.offset - 1e-7);
//! }
//! # Ok::<(), LimitsError>(())
//! ```

#![warn(missing_docs)]
mod band;
mod constraints;
mod error;
mod limits;
mod objective;
pub mod operators;
mod project;
mod qp;
mod smoothing;
mod violation;

pub use error::{LimitKind, LimitsError};

/// Largest horizon `L` a projection or smoothing problem accepts (LASA, the longest motions of
/// the project, has 1000 samples).
pub const MAX_LEN: usize = 1 << 20;
/// Largest number of coordinates `d` a projection or smoothing problem accepts.
pub const MAX_DOF: usize = 1 << 12;
/// Largest number of variables `L·d` a projection or smoothing problem accepts.
pub const MAX_VARIABLES: usize = 1 << 24;

/// Refuses a layout beyond [`MAX_LEN`], [`MAX_DOF`] or [`MAX_VARIABLES`] with
/// [`LimitsError::TooLarge`], before anything is allocated.
pub fn check_size(len: usize, dof: usize) -> Result<(), LimitsError> {
    let too = |what, value, max| Err(LimitsError::TooLarge { what, value, max });
    if len > MAX_LEN {
        return too("horizon L", len, MAX_LEN);
    }
    if dof > MAX_DOF {
        return too("coordinates d", dof, MAX_DOF);
    }
    match len.checked_mul(dof) {
        Some(n) if n <= MAX_VARIABLES => Ok(()),
        n => too("variables L·d", n.unwrap_or(usize::MAX), MAX_VARIABLES),
    }
}
pub use limits::Limits;
pub use operators::DiffOperator;
pub use project::{BatchProjection, ProjectionReport, Projector, StateTracking};
pub use qp::SolveStatus;
pub use smoothing::{Endpoints, HalfSpace, SmoothingProblem, SmoothingSolution, Smoothness};
pub use violation::Violations;

/// Everything a typical user of the limits layer needs.
pub mod prelude {
    pub use crate::{
        BatchProjection, DiffOperator, Endpoints, HalfSpace, LimitKind, Limits, LimitsError,
        ProjectionReport, Projector, SmoothingProblem, SmoothingSolution, Smoothness, SolveStatus,
        StateTracking, Violations,
    };
}
