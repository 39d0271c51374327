//! Inequality rows `a·x ≤ b` over the free samples, with the fixed endpoints eliminated.
//!
//! The endpoints `q_0 = start`, `q_{L−1} = goal` are substituted rather than imposed as
//! equality rows: they then hold *exactly* (no solver tolerance) and the QP is smaller. A row
//! `Σ_l c_l q_l ≤ β` becomes `Σ_{free l} c_l q_l ≤ β − c_0·start − c_{L−1}·goal`; its constant
//! part is kept separately so the right-hand side can be rebuilt per motion without touching
//! the matrix.

use clarabel::algebra::CscMatrix;

use crate::{DiffOperator, LimitKind, Limits, LimitsError};

/// One inequality row `free·x + Σ ends_k·e_k ≤ bound`, `e` the vector `[start…, goal…]`.
#[derive(Debug, Clone)]
struct Row {
    free: Vec<(usize, f64)>,
    ends: Vec<(usize, f64)>,
    bound: f64,
    kind: LimitKind,
}

/// A set of inequality rows over `n` free variables, buildable into clarabel's `A` and `b`.
#[derive(Debug, Clone, Default)]
pub(crate) struct Inequalities {
    n: usize,
    rows: Vec<Row>,
    /// Rows without free variable: only a check on the endpoints.
    constant: Vec<Row>,
}

/// Where sample `l` of coordinate `j` lives: a free variable or an endpoint entry.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Indexer {
    /// Horizon `L`.
    pub len: usize,
    /// Number of coordinates `d` in the endpoint vector `[start_0…start_{d−1}, goal_0…]`.
    pub dof: usize,
    /// First variable index of coordinate `j` is `base(j) = j·stride`.
    pub stride: usize,
}

impl Indexer {
    /// `Ok(var)` for a free sample, `Err(endpoint index)` for `l = 0` or `l = L − 1`.
    pub fn locate(&self, l: usize, j: usize) -> Result<usize, usize> {
        if l == 0 {
            Err(j)
        } else if l + 1 == self.len {
            Err(self.dof + j)
        } else {
            Ok(j * self.stride + l - 1)
        }
    }
}

impl Inequalities {
    /// An empty set over `n` free variables.
    pub fn new(n: usize) -> Self {
        Self {
            n,
            ..Self::default()
        }
    }

    /// Number of rows that go to the solver.
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// Limit family of each solver row.
    pub fn kinds(&self) -> Vec<LimitKind> {
        self.rows.iter().map(|r| r.kind).collect()
    }

    /// Adds `Σ_{(l,j,c) ∈ terms} c·q_{l,j} ≤ bound`.
    pub fn push(
        &mut self,
        idx: &Indexer,
        terms: impl IntoIterator<Item = (usize, usize, f64)>,
        bound: f64,
        kind: LimitKind,
    ) {
        let mut row = Row {
            free: Vec::new(),
            ends: Vec::new(),
            bound,
            kind,
        };
        for (l, j, c) in terms {
            if c == 0.0 {
                continue;
            }
            match idx.locate(l, j) {
                Ok(v) => row.free.push((v, c)),
                Err(e) => row.ends.push((e, c)),
            }
        }
        // Scale the row to unit largest coefficient: the same half-space, but acceleration
        // rows (coefficients ~1/h²) and position rows (~1) become comparable, which keeps the
        // KKT system well conditioned.
        let scale = row
            .free
            .iter()
            .chain(&row.ends)
            .fold(0.0f64, |m, &(_, c)| m.max(c.abs()));
        if scale > 0.0 {
            for (_, c) in row.free.iter_mut().chain(row.ends.iter_mut()) {
                *c /= scale;
            }
            row.bound /= scale;
        }
        if row.free.is_empty() {
            self.constant.push(row);
        } else {
            self.rows.push(row);
        }
    }

    /// Adds `|D q_j| ≤ b` for every row of `D` as the two rows `D q_j ≤ b`, `−D q_j ≤ b`
    /// (clarabel has no box cone). Skipped when `b = +∞`.
    pub fn push_two_sided(
        &mut self,
        idx: &Indexer,
        j: usize,
        op: &DiffOperator,
        b: f64,
        kind: LimitKind,
    ) {
        if b == f64::INFINITY {
            return;
        }
        for stencil in op.rows() {
            for sign in [1.0, -1.0] {
                self.push(idx, stencil.iter().map(|&(l, c)| (l, j, sign * c)), b, kind);
            }
        }
    }

    /// Adds every limit of coordinate `j` (positions on free samples only; the endpoints are
    /// checked by [`check_endpoints`]), with difference step `h`; `forward_velocity` also
    /// bounds the forward differences ([`DiffOperator::forward_velocity`]).
    pub fn push_limits(
        &mut self,
        idx: &Indexer,
        j: usize,
        limits: &Limits,
        h: f64,
        forward_velocity: bool,
    ) {
        for (kind, op) in limit_operators(idx.len, h, forward_velocity, limits) {
            self.push_limit_rows(idx, j, limits, kind, &op);
        }
    }

    /// [`Inequalities::push_limits`] for variables that are the `K` coefficients of a basis
    /// `B` (`L × K`, row-major; `idx` indexes the coefficients): every grid row `a·q ≤ b`
    /// becomes `(a B)·c ≤ b`, so the limits hold at the `L` samples of `q = B c`.
    #[allow(clippy::too_many_arguments)]
    pub fn push_limits_in_basis(
        &mut self,
        idx: &Indexer,
        j: usize,
        limits: &Limits,
        h: f64,
        len: usize,
        basis: &[f64],
        forward_velocity: bool,
    ) -> Result<(), LimitsError> {
        for (kind, op) in limit_operators(len, h, forward_velocity, limits) {
            let op = op
                .compose(basis, idx.len)
                .ok_or(LimitsError::ShapeMismatch {
                    what: "basis matrix (L × K)",
                    expected: len * idx.len,
                    got: basis.len(),
                })?;
            self.push_limit_rows(idx, j, limits, kind, &op);
        }
        Ok(())
    }

    /// The rows of `op` bounded by coordinate `j`'s limit of `kind`: two-sided, as rows
    /// `±op·q ≤ bound` (positions: `op·q ≤ upper`, `−op·q ≤ −lower`); none for an infinite
    /// bound.
    fn push_limit_rows(
        &mut self,
        idx: &Indexer,
        j: usize,
        limits: &Limits,
        kind: LimitKind,
        op: &DiffOperator,
    ) {
        let bound = match kind {
            LimitKind::Position => {
                for stencil in op.rows() {
                    let terms = |sign: f64| stencil.iter().map(move |&(l, c)| (l, j, sign * c));
                    if limits.upper[j] < f64::INFINITY {
                        self.push(idx, terms(1.0), limits.upper[j], kind);
                    }
                    if limits.lower[j] > f64::NEG_INFINITY {
                        self.push(idx, terms(-1.0), -limits.lower[j], kind);
                    }
                }
                return;
            }
            LimitKind::Velocity => limits.v_max[j],
            LimitKind::Acceleration => limits.a_max[j],
            LimitKind::Jerk => match &limits.j_max {
                Some(jm) => jm[j],
                None => return,
            },
            // Half-spaces are the smoothing problem's own rows, not a limit of `limits`.
            LimitKind::HalfSpace => return,
        };
        self.push_two_sided(idx, j, op, bound, kind);
    }

    /// Slacks `b_r − a_r·x` of the solver rows (`≥ 0` where a row holds).
    pub fn slacks(&self, x: &[f64], b: &[f64]) -> Vec<f64> {
        self.rows
            .iter()
            .zip(b)
            .map(|(row, &br)| br - row.free.iter().map(|&(k, c)| c * x[k]).sum::<f64>())
            .collect()
    }

    /// The matrix `A` (`rows × n`) of the solver rows.
    pub fn matrix(&self) -> CscMatrix<f64> {
        let (mut i, mut j, mut v) = (Vec::new(), Vec::new(), Vec::new());
        for (r, row) in self.rows.iter().enumerate() {
            for &(k, c) in &row.free {
                i.push(r);
                j.push(k);
                v.push(c);
            }
        }
        CscMatrix::new_from_triplets(self.rows.len(), self.n, i, j, v)
    }

    /// Right-hand side `b_r = bound_r − Σ ends_k·e_k` for endpoint vector `e`, after checking
    /// the rows that involve only endpoints (`Err(Infeasible)` naming their family).
    pub fn rhs(&self, ends: &[f64], coordinate: Option<usize>) -> Result<Vec<f64>, LimitsError> {
        let value = |row: &Row| row.bound - row.ends.iter().map(|&(k, c)| c * ends[k]).sum::<f64>();
        for row in &self.constant {
            let slack = value(row);
            // A tiny tolerance: these rows are exact arithmetic on given numbers.
            if slack < -1e-12 * (1.0 + row.bound.abs()) {
                return Err(LimitsError::Infeasible {
                    coordinate,
                    binding: vec![row.kind],
                });
            }
        }
        Ok(self.rows.iter().map(value).collect())
    }
}

/// Checks `lower ≤ start, goal ≤ upper` and the cheap reachability bound
/// `|goal − start| ≤ v_max·T`, `T = (L − 1)·h`, for every coordinate.
///
/// Why this is the right pre-check: the straight line from start to goal has constant
/// velocity `(goal − start)/T` and zero acceleration and jerk under every operator of
/// [`DiffOperator`], and stays inside the (convex) position box, so it is feasible whenever the
/// check passes. Conversely, for odd `L` the central differences at the odd samples telescope
/// to `|goal − start| ≤ v_max·T`, so there the check is exact; for even `L` the one-sided end
/// stencils enter, and any remaining infeasibility is caught by clarabel's certificate.
/// The grid operators whose rows the limits bound, in the order their rows are pushed:
/// positions at the free samples `1 … L−2` (the endpoints are checked by [`check_endpoints`]),
/// the central velocity differences, the forward ones when `forward_velocity`, acceleration, and
/// jerk when `limits` bound it.
fn limit_operators(
    len: usize,
    h: f64,
    forward_velocity: bool,
    limits: &Limits,
) -> Vec<(LimitKind, DiffOperator)> {
    let mut ops = vec![
        (LimitKind::Position, DiffOperator::free_samples(len)),
        (LimitKind::Velocity, DiffOperator::velocity(len, h)),
    ];
    if forward_velocity {
        ops.push((LimitKind::Velocity, DiffOperator::forward_velocity(len, h)));
    }
    ops.push((LimitKind::Acceleration, DiffOperator::acceleration(len, h)));
    if limits.j_max.is_some() {
        ops.push((LimitKind::Jerk, DiffOperator::jerk(len, h)));
    }
    ops
}

pub(crate) fn check_endpoints(
    limits: &Limits,
    start: &[f64],
    goal: &[f64],
    len: usize,
    h: f64,
) -> Result<(), LimitsError> {
    let horizon = (len as f64 - 1.0) * h;
    for j in 0..limits.dof() {
        for (endpoint, value) in [("start", start[j]), ("goal", goal[j])] {
            if value < limits.lower[j] || value > limits.upper[j] {
                return Err(LimitsError::EndpointOutOfBounds {
                    endpoint,
                    coordinate: j,
                    value,
                    lower: limits.lower[j],
                    upper: limits.upper[j],
                });
            }
        }
        let distance = (goal[j] - start[j]).abs();
        let reach = limits.v_max[j] * horizon;
        // Relative slack so that a motion exactly at the limit is not rejected by rounding.
        if distance > reach * (1.0 + 1e-12) {
            return Err(LimitsError::GoalUnreachable {
                coordinate: j,
                distance,
                v_max: limits.v_max[j],
                horizon,
                reach,
            });
        }
    }
    Ok(())
}

/// `Err(NonFinite)` at the first NaN or infinite entry of `v`.
pub(crate) fn check_finite(what: &'static str, v: &[f64]) -> Result<(), LimitsError> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(index) => Err(LimitsError::NonFinite { what, index }),
        None => Ok(()),
    }
}
