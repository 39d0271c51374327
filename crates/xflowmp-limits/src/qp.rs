//! A thin wrapper over clarabel: `min ½xᵀPx + qᵀx  s.t.  Ax ≤ b` with typed outcomes.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
};

use crate::{LimitKind, LimitsError};

/// How a QP ended when it produced a solution.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum SolveStatus {
    /// Nothing to solve: no free variable (L = 2) or no constraint (closed form).
    Trivial,
    /// clarabel converged to full accuracy.
    Solved,
    /// clarabel converged to its reduced accuracy (still reported as a solution).
    AlmostSolved,
}

impl SolveStatus {
    /// The worse of two statuses (`AlmostSolved` > `Solved` > `Trivial`).
    pub fn worst(self, other: Self) -> Self {
        use SolveStatus::*;
        match (self, other) {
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

/// Solves `min ½xᵀPx + qᵀx  s.t.  Ax + s = b, s ≥ 0` with clarabel (`P` upper triangle or
/// full, symmetric positive semidefinite). `kinds[r]` names row `r`'s limit family so that an
/// infeasibility certificate can say which limits bind.
pub(crate) fn solve(
    p: &CscMatrix<f64>,
    q: &[f64],
    a: &CscMatrix<f64>,
    b: &[f64],
    kinds: &[LimitKind],
    coordinate: Option<usize>,
) -> Result<QpSolution, LimitsError> {
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        // Tight tolerances: limits must hold to ~1e-9 after the solve, and the objective is a
        // plain distance, so the extra iterations are cheap.
        .tol_gap_abs(1e-10)
        .tol_gap_rel(1e-10)
        .tol_feas(1e-10)
        .max_iter(200)
        .presolve_enable(false)
        .build()
        .map_err(|e| LimitsError::Solver {
            coordinate,
            status: format!("settings: {e}"),
        })?;
    let cones = [NonnegativeConeT(b.len())];
    let mut solver =
        DefaultSolver::new(p, q, a, b, &cones, settings).map_err(|e| LimitsError::Solver {
            coordinate,
            status: format!("setup: {e}"),
        })?;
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

/// `min ½xᵀPx + qᵀx` without constraints (`P` positive definite), still through clarabel
/// (with an empty constraint set) so that one factorisation code path serves every case.
pub(crate) fn solve_unconstrained(
    p: &CscMatrix<f64>,
    q: &[f64],
) -> Result<QpSolution, LimitsError> {
    let a = CscMatrix::zeros((0, q.len()));
    solve(p, q, &a, &[], &[], None)
}
