//! Guidance distilled into training (design §12): the field is also pulled towards the drift
//! that cost-guided sampling would bend it to, so that it keeps clear of the obstacles by itself.
//!
//! At a training row `(x_s, s, 𝒯)` where the guide is active, with the field's drift `v_θ`,
//! the guide gives the change `Δv` guided sampling would add (for XFlowMP's guidance,
//! `Δv = λ B(s) δ(x̂1)`: the push of the end point the drift points at, through the mean
//! path's map). The training loss gains
//!
//! ```text
//! 𝓛_guide = w · mean ‖v_θ − sg(v_θ + Δv)‖²      (sg: no gradient; value w · mean ‖Δv‖²)
//! ```
//!
//! over every element of the batch's drift (rows without a push contribute 0), whose gradient
//! `−2 w Δv / n` moves the drift towards its guided value. Where the field already keeps clear,
//! `Δv = 0` and only the flow-matching loss acts. The rows are the bridge batch's, or given
//! states ([`GuideStates`]: the planner's own flow); the pull is measured in drift units, or in
//! end-point units through `B(s)⁻¹` ([`GuideSpace`]).

use rand::{Rng, RngCore};
use xflowmp_motion::{MotionBatch, MotionLayout, Task};

use crate::NetError;

/// The guided change of a field's drift at one training row ([`crate::Trainer::with_guide`]).
/// The environment, the guidance settings and the motion space live with the implementation
/// (`xflowmp::GuidedDrift` for the planner's cost guidance).
pub trait DriftGuide: Send + Sync {
    /// Whether rows at flow time `s` are guided.
    fn active_at(&self, s: f64) -> bool;

    /// For one row: the state `x_s` (model space, the trainer's state layout), the field's drift
    /// `v` there, and the row's task (normalised, as the network is conditioned on it); writes
    /// the drift's guided change `Δv` into `shift` (same length as `v`) and returns whether
    /// anything was pushed (`false` leaves `shift` all zero).
    fn drift_shift(
        &self,
        s: f64,
        x_s: &[f32],
        v: &[f32],
        task: &Task,
        shift: &mut [f32],
    ) -> Result<bool, NetError>;
}

/// States `(x_s, s, 𝒯)` at which the guide term is applied instead of at the bridge batch's
/// rows ([`crate::Trainer::with_guide_states`]): model space, the trainer's state layout.
#[derive(Debug, Clone)]
pub struct GuideStates {
    states: MotionBatch,
    s: Vec<f32>,
    tasks: Vec<Task>,
}

impl GuideStates {
    /// The states `states` (one row each) at flow times `s`, of tasks `tasks`.
    pub fn new(states: MotionBatch, s: Vec<f32>, tasks: Vec<Task>) -> Result<Self, NetError> {
        if states.is_empty() {
            return Err(NetError::Source("no guide states".into()));
        }
        if s.len() != states.batch() || tasks.len() != states.batch() {
            return Err(NetError::shape(
                "flow times and tasks of the guide states (one each per state)",
                states.batch(),
                s.len().min(tasks.len()),
            ));
        }
        if let Some(bad) = s.iter().find(|t| !(0.0..=1.0).contains(*t)) {
            return Err(NetError::Source(format!(
                "guide state at flow time {bad}, outside [0, 1]"
            )));
        }
        states
            .check_finite("guide states")
            .map_err(|e| NetError::Source(e.to_string()))?;
        Ok(Self { states, s, tasks })
    }

    /// The states' layout.
    pub fn layout(&self) -> MotionLayout {
        self.states.layout()
    }

    /// Number of states.
    pub fn len(&self) -> usize {
        self.s.len()
    }

    /// Whether there are none (never, by construction).
    pub fn is_empty(&self) -> bool {
        self.s.is_empty()
    }

    /// `size` rows drawn uniformly with replacement: the states (row-major), their flow times
    /// and tasks.
    pub(crate) fn draw(
        &self,
        size: usize,
        rng: &mut dyn RngCore,
    ) -> (Vec<f32>, Vec<f32>, Vec<Task>) {
        let w = self.states.layout().width();
        let mut x = Vec::with_capacity(size * w);
        let (mut s, mut tasks) = (Vec::with_capacity(size), Vec::with_capacity(size));
        for _ in 0..size {
            let j = rng.gen_range(0..self.s.len());
            x.extend((0..w).map(|k| self.states.mat()[(j, k)]));
            s.push(self.s[j]);
            tasks.push(self.tasks[j].clone());
        }
        (x, s, tasks)
    }
}

/// Where the guide term measures the pull ([`crate::Trainer::with_guide_space`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GuideSpace {
    /// `w · mean ‖v_θ − sg(v_θ + Δv)‖²`: in drift units, where `Δv = λ B(s) δ` grows like
    /// `1/(1 − s)` with `B(s)`, so rows late in the flow weigh most.
    #[default]
    Drift,
    /// `w · mean ‖x̂1(v_θ) − sg(x̂1(v_θ) + B(s)⁻¹ Δv)‖²`, `x̂1 = B(s)⁻¹ (v − A(s) x_s)` the end
    /// point the drift points at (the mean path's map at `min(s, 1 − 0.05)`): in end-point
    /// units, where the pull is the push `λ δ` itself at every flow time.
    EndPoint,
}

/// A guide, the weight `w ≥ 0` of its loss term, and where the pull is measured.
pub(crate) struct WeightedGuide {
    pub guide: Box<dyn DriftGuide>,
    pub weight: f64,
    pub space: GuideSpace,
}

impl WeightedGuide {
    /// The pull targets `v + Δv` of a batch of drifts `v` (row-major, `s.len()` rows) at states
    /// `xs`. Rows the guide leaves alone get `v` itself.
    pub fn targets(
        &self,
        xs: &[f32],
        v: &[f32],
        s: &[f32],
        tasks: &[Task],
    ) -> Result<Vec<f32>, NetError> {
        let b = s.len();
        if tasks.len() != b {
            return Err(NetError::shape("tasks of the guided rows", b, tasks.len()));
        }
        if b == 0 || v.len() != xs.len() || !v.len().is_multiple_of(b) {
            return Err(NetError::shape(
                "drifts of the guided rows (the states' length, a whole row each)",
                xs.len(),
                v.len(),
            ));
        }
        let w = v.len() / b;
        let mut target = v.to_vec();
        let mut shift = vec![0f32; w];
        for (i, row) in target.chunks_exact_mut(w).enumerate() {
            let si = s[i] as f64;
            if !self.guide.active_at(si) {
                continue;
            }
            shift.fill(0.0);
            let span = i * w..(i + 1) * w;
            if self
                .guide
                .drift_shift(si, &xs[span.clone()], &v[span], &tasks[i], &mut shift)?
            {
                for (t, d) in row.iter_mut().zip(&shift) {
                    *t += d;
                }
            }
        }
        Ok(target)
    }
}
