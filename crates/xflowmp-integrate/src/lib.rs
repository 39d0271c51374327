//! # xflowmp-integrate
//!
//! The solvers that carry noise to motions along a learned field (design §3, §6). They know nothing
//! of networks: they integrate a batched [`VectorField`] `f(s, x) = dx/ds` over flow time
//! `s ∈ [s0, s1]` (noise at 0, data at 1), and for SDEs a [`Diffusion`] `g`, over one flat state
//! holding the whole batch (`B × L·3d` numbers for a motion batch).
//!
//! * Probability-flow ODE `dx/ds = v_θ(x, s | 𝒯)`: fixed-step [`FixedMethod::Euler`] (the
//!   paper's Algorithm 1), [`FixedMethod::Heun`], [`FixedMethod::Rk4`] (FlowMP's), and adaptive
//!   Tsit45 through diffsol ([`solve_tsit45`]).
//! * Sampling SDE `dx = [v_θ + ½σ² s_θ] ds + σ dW`: Euler–Maruyama ([`solve_euler_maruyama`])
//!   and an adaptive stochastic Heun with step doubling ([`solve_stochastic_heun`]) driven by a
//!   [`BrownianPath`] that keeps rejected steps consistent (Brownian bridge).
//! * Every solver returns the final state and [`SolveStats`] (field calls, accepted and rejected
//!   steps), optional [`Snapshot`]s at requested `s`, and takes an optional [`StepHook`] applied
//!   after every step (inpainting of start and goal), off by default ([`RunOptions`]).
//! * [`SolverConfig`] (serde) names a solver and its settings; [`integrate`] runs it. The
//!   fixed-step solvers take equal steps or a [`TimeGrid`] that shrinks them towards `s1`.
//!
//! Bad arguments (zero steps, reversed range, NaN state, bad tolerances) and failing or
//! non-finite fields give an [`IntegrateError`]; step caps bound every loop.
//!
//! Note for XFlowMP: its drift has `σ̇/σ = (1−2s)/(2s(1−s))`, singular at `s ∈ {0, 1}`, and
//! every solver here evaluates `f` at both ends of the range: pass a range clamped away from the
//! ends (e.g. `(1e-5, 1 − 1e-5)`) or clamp `s` in the field.

#![warn(missing_docs)]

mod brownian;
mod common;
mod config;
mod error;
mod field;
mod fixed;
mod grid;
mod real;
mod sde;
mod solution;
mod tsit45;

pub use brownian::BrownianPath;

/// Most steps a fixed-step solver takes, and the largest step cap an adaptive solver accepts
/// (a planner takes tens; 10⁶ field calls of the default network are hours).
pub const MAX_STEPS: usize = 1_000_000;
pub use config::{integrate, SolverConfig};
pub use error::IntegrateError;
pub use field::{Diffusion, FieldError, ScalarDiffusion, StepHook, VectorField};
pub use fixed::{solve_fixed, FixedMethod};
pub use grid::TimeGrid;
pub use real::{all_finite, Real};
pub use sde::{solve_euler_maruyama, solve_stochastic_heun, AdaptiveSdeSettings};
pub use solution::{RunOptions, Snapshot, Solution, SolveStats};
pub use tsit45::{solve_tsit45, Tsit45Settings};

/// Everything a typical caller needs.
pub mod prelude {
    pub use crate::{
        integrate, AdaptiveSdeSettings, BrownianPath, Diffusion, FieldError, FixedMethod,
        IntegrateError, Real, RunOptions, ScalarDiffusion, Snapshot, Solution, SolveStats,
        SolverConfig, StepHook, TimeGrid, Tsit45Settings, VectorField,
    };
}
