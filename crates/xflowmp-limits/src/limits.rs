//! Per-coordinate dynamic limits and their conversion to normalised units.

use xflowmp_motion::Normaliser;

use crate::LimitsError;

/// Limits of a robot, one entry per coordinate (degree of freedom) `j`:
///
/// * position bounds `lower_j ≤ q_j ≤ upper_j` (either may be infinite, e.g. a continuous joint);
/// * velocity `|q̇_j| ≤ v_max_j`, acceleration `|q̈_j| ≤ a_max_j`, optional jerk
///   `|q⃛_j| ≤ j_max_j` (each `> 0`; `+∞` means no limit).
///
/// The units are those of the positions and of the time step the limits are used with: physical
/// units (metres or radians, seconds) for a robot description, normalised units (design §2) inside
/// the [`Projector`](crate::Projector). [`Limits::normalised`] is the one place that converts.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Limits {
    /// Lower position bound per coordinate.
    pub lower: Vec<f64>,
    /// Upper position bound per coordinate.
    pub upper: Vec<f64>,
    /// Velocity limit `v_max > 0` per coordinate.
    pub v_max: Vec<f64>,
    /// Acceleration limit `a_max > 0` per coordinate.
    pub a_max: Vec<f64>,
    /// Optional jerk limit `j_max > 0` per coordinate.
    pub j_max: Option<Vec<f64>>,
}

impl Limits {
    /// Limits from per-coordinate vectors of equal length (checked with [`Limits::validate`]).
    pub fn new(
        lower: Vec<f64>,
        upper: Vec<f64>,
        v_max: Vec<f64>,
        a_max: Vec<f64>,
    ) -> Result<Self, LimitsError> {
        let l = Self {
            lower,
            upper,
            v_max,
            a_max,
            j_max: None,
        };
        l.validate()?;
        Ok(l)
    }

    /// The same limits for each of `dof` coordinates.
    pub fn uniform(
        dof: usize,
        lower: f64,
        upper: f64,
        v_max: f64,
        a_max: f64,
    ) -> Result<Self, LimitsError> {
        Self::new(
            vec![lower; dof],
            vec![upper; dof],
            vec![v_max; dof],
            vec![a_max; dof],
        )
    }

    /// No limit at all on `dof` coordinates (only the endpoints will be enforced).
    pub fn unbounded(dof: usize) -> Self {
        Self {
            lower: vec![f64::NEG_INFINITY; dof],
            upper: vec![f64::INFINITY; dof],
            v_max: vec![f64::INFINITY; dof],
            a_max: vec![f64::INFINITY; dof],
            j_max: None,
        }
    }

    /// Adds a jerk limit per coordinate.
    pub fn with_jerk(mut self, j_max: Vec<f64>) -> Result<Self, LimitsError> {
        self.j_max = Some(j_max);
        self.validate()?;
        Ok(self)
    }

    /// The limits of coordinate `j` alone (a one-coordinate `Limits`).
    pub(crate) fn coordinate(&self, j: usize) -> Self {
        Self {
            lower: vec![self.lower[j]],
            upper: vec![self.upper[j]],
            v_max: vec![self.v_max[j]],
            a_max: vec![self.a_max[j]],
            j_max: self.j_max.as_ref().map(|v| vec![v[j]]),
        }
    }

    /// Number of coordinates `d`.
    pub fn dof(&self) -> usize {
        self.lower.len()
    }

    /// Checks lengths, `lower < upper` (no NaN), and `v_max, a_max, j_max > 0` (no NaN).
    pub fn validate(&self) -> Result<(), LimitsError> {
        let d = self.dof();
        if d == 0 {
            return Err(LimitsError::ShapeMismatch {
                what: "limits (number of coordinates, need ≥ 1)",
                expected: 1,
                got: 0,
            });
        }
        let lens = [
            ("upper bounds", self.upper.len()),
            ("v_max", self.v_max.len()),
            ("a_max", self.a_max.len()),
        ];
        for (what, got) in lens {
            if got != d {
                return Err(LimitsError::ShapeMismatch {
                    what,
                    expected: d,
                    got,
                });
            }
        }
        if let Some(j) = &self.j_max {
            if j.len() != d {
                return Err(LimitsError::ShapeMismatch {
                    what: "j_max",
                    expected: d,
                    got: j.len(),
                });
            }
        }
        for c in 0..d {
            let (lo, hi) = (self.lower[c], self.upper[c]);
            if lo.is_nan() || hi.is_nan() {
                return Err(LimitsError::InvalidLimit {
                    what: "position bounds",
                    coordinate: c,
                    value: f64::NAN,
                    reason: "NaN bound",
                });
            }
            if lo >= hi {
                return Err(LimitsError::InvalidLimit {
                    what: "position bounds",
                    coordinate: c,
                    value: hi - lo,
                    reason: "contradictory bounds: need lower < upper",
                });
            }
            if lo == f64::INFINITY || hi == f64::NEG_INFINITY {
                return Err(LimitsError::InvalidLimit {
                    what: "position bounds",
                    coordinate: c,
                    value: if lo == f64::INFINITY { lo } else { hi },
                    reason: "lower = +∞ or upper = −∞ admits no position",
                });
            }
            let maxima = [
                ("v_max", Some(self.v_max[c])),
                ("a_max", Some(self.a_max[c])),
                ("j_max", self.j_max.as_ref().map(|j| j[c])),
            ];
            for (what, v) in maxima {
                if let Some(v) = v {
                    if v.is_nan() || v <= 0.0 {
                        return Err(LimitsError::InvalidLimit {
                            what,
                            coordinate: c,
                            value: v,
                            reason: "must be > 0 (use +∞ for no limit)",
                        });
                    }
                }
            }
        }
        Ok(())
    }

    /// Limits learned from demonstrations, in normalised units: positions in `[-1, 1]`,
    /// `v_max_j = margin · max_{m,l} |q̃'_{m,l,j}|` and `a_max_j = margin · max_{m,l} |q̃''_{m,l,j}|`
    /// over the motions' own velocity and acceleration channels. For a robot without published
    /// dynamic limits (the point mass, a handwriting task) this asks a plan to move no faster and
    /// accelerate no harder than the experts did (by `margin ≥ 1`), which is also what strips
    /// sample-to-sample jitter in the projection.
    pub fn from_demonstrations(
        batch: &xflowmp_motion::MotionBatch,
        margin: f64,
    ) -> Result<Self, LimitsError> {
        let layout = batch.layout();
        let d = layout.dof;
        if !(margin.is_finite() && margin >= 1.0) {
            return Err(LimitsError::InvalidLimit {
                what: "demonstration margin",
                coordinate: 0,
                value: margin,
                reason: "must be finite and ≥ 1",
            });
        }
        let (mut v, mut a) = (vec![0.0f64; d], vec![0.0f64; d]);
        for i in 0..batch.batch() {
            let m = batch.row_vec(i);
            for l in 0..layout.len {
                for j in 0..d {
                    let dv = m[layout.index(l, xflowmp_motion::Channel::Velocity, j)] as f64;
                    let da = m[layout.index(l, xflowmp_motion::Channel::Acceleration, j)] as f64;
                    v[j] = v[j].max(dv.abs());
                    a[j] = a[j].max(da.abs());
                }
            }
        }
        let limits = Self::new(
            vec![-1.0; d],
            vec![1.0; d],
            v.iter().map(|x| margin * x).collect(),
            a.iter().map(|x| margin * x).collect(),
        )?;
        Ok(limits)
    }

    /// The same limits in the normalised units of design §2, given the normaliser `(c, r, T)`:
    ///
    /// `lower' = (lower − c)/r`, `upper' = (upper − c)/r`, `v' = T·v_max/r`,
    /// `a' = T²·a_max/r`, `j' = T³·j_max/r`,
    ///
    /// so that with the normalised-time step `Δu = 1/(L−1)` a normalised motion satisfies the
    /// converted limits exactly when its physical counterpart satisfies these.
    pub fn normalised(&self, n: &Normaliser) -> Result<Self, LimitsError> {
        self.validate()?;
        if n.dof() != self.dof() {
            return Err(LimitsError::ShapeMismatch {
                what: "normaliser coordinates",
                expected: self.dof(),
                got: n.dof(),
            });
        }
        let t = n.duration;
        let per = |v: &[f64], power: i32| -> Vec<f64> {
            v.iter()
                .zip(&n.radius)
                .map(|(x, r)| x * t.powi(power) / r)
                .collect()
        };
        let out = Self {
            lower: (0..self.dof())
                .map(|j| (self.lower[j] - n.center[j]) / n.radius[j])
                .collect(),
            upper: (0..self.dof())
                .map(|j| (self.upper[j] - n.center[j]) / n.radius[j])
                .collect(),
            v_max: per(&self.v_max, 1),
            a_max: per(&self.a_max, 2),
            j_max: self.j_max.as_ref().map(|j| per(j, 3)),
        };
        out.validate()?;
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn limits_from_demonstrations_take_the_largest_channel_values() {
        use xflowmp_motion::{Channel, MotionBatch, MotionLayout};
        let layout = MotionLayout::new(3, 2).unwrap();
        let mut a = vec![0.0f32; layout.width()];
        let mut b = vec![0.0f32; layout.width()];
        a[layout.index(1, Channel::Velocity, 0)] = -2.0;
        b[layout.index(2, Channel::Velocity, 1)] = 0.5;
        a[layout.index(0, Channel::Acceleration, 1)] = 7.0;
        b[layout.index(1, Channel::Acceleration, 0)] = -3.0;
        let batch = MotionBatch::from_rows(layout, &[a, b]).unwrap();
        let l = Limits::from_demonstrations(&batch, 1.5).unwrap();
        assert_eq!(l.v_max, vec![3.0, 0.75]);
        assert_eq!(l.a_max, vec![4.5, 10.5]);
        assert_eq!((l.lower, l.upper), (vec![-1.0; 2], vec![1.0; 2]));
        assert!(Limits::from_demonstrations(&batch, 0.5).is_err());
    }

    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn contradictory_and_nan_limits_are_rejected() {
        assert!(matches!(
            Limits::uniform(2, 1.0, -1.0, 1.0, 1.0),
            Err(LimitsError::InvalidLimit {
                what: "position bounds",
                ..
            })
        ));
        assert!(matches!(
            Limits::uniform(1, -1.0, 1.0, 0.0, 1.0),
            Err(LimitsError::InvalidLimit { what: "v_max", .. })
        ));
        assert!(matches!(
            Limits::uniform(1, -1.0, 1.0, 1.0, f64::NAN),
            Err(LimitsError::InvalidLimit { what: "a_max", .. })
        ));
        assert!(Limits::new(vec![0.0], vec![1.0, 2.0], vec![1.0], vec![1.0]).is_err());
        assert!(Limits::uniform(1, -1.0, 1.0, 1.0, 1.0)
            .unwrap()
            .with_jerk(vec![-1.0])
            .is_err());
        assert!(Limits::unbounded(3).validate().is_ok());
    }

    #[test]
    fn normalisation_by_hand() {
        // c = 1, r = 2, T = 3.
        let n = Normaliser::from_bounds(&[-1.0], &[3.0], 3.0).unwrap();
        let l = Limits::new(vec![-1.0], vec![2.0], vec![0.5], vec![0.25])
            .unwrap()
            .with_jerk(vec![0.1])
            .unwrap()
            .normalised(&n)
            .unwrap();
        assert_relative_eq!(l.lower[0], -1.0);
        assert_relative_eq!(l.upper[0], 0.5);
        assert_relative_eq!(l.v_max[0], 3.0 * 0.5 / 2.0);
        assert_relative_eq!(l.a_max[0], 9.0 * 0.25 / 2.0);
        assert_relative_eq!(l.j_max.unwrap()[0], 27.0 * 0.1 / 2.0, epsilon = 1e-12);
        let wrong = Normaliser::from_bounds(&[0.0, 0.0], &[1.0, 1.0], 1.0).unwrap();
        assert!(Limits::unbounded(1).normalised(&wrong).is_err());
    }
}
