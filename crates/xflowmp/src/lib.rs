//! # xflowmp
//!
//! The XFlowMP planner: a learned motion field (and, for XFlowMP, a score network) integrated
//! from Gaussian noise to whole motions `[q, q̇, q̈]` for a task `(start, goal[, class])`, then
//! made to hit the task exactly and respect the robot's limits by the dynamic-limit projection,
//! checked against the environment, and repaired where a sample still collides: an SQP that
//! keeps the sample's shape (it smooths the deviation from it), else RRT detours with extra
//! clearance smoothed by SQP. [`Plan`] keeps the motions at each stage (`raw`, `projected`,
//! `motions`).
//!
//! ```text
//! noise x0 ~ N(0, I) ──integrate v_θ (ODE) or v_θ + ½g²s_θ (SDE), guided or not──► x1
//!   ──endpoints──► raw ──projection (clarabel QP)──► projected ──checks──► repair (SQP) ──► Plan
//! ```
//!
//! Guided sampling ([`Guidance`], off by default) bends the drift, late in the flow, towards
//! motions whose predicted end point keeps clear of the environment's obstacles: the
//! environment's clearance push ([`Environment::guidance_push`]) moves the predicted end point,
//! and the mean path's affine map turns that move into a drift. [`GuidedDrift`] gives the same
//! drift change to training (`xflowmp_nets::DriftGuide`), which pulls the field towards it.
//!
//! A model may learn in a spline space (`xflowmp_motion::MotionSpace::Spline`): it integrates
//! the states of `K` control points, which the planner decodes to grid motions right after
//! integration, so everything after (projection, checks, repair, the plan) sees grid motions.
//! [`denoising_errors`] measures how well a field denoises its training experts against the
//! Bayes-optimal floor.
//!
//! Everything the planner needs comes from the self-describing weights file
//! ([`Planner::load`]); the environment ([`Environment`]) and the physical limits are the
//! caller's. An environment is judged directly by the evaluation layer: its motion-level checks
//! are `xflowmp_eval::SampleChecker`, a supertrait of [`Environment`]. Checkers, the repair and
//! the clearance cost are `xflowmp-world`'s. Every sample drawn is reported, failures included.

#![warn(missing_docs)]
mod denoising;
mod environment;
mod error;
mod guidance;
mod guided_drift;
mod planner;
mod settings;

pub use denoising::{denoising_errors, DenoisingError};
pub use environment::{CheckerEnvironment, Environment, RepairRoute, REPAIR_CLEARANCE_BUFFER};
pub use error::{PlanError, RepairError, SettingsError};
pub use guidance::{Guidance, MAX_GUIDANCE_ITERATIONS};
pub use guided_drift::GuidedDrift;
pub use planner::{
    recorded_limits, recorded_settings, Plan, PlanTiming, Planner, ProgressFn, LIMITS_INFO_KEY,
    SAMPLER_INFO_KEY,
};
pub use settings::{DriftForm, ProjectionSpace, SamplerSettings};

/// The types most users need.
pub mod prelude {
    pub use crate::{
        CheckerEnvironment, DriftForm, Environment, Guidance, Plan, PlanError, Planner,
        ProjectionSpace, RepairError, SamplerSettings, SettingsError,
    };
    pub use xflowmp_eval::SampleChecker;
    pub use xflowmp_motion::Task;
}
