//! # xflowmp-motion
//!
//! The shared vocabulary of every xflowmp layer (design §2):
//!
//! * a **motion** is `x = [q, q̇, q̈]`, an `L × 3d` array stored *channels last*: row `l` of the
//!   horizon holds `q_l` (d numbers), then `q̇_l`, then `q̈_l`; flattened row-major it is a
//!   vector of width `L·3d` ([`MotionLayout`]);
//! * a **batch** of `B` motions is a `B × (L·3d)` [`faer::Mat<f32>`] ([`MotionBatch`]);
//! * a [`Task`] is `(q_start, q_goal[, class id])` in normalised units;
//! * the [`Normaliser`] maps physical positions into `[-1, 1]` and derivatives to normalised time
//!   `u = t/T`, so that `dq̃/du = q̃'` holds exactly;
//! * [`diff`] holds the finite-difference operators that metrics and consistency checks share.
//!
//! **Motion space.** A [`MotionSpace`] says which numbers a model produces per motion: the
//! grid motion itself (`Grid`, `L·3d` numbers), or the `K·d` control points of a clamped
//! uniform B-spline of degree `p ∈ {3, 4, 5}` on normalised time (`Spline`, [`SplineSpace`]).
//! A [`SplineBasis`] built for a horizon `L` holds the exact linear maps from coefficients to
//! the grid, `q = B0 c`, `q̇ = B1 c`, `q̈ = B2 c` (derivatives with respect to `u`, as in the
//! motion's channels), their transpose for pulling gradients back to coefficients, and the
//! least-squares fit of a grid motion with exact endpoints (`c_0 = q_start`,
//! `c_{K−1} = q_goal`, which clamped knots make `q(0)` and `q(1)`). See [`spline`].
//! A model of a spline space integrates states `[c, G1 c, G2 c]` on `K` points (the control
//! points and the curve's derivatives at the Greville abscissae); [`SplineCodec`] maps grid
//! motions to them and back ([`spline_state`]).
//!
//! This crate depends on nothing else of the workspace; every other layer depends on it.

#![warn(missing_docs)]
pub mod diff;
mod error;
mod layout;
mod normaliser;
mod scale;
pub mod spline;
pub mod spline_state;
mod task;

pub use error::MotionError;
pub use layout::{Channel, MotionBatch, MotionLayout};
pub use normaliser::Normaliser;
pub use scale::ChannelScale;
pub use spline::{MotionSpace, SplineBasis, SplineSpace};
pub use spline_state::SplineCodec;
pub use task::Task;

/// Everything a typical user of the motion vocabulary needs.
pub mod prelude {
    pub use crate::{
        Channel, ChannelScale, MotionBatch, MotionError, MotionLayout, MotionSpace, Normaliser,
        SplineBasis, SplineCodec, SplineSpace, Task,
    };
}
