//! A thin wrapper over clarabel: `min ½xᵀPx + qᵀx  s.t.  Ax ≤ b` with typed outcomes, and a
//! prepared form that keeps solvers for a fixed `(P, A)` and only swaps `q` and `b`.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT,
    SolverStatus,
};

use crate::band::{symmetric_product, BandCholesky};
use crate::{LimitKind, LimitsError};

/// How a QP ended when it produced a solution.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum SolveStatus {
    /// Nothing to solve: no free variable (L = 2), or the input already satisfied every limit.
    Trivial,
    /// An exact solution: clarabel converged to full accuracy, or no limit was active and the
    /// unconstrained minimiser (one banded Cholesky solve, reported with 0 iterations) was
    /// taken.
    Solved,
    /// clarabel converged to its reduced accuracy (still reported as a solution).
    AlmostSolved,
    /// The state-tracking QP failed numerically (its objective is ill-conditioned, entries up
    /// to `w_a/Δu⁴`), and the result is the two-stage substitute: the Euclidean projection of
    /// the unconstrained tracking minimiser. Feasible, but not the exact optimum.
    Fallback,
}

impl SolveStatus {
    /// The worse of two statuses (`Fallback` > `AlmostSolved` > `Solved` > `Trivial`).
    pub fn worst(self, other: Self) -> Self {
        use SolveStatus::*;
        match (self, other) {
            (Fallback, _) | (_, Fallback) => Fallback,
            (AlmostSolved, _) | (_, AlmostSolved) => AlmostSolved,
            (Solved, _) | (_, Solved) => Solved,
            _ => Trivial,
        }
    }
}

/// Primal solution of a QP with its status and iteration count.
#[derive(Debug, Clone)]
pub(crate) struct QpSolution {
    pub x: Vec<f64>,
    pub status: SolveStatus,
    pub iterations: u32,
}

/// Settings shared by every solve. Presolve stays off so that `q` and `b` can be updated in
/// a kept solver; clarabel's default tolerances (1e-8) suffice because callers that need
/// exact feasibility polish the result (see `Projector`).
fn settings(coordinate: Option<usize>, refine: bool) -> Result<DefaultSettings<f64>, LimitsError> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(200)
        .presolve_enable(false)
        // For the projection (P = I, rows scaled to unit coefficients) the KKT system is well
        // conditioned: there iterative refinement (half the solve time) is off, and turned on
        // only for a retry when a solve fails numerically.
        .iterative_refinement_enable(refine)
        .build()
        .map_err(|e| LimitsError::Solver {
            coordinate,
            status: format!("settings: {e}"),
        })
}

fn new_solver(
    p: &CscMatrix<f64>,
    q: &[f64],
    a: &CscMatrix<f64>,
    b: &[f64],
    coordinate: Option<usize>,
    refine: bool,
) -> Result<DefaultSolver<f64>, LimitsError> {
    let cones = [NonnegativeConeT(b.len())];
    DefaultSolver::new(p, q, a, b, &cones, settings(coordinate, refine)?).map_err(|e| {
        LimitsError::Solver {
            coordinate,
            status: format!("setup: {e}"),
        }
    })
}

/// Runs a set-up solver and maps its status.
fn run(
    solver: &mut DefaultSolver<f64>,
    a: &CscMatrix<f64>,
    kinds: &[LimitKind],
    coordinate: Option<usize>,
) -> Result<QpSolution, LimitsError> {
    solver.solve();
    let sol = &solver.solution;
    let status = match sol.status {
        SolverStatus::Solved => SolveStatus::Solved,
        SolverStatus::AlmostSolved => SolveStatus::AlmostSolved,
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
            return Err(LimitsError::Infeasible {
                coordinate,
                binding: certificate_families(&sol.z, a, kinds),
            });
        }
        other => {
            return Err(LimitsError::Solver {
                coordinate,
                status: format!("{other:?}"),
            })
        }
    };
    if sol.x.iter().any(|v| !v.is_finite()) {
        return Err(LimitsError::Solver {
            coordinate,
            status: "non-finite solution".into(),
        });
    }
    Ok(QpSolution {
        x: sol.x.clone(),
        status,
        iterations: sol.iterations,
    })
}

/// Solves `min ½xᵀPx + qᵀx  s.t.  Ax + s = b, s ≥ 0` once with clarabel (`P` upper triangle
/// or full, symmetric positive semidefinite), with iterative refinement: the smoothing
/// objective `ΔᵀΔ` has condition number ~L⁴, and one-off solves are not the hot path.
/// `kinds[r]` names row `r`'s limit family so that an infeasibility certificate can say which
/// limits bind.
pub(crate) fn solve(
    p: &CscMatrix<f64>,
    q: &[f64],
    a: &CscMatrix<f64>,
    b: &[f64],
    kinds: &[LimitKind],
    coordinate: Option<usize>,
) -> Result<QpSolution, LimitsError> {
    let mut solver = new_solver(p, q, a, b, coordinate, true)?;
    run(&mut solver, a, kinds, coordinate)
}

/// A numerical failure (not infeasibility) is retried once with iterative refinement on.
fn retry_on_failure(
    first: Result<QpSolution, LimitsError>,
    again: impl FnOnce() -> Result<QpSolution, LimitsError>,
) -> Result<QpSolution, LimitsError> {
    match first {
        Err(LimitsError::Solver { .. }) => again(),
        other => other,
    }
}

/// `min ½xᵀPx + qᵀx` without constraints (`P` positive definite), still through clarabel
/// (with an empty constraint set) so that one factorisation code path serves every case.
pub(crate) fn solve_unconstrained(
    p: &CscMatrix<f64>,
    q: &[f64],
) -> Result<QpSolution, LimitsError> {
    let a = CscMatrix::zeros((0, q.len()));
    solve(p, q, &a, &[], &[], None)
}

/// [`solve_unconstrained`] for a banded `P` (the projection's): `x = −P⁻¹q` by a banded
/// Cholesky factorisation and one step of iterative refinement `x ← x + P⁻¹(−q − Px)`
/// (`P`'s entries reach `w_a/Δu⁴`, so the refinement recovers the digits its condition
/// number costs). Falls back to clarabel when `P` is not numerically positive definite.
pub(crate) fn solve_unconstrained_banded(
    p: &CscMatrix<f64>,
    q: &[f64],
) -> Result<QpSolution, LimitsError> {
    let direct = BandCholesky::factor(p).and_then(|f| {
        let rhs: Vec<f64> = q.iter().map(|v| -v).collect();
        let mut x = f.solve(&rhs)?;
        let px = symmetric_product(p, &x);
        let residual: Vec<f64> = rhs.iter().zip(&px).map(|(r, a)| r - a).collect();
        let dx = f.solve(&residual)?;
        x.iter_mut().zip(&dx).for_each(|(x, d)| *x += d);
        x.iter().all(|v| v.is_finite()).then_some(x)
    });
    match direct {
        Some(x) => Ok(QpSolution {
            x,
            status: SolveStatus::Solved,
            iterations: 0,
        }),
        None => solve_unconstrained(p, q),
    }
}

/// A QP with fixed `P` and `A` whose `q` and `b` change per solve.
///
/// Every solve builds a fresh clarabel solver. Reusing solvers through `update_q`/`update_b`
/// saved about a sixth of a projection, but a reused solver keeps the cost scaling it
/// equilibrated for its first `q`, so its result differed from a fresh one's at solver
/// tolerance, and which rows got a reused solver depended on thread timing: the planner's
/// output stopped being a function of its seed (`crates/xflowmp/tests/planner.rs`).
#[derive(Clone)]
pub(crate) struct PreparedQp {
    p: CscMatrix<f64>,
    a: CscMatrix<f64>,
    kinds: Vec<LimitKind>,
    /// Iterative refinement from the first attempt (for an ill-conditioned `P`).
    refine: bool,
}

impl std::fmt::Debug for PreparedQp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PreparedQp")
            .field("n", &self.a.n)
            .field("rows", &self.a.m)
            .finish()
    }
}

impl PreparedQp {
    /// Keeps `P`, `A` and the row families.
    pub fn new(p: CscMatrix<f64>, a: CscMatrix<f64>, kinds: Vec<LimitKind>) -> Self {
        Self {
            p,
            a,
            kinds,
            refine: false,
        }
    }

    /// Replaces `P`; `refine` turns iterative refinement on from the first attempt.
    pub fn set_p(&mut self, p: CscMatrix<f64>, refine: bool) {
        self.p = p;
        self.refine = refine;
    }

    /// Solves with linear term `q` and right-hand side `b`.
    pub fn solve(
        &self,
        q: &[f64],
        b: &[f64],
        coordinate: Option<usize>,
    ) -> Result<QpSolution, LimitsError> {
        let mut solver = new_solver(&self.p, q, &self.a, b, coordinate, self.refine)?;
        retry_on_failure(run(&mut solver, &self.a, &self.kinds, coordinate), || {
            let mut refined = new_solver(&self.p, q, &self.a, b, coordinate, true)?;
            run(&mut refined, &self.a, &self.kinds, coordinate)
        })
    }
}

/// Families of the rows that carry the primal-infeasibility certificate `z ≥ 0`
/// (`Aᵀz = 0`, `bᵀz < 0`): rows whose weight `z_r·‖a_r‖` is at least 1e-6 of the largest,
/// scale-free because every row's weight is measured against its own norm.
fn certificate_families(z: &[f64], a: &CscMatrix<f64>, kinds: &[LimitKind]) -> Vec<LimitKind> {
    let mut norms = vec![0.0f64; a.m];
    for (&r, &v) in a.rowval.iter().zip(&a.nzval) {
        norms[r] += v * v;
    }
    let w: Vec<f64> = z
        .iter()
        .zip(&norms)
        .map(|(zr, n)| zr.max(0.0) * n.sqrt())
        .collect();
    let top = w.iter().cloned().fold(0.0, f64::max);
    let mut out = Vec::new();
    if top > 0.0 {
        for (r, &wr) in w.iter().enumerate() {
            if wr >= 1e-6 * top && !out.contains(&kinds[r]) {
                out.push(kinds[r]);
            }
        }
    }
    out.sort_by_key(|k| *k as u8);
    out
}
