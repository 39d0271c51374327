//! Adaptive ODE solving through diffsol's explicit Tsitouras 5(4) Runge–Kutta pair.
//!
//! diffsol holds the state in its own vector (one copy of `x0` in, one copy of the result out);
//! the field reads and writes diffsol's stage vectors directly through the closure, so there is
//! no copy per call. The state scalar `T` is diffsol's scalar: `f32` works, no conversion.
//!
//! diffsol's closure right-hand side cannot fail and is `Fn`, so the field sits in a `RefCell`
//! and the first error is parked in a cell: after it, the closure writes zeros without calling
//! the field (so a failure costs no further calls), and the driver returns the parked error as
//! soon as `step()` comes back.

use std::cell::RefCell;

use diffsol::{
    NalgebraMat, OdeBuilder, OdeSolverMethod, OdeSolverStopReason, Vector, VectorCommon,
};

use crate::common::{
    call_field, call_hook, check_cap, check_nonnegative, check_positive, prepare,
    require_uniform_grid,
};
use crate::{all_finite, IntegrateError, Real, RunOptions, Solution, SolveStats, VectorField};

type M<T> = NalgebraMat<T>;
type V<T> = <NalgebraMat<T> as diffsol::MatrixCommon>::V;

/// diffsol's (unbatched) nalgebra vector is one contiguous column.
fn slice<T: Real>(v: &V<T>) -> &[T] {
    v.inner().as_slice()
}

fn slice_mut<T: Real>(v: &mut V<T>) -> &mut [T] {
    v.inner_mut().as_mut_slice()
}

/// Settings of the adaptive Tsit45 solver.
///
/// A step is accepted when `‖e‖ ≤ 1` for the embedded error estimate `e` weighted by
/// `atol + rtol·|x|` (root-mean-square over the state, diffsol's norm).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Tsit45Settings {
    /// Relative tolerance `rtol > 0`.
    pub rtol: f64,
    /// Absolute tolerance `atol ≥ 0` (with `rtol` it must make `atol + rtol·|x| > 0`).
    pub atol: f64,
    /// Accepted-step cap: the solve fails with [`IntegrateError::StepCapReached`] beyond it.
    pub max_steps: usize,
}

impl Default for Tsit45Settings {
    /// `rtol = atol = 1e-4`, at most 1000 steps.
    fn default() -> Self {
        Self {
            rtol: 1e-4,
            atol: 1e-4,
            max_steps: 1000,
        }
    }
}

impl Tsit45Settings {
    pub(crate) fn validate(&self) -> Result<(), IntegrateError> {
        check_positive("rtol", self.rtol)?;
        check_nonnegative("atol", self.atol)?;
        check_cap("max_steps", self.max_steps)
    }
}

/// The field and the first error it raised, shared with diffsol's closure.
struct Shared<'f, T: Real, F: ?Sized> {
    field: &'f mut F,
    stats: SolveStats,
    error: Option<IntegrateError>,
    _t: std::marker::PhantomData<T>,
}

impl<T: Real, F: VectorField<T> + ?Sized> Shared<'_, T, F> {
    fn rhs(&mut self, s: f64, x: &[T], dx: &mut [T]) {
        if self.error.is_some() {
            dx.fill(T::ZERO);
            return;
        }
        if let Err(e) = call_field(self.field, &mut self.stats, s, x, dx) {
            self.error = Some(e);
            dx.fill(T::ZERO);
        }
    }
}

fn diffsol_err(e: diffsol::DiffsolError) -> IntegrateError {
    IntegrateError::Diffsol(e.to_string())
}

/// Integrates `dx/ds = f(s, x)` from `s_range.0` to `s_range.1` with adaptive Tsit45.
///
/// Field calls: 2 to pick the first step, then 6 per attempted step (first-same-as-last), plus
/// 1 after every hook call (the hook changes the state, so the stored `f` is recomputed).
pub fn solve_tsit45<T: Real, F: VectorField<T> + ?Sized>(
    settings: &Tsit45Settings,
    field: &mut F,
    x0: &[T],
    s_range: (f64, f64),
    mut opts: RunOptions<'_, T>,
) -> Result<Solution<T>, IntegrateError> {
    settings.validate()?;
    require_uniform_grid("tsit45", &opts)?;
    let (span, mut rec) = prepare(x0, s_range, &opts)?;
    let n = x0.len();
    let shared = RefCell::new(Shared {
        field,
        stats: SolveStats::default(),
        error: None,
        _t: std::marker::PhantomData,
    });

    let problem = OdeBuilder::<M<T>>::new()
        .t0(span.s0)
        .rtol(settings.rtol)
        .atol([settings.atol])
        .rhs(|x: &[T], _p: &[T], s: T, dx: &mut [T]| shared.borrow_mut().rhs(s.as_f64(), x, dx))
        .init(|_p: &[T], _s: T, y: &mut [T]| y.copy_from_slice(x0), n)
        .build()
        .map_err(diffsol_err)?;

    let take_err = |shared: &RefCell<Shared<'_, T, F>>| shared.borrow_mut().error.take();
    let solver = problem.tsit45();
    if let Some(e) = take_err(&shared) {
        return Err(e);
    }
    let mut solver = solver.map_err(diffsol_err)?;
    // Our own cap below gives the typed error; diffsol's must never fire first.
    solver.config_mut().maximum_number_timesteps = settings.max_steps.saturating_add(1);
    solver.set_stop_time(T::of(span.s1)).map_err(diffsol_err)?;

    let ctx = *problem.context();
    let mut dense = V::<T>::zeros(n, ctx);
    let mut hook_stats = SolveStats::default();
    rec.take_linear(span.s0, x0, span.s0, x0);

    loop {
        let res = solver.step();
        if let Some(e) = take_err(&shared) {
            return Err(e);
        }
        let reason = res.map_err(diffsol_err)?;
        let done = matches!(reason, OdeSolverStopReason::TstopReached);
        let s_now = if done {
            span.s1
        } else {
            solver.state().t.as_f64()
        };
        // snapshots inside the step just taken: dense output, then the constraint
        while let Some(t) = rec.next_time() {
            if t > s_now {
                break;
            }
            let mut snap = if t == s_now {
                // exactly the step's end: the state itself, not an interpolant of it
                slice(solver.state().y).to_vec()
            } else {
                solver
                    .interpolate_inplace(T::of(t), &mut dense)
                    .map_err(diffsol_err)?;
                slice(&dense).to_vec()
            };
            call_hook(&mut opts.hook, &mut hook_stats, t, &mut snap)?;
            rec.take(snap);
        }
        if opts.hook.is_some() {
            let st = solver.state_mut();
            call_hook(&mut opts.hook, &mut hook_stats, s_now, slice_mut(st.y))?;
            if !all_finite(slice(st.y)) {
                return Err(IntegrateError::Diverged { s: s_now });
            }
            // Tsit45 reuses f at the end of a step as the first stage of the next one
            // (first-same-as-last): after the hook moved x it must be recomputed.
            if !done {
                shared
                    .borrow_mut()
                    .rhs(s_now, slice(st.y), slice_mut(st.dy));
                if let Some(e) = take_err(&shared) {
                    return Err(e);
                }
            }
        }
        if done {
            break;
        }
        if !all_finite(slice(solver.state().y)) {
            return Err(IntegrateError::Diverged { s: s_now });
        }
        if solver.get_statistics().number_of_steps >= settings.max_steps {
            return Err(IntegrateError::StepCapReached {
                max_steps: settings.max_steps,
                s: s_now,
            });
        }
    }

    let state = slice(solver.state().y).to_vec();
    if !all_finite(&state) {
        return Err(IntegrateError::Diverged { s: span.s1 });
    }
    let ds = solver.get_statistics();
    let (accepted, rejected) = (ds.number_of_steps, ds.number_of_error_test_failures);
    drop(solver);
    drop(problem);
    let mut stats = shared.into_inner().stats;
    stats.accepted_steps = accepted;
    stats.rejected_steps = rejected;
    stats.hook_calls = hook_stats.hook_calls;
    Ok(Solution {
        state,
        stats,
        snapshots: rec.finish(),
    })
}
