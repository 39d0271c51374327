use xflowmp_motion::{Channel, MotionLayout, Task};

use crate::EvalError;

/// A motion succeeds only when its last position is within this distance (normalised units)
/// of the goal (design §9: the paper's 10/10 criterion).
pub const GOAL_TOLERANCE: f64 = 0.01;

/// What an environment must answer about a motion (flat, normalised units). It is the
/// supertrait of the planner's environments (RobotPointMass, LASA, the Kinova scene), so they
/// are judged directly.
pub trait SampleChecker {
    /// `true` when no part of the motion collides (for example the MPD check: interpolated
    /// points in every segment, margin, workspace bounds).
    fn is_collision_free(&self, layout: &MotionLayout, motion: &[f32]) -> bool;
    /// `true` when the motion respects the robot's position (and, where it has them, velocity
    /// and acceleration) limits.
    fn is_within_limits(&self, layout: &MotionLayout, motion: &[f32]) -> bool;
}

/// The verdict on one sample.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SampleVerdict {
    /// No collision.
    pub collision_free: bool,
    /// Inside the limits.
    pub within_limits: bool,
    /// `‖q_{L−1} − q_goal‖` in normalised units.
    pub goal_error: f64,
    /// `‖q_0 − q_start‖`.
    pub start_error: f64,
}

impl SampleVerdict {
    /// Collision free, inside limits, and ending within [`GOAL_TOLERANCE`] of the goal.
    pub fn success(&self) -> bool {
        self.collision_free && self.within_limits && self.goal_error <= GOAL_TOLERANCE
    }
}

/// Judges one motion of a task.
pub fn judge_sample(
    checker: &dyn SampleChecker,
    layout: &MotionLayout,
    task: &Task,
    motion: &[f32],
) -> Result<SampleVerdict, EvalError> {
    layout.check_width("motion", motion.len())?;
    if task.dof() != layout.dof {
        return Err(xflowmp_motion::MotionError::ShapeMismatch {
            what: "task dof",
            expected: layout.dof,
            got: task.dof(),
        }
        .into());
    }
    let dist = |l: usize, target: &[f32]| -> f64 {
        (0..layout.dof)
            .map(|j| {
                (motion[layout.index(l, Channel::Position, j)] as f64 - target[j] as f64).powi(2)
            })
            .sum::<f64>()
            .sqrt()
    };
    let goal_error = dist(layout.len - 1, &task.goal);
    let start_error = dist(0, &task.start);
    if !(goal_error.is_finite() && start_error.is_finite()) {
        return Err(EvalError::NonFinite("motion endpoints"));
    }
    Ok(SampleVerdict {
        collision_free: checker.is_collision_free(layout, motion),
        within_limits: checker.is_within_limits(layout, motion),
        goal_error,
        start_error,
    })
}

/// The verdicts on all samples drawn for one task.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TaskVerdict {
    /// One verdict per sample drawn (failures included: none may be discarded).
    pub samples: Vec<SampleVerdict>,
}

impl TaskVerdict {
    /// A task is feasible when at least one of its samples succeeds.
    pub fn feasible(&self) -> bool {
        self.samples.iter().any(SampleVerdict::success)
    }

    /// Fraction of samples that succeed (0 for no samples).
    pub fn success_rate(&self) -> f64 {
        if self.samples.is_empty() {
            return 0.0;
        }
        self.samples.iter().filter(|s| s.success()).count() as f64 / self.samples.len() as f64
    }

    /// Largest goal error over the samples.
    pub fn goal_error_max(&self) -> f64 {
        self.samples
            .iter()
            .map(|s| s.goal_error)
            .fold(0.0, f64::max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Collides when any position leaves the disc of radius 0.9; limits always hold.
    struct Disc;
    impl SampleChecker for Disc {
        fn is_collision_free(&self, layout: &MotionLayout, m: &[f32]) -> bool {
            (0..layout.len).all(|l| {
                let x = m[layout.index(l, Channel::Position, 0)];
                let y = m[layout.index(l, Channel::Position, 1)];
                x * x + y * y <= 0.81
            })
        }
        fn is_within_limits(&self, _: &MotionLayout, _: &[f32]) -> bool {
            true
        }
    }

    #[test]
    fn verdicts() {
        let lay = MotionLayout::new(3, 2).unwrap();
        let task = Task::new(vec![0.0, 0.0], vec![0.5, 0.0]).unwrap();
        let mut ok = vec![0.0f32; lay.width()];
        ok[lay.index(1, Channel::Position, 0)] = 0.25;
        ok[lay.index(2, Channel::Position, 0)] = 0.5;
        let v = judge_sample(&Disc, &lay, &task, &ok).unwrap();
        assert!(v.success());
        let mut short = ok.clone();
        short[lay.index(2, Channel::Position, 0)] = 0.48;
        let s = judge_sample(&Disc, &lay, &task, &short).unwrap();
        assert!(!s.success() && (s.goal_error - 0.02).abs() < 1e-6);
        let mut hit = ok.clone();
        hit[lay.index(1, Channel::Position, 1)] = 0.95;
        let h = judge_sample(&Disc, &lay, &task, &hit).unwrap();
        assert!(!h.collision_free);
        let t = TaskVerdict {
            samples: vec![v, s, h],
        };
        assert!(t.feasible());
        assert!((t.success_rate() - 1.0 / 3.0).abs() < 1e-12);
        assert!(!TaskVerdict {
            samples: vec![s, h]
        }
        .feasible());
        let wrong = Task::new(vec![0.0], vec![0.0]).unwrap();
        assert!(judge_sample(&Disc, &lay, &wrong, &ok).is_err());
    }
}
