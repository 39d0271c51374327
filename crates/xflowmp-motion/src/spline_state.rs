//! The state a model of a spline space integrates, and its exact maps to and from grid motions.
//!
//! A model of [`MotionSpace::Spline`] does not see the `L·3d` grid motion. It sees a state of
//! the same channel structure on `K` points instead of `L`, laid out by the
//! [`MotionLayout`] `(len = K, dof = d)`:
//!
//! `z = [c, G1 c, G2 c]`, i.e. row `k` holds `c_k`, `q̇(ξ_k)` and `q̈(ξ_k)`,
//!
//! where `c` are the `K` control points of each coordinate, `ξ_k = (t_{k+1} + … + t_{k+p})/p`
//! the Greville abscissae of the clamped knots `t`, and `G_r[k, i] = N^{(r)}_{i,p}(ξ_k)` the
//! `r`-th `u`-derivative of basis function `i` there. So the high-order state `[q, q̇, q̈]`
//! that XFlowMP's motion interpolant reads (its noise has position, velocity and acceleration
//! parts) is kept, on `K` points; for a spline it is an exact linear image of `c`, so the
//! bridge mathematics, which acts on a vector with that channel structure, is unchanged.
//!
//! * **Encode** ([`SplineCodec::encode`]): the least-squares fit of the grid positions with
//!   exact endpoints ([`SplineBasis::fit`]), then `z = [c, G1 c, G2 c]`.
//! * **Decode** ([`SplineCodec::decode`]): the grid motion `[B0 c, B1 c, B2 c]` of the position
//!   channel `c` of `z`. A decoded motion's `q̇`, `q̈` are the exact derivatives of its `q`;
//!   the derivative channels of a generated state are not read (they are what XFlowMP's
//!   interpolant conditions on, not free numbers of the motion).
//!
//! `decode(encode(x)) = x` for every grid motion `x` that is the image of a spline of the
//! space (up to [`SplineBasis::fit_condition`] times f32 rounding).

use crate::{Channel, MotionBatch, MotionError, MotionLayout, SplineBasis, SplineSpace, Task};

/// Encoder and decoder between grid motions (`L·3d`) and the states of a spline space
/// (`K·3d`, see the [module docs](self)).
#[derive(Debug, Clone)]
pub struct SplineCodec {
    basis: SplineBasis,
    grid: MotionLayout,
    state: MotionLayout,
    greville: Vec<f64>,
    /// `G1`, `G2` (`K × K`, row-major): the basis' first and second derivatives at `ξ_k`.
    derivative_at_greville: [Vec<f64>; 2],
}

impl SplineCodec {
    /// The codec of `space` for grid motions of `grid` (`L = grid.len`); checks the space
    /// ([`SplineSpace::validate`]) and that its fit is well conditioned ([`SplineBasis::new`]).
    pub fn new(space: SplineSpace, grid: MotionLayout) -> Result<Self, MotionError> {
        let basis = SplineBasis::new(space, grid.len)?;
        let (k, p) = (space.control_points, space.degree);
        let state = MotionLayout::new(k, grid.dof)?;
        let t = basis.knots();
        let greville: Vec<f64> = (0..k)
            .map(|i| (t[i + 1..=i + p].iter().sum::<f64>() / p as f64).clamp(0.0, 1.0))
            .collect();
        let mut g = [vec![0.0; k * k], vec![0.0; k * k]];
        for (row, &xi) in greville.iter().enumerate() {
            let [_, d1, d2] = space.basis_at(xi)?;
            g[0][row * k..(row + 1) * k].copy_from_slice(&d1);
            g[1][row * k..(row + 1) * k].copy_from_slice(&d2);
        }
        Ok(Self {
            basis,
            grid,
            state,
            greville,
            derivative_at_greville: g,
        })
    }

    /// The spline space.
    pub fn space(&self) -> SplineSpace {
        self.basis.space()
    }

    /// The grid motions' layout `(L, d)`.
    pub fn grid_layout(&self) -> MotionLayout {
        self.grid
    }

    /// The states' layout `(K, d)`.
    pub fn state_layout(&self) -> MotionLayout {
        self.state
    }

    /// The basis on the grid (`B0`, `B1`, `B2`, the fit).
    pub fn basis(&self) -> &SplineBasis {
        &self.basis
    }

    /// The Greville abscissae `ξ_k = (t_{k+1} + … + t_{k+p})/p`, `ξ_0 = 0`, `ξ_{K−1} = 1`.
    pub fn greville(&self) -> &[f64] {
        &self.greville
    }

    /// The state `z = [c, G1 c, G2 c]` of control points `c` (`K·d`, `c_{k,j}` at `k·d + j`),
    /// written into `out` (`K·3d`), summing in f64.
    pub fn state_of_coefficients(&self, c: &[f32], out: &mut [f32]) -> Result<(), MotionError> {
        let (k, d) = (self.state.len, self.state.dof);
        if c.len() != k * d {
            return Err(MotionError::ShapeMismatch {
                what: "spline coefficients",
                expected: k * d,
                got: c.len(),
            });
        }
        self.state.check_width("spline state output", out.len())?;
        if c.iter().any(|v| !v.is_finite()) {
            return Err(MotionError::NonFinite("spline coefficients"));
        }
        for row in 0..k {
            for j in 0..d {
                out[self.state.index(row, Channel::Position, j)] = c[row * d + j];
            }
            for (g, channel) in self
                .derivative_at_greville
                .iter()
                .zip([Channel::Velocity, Channel::Acceleration])
            {
                let r = &g[row * k..(row + 1) * k];
                for j in 0..d {
                    let v: f64 = r
                        .iter()
                        .enumerate()
                        .map(|(i, b)| b * c[i * d + j] as f64)
                        .sum();
                    out[self.state.index(row, channel, j)] = v as f32;
                }
            }
        }
        Ok(())
    }

    /// The control points `c` of a state: its position channel, `K·d`, coefficient-major.
    pub fn coefficients(&self, state: &[f32]) -> Result<Vec<f32>, MotionError> {
        self.state.check_width("spline state", state.len())?;
        let (k, d) = (self.state.len, self.state.dof);
        let mut c = Vec::with_capacity(k * d);
        for row in 0..k {
            for j in 0..d {
                c.push(state[self.state.index(row, Channel::Position, j)]);
            }
        }
        Ok(c)
    }

    /// The state of a grid motion (`L·3d`; only its positions are read) for a task's
    /// `start` and `goal`: `c` = [`SplineBasis::fit`] with `c_0 = start`, `c_{K−1} = goal`,
    /// then `z = [c, G1 c, G2 c]`. `K·3d` numbers.
    pub fn encode(
        &self,
        motion: &[f32],
        start: &[f32],
        goal: &[f32],
    ) -> Result<Vec<f32>, MotionError> {
        let c = self.basis.fit(&self.grid, motion, start, goal)?;
        let mut z = vec![0.0; self.state.width()];
        self.state_of_coefficients(&c, &mut z)?;
        Ok(z)
    }

    /// The grid motion `[B0 c, B1 c, B2 c]` of a state's control points `c` (its position
    /// channel), written into `out` (`L·3d`).
    pub fn decode(&self, state: &[f32], out: &mut [f32]) -> Result<(), MotionError> {
        let c = self.coefficients(state)?;
        self.basis.grid_motion(&self.grid, &c, out)
    }

    /// The state direction of a position push `p` on the grid (`L × d`, row-major, zero at
    /// both ends): the least-squares spline of `p` with zero end control points, then
    /// `[δc, G1 δc, G2 δc]`, into `out` (`K·3d`). Linear in `p`.
    pub fn encode_positions(&self, p: &[f64], out: &mut [f32]) -> Result<(), MotionError> {
        let (len, d) = (self.grid.len, self.grid.dof);
        if p.len() != len * d {
            return Err(MotionError::ShapeMismatch {
                what: "position push",
                expected: len * d,
                got: p.len(),
            });
        }
        let mut grid = vec![0.0f32; self.grid.width()];
        for l in 0..len {
            for j in 0..d {
                grid[self.grid.index(l, Channel::Position, j)] = p[l * d + j] as f32;
            }
        }
        let zero = vec![0.0f32; d];
        let c = self.basis.fit(&self.grid, &grid, &zero, &zero)?;
        self.state_of_coefficients(&c, out)
    }

    /// [`SplineCodec::encode`] of every row of a grid batch, row `i` with `tasks[i]`'s
    /// endpoints: a batch of states.
    pub fn encode_batch(
        &self,
        motions: &MotionBatch,
        tasks: &[Task],
    ) -> Result<MotionBatch, MotionError> {
        if motions.layout() != self.grid {
            return Err(MotionError::InvalidLayout(format!(
                "batch layout (L = {}, d = {}) is not the codec's (L = {}, d = {})",
                motions.layout().len,
                motions.layout().dof,
                self.grid.len,
                self.grid.dof
            )));
        }
        if tasks.len() != motions.batch() {
            return Err(MotionError::ShapeMismatch {
                what: "tasks of the batch to encode",
                expected: motions.batch(),
                got: tasks.len(),
            });
        }
        let rows = (0..motions.batch())
            .map(|i| self.encode(&motions.row_vec(i), &tasks[i].start, &tasks[i].goal))
            .collect::<Result<Vec<_>, _>>()?;
        MotionBatch::from_rows(self.state, &rows)
    }

    /// [`SplineCodec::decode`] of every row of a batch of states: a grid batch.
    pub fn decode_batch(&self, states: &MotionBatch) -> Result<MotionBatch, MotionError> {
        if states.layout() != self.state {
            return Err(MotionError::InvalidLayout(format!(
                "state layout (K = {}, d = {}) is not the codec's (K = {}, d = {})",
                states.layout().len,
                states.layout().dof,
                self.state.len,
                self.state.dof
            )));
        }
        let rows = (0..states.batch())
            .map(|i| {
                let mut out = vec![0.0; self.grid.width()];
                self.decode(&states.row_vec(i), &mut out)?;
                Ok(out)
            })
            .collect::<Result<Vec<_>, MotionError>>()?;
        MotionBatch::from_rows(self.grid, &rows)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn codec(k: usize, p: usize, len: usize, d: usize) -> SplineCodec {
        let space = SplineSpace::new(k, p, len).expect("space");
        SplineCodec::new(space, MotionLayout::new(len, d).expect("layout")).expect("codec")
    }

    #[test]
    fn greville_abscissae_by_hand() {
        // K = 6, p = 3: knots 0 0 0 0 1/3 2/3 1 1 1 1; ξ = (0, 1/9, 1/3, 2/3, 8/9, 1).
        let c = codec(6, 3, 32, 1);
        let want = [0.0, 1.0 / 9.0, 1.0 / 3.0, 2.0 / 3.0, 8.0 / 9.0, 1.0];
        for (a, b) in c.greville().iter().zip(want) {
            assert!((a - b).abs() < 1e-12, "{a} vs {b}");
        }
    }

    #[test]
    fn a_straight_line_has_constant_velocity_and_no_acceleration() {
        // c_k = ξ_k reproduces q(u) = u (Greville's identity), so q̇ = 1, q̈ = 0 everywhere.
        let c = codec(10, 3, 64, 1);
        let coeffs: Vec<f32> = c.greville().iter().map(|&x| x as f32).collect();
        let mut z = vec![0.0; c.state_layout().width()];
        c.state_of_coefficients(&coeffs, &mut z).unwrap();
        let s = c.state_layout();
        for k in 0..10 {
            assert!((z[s.index(k, Channel::Velocity, 0)] - 1.0).abs() < 1e-5);
            assert!(z[s.index(k, Channel::Acceleration, 0)].abs() < 1e-4);
        }
        let mut grid = vec![0.0; c.grid_layout().width()];
        c.decode(&z, &mut grid).unwrap();
        for l in 0..64 {
            let u = l as f32 / 63.0;
            assert!((grid[c.grid_layout().index(l, Channel::Position, 0)] - u).abs() < 1e-5);
        }
    }

    #[test]
    fn bad_shapes_are_errors() {
        let c = codec(8, 3, 32, 2);
        let mut out = vec![0.0; c.state_layout().width()];
        assert!(c.state_of_coefficients(&[0.0; 3], &mut out).is_err());
        assert!(c.state_of_coefficients(&[f32::NAN; 16], &mut out).is_err());
        assert!(c.decode(&[0.0; 5], &mut [0.0; 192]).is_err());
        assert!(c.encode_positions(&[0.0; 7], &mut out).is_err());
        let batch = MotionBatch::zeros(MotionLayout::new(16, 2).unwrap(), 1);
        assert!(c.encode_batch(&batch, &[]).is_err());
        assert!(c.decode_batch(&batch).is_err());
    }

    proptest! {
        /// Encoding the grid image of a spline gives back its state, and decoding that state
        /// gives back the grid image: the codec is exact on its space.
        #[test]
        fn decode_encode_is_exact_on_splines(
            coeffs in prop::collection::vec(-1.0f32..1.0, 2 * 12),
        ) {
            let c = codec(12, 3, 96, 2);
            let mut z = vec![0.0; c.state_layout().width()];
            c.state_of_coefficients(&coeffs, &mut z).unwrap();
            let mut grid = vec![0.0; c.grid_layout().width()];
            c.decode(&z, &mut grid).unwrap();
            let (start, goal) = (&coeffs[..2], &coeffs[22..]);
            let again = c.encode(&grid, start, goal).unwrap();
            for (a, b) in again.iter().zip(&z) {
                prop_assert!((a - b).abs() < 2e-4 * (1.0 + b.abs()), "{a} vs {b}");
            }
        }

        /// The derivative channels of a state are the decoded curve's derivatives at ξ_k:
        /// checked against the grid's derivative channels where ξ_k falls on a grid point.
        #[test]
        fn derivative_channels_are_the_curves_derivatives(
            coeffs in prop::collection::vec(-1.0f32..1.0, 7),
        ) {
            // K = 7, p = 3: ξ = (0, 1/12, 1/4, 1/2, 3/4, 11/12, 1), all on the grid u = l/48.
            let c = codec(7, 3, 49, 1);
            let mut z = vec![0.0; c.state_layout().width()];
            c.state_of_coefficients(&coeffs, &mut z).unwrap();
            let mut grid = vec![0.0; c.grid_layout().width()];
            c.decode(&z, &mut grid).unwrap();
            let (s, g) = (c.state_layout(), c.grid_layout());
            for (k, xi) in c.greville().iter().enumerate() {
                let l = (xi * 48.0).round() as usize;
                prop_assert!((xi * 48.0 - l as f64).abs() < 1e-9);
                for ch in [Channel::Velocity, Channel::Acceleration] {
                    let (a, b) = (z[s.index(k, ch, 0)], grid[g.index(l, ch, 0)]);
                    prop_assert!((a - b).abs() < 1e-4 * (1.0 + b.abs()), "{ch:?} {a} vs {b}");
                }
            }
        }

        /// A position push is encoded linearly, with zero end control points.
        #[test]
        fn encoded_pushes_are_linear_and_keep_the_ends(
            p in prop::collection::vec(-1.0f64..1.0, 40),
            a in -2.0f64..2.0,
        ) {
            let c = codec(8, 3, 40, 1);
            let mut p = p;
            p[0] = 0.0;
            p[39] = 0.0;
            let scaled: Vec<f64> = p.iter().map(|v| a * v).collect();
            let w = c.state_layout().width();
            let (mut z, mut za) = (vec![0.0; w], vec![0.0; w]);
            c.encode_positions(&p, &mut z).unwrap();
            c.encode_positions(&scaled, &mut za).unwrap();
            let s = c.state_layout();
            prop_assert_eq!(z[s.index(0, Channel::Position, 0)], 0.0);
            prop_assert_eq!(z[s.index(7, Channel::Position, 0)], 0.0);
            for (x, y) in z.iter().zip(&za) {
                prop_assert!((a as f32 * x - y).abs() < 1e-4 * (1.0 + y.abs()));
            }
        }
    }
}
