//! The expert planner: several different collision-free routes for one task, each smoothed by
//! trajectory optimisation and time-parametrised to `L` samples.
//!
//! Per task (seeded, reproducible):
//! 1. RRT-Connect with fresh seeds ([`rrt_connect`]); every other attempt (after the first)
//!    goes through a random via point of the informed ellipse of routes up to
//!    `via_stretch` × the shortest so far, so that routes around other obstacles turn up; then
//!    greedy and random shortcutting ([`shortcut_greedy`], [`shortcut`]); routes longer than
//!    the stretch × the shortest are dropped; when the budget finds only one route class it
//!    is extended up to three times with a 1.5× larger informed set;
//! 2. routes are grouped into classes by [`route_distance`] (Hausdorff `< route_separation`:
//!    the same way around the obstacles); a route of a new class is taken at once, repeats are
//!    kept aside and used only when the attempt budget finds no further class;
//! 3. each taken route is time-parametrised with the minimum-jerk arc-length profile
//!    ([`parametrise`]) and smoothed by SQP ([`smooth_sqp`]): minimum acceleration
//!    `Σ‖Δ²q‖² + w‖q − q_ref‖²`, endpoints fixed, workspace bounds, and linearised obstacle
//!    half-spaces `∇φ(q̄_l)·q_l ≥ δ + b − φ(q̄_l) + ∇φ(q̄_l)·q̄_l` added round after round until
//!    the trajectory passes the collision check of SPEC §8.

use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use xflowmp_limits::{Endpoints, HalfSpace, Limits, SmoothingProblem, Smoothness};

use crate::checker::{check_endpoint, first_collision};
use crate::rrt::{path_length, rrt_connect, shortcut, shortcut_greedy, RrtConfig};
use crate::timing::{parametrise, route_distance};
use crate::{CollisionChecker, DataError};

/// Version of the expert planner; part of every dataset's metadata and cache file name.
pub const PLANNER_VERSION: &str = "rrtc-sqp-1";

/// Settings of the expert planner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExpertConfig {
    /// Horizon `L` of every expert.
    pub len: usize,
    /// RRT-Connect settings.
    pub rrt: RrtConfig,
    /// Shortcutting rounds per route.
    pub shortcut_rounds: usize,
    /// Two routes closer than this (Hausdorff) are the same route class.
    pub route_separation: f64,
    /// Route attempts per task are `attempt_factor · n + 4` for `n` experts.
    pub attempt_factor: usize,
    /// Tracking weight `w` of the smoothing objective.
    pub smoothing_weight: f64,
    /// Extra clearance `b` the smoother asks for beyond the margin `δ`.
    pub clearance_buffer: f64,
    /// Samples with clearance below `δ + b + influence` get a half-space.
    pub influence: f64,
    /// SQP rounds before a route is given up.
    pub sqp_rounds: usize,
    /// Via points are drawn in the ellipse of paths up to this many times the shortest route
    /// found so far (informed sampling), and longer routes are discarded.
    pub via_stretch: f64,
}

impl Default for ExpertConfig {
    fn default() -> Self {
        Self {
            len: 256,
            rrt: RrtConfig::default(),
            shortcut_rounds: 100,
            route_separation: 0.1,
            attempt_factor: 3,
            smoothing_weight: 1e-4,
            clearance_buffer: 0.015,
            influence: 0.05,
            sqp_rounds: 8,
            via_stretch: 1.8,
        }
    }
}

impl ExpertConfig {
    /// Checks every setting.
    pub fn validate(&self) -> Result<(), DataError> {
        self.rrt.validate()?;
        let pos = |v: f64| v.is_finite() && v >= 0.0;
        if self.len < 4
            || !pos(self.route_separation)
            || !pos(self.smoothing_weight)
            || !pos(self.clearance_buffer)
            || !pos(self.influence)
            || self.sqp_rounds == 0
            || !(self.via_stretch.is_finite() && self.via_stretch >= 1.0)
            || self.attempt_factor == 0
        {
            return Err(DataError::InvalidConfig(format!(
                "expert planner: need L ≥ 4 (got {}), non-negative finite separation, weight, \
                 buffer and influence, at least one SQP round and attempt factor ≥ 1",
                self.len
            )));
        }
        Ok(())
    }
}

/// One expert trajectory.
#[derive(Debug, Clone, PartialEq)]
pub struct Expert {
    /// Positions `L × d`, flat sample-major, in the checker's coordinates; the first and last
    /// samples are the task's start and goal exactly.
    pub positions: Vec<f64>,
    /// Route class within the task (0, 1, … in order of discovery).
    pub route: usize,
    /// SQP rounds the smoothing took.
    pub sqp_rounds: usize,
}

/// SQP smoothing of a collision-free reference `q_ref` (`L × d` flat) with endpoints fixed
/// (formulas in the [module docs](self)). Returns the first iterate that passes the collision
/// check of SPEC §8, or an error after `cfg.sqp_rounds` rounds.
///
/// Half-spaces accumulate over rounds. Each linearises the signed distance of the nearest
/// obstacle, which is convex for a convex obstacle, so a half-space never cuts away a point
/// that is free of that obstacle by `δ + b`.
pub fn smooth_sqp<C: CollisionChecker + ?Sized>(
    checker: &C,
    q_ref: &[f64],
    cfg: &ExpertConfig,
) -> Result<(Vec<f64>, usize), DataError> {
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
    cfg: &ExpertConfig,
) -> Result<(Vec<f64>, usize), DataError> {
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
    cfg: &ExpertConfig,
    v_max: &[f64],
) -> Result<(Vec<f64>, usize), DataError> {
    if v_max.len() != checker.dof() || v_max.iter().any(|v| v.is_nan() || *v <= 0.0) {
        return Err(DataError::InvalidConfig(format!(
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
    cfg: &ExpertConfig,
    v_max: &[f64],
) -> Result<(Vec<f64>, usize), DataError> {
    sqp(checker, q_ref, cfg, Smoothness::Absolute, Some(v_max))
}

fn sqp<C: CollisionChecker + ?Sized>(
    checker: &C,
    q_ref: &[f64],
    cfg: &ExpertConfig,
    smoothness: Smoothness,
    v_max: Option<&[f64]>,
) -> Result<(Vec<f64>, usize), DataError> {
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
            .map_err(|e| DataError::Smoothing(e.to_string()))?;
        match first_collision(checker, &q)? {
            None => return Ok((q, round)),
            Some(l) => last = format!("round {round}: collision at segment {l}"),
        }
    }
    Err(DataError::Smoothing(format!(
        "still in collision after {} SQP rounds ({last})",
        cfg.sqp_rounds
    )))
}

/// A free via point drawn uniformly from the informed set `{x : ‖x − s‖ + ‖x − g‖ ≤ c}`,
/// a prolate hyperspheroid with foci `s`, `g`: a unit-ball sample scaled by the semi-axes
/// `c/2` (along `g − s`) and `√(c² − ‖g − s‖²)/2`, then reflected onto the `g − s` axis by a
/// Householder reflection (the ball is symmetric, so a reflection serves as a rotation).
/// `None` after 100 draws that were not free.
fn informed_via<C: CollisionChecker + ?Sized, R: rand::Rng>(
    checker: &C,
    s: &[f64],
    g: &[f64],
    c: f64,
    rng: &mut R,
) -> Option<Vec<f64>> {
    let d = s.len();
    let diff: Vec<f64> = g.iter().zip(s).map(|(a, b)| a - b).collect();
    let cmin = diff.iter().map(|v| v * v).sum::<f64>().sqrt();
    if cmin <= 0.0 || c <= cmin {
        return None;
    }
    let a: Vec<f64> = diff.iter().map(|v| v / cmin).collect();
    // Householder vector v = e₁ − a (H = I − 2vvᵀ/vᵀv maps e₁ to a).
    let mut v = a.iter().map(|x| -x).collect::<Vec<f64>>();
    v[0] += 1.0;
    let vv: f64 = v.iter().map(|x| x * x).sum();
    let (r1, r2) = (0.5 * c, 0.5 * (c * c - cmin * cmin).sqrt());
    let centre: Vec<f64> = s.iter().zip(g).map(|(a, b)| 0.5 * (a + b)).collect();
    for _ in 0..100 {
        // Uniform in the unit ball: a Gaussian direction (Box–Muller) times radius U^{1/d}.
        let mut x: Vec<f64> = (0..d)
            .map(|_| {
                let (u1, u2): (f64, f64) = (rng.gen_range(f64::EPSILON..1.0), rng.gen());
                (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
            })
            .collect();
        let norm = x.iter().map(|t| t * t).sum::<f64>().sqrt().max(1e-300);
        let radius = rng.gen::<f64>().powf(1.0 / d as f64);
        x.iter_mut().for_each(|t| *t *= radius / norm);
        let mut y: Vec<f64> = x
            .iter()
            .enumerate()
            .map(|(i, t)| t * if i == 0 { r1 } else { r2 })
            .collect();
        if vv > 1e-12 {
            let dot: f64 = v.iter().zip(&y).map(|(p, q)| p * q).sum();
            for (yi, vi) in y.iter_mut().zip(&v) {
                *yi -= 2.0 * dot / vv * vi;
            }
        }
        let p: Vec<f64> = y.iter().zip(&centre).map(|(a, b)| a + b).collect();
        if checker.is_free(&p) {
            return Some(p);
        }
    }
    None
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

/// Plans up to `n` experts from `start` to `goal` (recipe in the [module docs](self)); the
/// same `seed` gives the same experts. Returns fewer than `n` only when the attempt budget ran
/// out; an error when start or goal are invalid (wrong dimension, outside the bounds, in
/// collision) or no expert at all was found.
pub fn plan_experts<C: CollisionChecker + ?Sized>(
    checker: &C,
    start: &[f64],
    goal: &[f64],
    n: usize,
    seed: u64,
    cfg: &ExpertConfig,
) -> Result<Vec<Expert>, DataError> {
    cfg.validate()?;
    check_endpoint(checker, "start", start)?;
    check_endpoint(checker, "goal", goal)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut max_attempts = cfg.attempt_factor * n + 4;
    // When the budget finds a single route class, it is extended (at most 3 times) with
    // via points from an informed set 1.5× larger each time: a second way around the
    // obstacles is worth a longer search whenever one exists.
    let mut stretch = cfg.via_stretch;
    let mut escalations = 0;
    let mut classes: Vec<Vec<Vec<f64>>> = Vec::new();
    let mut repeats: std::collections::VecDeque<(Vec<Vec<f64>>, usize)> = Default::default();
    let mut experts = Vec::with_capacity(n);
    let mut attempts = 0;
    let mut best_len = f64::INFINITY;
    let mut last_err = String::from("no attempt made");
    let smooth = |route: &[Vec<f64>], class: usize| -> Result<Expert, DataError> {
        let q_ref = parametrise(route, cfg.len);
        let (positions, rounds) = smooth_sqp(checker, &q_ref, cfg)?;
        Ok(Expert {
            positions,
            route: class,
            sqp_rounds: rounds,
        })
    };
    while experts.len() < n {
        if attempts == max_attempts && classes.len() == 1 && n > 1 && escalations < 3 {
            escalations += 1;
            stretch *= 1.5;
            max_attempts += cfg.attempt_factor * n / 2 + 4;
        }
        if attempts < max_attempts {
            attempts += 1;
            // One sub-seed per attempt keeps attempts independent of each other's draws.
            let mut sub = ChaCha8Rng::seed_from_u64(rng.next_u64());
            // Every other attempt after the first plans through a random via point of the
            // informed ellipse, so that routes around other obstacles turn up.
            let via = if (attempts % 2 == 0 || escalations > 0) && best_len.is_finite() {
                informed_via(checker, start, goal, stretch * best_len, &mut sub)
            } else {
                None
            };
            let raw = match via {
                Some(v) => rrt_connect(checker, start, &v, &cfg.rrt, &mut sub).and_then(|mut a| {
                    let b = rrt_connect(checker, &v, goal, &cfg.rrt, &mut sub)?;
                    a.extend(b.into_iter().skip(1));
                    Ok(a)
                }),
                None => rrt_connect(checker, start, goal, &cfg.rrt, &mut sub),
            };
            let raw = match raw {
                Ok(p) => p,
                Err(e) => {
                    last_err = e.to_string();
                    continue;
                }
            };
            let route = shortcut_greedy(checker, &raw, cfg.rrt.resolution);
            let route = shortcut(
                checker,
                &route,
                cfg.shortcut_rounds,
                cfg.rrt.resolution,
                &mut sub,
            );
            let len = path_length(&route);
            if len > stretch * best_len {
                // A detour outside the informed set: not a route an expert would take.
                last_err = format!("route of length {len:.3} ≫ shortest {best_len:.3}");
                continue;
            }
            best_len = best_len.min(len);
            let known = classes
                .iter()
                .position(|c| route_distance(c, &route, 64) < cfg.route_separation);
            match known {
                Some(k) => repeats.push_back((route, k)),
                None => {
                    classes.push(route.clone());
                    match smooth(&route, classes.len() - 1) {
                        Ok(e) => experts.push(e),
                        Err(e) => last_err = e.to_string(),
                    }
                }
            }
        } else if let Some((route, k)) = repeats.pop_front() {
            match smooth(&route, k) {
                Ok(e) => experts.push(e),
                Err(e) => last_err = e.to_string(),
            }
        } else {
            break;
        }
    }
    if experts.is_empty() {
        return Err(DataError::NoExpert {
            attempts,
            reason: last_err,
        });
    }
    Ok(experts)
}

/// [`plan_experts`] for a dataset slot, which needs all `n` experts of a task or another task:
/// `Err` carries why this task gave fewer, for the slot's "last failure" report.
pub(crate) fn all_experts_or_why<C: CollisionChecker + ?Sized>(
    checker: &C,
    start: &[f64],
    goal: &[f64],
    n: usize,
    seed: u64,
    cfg: &ExpertConfig,
) -> Result<Vec<Expert>, String> {
    match plan_experts(checker, start, goal, n, seed, cfg) {
        Ok(e) if e.len() == n => Ok(e),
        Ok(e) => Err(format!("only {} of {n} experts", e.len())),
        Err(e) => Err(e.to_string()),
    }
}
