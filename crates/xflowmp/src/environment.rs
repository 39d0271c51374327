use std::sync::Arc;
use xflowmp_eval::SampleChecker;

use xflowmp_motion::{diff, Channel, MotionError, MotionLayout, Normaliser};
use xflowmp_world::checker::{check_endpoint, first_collision, CollisionChecker};
use xflowmp_world::cost::{clearance_cost, clearance_push};
use xflowmp_world::repair::repair_by_detour;
use xflowmp_world::sqp::{repair_sqp, repair_sqp_within_velocity, smooth_sqp_within_velocity};
use xflowmp_world::RepairConfig;

use crate::{PlanError, RepairError, SettingsError};

/// What the planner needs to know about the world a motion lives in. Motions and
/// configurations are in normalised units; an implementation converts as it needs.
///
/// The motion-level checks are the evaluation layer's [`SampleChecker`]
/// ([`SampleChecker::is_collision_free`]: design §8's check of the whole motion;
/// [`SampleChecker::is_within_limits`]: the position and any dynamic limits), so an environment
/// is judged directly: `judge_sample(env, …)` with `env: &dyn Environment`.
pub trait Environment: SampleChecker + Send + Sync {
    /// A short name for reports.
    fn name(&self) -> String;
    /// Dimension `d`.
    fn dof(&self) -> usize;
    /// `Ok` when `q` (normalised) is a valid start or goal: inside the bounds, free.
    fn check_endpoint(&self, which: &'static str, q: &[f32]) -> Result<(), PlanError>;
    /// Tries to move a colliding motion out of collision, keeping its endpoints; `weight` is the
    /// pull toward the motion itself. An error says why no repair was found.
    fn repair(
        &self,
        layout: &MotionLayout,
        motion: &[f32],
        weight: f64,
    ) -> Result<Vec<f32>, RepairError>;

    /// The clearance cost `C = Σ_l ½ (δ + c − φ(q_l))₊²` of a motion's positions
    /// (`xflowmp_world::cost::clearance_cost`) and, with `grad` (`L × d`), its gradient with
    /// respect to the normalised positions. `0` for a world without obstacles (the default).
    fn clearance_cost(
        &self,
        layout: &MotionLayout,
        motion: &[f32],
        clearance: f64,
        grad: Option<&mut [f64]>,
    ) -> Result<f64, PlanError> {
        let _ = (layout, motion, clearance);
        if let Some(g) = grad {
            g.fill(0.0);
        }
        Ok(0.0)
    }

    /// Guided sampling's per-waypoint push: for normalised positions `positions` (`L × d`,
    /// flat), the least-norm step of each waypoint (in normalised units) that brings its
    /// linearised clearance to `δ + c` (`xflowmp_world::cost::clearance_push`), written into
    /// `push`; returns how many waypoints were pushed. A world without obstacles pushes nothing
    /// (the default), so guidance there is a no-op.
    fn guidance_push(
        &self,
        layout: &MotionLayout,
        positions: &[f64],
        clearance: f64,
        push: &mut [f64],
    ) -> Result<usize, PlanError> {
        let _ = (layout, positions, clearance);
        push.fill(0.0);
        Ok(0)
    }
}

/// Clearance `b` beyond the margin that the repair asks for (the experts' SQP uses 0.015).
/// Detours are routed with it as well (`xflowmp_world::repair::detour_reference`), and a larger
/// `b` closes the narrow gaps of EnvDense2D to them, so the routes get longer. Measured when it
/// was chosen (on the validation split with the RobotPointMass XFlowMP shipped then,
/// RK4 × 5, repair weight 1e-3): MMD, TJ and EC 1.565 / 2.7e3 / 7.00 at b = 0.015,
/// 1.384 / 2.4e3 / 5.31 at 0.005 and 1.411 / 2.0e3 / 5.04 at 0.002
/// (`docs/decisions/2026-12-12-repair.md`).
pub const REPAIR_CLEARANCE_BUFFER: f64 = 0.005;

/// RRT seeds the repair tries when a detour's SQP fails.
const DETOUR_SEEDS: u64 = 3;
/// Relative margin under a robot's velocity limits that the repair aims for (the check allows
/// 1e-5 over them, for the f32 round trip).
const REPAIR_VELOCITY_TIGHTENING: f64 = 1e-4;
/// Multiples of the repair weight tried, in order, by the velocity-limited second repair.
const VELOCITY_REPAIR_WEIGHT_FACTORS: [f64; 2] = [1e-2, 1.0];

/// An [`Environment`] over any [`CollisionChecker`] of the world layer (RobotPointMass, the
/// Kinova scene), which works in physical units: the normaliser converts.
pub struct CheckerEnvironment<C> {
    /// The physical-unit checker.
    pub checker: C,
    /// The data set's normaliser.
    pub normaliser: Normaliser,
    /// Name for reports.
    pub label: String,
    /// Settings of the SQP repair and the RRT detours (the weight is replaced by the planner's).
    pub repair_config: RepairConfig,
    /// Physical velocity limits `v_max` per coordinate, checked by
    /// [`SampleChecker::is_within_limits`] when set (a robot arm; the point mass has none).
    pub velocity_limits: Option<Vec<f64>>,
}

impl<C: CollisionChecker + Send + Sync> CheckerEnvironment<C> {
    /// Wraps `checker`; the repair uses the expert planner's SQP settings with the clearance
    /// buffer [`REPAIR_CLEARANCE_BUFFER`].
    pub fn new(checker: C, normaliser: Normaliser, label: impl Into<String>) -> Self {
        Self {
            checker,
            normaliser,
            label: label.into(),
            repair_config: RepairConfig {
                clearance_buffer: REPAIR_CLEARANCE_BUFFER,
                ..RepairConfig::default()
            },
            velocity_limits: None,
        }
    }

    /// Uses `config` for the SQP repair and the detours (e.g. the arm's expert settings,
    /// `shelf_expert_config().repair_config()` of `xflowmp-data`).
    pub fn with_repair_config(mut self, config: RepairConfig) -> Self {
        self.repair_config = config;
        self
    }

    /// Also judges physical velocities `|q̇_{l,j}| = |q̃'_{l,j}|·r_j/T ≤ v_max_j` (design §2's
    /// normalised velocity channel converted back).
    pub fn with_velocity_limits(mut self, v_max: Vec<f64>) -> Result<Self, PlanError> {
        if v_max.len() != self.checker.dof() || v_max.iter().any(|v| v.is_nan() || *v <= 0.0) {
            return Err(SettingsError::VelocityLimits {
                given: v_max,
                dof: self.checker.dof(),
            }
            .into());
        }
        self.velocity_limits = Some(v_max);
        Ok(self)
    }

    /// The bound the velocity-limited repair holds `|D₁q|` to: the velocity limits in checker
    /// units per unit of normalised time, `v·T`, tightened by a relative 1e-4 so
    /// the f32 round trip stays inside the limits check's slack. `None` without limits.
    pub fn repair_velocity_bound(&self) -> Option<Vec<f64>> {
        let v_max = self.velocity_limits.as_ref()?;
        Some(
            v_max
                .iter()
                .map(|v| v * self.normaliser.duration * (1.0 - REPAIR_VELOCITY_TIGHTENING))
                .collect(),
        )
    }

    /// `Ok` when the layout's dimension is the normaliser's and `got == expected`.
    fn check_shape(
        &self,
        layout: &MotionLayout,
        what: &'static str,
        got: usize,
        expected: usize,
    ) -> Result<(), PlanError> {
        let dims = [
            ("layout dimension", layout.dof, self.normaliser.dof()),
            (what, got, expected),
        ];
        for (what, got, expected) in dims {
            if got != expected {
                return Err(xflowmp_world::WorldError::DimensionMismatch {
                    what,
                    expected,
                    got,
                }
                .into());
            }
        }
        Ok(())
    }

    /// Physical positions (`L × d`, flat) of a normalised motion.
    pub fn physical_positions(&self, layout: &MotionLayout, motion: &[f32]) -> Vec<f64> {
        let mut q = Vec::with_capacity(layout.len * layout.dof);
        for l in 0..layout.len {
            for j in 0..layout.dof {
                let v = motion[layout.index(l, Channel::Position, j)] as f64;
                q.push(self.normaliser.center[j] + self.normaliser.radius[j] * v);
            }
        }
        q
    }

    /// The normalised motion (positions, and derivatives by `xflowmp_motion::diff`) of
    /// physical positions `L × d`.
    fn motion_of(&self, layout: &MotionLayout, q: &[f64]) -> Result<Vec<f32>, MotionError> {
        let mut out = vec![0.0f32; layout.width()];
        for l in 0..layout.len {
            for j in 0..layout.dof {
                let v =
                    (q[l * layout.dof + j] - self.normaliser.center[j]) / self.normaliser.radius[j];
                out[layout.index(l, Channel::Position, j)] = v as f32;
            }
        }
        diff::fill_derivatives(layout, &mut out)?;
        Ok(out)
    }
}

impl<C: CollisionChecker + Send + Sync> SampleChecker for CheckerEnvironment<C> {
    fn is_collision_free(&self, layout: &MotionLayout, motion: &[f32]) -> bool {
        if motion.iter().any(|v| !v.is_finite()) {
            return false;
        }
        let q = self.physical_positions(layout, motion);
        matches!(first_collision(&self.checker, &q), Ok(None))
    }

    fn is_within_limits(&self, layout: &MotionLayout, motion: &[f32]) -> bool {
        let q = self.physical_positions(layout, motion);
        if !q.chunks(layout.dof).all(|p| self.checker.in_bounds(p)) {
            return false;
        }
        let Some(v_max) = &self.velocity_limits else {
            return true;
        };
        // Relative slack for the f32 round trip of the projection's exact bound.
        const SLACK: f64 = 1e-5;
        let n = &self.normaliser;
        (0..layout.len).all(|l| {
            v_max.iter().enumerate().all(|(j, v)| {
                let dq =
                    motion[layout.index(l, Channel::Velocity, j)] as f64 * n.radius[j] / n.duration;
                dq.abs() <= v * (1.0 + SLACK)
            })
        })
    }
}

impl<C: CollisionChecker + Send + Sync> Environment for CheckerEnvironment<C> {
    fn name(&self) -> String {
        self.label.clone()
    }

    fn dof(&self) -> usize {
        self.checker.dof()
    }

    fn check_endpoint(&self, which: &'static str, q: &[f32]) -> Result<(), PlanError> {
        let p =
            self.normaliser
                .denormalise_position(q)
                .map_err(|e| PlanError::InvalidEndpoint {
                    which,
                    reason: e.to_string(),
                })?;
        check_endpoint(&self.checker, which, &p).map_err(|e| PlanError::InvalidEndpoint {
            which,
            reason: e.to_string(),
        })
    }

    fn repair(
        &self,
        layout: &MotionLayout,
        motion: &[f32],
        weight: f64,
    ) -> Result<Vec<f32>, RepairError> {
        self.repair_with_route(layout, motion, weight)
            .map(|(m, _)| m)
    }

    /// The checker's cost at the physical positions `p = c + r ⊙ q̃`; the gradient with respect
    /// to `q̃` is `r ⊙ ∂C/∂p`.
    fn clearance_cost(
        &self,
        layout: &MotionLayout,
        motion: &[f32],
        clearance: f64,
        grad: Option<&mut [f64]>,
    ) -> Result<f64, PlanError> {
        self.check_shape(layout, "motion", motion.len(), layout.width())?;
        let p = self.physical_positions(layout, motion);
        let cost = match grad {
            None => clearance_cost(&self.checker, &p, clearance, None)?,
            Some(g) => {
                let cost = clearance_cost(&self.checker, &p, clearance, Some(&mut *g))?;
                for (gi, r) in g.iter_mut().zip(self.normaliser.radius.iter().cycle()) {
                    *gi *= r;
                }
                cost
            }
        };
        Ok(cost)
    }

    /// The Gauss–Newton push of `xflowmp_world::cost::clearance_push` in normalised coordinates
    /// (`scale` = the normaliser's radii).
    fn guidance_push(
        &self,
        layout: &MotionLayout,
        positions: &[f64],
        clearance: f64,
        push: &mut [f64],
    ) -> Result<usize, PlanError> {
        let n = &self.normaliser;
        let d = layout.dof;
        self.check_shape(layout, "positions", positions.len(), layout.len * d)?;
        let physical: Vec<f64> = positions
            .iter()
            .enumerate()
            .map(|(i, q)| n.center[i % d] + n.radius[i % d] * q)
            .collect();
        Ok(clearance_push(
            &self.checker,
            &physical,
            &n.radius,
            clearance,
            push,
        )?)
    }
}

/// Which way [`CheckerEnvironment::repair_with_route`] found its motion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RepairRoute {
    /// The SQP from the sample (deviation smoothing) cleared it, within any velocity limits.
    Sqp,
    /// The first repair (SQP or detour) was too fast; the velocity-limited SQP at this multiple
    /// of the weight cleared it within the limits.
    VelocityLimited {
        /// Multiple of the repair weight that succeeded.
        weight_factor: f64,
        /// Whether no velocity-limited repair of the sample existed, and this is the too-fast
        /// repair smoothed within the limits (objective `Σ‖Δ²q‖² + w‖q − q_fast‖²`).
        from_fast_repair: bool,
    },
    /// The first repair was too fast and no velocity-limited SQP did better: the too-fast
    /// motion (which the limits check then rejects).
    TooFast,
    /// The SQP stalled; an RRT detour of the colliding stretches, smoothed by the SQP
    /// (`smoothed`), or its kinked polyline when no seed's SQP succeeded.
    Detour {
        /// Whether the detour's SQP succeeded.
        smoothed: bool,
    },
}

impl<C: CollisionChecker + Send + Sync> CheckerEnvironment<C> {
    /// [`Environment::repair`], also saying which route produced the motion (for diagnostics:
    /// the routes differ in how much they change a sample).
    pub fn repair_with_route(
        &self,
        layout: &MotionLayout,
        motion: &[f32],
        weight: f64,
    ) -> Result<(Vec<f32>, RepairRoute), RepairError> {
        let q_ref = self.physical_positions(layout, motion);
        let mut cfg = self.repair_config.clone();
        cfg.smoothing_weight = weight;
        // The SQP from the sample itself keeps its shape and timing (`repair_sqp` smooths the
        // deviation, not the motion). When it stalls (a sample through the middle of an
        // obstacle), re-route the colliding stretches (`xflowmp_world::repair`). A detour whose
        // SQP fails comes back as its kinked polyline (0 rounds, TJ ~1e4 on RobotPointMass),
        // so a few other RRT seeds are tried before settling for the first polyline. Fixed
        // seeds: the repair is a function of the motion.
        let (q, route) = match repair_sqp(&self.checker, &q_ref, &cfg) {
            Ok((q, _)) => (q, RepairRoute::Sqp),
            Err(sqp_error) => {
                let mut polyline = None;
                let mut smoothed = None;
                let mut detour_error = None;
                for seed in 0..DETOUR_SEEDS {
                    match repair_by_detour(&self.checker, &q_ref, &cfg, seed) {
                        Ok((q, 0)) => {
                            polyline.get_or_insert(q);
                        }
                        Ok((q, _)) => {
                            smoothed = Some(q);
                            break;
                        }
                        Err(e) => detour_error = Some(e),
                    }
                }
                match (smoothed, polyline, detour_error) {
                    (Some(q), _, _) => (q, RepairRoute::Detour { smoothed: true }),
                    (None, Some(q), _) => (q, RepairRoute::Detour { smoothed: false }),
                    (None, None, detour) => {
                        return Err(RepairError::NoRoute {
                            sqp: Arc::new(sqp_error),
                            detour: detour.map(Arc::new),
                            seeds: DETOUR_SEEDS,
                        })
                    }
                }
            }
        };
        let repaired = self.motion_of(layout, &q)?;
        let Some(v_u) = self.repair_velocity_bound() else {
            return Ok((repaired, route));
        };
        if self.is_within_limits(layout, &repaired) {
            return Ok((repaired, route));
        }
        // Too fast: a repair that pushes an arm clear of the shelf over a few samples can exceed
        // a joint's velocity limit (on the Gen3 up to 2× the elbow's; 2–4 % of samples stayed
        // infeasible). Repair again with the limits in every QP, in checker units per unit of
        // normalised time (v·T), tightened so the f32 round trip stays inside the check's
        // slack. Only then: the limits make every QP larger, and a motion that needs no speed
        // bound keeps its unconstrained repair. The weight is first lowered 100-fold, which
        // spreads the change over ≈ 3× as many samples ((16/w)^¼): at the planner's weight the
        // speed bound saturates over a short stretch and the rescued motions' jerk dominated the
        // mean TJ (Kinova FM 49.7 → 227, XFlowMP 51 → 86; with w/100: 87 and 55).
        // From the sample first (its shape), then from the too-fast repair itself. A sample deep
        // inside a thin obstacle (a Gen3 wrist sphere 5–6 cm into a 2 cm shelf board) gets
        // half-spaces towards the nearest face, which flips from one side of the board to the
        // other along the stretch; adjacent samples must then jump across the board, which no
        // motion within the limits can: the QP is infeasible at every weight. The repair is
        // free, so every half-space built from it faces the same way, and slowing it down is
        // feasible (all six such Kinova XFlowMP test samples cleared in 1–2 rounds:
        // `kinova_failures`). That second start smooths the motion itself (`smooth_sqp_…`):
        // keeping the fast repair's shape (the deviation objective) clipped its speed at the
        // bound and left TJ median 700, max 11000 on those six; smoothing gave a mean of 126.
        for (start, from_fast_repair) in [(&q_ref, false), (&q, true)] {
            for factor in VELOCITY_REPAIR_WEIGHT_FACTORS {
                cfg.smoothing_weight = weight * factor;
                let attempt = if from_fast_repair {
                    smooth_sqp_within_velocity(&self.checker, start, &cfg, &v_u)
                } else {
                    repair_sqp_within_velocity(&self.checker, start, &cfg, &v_u)
                };
                if let Ok((q, _)) = attempt {
                    if let Ok(m) = self.motion_of(layout, &q) {
                        if self.is_within_limits(layout, &m) {
                            let route = RepairRoute::VelocityLimited {
                                weight_factor: factor,
                                from_fast_repair,
                            };
                            return Ok((m, route));
                        }
                    }
                }
            }
        }
        Ok((repaired, RepairRoute::TooFast))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use xflowmp_world::Env2D;

    /// A motion at rest at the centre whose velocity channel holds `v` for coordinate 0.
    fn motion_with_velocity(layout: &MotionLayout, v: f32) -> Vec<f32> {
        let mut m = vec![0.0f32; layout.width()];
        for l in 0..layout.len {
            m[layout.index(l, Channel::Velocity, 0)] = v;
        }
        m
    }

    #[test]
    fn velocity_limits_are_judged_in_physical_units() {
        let env2d = Env2D::default();
        let (lo, hi) = (env2d.lower().to_vec(), env2d.upper().to_vec());
        // r = 1 per coordinate when the box is [-1, 1]; T = 2 s: physical q̇ = q̃'·r/2.
        let n = Normaliser::from_bounds(&lo, &hi, 2.0).unwrap();
        let r0 = n.radius[0];
        let layout = MotionLayout::new(8, 2).unwrap();
        let env = CheckerEnvironment::new(env2d, n, "test")
            .with_velocity_limits(vec![1.0, 1.0])
            .unwrap();
        // q̃' = 1.9/r0 → q̇ = 0.95 ≤ 1; q̃' = 2.1/r0 → 1.05 > 1.
        let ok = motion_with_velocity(&layout, (1.9 / r0) as f32);
        let bad = motion_with_velocity(&layout, (2.1 / r0) as f32);
        assert!(env.is_within_limits(&layout, &ok));
        assert!(!env.is_within_limits(&layout, &bad));
    }

    #[test]
    fn a_repair_that_would_be_too_fast_is_redone_within_the_velocity_limits() {
        // A straight line at y = 0.73 across EnvSimple2D through the circle at
        // (0.33135, 0.62881) of radius 0.125, at 0.5 m/s (T = 1 s): the unconstrained repair
        // bends it away at 0.573 m/s; with a limit of 0.54 m/s the repair must stay below it.
        let (layout, n, motion) = line_across_simple(0.73);
        let free =
            CheckerEnvironment::new(xflowmp_world::EnvKind::Simple.build(), n.clone(), "free");
        let limited = CheckerEnvironment::new(xflowmp_world::EnvKind::Simple.build(), n, "limited")
            .with_velocity_limits(vec![0.54, 0.54])
            .unwrap();
        assert!(limited.is_within_limits(&layout, &motion));
        assert!(!limited.is_collision_free(&layout, &motion));
        let fast = free.repair(&layout, &motion, 1e-4).unwrap();
        assert!(free.is_collision_free(&layout, &fast));
        assert!(
            !limited.is_within_limits(&layout, &fast),
            "the test needs a fast repair: {}",
            top_speed(&layout, &limited.normaliser, &fast)
        );
        let held = limited.repair(&layout, &motion, 1e-4).unwrap();
        assert!(limited.is_collision_free(&layout, &held));
        assert!(limited.is_within_limits(&layout, &held));
        // The routes: the plain SQP without limits, a velocity-limited SQP with them.
        let (m, route) = free.repair_with_route(&layout, &motion, 1e-4).unwrap();
        assert_eq!((m, route), (fast, RepairRoute::Sqp));
        let (m, route) = limited.repair_with_route(&layout, &motion, 1e-4).unwrap();
        assert_eq!(m, held);
        assert!(
            matches!(route, RepairRoute::VelocityLimited { .. }),
            "{route:?}"
        );
    }

    /// A line across EnvSimple2D at height `y`, from x = 0.1 to 0.6 over T = 1 s.
    fn line_across_simple(y: f64) -> (MotionLayout, Normaliser, Vec<f32>) {
        let env2d = xflowmp_world::EnvKind::Simple.build();
        let (lo, hi) = (env2d.lower().to_vec(), env2d.upper().to_vec());
        let n = Normaliser::from_bounds(&lo, &hi, 1.0).unwrap();
        let layout = MotionLayout::new(128, 2).unwrap();
        let mut motion = vec![0.0f32; layout.width()];
        for l in 0..layout.len {
            let u = l as f64 / (layout.len - 1) as f64;
            let p = [0.1 + 0.5 * u, y];
            for j in 0..2 {
                motion[layout.index(l, Channel::Position, j)] =
                    ((p[j] - n.center[j]) / n.radius[j]) as f32;
            }
        }
        diff::fill_derivatives(&layout, &mut motion).unwrap();
        (layout, n, motion)
    }

    #[test]
    fn a_repair_that_no_route_can_make_says_why() {
        // A wall across the whole workspace at x = 0: neither the SQP from a line through it
        // nor an RRT detour around it can clear it.
        let mut wall = xflowmp_world::EnvKind::Simple.build();
        wall.obstacles = vec![xflowmp_world::Obstacle::cuboid(&[0.0, 0.0], &[0.2, 2.5])];
        let n = Normaliser::from_bounds(&wall.lower, &wall.upper, 1.0).unwrap();
        let layout = MotionLayout::new(64, 2).unwrap();
        let mut motion = vec![0.0f32; layout.width()];
        for l in 0..layout.len {
            let x = -0.5 + l as f64 / (layout.len - 1) as f64;
            motion[layout.index(l, Channel::Position, 0)] =
                ((x - n.center[0]) / n.radius[0]) as f32;
        }
        diff::fill_derivatives(&layout, &mut motion).unwrap();
        let env = CheckerEnvironment::new(wall, n, "wall");
        assert!(!env.is_collision_free(&layout, &motion));
        let e = env.repair(&layout, &motion, 1e-4).unwrap_err();
        assert!(
            matches!(
                e,
                RepairError::NoRoute {
                    seeds: DETOUR_SEEDS,
                    detour: Some(_),
                    ..
                }
            ),
            "{e}"
        );
        assert!(
            e.to_string().contains("no RRT detour was found in 3 seeds"),
            "{e}"
        );
    }

    fn top_speed(layout: &MotionLayout, n: &Normaliser, m: &[f32]) -> f64 {
        let mut top = 0.0f64;
        for l in 0..layout.len {
            for j in 0..2 {
                let v = m[layout.index(l, Channel::Velocity, j)] as f64;
                top = top.max((v * n.radius[j] / n.duration).abs());
            }
        }
        top
    }

    #[test]
    fn a_sample_through_an_obstacles_middle_is_slowed_from_its_fast_repair() {
        // Through the circle 0.005 m above its centre: the samples inside are pushed out
        // radially, backwards before the centre and forwards after it, so the free repair jumps
        // (2.8 m/s). Within 0.8 m/s no motion from the sample's half-spaces exists (the QP is
        // infeasible); from the free repair's it does.
        let (layout, n, motion) = line_across_simple(0.62881 + 0.005);
        let free = CheckerEnvironment::new(xflowmp_world::EnvKind::Simple.build(), n.clone(), "f");
        let limited = CheckerEnvironment::new(xflowmp_world::EnvKind::Simple.build(), n, "l")
            .with_velocity_limits(vec![0.8, 0.8])
            .unwrap();
        assert!(limited.is_within_limits(&layout, &motion));
        let (fast, route) = free.repair_with_route(&layout, &motion, 1e-4).unwrap();
        assert_eq!(route, RepairRoute::Sqp);
        let top = top_speed(&layout, &limited.normaliser, &fast);
        assert!(top > 2.0, "the test needs a fast repair: {top}");
        assert!(!limited.is_within_limits(&layout, &fast));
        // T = 1 s: the bound is the limit itself, tightened.
        let v_u = limited.repair_velocity_bound().unwrap();
        assert_eq!(v_u, vec![0.8 * (1.0 - REPAIR_VELOCITY_TIGHTENING); 2]);
        for factor in VELOCITY_REPAIR_WEIGHT_FACTORS {
            let mut cfg = limited.repair_config.clone();
            cfg.smoothing_weight = 1e-4 * factor;
            let q_ref = limited.physical_positions(&layout, &motion);
            assert!(repair_sqp_within_velocity(&limited.checker, &q_ref, &cfg, &v_u).is_err());
        }
        let (held, route) = limited.repair_with_route(&layout, &motion, 1e-4).unwrap();
        assert!(limited.is_collision_free(&layout, &held));
        assert!(limited.is_within_limits(&layout, &held));
        assert!(top_speed(&layout, &limited.normaliser, &held) <= 0.8);
        assert_eq!(
            route,
            RepairRoute::VelocityLimited {
                weight_factor: VELOCITY_REPAIR_WEIGHT_FACTORS[0],
                from_fast_repair: true
            }
        );
    }

    #[test]
    fn bad_velocity_limits_are_typed_errors() {
        let env2d = Env2D::default();
        let (lo, hi) = (env2d.lower().to_vec(), env2d.upper().to_vec());
        let n = Normaliser::from_bounds(&lo, &hi, 1.0).unwrap();
        let env = CheckerEnvironment::new(Env2D::default(), n, "test");
        assert!(env.with_velocity_limits(vec![1.0]).is_err());
    }
}
