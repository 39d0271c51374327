use xflowmp_data::checker::{check_endpoint, first_collision, CollisionChecker};
use xflowmp_data::expert::{smooth_sqp, ExpertConfig};
use xflowmp_eval::SampleChecker;
use xflowmp_motion::{diff, Channel, MotionLayout, Normaliser};

use crate::PlanError;

/// What the planner needs to know about the world a motion lives in. Motions and
/// configurations are in normalised units; an implementation converts as it needs.
pub trait Environment: Send + Sync {
    /// A short name for reports.
    fn name(&self) -> String;
    /// Dimension `d`.
    fn dof(&self) -> usize;
    /// `Ok` when `q` (normalised) is a valid start or goal: inside the bounds, free.
    fn check_endpoint(&self, which: &'static str, q: &[f32]) -> Result<(), PlanError>;
    /// `true` when the whole motion is collision free (SPEC §8's check).
    fn is_collision_free(&self, layout: &MotionLayout, motion: &[f32]) -> bool;
    /// `true` when the motion respects the position (and any dynamic) limits.
    fn is_within_limits(&self, layout: &MotionLayout, motion: &[f32]) -> bool;
    /// Tries to move a colliding motion out of collision, keeping its endpoints; `weight` is the
    /// pull toward the motion itself. `None` when no repair was found.
    fn repair(&self, layout: &MotionLayout, motion: &[f32], weight: f64) -> Option<Vec<f32>>;
}

/// Adapts an [`Environment`] to the evaluation layer's [`SampleChecker`].
pub struct Judge<'a>(pub &'a dyn Environment);

impl SampleChecker for Judge<'_> {
    fn is_collision_free(&self, layout: &MotionLayout, motion: &[f32]) -> bool {
        self.0.is_collision_free(layout, motion)
    }
    fn is_within_limits(&self, layout: &MotionLayout, motion: &[f32]) -> bool {
        self.0.is_within_limits(layout, motion)
    }
}

/// An [`Environment`] over any [`CollisionChecker`] of the data layer (RobotPointMass, the
/// Kinova scene), which works in physical units: the normaliser converts.
pub struct CheckerEnvironment<C> {
    /// The physical-unit checker.
    pub checker: C,
    /// The data set's normaliser.
    pub normaliser: Normaliser,
    /// Name for reports.
    pub label: String,
    /// Settings of the SQP repair (the expert smoother's, with the planner's weight).
    pub repair_config: ExpertConfig,
}

impl<C: CollisionChecker + Send + Sync> CheckerEnvironment<C> {
    /// Wraps `checker`; the repair uses the expert planner's SQP settings.
    pub fn new(checker: C, normaliser: Normaliser, label: impl Into<String>) -> Self {
        Self {
            checker,
            normaliser,
            label: label.into(),
            repair_config: ExpertConfig::default(),
        }
    }

    /// Physical positions (`L × d`, flat) of a normalised motion.
    fn physical_positions(&self, layout: &MotionLayout, motion: &[f32]) -> Vec<f64> {
        let mut q = Vec::with_capacity(layout.len * layout.dof);
        for l in 0..layout.len {
            for j in 0..layout.dof {
                let v = motion[layout.index(l, Channel::Position, j)] as f64;
                q.push(self.normaliser.center[j] + self.normaliser.radius[j] * v);
            }
        }
        q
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

    fn is_collision_free(&self, layout: &MotionLayout, motion: &[f32]) -> bool {
        if motion.iter().any(|v| !v.is_finite()) {
            return false;
        }
        let q = self.physical_positions(layout, motion);
        matches!(first_collision(&self.checker, &q), Ok(None))
    }

    fn is_within_limits(&self, layout: &MotionLayout, motion: &[f32]) -> bool {
        let q = self.physical_positions(layout, motion);
        q.chunks(layout.dof).all(|p| self.checker.in_bounds(p))
    }

    fn repair(&self, layout: &MotionLayout, motion: &[f32], weight: f64) -> Option<Vec<f32>> {
        let q_ref = self.physical_positions(layout, motion);
        let mut cfg = self.repair_config.clone();
        cfg.smoothing_weight = weight;
        let (q, _) = smooth_sqp(&self.checker, &q_ref, &cfg).ok()?;
        let mut out = vec![0.0f32; layout.width()];
        for l in 0..layout.len {
            for j in 0..layout.dof {
                let v =
                    (q[l * layout.dof + j] - self.normaliser.center[j]) / self.normaliser.radius[j];
                out[layout.index(l, Channel::Position, j)] = v as f32;
            }
        }
        diff::fill_derivatives(layout, &mut out).ok()?;
        Some(out)
    }
}
