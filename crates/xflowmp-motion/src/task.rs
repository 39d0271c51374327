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

    /// The task's identity in a results file: `"{index}:{hash}"`, its `index` in its split and
    /// the 64-bit FNV-1a hash (16 hex digits) of the little-endian bytes of the words
    /// `bits(start_0), …, bits(start_{d−1}), bits(goal_0), …, bits(goal_{d−1}), d, class` (each
    /// an `f32`'s bits widened to `u64`; `class = u64::MAX` without a class id). Two runs can
    /// have as many tasks and not the same ones (LASA's validation and test splits both have
    /// 30). FNV-1a is written out because std's `DefaultHasher` is not promised to hash alike
    /// across Rust releases, and stored ids must stay comparable.
    pub fn id(&self, index: usize) -> String {
        let class = self.class_id.map_or(u64::MAX, |c| c as u64);
        let words = self
            .start
            .iter()
            .chain(&self.goal)
            .map(|x| u64::from(x.to_bits()))
            .chain([self.start.len() as u64, class]);
        let hash = fnv1a_64(words.flat_map(u64::to_le_bytes));
        format!("{index}:{hash:016x}")
    }
}

/// 64-bit FNV-1a: `h ← (h ⊕ byte) · 0x100000001b3` from the offset basis `0xcbf29ce484222325`.
fn fnv1a_64(bytes: impl IntoIterator<Item = u8>) -> u64 {
    const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
    const PRIME: u64 = 0x0100_0000_01b3;
    bytes
        .into_iter()
        .fold(OFFSET, |h, byte| (h ^ u64::from(byte)).wrapping_mul(PRIME))
}

#[cfg(test)]
mod id_tests {
    use super::*;

    #[test]
    fn fnv1a_matches_the_published_test_vectors() {
        // The FNV reference's 64-bit FNV-1a values.
        assert_eq!(fnv1a_64([]), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a_64(*b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fnv1a_64(*b"foobar"), 0x8594_4171_f739_67e8);
    }

    #[test]
    fn task_ids_tell_tasks_apart_and_repeat_for_the_same_task() {
        let task = |start: [f32; 2], goal: [f32; 2], class: Option<usize>| {
            Task::with_class(start.to_vec(), goal.to_vec(), class).unwrap()
        };
        let a = task([0.1, 0.2], [0.9, 0.8], None);
        let id = a.id(3);
        assert!(id.starts_with("3:") && id.len() == 2 + 16, "{id}");
        assert_eq!(a.clone().id(3), id);
        // Another index, start, goal (a swap too) or class is another task.
        assert_eq!(a.id(4), format!("4:{}", &id[2..]));
        let moved = [
            // One ulp off.
            task(
                [0.1, f32::from_bits(0.2f32.to_bits() + 1)],
                [0.9, 0.8],
                None,
            ),
            task([0.9, 0.8], [0.1, 0.2], None),
            task([0.1, 0.2], [0.9, 0.8], Some(0)),
        ];
        for other in &moved {
            assert_ne!(other.id(3), id, "{other:?}");
        }
    }
}
