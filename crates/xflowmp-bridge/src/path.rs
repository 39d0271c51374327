//! Mean paths `μ_s(x0, x1)` with `μ_0 = x0`, `μ_1 = x1` (design §3).
//!
//! Every path here is linear in its inputs, so it is described, per channel, by four
//! coefficients: `μ = a(s)·x0 + b(s)·x1 + e(s)·x0_q̇ + f(s)·x0_q̈`, where the last two read the
//! velocity and acceleration channels of `x0` at the same sample and coordinate (only the
//! XFlowMP interpolant's position channel uses them). Derivatives `μ̇_s` use the derivative
//! coefficients, so drift targets are exact, not finite differences.

use xflowmp_motion::{Channel, MotionLayout};

use crate::{BridgeError, Real};

/// `σ_min` of flow matching (Lipman et al. 2022), the default of design §3.
pub const FM_SIGMA_MIN: f64 = 1e-4;

/// A mean path between noise `x0` (at `s = 0`) and data `x1` (at `s = 1`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum MeanPath {
    /// `μ_s = (1 − s) x0 + s x1`.
    Linear,
    /// Flow matching's `μ_s = (1 − (1 − σ_min) s) x0 + s x1`.
    FlowMatching {
        /// `σ_min`, default [`FM_SIGMA_MIN`].
        sigma_min: f64,
    },
    /// The trigonometric interpolant `μ_s = cos(πs/2) x0 + sin(πs/2) x1`.
    Trigonometric,
    /// XFlowMP's order-k motion interpolant (paper Eq. 13) on the position channel, with the
    /// noise parts `ε_q, ε_q̇, ε_q̈` read from x0; the velocity and acceleration channels are
    /// linear:
    ///
    /// * k = 1: `μ_q = (1−s) ε_q + s q1`
    /// * k = 2: `μ_q = (1−s²) ε_q + (s−s²) ε_q̇ + s² q1`
    /// * k = 3: `μ_q = (1−s³) ε_q + (s−s³) ε_q̇ + ½(s²−s³) ε_q̈ + s³ q1`
    Motion {
        /// The order k ∈ {1, 2, 3}.
        order: u8,
    },
}

/// The coefficients of one channel of a linear path: `μ = x0·a + x1·b + x0_q̇·e + x0_q̈·f`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PathCoefficients {
    /// Weight `a` of x0 (same channel).
    pub x0: f64,
    /// Weight `b` of x1 (same channel).
    pub x1: f64,
    /// Weight `e` of x0's velocity channel (same sample and coordinate).
    pub x0_vel: f64,
    /// Weight `f` of x0's acceleration channel.
    pub x0_acc: f64,
}

impl PathCoefficients {
    fn linear(a: f64, b: f64) -> Self {
        Self {
            x0: a,
            x1: b,
            ..Self::default()
        }
    }
}

impl MeanPath {
    /// Checks the path's parameters (k ∈ {1,2,3}, 0 ≤ σ_min < 1).
    pub fn validate(&self) -> Result<(), BridgeError> {
        match *self {
            MeanPath::Motion { order } if !(1..=3).contains(&order) => {
                Err(BridgeError::InvalidParameter {
                    name: "k",
                    value: order as f64,
                    why: "the motion interpolant's order must be 1, 2 or 3",
                })
            }
            MeanPath::FlowMatching { sigma_min } if !(0.0..1.0).contains(&sigma_min) => {
                Err(BridgeError::InvalidParameter {
                    name: "σ_min",
                    value: sigma_min,
                    why: "must lie in [0, 1)",
                })
            }
            _ => Ok(()),
        }
    }

    /// Coefficients of `μ_s` for `channel`.
    pub fn coefficients(&self, s: f64, channel: Channel) -> PathCoefficients {
        match *self {
            MeanPath::Linear => PathCoefficients::linear(1.0 - s, s),
            MeanPath::FlowMatching { sigma_min } => {
                PathCoefficients::linear(1.0 - (1.0 - sigma_min) * s, s)
            }
            MeanPath::Trigonometric => {
                let th = 0.5 * std::f64::consts::PI * s;
                PathCoefficients::linear(th.cos(), th.sin())
            }
            MeanPath::Motion { order } => match channel {
                Channel::Position => {
                    let (s2, s3) = (s * s, s * s * s);
                    match order {
                        1 => PathCoefficients::linear(1.0 - s, s),
                        2 => PathCoefficients {
                            x0: 1.0 - s2,
                            x1: s2,
                            x0_vel: s - s2,
                            x0_acc: 0.0,
                        },
                        _ => PathCoefficients {
                            x0: 1.0 - s3,
                            x1: s3,
                            x0_vel: s - s3,
                            x0_acc: 0.5 * (s2 - s3),
                        },
                    }
                }
                _ => PathCoefficients::linear(1.0 - s, s),
            },
        }
    }

    /// Coefficients of `μ̇_s = dμ_s/ds` for `channel` (the s-derivatives of
    /// [`MeanPath::coefficients`]).
    pub fn coefficients_dot(&self, s: f64, channel: Channel) -> PathCoefficients {
        match *self {
            MeanPath::Linear => PathCoefficients::linear(-1.0, 1.0),
            MeanPath::FlowMatching { sigma_min } => {
                PathCoefficients::linear(-(1.0 - sigma_min), 1.0)
            }
            MeanPath::Trigonometric => {
                let h = 0.5 * std::f64::consts::PI;
                let th = h * s;
                PathCoefficients::linear(-h * th.sin(), h * th.cos())
            }
            MeanPath::Motion { order } => match channel {
                Channel::Position => {
                    let s2 = s * s;
                    match order {
                        1 => PathCoefficients::linear(-1.0, 1.0),
                        2 => PathCoefficients {
                            x0: -2.0 * s,
                            x1: 2.0 * s,
                            x0_vel: 1.0 - 2.0 * s,
                            x0_acc: 0.0,
                        },
                        _ => PathCoefficients {
                            x0: -3.0 * s2,
                            x1: 3.0 * s2,
                            x0_vel: 1.0 - 3.0 * s2,
                            x0_acc: 0.5 * (2.0 * s - 3.0 * s2),
                        },
                    }
                }
                _ => PathCoefficients::linear(-1.0, 1.0),
            },
        }
    }

    /// Writes `μ_s(x0, x1)` (or `μ̇_s` when `derivative`) of one flat motion into `out`.
    ///
    /// Shapes are the caller's duty (checked by [`crate::Bridge`]); here they are asserted in
    /// debug builds only, because this is the inner loop of training.
    pub fn apply<T: Real>(
        &self,
        layout: &MotionLayout,
        s: f64,
        derivative: bool,
        x0: &[T],
        x1: &[T],
        out: &mut [T],
    ) {
        debug_assert!(x0.len() == layout.width() && x1.len() == x0.len() && out.len() == x0.len());
        let d = layout.dof;
        for c in Channel::ALL {
            let k = if derivative {
                self.coefficients_dot(s, c)
            } else {
                self.coefficients(s, c)
            };
            let base = c as usize * d;
            for l in 0..layout.len {
                let row = l * layout.channels();
                for j in 0..d {
                    let i = row + base + j;
                    let mut v = k.x0 * x0[i].to_f64() + k.x1 * x1[i].to_f64();
                    if k.x0_vel != 0.0 {
                        v += k.x0_vel * x0[row + d + j].to_f64();
                    }
                    if k.x0_acc != 0.0 {
                        v += k.x0_acc * x0[row + 2 * d + j].to_f64();
                    }
                    out[i] = T::from_f64(v);
                }
            }
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    /// Every mean path, for tests that must cover them all (also `prediction.rs`).
    pub(crate) const PATHS: [MeanPath; 6] = [
        MeanPath::Linear,
        MeanPath::FlowMatching {
            sigma_min: FM_SIGMA_MIN,
        },
        MeanPath::Trigonometric,
        MeanPath::Motion { order: 1 },
        MeanPath::Motion { order: 2 },
        MeanPath::Motion { order: 3 },
    ];

    #[test]
    fn hand_values_at_s_half() {
        let c = MeanPath::Motion { order: 3 }.coefficients(0.5, Channel::Position);
        assert_relative_eq!(c.x0, 0.875);
        assert_relative_eq!(c.x1, 0.125);
        assert_relative_eq!(c.x0_vel, 0.375);
        assert_relative_eq!(c.x0_acc, 0.0625);
        let c = MeanPath::Motion { order: 2 }.coefficients(0.5, Channel::Position);
        assert_eq!((c.x0, c.x1, c.x0_vel), (0.75, 0.25, 0.25));
        let c = MeanPath::FlowMatching { sigma_min: 0.1 }.coefficients(0.5, Channel::Velocity);
        assert_relative_eq!(c.x0, 0.55);
        let c = MeanPath::Trigonometric.coefficients(0.5, Channel::Position);
        assert_relative_eq!(c.x0, std::f64::consts::FRAC_1_SQRT_2);
        assert!(MeanPath::Motion { order: 4 }.validate().is_err());
        assert!(MeanPath::FlowMatching { sigma_min: 1.0 }
            .validate()
            .is_err());
    }

    #[test]
    fn endpoints() {
        for p in PATHS {
            for c in Channel::ALL {
                let a = p.coefficients(0.0, c);
                let b = p.coefficients(1.0, c);
                assert_relative_eq!(a.x0, 1.0);
                assert_relative_eq!(a.x1 + a.x0_vel + a.x0_acc, 0.0);
                // FM ends at σ_min x0 + x1, by its definition.
                let x0_at_1 = if let MeanPath::FlowMatching { sigma_min } = p {
                    sigma_min
                } else {
                    0.0
                };
                assert_relative_eq!(b.x0, x0_at_1, epsilon = 1e-12);
                assert_relative_eq!(b.x1, 1.0, epsilon = 1e-12);
                assert_relative_eq!(b.x0_vel + b.x0_acc, 0.0, epsilon = 1e-12);
            }
        }
    }

    proptest! {
        #[test]
        fn derivative_coefficients_match_finite_differences(s in 0.001f64..0.999) {
            let h = 1e-6;
            for p in PATHS {
                for c in Channel::ALL {
                    let (hi, lo, d) = (p.coefficients(s + h, c), p.coefficients(s - h, c), p.coefficients_dot(s, c));
                    for (a, b, e) in [(hi.x0, lo.x0, d.x0), (hi.x1, lo.x1, d.x1), (hi.x0_vel, lo.x0_vel, d.x0_vel), (hi.x0_acc, lo.x0_acc, d.x0_acc)] {
                        prop_assert!(((a - b) / (2.0 * h) - e).abs() < 1e-6);
                    }
                }
            }
        }
    }
}
