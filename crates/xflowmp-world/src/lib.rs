//! # xflowmp-world
//!
//! The planning-time world: what a planner needs to know about a robot among obstacles, and
//! what it does with a motion there (check, guide, repair). Both the expert planner that makes
//! the data sets (`xflowmp-data`) and the learned planner (`xflowmp`) build on it.
//!
//! * One collision-checking trait ([`CollisionChecker`]): dimension, box bounds, margin `δ`,
//!   clearance `φ(q)` and its gradient; the trajectory check of design §8 and the endpoint check
//!   over any checker ([`checker`]).
//! * **RobotPointMass**: the three 2-D environments ([`EnvKind`], [`Env2D`]) with exact signed
//!   distances ([`Obstacle`]).
//! * **Kinova Gen3 shelf**: the arm's 7-D joint space behind [`ShelfChecker`], through
//!   `xflowmp-kinova`.
//! * Seeded RRT-Connect with greedy and random shortcutting ([`rrt`]), and the minimum-jerk
//!   time parametrisation of a route ([`timing`]).
//! * A differentiable clearance cost over a trajectory and the push that clears it ([`cost`]):
//!   what the planner's cost-guided sampling asks of a world.
//! * SQP smoothing through `xflowmp-limits` ([`sqp`]: the experts' minimum-acceleration
//!   smoother, the repair that smooths the deviation from a motion, both optionally within
//!   velocity limits) and the repair of a motion through an obstacle by RRT detours smoothed
//!   by SQP ([`repair`]), with their settings ([`RepairConfig`]).
//!
//! Errors are typed ([`WorldError`]); nothing here panics on bad input.

#![warn(missing_docs)]

pub mod checker;
mod config;
pub mod cost;
mod env2d;
mod error;
mod geometry;
pub mod repair;
pub mod rrt;
mod shelf;
pub mod sqp;
pub mod timing;

pub use checker::CollisionChecker;
pub use config::RepairConfig;
pub use env2d::{Env2D, EnvKind, BOX_SIDE, CIRCLE_RADIUS, MARGIN};
pub use error::WorldError;
pub use geometry::Obstacle;
pub use rrt::RrtConfig;
pub use shelf::ShelfChecker;

/// Everything a typical user of the world layer needs.
pub mod prelude {
    pub use crate::checker::{check_endpoint, first_collision, trajectory_is_free};
    pub use crate::repair::repair_by_detour;
    pub use crate::sqp::{repair_sqp, smooth_sqp};
    pub use crate::{
        CollisionChecker, Env2D, EnvKind, Obstacle, RepairConfig, RrtConfig, ShelfChecker,
        WorldError,
    };
}
