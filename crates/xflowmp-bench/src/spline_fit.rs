//! How closely splines of `K` control points reproduce a set of motions, for choosing `K`
//! (`train --space spline:K`).

use xflowmp_motion::{Channel, MotionBatch, Normaliser, SplineCodec, SplineSpace, Task};

use crate::error::Result;

/// The fit errors of one spline space over a set of motions.
#[derive(Debug, Clone, PartialEq)]
pub struct FitErrors {
    /// Numbers of a spline state, `K·3d`.
    pub state_width: usize,
    /// Per motion, the largest position error `max_{l,j} |q_{l,j} − (B0 c)_{l,j}| · r_j` of
    /// encoding and decoding it, in physical units (`r`: the normaliser's radius), sorted.
    pub sorted: Vec<f64>,
}

impl FitErrors {
    /// The order statistic at `q ∈ [0, 1]` (the nearest rank); NaN without motions.
    pub fn quantile(&self, q: f64) -> f64 {
        if self.sorted.is_empty() {
            return f64::NAN;
        }
        let rank = ((self.sorted.len() - 1) as f64 * q.clamp(0.0, 1.0)).round() as usize;
        self.sorted[rank.min(self.sorted.len() - 1)]
    }
}

/// Fits splines of `control_points` points and `degree` through each motion of `motions`
/// (normalised, one task each: its endpoints are clamped) and measures the position error
/// ([`FitErrors`]).
pub fn spline_fit_errors(
    motions: &MotionBatch,
    tasks: &[Task],
    normaliser: &Normaliser,
    control_points: usize,
    degree: usize,
) -> Result<FitErrors> {
    let grid = motions.layout();
    let codec = SplineCodec::new(SplineSpace::new(control_points, degree, grid.len)?, grid)?;
    let mut sorted = Vec::with_capacity(motions.batch());
    let mut decoded = vec![0.0; grid.width()];
    for (i, task) in tasks.iter().enumerate().take(motions.batch()) {
        let m = motions.row_vec(i);
        codec.decode(&codec.encode(&m, &task.start, &task.goal)?, &mut decoded)?;
        let mut worst = 0.0f64;
        for l in 0..grid.len {
            for (j, radius) in normaliser.radius.iter().enumerate().take(grid.dof) {
                let ix = grid.index(l, Channel::Position, j);
                worst = worst.max((decoded[ix] - m[ix]).abs() as f64 * radius);
            }
        }
        sorted.push(worst);
    }
    sorted.sort_by(f64::total_cmp);
    Ok(FitErrors {
        state_width: codec.state_layout().width(),
        sorted,
    })
}
