//! Motion spaces: the grid itself, or clamped uniform B-splines on normalised time.
//!
//! A [`MotionSpace`] says which numbers a model produces for one motion:
//!
//! * [`MotionSpace::Grid`]: the flat motion `x = [q, q̇, q̈]` itself, `L·3d` numbers;
//! * [`MotionSpace::Spline`]: `K·d` control points `c_{k,j}` of a degree-`p` B-spline
//!   `q_j(u) = Σ_k N_{k,p}(u) c_{k,j}` on normalised time `u ∈ [0, 1]`, from which the grid
//!   motion is the exact linear image `q = B0 c`, `q̇ = B1 c`, `q̈ = B2 c` ([`SplineBasis`]).
//!
//! **Knots.** Clamped and uniform: `t_0 = … = t_p = 0`, `t_{p+i} = i/(K−p)` for
//! `i = 1 … K−p−1`, `t_K = … = t_{K+p} = 1` (`K + p + 1` knots). Clamping makes the curve
//! interpolate its end control points, `q(0) = c_0` and `q(1) = c_{K−1}`.
//!
//! **Basis.** Cox–de Boor: `N_{i,0}(u) = 1` on `[t_i, t_{i+1})` (the last non-empty span also
//! holds `u = 1`), and
//! `N_{i,r}(u) = (u − t_i)/(t_{i+r} − t_i)·N_{i,r−1}(u) + (t_{i+r+1} − u)/(t_{i+r+1} − t_{i+1})·N_{i+1,r−1}(u)`;
//! derivatives by
//! `N'_{i,r} = r·(N_{i,r−1}/(t_{i+r} − t_i) − N_{i+1,r−1}/(t_{i+r+1} − t_{i+1}))`, applied
//! twice for `N''`. Every quotient with a zero denominator is taken as 0.
//!
//! **Coefficients** are stored coefficient-major: `c_{k,j}` at flat index `k·d + j`.
//!
//! **Derivatives** are with respect to normalised time `u`, the units of the
//! [`Channel::Velocity`] and [`Channel::Acceleration`] channels (the same derivatives that
//! [`crate::diff::fill_derivatives`] approximates with step `Δu = 1/(L−1)`).

use faer::Mat;

use crate::{Channel, MotionError, MotionLayout};

/// Largest condition number `σ_max/σ_min` of the interior fit matrix `B0_I` that
/// [`SplineBasis::new`] accepts (beyond it the fit is numerically singular in f64).
///
/// Measured on this grid: `K ≤ L/2` keeps it below 20 for `p ≤ 5`, but it grows fast as `K`
/// approaches `L` (`p = 3, K = L = 64`: 4·10⁴; `p = 5, K = L = 64`: 3·10¹³, refused), because
/// uniform samples and uniform knots then interlace ever more tightly near the ends.
pub const MAX_FIT_CONDITION: f64 = 1e12;

/// The spline degrees this crate implements (`p = 3, 4, 5`: positions are at least `C²`, so
/// `q̈` is continuous and well defined at every grid point, knots included).
pub const SUPPORTED_DEGREES: [usize; 3] = [3, 4, 5];

/// What a model produces for one motion (see the [module docs](self)).
///
/// Serialised with a `kind` tag: `{"kind": "grid"}` or
/// `{"kind": "spline", "control_points": 16, "degree": 3}`.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum MotionSpace {
    /// The grid motion itself: `L·3d` numbers.
    #[default]
    Grid,
    /// Control points of a clamped uniform B-spline: `K·d` numbers.
    Spline(SplineSpace),
}

impl MotionSpace {
    /// Numbers per motion in this space: `L·3d` for [`MotionSpace::Grid`], `K·d` for
    /// [`MotionSpace::Spline`] (the control points; the state a model integrates,
    /// [`MotionSpace::state_layout`], adds their derivative channels).
    pub fn model_width(&self, layout: &MotionLayout) -> usize {
        match self {
            MotionSpace::Grid => layout.width(),
            MotionSpace::Spline(s) => s.control_points * layout.dof,
        }
    }

    /// The layout of the states a model of this space integrates for motions of `layout`:
    /// `layout` itself for the grid, `(K, d)` for a spline (`[c, G1 c, G2 c]`,
    /// [`crate::SplineCodec`]).
    pub fn state_layout(&self, layout: &MotionLayout) -> Result<MotionLayout, MotionError> {
        match self {
            MotionSpace::Grid => Ok(*layout),
            MotionSpace::Spline(s) => {
                s.validate(layout.len)?;
                MotionLayout::new(s.control_points, layout.dof)
            }
        }
    }

    /// Checks that this space can represent motions of `layout`: always for the grid; for a
    /// spline the conditions of [`SplineSpace::validate`] with `L = layout.len`.
    pub fn validate(&self, layout: &MotionLayout) -> Result<(), MotionError> {
        match self {
            MotionSpace::Grid => Ok(()),
            MotionSpace::Spline(s) => s.validate(layout.len),
        }
    }

    /// `true` for [`MotionSpace::Grid`].
    pub fn is_grid(&self) -> bool {
        matches!(self, MotionSpace::Grid)
    }
}

/// A clamped uniform B-spline space: `K` control points of degree `p` on `u ∈ [0, 1]`.
///
/// The fields are public (and deserialisable) for configuration; call
/// [`SplineSpace::validate`] (or build through [`SplineSpace::new`]) before use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct SplineSpace {
    /// Number of control points `K`, `p + 1 ≤ K ≤ L`.
    pub control_points: usize,
    /// Polynomial degree `p`, one of [`SUPPORTED_DEGREES`].
    pub degree: usize,
}

impl SplineSpace {
    /// A spline space of `control_points = K` and `degree = p` for a horizon of `len = L`
    /// samples; checks [`SplineSpace::validate`].
    pub fn new(control_points: usize, degree: usize, len: usize) -> Result<Self, MotionError> {
        let s = Self {
            control_points,
            degree,
        };
        s.validate(len)?;
        Ok(s)
    }

    /// Checks `p ∈` [`SUPPORTED_DEGREES`], `p + 1 ≤ K` (a degree-`p` clamped spline needs
    /// `p + 1` control points) and `K ≤ L` with `L ≥ 2` (more control points than samples
    /// leave the least-squares fit underdetermined).
    pub fn validate(&self, len: usize) -> Result<(), MotionError> {
        let (k, p) = (self.control_points, self.degree);
        if !SUPPORTED_DEGREES.contains(&p) {
            return Err(MotionError::UnsupportedDegree {
                degree: p,
                supported: "3, 4, 5",
            });
        }
        if len < 2 {
            return Err(MotionError::InvalidLayout(format!(
                "horizon L = {len}, need at least 2 samples"
            )));
        }
        if k < p + 1 {
            return Err(MotionError::InvalidSpline(format!(
                "K = {k} control points, a degree-{p} spline needs at least {}",
                p + 1
            )));
        }
        if k > len {
            return Err(MotionError::InvalidSpline(format!(
                "K = {k} control points exceed the horizon L = {len}"
            )));
        }
        Ok(())
    }

    /// The clamped uniform knot vector (`K + p + 1` knots, see the [module docs](self)):
    /// `p + 1` zeros, `i/(K−p)` for `i = 1 … K−p−1`, `p + 1` ones.
    ///
    /// Only meaningful for a space with `K ≥ p + 1`; otherwise the interior is empty.
    pub fn knots(&self) -> Vec<f64> {
        let (k, p) = (self.control_points, self.degree);
        let spans = k.saturating_sub(p).max(1);
        let mut t = vec![0.0; p + 1];
        t.extend((1..spans).map(|i| i as f64 / spans as f64));
        t.extend(std::iter::repeat_n(1.0, p + 1));
        t
    }

    /// Values, first and second `u`-derivatives of the `K` basis functions at `u ∈ [0, 1]`:
    /// `[N_{k,p}(u)]_k`, `[N'_{k,p}(u)]_k`, `[N''_{k,p}(u)]_k` (Cox–de Boor, module docs).
    ///
    /// `Err` if the space is invalid for its own size (`L = K`) or `u` is outside `[0, 1]` or
    /// not finite.
    pub fn basis_at(&self, u: f64) -> Result<[Vec<f64>; 3], MotionError> {
        self.validate(self.control_points.max(2))?;
        if !u.is_finite() {
            return Err(MotionError::NonFinite("spline parameter u"));
        }
        if !(0.0..=1.0).contains(&u) {
            return Err(MotionError::OutOfRange {
                what: "spline parameter u",
                value: u,
                range: "[0, 1]",
            });
        }
        Ok(basis_unchecked(
            &self.knots(),
            self.degree,
            self.control_points,
            u,
        ))
    }

    /// The basis matrices of this space on a horizon of `len` samples
    /// ([`SplineBasis::new`]).
    pub fn basis(&self, len: usize) -> Result<SplineBasis, MotionError> {
        SplineBasis::new(*self, len)
    }
}

/// `1/x`, or 0 when `x = 0` (the Cox–de Boor convention `0/0 = 0`).
fn inv_or_zero(x: f64) -> f64 {
    if x == 0.0 {
        0.0
    } else {
        1.0 / x
    }
}

/// `num/den`, or 0 when `den = 0`; a division (not a product with `1/den`) so that
/// `x/x = 1` exactly, which makes the clamped end rows exact unit vectors.
fn ratio(num: f64, den: f64) -> f64 {
    if den == 0.0 {
        0.0
    } else {
        num / den
    }
}

/// Cox–de Boor table `N[r][i] = N_{i,r}(u)` for `r = 0 … p`, `i = 0 … m−2−r` (`m` knots).
fn cox_de_boor(t: &[f64], p: usize, k: usize, u: f64) -> Vec<Vec<f64>> {
    let m = t.len();
    let mut table = Vec::with_capacity(p + 1);
    // The non-empty spans are p … K−1; u = 1 belongs to the last one.
    let mut span = k - 1;
    for s in p..k {
        if u < t[s + 1] {
            span = s;
            break;
        }
    }
    let mut n0 = vec![0.0; m - 1];
    n0[span] = 1.0;
    table.push(n0);
    for r in 1..=p {
        let prev = &table[r - 1];
        let nr: Vec<f64> = (0..m - 1 - r)
            .map(|i| {
                ratio(u - t[i], t[i + r] - t[i]) * prev[i]
                    + ratio(t[i + r + 1] - u, t[i + r + 1] - t[i + 1]) * prev[i + 1]
            })
            .collect();
        table.push(nr);
    }
    table
}

/// `order`-th `u`-derivative of `N_{i,r}` from the Cox–de Boor table.
fn derivative(table: &[Vec<f64>], t: &[f64], order: usize, r: usize, i: usize) -> f64 {
    if order == 0 {
        return table[r][i];
    }
    if r == 0 {
        return 0.0;
    }
    let a = inv_or_zero(t[i + r] - t[i]);
    let b = inv_or_zero(t[i + r + 1] - t[i + 1]);
    r as f64
        * (a * derivative(table, t, order - 1, r - 1, i)
            - b * derivative(table, t, order - 1, r - 1, i + 1))
}

/// Values and two derivatives of the `k` degree-`p` basis functions at a checked `u`.
fn basis_unchecked(t: &[f64], p: usize, k: usize, u: f64) -> [Vec<f64>; 3] {
    let table = cox_de_boor(t, p, k, u);
    let row =
        |order: usize| -> Vec<f64> { (0..k).map(|i| derivative(&table, t, order, p, i)).collect() };
    [row(0), row(1), row(2)]
}

/// The dense basis of a [`SplineSpace`] on a horizon of `L` samples, with the precomputed
/// constrained least-squares fit.
///
/// Holds three `L × K` matrices, row-major (`B_r[l, k]` at `l·K + k`), evaluated at the
/// grid `u_l = l/(L−1)`:
///
/// * `B0[l, k] = N_{k,p}(u_l)` (positions),
/// * `B1[l, k] = N'_{k,p}(u_l)` (velocities, `d/du`),
/// * `B2[l, k] = N''_{k,p}(u_l)` (accelerations, `d²/du²`).
///
/// Clamped knots give `B0[0, ·] = e_0` and `B0[L−1, ·] = e_{K−1}`.
#[derive(Debug, Clone)]
pub struct SplineBasis {
    space: SplineSpace,
    len: usize,
    knots: Vec<f64>,
    /// `[B0, B1, B2]`, each `L × K` row-major.
    mats: [Vec<f64>; 3],
    /// Per matrix and row `l`, the columns `lo..hi` outside which the row is exactly zero
    /// (a degree-`p` basis function is nonzero on `p + 1` knot spans, so a row has at most
    /// `p + 1` nonzeros): products with the rest are skipped.
    support: [Vec<(usize, usize)>; 3],
    /// Fit operator `F = B0_I⁺ = (B0_Iᵀ B0_I)⁻¹ B0_Iᵀ`, `(K−2) × L` row-major, `I = 1 … K−2`.
    fit_op: Vec<f64>,
    /// `F·B0[·, 0]`, length `K−2`.
    fit_start: Vec<f64>,
    /// `F·B0[·, K−1]`, length `K−2`.
    fit_goal: Vec<f64>,
    /// `σ_max/σ_min` of `B0_I`.
    fit_condition: f64,
}

impl SplineBasis {
    /// Evaluates the basis of `space` at `u_l = l/(L−1)`, `l = 0 … L−1`, and precomputes the
    /// fit operator `F = B0_I⁺ = V Σ⁻¹ Uᵀ` from the thin SVD (f64) of the interior columns
    /// `B0_I = U Σ Vᵀ`, `I = 1 … K−2`.
    ///
    /// `Err` if `space` is invalid for `L = len` ([`SplineSpace::validate`]) or the fit is
    /// numerically singular, condition number above [`MAX_FIT_CONDITION`] (`K ≤ L` makes
    /// `B0_I` of full rank in exact arithmetic, by Schoenberg–Whitney, but `K` near `L` is
    /// ill-conditioned; see [`SplineBasis::fit_condition`]).
    pub fn new(space: SplineSpace, len: usize) -> Result<Self, MotionError> {
        space.validate(len)?;
        let (k, p) = (space.control_points, space.degree);
        let knots = space.knots();
        let mut mats = [vec![0.0; len * k], vec![0.0; len * k], vec![0.0; len * k]];
        for l in 0..len {
            let u = l as f64 / (len - 1) as f64;
            let rows = basis_unchecked(&knots, p, k, u);
            for (m, r) in mats.iter_mut().zip(rows.iter()) {
                m[l * k..(l + 1) * k].copy_from_slice(r);
            }
        }
        let b0 = &mats[0];
        // Thin SVD of the interior columns, B0_I = U Σ Vᵀ (L × n, n = K − 2 ≥ 2), and the
        // pseudo-inverse F = V Σ⁻¹ Uᵀ; no normal equations, so the conditioning is not squared.
        let n = k - 2;
        let bi = Mat::<f64>::from_fn(len, n, |l, a| b0[l * k + a + 1]);
        let svd = bi.thin_svd().map_err(|e| {
            MotionError::InvalidSpline(format!(
                "SVD of the basis of K = {k}, p = {p} on L = {len} samples failed: {e:?}"
            ))
        })?;
        let sv: Vec<f64> = (0..n).map(|i| svd.S().column_vector()[i]).collect();
        let s_max = sv.iter().copied().fold(0.0, f64::max);
        let s_min = sv.iter().copied().fold(f64::INFINITY, f64::min);
        let fit_condition = s_max / s_min;
        if !(fit_condition.is_finite() && fit_condition <= MAX_FIT_CONDITION) {
            return Err(MotionError::InvalidSpline(format!(
                "the fit of K = {k}, p = {p} on L = {len} samples is numerically singular \
                 (condition number {fit_condition:.3e} > {MAX_FIT_CONDITION:e}); use fewer \
                 control points"
            )));
        }
        let (u_mat, v_mat) = (svd.U(), svd.V());
        let mut fit_op = vec![0.0; n * len];
        for a in 0..n {
            for l in 0..len {
                fit_op[a * len + l] = (0..n).map(|i| v_mat[(a, i)] * u_mat[(l, i)] / sv[i]).sum();
            }
        }
        let apply = |col: usize| -> Vec<f64> {
            (0..n)
                .map(|a| {
                    (0..len)
                        .map(|l| fit_op[a * len + l] * b0[l * k + col])
                        .sum()
                })
                .collect()
        };
        let fit_start = apply(0);
        let fit_goal = apply(k - 1);
        let support = [0, 1, 2].map(|c| {
            mats[c]
                .chunks_exact(k)
                .map(|row| {
                    let lo = row.iter().position(|&b| b != 0.0).unwrap_or(0);
                    let hi = row.iter().rposition(|&b| b != 0.0).map_or(lo, |i| i + 1);
                    (lo, hi)
                })
                .collect()
        });
        Ok(Self {
            space,
            len,
            knots,
            mats,
            support,
            fit_op,
            fit_start,
            fit_goal,
            fit_condition,
        })
    }

    /// The spline space this basis evaluates.
    pub fn space(&self) -> SplineSpace {
        self.space
    }

    /// Horizon `L`.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Always `false`: a basis has `L ≥ 2` rows.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Number of control points `K`.
    pub fn control_points(&self) -> usize {
        self.space.control_points
    }

    /// Condition number `σ_max/σ_min` of the interior fit matrix `B0_I`: an error `δ` in the
    /// fitted positions can move the fitted interior coefficients by up to this factor times
    /// `δ` (relative). Below 20 for `K ≤ L/2`, `p ≤ 5`.
    pub fn fit_condition(&self) -> f64 {
        self.fit_condition
    }

    /// Knot vector ([`SplineSpace::knots`]).
    pub fn knots(&self) -> &[f64] {
        &self.knots
    }

    /// Coefficient count for `layout`, `K·d`.
    pub fn coeff_width(&self, layout: &MotionLayout) -> usize {
        self.space.control_points * layout.dof
    }

    /// The `L × K` matrix of `channel`, row-major (`B_c[l, k]` at `l·K + k`): `B0` for
    /// positions, `B1 = d/du` for velocities, `B2 = d²/du²` for accelerations.
    pub fn matrix(&self, channel: Channel) -> &[f64] {
        &self.mats[channel as usize]
    }

    /// Row `l` of [`SplineBasis::matrix`]: `[N^{(c)}_{k,p}(u_l)]_k`; empty if `l ≥ L`.
    pub fn row(&self, channel: Channel, l: usize) -> &[f64] {
        let k = self.space.control_points;
        if l >= self.len {
            return &[];
        }
        &self.mats[channel as usize][l * k..(l + 1) * k]
    }

    /// [`SplineBasis::matrix`] copied into an `L × K` [`faer::Mat<f64>`].
    pub fn mat(&self, channel: Channel) -> Mat<f64> {
        let k = self.space.control_points;
        let m = &self.mats[channel as usize];
        Mat::from_fn(self.len, k, |l, c| m[l * k + c])
    }

    fn check_layout(&self, layout: &MotionLayout) -> Result<(), MotionError> {
        if layout.len != self.len {
            return Err(MotionError::ShapeMismatch {
                what: "layout horizon L of spline basis",
                expected: self.len,
                got: layout.len,
            });
        }
        Ok(())
    }

    fn check_coeffs(
        &self,
        layout: &MotionLayout,
        what: &'static str,
        c: &[f32],
    ) -> Result<(), MotionError> {
        let w = self.coeff_width(layout);
        if c.len() != w {
            return Err(MotionError::ShapeMismatch {
                what,
                expected: w,
                got: c.len(),
            });
        }
        check_finite(what, c)
    }

    /// The grid motion of coefficients `c` (`K·d`, `c_{k,j}` at `k·d + j`): writes
    /// `q_{l,j} = Σ_k B0[l,k] c_{k,j}`, `q̇_{l,j} = Σ_k B1[l,k] c_{k,j}`,
    /// `q̈_{l,j} = Σ_k B2[l,k] c_{k,j}` into the three channels of `out` (`L·3d`), summing in
    /// f64.
    ///
    /// `Err` on a layout of another horizon, wrong lengths, or non-finite coefficients
    /// (`out` is then untouched).
    pub fn grid_motion(
        &self,
        layout: &MotionLayout,
        coeffs: &[f32],
        out: &mut [f32],
    ) -> Result<(), MotionError> {
        self.check_layout(layout)?;
        self.check_coeffs(layout, "spline coefficients", coeffs)?;
        layout.check_width("grid motion output", out.len())?;
        let (k, d) = (self.space.control_points, layout.dof);
        for l in 0..self.len {
            for c in Channel::ALL {
                let (lo, hi) = self.support[c as usize][l];
                let row = &self.mats[c as usize][l * k + lo..l * k + hi];
                for j in 0..d {
                    let s: f64 = row
                        .iter()
                        .zip(lo..)
                        .map(|(b, i)| b * coeffs[i * d + j] as f64)
                        .sum();
                    out[layout.index(l, c, j)] = s as f32;
                }
            }
        }
        Ok(())
    }

    /// [`SplineBasis::grid_motion`] into a new vector of width `L·3d`.
    pub fn to_grid(&self, layout: &MotionLayout, coeffs: &[f32]) -> Result<Vec<f32>, MotionError> {
        let mut out = vec![0.0; layout.width()];
        self.grid_motion(layout, coeffs, &mut out)?;
        Ok(out)
    }

    /// Least-squares fit of the positions of a grid motion (`L·3d`; velocities and
    /// accelerations are ignored) with exact endpoints: `c_0 = start`, `c_{K−1} = goal`, and
    /// the interior `c_I` (`I = 1 … K−2`) minimising `Σ_{l,j} ((B0 c)_{l,j} − q_{l,j})²`, i.e.
    ///
    /// `c_I = (B0_Iᵀ B0_I)⁻¹ B0_Iᵀ (q − B0[·,0] c_0 − B0[·,K−1] c_{K−1})`
    ///
    /// with the operator `F = B0_I⁺` precomputed in [`SplineBasis::new`] (`O(K·L·d)` per
    /// motion, f64). When `q` is itself a spline of this space the fit returns it (up to
    /// [`SplineBasis::fit_condition`] times the f32 rounding of `q`).
    /// Returns `K·d` coefficients, coefficient-major; `start` and `goal` are copied bit-exact,
    /// and clamping makes `q(0) = start`, `q(1) = goal`.
    ///
    /// `Err` on a layout of another horizon, wrong lengths or non-finite input.
    pub fn fit(
        &self,
        layout: &MotionLayout,
        motion: &[f32],
        start: &[f32],
        goal: &[f32],
    ) -> Result<Vec<f32>, MotionError> {
        self.check_layout(layout)?;
        layout.check_width("motion to fit", motion.len())?;
        let d = layout.dof;
        for (what, v) in [("fit start", start), ("fit goal", goal)] {
            if v.len() != d {
                return Err(MotionError::ShapeMismatch {
                    what,
                    expected: d,
                    got: v.len(),
                });
            }
            check_finite(what, v)?;
        }
        for l in 0..self.len {
            for j in 0..d {
                if !motion[layout.index(l, Channel::Position, j)].is_finite() {
                    return Err(MotionError::NonFinite("motion to fit"));
                }
            }
        }
        let (k, len) = (self.space.control_points, self.len);
        let n = k - 2;
        let mut c = vec![0.0f32; k * d];
        c[..d].copy_from_slice(start);
        c[(k - 1) * d..].copy_from_slice(goal);
        for j in 0..d {
            let q = layout.extract_f64(motion, Channel::Position, j);
            let (s, g) = (start[j] as f64, goal[j] as f64);
            for a in 0..n {
                let f = &self.fit_op[a * len..(a + 1) * len];
                let fq: f64 = f.iter().zip(&q).map(|(x, y)| x * y).sum();
                let v = fq - self.fit_start[a] * s - self.fit_goal[a] * g;
                c[(a + 1) * d + j] = v as f32;
            }
        }
        Ok(c)
    }

    /// The transpose of [`SplineBasis::grid_motion`]: pulls a grid-motion direction `g`
    /// (`L·3d`, e.g. a gradient) back to coefficient space,
    /// `(Aᵀ g)_{k,j} = Σ_l (B0[l,k] g^q_{l,j} + B1[l,k] g^q̇_{l,j} + B2[l,k] g^q̈_{l,j})`,
    /// `K·d` numbers, coefficient-major, summed in f64. It satisfies
    /// `⟨grid_motion(c), g⟩ = ⟨c, adjoint(g)⟩`.
    ///
    /// `Err` on a layout of another horizon, a wrong length or non-finite entries.
    pub fn adjoint(&self, layout: &MotionLayout, g: &[f32]) -> Result<Vec<f32>, MotionError> {
        self.check_layout(layout)?;
        layout.check_width("grid direction", g.len())?;
        check_finite("grid direction", g)?;
        let (k, d) = (self.space.control_points, layout.dof);
        let mut acc = vec![0.0f64; k * d];
        for l in 0..self.len {
            for c in Channel::ALL {
                let (lo, hi) = self.support[c as usize][l];
                let row = &self.mats[c as usize][l * k + lo..l * k + hi];
                for j in 0..d {
                    let gv = g[layout.index(l, c, j)] as f64;
                    if gv == 0.0 {
                        continue;
                    }
                    for (b, i) in row.iter().zip(lo..) {
                        acc[i * d + j] += b * gv;
                    }
                }
            }
        }
        Ok(acc.into_iter().map(|x| x as f32).collect())
    }
}

fn check_finite(what: &'static str, v: &[f32]) -> Result<(), MotionError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(MotionError::NonFinite(what))
    }
}
