//! What the motion-field network outputs, and how that output becomes the drift `v_θ`.
//!
//! The loss is always the velocity loss `‖v_θ − u‖²` of design §3; only the *parameterisation*
//! of `v_θ` changes. With [`FieldParam::Data`] the network predicts the data end point `x̂1`
//! and the drift is the affine map
//!
//! ```text
//! x̂0 = P(s)⁻¹ (x_s − Q(s) x̂1),   v_θ = Ṗ(s) x̂0 + Q̇(s) x̂1 = A(s) x_s + B(s) x̂1,
//! A = Ṗ P⁻¹,   B = Q̇ − Ṗ P⁻¹ Q,
//! ```
//!
//! where `μ_s = P(s) x0 + Q(s) x1` is the mean path written per sample and coordinate over the
//! three channels `[q, q̇, q̈]` (3 × 3 matrices; only XFlowMP's position channel mixes them).
//! Any affine map with an invertible `B` can represent every drift, so nothing is lost; what
//! changes is what the network must learn. Predicting the velocity, it must output the noise
//! `x0 ≈ (x_s − s x1)/(1 − s)` read off a residual that vanishes as `s → 1`; predicting `x̂1`,
//! it outputs a smooth motion and the map does that division (Li & He 2025, "Back to basics:
//! let denoising generative models denoise", make the same argument for images). The map is
//! evaluated at `min(s, 1 − gap)` so that `P` stays invertible.

use xflowmp_motion::{Channel, MotionLayout};

use crate::{MeanPath, Real};

/// Default `gap` of [`FieldParam::Data`]: the map uses `s ≤ 1 − 0.05` (as Li & He clip `t`).
pub const DATA_PARAM_GAP: f64 = 0.05;

/// How the field network's output is read.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum FieldParam {
    /// The output is the drift `v_θ` itself (design §3's letter).
    #[default]
    Velocity,
    /// The output is `x̂1`; `v_θ = A(s') x_s + B(s') x̂1` with `s' = min(s, 1 − gap)`.
    Data {
        /// Distance from `s = 1` where the map stops changing.
        gap: f64,
    },
}

/// The per-sample-and-coordinate affine map `v = A x_s + B x̂1` over channels `[q, q̇, q̈]`
/// (row = output channel, column = input channel).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PredictionMap {
    /// `A = Ṗ P⁻¹`.
    pub a: [[f64; 3]; 3],
    /// `B = Q̇ − Ṗ P⁻¹ Q`.
    pub b: [[f64; 3]; 3],
}

type M3 = [[f64; 3]; 3];

fn mul(x: &M3, y: &M3) -> M3 {
    let mut z = [[0.0; 3]; 3];
    for (i, zi) in z.iter_mut().enumerate() {
        for (j, zij) in zi.iter_mut().enumerate() {
            *zij = (0..3).map(|k| x[i][k] * y[k][j]).sum();
        }
    }
    z
}

/// Inverse of an upper-triangular 3 × 3 matrix (every path's `P` is: only the position row
/// reads other channels of `x0`), by back substitution.
#[allow(clippy::needless_range_loop)] // the triangular index ranges are the algorithm
fn inv_upper(p: &M3) -> M3 {
    let mut r = [[0.0; 3]; 3];
    for i in (0..3).rev() {
        r[i][i] = 1.0 / p[i][i];
        for j in i + 1..3 {
            let s: f64 = (i + 1..=j).map(|k| p[i][k] * r[k][j]).sum();
            r[i][j] = -s / p[i][i];
        }
    }
    r
}

impl MeanPath {
    /// `(P, Q)` of `μ_s = P x0 + Q x1` (or of `μ̇_s` when `derivative`), per sample and
    /// coordinate over the channels `[q, q̇, q̈]`.
    fn channel_matrices(&self, s: f64, derivative: bool) -> (M3, M3) {
        let (mut p, mut q) = ([[0.0; 3]; 3], [[0.0; 3]; 3]);
        for c in Channel::ALL {
            let k = if derivative {
                self.coefficients_dot(s, c)
            } else {
                self.coefficients(s, c)
            };
            let i = c as usize;
            p[i][i] = k.x0;
            p[i][1] += k.x0_vel;
            p[i][2] += k.x0_acc;
            q[i][i] = k.x1;
        }
        (p, q)
    }

    /// The map of [`FieldParam::Data`] at flow time `s` (evaluated at `min(s, 1 − gap)`).
    pub fn prediction_map(&self, s: f64, gap: f64) -> PredictionMap {
        let s = s.min(1.0 - gap);
        let (p, q) = self.channel_matrices(s, false);
        let (pd, qd) = self.channel_matrices(s, true);
        let a = mul(&pd, &inv_upper(&p));
        let aq = mul(&a, &q);
        let mut b = qd;
        for i in 0..3 {
            for j in 0..3 {
                b[i][j] -= aq[i][j];
            }
        }
        PredictionMap { a, b }
    }
}

impl FieldParam {
    /// The map at `s` for `path`, or `None` for [`FieldParam::Velocity`].
    pub fn map(&self, path: &MeanPath, s: f64) -> Option<PredictionMap> {
        match *self {
            FieldParam::Velocity => None,
            FieldParam::Data { gap } => Some(path.prediction_map(s, gap)),
        }
    }

    /// Checks `0 < gap < 1`.
    pub fn validate(&self) -> Result<(), crate::BridgeError> {
        match *self {
            FieldParam::Data { gap } if !(gap > 0.0 && gap < 1.0) => {
                Err(crate::BridgeError::InvalidParameter {
                    name: "gap",
                    value: gap,
                    why: "the data parameterisation's gap must lie in (0, 1)",
                })
            }
            _ => Ok(()),
        }
    }
}

impl PredictionMap {
    /// `out = A x_s + B x̂1` for one flat motion (`out` may hold `x̂1` on entry: pass the same
    /// slice as `x1_hat` via [`PredictionMap::apply_in_place`]).
    pub fn apply<T: Real>(&self, layout: &MotionLayout, x_s: &[T], x1_hat: &[T], out: &mut [T]) {
        out.copy_from_slice(x1_hat);
        self.apply_in_place(layout, x_s, out);
    }

    /// `y ← A x_s + B y`, with `y` holding `x̂1` on entry.
    pub fn apply_in_place<T: Real>(&self, layout: &MotionLayout, x_s: &[T], y: &mut [T]) {
        let d = layout.dof;
        for (xr, yr) in x_s
            .chunks_exact(layout.channels())
            .zip(y.chunks_exact_mut(layout.channels()))
        {
            for j in 0..d {
                let xv = [xr[j].to_f64(), xr[d + j].to_f64(), xr[2 * d + j].to_f64()];
                let yv = [yr[j].to_f64(), yr[d + j].to_f64(), yr[2 * d + j].to_f64()];
                for c in 0..3 {
                    let v: f64 = (0..3)
                        .map(|k| self.a[c][k] * xv[k] + self.b[c][k] * yv[k])
                        .sum();
                    yr[c * d + j] = T::from_f64(v);
                }
            }
        }
    }

    /// `B⁻¹`, the map from a drift change to the end point's change (`None`: `B` is singular).
    pub fn b_inverse(&self) -> Option<[[f64; 3]; 3]> {
        crate::bridge::inverse3(&self.b)
    }

    /// The end point the drift points at, `x̂1 = B⁻¹ (v − A x_s)`, for one flat motion: the
    /// inverse of [`PredictionMap::apply`], so that a network that outputs the drift `v` (the
    /// velocity parameterisation) still gives a denoised motion to look at. For the linear path
    /// it is `x̂1 = x_s + (1 − s) v`. `InvalidParameter` when `B` is singular (no path is at
    /// `s < 1 − gap`).
    pub fn endpoint<T: Real>(
        &self,
        layout: &MotionLayout,
        x_s: &[T],
        v: &[T],
        out: &mut [T],
    ) -> Result<(), crate::BridgeError> {
        let w = layout.width();
        let whole = v.len().div_ceil(w).max(1) * w;
        for (what, len) in [("v", v.len()), ("x_s", x_s.len()), ("out", out.len())] {
            if len != whole {
                return Err(crate::BridgeError::ShapeMismatch {
                    what,
                    expected: whole,
                    got: len,
                });
            }
        }
        let b_inv =
            crate::bridge::inverse3(&self.b).ok_or(crate::BridgeError::InvalidParameter {
                name: "B",
                value: 0.0,
                why: "the prediction map's B is singular: no end point can be read off the drift",
            })?;
        let d = layout.dof;
        let c3 = layout.channels();
        for ((xr, vr), or) in x_s
            .chunks_exact(c3)
            .zip(v.chunks_exact(c3))
            .zip(out.chunks_exact_mut(c3))
        {
            for j in 0..d {
                let xv = [xr[j].to_f64(), xr[d + j].to_f64(), xr[2 * d + j].to_f64()];
                let vv = [vr[j].to_f64(), vr[d + j].to_f64(), vr[2 * d + j].to_f64()];
                let r: [f64; 3] = std::array::from_fn(|c| {
                    vv[c] - (0..3).map(|k| self.a[c][k] * xv[k]).sum::<f64>()
                });
                for c in 0..3 {
                    let y: f64 = (0..3).map(|k| b_inv[c][k] * r[k]).sum();
                    or[c * d + j] = T::from_f64(y);
                }
            }
        }
        Ok(())
    }

    /// `v ← v + λ B δ` for one flat motion: the drift change that moves the end point the
    /// drift points at by `λ δ` (`x̂1 → x̂1 + λ δ`, by linearity of `v = A x_s + B x̂1`).
    pub fn shift_endpoint<T: Real>(
        &self,
        layout: &MotionLayout,
        delta: &[T],
        lambda: f64,
        v: &mut [T],
    ) {
        let d = layout.dof;
        let c3 = layout.channels();
        for (dr, vr) in delta.chunks_exact(c3).zip(v.chunks_exact_mut(c3)) {
            for j in 0..d {
                let dv = [dr[j].to_f64(), dr[d + j].to_f64(), dr[2 * d + j].to_f64()];
                for c in 0..3 {
                    let add: f64 = (0..3).map(|k| self.b[c][k] * dv[k]).sum();
                    let i = c * d + j;
                    vr[i] = T::from_f64(vr[i].to_f64() + lambda * add);
                }
            }
        }
    }

    /// `g_x̂1 = Bᵀ g_v` for one flat motion: the gradient through the map.
    pub fn apply_b_transpose<T: Real>(&self, layout: &MotionLayout, g: &mut [T]) {
        let d = layout.dof;
        for gr in g.chunks_exact_mut(layout.channels()) {
            for j in 0..d {
                let gv = [gr[j].to_f64(), gr[d + j].to_f64(), gr[2 * d + j].to_f64()];
                for c in 0..3 {
                    let v: f64 = (0..3).map(|k| self.b[k][c] * gv[k]).sum();
                    gr[c * d + j] = T::from_f64(v);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::path::tests::PATHS;
    use approx::assert_relative_eq;
    use proptest::prelude::*;
    use xflowmp_motion::MotionLayout;

    #[test]
    fn linear_path_hand_values() {
        // v = (x̂1 − x_s)/(1 − s): A = −1/(1−s), B = 1/(1−s) on every channel.
        let m = MeanPath::Linear.prediction_map(0.75, DATA_PARAM_GAP);
        for c in 0..3 {
            assert_relative_eq!(m.a[c][c], -4.0, epsilon = 1e-12);
            assert_relative_eq!(m.b[c][c], 4.0, epsilon = 1e-12);
        }
        // Past 1 − gap the map is frozen at s = 0.95.
        let m = MeanPath::Linear.prediction_map(0.99, DATA_PARAM_GAP);
        assert_relative_eq!(m.b[0][0], 20.0, epsilon = 1e-9);
    }

    proptest! {
        /// With the true x1, the map returns the exact drift μ̇_s(x0, x1) of x_s = μ_s(x0, x1):
        /// the data parameterisation is exact where the path is invertible.
        #[test]
        fn true_end_point_gives_the_path_derivative(
            s in 0.01f64..0.94,
            seed in 0u64..1000,
            which in 0usize..6,
        ) {
            use rand::{Rng, SeedableRng};
            let path = PATHS[which];
            let layout = MotionLayout::new(4, 2).unwrap();
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let w = layout.width();
            let x0: Vec<f64> = (0..w).map(|_| rng.gen_range(-2.0..2.0)).collect();
            let x1: Vec<f64> = (0..w).map(|_| rng.gen_range(-2.0..2.0)).collect();
            let (mut xs, mut mu_dot, mut v) = (vec![0.0; w], vec![0.0; w], vec![0.0; w]);
            path.apply(&layout, s, false, &x0, &x1, &mut xs);
            path.apply(&layout, s, true, &x0, &x1, &mut mu_dot);
            path.prediction_map(s, DATA_PARAM_GAP).apply(&layout, &xs, &x1, &mut v);
            for (a, b) in v.iter().zip(&mu_dot) {
                prop_assert!((a - b).abs() < 1e-8 * (1.0 + b.abs()), "{a} vs {b}");
            }
        }

        /// `apply_b_transpose` is the adjoint of the x̂1-part: ⟨B y, g⟩ = ⟨y, Bᵀ g⟩.
        #[test]
        fn b_transpose_is_the_adjoint(s in 0.0f64..1.0, seed in 0u64..1000, which in 0usize..6) {
            use rand::{Rng, SeedableRng};
            let layout = MotionLayout::new(3, 2).unwrap();
            let m = PATHS[which].prediction_map(s, DATA_PARAM_GAP);
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let w = layout.width();
            let y: Vec<f64> = (0..w).map(|_| rng.gen_range(-1.0..1.0)).collect();
            let g: Vec<f64> = (0..w).map(|_| rng.gen_range(-1.0..1.0)).collect();
            let zero = vec![0.0; w];
            let mut by = vec![0.0; w];
            m.apply(&layout, &zero, &y, &mut by);
            let mut btg = g.clone();
            m.apply_b_transpose(&layout, &mut btg);
            let lhs: f64 = by.iter().zip(&g).map(|(a, b)| a * b).sum();
            let rhs: f64 = y.iter().zip(&btg).map(|(a, b)| a * b).sum();
            prop_assert!((lhs - rhs).abs() < 1e-9 * (1.0 + lhs.abs()));
        }
    }

    proptest! {
        /// `endpoint` inverts `apply`: the end point read off the drift is the one that made it,
        /// and shifting it by `λ δ` moves the drift by `λ B δ`.
        #[test]
        fn endpoint_inverts_the_map_and_shifts_move_it(
            s in 0.0f64..0.95,
            seed in 0u64..1000,
            which in 0usize..6,
            lambda in -2.0f64..2.0,
        ) {
            use rand::{Rng, SeedableRng};
            let layout = MotionLayout::new(3, 2).unwrap();
            let m = PATHS[which].prediction_map(s, DATA_PARAM_GAP);
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let w = layout.width();
            let xs: Vec<f64> = (0..w).map(|_| rng.gen_range(-2.0..2.0)).collect();
            let x1: Vec<f64> = (0..w).map(|_| rng.gen_range(-2.0..2.0)).collect();
            let delta: Vec<f64> = (0..w).map(|_| rng.gen_range(-1.0..1.0)).collect();
            let mut v = vec![0.0; w];
            m.apply(&layout, &xs, &x1, &mut v);
            let mut back = vec![0.0; w];
            m.endpoint(&layout, &xs, &v, &mut back).unwrap();
            for (a, b) in back.iter().zip(&x1) {
                prop_assert!((a - b).abs() < 1e-7 * (1.0 + b.abs()), "{a} vs {b}");
            }
            m.shift_endpoint(&layout, &delta, lambda, &mut v);
            m.endpoint(&layout, &xs, &v, &mut back).unwrap();
            for ((a, b), dl) in back.iter().zip(&x1).zip(&delta) {
                let want = b + lambda * dl;
                prop_assert!((a - want).abs() < 1e-7 * (1.0 + want.abs()), "{a} vs {want}");
            }
        }
    }

    #[test]
    fn the_linear_paths_endpoint_is_x_plus_one_minus_s_times_v() {
        let layout = MotionLayout::new(2, 1).unwrap();
        let m = MeanPath::Linear.prediction_map(0.75, DATA_PARAM_GAP);
        let (xs, v) = (
            [1.0f64, 2.0, 3.0, 4.0, 5.0, 6.0],
            [4.0f64, 0.0, -4.0, 8.0, 1.0, 2.0],
        );
        let mut out = [0.0f64; 6];
        m.endpoint(&layout, &xs, &v, &mut out).unwrap();
        assert_eq!(out, [2.0, 2.0, 2.0, 6.0, 5.25, 6.5]);
        assert!(m
            .endpoint(&layout, &xs[..5], &v[..5], &mut out[..5])
            .is_err());
    }

    #[test]
    fn bad_gap_is_an_error() {
        assert!(FieldParam::Data { gap: 0.0 }.validate().is_err());
        assert!(FieldParam::Data { gap: 1.5 }.validate().is_err());
        assert!(FieldParam::Data { gap: 0.05 }.validate().is_ok());
    }
}
