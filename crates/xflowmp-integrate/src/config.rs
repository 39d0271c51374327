//! One serialisable choice of solver and one entry point, so a planner can pick the solver from
//! a config file.

use crate::fixed::{solve_fixed, FixedMethod};
use crate::sde::{solve_euler_maruyama, solve_stochastic_heun, AdaptiveSdeSettings};
use crate::tsit45::{solve_tsit45, Tsit45Settings};
use crate::{BrownianPath, Diffusion, IntegrateError, Real, RunOptions, Solution, VectorField};

/// A solver and its settings. Serialised with a `solver` tag, e.g.
/// `{"solver": "rk4", "steps": 10}` or `{"solver": "tsit45", "rtol": 1e-4, "atol": 1e-4,
/// "max_steps": 1000}`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "solver", rename_all = "snake_case", deny_unknown_fields)]
pub enum SolverConfig {
    /// Forward Euler, `steps` equal steps (ODE; the paper's Algorithm 1).
    Euler {
        /// Number of steps `N ≥ 1`.
        steps: usize,
    },
    /// Heun, `steps` equal steps (ODE).
    Heun {
        /// Number of steps `N ≥ 1`.
        steps: usize,
    },
    /// Classical RK4, `steps` equal steps (ODE; FlowMP's choice).
    Rk4 {
        /// Number of steps `N ≥ 1`.
        steps: usize,
    },
    /// Adaptive Tsit45 through diffsol (ODE).
    Tsit45(Tsit45Settings),
    /// Euler–Maruyama, `steps` equal steps (SDE).
    EulerMaruyama {
        /// Number of steps `N ≥ 1`.
        steps: usize,
    },
    /// Adaptive stochastic Heun with step doubling (SDE, additive noise).
    StochasticHeun(AdaptiveSdeSettings),
}

impl SolverConfig {
    /// `true` for the SDE solvers (they need a diffusion and a seed).
    pub fn is_stochastic(&self) -> bool {
        matches!(self, Self::EulerMaruyama { .. } | Self::StochasticHeun(_))
    }

    /// The solver's name as written in configs.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Euler { .. } => "euler",
            Self::Heun { .. } => "heun",
            Self::Rk4 { .. } => "rk4",
            Self::Tsit45(_) => "tsit45",
            Self::EulerMaruyama { .. } => "euler_maruyama",
            Self::StochasticHeun(_) => "stochastic_heun",
        }
    }
}

impl Default for SolverConfig {
    /// RK4 with 10 steps (40 field calls).
    fn default() -> Self {
        Self::Rk4 { steps: 10 }
    }
}

/// Integrates from `x0` at `s_range.0` to `s_range.1` with the configured solver.
///
/// ODE solvers integrate `dx/ds = f(s, x)` and require `diffusion = None`; SDE solvers integrate
/// the Itô SDE `dx = f ds + g ⊙ dW` and require a diffusion, with the Wiener process drawn from
/// `ChaCha8(seed)` (same seed, same result, bit for bit). The seed is unused by ODE solvers.
pub fn integrate<T, F>(
    config: &SolverConfig,
    field: &mut F,
    diffusion: Option<&mut dyn Diffusion<T>>,
    x0: &[T],
    s_range: (f64, f64),
    seed: u64,
    opts: RunOptions<'_, T>,
) -> Result<Solution<T>, IntegrateError>
where
    T: Real,
    F: VectorField<T> + ?Sized,
{
    let solver = config.name();
    if config.is_stochastic() {
        let Some(g) = diffusion else {
            return Err(IntegrateError::MissingDiffusion { solver });
        };
        let mut path = BrownianPath::new(x0.len(), s_range.0, seed);
        match config {
            SolverConfig::EulerMaruyama { steps } => {
                solve_euler_maruyama(*steps, field, g, x0, s_range, &mut path, opts)
            }
            SolverConfig::StochasticHeun(set) => {
                solve_stochastic_heun(set, field, g, x0, s_range, &mut path, opts)
            }
            _ => unreachable!("is_stochastic covers exactly the SDE variants"),
        }
    } else {
        if diffusion.is_some() {
            return Err(IntegrateError::UnusedDiffusion { solver });
        }
        match config {
            SolverConfig::Euler { steps } => {
                solve_fixed(FixedMethod::Euler, *steps, field, x0, s_range, opts)
            }
            SolverConfig::Heun { steps } => {
                solve_fixed(FixedMethod::Heun, *steps, field, x0, s_range, opts)
            }
            SolverConfig::Rk4 { steps } => {
                solve_fixed(FixedMethod::Rk4, *steps, field, x0, s_range, opts)
            }
            SolverConfig::Tsit45(set) => solve_tsit45(set, field, x0, s_range, opts),
            _ => unreachable!("is_stochastic covers exactly the SDE variants"),
        }
    }
}
