//! Boxes (axis-aligned or oriented) and signed distances from points and spheres to them.
//!
//! Written by hand: the box SDF and its gradient are a dozen lines, while a collision crate
//! (parry) would bring a large dependency tree, possibly another nalgebra version, for them.

use nalgebra::{Isometry3, Point3, Vector3};

use crate::errors::{KinError, Result};

/// A box with centre frame `pose` (world ← box) and half extents `h` along its local axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrientedBox {
    /// World pose of the box centre; the box axes are the frame axes.
    pub pose: Isometry3<f64>,
    /// Half extents `h > 0` along the local x, y, z axes (m).
    pub half_extents: Vector3<f64>,
}

impl OrientedBox {
    /// A box with centre frame `pose` and half extents `h` (all `> 0`).
    pub fn new(pose: Isometry3<f64>, half_extents: Vector3<f64>) -> Result<Self> {
        if !half_extents.iter().all(|h| h.is_finite() && *h > 0.0) {
            return Err(KinError::InvalidParameter {
                what: "box half extent",
                value: half_extents.min(),
                reason: "every half extent must be finite and > 0",
            });
        }
        if !(pose.translation.vector.iter().all(|v| v.is_finite())
            && pose.rotation.coords.iter().all(|v| v.is_finite()))
        {
            return Err(KinError::NonFinite("box pose"));
        }
        Ok(Self { pose, half_extents })
    }

    /// The axis-aligned box `[min, max]` (componentwise `min < max`).
    pub fn aabb(min: [f64; 3], max: [f64; 3]) -> Result<Self> {
        let lo = Vector3::from(min);
        let hi = Vector3::from(max);
        Self::new(
            Isometry3::translation(
                0.5 * (lo.x + hi.x),
                0.5 * (lo.y + hi.y),
                0.5 * (lo.z + hi.z),
            ),
            0.5 * (hi - lo),
        )
    }

    /// Signed distance from `p` to the box surface (negative inside):
    /// with `d = |p_local| − h`, `sd = ‖max(d, 0)‖ + min(max_i d_i, 0)`.
    #[inline]
    pub fn signed_distance(&self, p: &Point3<f64>) -> f64 {
        let d = self.local(p).abs() - self.half_extents;
        let outside = Vector3::new(d.x.max(0.0), d.y.max(0.0), d.z.max(0.0)).norm();
        outside + d.x.max(d.y).max(d.z).min(0.0)
    }

    /// `p` in the box frame; axis-aligned boxes (the common case: shelves) skip the rotation.
    #[inline]
    fn local(&self, p: &Point3<f64>) -> Vector3<f64> {
        let t = &self.pose.translation.vector;
        if self.pose.rotation.quaternion().w == 1.0 {
            p.coords - t
        } else {
            self.pose.inverse_transform_point(p).coords
        }
    }

    /// Signed distance and its world-frame gradient `∇_p sd` (a unit vector): outside,
    /// `sign(p_local) ∘ max(d, 0) / ‖max(d, 0)‖`; inside, `sign(p_local,i) e_i` for the axis `i`
    /// of the nearest face. Both rotated back to the world frame.
    pub fn signed_distance_with_gradient(&self, p: &Point3<f64>) -> (f64, Vector3<f64>) {
        let local = self.local(p);
        let d = local.abs() - self.half_extents;
        let outside = d.map(|v| v.max(0.0));
        let norm = outside.norm();
        let (sd, grad_local) = if norm > 0.0 {
            let g = Vector3::new(
                outside.x * local.x.signum(),
                outside.y * local.y.signum(),
                outside.z * local.z.signum(),
            ) / norm;
            (norm, g)
        } else {
            let i = d.imax();
            let mut g = Vector3::zeros();
            g[i] = if local[i] >= 0.0 { 1.0 } else { -1.0 };
            (d[i], g)
        };
        (sd, self.pose.rotation * grad_local)
    }

    /// Signed distance from a sphere (centre `c`, radius `r`) to the box: `sd(c) − r`.
    pub fn sphere_distance(&self, c: &Point3<f64>, r: f64) -> f64 {
        self.signed_distance(c) - r
    }

    /// The eight corners `pose · (±h_x, ±h_y, ±h_z)`, bit `i` of the index choosing the sign of
    /// axis `i`.
    pub fn corners(&self) -> [Point3<f64>; 8] {
        let h = self.half_extents;
        std::array::from_fn(|k| {
            let s = |bit: usize| if k & (1 << bit) != 0 { 1.0 } else { -1.0 };
            self.pose * Point3::new(s(0) * h.x, s(1) * h.y, s(2) * h.z)
        })
    }

    /// The twelve edges as pairs of [`OrientedBox::corners`] indices (corners differing in one
    /// bit).
    pub fn edges() -> [(usize, usize); 12] {
        let mut e = [(0, 0); 12];
        let mut n = 0;
        for a in 0..8usize {
            for bit in 0..3 {
                let b = a ^ (1 << bit);
                if a < b {
                    e[n] = (a, b);
                    n += 1;
                }
            }
        }
        e
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::{Translation3, UnitQuaternion};
    use proptest::prelude::*;

    fn unit_box() -> OrientedBox {
        OrientedBox::aabb([-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]).unwrap()
    }

    #[test]
    fn hand_cases_axis_aligned() {
        let b = unit_box();
        // Face region: distance to the face x = 1.
        assert_relative_eq!(b.signed_distance(&Point3::new(3.0, 0.2, -0.5)), 2.0);
        // Edge region: distance to the edge x = y = 1.
        assert_relative_eq!(b.signed_distance(&Point3::new(2.0, 2.0, 0.0)), 2f64.sqrt());
        // Corner region: (3,3,3) is (2,2,2) from the corner.
        assert_relative_eq!(b.signed_distance(&Point3::new(3.0, 3.0, 3.0)), 12f64.sqrt());
        // Inside: nearest face z = −1 is 0.25 away.
        assert_relative_eq!(b.signed_distance(&Point3::new(0.1, -0.3, -0.75)), -0.25);
        // Sphere of radius 0.5 whose centre is 2 from a face: clearance 1.5.
        assert_relative_eq!(b.sphere_distance(&Point3::new(0.0, 0.0, 3.0), 0.5), 1.5);
        // Sphere touching at a distance of 0 and penetrating by 0.1.
        assert_relative_eq!(b.sphere_distance(&Point3::new(0.0, 1.5, 0.0), 0.5), 0.0);
        assert_relative_eq!(
            b.sphere_distance(&Point3::new(0.0, 1.4, 0.0), 0.5),
            -0.1,
            epsilon = 1e-12
        );
    }

    #[test]
    fn hand_case_oriented() {
        // A 2 × 1 × 1 box turned 90° about z: its long side lies along world y.
        let pose = Isometry3::from_parts(
            Translation3::new(1.0, 0.0, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2),
        );
        let b = OrientedBox::new(pose, Vector3::new(1.0, 0.5, 0.5)).unwrap();
        // Along world y the box reaches 1 from its centre; along world x only 0.5.
        assert_relative_eq!(
            b.signed_distance(&Point3::new(1.0, 3.0, 0.0)),
            2.0,
            epsilon = 1e-12
        );
        assert_relative_eq!(
            b.signed_distance(&Point3::new(3.0, 0.0, 0.0)),
            1.5,
            epsilon = 1e-12
        );
        let (_, g) = b.signed_distance_with_gradient(&Point3::new(3.0, 0.0, 0.0));
        assert_relative_eq!(g, Vector3::new(1.0, 0.0, 0.0), epsilon = 1e-12);
    }

    #[test]
    fn invalid_boxes_are_errors() {
        assert!(OrientedBox::aabb([0.0, 0.0, 0.0], [1.0, 0.0, 1.0]).is_err());
        assert!(OrientedBox::aabb([0.0, 0.0, f64::NAN], [1.0, 1.0, 1.0]).is_err());
    }

    #[test]
    fn corners_and_edges() {
        let b = unit_box();
        let c = b.corners();
        for (i, j) in OrientedBox::edges() {
            assert_relative_eq!((c[i] - c[j]).norm(), 2.0);
        }
    }

    proptest! {
        /// The gradient matches central finite differences of the SDF away from the medial
        /// surfaces and corners (where it is not differentiable).
        #[test]
        fn gradient_matches_finite_differences(
            x in -3.0f64..3.0, y in -3.0f64..3.0, z in -3.0f64..3.0,
            ax in -1.0f64..1.0, ay in -1.0f64..1.0, az in -1.0f64..1.0, ang in -3.0f64..3.0,
        ) {
            let axis = Vector3::new(ax, ay, az);
            prop_assume!(axis.norm() > 0.1);
            let pose = Isometry3::from_parts(
                Translation3::new(0.1, -0.2, 0.3),
                UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(axis), ang),
            );
            let b = OrientedBox::new(pose, Vector3::new(0.4, 0.7, 1.1)).unwrap();
            let p = Point3::new(x, y, z);
            // Skip points near the non-differentiable set: interior medial planes.
            let local = pose.inverse_transform_point(&p).coords;
            let d = local.abs() - b.half_extents;
            let mut sorted = [d.x, d.y, d.z];
            sorted.sort_by(|a, b| b.total_cmp(a));
            prop_assume!(d.max() > 0.01 || sorted[0] - sorted[1] > 0.01);
            prop_assume!(local.iter().all(|v| v.abs() > 0.01));
            let (_, g) = b.signed_distance_with_gradient(&p);
            let eps = 1e-6;
            for i in 0..3 {
                let mut e = Vector3::zeros();
                e[i] = eps;
                let fd = (b.signed_distance(&(p + e)) - b.signed_distance(&(p - e))) / (2.0 * eps);
                prop_assert!((fd - g[i]).abs() < 1e-5, "axis {i}: fd {fd} vs {}", g[i]);
            }
            prop_assert!((g.norm() - 1.0).abs() < 1e-12);
        }
    }
}
