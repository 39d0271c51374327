//! The post-hoc projection of generated motions onto the endpoints and dynamic limits.

use clarabel::algebra::CscMatrix;
use rayon::prelude::*;
use xflowmp_motion::{diff, Channel, MotionBatch, MotionLayout, Normaliser, SplineBasis, Task};

use crate::constraints::{check_endpoints, check_finite, Indexer, Inequalities};
use crate::objective::LeastSquares;
use crate::qp::{self, PreparedQp};
use crate::{DiffOperator, Limits, LimitsError, SolveStatus, Violations};

/// Weights of the derivative terms in the projection's objective (normalised units):
///
/// ```text
/// J(q) = ‖q − q̂‖² + w_v ‖D₁q − q̂'‖² + w_a ‖D₂q − q̂''‖²
/// ```
///
/// With both weights zero (the default) the projection is the Euclidean one of design §7. With
/// positive weights and the generated `q̂', q̂''` channels as targets it finds the dynamically
/// consistent motion closest to the whole generated state `[q̂, q̂', q̂'']`: where each channel's
/// error is independent Gaussian with standard deviation `σ_c`, the weights `σ_q²/σ_c²` make it
/// the maximum-likelihood consistent motion. Finite differences of a rough `q̂` amplify its
/// error by `~1/Δu²` while the generated `q̂''` carries its own error directly, so this removes
/// the sample-to-sample jitter that the Euclidean projection keeps.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StateTracking {
    /// `w_v ≥ 0`, weight of the velocity channel.
    pub velocity: f64,
    /// `w_a ≥ 0`, weight of the acceleration channel.
    pub acceleration: f64,
}

impl StateTracking {
    /// Weights `β/s_v²`, `β/s_a²` from the channel scales `s_v, s_a` the networks were trained
    /// with ([`xflowmp_motion::ChannelScale`]): an equal error in every model-space channel,
    /// scaled by `β ≥ 0`.
    pub fn from_channel_scales(beta: f64, velocity_scale: f64, acceleration_scale: f64) -> Self {
        Self {
            velocity: beta / (velocity_scale * velocity_scale),
            acceleration: beta / (acceleration_scale * acceleration_scale),
        }
    }

    /// `true` when both weights are zero (the Euclidean projection).
    pub fn is_zero(&self) -> bool {
        self.velocity == 0.0 && self.acceleration == 0.0
    }

    fn validate(&self) -> Result<(), LimitsError> {
        for (what, value) in [
            ("velocity tracking weight", self.velocity),
            ("acceleration tracking weight", self.acceleration),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(LimitsError::OutOfRange {
                    what,
                    value,
                    range: "[0, ∞)",
                });
            }
        }
        Ok(())
    }
}

/// What one projection did.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ProjectionReport {
    /// Worst solver status over the coordinates ([`SolveStatus::Trivial`] when every
    /// coordinate was already feasible and no QP was solved).
    pub status: SolveStatus,
    /// Interior-point iterations, summed over the coordinates.
    pub iterations: u32,
    /// Violations of the input positions (endpoints taken from the task).
    pub before: Violations,
    /// Violations of the projected positions (f64, before storage as f32).
    pub after: Violations,
    /// Distance moved `‖q − q̂‖₂` over all `L·d` positions (normalised units).
    pub distance: f64,
}

/// The projections of a batch: motions (failed rows keep their input) and one outcome each.
#[derive(Debug, Clone)]
pub struct BatchProjection {
    /// The projected batch.
    pub motions: MotionBatch,
    /// Per motion, its report or why it could not be projected.
    pub reports: Vec<Result<ProjectionReport, LimitsError>>,
}

/// The QP data of one coordinate, built once.
#[derive(Debug, Clone)]
struct CoordinateQp {
    ineq: Inequalities,
    qp: PreparedQp,
}

/// The spline basis a projector in coefficient space solves through
/// ([`Projector::in_spline_space`]).
#[derive(Debug, Clone)]
struct CoefficientBasis {
    /// `K`, the control points per coordinate.
    k: usize,
    /// `B0` (`L × K`, row-major): the grid positions of the coefficients.
    positions: Vec<f64>,
    /// The interior coefficients of the straight line from 0 to 1: the Greville abscissae
    /// `ξ_k = (t_{k+1} + … + t_{k+p})/p`, `k = 1 … K−2` (B-splines reproduce linear functions
    /// with them), for `polish`.
    line: Vec<f64>,
    /// `B0`, `D₁B0` and `D₂B0` as operators on the coefficients (the objective's terms).
    ops: [DiffOperator; 3],
}

/// Targets of one coordinate over all `L` samples: positions (endpoints set to the task's)
/// and the derivative channels (empty when the tracking weights are zero).
struct CoordinateTargets {
    positions: Vec<f64>,
    velocity: Vec<f64>,
    acceleration: Vec<f64>,
}

/// A prepared projector for motions of one layout `(L, d)` in normalised units (design §2,
/// step `Δu = 1/(L−1)`):
///
/// ```text
/// q = argmin J(q)  s.t.  q_0 = start, q_{L−1} = goal, lower ≤ q ≤ upper,
///                        |D₁q| ≤ v_max, |D₂q| ≤ a_max [, |D₃q| ≤ j_max]
/// ```
///
/// with `J(q) = ‖q − q̂‖²` by default, or the state-tracking objective of [`StateTracking`]
/// ([`Projector::with_tracking`]).
///
/// The finite-difference operators are built once, as sparse CSC matrices, per coordinate (the
/// rows differ only where a coordinate has an infinite limit); each projection only rebuilds
/// the right-hand side from the endpoints. Coordinates are independent and solved in
/// parallel (rayon); a coordinate that already satisfies its limits is returned unchanged
/// without a solve (it is its own projection). clarabel solvers are kept per coordinate and
/// reused with new `q` and `b`, which skips their set-up.
///
/// The interior-point result is made exactly feasible by a tiny step towards the straight
/// line (see `polish`), so [`ProjectionReport::after`] is zero in practice.
#[derive(Debug, Clone)]
pub struct Projector {
    layout: MotionLayout,
    limits: Limits,
    tracking: StateTracking,
    coords: Vec<CoordinateQp>,
    /// `Some` when the variables are spline coefficients ([`Projector::in_spline_space`]).
    basis: Option<CoefficientBasis>,
}

impl Projector {
    /// A projector for `layout` with `limits` already in normalised units.
    pub fn new(layout: MotionLayout, limits: Limits) -> Result<Self, LimitsError> {
        let layout = MotionLayout::new(layout.len, layout.dof)?;
        crate::check_size(layout.len, layout.dof)?;
        limits.validate()?;
        if limits.dof() != layout.dof {
            return Err(LimitsError::ShapeMismatch {
                what: "limits coordinates",
                expected: layout.dof,
                got: limits.dof(),
            });
        }
        let nf = layout.len - 2;
        let idx = Indexer {
            len: layout.len,
            dof: 1,
            stride: nf,
        };
        let coords = (0..layout.dof)
            .map(|j| {
                let mut ineq = Inequalities::new(nf);
                ineq.push_limits(&idx, 0, &limits.coordinate(j), layout.du(), false);
                CoordinateQp {
                    qp: PreparedQp::new(CscMatrix::identity(nf), ineq.matrix(), ineq.kinds()),
                    ineq,
                }
            })
            .collect();
        Self {
            layout,
            limits,
            tracking: StateTracking::default(),
            coords,
            basis: None,
        }
        .with_tracking(StateTracking::default())
    }

    /// The same projector with spline coefficients as its variables: the motion is
    /// `q = B0 c` for the clamped spline `basis` (`c_0 = start` and `c_{K−1} = goal`, so only
    /// `K − 2` coefficients per coordinate are free), the objective `J(B0 c)` is the grid one
    /// and every grid limit row `a·q ≤ b` becomes `(a B0)·c ≤ b`, so the limits hold at the same
    /// `L` samples as [`Projector::new`]'s. The result is a spline of `basis` (smooth by
    /// construction) with `K − 2` variables per coordinate instead of `L − 2`; its optimum is
    /// the grid one's restricted to the spline space, so it moves the motion at least as far.
    ///
    /// `Err` when `basis` is for another horizon `L`.
    pub fn in_spline_space(self, basis: &SplineBasis) -> Result<Self, LimitsError> {
        let (len, d) = (self.layout.len, self.layout.dof);
        if basis.len() != len {
            return Err(LimitsError::ShapeMismatch {
                what: "spline basis horizon L",
                expected: len,
                got: basis.len(),
            });
        }
        let space = basis.space();
        let (k, p) = (space.control_points, space.degree);
        let positions = basis.matrix(Channel::Position).to_vec();
        let t = basis.knots();
        let line = (1..k - 1)
            .map(|i| (t[i + 1..=i + p].iter().sum::<f64>() / p as f64).clamp(0.0, 1.0))
            .collect();
        let h = self.layout.du();
        let compose = |op: DiffOperator| {
            op.compose(&positions, k).ok_or(LimitsError::ShapeMismatch {
                what: "spline basis matrix (L × K)",
                expected: len * k,
                got: positions.len(),
            })
        };
        let ops = [
            compose(DiffOperator::identity(len))?,
            compose(DiffOperator::velocity(len, h))?,
            compose(DiffOperator::acceleration(len, h))?,
        ];
        let nf = k - 2;
        let idx = Indexer {
            len: k,
            dof: 1,
            stride: nf,
        };
        let coords = (0..d)
            .map(|j| {
                let mut ineq = Inequalities::new(nf);
                ineq.push_limits_in_basis(
                    &idx,
                    0,
                    &self.limits.coordinate(j),
                    h,
                    len,
                    &positions,
                    false,
                )?;
                Ok(CoordinateQp {
                    qp: PreparedQp::new(CscMatrix::identity(nf), ineq.matrix(), ineq.kinds()),
                    ineq,
                })
            })
            .collect::<Result<_, LimitsError>>()?;
        let tracking = self.tracking;
        Self {
            coords,
            basis: Some(CoefficientBasis {
                k,
                positions,
                line,
                ops,
            }),
            ..self
        }
        .with_tracking(tracking)
    }

    /// `true` when the variables are spline coefficients ([`Projector::in_spline_space`]).
    pub fn is_in_spline_space(&self) -> bool {
        self.basis.is_some()
    }

    /// The same projector with derivative-tracking weights (see [`StateTracking`]).
    pub fn with_tracking(mut self, tracking: StateTracking) -> Result<Self, LimitsError> {
        tracking.validate()?;
        self.tracking = tracking;
        let len = self.layout.len;
        let zeros = CoordinateTargets {
            positions: vec![0.0; len],
            velocity: vec![0.0; len],
            acceleration: vec![0.0; len],
        };
        // `P` does not depend on the targets or the endpoints; the derivative terms make it
        // ill-conditioned (entries ~w_a/Δu⁴), so those solves use iterative refinement.
        let (p, _) = self.objective(&zeros, 0.0, 0.0);
        for c in &mut self.coords {
            c.qp.set_p(p.clone(), !tracking.is_zero());
        }
        Ok(self)
    }

    /// The derivative-tracking weights.
    pub fn tracking(&self) -> StateTracking {
        self.tracking
    }

    /// A projector from physical limits and the normaliser of the data set (the conversion is
    /// [`Limits::normalised`]).
    pub fn from_physical(
        layout: MotionLayout,
        physical: &Limits,
        normaliser: &Normaliser,
    ) -> Result<Self, LimitsError> {
        Self::new(layout, physical.normalised(normaliser)?)
    }

    /// The layout this projector serves.
    pub fn layout(&self) -> MotionLayout {
        self.layout
    }

    /// The limits, in normalised units.
    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// Violations of positions `q` (`L·d`, sample-major) for the given endpoints.
    pub fn violations(
        &self,
        q: &[f64],
        start: &[f64],
        goal: &[f64],
    ) -> Result<Violations, LimitsError> {
        self.check_positions(q, start, goal)?;
        Ok(self.measure(q, start, goal))
    }

    fn measure(&self, q: &[f64], start: &[f64], goal: &[f64]) -> Violations {
        let h = self.layout.du();
        Violations::measure(&self.limits, h, self.layout.len, q, start, goal)
    }

    fn check_positions(&self, q: &[f64], start: &[f64], goal: &[f64]) -> Result<(), LimitsError> {
        let (len, d) = (self.layout.len, self.layout.dof);
        check_inputs(&[
            ("positions (L·d)", q, len * d),
            ("start", start, d),
            ("goal", goal, d),
        ])
    }

    /// Projects positions `q̂` (`L·d`, sample-major, f64) onto the endpoints and limits.
    ///
    /// The derivative targets are `q̂`'s own differences `D₁q̂, D₂q̂` (endpoints set to the
    /// task's), so with tracking the objective is the Sobolev-type distance
    /// `‖q − q̂‖² + w_v‖D₁(q − q̂)‖² + w_a‖D₂(q − q̂)‖²`, still zero at `q̂`: an input that
    /// already satisfies every limit is returned unchanged.
    ///
    /// Errors: shapes, NaN/∞ input, endpoints outside the bounds, `|goal − start| > v_max·T`
    /// (a pre-check; the straight line is feasible whenever it passes), and solver failures.
    pub fn project_positions(
        &self,
        q_hat: &[f64],
        start: &[f64],
        goal: &[f64],
    ) -> Result<(Vec<f64>, ProjectionReport), LimitsError> {
        self.check_positions(q_hat, start, goal)?;
        self.project_inner(q_hat, None, start, goal)
    }

    /// Projects a whole generated state: positions `q̂` and the generated velocity and
    /// acceleration channels `q̂', q̂''` (each `L·d`, sample-major, normalised units), which are
    /// the targets of the derivative terms of [`StateTracking`]. With zero tracking weights this
    /// is [`Projector::project_positions`].
    pub fn project_state(
        &self,
        q_hat: &[f64],
        velocity: &[f64],
        acceleration: &[f64],
        start: &[f64],
        goal: &[f64],
    ) -> Result<(Vec<f64>, ProjectionReport), LimitsError> {
        self.check_positions(q_hat, start, goal)?;
        let n = self.layout.len * self.layout.dof;
        check_inputs(&[
            ("velocity channel (L·d)", velocity, n),
            ("acceleration channel (L·d)", acceleration, n),
        ])?;
        self.project_inner(q_hat, Some((velocity, acceleration)), start, goal)
    }

    /// The projection of checked input; `channels = None` takes the derivative targets from
    /// `q̂` itself.
    fn project_inner(
        &self,
        q_hat: &[f64],
        channels: Option<(&[f64], &[f64])>,
        start: &[f64],
        goal: &[f64],
    ) -> Result<(Vec<f64>, ProjectionReport), LimitsError> {
        let (len, d) = (self.layout.len, self.layout.dof);
        let h = self.layout.du();
        check_endpoints(&self.limits, start, goal, len, h)?;
        let before = self.measure(q_hat, start, goal);

        let solved: Vec<(Vec<f64>, SolveStatus, u32)> = (0..d)
            .into_par_iter()
            .map(|j| {
                let mut positions: Vec<f64> = (0..len).map(|l| q_hat[l * d + j]).collect();
                positions[0] = start[j];
                positions[len - 1] = goal[j];
                let column = |c: &[f64]| (0..len).map(|l| c[l * d + j]).collect::<Vec<f64>>();
                let (velocity, acceleration, own) = match channels {
                    _ if self.tracking.is_zero() => (Vec::new(), Vec::new(), true),
                    Some((v, a)) => (column(v), column(a), false),
                    None => (
                        diff::first_derivative(&positions, h),
                        diff::second_derivative(&positions, h),
                        true,
                    ),
                };
                let targets = CoordinateTargets {
                    positions,
                    velocity,
                    acceleration,
                };
                self.solve_coordinate(j, &targets, own, start[j], goal[j])
            })
            .collect::<Result<_, _>>()?;

        let mut q = vec![0.0; len * d];
        let (mut status, mut iterations) = (SolveStatus::Trivial, 0);
        for (j, (x, s, it)) in solved.into_iter().enumerate() {
            match &self.basis {
                None => {
                    for (k, v) in x.into_iter().enumerate() {
                        q[(k + 1) * d + j] = v;
                    }
                }
                Some(sb) => {
                    let mut c = Vec::with_capacity(sb.k);
                    c.push(start[j]);
                    c.extend(x);
                    c.push(goal[j]);
                    for (l, row) in sb.positions.chunks_exact(sb.k).enumerate() {
                        q[l * d + j] = row.iter().zip(&c).map(|(b, c)| b * c).sum();
                    }
                }
            }
            q[j] = start[j];
            q[(len - 1) * d + j] = goal[j];
            status = status.worst(s);
            iterations += it;
        }
        let distance = q
            .iter()
            .zip(q_hat)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
            .sqrt();
        let after = self.measure(&q, start, goal);
        Ok((
            q,
            ProjectionReport {
                status,
                iterations,
                before,
                after,
                distance,
            },
        ))
    }

    /// `(P, c)` of coordinate `j`'s objective `J` over its free samples.
    fn objective(
        &self,
        t: &CoordinateTargets,
        start: f64,
        goal: f64,
    ) -> (CscMatrix<f64>, Vec<f64>) {
        let len = self.layout.len;
        let h = self.layout.du();
        let idx = Indexer {
            len,
            dof: 1,
            stride: len - 2,
        };
        let ends = [start, goal];
        let w = self.tracking;
        if let Some(sb) = &self.basis {
            let idx = Indexer {
                len: sb.k,
                dof: 1,
                stride: sb.k - 2,
            };
            let mut objective = LeastSquares::new(sb.k - 2);
            objective.add_operator(&idx, 0, &sb.ops[0], 1.0, Some(&t.positions), &ends);
            if !w.is_zero() {
                objective.add_operator(&idx, 0, &sb.ops[1], w.velocity, Some(&t.velocity), &ends);
                let acceleration = Some(&t.acceleration[..]);
                objective.add_operator(&idx, 0, &sb.ops[2], w.acceleration, acceleration, &ends);
            }
            return objective.build();
        }
        let mut objective = LeastSquares::new(len - 2);
        objective.add_tracking(&idx, 0, 1.0, &t.positions);
        if !w.is_zero() {
            let d1 = DiffOperator::velocity(len, h);
            let d2 = DiffOperator::acceleration(len, h);
            objective.add_operator(&idx, 0, &d1, w.velocity, Some(&t.velocity), &ends);
            objective.add_operator(&idx, 0, &d2, w.acceleration, Some(&t.acceleration), &ends);
        }
        objective.build()
    }

    /// The straight line from `start` to `goal` in the free variables, which `polish` moves
    /// towards: the free samples `start + (goal − start) l/(L−1)`, or in coefficient space the
    /// coefficients `start + (goal − start) ξ_k` at the Greville abscissae.
    fn straight_line(&self, start: f64, goal: f64) -> Vec<f64> {
        let len = self.layout.len;
        match &self.basis {
            None => (1..len - 1)
                .map(|l| start + (goal - start) * l as f64 / (len - 1) as f64)
                .collect(),
            Some(sb) => sb.line.iter().map(|u| start + (goal - start) * u).collect(),
        }
    }

    /// One coordinate: `min J(x)  s.t.  Ax ≤ b(start, goal)` over the free samples. When the
    /// targets are the positions' own differences (`own_targets`), `J` vanishes at `q̂`, so a
    /// feasible `q̂` is its own projection. Otherwise the unconstrained minimiser (one linear
    /// solve) is tried first and the QP runs only when it violates a limit.
    fn solve_coordinate(
        &self,
        j: usize,
        t: &CoordinateTargets,
        own_targets: bool,
        start: f64,
        goal: f64,
    ) -> Result<(Vec<f64>, SolveStatus, u32), LimitsError> {
        let c = &self.coords[j];
        let b = c.ineq.rhs(&[start, goal], Some(j))?;
        let len = self.layout.len;
        let feasible = |x: &[f64]| c.ineq.slacks(x, &b).iter().all(|&s| s >= 0.0);
        // In coefficient space q̂ is not a point of the variables, so even with its own targets
        // the minimiser has to be solved for.
        let own_targets = own_targets && self.basis.is_none();
        if self.basis.is_none() {
            let x_hat = t.positions[1..len - 1].to_vec();
            if x_hat.is_empty() || (own_targets && feasible(&x_hat)) {
                return Ok((x_hat, SolveStatus::Trivial, 0));
            }
        }
        let (p, lin) = self.objective(t, start, goal);
        let mut unconstrained = None;
        if !own_targets {
            let free = qp::solve_unconstrained_banded(&p, &lin)?;
            if feasible(&free.x) {
                return Ok((free.x, free.status, free.iterations));
            }
            unconstrained = Some(free.x);
        }
        match c.qp.solve(&lin, &b, Some(j)) {
            Ok(sol) => {
                let line = self.straight_line(start, goal);
                Ok((
                    polish(&c.ineq, sol.x, &b, &line),
                    sol.status,
                    sol.iterations,
                ))
            }
            // Seen on L = 1000 with small β (clarabel: InsufficientProgress). The substitute
            // keeps the tracking's smoothness and is feasible: project the unconstrained
            // minimiser in the well-conditioned Euclidean metric.
            Err(LimitsError::Solver { .. }) if !self.tracking.is_zero() => {
                let x_u = match unconstrained {
                    Some(x) => x,
                    None => qp::solve_unconstrained_banded(&p, &lin)?.x,
                };
                euclidean_fallback(c, &x_u, &b, j, &self.straight_line(start, goal))
            }
            Err(e) => Err(e),
        }
    }

    /// Projects one flat motion `[q, q̇, q̈]` (`L·3d`, normalised units) for `task`: the
    /// positions are projected, and `q̇, q̈` are recomputed from the projected f64 positions
    /// with [`xflowmp_motion::diff`] (step `Δu`), so the channels are consistent and satisfy
    /// the limits up to f32 rounding. The input's velocity and acceleration channels are the
    /// targets of the derivative terms ([`Projector::project_state`]); with zero tracking
    /// weights they are ignored.
    pub fn project(
        &self,
        motion: &[f32],
        task: &Task,
    ) -> Result<(Vec<f32>, ProjectionReport), LimitsError> {
        let lay = self.layout;
        lay.check_width("motion", motion.len())?;
        if let Some(index) = motion.iter().position(|v| !v.is_finite()) {
            return Err(LimitsError::NonFinite {
                what: "motion",
                index,
            });
        }
        if task.dof() != lay.dof || task.goal.len() != lay.dof {
            return Err(LimitsError::ShapeMismatch {
                what: "task dof",
                expected: lay.dof,
                got: task.dof(),
            });
        }
        let (len, d) = (lay.len, lay.dof);
        let channel = |c: Channel| {
            let mut out = vec![0.0; len * d];
            for l in 0..len {
                for j in 0..d {
                    out[l * d + j] = motion[lay.index(l, c, j)] as f64;
                }
            }
            out
        };
        let q_hat = channel(Channel::Position);
        let start: Vec<f64> = task.start.iter().map(|&v| v as f64).collect();
        let goal: Vec<f64> = task.goal.iter().map(|&v| v as f64).collect();
        let (q, report) = self.project_state(
            &q_hat,
            &channel(Channel::Velocity),
            &channel(Channel::Acceleration),
            &start,
            &goal,
        )?;
        let mut out = vec![0.0f32; lay.width()];
        let h = lay.du();
        for j in 0..d {
            let qj: Vec<f64> = (0..len).map(|l| q[l * d + j]).collect();
            let to32 = |v: Vec<f64>| v.into_iter().map(|x| x as f32).collect::<Vec<f32>>();
            lay.insert(
                &mut out,
                Channel::Velocity,
                j,
                &to32(diff::first_derivative(&qj, h)),
            );
            lay.insert(
                &mut out,
                Channel::Acceleration,
                j,
                &to32(diff::second_derivative(&qj, h)),
            );
            lay.insert(&mut out, Channel::Position, j, &to32(qj));
        }
        Ok((out, report))
    }

    /// Projects every motion of a batch for its task, motions in parallel (rayon, nested with
    /// the per-coordinate parallelism). Fails only on a layout or task-count mismatch; a
    /// motion that cannot be projected keeps its input row and reports its error.
    pub fn project_batch(
        &self,
        batch: &MotionBatch,
        tasks: &[Task],
    ) -> Result<BatchProjection, LimitsError> {
        if batch.layout() != self.layout {
            return Err(LimitsError::ShapeMismatch {
                what: "batch width L·3d",
                expected: self.layout.width(),
                got: batch.layout().width(),
            });
        }
        if tasks.len() != batch.batch() {
            return Err(LimitsError::ShapeMismatch {
                what: "tasks (one per motion)",
                expected: batch.batch(),
                got: tasks.len(),
            });
        }
        let results: Vec<(Vec<f32>, Result<ProjectionReport, LimitsError>)> = (0..batch.batch())
            .into_par_iter()
            .map(|i| {
                let row = batch.row_vec(i);
                match self.project(&row, &tasks[i]) {
                    Ok((m, r)) => (m, Ok(r)),
                    Err(e) => (row, Err(e)),
                }
            })
            .collect();
        let mut motions = batch.clone();
        let mut reports = Vec::with_capacity(results.len());
        for (i, (m, r)) in results.into_iter().enumerate() {
            motions.set_row(i, &m)?;
            reports.push(r);
        }
        Ok(BatchProjection { motions, reports })
    }
}

/// Each `(what, values, expected length)`: the length, then finiteness, as typed errors.
fn check_inputs(inputs: &[(&'static str, &[f64], usize)]) -> Result<(), LimitsError> {
    for &(what, v, n) in inputs {
        if v.len() != n {
            return Err(LimitsError::ShapeMismatch {
                what,
                expected: n,
                got: v.len(),
            });
        }
        check_finite(what, v)?;
    }
    Ok(())
}

/// The substitute for a failed tracking QP: the Euclidean projection
/// `argmin ‖x − x_u‖²  s.t.  Ax ≤ b` of the unconstrained tracking minimiser `x_u`, solved
/// afresh (identity `P`, well conditioned) and polished.
fn euclidean_fallback(
    c: &CoordinateQp,
    x_u: &[f64],
    b: &[f64],
    j: usize,
    line: &[f64],
) -> Result<(Vec<f64>, SolveStatus, u32), LimitsError> {
    let lin_u: Vec<f64> = x_u.iter().map(|v| -v).collect();
    let identity = CscMatrix::identity(x_u.len());
    let sol = qp::solve(
        &identity,
        &lin_u,
        &c.ineq.matrix(),
        b,
        &c.ineq.kinds(),
        Some(j),
    )?;
    let x = polish(&c.ineq, sol.x, b, line);
    Ok((x, SolveStatus::Fallback, sol.iterations))
}

/// Makes an interior-point solution exactly feasible.
///
/// clarabel stops when rows hold to ~1e-8, so a row may be exceeded by that much. The straight
/// line `x_line` from start to goal (`line`, in the variables) satisfies every row with slack
/// `σ_r ≥ 0` (constant velocity, zero acceleration and jerk, inside the box). Moving to `(1 − θ)x + θ·x_line`
/// makes a violated row `r` (slack `s_r < 0`) hold once `θ ≥ −s_r/(σ_r − s_r)`; the largest such
/// `θ` is ~1e-9, so the move changes the optimum by a negligible `θ·‖x − x_line‖`. If some
/// violated row is also tight on the line, or `θ` would exceed 1e-4, `x` is returned as is
/// (the report's `after` violations show it).
fn polish(ineq: &Inequalities, x: Vec<f64>, b: &[f64], line: &[f64]) -> Vec<f64> {
    let s = ineq.slacks(&x, b);
    if s.iter().all(|&v| v >= 0.0) {
        return x;
    }
    let sigma = ineq.slacks(line, b);
    let mut theta = 0.0f64;
    for (&sr, &gr) in s.iter().zip(&sigma) {
        if sr < 0.0 {
            if gr <= 0.0 {
                return x;
            }
            theta = theta.max(-sr / (gr - sr));
        }
    }
    // Margin for the rounding of the blend itself.
    let theta = theta * 1.01 + 1e-15;
    if theta > 1e-4 {
        return x;
    }
    x.iter()
        .zip(line)
        .map(|(a, l)| (1.0 - theta) * a + theta * l)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A layout of 10¹² samples (a corrupt weights record) is a typed error
    /// before any matrix is allocated, not memory growing without bound.
    #[test]
    fn an_absurd_horizon_is_refused_before_allocating() {
        let limits = Limits::uniform(2, -1.0, 1.0, 2.0, 40.0).unwrap();
        for (len, dof) in [(1_000_000_000_000usize, 2usize), (crate::MAX_LEN + 1, 2)] {
            let layout = MotionLayout { len, dof };
            let r = Projector::new(layout, limits.clone());
            assert!(
                matches!(
                    r,
                    Err(LimitsError::TooLarge {
                        what: "horizon L",
                        ..
                    })
                ),
                "{:?}",
                r.err()
            );
        }
        let r = crate::check_size(crate::MAX_LEN, crate::MAX_DOF);
        assert!(matches!(
            r,
            Err(LimitsError::TooLarge {
                what: "variables L·d",
                ..
            })
        ));
        assert!(Projector::new(MotionLayout::new(1000, 2).unwrap(), limits).is_ok());
    }

    /// The fallback branch runs only when clarabel fails on the tracking QP, which only real
    /// LASA samples have triggered, so the substitute itself is tested here: it must be the
    /// Euclidean projection of the unconstrained tracking minimiser, feasible, and marked.
    #[test]
    fn fallback_is_the_euclidean_projection_of_the_unconstrained_minimiser() {
        let (len, s, g) = (40, -0.3, 0.5);
        let layout = MotionLayout::new(len, 1).unwrap();
        let limits = Limits::uniform(1, -1.0, 1.0, 2.0, 40.0).unwrap();
        let tracking = StateTracking {
            velocity: 0.5,
            acceleration: 1e-3,
        };
        let tracked = Projector::new(layout, limits.clone())
            .unwrap()
            .with_tracking(tracking)
            .unwrap();
        // Targets whose tracking minimiser breaks the velocity and position limits.
        let u = |l: usize| l as f64 / (len - 1) as f64;
        let targets = CoordinateTargets {
            positions: (0..len).map(|l| 1.4 * (6.0 * u(l)).sin()).collect(),
            velocity: (0..len).map(|l| 8.4 * (6.0 * u(l)).cos()).collect(),
            acceleration: (0..len).map(|l| -50.4 * (6.0 * u(l)).sin()).collect(),
        };
        let (p, lin) = tracked.objective(&targets, s, g);
        let x_u = qp::solve_unconstrained(&p, &lin).unwrap().x;
        let c = &tracked.coords[0];
        let b = c.ineq.rhs(&[s, g], Some(0)).unwrap();
        assert!(
            c.ineq.slacks(&x_u, &b).iter().any(|&r| r < -1e-3),
            "the test needs an infeasible unconstrained minimiser"
        );

        let line = tracked.straight_line(s, g);
        let (x, status, _) = euclidean_fallback(c, &x_u, &b, 0, &line).unwrap();
        assert_eq!(status, SolveStatus::Fallback);
        assert!(c.ineq.slacks(&x, &b).iter().all(|&r| r >= 0.0));

        let mut q_u = vec![s];
        q_u.extend_from_slice(&x_u);
        q_u.push(g);
        let (q_e, _) = Projector::new(layout, limits)
            .unwrap()
            .project_positions(&q_u, &[s], &[g])
            .unwrap();
        for (a, e) in x.iter().zip(&q_e[1..len - 1]) {
            assert!((a - e).abs() < 1e-5, "{a} against the Euclidean {e}");
        }
    }

    #[test]
    fn the_banded_unconstrained_minimiser_is_clarabels() {
        // The tracking objective of the planner's RobotPointMass setting (L = 256,
        // β-derived weights at the channel scales 1.59 and 18.3), and a stiffer one.
        let layout = MotionLayout::new(256, 1).unwrap();
        let limits = Limits::uniform(1, -1.0, 1.0, 11.0, 960.0).unwrap();
        for (tracking, agree) in [
            (StateTracking::from_channel_scales(1.0, 1.587, 18.33), 1e-6),
            // Entries up to w_a/Δu⁴ ≈ 4e9: the minimiser is ill-determined along flat
            // directions, so only optimality is compared.
            (
                StateTracking {
                    velocity: 1.0,
                    acceleration: 1.0,
                },
                f64::INFINITY,
            ),
        ] {
            let projector = Projector::new(layout, limits.clone())
                .unwrap()
                .with_tracking(tracking)
                .unwrap();
            let u = |l: usize| l as f64 / 255.0;
            let targets = CoordinateTargets {
                positions: (0..256).map(|l| 0.6 * (5.0 * u(l)).sin()).collect(),
                velocity: (0..256).map(|l| 3.1 * (5.0 * u(l)).cos()).collect(),
                acceleration: (0..256).map(|l| -14.0 * (5.0 * u(l)).sin()).collect(),
            };
            let (p, lin) = projector.objective(&targets, 0.0, 0.6 * 5f64.sin());
            let banded = qp::solve_unconstrained_banded(&p, &lin).unwrap();
            let clarabel = qp::solve_unconstrained(&p, &lin).unwrap();
            assert_eq!((banded.status, banded.iterations), (SolveStatus::Solved, 0));
            // Optimality: the gradient Px + c vanishes, to rounding for the direct solve and
            // to clarabel's tolerance (1e-8) for the interior point.
            let gradient = |x: &[f64]| {
                crate::band::symmetric_product(&p, x)
                    .iter()
                    .zip(&lin)
                    .map(|(a, c)| (a + c).abs())
                    .fold(0.0, f64::max)
            };
            let scale = lin.iter().fold(0.0f64, |m, c| m.max(c.abs()));
            assert!(
                gradient(&banded.x) <= 1e-12 * scale,
                "{}",
                gradient(&banded.x)
            );
            assert!(gradient(&banded.x) <= gradient(&clarabel.x));
            // And the objective ½xᵀPx + cᵀx is no higher than clarabel's.
            let objective = |x: &[f64]| {
                let px = crate::band::symmetric_product(&p, x);
                x.iter()
                    .zip(&px)
                    .zip(&lin)
                    .map(|((x, a), c)| 0.5 * x * a + c * x)
                    .sum::<f64>()
            };
            let (fb, fc) = (objective(&banded.x), objective(&clarabel.x));
            assert!(fb <= fc + 1e-12 * fc.abs(), "{fb} against clarabel's {fc}");
            for (a, b) in banded.x.iter().zip(&clarabel.x) {
                assert!((a - b).abs() < agree, "{a} against clarabel's {b}");
            }
        }
    }
}
