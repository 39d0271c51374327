//! Joints of a serial chain: a fixed origin transform followed by a motion about or along an axis.

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

/// Planning range of a continuous joint, `±2π`: unbounded by type, but a planner needs a box.
pub const CONTINUOUS_RANGE: f64 = 2.0 * std::f64::consts::PI;

/// How a joint moves its child link.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum JointKind {
    /// No motion; the child is rigidly attached.
    Fixed,
    /// Rotation `q` (rad) about a unit axis, within position limits.
    Revolute {
        /// Rotation axis in the joint frame.
        axis: Unit<Vector3<f64>>,
    },
    /// Rotation about a unit axis without position limits (planned within `±2π`).
    Continuous {
        /// Rotation axis in the joint frame.
        axis: Unit<Vector3<f64>>,
    },
    /// Translation `q` (m) along a unit axis, within position limits.
    Prismatic {
        /// Translation axis in the joint frame.
        axis: Unit<Vector3<f64>>,
    },
}

/// Position range `[lower, upper]` of a movable joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    /// Lower bound.
    pub lower: f64,
    /// Upper bound, `> lower`.
    pub upper: f64,
}

impl Range {
    /// `min(max(x, lower), upper)`.
    #[inline]
    pub fn clamp(&self, x: f64) -> f64 {
        x.clamp(self.lower, self.upper)
    }

    /// `lower ≤ x ≤ upper`.
    #[inline]
    pub fn contains(&self, x: f64) -> bool {
        (self.lower..=self.upper).contains(&x)
    }

    /// Midpoint `(lower + upper)/2`.
    pub fn mid(&self) -> f64 {
        0.5 * (self.lower + self.upper)
    }
}

/// A joint between a parent link and its child: `T_child = T_parent · origin · M(q)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// Name as in the URDF.
    pub name: String,
    /// Type and axis.
    pub kind: JointKind,
    /// Fixed transform from the parent link frame to the joint frame (URDF `<origin>`).
    pub origin: Isometry3<f64>,
    /// Position range used for planning; `None` for fixed joints. Continuous joints get
    /// `±`[`CONTINUOUS_RANGE`].
    pub range: Option<Range>,
    /// Velocity limit `|q̇| ≤ v_max` (rad/s or m/s), if the URDF gives a positive one.
    pub velocity_limit: Option<f64>,
    /// Effort limit, if the URDF gives a positive one.
    pub effort_limit: Option<f64>,
}

impl Joint {
    /// `true` unless the joint is fixed.
    pub fn is_movable(&self) -> bool {
        !matches!(self.kind, JointKind::Fixed)
    }

    /// The joint axis in the joint frame, `None` for fixed joints.
    pub fn axis(&self) -> Option<Unit<Vector3<f64>>> {
        match self.kind {
            JointKind::Fixed => None,
            JointKind::Revolute { axis }
            | JointKind::Continuous { axis }
            | JointKind::Prismatic { axis } => Some(axis),
        }
    }

    /// The motion `M(q)`: `Rot(axis, q)` for revolute/continuous, `Trans(q·axis)` for prismatic,
    /// identity for fixed joints (where `q` is ignored).
    #[inline]
    pub fn motion(&self, q: f64) -> Isometry3<f64> {
        match self.kind {
            JointKind::Fixed => Isometry3::identity(),
            JointKind::Revolute { axis } | JointKind::Continuous { axis } => Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&axis, q),
            ),
            JointKind::Prismatic { axis } => Isometry3::from_parts(
                Translation3::from(axis.into_inner() * q),
                UnitQuaternion::identity(),
            ),
        }
    }

    /// `origin · M(q)`, the child frame in the parent frame.
    #[inline]
    pub fn local_transform(&self, q: f64) -> Isometry3<f64> {
        self.origin * self.motion(q)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn revolute_motion_rotates_about_axis() {
        let j = Joint {
            name: "j".into(),
            kind: JointKind::Revolute {
                axis: Vector3::z_axis(),
            },
            origin: Isometry3::translation(0.0, 0.0, 1.0),
            range: Some(Range {
                lower: -1.0,
                upper: 1.0,
            }),
            velocity_limit: Some(1.0),
            effort_limit: None,
        };
        let t = j.local_transform(std::f64::consts::FRAC_PI_2);
        // The child x axis maps onto the parent y axis; the origin stays at the joint.
        let x = t * nalgebra::Point3::new(1.0, 0.0, 0.0);
        assert_relative_eq!(x.coords, Vector3::new(0.0, 1.0, 1.0), epsilon = 1e-12);
    }

    #[test]
    fn prismatic_motion_translates_along_axis() {
        let j = Joint {
            name: "p".into(),
            kind: JointKind::Prismatic {
                axis: Vector3::x_axis(),
            },
            origin: Isometry3::identity(),
            range: Some(Range {
                lower: 0.0,
                upper: 1.0,
            }),
            velocity_limit: None,
            effort_limit: None,
        };
        assert_relative_eq!(
            j.motion(0.3).translation.vector,
            Vector3::new(0.3, 0.0, 0.0)
        );
    }
}
