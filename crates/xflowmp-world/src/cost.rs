//! A differentiable clearance cost over a whole trajectory, and the push that clears it: what
//! cost-guided sampling needs of a [`CollisionChecker`].
//!
//! With the checker's clearance `φ` (the exact signed distance for RobotPointMass circles and
//! boxes, the minimum over link-sphere/box pairs through FK for the arm), margin `δ` and a
//! guidance clearance `c ≥ 0`, the cost of waypoints `q_0 … q_{L−1}` is
//!
//! ```text
//! C(q) = Σ_l ½ (δ + c − φ(q_l))₊²,    ∂C/∂q_l = −(δ + c − φ(q_l))₊ ∇φ(q_l),
//! ```
//!
//! a smooth (C¹) penalty that is exactly `0` wherever every waypoint has at least `c` of
//! clearance beyond the margin. A checker without obstacles (`φ = +∞`) has cost `0` everywhere.

use crate::{CollisionChecker, WorldError};

/// Checks a trajectory's shape (`L × d` positions, flat) and a clearance `c` (finite, `≥ 0`).
fn check(
    checker: &(impl CollisionChecker + ?Sized),
    positions: &[f64],
    clearance: f64,
) -> Result<usize, WorldError> {
    let d = checker.dof();
    if d == 0 || positions.is_empty() || !positions.len().is_multiple_of(d) {
        return Err(WorldError::InvalidConfig(format!(
            "trajectory of {} numbers is not a whole number of {d}-dimensional waypoints",
            positions.len()
        )));
    }
    if !(clearance.is_finite() && clearance >= 0.0) {
        return Err(WorldError::InvalidConfig(format!(
            "guidance clearance c = {clearance}: it must be finite and ≥ 0"
        )));
    }
    if positions.iter().any(|v| !v.is_finite()) {
        return Err(WorldError::NonFinite("trajectory positions"));
    }
    Ok(d)
}

/// The clearance cost `C(q) = Σ_l ½ (δ + c − φ(q_l))₊²` of waypoints `positions` (`L × d`,
/// flat, checker units) and, when `grad` is given (same length), its gradient
/// `∂C/∂q_l = −(δ + c − φ(q_l))₊ ∇φ(q_l)` with the checker's `∇φ`
/// ([`CollisionChecker::clearance_grad`]).
pub fn clearance_cost<C: CollisionChecker + ?Sized>(
    checker: &C,
    positions: &[f64],
    clearance: f64,
    mut grad: Option<&mut [f64]>,
) -> Result<f64, WorldError> {
    let d = check(checker, positions, clearance)?;
    if let Some(g) = grad.as_deref_mut() {
        if g.len() != positions.len() {
            return Err(WorldError::DimensionMismatch {
                what: "cost gradient",
                expected: positions.len(),
                got: g.len(),
            });
        }
        g.fill(0.0);
    }
    let target = checker.margin() + clearance;
    let mut dphi = vec![0.0; d];
    let mut cost = 0.0;
    for (l, q) in positions.chunks_exact(d).enumerate() {
        let phi = checker.clearance(q);
        if phi >= target {
            continue;
        }
        let phi = checker.clearance_grad(q, &mut dphi);
        let violation = (target - phi).max(0.0);
        cost += 0.5 * violation * violation;
        if let Some(g) = grad.as_deref_mut() {
            for (gj, dj) in g[l * d..(l + 1) * d].iter_mut().zip(&dphi) {
                *gj = -violation * dj;
            }
        }
    }
    Ok(cost)
}

/// Per waypoint, the least-norm step that brings the linearised clearance up to `δ + c`, in
/// coordinates `x` with `q = q₀ + r ⊙ x` (`scale` = `r`, e.g. a normaliser's radii, so the step
/// is the smallest in the units the caller works in):
///
/// ```text
/// Δx_l = (δ + c − φ(q_l))₊ · g_l / ‖g_l‖²,    g_l = r ⊙ ∇φ(q_l) = ∇ₓφ,
/// ```
///
/// the Gauss–Newton step on the waypoint's cost term, written into `push` (same length as
/// `positions`; zero where the waypoint is clear, or where `∇φ` vanishes). For a point robot
/// with `r = 1` it moves the waypoint straight out of the nearest obstacle to clearance `c`.
/// Returns how many waypoints were pushed.
pub fn clearance_push<C: CollisionChecker + ?Sized>(
    checker: &C,
    positions: &[f64],
    scale: &[f64],
    clearance: f64,
    push: &mut [f64],
) -> Result<usize, WorldError> {
    let d = check(checker, positions, clearance)?;
    for (what, got, expected) in [
        ("push", push.len(), positions.len()),
        ("scale", scale.len(), d),
    ] {
        if got != expected {
            return Err(WorldError::DimensionMismatch {
                what,
                expected,
                got,
            });
        }
    }
    if scale.iter().any(|r| !(r.is_finite() && *r > 0.0)) {
        return Err(WorldError::InvalidConfig(format!(
            "push scale {scale:?}: every value must be finite and > 0"
        )));
    }
    push.fill(0.0);
    let target = checker.margin() + clearance;
    let mut dphi = vec![0.0; d];
    let mut pushed = 0;
    let mut clear = vec![false; positions.len() / d];
    checker.clearance_exceeds_each(positions, target, &mut clear);
    for ((q, out), clear) in positions
        .chunks_exact(d)
        .zip(push.chunks_exact_mut(d))
        .zip(clear)
    {
        // At φ = target exactly the violation below is 0 and nothing is pushed either.
        if clear {
            continue;
        }
        let phi = checker.clearance_grad(q, &mut dphi);
        let violation = target - phi;
        let norm2: f64 = dphi.iter().zip(scale).map(|(g, r)| (g * r) * (g * r)).sum();
        if !(violation > 0.0 && violation.is_finite() && norm2 > 1e-24 && norm2.is_finite()) {
            continue;
        }
        for ((o, g), r) in out.iter_mut().zip(&dphi).zip(scale) {
            *o = violation * g * r / norm2;
        }
        pushed += 1;
    }
    Ok(pushed)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Env2D, Obstacle};
    use proptest::prelude::*;

    /// One circle of radius 0.2 at the origin, margin 0.01.
    fn one_circle() -> Env2D {
        Env2D {
            obstacles: vec![Obstacle::sphere(&[0.0, 0.0], 0.2)],
            margin: 0.01,
            ..Env2D::default()
        }
    }

    #[test]
    fn hand_values_of_the_cost_and_the_push() {
        let env = one_circle();
        // (0.1, 0): φ = −0.1; with c = 0.04 the target is 0.05, violation 0.15.
        let q = [0.1, 0.0, 0.9, 0.9];
        let mut g = [0.0; 4];
        let cost = clearance_cost(&env, &q, 0.04, Some(&mut g)).unwrap();
        assert!((cost - 0.5 * 0.15 * 0.15).abs() < 1e-12, "{cost}");
        assert!((g[0] + 0.15).abs() < 1e-12 && g[1].abs() < 1e-12, "{g:?}");
        assert_eq!(&g[2..], &[0.0, 0.0]);
        // The push moves (0.1, 0) to radius 0.25 = 0.2 + δ + c; with r = 2 the coordinates
        // are halved: Δx = 0.15 · 2 / 4.
        let mut p = [0.0; 4];
        assert_eq!(
            clearance_push(&env, &q, &[1.0, 1.0], 0.04, &mut p).unwrap(),
            1
        );
        assert!((p[0] - 0.15).abs() < 1e-12 && p[1].abs() < 1e-12);
        assert_eq!(
            clearance_push(&env, &q, &[2.0, 2.0], 0.04, &mut p).unwrap(),
            1
        );
        assert!((p[0] - 0.075).abs() < 1e-12);
    }

    #[test]
    fn bad_input_is_a_typed_error() {
        let env = one_circle();
        let mut p = [0.0; 4];
        assert!(clearance_cost(&env, &[0.0; 3], 0.0, None).is_err());
        assert!(clearance_cost(&env, &[0.0; 4], -1.0, None).is_err());
        assert!(clearance_cost(&env, &[0.0; 4], f64::NAN, None).is_err());
        assert!(clearance_cost(&env, &[f64::NAN; 4], 0.0, None).is_err());
        assert!(clearance_cost(&env, &[0.0; 4], 0.0, Some(&mut [0.0; 2])).is_err());
        assert!(clearance_push(&env, &[0.0; 4], &[1.0], 0.0, &mut p).is_err());
        assert!(clearance_push(&env, &[0.0; 4], &[1.0, 0.0], 0.0, &mut p).is_err());
        assert!(clearance_push(&env, &[0.0; 4], &[1.0, 1.0], 0.0, &mut p[..2]).is_err());
    }

    proptest! {
        /// The gradient of the RobotPointMass cost matches central finite differences.
        #[test]
        fn the_2d_gradient_matches_finite_differences(
            pts in proptest::collection::vec(-1.0f64..1.0, 16),
            c in 0.0f64..0.1,
        ) {
            let env = Env2D::default();
            let mut g = vec![0.0; pts.len()];
            clearance_cost(&env, &pts, c, Some(&mut g)).unwrap();
            let h = 1e-6;
            for i in 0..pts.len() {
                let (mut a, mut b) = (pts.clone(), pts.clone());
                a[i] += h;
                b[i] -= h;
                let fd = (clearance_cost(&env, &a, c, None).unwrap()
                    - clearance_cost(&env, &b, c, None).unwrap())
                    / (2.0 * h);
                // The nearest obstacle changes on a set of measure zero (ties); a tie inside
                // the step shows as a jump, never as a smooth mismatch.
                prop_assert!((fd - g[i]).abs() < 1e-5 + 1e-3 * g[i].abs(), "{i}: {fd} vs {}", g[i]);
            }
        }

        /// Where every waypoint has at least `c` of clearance beyond the margin the cost, its
        /// gradient and the push are exactly zero.
        #[test]
        fn the_cost_is_exactly_zero_where_every_waypoint_is_clear(
            pts in proptest::collection::vec(-1.0f64..1.0, 2..40),
            c in 0.0f64..0.1,
        ) {
            let env = Env2D::default();
            let clear: Vec<f64> = pts
                .chunks_exact(2)
                .filter(|q| env.signed_distance(q) >= env.margin + c)
                .flatten()
                .copied()
                .collect();
            prop_assume!(!clear.is_empty());
            let mut g = vec![1.0; clear.len()];
            prop_assert_eq!(clearance_cost(&env, &clear, c, Some(&mut g)).unwrap(), 0.0);
            prop_assert!(g.iter().all(|v| *v == 0.0));
            let mut p = vec![1.0; clear.len()];
            prop_assert_eq!(clearance_push(&env, &clear, &[1.0, 1.0], c, &mut p).unwrap(), 0);
            prop_assert!(p.iter().all(|v| *v == 0.0));
        }

        /// A pushed waypoint of a single circle lands exactly at clearance `δ + c` (the circle's
        /// signed distance is linear along the normal).
        #[test]
        fn a_push_out_of_one_circle_lands_on_the_target_clearance(
            x in -0.19f64..0.19,
            y in -0.19f64..0.19,
            c in 0.0f64..0.1,
        ) {
            let env = one_circle();
            // Inside the circle (and off its centre, where the normal is undefined).
            prop_assume!(x.hypot(y) > 1e-3 && x.hypot(y) < 0.2);
            let mut p = [0.0; 2];
            prop_assert_eq!(clearance_push(&env, &[x, y], &[1.0, 1.0], c, &mut p).unwrap(), 1);
            let after = env.signed_distance(&[x + p[0], y + p[1]]);
            prop_assert!((after - (env.margin + c)).abs() < 1e-12, "{after}");
        }
    }

    #[test]
    fn the_arms_gradient_matches_finite_differences() {
        use rand::{Rng, SeedableRng};
        let checker = crate::ShelfChecker::gen3().unwrap();
        let (lo, hi) = (checker.lower().to_vec(), checker.upper().to_vec());
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut checked = 0;
        for _ in 0..400 {
            let q: Vec<f64> = lo
                .iter()
                .zip(&hi)
                .map(|(a, b)| rng.gen_range(a.max(-3.0)..b.min(3.0)))
                .collect();
            // A large clearance so that the cost is active at most configurations.
            let c = 0.3;
            let mut g = vec![0.0; q.len()];
            let cost = clearance_cost(&checker, &q, c, Some(&mut g)).unwrap();
            if cost == 0.0 {
                continue;
            }
            let h = 1e-6;
            let fd: Vec<f64> = (0..q.len())
                .map(|j| {
                    let (mut a, mut b) = (q.clone(), q.clone());
                    a[j] += h;
                    b[j] -= h;
                    (clearance_cost(&checker, &a, c, None).unwrap()
                        - clearance_cost(&checker, &b, c, None).unwrap())
                        / (2.0 * h)
                })
                .collect();
            // Skip configurations where the closest pair changes within the step (a kink).
            let kink = fd
                .iter()
                .zip(&g)
                .any(|(f, a)| (f - a).abs() > 1e-3 * (1.0 + a.abs()));
            if kink {
                continue;
            }
            for (f, a) in fd.iter().zip(&g) {
                assert!((f - a).abs() < 1e-5 * (1.0 + a.abs()), "{f} vs {a}");
            }
            checked += 1;
        }
        assert!(
            checked >= 100,
            "only {checked} smooth configurations checked"
        );
    }
}
