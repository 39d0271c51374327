//! What every solver returns, and the options every solver accepts.

use crate::{Real, StepHook, TimeGrid};

/// Counters of one solve.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct SolveStats {
    /// Calls of the vector field `f` (the dominant cost when `f` is a network).
    pub field_evals: usize,
    /// Calls of the diffusion `g` (SDE solvers only).
    pub diffusion_evals: usize,
    /// Steps that advanced the state.
    pub accepted_steps: usize,
    /// Step attempts discarded by error control (adaptive solvers only).
    pub rejected_steps: usize,
    /// Calls of the step hook.
    pub hook_calls: usize,
}

/// The state at one requested flow time.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot<T> {
    /// Flow time `s`.
    pub s: f64,
    /// The state at `s`.
    pub state: Vec<T>,
}

/// The result of a solve: the state at `s1`, the counters, and the requested snapshots in
/// ascending `s`.
#[derive(Debug, Clone)]
pub struct Solution<T> {
    /// The state at the end of the range.
    pub state: Vec<T>,
    /// Counters.
    pub stats: SolveStats,
    /// Snapshots at the requested times, ascending.
    pub snapshots: Vec<Snapshot<T>>,
}

/// Optional extras of a solve. The default records nothing and imposes no constraint.
///
/// Snapshots: fixed-step ODE and SDE solvers interpolate linearly between the two steps around a
/// requested time (exact when it is a grid point: choose the step count accordingly); Tsit45
/// uses diffsol's dense output (4th order) and then the hook; the adaptive SDE solver stops
/// exactly at every requested time (its Brownian path stays the same, see [`crate::BrownianPath`]).
pub struct RunOptions<'a, T: Real> {
    /// Flow times in `[s0, s1]` at which to keep a copy of the state (any order; duplicates kept).
    pub snapshots_at: &'a [f64],
    /// A constraint applied after every accepted step; `None` (the default) applies none.
    pub hook: Option<&'a mut dyn StepHook<T>>,
    /// Where the fixed-step solvers (ODE and Euler–Maruyama) put their steps; the adaptive
    /// ones reject anything but the default [`TimeGrid::Uniform`].
    pub time_grid: TimeGrid,
}

impl<T: Real> Default for RunOptions<'_, T> {
    fn default() -> Self {
        Self {
            snapshots_at: &[],
            hook: None,
            time_grid: TimeGrid::Uniform,
        }
    }
}

impl<T: Real> std::fmt::Debug for RunOptions<'_, T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RunOptions")
            .field("snapshots_at", &self.snapshots_at)
            .field("hook", &self.hook.is_some())
            .field("time_grid", &self.time_grid)
            .finish()
    }
}
