//! The expert planner: several different collision-free routes for one task, each smoothed by
//! trajectory optimisation and time-parametrised to `L` samples.
//!
//! Per task (seeded, reproducible):
//! 1. RRT-Connect with fresh seeds ([`rrt_connect`], of `xflowmp-world`); every other attempt (after the first)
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
//!    the trajectory passes the collision check of design §8.

use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use xflowmp_world::checker::check_endpoint;
use xflowmp_world::rrt::{path_length, rrt_connect, shortcut, shortcut_greedy, RrtConfig};
use xflowmp_world::sqp::smooth_sqp;
use xflowmp_world::timing::{parametrise, route_distance};
use xflowmp_world::{CollisionChecker, RepairConfig};

use crate::DataError;

/// Version of the expert planner; part of every dataset's metadata and cache file name.
pub const PLANNER_VERSION: &str = "rrtc-sqp-1";

/// Settings of the expert planner. Its serde form is part of every dataset's metadata and, through
/// a hash, of the cache's file names; the settings the SQP smoother uses are
/// [`ExpertConfig::repair_config`].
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

    /// The settings of the world's SQP smoother and repair that this configuration holds:
    /// RRT settings, smoothing weight, clearance buffer, influence and SQP rounds.
    pub fn repair_config(&self) -> RepairConfig {
        RepairConfig {
            rrt: self.rrt.clone(),
            smoothing_weight: self.smoothing_weight,
            clearance_buffer: self.clearance_buffer,
            influence: self.influence,
            sqp_rounds: self.sqp_rounds,
        }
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
    let sqp = cfg.repair_config();
    let smooth = |route: &[Vec<f64>], class: usize| -> Result<Expert, DataError> {
        let q_ref = parametrise(route, cfg.len);
        let (positions, rounds) = smooth_sqp(checker, &q_ref, &sqp)?;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_repair_config_holds_the_expert_planners_sqp_settings() {
        // The defaults agree, so the planner's repair and the experts' smoother start alike.
        assert_eq!(
            ExpertConfig::default().repair_config(),
            RepairConfig::default()
        );
        let cfg = ExpertConfig {
            rrt: RrtConfig {
                step: 0.3,
                ..RrtConfig::default()
            },
            smoothing_weight: 1e-2,
            clearance_buffer: 0.01,
            influence: 0.04,
            sqp_rounds: 3,
            ..ExpertConfig::default()
        };
        let r = cfg.repair_config();
        assert_eq!(
            (
                r.rrt,
                r.smoothing_weight,
                r.clearance_buffer,
                r.influence,
                r.sqp_rounds
            ),
            (cfg.rrt, 1e-2, 0.01, 0.04, 3)
        );
    }
}
