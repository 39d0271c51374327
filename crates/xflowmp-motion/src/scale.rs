use crate::{Channel, MotionBatch, MotionError, MotionLayout};

/// Per-channel scales of the model space: the networks see `[q, q̇/s_v, q̈/s_a]`.
///
/// In the normalised units of design §2 expert accelerations are one to two orders of magnitude
/// larger than positions (a rest-to-rest motion over `u ∈ [0, 1]` has `|q̈| ~ 20`), so an
/// unweighted regression loss spends itself on the acceleration channel and leaves the
/// position field unlearned. Dividing each derivative channel by its RMS over the training set
/// puts the three channels on one scale; the planner multiplies back after integration. Metrics
/// are always computed in normalised units, never in this model space.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ChannelScale {
    /// Divisor of the position, velocity and acceleration channels.
    pub scale: [f32; 3],
}

impl Default for ChannelScale {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl ChannelScale {
    /// No scaling.
    pub const IDENTITY: Self = Self { scale: [1.0; 3] };

    /// Positions unscaled, each derivative channel divided by its root mean square over
    /// `motions` (flat, one per row); a channel whose RMS is 0 or not finite keeps scale 1.
    pub fn from_rms(layout: &MotionLayout, motions: &[Vec<f32>]) -> Result<Self, MotionError> {
        let mut sum = [0.0f64; 3];
        let mut count = 0usize;
        for m in motions {
            layout.check_width("motion", m.len())?;
            for l in 0..layout.len {
                for c in [Channel::Velocity, Channel::Acceleration] {
                    for j in 0..layout.dof {
                        let v = m[layout.index(l, c, j)] as f64;
                        sum[c as usize] += v * v;
                    }
                }
            }
            count += layout.len * layout.dof;
        }
        let mut scale = [1.0f32; 3];
        for c in [1, 2] {
            let rms = (sum[c] / count.max(1) as f64).sqrt();
            if rms.is_finite() && rms > 0.0 {
                scale[c] = rms as f32;
            }
        }
        Ok(Self { scale })
    }

    /// Normalised → model space: divides each channel by its scale, in place.
    pub fn to_model(&self, layout: &MotionLayout, motion: &mut [f32]) {
        self.apply(layout, motion, false)
    }

    /// Model space → normalised: multiplies each channel by its scale, in place.
    pub fn from_model(&self, layout: &MotionLayout, motion: &mut [f32]) {
        self.apply(layout, motion, true)
    }

    /// [`ChannelScale::to_model`] for every motion of a batch.
    pub fn batch_to_model(&self, batch: &mut MotionBatch) {
        let layout = batch.layout();
        let mut m = batch.mat_mut();
        for k in 0..layout.width() {
            let c = (k % layout.channels()) / layout.dof;
            let f = 1.0 / self.scale[c];
            for i in 0..m.nrows() {
                m[(i, k)] *= f;
            }
        }
    }

    /// The scales of [`ChannelScale::from_rms`] over a batch.
    pub fn of_batch(batch: &MotionBatch) -> Result<Self, MotionError> {
        let rows: Vec<Vec<f32>> = (0..batch.batch()).map(|i| batch.row_vec(i)).collect();
        Self::from_rms(&batch.layout(), &rows)
    }

    fn apply(&self, layout: &MotionLayout, motion: &mut [f32], multiply: bool) {
        for row in motion.chunks_mut(layout.width()) {
            for l in 0..layout.len {
                for c in Channel::ALL {
                    let s = self.scale[c as usize];
                    let f = if multiply { s } else { 1.0 / s };
                    for j in 0..layout.dof {
                        row[layout.index(l, c, j)] *= f;
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rms_scales_and_round_trip() {
        let lay = MotionLayout::new(2, 1).unwrap();
        // velocity channel values 3 and 4 → RMS √12.5; acceleration 0 → scale 1.
        let m = vec![vec![0.5f32, 3.0, 0.0, -0.5, 4.0, 0.0]];
        let s = ChannelScale::from_rms(&lay, &m).unwrap();
        assert_eq!(s.scale[0], 1.0);
        assert!((s.scale[1] - 12.5f32.sqrt()).abs() < 1e-6);
        assert_eq!(s.scale[2], 1.0);
        let mut x = m[0].clone();
        s.to_model(&lay, &mut x);
        assert!((x[1] - 3.0 / 12.5f32.sqrt()).abs() < 1e-6);
        s.from_model(&lay, &mut x);
        for (a, b) in x.iter().zip(&m[0]) {
            assert!((a - b).abs() < 1e-6);
        }
        let mut batch = MotionBatch::from_rows(lay, &m).unwrap();
        assert_eq!(ChannelScale::of_batch(&batch).unwrap(), s);
        s.batch_to_model(&mut batch);
        let mut row = m[0].clone();
        s.to_model(&lay, &mut row);
        assert_eq!(batch.row_vec(0), row);
        assert!(ChannelScale::from_rms(&lay, &[vec![0.0; 5]]).is_err());
    }
}
