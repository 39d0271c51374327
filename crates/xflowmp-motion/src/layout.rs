use faer::Mat;

use crate::MotionError;

/// One of the three channels of a motion state `[q, q̇, q̈]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Channel {
    /// Positions `q`.
    Position = 0,
    /// Velocities `q̇` (with respect to normalised time in normalised units).
    Velocity = 1,
    /// Accelerations `q̈`.
    Acceleration = 2,
}

impl Channel {
    /// The three channels in storage order.
    pub const ALL: [Channel; 3] = [Channel::Position, Channel::Velocity, Channel::Acceleration];
}

/// Shape of one motion: horizon `L` samples of a `d`-dimensional robot, stored channels last.
///
/// Flat index of `(l, channel c, coordinate j)` is `l·3d + c·d + j`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct MotionLayout {
    /// Number of samples along the horizon, `L ≥ 2`.
    pub len: usize,
    /// Number of degrees of freedom, `d ≥ 1`.
    pub dof: usize,
}

impl MotionLayout {
    /// A layout of `len` samples and `dof` coordinates; `len ≥ 2` (a finite difference needs two
    /// samples) and `dof ≥ 1`.
    pub fn new(len: usize, dof: usize) -> Result<Self, MotionError> {
        if len < 2 {
            return Err(MotionError::InvalidLayout(format!(
                "horizon L = {len}, need at least 2 samples"
            )));
        }
        if dof == 0 {
            return Err(MotionError::InvalidLayout(
                "d = 0 degrees of freedom".into(),
            ));
        }
        Ok(Self { len, dof })
    }

    /// Channels per sample, `3d`.
    pub fn channels(&self) -> usize {
        3 * self.dof
    }

    /// Width of one flattened motion, `L·3d`.
    pub fn width(&self) -> usize {
        self.len * self.channels()
    }

    /// Normalised-time step `Δu = 1/(L−1)`.
    pub fn du(&self) -> f64 {
        1.0 / (self.len as f64 - 1.0)
    }

    /// Flat index of coordinate `j` of channel `c` at sample `l`: `l·3d + c·d + j`.
    #[inline]
    pub fn index(&self, l: usize, c: Channel, j: usize) -> usize {
        l * self.channels() + (c as usize) * self.dof + j
    }

    /// Checks that a flat motion has this layout's width.
    pub fn check_width(&self, what: &'static str, got: usize) -> Result<(), MotionError> {
        if got != self.width() {
            return Err(MotionError::ShapeMismatch {
                what,
                expected: self.width(),
                got,
            });
        }
        Ok(())
    }

    /// Copies the trajectory of coordinate `j` in channel `c` (length `L`) out of a flat motion.
    pub fn extract(&self, motion: &[f32], c: Channel, j: usize) -> Vec<f32> {
        (0..self.len).map(|l| motion[self.index(l, c, j)]).collect()
    }

    /// [`MotionLayout::extract`] widened to f64, for arithmetic that must not round.
    pub fn extract_f64(&self, motion: &[f32], c: Channel, j: usize) -> Vec<f64> {
        (0..self.len)
            .map(|l| motion[self.index(l, c, j)] as f64)
            .collect()
    }

    /// Writes `values` (length `L`) into coordinate `j` of channel `c` of a flat motion.
    pub fn insert(&self, motion: &mut [f32], c: Channel, j: usize, values: &[f32]) {
        for (l, v) in values.iter().enumerate() {
            motion[self.index(l, c, j)] = *v;
        }
    }
}

/// A batch of `B` motions: a `B × (L·3d)` matrix, one motion per row, with its layout.
///
/// A thin type over [`faer::Mat<f32>`] so that shape checks happen once, at construction.
#[derive(Debug, Clone)]
pub struct MotionBatch {
    layout: MotionLayout,
    data: Mat<f32>,
}

impl MotionBatch {
    /// A batch of `batch` motions filled with zeros.
    pub fn zeros(layout: MotionLayout, batch: usize) -> Self {
        Self {
            layout,
            data: Mat::zeros(batch, layout.width()),
        }
    }

    /// Wraps a matrix whose column count is the layout's width.
    pub fn from_mat(layout: MotionLayout, data: Mat<f32>) -> Result<Self, MotionError> {
        layout.check_width("motion batch columns", data.ncols())?;
        Ok(Self { layout, data })
    }

    /// Builds a batch from flat motions, one per row (each `L·3d` long).
    pub fn from_rows(layout: MotionLayout, rows: &[Vec<f32>]) -> Result<Self, MotionError> {
        for r in rows {
            layout.check_width("motion row", r.len())?;
        }
        let data = Mat::from_fn(rows.len(), layout.width(), |i, k| rows[i][k]);
        Ok(Self { layout, data })
    }

    /// The layout every row shares.
    pub fn layout(&self) -> MotionLayout {
        self.layout
    }

    /// Number of motions `B`.
    pub fn batch(&self) -> usize {
        self.data.nrows()
    }

    /// `true` when the batch holds no motion.
    pub fn is_empty(&self) -> bool {
        self.data.nrows() == 0
    }

    /// The underlying `B × (L·3d)` matrix.
    pub fn mat(&self) -> &Mat<f32> {
        &self.data
    }

    /// Mutable access to the underlying matrix (its shape cannot change through this).
    pub fn mat_mut(&mut self) -> faer::MatMut<'_, f32> {
        self.data.as_mut()
    }

    /// Consumes the batch and returns the matrix.
    pub fn into_mat(self) -> Mat<f32> {
        self.data
    }

    /// Row `i` copied out as a flat motion.
    pub fn row_vec(&self, i: usize) -> Vec<f32> {
        (0..self.data.ncols()).map(|k| self.data[(i, k)]).collect()
    }

    /// Overwrites row `i` with a flat motion.
    pub fn set_row(&mut self, i: usize, motion: &[f32]) -> Result<(), MotionError> {
        self.layout.check_width("motion row", motion.len())?;
        if i >= self.batch() {
            return Err(MotionError::ShapeMismatch {
                what: "row index bound",
                expected: self.batch(),
                got: i,
            });
        }
        for (k, v) in motion.iter().enumerate() {
            self.data[(i, k)] = *v;
        }
        Ok(())
    }

    /// `Err(NonFinite)` if any entry is NaN or infinite.
    pub fn check_finite(&self, what: &'static str) -> Result<(), MotionError> {
        for j in 0..self.data.ncols() {
            for i in 0..self.data.nrows() {
                if !self.data[(i, j)].is_finite() {
                    return Err(MotionError::NonFinite(what));
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn index_is_channels_last() {
        let lay = MotionLayout::new(4, 2).unwrap();
        assert_eq!(lay.width(), 24);
        assert_eq!(lay.index(0, Channel::Position, 1), 1);
        assert_eq!(lay.index(0, Channel::Velocity, 0), 2);
        assert_eq!(lay.index(1, Channel::Position, 0), 6);
        assert_eq!(lay.index(3, Channel::Acceleration, 1), 3 * 6 + 4 + 1);
    }

    #[test]
    fn bad_layouts_are_errors() {
        assert!(MotionLayout::new(1, 2).is_err());
        assert!(MotionLayout::new(8, 0).is_err());
        let lay = MotionLayout::new(4, 2).unwrap();
        assert!(MotionBatch::from_mat(lay, Mat::zeros(2, 23)).is_err());
        assert!(MotionBatch::from_rows(lay, &[vec![0.0; 5]]).is_err());
    }

    #[test]
    fn extract_insert_round_trip() {
        let lay = MotionLayout::new(5, 3).unwrap();
        let mut m = vec![0.0; lay.width()];
        let v: Vec<f32> = (0..5).map(|x| x as f32).collect();
        lay.insert(&mut m, Channel::Velocity, 2, &v);
        assert_eq!(lay.extract(&m, Channel::Velocity, 2), v);
        assert_eq!(lay.extract(&m, Channel::Velocity, 1), vec![0.0; 5]);
    }

    #[test]
    fn non_finite_is_detected() {
        let lay = MotionLayout::new(2, 1).unwrap();
        let mut b = MotionBatch::zeros(lay, 2);
        assert!(b.check_finite("x").is_ok());
        b.mat_mut()[(1, 3)] = f32::NAN;
        assert_eq!(b.check_finite("x"), Err(MotionError::NonFinite("x")));
    }
}
