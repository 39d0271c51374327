//! The general smoothing QP the expert planner reuses (one step of an SQP with linearised
//! obstacles).

use clarabel::algebra::CscMatrix;
use xflowmp_motion::MotionLayout;

use crate::constraints::{check_endpoints, check_finite, Indexer, Inequalities};
use crate::objective::LeastSquares;
use crate::{qp, DiffOperator, LimitKind, Limits, LimitsError, SolveStatus};

/// Fixed endpoints `q_0 = start`, `q_{L−1} = goal` (d numbers each).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Endpoints {
    /// `q_0`.
    pub start: Vec<f64>,
    /// `q_{L−1}`.
    pub goal: Vec<f64>,
}

/// A linear inequality on one sample that may couple coordinates: `normal · q_sample ≥ offset`.
///
/// A linearised obstacle with signed distance `sd(q) ≈ sd(q̄) + ∇sd(q̄)·(q − q̄)` and margin
/// `m` is `normal = ∇sd(q̄)`, `offset = m − sd(q̄) + ∇sd(q̄)·q̄` (the normal points away from
/// the obstacle).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HalfSpace {
    /// Sample index `l` in `0 … L−1`.
    pub sample: usize,
    /// Normal `n` (d numbers).
    pub normal: Vec<f64>,
    /// Offset `β` in `n·q_l ≥ β`.
    pub offset: f64,
}

/// The smoothing QP over positions `q` (`L × d`, sample-major: entry `l·d + j`):
///
/// ```text
/// minimise   J(q) = Σ_j Σ_l ((Δ² q_j)_l)²  +  w · ‖q − q_ref‖²     (Δ²(q_j − q_ref,j) for
///                                                                Smoothness::Deviation)
/// subject to q_0 = start, q_{L−1} = goal                        (exact, eliminated)
///            lower ≤ q_l ≤ upper, |D₁q| ≤ v_max, |D₂q| ≤ a_max, |D₃q| ≤ j_max   (if limits)
///            n_k · q_{l_k} ≥ β_k  for every half-space k
/// ```
///
/// `Δ²` is the second-difference operator of [`xflowmp_motion::diff::second_derivative`] with
/// unit step, i.e. `Δ²q = dt²·q̈`: the smoothness term is in position units², like the tracking
/// term, so `w` does not depend on `dt`. `D₁, D₂, D₃` are the operators of [`DiffOperator`]
/// with step `dt`, so `limits` are in position units per time unit of `dt`. Inequalities hold
/// to clarabel's tolerance (~1e-8 relative); the endpoints hold exactly.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SmoothingProblem {
    /// Horizon `L ≥ 2`.
    pub len: usize,
    /// Degrees of freedom `d ≥ 1`.
    pub dof: usize,
    /// Time step `dt > 0` between samples (for the limits).
    pub dt: f64,
    /// Reference positions `q_ref`, `L·d` numbers sample-major (its endpoints are ignored).
    pub q_ref: Vec<f64>,
    /// Tracking weight `w ≥ 0`.
    pub weight: f64,
    /// Fixed start and goal.
    pub endpoints: Endpoints,
    /// Optional dynamic limits (units of `q` and `dt`).
    pub limits: Option<Limits>,
    /// Linear inequalities `n·q_l ≥ β`.
    pub halfspaces: Vec<HalfSpace>,
    /// What the smoothness term penalises.
    #[serde(default)]
    pub smoothness: Smoothness,
    /// With `limits`, also bound the forward differences `|q_{l+1} − q_l|/dt ≤ v_max`. The
    /// velocity rows otherwise use the motion's central differences, which cannot see an
    /// odd–even zigzag: without an acceleration limit a velocity-bound QP can put one into its
    /// solution (a Gen3 repair came out at TJ ≈ 4000 from a sample at 94).
    #[serde(default)]
    pub forward_velocity: bool,
}

/// The smoothness term of a [`SmoothingProblem`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Smoothness {
    /// `Σ‖Δ²q‖²`, the motion's own accelerations: smoothing a rough route (the experts').
    #[default]
    Absolute,
    /// `Σ‖Δ²(q − q_ref)‖²`, the deviation's accelerations: repairing a smooth reference. It
    /// costs nothing where `q = q_ref`, so the reference's shape is kept, and it spreads a
    /// forced change (a half-space) over `≈ (16/w)^¼` samples instead of bending the motion
    /// at the constrained samples alone.
    Deviation,
}

/// The solution of a [`SmoothingProblem`].
#[derive(Debug, Clone, PartialEq)]
pub struct SmoothingSolution {
    /// Positions `q`, `L·d` sample-major, endpoints exactly `start` and `goal`.
    pub positions: Vec<f64>,
    /// Objective `J(q)` at the solution.
    pub objective: f64,
    /// How the QP ended.
    pub status: SolveStatus,
    /// Interior-point iterations.
    pub iterations: u32,
}

impl SmoothingProblem {
    /// Checks every shape and number; called by [`SmoothingProblem::solve`].
    pub fn validate(&self) -> Result<(), LimitsError> {
        MotionLayout::new(self.len, self.dof)?;
        crate::check_size(self.len, self.dof)?;
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return Err(LimitsError::OutOfRange {
                what: "dt",
                value: self.dt,
                range: "(0, ∞)",
            });
        }
        if !(self.weight.is_finite() && self.weight >= 0.0) {
            return Err(LimitsError::OutOfRange {
                what: "weight w",
                value: self.weight,
                range: "[0, ∞)",
            });
        }
        let n = self.len * self.dof;
        if self.q_ref.len() != n {
            return Err(LimitsError::ShapeMismatch {
                what: "q_ref (L·d)",
                expected: n,
                got: self.q_ref.len(),
            });
        }
        check_finite("q_ref", &self.q_ref)?;
        for (what, v) in [
            ("endpoints.start", &self.endpoints.start),
            ("endpoints.goal", &self.endpoints.goal),
        ] {
            if v.len() != self.dof {
                return Err(LimitsError::ShapeMismatch {
                    what,
                    expected: self.dof,
                    got: v.len(),
                });
            }
            check_finite(what, v)?;
        }
        if let Some(l) = &self.limits {
            l.validate()?;
            if l.dof() != self.dof {
                return Err(LimitsError::ShapeMismatch {
                    what: "limits coordinates",
                    expected: self.dof,
                    got: l.dof(),
                });
            }
        }
        for h in &self.halfspaces {
            if h.sample >= self.len {
                return Err(LimitsError::ShapeMismatch {
                    what: "half-space sample (must be < L)",
                    expected: self.len,
                    got: h.sample,
                });
            }
            if h.normal.len() != self.dof {
                return Err(LimitsError::ShapeMismatch {
                    what: "half-space normal",
                    expected: self.dof,
                    got: h.normal.len(),
                });
            }
            check_finite("half-space normal", &h.normal)?;
            check_finite("half-space offset", &[h.offset])?;
        }
        Ok(())
    }

    /// Solves the QP and returns the positions (`L·d`, sample-major).
    pub fn solve(&self) -> Result<Vec<f64>, LimitsError> {
        self.solve_detailed().map(|s| s.positions)
    }

    /// Solves the QP and returns the positions with objective, status and iterations.
    ///
    /// Errors: invalid input; endpoints outside the position bounds or `|goal − start| >
    /// v_max·T` (checked before solving); a half-space violated at a fixed endpoint;
    /// [`LimitsError::Infeasible`] naming the binding families from clarabel's certificate;
    /// [`LimitsError::Solver`] when clarabel fails otherwise.
    pub fn solve_detailed(&self) -> Result<SmoothingSolution, LimitsError> {
        self.validate()?;
        let (len, d) = (self.len, self.dof);
        let s = &self.endpoints;
        if let Some(l) = &self.limits {
            check_endpoints(l, &s.start, &s.goal, len, self.dt)?;
        }
        for (k, h) in self.halfspaces.iter().enumerate() {
            if h.sample == 0 || h.sample + 1 == len {
                let q = if h.sample == 0 { &s.start } else { &s.goal };
                let lhs: f64 = h.normal.iter().zip(q).map(|(a, b)| a * b).sum();
                if lhs < h.offset - 1e-12 * (1.0 + h.offset.abs()) {
                    return Err(LimitsError::HalfSpaceAtEndpoint {
                        index: k,
                        sample: h.sample,
                        amount: h.offset - lhs,
                    });
                }
            }
        }
        let nf = len - 2;
        let n = nf * d;
        let idx = Indexer {
            len,
            dof: d,
            stride: nf,
        };
        let ends: Vec<f64> = s.start.iter().chain(&s.goal).copied().collect();
        let mut positions = vec![0.0; len * d];
        positions[..d].copy_from_slice(&s.start);
        positions[(len - 1) * d..].copy_from_slice(&s.goal);
        if n == 0 {
            return Ok(SmoothingSolution {
                objective: self.objective(&positions),
                positions,
                status: SolveStatus::Trivial,
                iterations: 0,
            });
        }

        // Inequalities: limits per coordinate, then half-spaces (`−n·q_l ≤ −β`).
        let mut ineq = Inequalities::new(n);
        if let Some(l) = &self.limits {
            for j in 0..d {
                ineq.push_limits(&idx, j, l, self.dt, self.forward_velocity);
            }
        }
        for h in &self.halfspaces {
            if h.sample != 0 && h.sample + 1 != len {
                let terms = h.normal.iter().enumerate().map(|(j, &c)| (h.sample, j, -c));
                ineq.push(&idx, terms, -h.offset, LimitKind::HalfSpace);
            }
        }
        let b = ineq.rhs(&ends, None)?;

        // Objective ½xᵀPx + cᵀx = J(q) − const: with Δ²q = Mx + r (r from the endpoints),
        // ‖Mx + r‖² + w‖x − x_ref‖² gives P = 2(MᵀM + wI), c = 2(Mᵀr − w·x_ref).
        let (p, c) = self.objective_terms(&idx, &ends);
        let sol = if ineq.len() == 0 {
            qp::solve_unconstrained(&p, &c)?
        } else {
            qp::solve(&p, &c, &ineq.matrix(), &b, &ineq.kinds(), None)?
        };
        for j in 0..d {
            for l in 1..len - 1 {
                positions[l * d + j] = sol.x[j * nf + l - 1];
            }
        }
        Ok(SmoothingSolution {
            objective: self.objective(&positions),
            positions,
            status: sol.status,
            iterations: sol.iterations,
        })
    }

    /// `(P, c)` of the objective in the free variables (upper triangle of `P`).
    fn objective_terms(&self, idx: &Indexer, ends: &[f64]) -> (CscMatrix<f64>, Vec<f64>) {
        let (len, d) = (self.len, self.dof);
        let d2 = DiffOperator::acceleration(len, 1.0);
        let mut objective = LeastSquares::new(idx.stride * d);
        for j in 0..d {
            let q_ref: Vec<f64> = (0..len).map(|l| self.q_ref[l * d + j]).collect();
            let shape = match self.smoothness {
                Smoothness::Absolute => None,
                // The same operator as `d2` (its docs), applied to the reference.
                Smoothness::Deviation => Some(xflowmp_motion::diff::second_derivative(&q_ref, 1.0)),
            };
            objective.add_operator(idx, j, &d2, 1.0, shape.as_deref(), ends);
            objective.add_tracking(idx, j, self.weight, &q_ref);
        }
        objective.build()
    }

    /// `J(q) = Σ_j ‖Δ² q_j‖² + w‖q − q_ref‖²` for positions `q` (`L·d`, sample-major), with
    /// `Δ²(q_j − q_ref,j)` for [`Smoothness::Deviation`]; the endpoint samples contribute to the
    /// tracking term like any other.
    pub fn objective(&self, positions: &[f64]) -> f64 {
        let (len, d) = (self.len, self.dof);
        let mut smooth = 0.0;
        for j in 0..d {
            let qj: Vec<f64> = (0..len)
                .map(|l| match self.smoothness {
                    Smoothness::Absolute => positions[l * d + j],
                    Smoothness::Deviation => positions[l * d + j] - self.q_ref[l * d + j],
                })
                .collect();
            smooth += xflowmp_motion::diff::second_derivative(&qj, 1.0)
                .iter()
                .map(|a| a * a)
                .sum::<f64>();
        }
        let track: f64 = positions
            .iter()
            .zip(&self.q_ref)
            .map(|(a, b)| (a - b) * (a - b))
            .sum();
        smooth + self.weight * track
    }
}
