//! Repair of a motion that is in collision: a free reference is built by re-routing each
//! colliding stretch with RRT-Connect, and the SQP smoother ([`smooth_sqp`]) then smooths it.
//!
//! Why not smooth the colliding motion directly: [`smooth_sqp`] linearises the obstacles at
//! its reference, and a reference sample deep inside an obstacle gives half-spaces that push
//! neighbouring samples out through opposite faces, so the SQP stalls ("still in collision").
//! From a free reference every linearisation is taken from the route's own side.
//!
//! The reference: every maximal run of colliding segments is bracketed by the nearest waypoints
//! `q_a` before and `q_b` after it that have the clearance the SQP asks for (margin + buffer);
//! RRT-Connect plans `q_a → q_b` at that clearance (routes at the bare margin hug the obstacles
//! and made the SQP stall), falling back to the bare margin when that fails; greedy
//! shortcutting straightens it, and the detour replaces the run. The spliced polyline is then
//! resampled at `L` points equally spaced in arc length, so a long detour gets enough samples
//! (smoothing redistributes the timing anyway: its `Σ‖Δ²q‖²` term prefers even spacing).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::checker::{first_collision, segment_is_free, Inflated};
use crate::rrt::{rrt_connect, shortcut_greedy};
use crate::sqp::smooth_sqp;
use crate::{CollisionChecker, RepairConfig, WorldError};

/// A collision-free reference for positions `q` (`L × d` flat, checker coordinates) with the
/// same endpoints, built as the [module docs](self) describe. A motion that is already free
/// is returned unchanged. Errors: a shape that is not `L × d` with `L ≥ 2`, a start or goal in
/// collision, or an RRT-Connect that finds no detour within its budget.
pub fn detour_reference<C: CollisionChecker + ?Sized>(
    checker: &C,
    q: &[f64],
    cfg: &RepairConfig,
    seed: u64,
) -> Result<Vec<f64>, WorldError> {
    // Routes planned at the bare margin hug the obstacles (clearance ≈ δ), where the SQP,
    // which asks for δ + b, stalls (seen on RobotPointMass). So the stretches that collide
    // (at the margin) are re-routed at the margin raised by b, between waypoints that have
    // that clearance; endpoints too near an obstacle or a gap narrower than that fall back to
    // routing at the margin.
    let inflated = Inflated {
        inner: checker,
        extra: cfg.clearance_buffer,
    };
    route_around(checker, &inflated, q, cfg, seed)
        .or_else(|_| route_around(checker, checker, q, cfg, seed))
}

/// Re-routes the stretches of `q` that collide for `detect` by RRT-Connect and shortcuts
/// that are free for `route` (the same checker or a more cautious one).
fn route_around<C: CollisionChecker + ?Sized, R: CollisionChecker + ?Sized>(
    detect: &C,
    route: &R,
    q: &[f64],
    cfg: &RepairConfig,
    seed: u64,
) -> Result<Vec<f64>, WorldError> {
    let d = detect.dof();
    if d == 0 || !q.len().is_multiple_of(d) || q.len() < 2 * d {
        return Err(WorldError::InvalidConfig(format!(
            "a motion of {} numbers is not L ≥ 2 waypoints of dimension {d}",
            q.len()
        )));
    }
    let len = q.len() / d;
    let point = |l: usize| &q[l * d..(l + 1) * d];
    for (what, l) in [("start", 0), ("goal", len - 1)] {
        if !route.is_free(point(l)) {
            return Err(WorldError::InvalidConfig(format!(
                "the motion's {what} is in collision: nothing to route from"
            )));
        }
    }
    let res = cfg.rrt.resolution;
    let segment_free = |l: usize| segment_is_free(detect, point(l), point(l + 1), res);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut polyline: Vec<Vec<f64>> = vec![point(0).to_vec()];
    let mut changed = false;
    let mut l = 0;
    while l + 1 < len {
        if segment_free(l) {
            polyline.push(point(l + 1).to_vec());
            l += 1;
            continue;
        }
        // `q_a` = the last polyline vertex free for `route` (backing up over the motion's
        // waypoints that are too near; the start is free); `q_b` = the next waypoint after
        // the colliding segment that is free for `route`.
        while polyline.len() > 1 && !route.is_free(&polyline[polyline.len() - 1]) {
            polyline.pop();
        }
        let mut b = l + 1;
        while b + 1 < len && !route.is_free(point(b)) {
            b += 1;
        }
        let a = polyline[polyline.len() - 1].clone();
        let detour = rrt_connect(route, &a, point(b), &cfg.rrt, &mut rng)?;
        // The detour starts at `q_a`, already the polyline's last vertex.
        polyline.extend(shortcut_greedy(route, &detour, res).into_iter().skip(1));
        changed = true;
        l = b;
    }
    if !changed {
        return Ok(q.to_vec());
    }
    Ok(resample_by_arc_length(&polyline, len))
}

/// [`detour_reference`] then [`smooth_sqp`] from it: a collision-free motion (`L × d` flat)
/// near `q` with the same endpoints, and the SQP rounds used (0: the SQP failed and the free
/// detour polyline itself is returned).
pub fn repair_by_detour<C: CollisionChecker + ?Sized>(
    checker: &C,
    q: &[f64],
    cfg: &RepairConfig,
    seed: u64,
) -> Result<(Vec<f64>, usize), WorldError> {
    let reference = detour_reference(checker, q, cfg, seed)?;
    match smooth_sqp(checker, &reference, cfg) {
        Ok(smoothed) => Ok(smoothed),
        // The detour polyline itself is a feasible (if kinked) motion when its resampled
        // chords are free too: better than no repair, and the planner smooths it further
        // where it can.
        Err(e) => match first_collision(checker, &reference)? {
            None => Ok((reference, 0)),
            Some(_) => Err(e),
        },
    }
}

/// `n ≥ 2` points equally spaced in arc length along a polyline of at least one vertex, the
/// first and last exactly its ends (flat, sample-major).
fn resample_by_arc_length(polyline: &[Vec<f64>], n: usize) -> Vec<f64> {
    let dist = |a: &[f64], b: &[f64]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y) * (x - y))
            .sum::<f64>()
            .sqrt()
    };
    // cumulative[k] = arc length from vertex 0 to vertex k.
    let mut cumulative = vec![0.0];
    for w in polyline.windows(2) {
        cumulative.push(cumulative[cumulative.len() - 1] + dist(&w[0], &w[1]));
    }
    let last = polyline.len() - 1;
    let total = cumulative[last];
    let mut out = Vec::with_capacity(n * polyline[0].len());
    let mut seg = 0;
    for i in 0..n {
        if last == 0 || i + 1 == n {
            out.extend_from_slice(&polyline[if i == 0 { 0 } else { last }]);
            continue;
        }
        let s = total * i as f64 / (n - 1) as f64;
        while seg + 1 < last && cumulative[seg + 1] < s {
            seg += 1;
        }
        let span = cumulative[seg + 1] - cumulative[seg];
        let t = if span > 0.0 {
            ((s - cumulative[seg]) / span).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let (p, r) = (&polyline[seg], &polyline[seg + 1]);
        out.extend(p.iter().zip(r).map(|(a, b)| a + t * (b - a)));
    }
    out
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::checker::trajectory_is_free;
    use crate::EnvKind;

    /// `n` points on the segment from `a` to `b`, flat (`n × 2`).
    pub(crate) fn line(a: [f64; 2], b: [f64; 2], n: usize) -> Vec<f64> {
        (0..n)
            .flat_map(|l| {
                let t = l as f64 / (n - 1) as f64;
                [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]
            })
            .collect()
    }

    #[test]
    fn arc_length_resampling_spaces_points_evenly() {
        // An L-shaped polyline of length 2: five points at arc lengths 0, ½, 1, 1½, 2.
        let poly = vec![vec![0.0, 0.0], vec![1.0, 0.0], vec![1.0, 1.0]];
        let r = resample_by_arc_length(&poly, 5);
        let want = [0.0, 0.0, 0.5, 0.0, 1.0, 0.0, 1.0, 0.5, 1.0, 1.0];
        for (a, b) in r.iter().zip(want) {
            assert!((a - b).abs() < 1e-12, "{r:?}");
        }
    }

    #[test]
    fn a_straight_line_through_an_obstacle_is_rerouted_and_smoothed() {
        // EnvSimple2D has a circle of radius 0.125 at (0.33135, 0.62881): a line through its
        // centre collides; the repair must be free, keep the endpoints and stay near the line.
        let env = EnvKind::Simple.build();
        let q = line([0.15, 0.62881], [0.55, 0.62881], 64);
        assert!(!trajectory_is_free(&env, &q).unwrap());
        let cfg = RepairConfig {
            smoothing_weight: 1e-2,
            ..RepairConfig::default()
        };
        // Straight through the centre: the SQP from the motion itself stalls (the reason this
        // module exists).
        assert!(smooth_sqp(&env, &q, &cfg).is_err());
        let reference = detour_reference(&env, &q, &cfg, 0).unwrap();
        // Routed at the margin raised by the buffer, so the SQP starts where its half-spaces
        // already hold and succeeds (a route at the bare margin made it stall).
        let want = env.margin() + cfg.clearance_buffer;
        let least = reference
            .chunks(2)
            .map(|p| env.clearance(p))
            .fold(f64::INFINITY, f64::min);
        assert!(least > want, "reference clearance {least} ≤ {want}");
        let (fixed, rounds) = repair_by_detour(&env, &q, &cfg, 0).unwrap();
        assert!(rounds > 0, "the SQP from the detour succeeds");
        assert!(trajectory_is_free(&env, &fixed).unwrap());
        assert_eq!((&fixed[..2], &fixed[126..]), (&q[..2], &q[126..]));
        let far = fixed
            .chunks(2)
            .map(|p| (p[0] - 0.33135f64).hypot(p[1] - 0.62881))
            .fold(0.0f64, f64::max);
        assert!(far < 0.45, "the repair wandered off (max distance {far})");
        // Deterministic for a seed.
        assert_eq!(repair_by_detour(&env, &q, &cfg, 0).unwrap().0, fixed);
    }

    #[test]
    fn when_the_sqp_fails_the_free_detour_itself_is_returned() {
        // Asking the SQP for a clearance the endpoints cannot have (0.3 beyond the margin, while
        // the start is 0.18 from the circle's centre) makes it fail; the detour only needs the
        // margin, so its free polyline is the answer then.
        let env = EnvKind::Simple.build();
        let q = line([0.15, 0.62881], [0.55, 0.62881], 64);
        let cfg = RepairConfig {
            clearance_buffer: 0.3,
            sqp_rounds: 2,
            ..RepairConfig::default()
        };
        let reference = detour_reference(&env, &q, &cfg, 0).unwrap();
        assert!(smooth_sqp(&env, &reference, &cfg).is_err());
        let (fixed, rounds) = repair_by_detour(&env, &q, &cfg, 0).unwrap();
        assert_eq!(rounds, 0);
        assert_eq!(fixed, reference);
        assert!(trajectory_is_free(&env, &fixed).unwrap());
    }

    #[test]
    fn a_free_motion_is_its_own_reference_and_bad_input_is_an_error() {
        let env = EnvKind::Simple.build();
        let q = line([-0.95, -0.95], [-0.95, -0.7], 16);
        assert!(trajectory_is_free(&env, &q).unwrap());
        let cfg = RepairConfig::default();
        assert_eq!(detour_reference(&env, &q, &cfg, 0).unwrap(), q);
        assert!(detour_reference(&env, &q[..3], &cfg, 0).is_err());
        // Start inside the circle at (-0.43378, 0.33346).
        let inside = line([-0.43378, 0.33346], [0.0, 0.0], 16);
        assert!(detour_reference(&env, &inside, &cfg, 0).is_err());
    }
}
