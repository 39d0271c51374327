use crate::MotionError;

/// A planning task `𝒯 = (q_start, q_goal[, class id])`, positions in normalised units.
///
/// LASA adds a shape id (one of 30); the other benchmarks leave `class_id` empty.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Task {
    /// Start position `q_start` (d numbers).
    pub start: Vec<f32>,
    /// Goal position `q_goal` (d numbers).
    pub goal: Vec<f32>,
    /// Optional class (shape) id.
    pub class_id: Option<usize>,
}

impl Task {
    /// A task without class id; start and goal must have the same, non-zero length and be
    /// finite.
    pub fn new(start: Vec<f32>, goal: Vec<f32>) -> Result<Self, MotionError> {
        Self::with_class(start, goal, None)
    }

    /// A task with an optional class id.
    pub fn with_class(
        start: Vec<f32>,
        goal: Vec<f32>,
        class_id: Option<usize>,
    ) -> Result<Self, MotionError> {
        if start.is_empty() {
            return Err(MotionError::InvalidLayout(
                "task start has no coordinate".into(),
            ));
        }
        if goal.len() != start.len() {
            return Err(MotionError::ShapeMismatch {
                what: "task goal length",
                expected: start.len(),
                got: goal.len(),
            });
        }
        if start.iter().chain(&goal).any(|v| !v.is_finite()) {
            return Err(MotionError::NonFinite("task start/goal"));
        }
        Ok(Self {
            start,
            goal,
            class_id,
        })
    }

    /// Dimension `d` of the task.
    pub fn dof(&self) -> usize {
        self.start.len()
    }
}
