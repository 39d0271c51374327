//! Where training motions come from.

use std::collections::HashMap;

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

    /// A minibatch of `size` motions `x1`, their tasks, and the starts `x0` each must be
    /// interpolated from: `None` (the default) lets the bridge draw noise and couple it by its
    /// method; a [`PairedSource`] gives them (reflow).
    fn paired_batch(
        &mut self,
        size: usize,
        rng: &mut dyn RngCore,
    ) -> Result<(Option<MotionBatch>, MotionBatch, Vec<Task>), NetError> {
        let (x1, tasks) = self.batch(size, rng)?;
        Ok((None, x1, tasks))
    }
}

/// Group ids of tasks: `ids[i] == ids[j]` exactly when `tasks[i]` and `tasks[j]` are the same
/// task (bit-identical start, goal and class). Ids count up from 0 in order of first appearance.
pub fn task_ids(tasks: &[Task]) -> Vec<usize> {
    let mut seen: HashMap<(Vec<u32>, Option<usize>), usize> = HashMap::new();
    tasks
        .iter()
        .map(|t| {
            let bits = t.start.iter().chain(&t.goal).map(|v| v.to_bits()).collect();
            let next = seen.len();
            *seen.entry((bits, t.class_id)).or_insert(next)
        })
        .collect()
}

/// An in-memory dataset sampled with replacement: uniformly over motions, or in runs of several
/// motions of one task (what a task-scoped coupling needs to have anything to pair).
#[derive(Debug, Clone)]
pub struct MemorySource {
    motions: MotionBatch,
    tasks: Vec<Task>,
    /// Motions of each task, by [`task_ids`].
    members: Vec<Vec<usize>>,
    /// Task id of each motion.
    task_of: Vec<usize>,
    motions_per_task: usize,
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
        let task_of = task_ids(&tasks);
        let mut members = vec![Vec::new(); task_of.iter().max().map_or(0, |m| m + 1)];
        for (row, &t) in task_of.iter().enumerate() {
            members[t].push(row);
        }
        Ok(Self {
            motions,
            tasks,
            members,
            task_of,
            motions_per_task: 1,
        })
    }

    /// Draw minibatches in runs of up to `n` motions of one task: a motion is drawn uniformly,
    /// then `min(n, motions of its task)` motions of its task uniformly without replacement (a
    /// task with one motion gives runs of one: no motion is repeated to fill a run). Every motion
    /// keeps the same chance of being drawn when tasks have equal numbers of motions. `n = 1` is
    /// the uniform draw.
    pub fn with_motions_per_task(mut self, n: usize) -> Result<Self, NetError> {
        if n == 0 {
            return Err(NetError::Source(
                "motions per task must be at least 1".into(),
            ));
        }
        self.motions_per_task = n;
        Ok(self)
    }

    /// Number of distinct tasks.
    pub fn task_count(&self) -> usize {
        self.members.len()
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
        let mut rows = Vec::with_capacity(size);
        while rows.len() < size {
            let j = rng.gen_range(0..self.tasks.len());
            if self.motions_per_task == 1 {
                rows.push(j);
                continue;
            }
            let members = &self.members[self.task_of[j]];
            let take = self
                .motions_per_task
                .min(members.len())
                .min(size - rows.len());
            rows.extend(
                rand::seq::index::sample(&mut *rng, members.len(), take)
                    .into_iter()
                    .map(|k| members[k]),
            );
        }
        let mut out = MotionBatch::zeros(layout, size);
        let mut tasks = Vec::with_capacity(size);
        let src = self.motions.mat();
        for (i, &j) in rows.iter().enumerate() {
            for k in 0..layout.width() {
                out.mat_mut()[(i, k)] = src[(j, k)];
            }
            tasks.push(self.tasks[j].clone());
        }
        Ok((out, tasks))
    }
}

/// Pairs `(z0, z1)` and their tasks, drawn uniformly with replacement: the start and end
/// states of a trained flow's own integrations, for reflow (Liu et al. 2023), where the bridge
/// interpolates each `z1` from its own `z0` instead of from fresh, coupled noise.
#[derive(Debug, Clone)]
pub struct PairedSource {
    starts: MotionBatch,
    ends: MotionBatch,
    tasks: Vec<Task>,
}

impl PairedSource {
    /// A source of the pairs `(starts[i], ends[i])` of task `tasks[i]`.
    pub fn new(starts: MotionBatch, ends: MotionBatch, tasks: Vec<Task>) -> Result<Self, NetError> {
        if ends.is_empty() {
            return Err(NetError::Source("no pairs".into()));
        }
        if starts.layout() != ends.layout() || starts.batch() != ends.batch() {
            return Err(NetError::shape(
                "pair starts (one per end, same layout)",
                ends.batch() * ends.layout().width(),
                starts.batch() * starts.layout().width(),
            ));
        }
        if tasks.len() != ends.batch() {
            return Err(NetError::shape(
                "tasks (one per pair)",
                ends.batch(),
                tasks.len(),
            ));
        }
        for (batch, what) in [(&starts, "pair starts"), (&ends, "pair ends")] {
            batch
                .check_finite(what)
                .map_err(|e| NetError::Source(e.to_string()))?;
        }
        Ok(Self {
            starts,
            ends,
            tasks,
        })
    }

    /// Number of pairs.
    pub fn len(&self) -> usize {
        self.tasks.len()
    }

    /// Whether the source is empty (never, by construction).
    pub fn is_empty(&self) -> bool {
        self.tasks.is_empty()
    }
}

impl BatchSource for PairedSource {
    fn layout(&self) -> MotionLayout {
        self.ends.layout()
    }

    fn batch(
        &mut self,
        size: usize,
        rng: &mut dyn RngCore,
    ) -> Result<(MotionBatch, Vec<Task>), NetError> {
        let (_, ends, tasks) = self.paired_batch(size, rng)?;
        Ok((ends, tasks))
    }

    fn paired_batch(
        &mut self,
        size: usize,
        rng: &mut dyn RngCore,
    ) -> Result<(Option<MotionBatch>, MotionBatch, Vec<Task>), NetError> {
        if size == 0 {
            return Err(NetError::Source("batch size 0".into()));
        }
        let layout = self.ends.layout();
        let mut starts = MotionBatch::zeros(layout, size);
        let mut ends = MotionBatch::zeros(layout, size);
        let mut tasks = Vec::with_capacity(size);
        for i in 0..size {
            let j = rng.gen_range(0..self.tasks.len());
            for k in 0..layout.width() {
                starts.mat_mut()[(i, k)] = self.starts.mat()[(j, k)];
                ends.mat_mut()[(i, k)] = self.ends.mat()[(j, k)];
            }
            tasks.push(self.tasks[j].clone());
        }
        Ok((Some(starts), ends, tasks))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// `tasks` tasks with `per` motions each; motion value = its row, so rows are identifiable.
    fn source(tasks: usize, per: usize) -> MemorySource {
        let layout = MotionLayout::new(4, 1).unwrap();
        let rows: Vec<Vec<f32>> = (0..tasks * per)
            .map(|r| vec![r as f32; layout.width()])
            .collect();
        let ts = (0..tasks * per)
            .map(|r| Task::new(vec![(r / per) as f32], vec![1.0]).unwrap())
            .collect();
        MemorySource::new(MotionBatch::from_rows(layout, &rows).unwrap(), ts).unwrap()
    }

    #[test]
    fn task_ids_follow_first_appearance() {
        let t = |a: f32, c: Option<usize>| Task::with_class(vec![a], vec![0.0], c).unwrap();
        let tasks = [t(1.0, None), t(2.0, None), t(1.0, None), t(1.0, Some(3))];
        assert_eq!(task_ids(&tasks), vec![0, 1, 0, 2]);
        assert_eq!(source(5, 3).task_count(), 5);
    }

    #[test]
    fn runs_of_one_task_hold_distinct_motions() {
        let mut src = source(10, 6).with_motions_per_task(4).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        for _ in 0..20 {
            let (x, tasks) = src.batch(10, &mut rng).unwrap();
            let ids: Vec<usize> = (0..10).map(|i| x.mat()[(i, 0)] as usize).collect();
            // Runs of 4, 4, then the 2 left over; each run one task, no motion twice in a run.
            for run in [0..4, 4..8, 8..10] {
                let first = &tasks[run.start];
                assert!(tasks[run.clone()].iter().all(|t| t == first));
                let len = run.len();
                let mut rows = ids[run].to_vec();
                rows.sort_unstable();
                rows.dedup();
                assert_eq!(rows.len(), len, "a run draws without replacement");
            }
            for (i, t) in tasks.iter().enumerate() {
                assert_eq!(t.start[0] as usize, ids[i] / 6, "a motion keeps its task");
            }
        }
        // A task with fewer motions than a run gives a shorter run, never a repeated motion.
        let mut small = source(3, 2).with_motions_per_task(5).unwrap();
        for _ in 0..20 {
            let (x, tasks) = small.batch(6, &mut rng).unwrap();
            for run in [0..2, 2..4, 4..6] {
                assert_eq!(tasks[run.start], tasks[run.start + 1]);
                assert_ne!(x.mat()[(run.start, 0)], x.mat()[(run.start + 1, 0)]);
            }
        }
        assert!(source(2, 2).with_motions_per_task(0).is_err());
    }

    #[test]
    fn per_task_draws_cover_motions_uniformly() {
        let mut src = source(4, 5).with_motions_per_task(3).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut counts = [0usize; 20];
        for _ in 0..2000 {
            let (x, _) = src.batch(12, &mut rng).unwrap();
            for i in 0..12 {
                counts[x.mat()[(i, 0)] as usize] += 1;
            }
        }
        // 24000 draws over 20 motions: 1200 each, binomial sd ≈ 34.
        for (row, &c) in counts.iter().enumerate() {
            assert!((1050..1350).contains(&c), "motion {row} drawn {c} times");
        }
    }
}
