use crate::{Channel, MotionError, MotionLayout};

/// The normaliser of design §2: per coordinate a centre `c` and radius `r`, and a duration `T`.
///
/// * positions `q̃ = (q − c)/r`, into `[-1, 1]` for `q` inside the bounds `[c − r, c + r]`;
/// * velocities with respect to normalised time `u = t/T`: `q̃' = T q̇ / r`;
/// * accelerations `q̃'' = T² q̈ / r`.
///
/// With these scalings `dq̃/du = q̃'` and `d²q̃/du² = q̃''` hold exactly, so finite differences
/// of the position channel are comparable with the velocity channel.
///
/// Every normaliser is checked ([`Normaliser::validate`]): on construction, on deserialisation
/// (a weights file's or a dataset's record) and again by every conversion, so a record with
/// centre and radius of different lengths, a radius that is not positive and finite, or a
/// duration that is not positive and finite is a typed error, never a panic or flipped signs.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(try_from = "RawNormaliser")]
pub struct Normaliser {
    /// Centre `c` per coordinate (physical units).
    pub center: Vec<f64>,
    /// Radius `r > 0` per coordinate (physical units).
    pub radius: Vec<f64>,
    /// Duration `T > 0` of a motion in seconds.
    pub duration: f64,
}

/// The serialised form, checked by [`Normaliser::new`] on the way in.
#[derive(serde::Deserialize)]
struct RawNormaliser {
    center: Vec<f64>,
    radius: Vec<f64>,
    duration: f64,
}

impl TryFrom<RawNormaliser> for Normaliser {
    type Error = MotionError;
    fn try_from(r: RawNormaliser) -> Result<Self, MotionError> {
        Normaliser::new(r.center, r.radius, r.duration)
    }
}

impl Normaliser {
    /// From a centre and a radius per coordinate and a duration, checked by
    /// [`Normaliser::validate`].
    pub fn new(center: Vec<f64>, radius: Vec<f64>, duration: f64) -> Result<Self, MotionError> {
        let n = Self {
            center,
            radius,
            duration,
        };
        n.validate()?;
        Ok(n)
    }

    /// Checks the invariants: at least one coordinate, centre and radius of one length, every
    /// centre finite, every radius finite and `> 0`, the duration finite and `> 0`.
    pub fn validate(&self) -> Result<(), MotionError> {
        if self.center.len() != self.radius.len() {
            return Err(MotionError::ShapeMismatch {
                what: "normaliser radius (one per centre coordinate)",
                expected: self.center.len(),
                got: self.radius.len(),
            });
        }
        if self.center.is_empty() {
            return Err(MotionError::InvalidLayout(
                "normaliser with no coordinate".into(),
            ));
        }
        if !(self.duration.is_finite() && self.duration > 0.0) {
            return Err(MotionError::OutOfRange {
                what: "normaliser duration T (seconds)",
                value: self.duration,
                range: "(0, ∞)",
            });
        }
        if self.center.iter().any(|c| !c.is_finite()) {
            return Err(MotionError::NonFinite("normaliser centre"));
        }
        if let Some(&r) = self.radius.iter().find(|r| !(r.is_finite() && **r > 0.0)) {
            return Err(MotionError::OutOfRange {
                what: "normaliser radius r",
                value: r,
                range: "(0, ∞)",
            });
        }
        Ok(())
    }

    /// From position bounds `lower < upper` per coordinate: `c = (lower + upper)/2`,
    /// `r = (upper − lower)/2`.
    pub fn from_bounds(lower: &[f64], upper: &[f64], duration: f64) -> Result<Self, MotionError> {
        if lower.len() != upper.len() {
            return Err(MotionError::ShapeMismatch {
                what: "normaliser upper bounds",
                expected: lower.len(),
                got: upper.len(),
            });
        }
        if lower.is_empty() {
            return Err(MotionError::InvalidLayout(
                "normaliser with no coordinate".into(),
            ));
        }
        if !(duration.is_finite() && duration > 0.0) {
            return Err(MotionError::OutOfRange {
                what: "duration T",
                value: duration,
                range: "(0, ∞)",
            });
        }
        let mut center = Vec::with_capacity(lower.len());
        let mut radius = Vec::with_capacity(lower.len());
        for (&lo, &hi) in lower.iter().zip(upper) {
            if !(lo.is_finite() && hi.is_finite()) {
                return Err(MotionError::NonFinite("normaliser bounds"));
            }
            if hi <= lo {
                return Err(MotionError::OutOfRange {
                    what: "upper − lower bound",
                    value: hi - lo,
                    range: "(0, ∞)",
                });
            }
            center.push(0.5 * (lo + hi));
            radius.push(0.5 * (hi - lo));
        }
        // Bounds that are finite and ordered can still give an infinite radius (overflow of
        // `hi − lo`) or a zero one (subnormal width): the same checks as every other normaliser.
        Self::new(center, radius, duration)
    }

    /// Number of coordinates `d`.
    pub fn dof(&self) -> usize {
        self.center.len()
    }

    /// Scale of channel `c` for coordinate `j`: `1/r`, `T/r` or `T²/r`.
    fn scale(&self, c: Channel, j: usize) -> f64 {
        let t = self.duration;
        match c {
            Channel::Position => 1.0 / self.radius[j],
            Channel::Velocity => t / self.radius[j],
            Channel::Acceleration => t * t / self.radius[j],
        }
    }

    fn check(&self, layout: &MotionLayout, len: usize) -> Result<(), MotionError> {
        self.validate()?;
        if layout.dof != self.dof() {
            return Err(MotionError::ShapeMismatch {
                what: "normaliser dof",
                expected: self.dof(),
                got: layout.dof,
            });
        }
        layout.check_width("motion", len)
    }

    /// Physical position → normalised, `q̃ = (q − c)/r`.
    pub fn normalise_position(&self, q: &[f64]) -> Result<Vec<f32>, MotionError> {
        self.validate()?;
        if q.len() != self.dof() {
            return Err(MotionError::ShapeMismatch {
                what: "position",
                expected: self.dof(),
                got: q.len(),
            });
        }
        Ok(q.iter()
            .enumerate()
            .map(|(j, v)| ((v - self.center[j]) / self.radius[j]) as f32)
            .collect())
    }

    /// A flat run of physical positions (`n × d`, e.g. a planned path) normalised point by point
    /// with [`Normaliser::normalise_position`], widened back to f64: the positions a motion is
    /// built from. `Err` when the length is not a multiple of `d`.
    pub fn normalise_positions(&self, q: &[f64]) -> Result<Vec<f64>, MotionError> {
        let d = self.dof();
        if d == 0 || !q.len().is_multiple_of(d) {
            return Err(MotionError::ShapeMismatch {
                what: "positions (a multiple of d)",
                expected: d * (q.len() / d.max(1)),
                got: q.len(),
            });
        }
        let mut out = Vec::with_capacity(q.len());
        for p in q.chunks_exact(d) {
            out.extend(self.normalise_position(p)?.into_iter().map(f64::from));
        }
        Ok(out)
    }

    /// Normalised position → physical, `q = c + r q̃`.
    pub fn denormalise_position(&self, q: &[f32]) -> Result<Vec<f64>, MotionError> {
        self.validate()?;
        if q.len() != self.dof() {
            return Err(MotionError::ShapeMismatch {
                what: "position",
                expected: self.dof(),
                got: q.len(),
            });
        }
        Ok(q.iter()
            .enumerate()
            .map(|(j, &v)| self.center[j] + self.radius[j] * v as f64)
            .collect())
    }

    /// Rewrites a flat physical motion `[q, q̇, q̈]` in normalised units, in place.
    pub fn normalise_motion(
        &self,
        layout: &MotionLayout,
        motion: &mut [f32],
    ) -> Result<(), MotionError> {
        self.transform(layout, motion, true)
    }

    /// Rewrites a flat normalised motion in physical units, in place (inverse of
    /// [`Normaliser::normalise_motion`]).
    pub fn denormalise_motion(
        &self,
        layout: &MotionLayout,
        motion: &mut [f32],
    ) -> Result<(), MotionError> {
        self.transform(layout, motion, false)
    }

    /// `x̃ = (x − shift)·scale` (`forward`) or `x = x̃/scale + shift`, shift `c` on positions only.
    fn transform(
        &self,
        layout: &MotionLayout,
        motion: &mut [f32],
        forward: bool,
    ) -> Result<(), MotionError> {
        self.check(layout, motion.len())?;
        for l in 0..layout.len {
            for c in Channel::ALL {
                for j in 0..layout.dof {
                    let k = layout.index(l, c, j);
                    let shift = if c == Channel::Position {
                        self.center[j]
                    } else {
                        0.0
                    };
                    let (x, scale) = (motion[k] as f64, self.scale(c, j));
                    motion[k] = if forward {
                        (x - shift) * scale
                    } else {
                        x / scale + shift
                    } as f32;
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    #[test]
    fn bounds_map_to_unit_box() {
        let n = Normaliser::from_bounds(&[-2.0, 0.0], &[2.0, 10.0], 5.0).unwrap();
        assert_eq!(
            n.normalise_position(&[-2.0, 10.0]).unwrap(),
            vec![-1.0, 1.0]
        );
        assert_eq!(n.normalise_position(&[0.0, 5.0]).unwrap(), vec![0.0, 0.0]);
    }

    #[test]
    fn derivative_scaling_keeps_du_consistency() {
        // q(t) = a t² on t ∈ [0, T]: q̇ = 2at, q̈ = 2a. In normalised time u = t/T,
        // q̃(u) = a T² u² / r, so dq̃/du = 2 a T² u / r = T q̇ / r.
        let (a, t_end, r) = (0.3, 4.0, 2.0);
        let n = Normaliser::from_bounds(&[-r], &[r], t_end).unwrap();
        let lay = MotionLayout::new(3, 1).unwrap();
        let ts = [0.0, 2.0, 4.0];
        let mut m: Vec<f32> = ts
            .iter()
            .flat_map(|&t| [(a * t * t) as f32, (2.0 * a * t) as f32, (2.0 * a) as f32])
            .collect();
        n.normalise_motion(&lay, &mut m).unwrap();
        for (l, &t) in ts.iter().enumerate() {
            let u = t / t_end;
            assert_relative_eq!(
                m[3 * l] as f64,
                a * t_end * t_end * u * u / r,
                epsilon = 1e-6
            );
            assert_relative_eq!(
                m[3 * l + 1] as f64,
                2.0 * a * t_end * t_end * u / r,
                epsilon = 1e-6
            );
            assert_relative_eq!(
                m[3 * l + 2] as f64,
                2.0 * a * t_end * t_end / r,
                epsilon = 1e-6
            );
        }
    }

    #[test]
    fn a_run_of_positions_is_normalised_point_by_point() {
        let n = Normaliser::from_bounds(&[-2.0, 0.0], &[2.0, 4.0], 1.0).unwrap();
        let run = [2.0, 4.0, -2.0, 0.0, 1.0, 3.0];
        assert_eq!(
            n.normalise_positions(&run).unwrap(),
            vec![1.0, 1.0, -1.0, -1.0, 0.5, 0.5]
        );
        assert!(n.normalise_positions(&run[..5]).is_err());
    }

    #[test]
    fn bad_bounds_are_errors() {
        assert!(Normaliser::from_bounds(&[1.0], &[1.0], 1.0).is_err());
        assert!(Normaliser::from_bounds(&[0.0], &[1.0], 0.0).is_err());
        assert!(Normaliser::from_bounds(&[0.0, 1.0], &[1.0], 1.0).is_err());
        assert!(Normaliser::from_bounds(&[f64::NAN], &[1.0], 1.0).is_err());
        let n = Normaliser::from_bounds(&[0.0], &[1.0], 1.0).unwrap();
        let lay = MotionLayout::new(4, 2).unwrap();
        assert!(n.normalise_motion(&lay, &mut [0.0; 24]).is_err());
    }

    #[test]
    fn mismatched_or_degenerate_records_are_typed_errors() {
        // A record whose centre and radius differ in length, a
        // negative or zero duration, a zero, negative or non-finite radius.
        // Deserialisation goes through `RawNormaliser` (serde's `try_from`); the weights and
        // dataset loaders' own tests feed the same records as JSON.
        let de = |center: Vec<f64>, radius: Vec<f64>, duration: f64| {
            Normaliser::try_from(RawNormaliser {
                center,
                radius,
                duration,
            })
        };
        let e = de(vec![0.0, 1.0], vec![1.0], 1.0).unwrap_err();
        assert!(e.to_string().contains("normaliser radius"), "{e}");
        let e = de(vec![0.0], vec![1.0], -5.0).unwrap_err();
        assert!(e.to_string().contains("duration"), "{e}");
        let e = de(vec![0.0], vec![0.0], 1.0).unwrap_err();
        assert!(e.to_string().contains("radius r = 0"), "{e}");
        assert!(de(vec![0.0], vec![-1.0], 1.0).is_err());
        assert!(de(vec![], vec![], 1.0).is_err());
        assert!(de(vec![0.0], vec![1.0], 1.0).is_ok());
        assert!(Normaliser::new(vec![0.0], vec![f64::INFINITY], 1.0).is_err());
        assert!(Normaliser::new(vec![f64::NAN], vec![1.0], 1.0).is_err());
        assert!(Normaliser::new(vec![0.0], vec![1.0], f64::NAN).is_err());
        assert!(Normaliser::from_bounds(&[-f64::MAX], &[f64::MAX], 1.0).is_err());
        // A record made inconsistent after construction (the fields are public) is refused by
        // every conversion instead of indexing out of bounds.
        let mut n = Normaliser::new(vec![0.0, 0.0], vec![1.0, 1.0], 1.0).unwrap();
        n.radius.pop();
        let lay = MotionLayout::new(2, 2).unwrap();
        assert!(matches!(
            n.normalise_position(&[0.0, 0.0]),
            Err(MotionError::ShapeMismatch { .. })
        ));
        assert!(n.denormalise_position(&[0.0, 0.0]).is_err());
        assert!(n.denormalise_motion(&lay, &mut [0.0; 12]).is_err());
        n.radius.push(1.0);
        n.duration = -5.0;
        assert!(n.normalise_motion(&lay, &mut [0.0; 12]).is_err());
    }

    proptest! {
        #[test]
        fn round_trip(vals in proptest::collection::vec(-50.0f32..50.0, 12), t in 0.5f64..20.0) {
            let n = Normaliser::from_bounds(&[-3.0, 1.0], &[5.0, 2.0], t).unwrap();
            let lay = MotionLayout::new(2, 2).unwrap();
            let mut m = vals.clone();
            n.normalise_motion(&lay, &mut m).unwrap();
            n.denormalise_motion(&lay, &mut m).unwrap();
            for (a, b) in m.iter().zip(&vals) {
                prop_assert!((a - b).abs() <= 1e-4 * (1.0 + b.abs()));
            }
        }
    }
}
