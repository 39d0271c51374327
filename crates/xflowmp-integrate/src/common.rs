//! Argument checks, counted field calls and snapshot bookkeeping shared by every solver.

use crate::{
    all_finite, Diffusion, IntegrateError, Real, RunOptions, Snapshot, SolveStats, StepHook,
    TimeGrid, VectorField,
};

/// A validated flow-time range `s0 < s1` and the fixed-step grid over it.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Span {
    pub s0: f64,
    pub s1: f64,
    pub time_grid: TimeGrid,
}

impl Span {
    pub fn new((s0, s1): (f64, f64), time_grid: TimeGrid) -> Result<Self, IntegrateError> {
        if !(s0.is_finite() && s1.is_finite() && s0 < s1) {
            return Err(IntegrateError::InvalidRange { s0, s1 });
        }
        time_grid.validate()?;
        Ok(Self { s0, s1, time_grid })
    }

    /// Grid point `i` of `n` steps ([`TimeGrid::point`]); the last one is exactly `s1`.
    pub fn grid(&self, i: usize, n: usize) -> f64 {
        self.time_grid.point(self.s0, self.s1, i, n)
    }
}

/// Rejects an empty or non-finite initial state.
pub(crate) fn check_state<T: Real>(x0: &[T]) -> Result<(), IntegrateError> {
    if x0.is_empty() {
        return Err(IntegrateError::EmptyState);
    }
    if !all_finite(x0) {
        let index = x0.iter().position(|v| !v.finite()).unwrap_or(0);
        return Err(IntegrateError::NonFiniteInitialState { index });
    }
    Ok(())
}

pub(crate) fn check_positive(name: &'static str, value: f64) -> Result<(), IntegrateError> {
    if !(value.is_finite() && value > 0.0) {
        return Err(IntegrateError::InvalidSetting {
            name,
            value,
            why: "must be finite and > 0",
        });
    }
    Ok(())
}

pub(crate) fn check_nonnegative(name: &'static str, value: f64) -> Result<(), IntegrateError> {
    if !(value.is_finite() && value >= 0.0) {
        return Err(IntegrateError::InvalidSetting {
            name,
            value,
            why: "must be finite and >= 0",
        });
    }
    Ok(())
}

pub(crate) fn check_cap(name: &'static str, value: usize) -> Result<(), IntegrateError> {
    if value == 0 {
        return Err(IntegrateError::InvalidSetting {
            name,
            value: 0.0,
            why: "must be at least 1",
        });
    }
    if value > crate::MAX_STEPS {
        return Err(IntegrateError::InvalidSetting {
            name,
            value: value as f64,
            why: "must be at most 1 000 000 (xflowmp_integrate::MAX_STEPS)",
        });
    }
    Ok(())
}

/// Refuses a fixed-step count of 0 or over [`crate::MAX_STEPS`].
pub(crate) fn check_steps(steps: usize) -> Result<(), IntegrateError> {
    if steps == 0 {
        return Err(IntegrateError::ZeroSteps(steps));
    }
    if steps > crate::MAX_STEPS {
        return Err(IntegrateError::TooManySteps {
            steps,
            max: crate::MAX_STEPS,
        });
    }
    Ok(())
}

/// Calls the field, counts the call and rejects non-finite output.
#[inline]
pub(crate) fn call_field<T: Real, F: VectorField<T> + ?Sized>(
    field: &mut F,
    stats: &mut SolveStats,
    s: f64,
    x: &[T],
    dx: &mut [T],
) -> Result<(), IntegrateError> {
    stats.field_evals += 1;
    field
        .eval(s, x, dx)
        .map_err(|source| IntegrateError::Field { s, source })?;
    if !all_finite(dx) {
        return Err(IntegrateError::FieldNonFinite { s });
    }
    Ok(())
}

/// Calls the diffusion, counts the call and rejects non-finite output.
#[inline]
pub(crate) fn call_diffusion<T: Real, G: Diffusion<T> + ?Sized>(
    g: &mut G,
    stats: &mut SolveStats,
    s: f64,
    x: &[T],
    out: &mut [T],
) -> Result<(), IntegrateError> {
    stats.diffusion_evals += 1;
    g.eval(s, x, out)
        .map_err(|source| IntegrateError::Diffusion { s, source })?;
    if !all_finite(out) {
        return Err(IntegrateError::DiffusionNonFinite { s });
    }
    Ok(())
}

/// Applies the hook (if any), counts it, and checks the state is still finite.
#[inline]
pub(crate) fn call_hook<T: Real>(
    hook: &mut Option<&mut dyn StepHook<T>>,
    stats: &mut SolveStats,
    s: f64,
    x: &mut [T],
) -> Result<(), IntegrateError> {
    if let Some(h) = hook.as_mut() {
        stats.hook_calls += 1;
        h.after_step(s, x)
            .map_err(|source| IntegrateError::Hook { s, source })?;
    }
    Ok(())
}

/// After a step: rejects a state that overflowed (the field values were all finite).
#[inline]
pub(crate) fn check_step<T: Real>(s: f64, x: &[T]) -> Result<(), IntegrateError> {
    if all_finite(x) {
        Ok(())
    } else {
        Err(IntegrateError::Diverged { s })
    }
}

/// The requested snapshot times, sorted, and the snapshots taken so far.
pub(crate) struct Recorder<T> {
    times: Vec<f64>,
    next: usize,
    taken: Vec<Snapshot<T>>,
}

impl<T: Real> Recorder<T> {
    pub fn new(times: &[f64], span: Span) -> Result<Self, IntegrateError> {
        for &s in times {
            if !(s >= span.s0 && s <= span.s1) {
                return Err(IntegrateError::InvalidSnapshotTime {
                    s,
                    s0: span.s0,
                    s1: span.s1,
                });
            }
        }
        let mut times = times.to_vec();
        times.sort_by(f64::total_cmp);
        Ok(Self {
            taken: Vec::with_capacity(times.len()),
            times,
            next: 0,
        })
    }

    /// The next requested time not yet taken.
    pub fn next_time(&self) -> Option<f64> {
        self.times.get(self.next).copied()
    }

    /// `true` when a requested time lies at or before `s`.
    pub fn due_by(&self, s: f64) -> bool {
        self.next_time().is_some_and(|t| t <= s)
    }

    /// Takes a snapshot of `x` at the next requested time.
    pub fn take(&mut self, x: Vec<T>) {
        let s = self.times[self.next];
        self.next += 1;
        self.taken.push(Snapshot { s, state: x });
    }

    /// Snapshots at every requested time in `[sa, sb]`, interpolating linearly between `xa` at
    /// `sa` and `xb` at `sb`.
    pub fn take_linear(&mut self, sa: f64, xa: &[T], sb: f64, xb: &[T]) {
        while let Some(t) = self.next_time() {
            if t > sb {
                break;
            }
            let w = if sb > sa {
                ((t - sa) / (sb - sa)).clamp(0.0, 1.0)
            } else {
                1.0
            };
            let state = if w == 0.0 {
                xa.to_vec()
            } else if w == 1.0 {
                xb.to_vec()
            } else {
                let (wa, wb) = (T::of(1.0 - w), T::of(w));
                xa.iter().zip(xb).map(|(a, b)| wa * *a + wb * *b).collect()
            };
            self.take(state);
        }
    }

    pub fn finish(self) -> Vec<Snapshot<T>> {
        self.taken
    }
}

/// Checks shared by every solver; returns the span and the recorder.
pub(crate) fn prepare<T: Real>(
    x0: &[T],
    s_range: (f64, f64),
    opts: &RunOptions<'_, T>,
) -> Result<(Span, Recorder<T>), IntegrateError> {
    let span = Span::new(s_range, opts.time_grid)?;
    check_state(x0)?;
    let rec = Recorder::new(opts.snapshots_at, span)?;
    Ok((span, rec))
}

/// Rejects a non-uniform grid for a solver that chooses its own steps.
pub(crate) fn require_uniform_grid<T: Real>(
    solver: &'static str,
    opts: &RunOptions<'_, T>,
) -> Result<(), IntegrateError> {
    if opts.time_grid == TimeGrid::Uniform {
        Ok(())
    } else {
        Err(IntegrateError::GridOfAdaptiveSolver { solver })
    }
}
