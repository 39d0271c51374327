//! Fixed-step explicit Runge–Kutta solvers of `dx/ds = f(s, x)`: Euler, Heun, RK4.
//!
//! Hand-written rather than through diffsol: diffsol's explicit solver is adaptive only, and a
//! fixed step is a dozen lines that fuse the stage combinations into single passes.

use crate::common::{call_field, call_hook, check_step, prepare};
use crate::{IntegrateError, Real, RunOptions, Solution, SolveStats, VectorField};

/// A fixed-step explicit Runge–Kutta method, with step `h = (s1 − s0)/N`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FixedMethod {
    /// Forward Euler (the paper's Algorithm 1): `x ← x + h f(s, x)`. Order 1, one call a step.
    Euler,
    /// Heun (explicit trapezoid): `k₁ = f(s, x)`, `k₂ = f(s + h, x + h k₁)`,
    /// `x ← x + h (k₁ + k₂)/2`. Order 2, two calls a step.
    Heun,
    /// Classical Runge–Kutta (FlowMP's choice): `x ← x + h (k₁ + 2k₂ + 2k₃ + k₄)/6` with
    /// `k₁ = f(s, x)`, `k₂ = f(s + h/2, x + h k₁/2)`, `k₃ = f(s + h/2, x + h k₂/2)`,
    /// `k₄ = f(s + h, x + h k₃)`. Order 4, four calls a step.
    Rk4,
}

impl FixedMethod {
    /// Field calls per step.
    pub fn stages(self) -> usize {
        match self {
            Self::Euler => 1,
            Self::Heun => 2,
            Self::Rk4 => 4,
        }
    }

    /// Order of convergence `p`: the global error is `O(h^p)`.
    pub fn order(self) -> usize {
        match self {
            Self::Euler => 1,
            Self::Heun => 2,
            Self::Rk4 => 4,
        }
    }
}

/// `y ← x + a·k`.
#[inline]
fn axpy_into<T: Real>(y: &mut [T], x: &[T], a: T, k: &[T]) {
    for ((y, x), k) in y.iter_mut().zip(x).zip(k) {
        *y = *x + a * *k;
    }
}

/// Integrates `dx/ds = f(s, x)` from `x0` at `s_range.0` to `s_range.1` in `steps` equal steps.
///
/// Field calls: `steps × method.stages()`. The hook runs after every step.
pub fn solve_fixed<T: Real, F: VectorField<T> + ?Sized>(
    method: FixedMethod,
    steps: usize,
    field: &mut F,
    x0: &[T],
    s_range: (f64, f64),
    mut opts: RunOptions<'_, T>,
) -> Result<Solution<T>, IntegrateError> {
    crate::common::check_steps(steps)?;
    let (span, mut rec) = prepare(x0, s_range, &opts)?;
    let n = x0.len();
    let mut stats = SolveStats::default();
    let mut x = x0.to_vec();
    let mut k1 = vec![T::ZERO; n];
    let (mut k2, mut k3, mut k4, mut tmp) = match method {
        FixedMethod::Euler => (Vec::new(), Vec::new(), Vec::new(), Vec::new()),
        FixedMethod::Heun => (vec![T::ZERO; n], Vec::new(), Vec::new(), vec![T::ZERO; n]),
        FixedMethod::Rk4 => (
            vec![T::ZERO; n],
            vec![T::ZERO; n],
            vec![T::ZERO; n],
            vec![T::ZERO; n],
        ),
    };
    // The previous state is only kept while a snapshot falls inside the coming step.
    let mut prev: Vec<T> = Vec::new();
    rec.take_linear(span.s0, &x, span.s0, &x);

    for i in 0..steps {
        let (sa, sb) = (span.grid(i, steps), span.grid(i + 1, steps));
        let h = sb - sa;
        let keep_prev = rec.due_by(sb);
        if keep_prev {
            prev.clear();
            prev.extend_from_slice(&x);
        }
        match method {
            FixedMethod::Euler => {
                call_field(field, &mut stats, sa, &x, &mut k1)?;
                let th = T::of(h);
                for (x, k) in x.iter_mut().zip(&k1) {
                    *x += th * *k;
                }
            }
            FixedMethod::Heun => {
                call_field(field, &mut stats, sa, &x, &mut k1)?;
                axpy_into(&mut tmp, &x, T::of(h), &k1);
                call_field(field, &mut stats, sb, &tmp, &mut k2)?;
                let half = T::of(0.5 * h);
                for ((x, a), b) in x.iter_mut().zip(&k1).zip(&k2) {
                    *x += half * (*a + *b);
                }
            }
            FixedMethod::Rk4 => {
                let sm = sa + 0.5 * h;
                call_field(field, &mut stats, sa, &x, &mut k1)?;
                axpy_into(&mut tmp, &x, T::of(0.5 * h), &k1);
                call_field(field, &mut stats, sm, &tmp, &mut k2)?;
                axpy_into(&mut tmp, &x, T::of(0.5 * h), &k2);
                call_field(field, &mut stats, sm, &tmp, &mut k3)?;
                axpy_into(&mut tmp, &x, T::of(h), &k3);
                call_field(field, &mut stats, sb, &tmp, &mut k4)?;
                let (w1, w2) = (T::of(h / 6.0), T::of(h / 3.0));
                for ((((x, a), b), c), d) in x.iter_mut().zip(&k1).zip(&k2).zip(&k3).zip(&k4) {
                    *x += w1 * (*a + *d) + w2 * (*b + *c);
                }
            }
        }
        stats.accepted_steps += 1;
        call_hook(&mut opts.hook, &mut stats, sb, &mut x)?;
        check_step(sb, &x)?;
        if keep_prev {
            rec.take_linear(sa, &prev, sb, &x);
        }
    }
    Ok(Solution {
        state: x,
        stats,
        snapshots: rec.finish(),
    })
}
