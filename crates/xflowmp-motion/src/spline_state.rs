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
//!
//! **Tracking decode** ([`SplineCodec::with_tracking`]). A generated state is not consistent:
//! its derivative channels are not exactly `G1 c`, `G2 c` of its position channel, and its
//! control points carry the sampler's residual noise, which the curve's derivatives amplify
//! (`B2 c` of white noise of amplitude `a` on `K` points is `≈ a K²`). With weights
//! `w_v, w_a ≥ 0` the decode uses all three channels: the control points
//!
//! `c* = argmin_c ‖c − ĉ‖² + w_v ‖G1 c − ĉ'‖² + w_a ‖G2 c − ĉ''‖²`, `c_0 = start`,
//! `c_{K−1} = goal`,
//!
//! i.e. `M_II c_I = r_I − M_{I,0} c_0 − M_{I,K−1} c_{K−1}` with `M = I + w_v G1ᵀG1 + w_a G2ᵀG2`
//! and `r = ĉ + w_v G1ᵀ ĉ' + w_a G2ᵀ ĉ''` (`I` the interior `1 … K−2`), per coordinate; the
//! consistent state closest to the generated one, as the grid's tracking projection is for
//! grid motions. A consistent state is a fixed point, and `w_v = w_a = 0` is the plain decode.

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
    /// Per row `k` of `G1` and `G2`, the columns `lo..hi` outside which both are exactly zero
    /// (at most `p + 1` basis functions are nonzero at a point): products with the rest are
    /// skipped.
    derivative_support: Vec<(usize, usize)>,
    /// The tracking decode, when its weights are not both zero.
    tracking: Option<TrackingDecode>,
}

/// The precomputed solve of the tracking decode (module docs).
#[derive(Debug, Clone)]
struct TrackingDecode {
    /// `w_v`, `w_a`.
    weights: [f64; 2],
    /// `M_II⁻¹` (`(K−2) × (K−2)`, row-major).
    inverse: Vec<f64>,
    /// Columns `M_{I,0}` and `M_{I,K−1}`.
    ends: [Vec<f64>; 2],
}

/// The inverse of a symmetric positive definite `n × n` matrix (row-major) by Cholesky;
/// `None` when it is not positive definite.
fn spd_inverse(a: &[f64], n: usize) -> Option<Vec<f64>> {
    let mut l = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..=i {
            let s: f64 = a[i * n + j] - (0..j).map(|k| l[i * n + k] * l[j * n + k]).sum::<f64>();
            if i == j {
                if !(s > 0.0 && s.is_finite()) {
                    return None;
                }
                l[i * n + i] = s.sqrt();
            } else {
                l[i * n + j] = s / l[j * n + j];
            }
        }
    }
    // Columns of A⁻¹ from L Lᵀ x = e_c.
    let mut inv = vec![0.0; n * n];
    let mut y = vec![0.0; n];
    for c in 0..n {
        for i in 0..n {
            let e = if i == c { 1.0 } else { 0.0 };
            y[i] = (e - (0..i).map(|k| l[i * n + k] * y[k]).sum::<f64>()) / l[i * n + i];
        }
        for i in (0..n).rev() {
            let x = (y[i]
                - (i + 1..n)
                    .map(|k| l[k * n + i] * inv[k * n + c])
                    .sum::<f64>())
                / l[i * n + i];
            inv[i * n + c] = x;
        }
    }
    Some(inv)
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
        let derivative_support = (0..k)
            .map(|row| {
                let nonzero = |a: &usize| g[0][row * k + a] != 0.0 || g[1][row * k + a] != 0.0;
                let lo = (0..k).find(nonzero).unwrap_or(0);
                let hi = (0..k).rev().find(nonzero).map_or(lo, |a| a + 1);
                (lo, hi)
            })
            .collect();
        Ok(Self {
            basis,
            grid,
            state,
            greville,
            derivative_at_greville: g,
            derivative_support,
            tracking: None,
        })
    }

    /// The same codec decoding with tracking weights `w_v, w_a ≥ 0` (module docs); both zero
    /// gives the plain decode. `Err` on a negative or non-finite weight.
    pub fn with_tracking(mut self, w_v: f64, w_a: f64) -> Result<Self, MotionError> {
        for (what, w) in [
            ("velocity tracking weight", w_v),
            ("acceleration tracking weight", w_a),
        ] {
            if !(w.is_finite() && w >= 0.0) {
                return Err(MotionError::OutOfRange {
                    what,
                    value: w,
                    range: "[0, ∞)",
                });
            }
        }
        if w_v == 0.0 && w_a == 0.0 {
            self.tracking = None;
            return Ok(self);
        }
        let k = self.state.len;
        let [g1, g2] = &self.derivative_at_greville;
        // M = I + w_v G1ᵀG1 + w_a G2ᵀG2.
        let mut m = vec![0.0; k * k];
        for a in 0..k {
            for b in 0..k {
                let mut v: f64 = (0..k)
                    .map(|r| {
                        w_v * g1[r * k + a] * g1[r * k + b] + w_a * g2[r * k + a] * g2[r * k + b]
                    })
                    .sum();
                if a == b {
                    v += 1.0;
                }
                m[a * k + b] = v;
            }
        }
        let n = k - 2;
        let interior: Vec<f64> = (0..n * n).map(|i| m[(i / n + 1) * k + i % n + 1]).collect();
        let inverse = spd_inverse(&interior, n).ok_or_else(|| {
            MotionError::InvalidSpline(format!(
                "the tracking decode's normal matrix is not positive definite (w_v = {w_v}, \
                 w_a = {w_a})"
            ))
        })?;
        let ends = [0, k - 1].map(|e| (1..k - 1).map(|a| m[a * k + e]).collect());
        self.tracking = Some(TrackingDecode {
            weights: [w_v, w_a],
            inverse,
            ends,
        });
        Ok(self)
    }

    /// The decode's tracking weights `[w_v, w_a]` (zeros for the plain decode).
    pub fn tracking(&self) -> [f64; 2] {
        self.tracking.as_ref().map_or([0.0; 2], |t| t.weights)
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
                let (lo, hi) = self.derivative_support[row];
                let r = &g[row * k + lo..row * k + hi];
                for j in 0..d {
                    let v: f64 = r
                        .iter()
                        .zip(lo..)
                        .map(|(b, i)| b * c[i * d + j] as f64)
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

    /// The grid motion `[B0 c, B1 c, B2 c]` of a state's control points: its position
    /// channel `c`, or with tracking weights the control points `c*` that also follow its
    /// derivative channels (module docs; the end control points are kept). Written into
    /// `out` (`L·3d`).
    pub fn decode(&self, state: &[f32], out: &mut [f32]) -> Result<(), MotionError> {
        let c = self.coefficients(state)?;
        let c = match &self.tracking {
            None => c,
            Some(t) => self.track(t, state, &c)?,
        };
        self.basis.grid_motion(&self.grid, &c, out)
    }

    /// `c*` of the tracking decode for a state whose position channel is `c`.
    fn track(&self, t: &TrackingDecode, state: &[f32], c: &[f32]) -> Result<Vec<f32>, MotionError> {
        if state.iter().any(|v| !v.is_finite()) {
            return Err(MotionError::NonFinite("spline state"));
        }
        let (k, d) = (self.state.len, self.state.dof);
        let n = k - 2;
        let [g1, g2] = &self.derivative_at_greville;
        let [w_v, w_a] = t.weights;
        let mut out = c.to_vec();
        let mut rhs = vec![0.0; k];
        for j in 0..d {
            // r = ĉ + w_v G1ᵀ ĉ' + w_a G2ᵀ ĉ''.
            for (a, r) in rhs.iter_mut().enumerate() {
                *r = c[a * d + j] as f64;
            }
            for (row, &(lo, hi)) in self.derivative_support.iter().enumerate() {
                let v = state[self.state.index(row, Channel::Velocity, j)] as f64;
                let acc = state[self.state.index(row, Channel::Acceleration, j)] as f64;
                for (a, r) in rhs.iter_mut().enumerate().take(hi).skip(lo) {
                    *r += w_v * g1[row * k + a] * v + w_a * g2[row * k + a] * acc;
                }
            }
            let (c0, c1) = (c[j] as f64, c[(k - 1) * d + j] as f64);
            let b: Vec<f64> = (0..n)
                .map(|i| rhs[i + 1] - t.ends[0][i] * c0 - t.ends[1][i] * c1)
                .collect();
            for i in 0..n {
                let row = &t.inverse[i * n..(i + 1) * n];
                let v: f64 = row.iter().zip(&b).map(|(x, y)| x * y).sum();
                out[(i + 1) * d + j] = v as f32;
            }
        }
        Ok(out)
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
    fn tracking_with_zero_weights_is_the_plain_decode_and_bad_weights_are_refused() {
        let c = codec(10, 3, 40, 1);
        assert!(c.clone().with_tracking(-1.0, 0.0).is_err());
        assert!(c.clone().with_tracking(0.0, f64::NAN).is_err());
        assert_eq!(
            c.clone().with_tracking(0.0, 0.0).unwrap().tracking(),
            [0.0; 2]
        );
        assert_eq!(
            c.clone().with_tracking(0.5, 0.1).unwrap().tracking(),
            [0.5, 0.1]
        );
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

        /// A consistent state is a fixed point of the tracking decode, and for any state the
        /// tracked control points zero the objective's gradient on the interior.
        #[test]
        fn the_tracking_decode_keeps_consistent_states_and_minimises_its_objective(
            coeffs in prop::collection::vec(-1.0f32..1.0, 9),
            noise in prop::collection::vec(-0.5f32..0.5, 27),
            w_v in 0.0f64..0.3,
            w_a in 0.0f64..0.01,
        ) {
            let plain = codec(9, 3, 36, 1);
            let c = plain.clone().with_tracking(w_v, w_a + 1e-4).unwrap();
            let s = c.state_layout();
            let mut z = vec![0.0; s.width()];
            c.state_of_coefficients(&coeffs, &mut z).unwrap();
            let (mut a, mut b) = (vec![0.0; 36 * 3], vec![0.0; 36 * 3]);
            c.decode(&z, &mut a).unwrap();
            plain.decode(&z, &mut b).unwrap();
            for (x, y) in a.iter().zip(&b) {
                prop_assert!((x - y).abs() < 2e-3 * (1.0 + y.abs()), "{x} vs {y}");
            }
            // A noisy state: J's gradient at c* vanishes on the interior.
            let noisy: Vec<f32> = z.iter().zip(&noise).map(|(x, e)| x + e).collect();
            let t = c.tracking.as_ref().unwrap();
            let cs = c.track(t, &noisy, &c.coefficients(&noisy).unwrap()).unwrap();
            let [g1, g2] = &c.derivative_at_greville;
            let [wv, wa] = t.weights;
            let k = 9;
            let lin = |g: &[f64], r: usize| -> f64 {
                (0..k).map(|i| g[r * k + i] * cs[i] as f64).sum()
            };
            for a in 1..k - 1 {
                let mut grad = cs[a] as f64 - noisy[s.index(a, Channel::Position, 0)] as f64;
                for r in 0..k {
                    grad += wv * g1[r * k + a] * (lin(g1, r) - noisy[s.index(r, Channel::Velocity, 0)] as f64);
                    grad += wa * g2[r * k + a] * (lin(g2, r) - noisy[s.index(r, Channel::Acceleration, 0)] as f64);
                }
                prop_assert!(grad.abs() < 1e-3, "∂J/∂c_{a} = {grad}");
            }
            prop_assert_eq!(cs[0], noisy[s.index(0, Channel::Position, 0)]);
            prop_assert_eq!(cs[8], noisy[s.index(8, Channel::Position, 0)]);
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
