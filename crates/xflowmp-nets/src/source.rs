//! Where training motions come from.

use rand::{Rng, RngCore};
use xflowmp_motion::{MotionBatch, MotionLayout, Task};

use crate::NetError;

/// A source of training minibatches: expert motions (normalised, `B × L·3d`) and the task of
/// each motion. The data crate implements it over its datasets.
pub trait BatchSource {
    /// Layout of every motion the source yields.
    fn layout(&self) -> MotionLayout;
    /// A minibatch of `size` motions and their tasks, drawn with `rng` (reproducible).
    fn batch(
        &mut self,
        size: usize,
        rng: &mut dyn RngCore,
    ) -> Result<(MotionBatch, Vec<Task>), NetError>;
}

/// An in-memory dataset sampled uniformly with replacement.
#[derive(Debug, Clone)]
pub struct MemorySource {
    motions: MotionBatch,
    tasks: Vec<Task>,
}

impl MemorySource {
    /// A source over `motions` (one row each) and their `tasks`.
    pub fn new(motions: MotionBatch, tasks: Vec<Task>) -> Result<Self, NetError> {
        if motions.is_empty() {
            return Err(NetError::Source("no motions".into()));
        }
        if tasks.len() != motions.batch() {
            return Err(NetError::shape(
                "tasks (one per motion)",
                motions.batch(),
                tasks.len(),
            ));
        }
        motions
            .check_finite("training motions")
            .map_err(|e| NetError::Source(e.to_string()))?;
        Ok(Self { motions, tasks })
    }

    /// Number of motions.
    pub fn len(&self) -> usize {
        self.tasks.len()
    }

    /// Whether the source is empty (never, by construction).
    pub fn is_empty(&self) -> bool {
        self.tasks.is_empty()
    }
}

impl BatchSource for MemorySource {
    fn layout(&self) -> MotionLayout {
        self.motions.layout()
    }

    fn batch(
        &mut self,
        size: usize,
        rng: &mut dyn RngCore,
    ) -> Result<(MotionBatch, Vec<Task>), NetError> {
        if size == 0 {
            return Err(NetError::Source("batch size 0".into()));
        }
        let layout = self.motions.layout();
        let mut out = MotionBatch::zeros(layout, size);
        let mut tasks = Vec::with_capacity(size);
        let src = self.motions.mat();
        for i in 0..size {
            let j = rng.gen_range(0..self.tasks.len());
            for k in 0..layout.width() {
                out.mat_mut()[(i, k)] = src[(j, k)];
            }
            tasks.push(self.tasks[j].clone());
        }
        Ok((out, tasks))
    }
}
