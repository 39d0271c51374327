//! A joint motion in physical units (rad, rad/s, rad/s², s), built from the shared motion layout.

use xflowmp_motion::{diff, Channel, MotionLayout, Normaliser};

use crate::errors::{KinError, Result};

/// Samples `t_l`, `q_l`, `q̇_l`, `q̈_l` of a joint motion, physical units.
#[derive(Debug, Clone, PartialEq)]
pub struct JointMotion {
    /// Times `t_l` (s), strictly increasing.
    pub times: Vec<f64>,
    /// Positions `q_l` (each `d` long).
    pub positions: Vec<Vec<f64>>,
    /// Velocities `q̇_l`.
    pub velocities: Vec<Vec<f64>>,
    /// Accelerations `q̈_l`.
    pub accelerations: Vec<Vec<f64>>,
}

impl JointMotion {
    /// A motion from its samples; all rows of one length `d ≥ 1`, finite, times increasing.
    pub fn new(
        times: Vec<f64>,
        positions: Vec<Vec<f64>>,
        velocities: Vec<Vec<f64>>,
        accelerations: Vec<Vec<f64>>,
    ) -> Result<Self> {
        let len = times.len();
        if len == 0 {
            return Err(KinError::Dimension {
                what: "motion samples",
                expected: 1,
                got: 0,
            });
        }
        let dof = positions.first().map_or(0, Vec::len);
        if dof == 0 {
            return Err(KinError::Dimension {
                what: "motion degrees of freedom",
                expected: 1,
                got: 0,
            });
        }
        for (what, rows) in [
            ("motion position samples", &positions),
            ("motion velocity samples", &velocities),
            ("motion acceleration samples", &accelerations),
        ] {
            if rows.len() != len {
                return Err(KinError::Dimension {
                    what,
                    expected: len,
                    got: rows.len(),
                });
            }
            if let Some(r) = rows.iter().find(|r| r.len() != dof) {
                return Err(KinError::Dimension {
                    what,
                    expected: dof,
                    got: r.len(),
                });
            }
            if rows.iter().flatten().any(|v| !v.is_finite()) {
                return Err(KinError::NonFinite(what));
            }
        }
        if times.iter().any(|t| !t.is_finite()) {
            return Err(KinError::NonFinite("motion times"));
        }
        if times.windows(2).any(|w| w[1] <= w[0]) {
            return Err(KinError::InvalidParameter {
                what: "motion times",
                value: times
                    .windows(2)
                    .map(|w| w[1] - w[0])
                    .fold(f64::INFINITY, f64::min),
                reason: "times must increase strictly",
            });
        }
        Ok(Self {
            times,
            positions,
            velocities,
            accelerations,
        })
    }

    /// From a flat motion `[q, q̇, q̈]` in physical units (the layout of `xflowmp-motion`) and
    /// its duration `T`: `t_l = l T/(L−1)`.
    pub fn from_physical(layout: &MotionLayout, motion: &[f32], duration: f64) -> Result<Self> {
        layout.check_width("motion", motion.len())?;
        if !(duration.is_finite() && duration > 0.0) {
            return Err(KinError::InvalidParameter {
                what: "motion duration T",
                value: duration,
                reason: "must be finite and > 0",
            });
        }
        let row = |l: usize, c: Channel| -> Vec<f64> {
            (0..layout.dof)
                .map(|j| motion[layout.index(l, c, j)] as f64)
                .collect()
        };
        let dt = duration / (layout.len - 1) as f64;
        Self::new(
            (0..layout.len).map(|l| l as f64 * dt).collect(),
            (0..layout.len).map(|l| row(l, Channel::Position)).collect(),
            (0..layout.len).map(|l| row(l, Channel::Velocity)).collect(),
            (0..layout.len)
                .map(|l| row(l, Channel::Acceleration))
                .collect(),
        )
    }

    /// From a flat motion in normalised units (design §2): denormalised with `normaliser`, whose
    /// duration `T` gives the time axis.
    pub fn from_normalised(
        normaliser: &Normaliser,
        layout: &MotionLayout,
        motion: &[f32],
    ) -> Result<Self> {
        let mut m = motion.to_vec();
        normaliser.denormalise_motion(layout, &mut m)?;
        Self::from_physical(layout, &m, normaliser.duration)
    }

    /// From positions only, sampled uniformly over `duration`; `q̇` and `q̈` by the
    /// second-order finite differences of [`xflowmp_motion::diff`].
    pub fn from_positions(positions: Vec<Vec<f64>>, duration: f64) -> Result<Self> {
        let len = positions.len();
        if len < 2 {
            return Err(KinError::Dimension {
                what: "motion samples (need ≥ 2 to differentiate)",
                expected: 2,
                got: len,
            });
        }
        if !(duration.is_finite() && duration > 0.0) {
            return Err(KinError::InvalidParameter {
                what: "motion duration T",
                value: duration,
                reason: "must be finite and > 0",
            });
        }
        let dof = positions[0].len();
        if let Some(r) = positions.iter().find(|r| r.len() != dof) {
            return Err(KinError::Dimension {
                what: "motion position samples",
                expected: dof,
                got: r.len(),
            });
        }
        let h = duration / (len - 1) as f64;
        let mut vel = vec![vec![0.0; dof]; len];
        let mut acc = vec![vec![0.0; dof]; len];
        for j in 0..dof {
            let q: Vec<f64> = positions.iter().map(|r| r[j]).collect();
            for (l, (v, a)) in diff::first_derivative(&q, h)
                .into_iter()
                .zip(diff::second_derivative(&q, h))
                .enumerate()
            {
                vel[l][j] = v;
                acc[l][j] = a;
            }
        }
        Self::new(
            (0..len).map(|l| l as f64 * h).collect(),
            positions,
            vel,
            acc,
        )
    }

    /// Number of samples `L`.
    pub fn len(&self) -> usize {
        self.times.len()
    }

    /// `true` with no sample (never, for a constructed motion).
    pub fn is_empty(&self) -> bool {
        self.times.is_empty()
    }

    /// Degrees of freedom `d`.
    pub fn dof(&self) -> usize {
        self.positions[0].len()
    }

    /// Duration `t_{L−1} − t_0` (s).
    pub fn duration(&self) -> f64 {
        self.times[self.len() - 1] - self.times[0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn physical_layout_round_trip() {
        let lay = MotionLayout::new(3, 2).unwrap();
        let m: Vec<f32> = (0..lay.width()).map(|k| k as f32).collect();
        let jm = JointMotion::from_physical(&lay, &m, 4.0).unwrap();
        assert_eq!(jm.times, vec![0.0, 2.0, 4.0]);
        assert_eq!(jm.positions[1], vec![6.0, 7.0]);
        assert_eq!(jm.velocities[1], vec![8.0, 9.0]);
        assert_eq!(jm.accelerations[2], vec![16.0, 17.0]);
    }

    #[test]
    fn normalised_motion_is_denormalised() {
        // q̃ = (q − c)/r with c = 1, r = 2; q̃' = T q̇ / r with T = 4.
        let n = Normaliser::from_bounds(&[-1.0], &[3.0], 4.0).unwrap();
        let lay = MotionLayout::new(2, 1).unwrap();
        let m = [0.5f32, 1.0, 0.0, -0.5, 1.0, 0.0];
        let jm = JointMotion::from_normalised(&n, &lay, &m).unwrap();
        assert_relative_eq!(jm.positions[0][0], 2.0);
        assert_relative_eq!(jm.positions[1][0], 0.0);
        assert_relative_eq!(jm.velocities[0][0], 0.5);
        assert_eq!(jm.times, vec![0.0, 4.0]);
    }

    #[test]
    fn positions_are_differentiated() {
        let q: Vec<Vec<f64>> = (0..11).map(|l| vec![(l as f64 * 0.2).powi(2)]).collect();
        let jm = JointMotion::from_positions(q, 2.0).unwrap();
        for l in 0..11 {
            assert_relative_eq!(jm.velocities[l][0], 2.0 * jm.times[l], epsilon = 1e-9);
            assert_relative_eq!(jm.accelerations[l][0], 2.0, epsilon = 1e-9);
        }
    }

    #[test]
    fn bad_motions_are_errors() {
        let lay = MotionLayout::new(2, 1).unwrap();
        assert!(JointMotion::from_physical(&lay, &[0.0; 5], 1.0).is_err());
        assert!(JointMotion::from_physical(&lay, &[0.0; 6], 0.0).is_err());
        assert!(
            JointMotion::from_physical(&lay, &[f32::NAN, 0.0, 0.0, 0.0, 0.0, 0.0], 1.0).is_err()
        );
        assert!(JointMotion::new(
            vec![0.0, 0.0],
            vec![vec![0.0]; 2],
            vec![vec![0.0]; 2],
            vec![vec![0.0]; 2]
        )
        .is_err());
    }
}
