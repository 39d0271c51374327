//! # xflowmp-eval
//!
//! The metrics of design §9, computed in the normalised units of design §2 (positions in `[-1, 1]`,
//! time `u ∈ [0, 1]`): every report built on these must say so.
//!
//! * [`mmd`]: maximum mean discrepancy (paper Eq. 14, biased estimator) with a Gaussian kernel
//!   mixture over the flattened position channel;
//! * [`jerkiness`] (Eq. 15) and [`energy`] (Eq. 16), from finite differences of the positions;
//! * [`judge_sample`] / [`TaskVerdict`]: per-sample success (collision free, inside limits,
//!   ends within a tolerance of the goal) and per-task feasibility (at least one success);
//! * [`consistency_error`]: how far the generated `q̇` channel is from the finite differences
//!   of `q`;
//! * [`Stats`]: mean, standard deviation, median and range of a set of numbers (timings);
//! * [`paired_t`], [`critical_t`], [`welch_t`], [`pearson`]: the tests and correlation the
//!   reports compare methods, samplers and runs with.
//!
//! Nothing here knows how a motion was made: it judges motions, and takes the environment
//! through the [`SampleChecker`] trait.

#![warn(missing_docs)]
mod error;
mod feasibility;
mod metrics;
mod stats;

pub use error::EvalError;
pub use feasibility::{judge_sample, SampleChecker, SampleVerdict, TaskVerdict, GOAL_TOLERANCE};
pub use metrics::{
    consistency_error, energy, jerkiness, mmd, mmd_terms, positions, MmdTerms, MMD_BANDWIDTHS,
};
pub use stats::{critical_t, paired_t, pearson, welch_t, Stats, Welch};

/// The types most users need.
pub mod prelude {
    pub use crate::{
        consistency_error, energy, jerkiness, judge_sample, mmd, EvalError, SampleChecker,
        SampleVerdict, Stats, TaskVerdict,
    };
}
