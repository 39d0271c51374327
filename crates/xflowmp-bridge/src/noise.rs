//! Noise schedules `σ_s` of the bridges (design §3).

use crate::BridgeError;

/// The noise scale `σ_s ≥ 0` along flow time `s ∈ [0, 1]`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum NoiseSchedule {
    /// `σ_s = 0`: a deterministic interpolant (FM, and the OT-CFM and SI defaults).
    None,
    /// `σ_s = σ`, constant.
    Constant {
        /// The constant σ ≥ 0.
        sigma: f64,
    },
    /// Brownian bridge `σ_s = σ √(s(1−s))` (XFlowMP): pinned at both ends.
    BrownianBridge {
        /// The bridge's diffusion σ > 0.
        sigma: f64,
    },
}

impl NoiseSchedule {
    /// Checks σ ≥ 0 and finite.
    pub fn validate(&self) -> Result<(), BridgeError> {
        let sigma = match *self {
            NoiseSchedule::None => return Ok(()),
            NoiseSchedule::Constant { sigma } | NoiseSchedule::BrownianBridge { sigma } => sigma,
        };
        if !(sigma.is_finite() && sigma >= 0.0) {
            return Err(BridgeError::InvalidParameter {
                name: "σ",
                value: sigma,
                why: "must be finite and ≥ 0",
            });
        }
        Ok(())
    }

    /// `σ_s`.
    pub fn sigma(&self, s: f64) -> f64 {
        match *self {
            NoiseSchedule::None => 0.0,
            NoiseSchedule::Constant { sigma } => sigma,
            NoiseSchedule::BrownianBridge { sigma } => sigma * (s * (1.0 - s)).max(0.0).sqrt(),
        }
    }

    /// `dσ_s/ds`. For the Brownian bridge `σ (1 − 2s) / (2 √(s(1−s)))`, which diverges at the
    /// ends: callers clamp `s` into `[1e-5, 1 − 1e-5]` (see [`crate::S_CLAMP`]).
    pub fn sigma_dot(&self, s: f64) -> f64 {
        match *self {
            NoiseSchedule::None | NoiseSchedule::Constant { .. } => 0.0,
            NoiseSchedule::BrownianBridge { sigma } => {
                let r = (s * (1.0 - s)).max(f64::MIN_POSITIVE).sqrt();
                sigma * (1.0 - 2.0 * s) / (2.0 * r)
            }
        }
    }

    /// The ratio `σ̇_s/σ_s` that scales `x_s − μ_s` in the drift target: for the Brownian bridge
    /// `(1 − 2s) / (2 s (1 − s))`, the paper's α(s) (Eq. 9a); zero for the other schedules.
    pub fn alpha(&self, s: f64) -> f64 {
        match *self {
            NoiseSchedule::BrownianBridge { sigma } if sigma > 0.0 => {
                (1.0 - 2.0 * s) / (2.0 * (s * (1.0 - s)).max(f64::MIN_POSITIVE))
            }
            _ => 0.0,
        }
    }

    /// The diffusion `g` of the sampling SDE `dx = [v + ½ g² s_θ] ds + g dW` (design §3): `σ` for
    /// the Brownian bridge and the constant schedule, `0` for none.
    pub fn diffusion(&self) -> f64 {
        match *self {
            NoiseSchedule::None => 0.0,
            NoiseSchedule::Constant { sigma } | NoiseSchedule::BrownianBridge { sigma } => sigma,
        }
    }

    /// `true` when `σ_s > 0` somewhere inside `(0, 1)`.
    pub fn is_stochastic(&self) -> bool {
        self.diffusion() > 0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    #[test]
    fn brownian_bridge_hand_values() {
        let n = NoiseSchedule::BrownianBridge { sigma: 2.0 };
        assert_eq!(n.sigma(0.0), 0.0);
        assert_eq!(n.sigma(1.0), 0.0);
        assert_relative_eq!(n.sigma(0.5), 1.0);
        assert_relative_eq!(n.sigma_dot(0.5), 0.0);
        // s = 0.25: s(1−s) = 3/16, α = 0.5 / (2·3/16) = 4/3.
        assert_relative_eq!(n.alpha(0.25), 4.0 / 3.0, epsilon = 1e-12);
        assert_eq!(n.diffusion(), 2.0);
    }

    #[test]
    fn negative_sigma_is_an_error() {
        assert!(NoiseSchedule::Constant { sigma: -1.0 }.validate().is_err());
        assert!(NoiseSchedule::BrownianBridge { sigma: f64::NAN }
            .validate()
            .is_err());
    }

    proptest! {
        #[test]
        fn alpha_is_sigma_dot_over_sigma(s in 0.01f64..0.99, sigma in 0.1f64..3.0) {
            let n = NoiseSchedule::BrownianBridge { sigma };
            let h = 1e-6;
            let fd = (n.sigma(s + h) - n.sigma(s - h)) / (2.0 * h);
            prop_assert!((fd - n.sigma_dot(s)).abs() < 1e-5 * (1.0 + fd.abs()));
            prop_assert!((n.alpha(s) - n.sigma_dot(s) / n.sigma(s)).abs() < 1e-9 * (1.0 + n.alpha(s).abs()));
        }
    }
}
