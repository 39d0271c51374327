//! # xflowmp-limits
//!
//! The post-hoc dynamic-limit step of xflowmp (SPEC §7), and the general smoothing QP the
//! expert planner reuses.
//!
//! * [`Limits`]: per-coordinate position bounds, `v_max`, `a_max`, optional `j_max`, with
//!   [`Limits::normalised`] the one conversion from physical to normalised units (SPEC §2).
//! * [`SmoothingProblem`]: `min Σ‖Δ²q‖² + w‖q − q_ref‖²` with fixed endpoints, optional limits
//!   and linear half-spaces `n·q_l ≥ β` that couple coordinates (linearised obstacles). A
//!   collision-aware smoother is a short sequence of these solves (SQP): linearise the
//!   obstacles at the current iterate, solve, repeat until collision free.
//!
//! All QPs are sparse and solved with [clarabel](https://docs.rs/clarabel) (interior point).
//! The endpoints are eliminated from the variables, so they hold exactly; each two-sided bound
//! `|a·q| ≤ b` becomes two nonnegative-cone rows, as clarabel has no box cone.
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
//! };
//! let q = problem.solve()?; // L·d positions, sample-major
//! assert_eq!(&q[..2], &[-0.8, 0.0]); // endpoints are exact
//! for h in &halfspaces {
//!     let p = &q[2 * h.sample..2 * h.sample + 2];
//!     assert!(h.normal[0] * p[0] + h.normal[1] * p[1] >= h.offset - 1e-7);
//! }
//! # Ok::<(), LimitsError>(())
//! ```

mod constraints;
mod error;
mod limits;
pub mod operators;
mod qp;
mod smoothing;

pub use error::{LimitKind, LimitsError};
pub use limits::Limits;
pub use operators::DiffOperator;
pub use qp::SolveStatus;
pub use smoothing::{Endpoints, HalfSpace, SmoothingProblem, SmoothingSolution};

/// Everything a typical user of the limits layer needs.
pub mod prelude {
    pub use crate::{
        DiffOperator, Endpoints, HalfSpace, LimitKind, Limits, LimitsError, SmoothingProblem,
        SmoothingSolution, SolveStatus,
    };
}
