//! Where a fixed-step solver puts its steps in flow time.

use crate::IntegrateError;

/// The flow times `s_0 < s_1 < … < s_N` of a fixed-step solve over `[s0, s1]`.
///
/// Serialised with a `kind` tag: `{"kind": "uniform"}` or `{"kind": "power", "rho": 3.0}`.
/// Adaptive solvers choose their own steps and reject any grid but [`TimeGrid::Uniform`].
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum TimeGrid {
    /// Equal steps, `s_i = s0 + (s1 − s0)·i/N`.
    #[default]
    Uniform,
    /// `s_i = s0 + (s1 − s0)·(1 − (1 − i/N)^ρ)`: for `ρ > 1` the steps shrink towards `s1`
    /// (the last is `(s1 − s0)/N^ρ`), where a path whose noise weight falls faster than
    /// linearly near the data end (XFlowMP's order-k interpolant, `1 − s^k`) is stiffest.
    /// `ρ = 1` is [`TimeGrid::Uniform`]. `ρ < 1` is refused: its last step, `N^−ρ`, is longer
    /// than `1/N` and would cost the solver its order.
    Power {
        /// The exponent `ρ ≥ 1`.
        rho: f64,
    },
}

impl TimeGrid {
    /// Rejects a non-finite `ρ` or one below 1.
    pub fn validate(&self) -> Result<(), IntegrateError> {
        match *self {
            TimeGrid::Uniform => Ok(()),
            TimeGrid::Power { rho } if rho.is_finite() && rho >= 1.0 => Ok(()),
            TimeGrid::Power { rho } => Err(IntegrateError::InvalidSetting {
                name: "time grid ρ",
                value: rho,
                why: "must be finite and at least 1",
            }),
        }
    }

    /// Grid point `i` of `n` steps over `[s0, s1]`; point 0 is exactly `s0` and point `n`
    /// exactly `s1`.
    pub fn point(&self, s0: f64, s1: f64, i: usize, n: usize) -> f64 {
        if i == 0 {
            return s0;
        }
        if i >= n {
            return s1;
        }
        let tau = i as f64 / n as f64;
        let frac = match *self {
            TimeGrid::Uniform => tau,
            TimeGrid::Power { rho } => 1.0 - (1.0 - tau).powf(rho),
        };
        s0 + (s1 - s0) * frac
    }
}
