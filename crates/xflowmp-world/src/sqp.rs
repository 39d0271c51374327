//! SQP smoothing and repair of a motion among obstacles, over any [`CollisionChecker`].
//!
//! A motion `q` (`L × d` flat, the checker's coordinates) is optimised with its endpoints
//! fixed: minimum acceleration `Σ‖Δ²q‖² + w‖q − q_ref‖²` ([`smooth_sqp`], the expert planner's
//! smoother) or minimum change of shape `Σ‖Δ²(q − q_ref)‖² + w‖q − q_ref‖²` ([`repair_sqp`]),
//! within the bounds and linearised obstacle half-spaces
//! `∇φ(q̄_l)·q_l ≥ δ + b − φ(q̄_l) + ∇φ(q̄_l)·q̄_l` added round after round until the motion
//! passes the collision check of design §8. The `_within_velocity` variants also hold velocity
//! limits in every QP. Settings: [`RepairConfig`].

use xflowmp_limits::{Endpoints, HalfSpace, Limits, SmoothingProblem, Smoothness};

use crate::checker::first_collision;
use crate::{CollisionChecker, RepairConfig, WorldError};

/// SQP smoothing of a collision-free reference `q_ref` (`L × d` flat) with endpoints fixed
/// (formulas in the [module docs](self)). Returns the first iterate that passes the collision
/// check of design §8, or an error after `cfg.sqp_rounds` rounds.
///
/// Half-spaces accumulate over rounds. Each linearises the signed distance of the nearest
/// obstacle, which is convex for a convex obstacle, so a half-space never cuts away a point
/// that is free of that obstacle by `δ + b`.
pub fn smooth_sqp<C: CollisionChecker + ?Sized>(
    checker: &C,
    q_ref: &[f64],
    cfg: &RepairConfig,
) -> Result<(Vec<f64>, usize), WorldError> {
    sqp(checker, q_ref, cfg, Smoothness::Absolute, None)
}

/// The SQP of [`smooth_sqp`] for repairing a smooth motion `q_ref` that collides: the same
/// half-spaces and check, but the objective `Σ‖Δ²(q − q_ref)‖² + w‖q − q_ref‖²`
/// ([`Smoothness::Deviation`]) keeps the motion's own shape and spreads the change the
/// obstacles force over `≈ (16/w)^¼` samples. ([`smooth_sqp`]'s `Σ‖Δ²q‖²` would instead
/// flatten the whole motion at small `w`, and at large `w` bend it sharply at the
/// constrained samples alone.)
pub fn repair_sqp<C: CollisionChecker + ?Sized>(
    checker: &C,
    q_ref: &[f64],
    cfg: &RepairConfig,
) -> Result<(Vec<f64>, usize), WorldError> {
    sqp(checker, q_ref, cfg, Smoothness::Deviation, None)
}

/// [`repair_sqp`] for a robot with velocity limits: every QP also holds `|D₁q| ≤ v_max`
/// (one bound per coordinate, in the checker's units per unit of normalised time `u`, i.e. the
/// physical limit times the motion's duration `T`; `D₁` has step `1/(L−1)`) and the position
/// bounds, from the first round. Without them a repair that pushes an arm out of an obstacle
/// over a few samples can leave it clear but too fast, and the motion stays infeasible.
pub fn repair_sqp_within_velocity<C: CollisionChecker + ?Sized>(
    checker: &C,
    q_ref: &[f64],
    cfg: &RepairConfig,
    v_max: &[f64],
) -> Result<(Vec<f64>, usize), WorldError> {
    if v_max.len() != checker.dof() || v_max.iter().any(|v| v.is_nan() || *v <= 0.0) {
        return Err(WorldError::InvalidConfig(format!(
            "repair velocity limits {v_max:?}: need {} values > 0",
            checker.dof()
        )));
    }
    sqp(checker, q_ref, cfg, Smoothness::Deviation, Some(v_max))
}

/// [`smooth_sqp`] (objective `Σ‖Δ²q‖² + w‖q − q_ref‖²`) with the velocity limits and position
/// bounds of [`repair_sqp_within_velocity`] in every QP: slowing down a free but too-fast motion
/// `q_ref`. Smoothing the motion itself, rather than its deviation, rounds off the fast
/// stretch's sharp bend instead of clipping its speed at the bound, which would leave the bend
/// and add a jerk at every corner of the clipped stretch.
pub fn smooth_sqp_within_velocity<C: CollisionChecker + ?Sized>(
    checker: &C,
    q_ref: &[f64],
    cfg: &RepairConfig,
    v_max: &[f64],
) -> Result<(Vec<f64>, usize), WorldError> {
    sqp(checker, q_ref, cfg, Smoothness::Absolute, Some(v_max))
}

fn sqp<C: CollisionChecker + ?Sized>(
    checker: &C,
    q_ref: &[f64],
    cfg: &RepairConfig,
    smoothness: Smoothness,
    v_max: Option<&[f64]>,
) -> Result<(Vec<f64>, usize), WorldError> {
    let d = checker.dof();
    let len = q_ref.len() / d;
    let want = checker.margin() + cfg.clearance_buffer;
    let limits = Limits {
        lower: checker.lower().to_vec(),
        upper: checker.upper().to_vec(),
        v_max: v_max.map_or_else(|| vec![f64::INFINITY; d], <[f64]>::to_vec),
        a_max: vec![f64::INFINITY; d],
        j_max: None,
    };
    let mut problem = SmoothingProblem {
        len,
        dof: d,
        dt: 1.0 / (len as f64 - 1.0),
        q_ref: q_ref.to_vec(),
        weight: cfg.smoothing_weight,
        endpoints: Endpoints {
            start: q_ref[..d].to_vec(),
            goal: q_ref[(len - 1) * d..].to_vec(),
        },
        // Bounds cost two rows per variable; they are added only once an iterate leaves them,
        // unless there are velocity limits to hold from the start.
        limits: v_max.is_some().then(|| limits.clone()),
        halfspaces: Vec::new(),
        smoothness,
        // The repair's QP has no acceleration limit to stop a zigzag under the velocity bound.
        forward_velocity: v_max.is_some(),
    };
    let mut bounds_added = v_max.is_some();
    let mut grad = vec![0.0; d];
    let mut q = q_ref.to_vec();
    let mut last = String::from("no round ran");
    for round in 1..=cfg.sqp_rounds {
        let before = problem.halfspaces.len();
        // Round 1 linearises at the (free) reference every sample near an obstacle; later
        // rounds only the samples the last solve left too close.
        let reach = if round == 1 {
            want + cfg.influence
        } else {
            want
        };
        for l in 1..len - 1 {
            let p = &q[l * d..(l + 1) * d];
            if checker.clearance(p) >= reach {
                continue;
            }
            // Linearise where the way from the reference sample to the iterate first comes
            // within `want` of an obstacle: that obstacle, seen from the route's side, so the
            // half-space keeps the route's way around it (linearising inside an obstacle
            // could push the sample out through the far face).
            let base = entry_point(checker, &q_ref[l * d..(l + 1) * d], p, want);
            let phi = checker.clearance_grad(&base, &mut grad);
            let norm: f64 = grad.iter().map(|g| g * g).sum::<f64>().sqrt();
            if norm > 1e-9 {
                let n: Vec<f64> = grad.iter().map(|g| g / norm).collect();
                let nb: f64 = n.iter().zip(&base).map(|(a, b)| a * b).sum();
                problem.halfspaces.push(HalfSpace {
                    sample: l,
                    normal: n,
                    // φ(q) ≈ φ(b) + ∇φ·(q − b) ≥ want, divided by |∇φ| (≠ 1 for an arm's
                    // clearance in joint space): n·q ≥ (want − φ)/|∇φ| + n·b.
                    offset: (want - phi) / norm + nb,
                });
            }
        }
        let out = q.chunks_exact(d).any(|p| !checker.in_bounds(p));
        if out && !bounds_added {
            problem.limits = Some(limits.clone());
            bounds_added = true;
        } else if round > 1 && problem.halfspaces.len() == before {
            // Nothing new to linearise and the bounds are in force: the check failed on
            // points between samples that no half-space of a sample catches.
            break;
        }
        q = problem
            .solve()
            .map_err(|e| WorldError::Smoothing(e.to_string()))?;
        match first_collision(checker, &q)? {
            None => return Ok((q, round)),
            Some(l) => last = format!("round {round}: collision at segment {l}"),
        }
    }
    Err(WorldError::Smoothing(format!(
        "still in collision after {} SQP rounds ({last})",
        cfg.sqp_rounds
    )))
}

/// The point of the segment `a → b` where the clearance first drops below `want`, walking
/// from `a` (found by bisection after a coarse scan); `a` itself when it is already that close,
/// `b` when the whole segment keeps `want`.
fn entry_point<C: CollisionChecker + ?Sized>(
    checker: &C,
    a: &[f64],
    b: &[f64],
    want: f64,
) -> Vec<f64> {
    let at = |t: f64| -> Vec<f64> { a.iter().zip(b).map(|(x, y)| x + t * (y - x)).collect() };
    if checker.clearance(a) < want {
        return a.to_vec();
    }
    let steps = 8;
    let mut lo = 0.0;
    for i in 1..=steps {
        let t = i as f64 / steps as f64;
        if checker.clearance(&at(t)) < want {
            let mut hi = t;
            for _ in 0..20 {
                let mid = 0.5 * (lo + hi);
                if checker.clearance(&at(mid)) < want {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            return at(lo);
        }
        lo = t;
    }
    b.to_vec()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::checker::trajectory_is_free;
    use crate::repair::tests::line;
    use crate::EnvKind;

    #[test]
    fn the_repair_sqp_keeps_a_wiggly_motions_shape_where_the_experts_sqp_flattens_it() {
        // A wiggly motion across EnvSimple2D that clips the circle at (0.33135, 0.62881)
        // (radius 0.125) 0.1 from its centre. At w = 1e-3 the repair's change spreads over
        // ≈ (16/w)^¼ ≈ 11 samples around the clipped stretch.
        let env = EnvKind::Simple.build();
        let n = 128;
        let q: Vec<f64> = line([0.1, 0.73], [0.6, 0.73], n)
            .chunks(2)
            .enumerate()
            .flat_map(|(l, p)| {
                let u = l as f64 / (n - 1) as f64;
                [p[0], p[1] + 0.01 * (20.0 * std::f64::consts::PI * u).sin()]
            })
            .collect();
        assert!(!trajectory_is_free(&env, &q).unwrap());
        let cfg = RepairConfig {
            smoothing_weight: 1e-3,
            ..RepairConfig::default()
        };
        // Largest change over the first and last eighth, away from the obstacle.
        let far_change = |r: &[f64]| {
            r.chunks(2)
                .zip(q.chunks(2))
                .enumerate()
                .filter(|(l, _)| *l < n / 8 || *l >= n - n / 8)
                .map(|(_, (a, b))| (a[0] - b[0]).hypot(a[1] - b[1]))
                .fold(0.0f64, f64::max)
        };
        let (kept, _) = repair_sqp(&env, &q, &cfg).unwrap();
        assert!(trajectory_is_free(&env, &kept).unwrap());
        assert_eq!((&kept[..2], &kept[2 * n - 2..]), (&q[..2], &q[2 * n - 2..]));
        let (flat, _) = smooth_sqp(&env, &q, &cfg).unwrap();
        let (k, f) = (far_change(&kept), far_change(&flat));
        // The wiggle (amplitude 0.01, 10 periods) is all but removed by the experts' SQP.
        assert!(
            k < 0.003 && f > 0.008,
            "far from the obstacle: repair moved {k}, smoothing {f}"
        );
    }

    #[test]
    fn a_repair_within_velocity_limits_stays_below_them() {
        // A straight line at y = 0.73 across EnvSimple2D, 0.101 from the centre of the circle
        // at (0.33135, 0.62881) of radius 0.125: at w = 1e-4 the free repair bends it away
        // over a short stretch, faster than the line's own speed 0.5 (per unit of u).
        let env = EnvKind::Simple.build();
        let n = 128;
        let q = line([0.1, 0.73], [0.6, 0.73], n);
        let cfg = RepairConfig {
            smoothing_weight: 1e-4,
            ..RepairConfig::default()
        };
        let d1 = xflowmp_limits::DiffOperator::velocity(n, 1.0 / (n as f64 - 1.0));
        let top_speed = |r: &[f64]| {
            (0..2)
                .map(|j| {
                    let col: Vec<f64> = r.iter().skip(j).step_by(2).copied().collect();
                    d1.apply(&col)
                        .unwrap()
                        .iter()
                        .fold(0.0f64, |m, v| m.max(v.abs()))
                })
                .fold(0.0f64, f64::max)
        };
        let (free, _) = repair_sqp(&env, &q, &cfg).unwrap();
        assert!(trajectory_is_free(&env, &free).unwrap());
        let v_max = 0.6;
        assert!(
            top_speed(&free) > v_max,
            "free repair speed {}",
            top_speed(&free)
        );
        let (held, _) = repair_sqp_within_velocity(&env, &q, &cfg, &[v_max, v_max]).unwrap();
        assert!(trajectory_is_free(&env, &held).unwrap());
        assert!(
            top_speed(&held) <= v_max * (1.0 + 1e-6),
            "{}",
            top_speed(&held)
        );
        assert_eq!(&held[..2], &q[..2]);
        assert_eq!(&held[2 * (n - 1)..], &q[2 * (n - 1)..]);
        assert!(repair_sqp_within_velocity(&env, &q, &cfg, &[v_max]).is_err());
        assert!(repair_sqp_within_velocity(&env, &q, &cfg, &[v_max, 0.0]).is_err());
    }
}
