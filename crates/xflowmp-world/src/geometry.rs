//! Exact signed distances of the obstacle primitives of RobotPointMass (design §8): balls
//! (circles in 2-D) and axis-aligned boxes, in any dimension.
//!
//! Signed distance `φ(p)`: positive outside, zero on the surface, negative inside (minus the
//! depth). Its gradient `∇φ` has unit length wherever it is defined.

use serde::{Deserialize, Serialize};

/// One obstacle: a ball or an axis-aligned box.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Obstacle {
    /// Ball of centre `c` and radius `ρ`: `φ(p) = ‖p − c‖ − ρ`.
    Sphere {
        /// Centre `c`.
        center: Vec<f64>,
        /// Radius `ρ > 0`.
        radius: f64,
    },
    /// Axis-aligned box of centre `c` and half-extents `h`: with `e = |p − c| − h`,
    /// `φ(p) = ‖max(e, 0)‖ + min(maxᵢ eᵢ, 0)`.
    Box {
        /// Centre `c`.
        center: Vec<f64>,
        /// Half side lengths `h` (positive).
        half: Vec<f64>,
    },
}

impl Obstacle {
    /// A circle (ball) of centre `center` and radius `radius`.
    pub fn sphere(center: &[f64], radius: f64) -> Self {
        Obstacle::Sphere {
            center: center.to_vec(),
            radius,
        }
    }

    /// A box of centre `center` and full side lengths `size` (half-extents `size/2`).
    pub fn cuboid(center: &[f64], size: &[f64]) -> Self {
        Obstacle::Box {
            center: center.to_vec(),
            half: size.iter().map(|s| 0.5 * s).collect(),
        }
    }

    /// Dimension of the space the obstacle lives in.
    pub fn dim(&self) -> usize {
        match self {
            Obstacle::Sphere { center, .. } | Obstacle::Box { center, .. } => center.len(),
        }
    }

    /// Signed distance `φ(p)` (formulas on the variants).
    pub fn signed_distance(&self, p: &[f64]) -> f64 {
        self.signed_distance_2d(p)
            .unwrap_or_else(|| self.signed_distance_nd(p))
    }

    /// [`Obstacle::signed_distance`] in any dimension.
    fn signed_distance_nd(&self, p: &[f64]) -> f64 {
        match self {
            Obstacle::Sphere { center, radius } => {
                let d2: f64 = p.iter().zip(center).map(|(a, c)| (a - c) * (a - c)).sum();
                d2.sqrt() - radius
            }
            Obstacle::Box { center, half } => {
                let mut outside2 = 0.0;
                let mut max_e = f64::NEG_INFINITY;
                for ((a, c), h) in p.iter().zip(center).zip(half) {
                    let e = (a - c).abs() - h;
                    if e > 0.0 {
                        outside2 += e * e;
                    }
                    max_e = max_e.max(e);
                }
                outside2.sqrt() + max_e.min(0.0)
            }
        }
    }

    /// Signed distance and its gradient `∇φ(p)`, written into `grad` (length `dim`).
    ///
    /// Ball: `∇φ = (p − c)/‖p − c‖` (at the centre, where it is undefined, the first axis).
    /// Box outside: `∇φ = sign(p − c) ⊙ max(e, 0) / ‖max(e, 0)‖`; inside: `± e_k` along the axis
    /// `k = argmaxᵢ eᵢ` of the nearest face.
    pub fn signed_distance_grad(&self, p: &[f64], grad: &mut [f64]) -> f64 {
        match self.signed_distance_grad_2d(p, grad) {
            Some(phi) => phi,
            None => self.signed_distance_grad_nd(p, grad),
        }
    }

    /// [`Obstacle::signed_distance_grad`] in any dimension.
    fn signed_distance_grad_nd(&self, p: &[f64], grad: &mut [f64]) -> f64 {
        match self {
            Obstacle::Sphere { center, radius } => {
                let mut d2 = 0.0;
                for ((g, a), c) in grad.iter_mut().zip(p).zip(center) {
                    *g = a - c;
                    d2 += *g * *g;
                }
                let d = d2.sqrt();
                if d > 0.0 {
                    grad.iter_mut().for_each(|g| *g /= d);
                } else {
                    grad.iter_mut().for_each(|g| *g = 0.0);
                    grad[0] = 1.0;
                }
                d - radius
            }
            Obstacle::Box { center, half } => {
                let mut outside2 = 0.0;
                let mut max_e = f64::NEG_INFINITY;
                let mut arg = 0;
                for (i, ((a, c), h)) in p.iter().zip(center).zip(half).enumerate() {
                    let e = (a - c).abs() - h;
                    let sign = if a >= c { 1.0 } else { -1.0 };
                    grad[i] = if e > 0.0 { sign * e } else { 0.0 };
                    if e > 0.0 {
                        outside2 += e * e;
                    }
                    if e > max_e {
                        max_e = e;
                        arg = i;
                    }
                }
                if outside2 > 0.0 {
                    let n = outside2.sqrt();
                    grad.iter_mut().for_each(|g| *g /= n);
                    n
                } else {
                    grad.iter_mut().for_each(|g| *g = 0.0);
                    grad[arg] = if p[arg] >= center_at(self, arg) {
                        1.0
                    } else {
                        -1.0
                    };
                    max_e
                }
            }
        }
    }
}

// The planar case, which RobotPointMass queries millions of times a plan (guidance pushes,
// checks, repairs): the general loops unrolled for two coordinates, with the same operations in
// the same order, so both paths give the same bits (the `Sum` of the general ball starts from
// ±0, and `±0 + x = x` for the square `x ≥ 0`).
impl Obstacle {
    /// [`Obstacle::signed_distance`] of a planar obstacle at a planar `p`; `None` otherwise.
    #[inline]
    fn signed_distance_2d(&self, p: &[f64]) -> Option<f64> {
        let &[a0, a1] = p else { return None };
        match self {
            Obstacle::Sphere { center, radius } => {
                let &[c0, c1] = center.as_slice() else {
                    return None;
                };
                Some(circle_distance([a0, a1], [c0, c1], *radius))
            }
            Obstacle::Box { center, half } => {
                let (&[c0, c1], &[h0, h1]) = (center.as_slice(), half.as_slice()) else {
                    return None;
                };
                Some(rectangle_distance([a0, a1], [c0, c1], [h0, h1]))
            }
        }
    }

    /// [`Obstacle::signed_distance_grad`] of a planar obstacle at a planar `p` into a planar
    /// `grad`; `None` (and `grad` untouched) otherwise.
    #[inline]
    fn signed_distance_grad_2d(&self, p: &[f64], grad: &mut [f64]) -> Option<f64> {
        let (&[a0, a1], [g0, g1]) = (p, grad) else {
            return None;
        };
        match self {
            Obstacle::Sphere { center, radius } => {
                let &[c0, c1] = center.as_slice() else {
                    return None;
                };
                let (x, y) = (a0 - c0, a1 - c1);
                let d = (x * x + y * y).sqrt();
                (*g0, *g1) = if d > 0.0 { (x / d, y / d) } else { (1.0, 0.0) };
                Some(d - radius)
            }
            Obstacle::Box { center, half } => {
                let (&[c0, c1], &[h0, h1]) = (center.as_slice(), half.as_slice()) else {
                    return None;
                };
                let (e0, e1) = ((a0 - c0).abs() - h0, (a1 - c1).abs() - h1);
                let (s0, s1) = (
                    if a0 >= c0 { 1.0 } else { -1.0 },
                    if a1 >= c1 { 1.0 } else { -1.0 },
                );
                let mut outside2 = 0.0;
                if e0 > 0.0 {
                    outside2 += e0 * e0;
                }
                if e1 > 0.0 {
                    outside2 += e1 * e1;
                }
                if outside2 > 0.0 {
                    let n = outside2.sqrt();
                    *g0 = (if e0 > 0.0 { s0 * e0 } else { 0.0 }) / n;
                    *g1 = (if e1 > 0.0 { s1 * e1 } else { 0.0 }) / n;
                    Some(n)
                } else {
                    // The nearest face: the first axis of the largest e (ties: axis 0).
                    let after_0 = f64::NEG_INFINITY.max(e0);
                    let (max_e, along_1) = if e1 > after_0 {
                        (e1, true)
                    } else {
                        (after_0, false)
                    };
                    (*g0, *g1) = if along_1 { (0.0, s1) } else { (s0, 0.0) };
                    Some(max_e)
                }
            }
        }
    }
}

/// A circle's `φ(a) = ‖a − c‖ − ρ` in the plane, with the general ball's operations.
#[inline]
pub(crate) fn circle_distance([a0, a1]: [f64; 2], [c0, c1]: [f64; 2], radius: f64) -> f64 {
    let (x, y) = (a0 - c0, a1 - c1);
    (x * x + y * y).sqrt() - radius
}

/// A rectangle's `φ(a) = ‖max(e, 0)‖ + min(maxᵢ eᵢ, 0)`, `e = |a − c| − h`, in the plane, with
/// the general box's operations: its `0 + Σ_{eᵢ > 0} eᵢ²` is written without branches (adding
/// the +0 of a non-positive `e` leaves a sum ≥ +0 unchanged), so a loop over points vectorises.
#[inline]
pub(crate) fn rectangle_distance(
    [a0, a1]: [f64; 2],
    [c0, c1]: [f64; 2],
    [h0, h1]: [f64; 2],
) -> f64 {
    let (e0, e1) = ((a0 - c0).abs() - h0, (a1 - c1).abs() - h1);
    let outside2 = (if e0 > 0.0 { e0 * e0 } else { 0.0 }) + (if e1 > 0.0 { e1 * e1 } else { 0.0 });
    let max_e = f64::NEG_INFINITY.max(e0).max(e1);
    outside2.sqrt() + max_e.min(0.0)
}

fn center_at(o: &Obstacle, i: usize) -> f64 {
    match o {
        Obstacle::Sphere { center, .. } | Obstacle::Box { center, .. } => center[i],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    #[test]
    fn circle_hand_values() {
        let c = Obstacle::sphere(&[0.5, -0.5], 0.125);
        assert_relative_eq!(c.signed_distance(&[0.5, -0.5]), -0.125);
        assert_relative_eq!(
            c.signed_distance(&[0.8, -0.9]),
            0.5 - 0.125,
            epsilon = 1e-12
        );
        assert_relative_eq!(c.signed_distance(&[0.5, -0.375]), 0.0, epsilon = 1e-12);
    }

    #[test]
    fn box_hand_values() {
        let b = Obstacle::cuboid(&[0.0, 0.0], &[0.2, 0.2]);
        // face region: distance to the face x = 0.1
        assert_relative_eq!(b.signed_distance(&[0.3, 0.05]), 0.2, epsilon = 1e-12);
        // corner region: distance to the corner (0.1, 0.1)
        assert_relative_eq!(b.signed_distance(&[0.4, 0.5]), 0.5, epsilon = 1e-12);
        // inside: minus the distance to the nearest face
        assert_relative_eq!(b.signed_distance(&[0.07, 0.0]), -0.03, epsilon = 1e-12);
        assert_relative_eq!(b.signed_distance(&[0.0, 0.0]), -0.1, epsilon = 1e-12);
        let mut g = [0.0; 2];
        b.signed_distance_grad(&[0.0, -0.09], &mut g);
        assert_eq!(g, [0.0, -1.0]);
        b.signed_distance_grad(&[0.4, 0.5], &mut g);
        assert_relative_eq!(g[0], 0.6, epsilon = 1e-12);
        assert_relative_eq!(g[1], 0.8, epsilon = 1e-12);
    }

    fn obstacle() -> impl Strategy<Value = Obstacle> {
        prop_oneof![
            ((-1.0f64..1.0), (-1.0f64..1.0), (0.05f64..0.5))
                .prop_map(|(x, y, r)| Obstacle::sphere(&[x, y], r)),
            (
                (-1.0f64..1.0),
                (-1.0f64..1.0),
                (0.05f64..0.5),
                (0.05f64..0.5)
            )
                .prop_map(|(x, y, w, h)| Obstacle::cuboid(&[x, y], &[w, h])),
        ]
    }

    proptest! {
        /// The gradient matches central finite differences of φ (away from the kinks) and has
        /// unit length.
        #[test]
        fn gradient_matches_finite_differences(o in obstacle(), x in -1.5f64..1.5, y in -1.5f64..1.5) {
            let p = [x, y];
            let mut g = [0.0; 2];
            let phi = o.signed_distance_grad(&p, &mut g);
            prop_assert!((phi - o.signed_distance(&p)).abs() < 1e-12);
            prop_assert!(((g[0] * g[0] + g[1] * g[1]).sqrt() - 1.0).abs() < 1e-9);
            let h = 1e-6;
            for k in 0..2 {
                let mut a = p; a[k] += h;
                let mut b = p; b[k] -= h;
                let fd = (o.signed_distance(&a) - o.signed_distance(&b)) / (2.0 * h);
                // Kinks (box medial axis, ball centre) are where one-sided slopes differ.
                let mut a2 = p; a2[k] += 2.0 * h;
                let fd2 = (o.signed_distance(&a2) - o.signed_distance(&p)) / (2.0 * h);
                if (fd - fd2).abs() < 1e-5 {
                    prop_assert!((fd - g[k]).abs() < 1e-5, "k {k} fd {fd} g {}", g[k]);
                }
            }
        }

        /// The planar path gives the general path's bits, value and gradient, also on the
        /// kinks (a box's centre lines and diagonals, a ball's centre) and on the surface.
        #[test]
        fn the_planar_path_is_the_general_one_bit_for_bit(
            o in obstacle(),
            p in proptest::array::uniform2(-1.5f64..1.5),
            snap in 0usize..5,
        ) {
            // Snap the point onto the centre lines or a diagonal of the obstacle now and then.
            let c = match &o { Obstacle::Sphere { center, .. } | Obstacle::Box { center, .. } => center.clone() };
            let p = match snap {
                1 => [c[0], p[1]],
                2 => [p[0], c[1]],
                3 => [c[0] + (p[0] - c[0]), c[1] + (p[0] - c[0])],
                4 => [c[0], c[1]],
                _ => p,
            };
            prop_assert_eq!(o.signed_distance(&p).to_bits(), o.signed_distance_nd(&p).to_bits());
            let (mut g, mut g_nd) = ([f64::NAN; 2], [f64::NAN; 2]);
            let phi = o.signed_distance_grad(&p, &mut g);
            let phi_nd = o.signed_distance_grad_nd(&p, &mut g_nd);
            prop_assert_eq!(phi.to_bits(), phi_nd.to_bits());
            prop_assert_eq!(g.map(f64::to_bits), g_nd.map(f64::to_bits));
        }

        /// φ is 1-Lipschitz, as a distance must be.
        #[test]
        fn lipschitz(o in obstacle(), a in proptest::array::uniform2(-1.5f64..1.5), b in proptest::array::uniform2(-1.5f64..1.5)) {
            let d = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
            prop_assert!((o.signed_distance(&a) - o.signed_distance(&b)).abs() <= d + 1e-12);
        }
    }
}
