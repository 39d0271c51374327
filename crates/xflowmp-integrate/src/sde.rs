//! Itô SDE solvers of `dx = f(s, x) ds + g(s, x) ⊙ dW`: fixed-step Euler–Maruyama and an adaptive
//! stochastic Heun scheme with step doubling. diffsol has no SDE solver, so both are written here.
//!
//! Both draw their noise from a [`BrownianPath`], so the same seed gives the same result bit for
//! bit, and the adaptive scheme's rejected steps do not change the path.

use crate::common::{
    call_diffusion, call_field, call_hook, check_cap, check_positive, check_step, prepare,
    require_uniform_grid,
};
use crate::{
    BrownianPath, Diffusion, IntegrateError, Real, RunOptions, Solution, SolveStats, VectorField,
};

fn check_path<T: Real>(path: &BrownianPath<T>, n: usize, s0: f64) -> Result<(), IntegrateError> {
    if path.dim() != n {
        return Err(IntegrateError::BrownianDimension {
            path: path.dim(),
            state: n,
        });
    }
    if path.earliest() > s0 {
        return Err(IntegrateError::BrownianPast {
            s: s0,
            earliest: path.earliest(),
        });
    }
    Ok(())
}

/// Euler–Maruyama with `steps` equal steps `h`:
/// `x ← x + h f(s, x) + g(s, x) ⊙ (W(s + h) − W(s))`.
///
/// Strong order ½ for state-dependent noise, 1 for additive noise; weak order 1. One field and
/// one diffusion call per step. Values of `path` before the current step are forgotten.
pub fn solve_euler_maruyama<T, F, G>(
    steps: usize,
    field: &mut F,
    diffusion: &mut G,
    x0: &[T],
    s_range: (f64, f64),
    path: &mut BrownianPath<T>,
    mut opts: RunOptions<'_, T>,
) -> Result<Solution<T>, IntegrateError>
where
    T: Real,
    F: VectorField<T> + ?Sized,
    G: Diffusion<T> + ?Sized,
{
    crate::common::check_steps(steps)?;
    let (span, mut rec) = prepare(x0, s_range, &opts)?;
    let n = x0.len();
    check_path(path, n, span.s0)?;
    let mut stats = SolveStats::default();
    let mut x = x0.to_vec();
    let mut f = vec![T::ZERO; n];
    let mut g = vec![T::ZERO; n];
    let mut dw = vec![T::ZERO; n];
    let mut prev: Vec<T> = Vec::new();
    rec.take_linear(span.s0, &x, span.s0, &x);

    for i in 0..steps {
        let (sa, sb) = (span.grid(i, steps), span.grid(i + 1, steps));
        let keep_prev = rec.due_by(sb);
        if keep_prev {
            prev.clear();
            prev.extend_from_slice(&x);
        }
        call_field(field, &mut stats, sa, &x, &mut f)?;
        call_diffusion(diffusion, &mut stats, sa, &x, &mut g)?;
        path.increment(sa, sb, &mut dw)?;
        path.forget_before(sb);
        let h = T::of(sb - sa);
        for (((x, f), g), dw) in x.iter_mut().zip(&f).zip(&g).zip(&dw) {
            *x += h * *f + *g * *dw;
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

/// Settings of the adaptive stochastic Heun solver.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AdaptiveSdeSettings {
    /// Relative tolerance `rtol > 0`.
    pub rtol: f64,
    /// Absolute tolerance `atol > 0`.
    pub atol: f64,
    /// Cap on step attempts (accepted + rejected); bounds the field calls by about 5× this.
    pub max_steps: usize,
    /// First step size `h₀ > 0` (clamped to the range).
    pub initial_step: f64,
    /// Step-size floor: a rejection below it fails with [`IntegrateError::StepTooSmall`].
    pub min_step: f64,
}

impl Default for AdaptiveSdeSettings {
    /// `rtol = atol = 1e-2`, 2000 attempts, `h₀ = 0.02`, `h_min = 1e-10`.
    fn default() -> Self {
        Self {
            rtol: 1e-2,
            atol: 1e-2,
            max_steps: 2000,
            initial_step: 0.02,
            min_step: 1e-10,
        }
    }
}

impl AdaptiveSdeSettings {
    pub(crate) fn validate(&self) -> Result<(), IntegrateError> {
        check_positive("rtol", self.rtol)?;
        check_positive("atol", self.atol)?;
        check_cap("max_steps", self.max_steps)?;
        check_positive("initial_step", self.initial_step)?;
        check_positive("min_step", self.min_step)
    }
}

/// Step-size controller: safety factor, bounds of `h_new/h`, and the exponent of the error.
const SAFETY: f64 = 0.9;
const FAC_MIN: f64 = 0.2;
const FAC_MAX: f64 = 2.0;
/// Conservative exponent: for additive noise the step-doubling estimate scales between `h^1.5`
/// (noise–drift coupling) and `h^3` (drift only); `err^(−1/2)` never over-grows the step.
const ERR_EXPONENT: f64 = 0.5;

/// One stochastic Heun step of size `h` for additive noise from `x` (with `f0 = f(s, x)`):
///
/// `x̃ = x + h f0 + g(s) ΔW`, `x' = x + h (f0 + f(s + h, x̃))/2 + (g(s) + g(s + h))/2 · ΔW`.
///
/// The predictor is written into `pred`, its drift into `fp`, the result into `out`.
#[allow(clippy::too_many_arguments)]
fn heun_step<T: Real, F: VectorField<T> + ?Sized>(
    field: &mut F,
    stats: &mut SolveStats,
    s_end: f64,
    h: f64,
    x: &[T],
    f0: &[T],
    ga: &[T],
    gb: &[T],
    dw: &[T],
    pred: &mut [T],
    fp: &mut [T],
    out: &mut [T],
) -> Result<(), IntegrateError> {
    let th = T::of(h);
    for ((((p, x), f), g), w) in pred.iter_mut().zip(x).zip(f0).zip(ga).zip(dw) {
        *p = *x + th * *f + *g * *w;
    }
    call_field(field, stats, s_end, pred, fp)?;
    let (hh, half) = (T::of(0.5 * h), T::of(0.5));
    for (((((o, x), f), q), (a, b)), w) in out
        .iter_mut()
        .zip(x)
        .zip(f0)
        .zip(fp.iter())
        .zip(ga.iter().zip(gb))
        .zip(dw)
    {
        *o = *x + hh * (*f + *q) + half * (*a + *b) * *w;
    }
    Ok(())
}

/// Adaptive stochastic Heun for additive noise, with error control by step doubling.
///
/// Each attempt from `s` with step `h` takes one Heun step of `h` (coarse) and two of `h/2`
/// (fine) on the same Brownian path (`W(s + h/2)` drawn from the bridge), estimates the error as
/// `‖x_fine − x_coarse‖` in the RMS norm weighted by `atol + rtol·max(|x|, |x_fine|)`, accepts
/// `x_fine` when it is `≤ 1`, and sets `h ← h·clamp(0.9·err^(−1/2), 0.2, 2)`. A rejected attempt
/// keeps its Brownian values, so a shorter retry is drawn from the bridge and the path (hence the
/// distribution of the solution) is not biased by rejections. The step also stops exactly at
/// `s1` and at every requested snapshot time.
///
/// Field calls: 1 per accepted step plus 4 per attempt; diffusion calls: 1 per accepted step
/// plus 2 per attempt. Converges to the Itô solution only for additive noise (`g` independent of
/// `x`), which is checked.
pub fn solve_stochastic_heun<T, F, G>(
    settings: &AdaptiveSdeSettings,
    field: &mut F,
    diffusion: &mut G,
    x0: &[T],
    s_range: (f64, f64),
    path: &mut BrownianPath<T>,
    mut opts: RunOptions<'_, T>,
) -> Result<Solution<T>, IntegrateError>
where
    T: Real,
    F: VectorField<T> + ?Sized,
    G: Diffusion<T> + ?Sized,
{
    settings.validate()?;
    if !diffusion.is_additive() {
        return Err(IntegrateError::NonAdditiveNoise);
    }
    require_uniform_grid("stochastic_heun", &opts)?;
    let (span, mut rec) = prepare(x0, s_range, &opts)?;
    let n = x0.len();
    check_path(path, n, span.s0)?;
    let mut stats = SolveStats::default();
    let buf = || vec![T::ZERO; n];
    let mut x = x0.to_vec();
    let (mut f0, mut ga, mut gm, mut gb) = (buf(), buf(), buf(), buf());
    let (mut dw1, mut dw2, mut dw) = (buf(), buf(), buf());
    let (mut pred, mut fp) = (buf(), buf());
    let (mut xc, mut x1, mut f1, mut xf) = (buf(), buf(), buf(), buf());
    let (atol, rtol) = (settings.atol, settings.rtol);

    rec.take_linear(span.s0, &x, span.s0, &x);
    let mut s = span.s0;
    let mut h = settings.initial_step.min(span.s1 - span.s0);
    let mut attempts = 0usize;
    while s < span.s1 {
        call_field(field, &mut stats, s, &x, &mut f0)?;
        call_diffusion(diffusion, &mut stats, s, &x, &mut ga)?;
        let stop = rec.next_time().map_or(span.s1, |t| t.min(span.s1));
        loop {
            if attempts >= settings.max_steps {
                return Err(IntegrateError::StepCapReached {
                    max_steps: settings.max_steps,
                    s,
                });
            }
            attempts += 1;
            // land exactly on the next stop rather than leave a sliver before it
            let s_end = if s + 1.01 * h >= stop { stop } else { s + h };
            let hs = s_end - s;
            let s_mid = s + 0.5 * hs;
            path.increment(s, s_mid, &mut dw1)?;
            path.increment(s_mid, s_end, &mut dw2)?;
            for ((w, a), b) in dw.iter_mut().zip(&dw1).zip(&dw2) {
                *w = *a + *b;
            }
            call_diffusion(diffusion, &mut stats, s_mid, &x, &mut gm)?;
            call_diffusion(diffusion, &mut stats, s_end, &x, &mut gb)?;
            // coarse: one step of hs
            heun_step(
                field, &mut stats, s_end, hs, &x, &f0, &ga, &gb, &dw, &mut pred, &mut fp, &mut xc,
            )?;
            // fine: two steps of hs/2 on the same path
            heun_step(
                field,
                &mut stats,
                s_mid,
                0.5 * hs,
                &x,
                &f0,
                &ga,
                &gm,
                &dw1,
                &mut pred,
                &mut fp,
                &mut x1,
            )?;
            call_field(field, &mut stats, s_mid, &x1, &mut f1)?;
            heun_step(
                field,
                &mut stats,
                s_end,
                0.5 * hs,
                &x1,
                &f1,
                &gm,
                &gb,
                &dw2,
                &mut pred,
                &mut fp,
                &mut xf,
            )?;
            let mut sum = 0.0f64;
            for ((a, c), f) in x.iter().zip(&xc).zip(&xf) {
                let scale = atol + rtol * a.as_f64().abs().max(f.as_f64().abs());
                let e = (f.as_f64() - c.as_f64()) / scale;
                sum += e * e;
            }
            let err = (sum / n as f64).sqrt();
            if !err.is_finite() {
                return Err(IntegrateError::Diverged { s: s_end });
            }
            let fac = if err == 0.0 {
                FAC_MAX
            } else {
                (SAFETY * err.powf(-ERR_EXPONENT)).clamp(FAC_MIN, FAC_MAX)
            };
            if err <= 1.0 {
                std::mem::swap(&mut x, &mut xf);
                s = s_end;
                stats.accepted_steps += 1;
                path.forget_before(s);
                // a step shortened to land on a stop says nothing against the longer proposal
                h = if hs < h { h.max(hs * fac) } else { hs * fac };
                break;
            }
            stats.rejected_steps += 1;
            h = hs * fac;
            if h < settings.min_step {
                return Err(IntegrateError::StepTooSmall {
                    s,
                    h,
                    h_min: settings.min_step,
                });
            }
        }
        call_hook(&mut opts.hook, &mut stats, s, &mut x)?;
        check_step(s, &x)?;
        while rec.due_by(s) {
            rec.take(x.clone());
        }
    }
    Ok(Solution {
        state: x,
        stats,
        snapshots: rec.finish(),
    })
}
