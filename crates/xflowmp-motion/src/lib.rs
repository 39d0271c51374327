//! # xflowmp-motion
//!
//! The shared vocabulary of every xflowmp layer (SPEC §2):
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
//! This crate depends on nothing else of the workspace; every other layer depends on it.

#![warn(missing_docs)]
pub mod diff;
mod error;
mod layout;
mod normaliser;
mod scale;
mod task;

pub use error::MotionError;
pub use layout::{Channel, MotionBatch, MotionLayout};
pub use normaliser::Normaliser;
pub use scale::ChannelScale;
pub use task::Task;

/// Everything a typical user of the motion vocabulary needs.
pub mod prelude {
    pub use crate::{
        Channel, ChannelScale, MotionBatch, MotionError, MotionLayout, Normaliser, Task,
    };
}
