//! The collision-checker abstraction every planner of xflowmp is generic over (the expert
//! planner, the learned planner's checks, guidance and repair), and the trajectory check of
//! design §8.
//!
//! A checker knows its dimension `d`, box bounds `[lower, upper]` (workspace or joint limits), a
//! margin `δ`, and a clearance `φ(q)` (signed distance to the nearest obstacle, in whatever
//! metric the robot has: for a point robot the exact Euclidean one, for an arm the minimum over
//! its collision spheres). A configuration is free when it is inside the bounds and `φ(q) > δ`.
//! RobotPointMass implements it with exact gradients; the Kinova arm can implement only
//! [`CollisionChecker::clearance`] and inherit a finite-difference gradient.

use crate::WorldError;

/// Number of points interpolated strictly inside each segment of a trajectory by the collision
/// check of design §8 (MPD's protocol).
pub const INTERPOLATED_POINTS: usize = 5;

/// What the planner needs to know about a robot among obstacles.
pub trait CollisionChecker: Sync {
    /// Dimension `d` of the configuration space.
    fn dof(&self) -> usize;
    /// Lower bounds of the configuration box.
    fn lower(&self) -> &[f64];
    /// Upper bounds of the configuration box.
    fn upper(&self) -> &[f64];
    /// Collision margin `δ`: free means `φ(q) > δ`.
    fn margin(&self) -> f64;
    /// Clearance `φ(q)`: signed distance to the nearest obstacle (negative inside).
    fn clearance(&self, q: &[f64]) -> f64;

    /// Clearance and its gradient `∇φ(q)` written into `grad`. The default is central finite
    /// differences with step `10⁻⁶`, `∂φ/∂q_j ≈ (φ(q + h e_j) − φ(q − h e_j))/2h`; override it
    /// when an exact gradient is known.
    fn clearance_grad(&self, q: &[f64], grad: &mut [f64]) -> f64 {
        let h = 1e-6;
        let mut x = q.to_vec();
        for j in 0..q.len() {
            x[j] = q[j] + h;
            let fp = self.clearance(&x);
            x[j] = q[j] - h;
            let fm = self.clearance(&x);
            x[j] = q[j];
            grad[j] = (fp - fm) / (2.0 * h);
        }
        self.clearance(q)
    }

    /// `φ(q) > t`. Checkers with an early-exit test (stop at the first pair closer than `t`)
    /// override it; the predicate must stay `clearance(q) > t`.
    fn clearance_exceeds(&self, q: &[f64], t: f64) -> bool {
        self.clearance(q) > t
    }

    /// [`CollisionChecker::clearance_exceeds`] of each configuration of `qs` (`n × d`,
    /// row-major) into `out` (the first `n` entries). Checkers that answer a batch faster than
    /// point by point (the planar one, whose obstacles are tested against many points at once)
    /// override it; the answers must stay `clearance(q) > t`.
    fn clearance_exceeds_each(&self, qs: &[f64], t: f64, out: &mut [bool]) {
        for (q, o) in qs.chunks_exact(self.dof().max(1)).zip(out) {
            *o = self.clearance_exceeds(q, t);
        }
    }

    /// `true` when `q` lies inside the bounds (inclusive).
    fn in_bounds(&self, q: &[f64]) -> bool {
        q.iter()
            .zip(self.lower().iter().zip(self.upper()))
            .all(|(v, (lo, hi))| *v >= *lo && *v <= *hi)
    }

    /// `true` when `q` is inside the bounds and `φ(q) > δ`.
    fn is_free(&self, q: &[f64]) -> bool {
        self.in_bounds(q) && self.clearance_exceeds(q, self.margin())
    }

    /// [`CollisionChecker::is_free`] of each configuration of `qs` (`n × d`, row-major) into
    /// `out` (the first `n` entries); overridden where a batch is faster, with the same
    /// answers.
    fn is_free_each(&self, qs: &[f64], out: &mut [bool]) {
        for (q, o) in qs.chunks_exact(self.dof().max(1)).zip(out) {
            *o = self.is_free(q);
        }
    }
}

/// [`CollisionChecker::is_free_each`] of a checker whose `is_free` is the trait's own
/// `in_bounds(q) && clearance_exceeds(q, margin)`, from its batched `clearance_exceeds_each`.
pub(crate) fn free_from_batched_clearance<C: CollisionChecker + ?Sized>(
    checker: &C,
    qs: &[f64],
    out: &mut [bool],
) {
    checker.clearance_exceeds_each(qs, checker.margin(), out);
    for (q, o) in qs.chunks_exact(checker.dof().max(1)).zip(out) {
        *o = *o && checker.in_bounds(q);
    }
}

/// `inner` with its margin raised by `extra ≥ 0`: free only where `φ(q) > δ + extra`. Routes
/// planned through it keep the clearance the SQP smoother asks for (`δ + b`), so its
/// half-spaces start from points that already satisfy them.
pub struct Inflated<'a, C: ?Sized> {
    /// The checker.
    pub inner: &'a C,
    /// Added margin.
    pub extra: f64,
}

impl<C: CollisionChecker + ?Sized> CollisionChecker for Inflated<'_, C> {
    fn dof(&self) -> usize {
        self.inner.dof()
    }
    fn lower(&self) -> &[f64] {
        self.inner.lower()
    }
    fn upper(&self) -> &[f64] {
        self.inner.upper()
    }
    fn margin(&self) -> f64 {
        self.inner.margin() + self.extra
    }
    fn clearance(&self, q: &[f64]) -> f64 {
        self.inner.clearance(q)
    }
    fn clearance_grad(&self, q: &[f64], grad: &mut [f64]) -> f64 {
        self.inner.clearance_grad(q, grad)
    }
    fn clearance_exceeds(&self, q: &[f64], t: f64) -> bool {
        self.inner.clearance_exceeds(q, t)
    }
    fn clearance_exceeds_each(&self, qs: &[f64], t: f64, out: &mut [bool]) {
        self.inner.clearance_exceeds_each(qs, t, out)
    }
    // Its `is_free` is the trait's own, over the raised margin.
    fn is_free_each(&self, qs: &[f64], out: &mut [bool]) {
        free_from_batched_clearance(self, qs, out)
    }
}

/// `true` when the straight segment `a → b` is free, checked at both ends and at points no
/// further apart than `resolution` (so a planner's long edges are checked densely).
pub fn segment_is_free<C: CollisionChecker + ?Sized>(
    checker: &C,
    a: &[f64],
    b: &[f64],
    resolution: f64,
) -> bool {
    let len: f64 = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt();
    let n = ((len / resolution).ceil() as usize).max(1);
    let mut p = vec![0.0; a.len()];
    (0..=n).all(|i| {
        let t = i as f64 / n as f64;
        for ((pj, x), y) in p.iter_mut().zip(a).zip(b) {
            *pj = x + t * (y - x);
        }
        checker.is_free(&p)
    })
}

/// The trajectory check of design §8 on positions stored row by row (`L × d`, flat): every
/// waypoint and [`INTERPOLATED_POINTS`] equally spaced points strictly inside every segment must
/// be free (inside the bounds, clearance above the margin). Returns the index of the first
/// segment (or final waypoint) in collision, `None` when the trajectory is free.
pub fn first_collision<C: CollisionChecker + ?Sized>(
    checker: &C,
    positions: &[f64],
) -> Result<Option<usize>, WorldError> {
    let d = checker.dof();
    if d == 0 || !positions.len().is_multiple_of(d) || positions.is_empty() {
        return Err(WorldError::InvalidConfig(format!(
            "trajectory of {} numbers is not a whole number of {d}-dimensional waypoints",
            positions.len()
        )));
    }
    let n = positions.len() / d;
    // The check points in order (waypoint l, then the points inside segment l), a block of
    // segments at a time: one batch query per block ([`CollisionChecker::is_free_each`]),
    // small enough that a collision early in the motion is found without checking the rest.
    let per_segment = INTERPOLATED_POINTS + 1;
    let mut points = Vec::with_capacity(CHECK_BLOCK * per_segment * d);
    let mut free = vec![false; CHECK_BLOCK * per_segment];
    for first in (0..n).step_by(CHECK_BLOCK) {
        let last = (first + CHECK_BLOCK).min(n);
        points.clear();
        for l in first..last {
            let a = &positions[l * d..(l + 1) * d];
            points.extend_from_slice(a);
            if l + 1 < n {
                let b = &positions[(l + 1) * d..(l + 2) * d];
                for i in 1..=INTERPOLATED_POINTS {
                    let t = i as f64 / (INTERPOLATED_POINTS + 1) as f64;
                    points.extend(a.iter().zip(b).map(|(x, y)| x + t * (y - x)));
                }
            }
        }
        let count = points.len() / d;
        checker.is_free_each(&points, &mut free[..count]);
        let hit = free[..count].iter().position(|free| !free);
        if let Some(k) = hit {
            return Ok(Some(first + k / per_segment));
        }
    }
    Ok(None)
}

/// Segments per batch query of [`first_collision`].
const CHECK_BLOCK: usize = 8;

/// `true` when [`first_collision`] finds nothing.
pub fn trajectory_is_free<C: CollisionChecker + ?Sized>(
    checker: &C,
    positions: &[f64],
) -> Result<bool, WorldError> {
    Ok(first_collision(checker, positions)?.is_none())
}

/// Checks that a task endpoint has the checker's dimension, is finite, inside the bounds and
/// free; the typed error says which of these fails.
pub fn check_endpoint<C: CollisionChecker + ?Sized>(
    checker: &C,
    what: &'static str,
    q: &[f64],
) -> Result<(), WorldError> {
    if q.len() != checker.dof() {
        return Err(WorldError::DimensionMismatch {
            what,
            expected: checker.dof(),
            got: q.len(),
        });
    }
    if q.iter().any(|v| !v.is_finite()) {
        return Err(WorldError::NonFinite(what));
    }
    if !checker.in_bounds(q) {
        return Err(WorldError::OutOfBounds {
            what,
            point: q.to_vec(),
            lower: checker.lower().to_vec(),
            upper: checker.upper().to_vec(),
        });
    }
    let clearance = checker.clearance(q);
    if clearance <= checker.margin() {
        return Err(WorldError::InCollision {
            what,
            point: q.to_vec(),
            clearance,
            margin: checker.margin(),
        });
    }
    Ok(())
}
