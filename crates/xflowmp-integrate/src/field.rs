//! What the solvers integrate: a batched vector field, a diffusion, and a per-step hook.
//!
//! The state is one flat slice holding the whole batch (for a motion batch, `B × L·3d` numbers in
//! whatever order the field and the caller agree on: the solvers only combine states element by
//! element, so the order never matters to them).

use crate::Real;

/// The error a field, diffusion or hook may return (a network failure, a shape mismatch, …).
///
/// Boxed so that any error type converts with `?` and the solvers stay independent of the
/// network layer.
pub type FieldError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// A batched vector field `f(s, x) = dx/ds` at flow time `s`.
///
/// Implementations write `dx` (same length as `x`) into the caller's buffer: the solvers allocate
/// every buffer once per solve, never per call. `&mut self` lets a network reuse its scratch.
///
/// Any `FnMut(f64, &[T], &mut [T]) -> Result<(), FieldError>` is a field.
pub trait VectorField<T: Real> {
    /// Writes `f(s, x)` into `dx`.
    fn eval(&mut self, s: f64, x: &[T], dx: &mut [T]) -> Result<(), FieldError>;
}

impl<T: Real, F> VectorField<T> for F
where
    F: FnMut(f64, &[T], &mut [T]) -> Result<(), FieldError>,
{
    fn eval(&mut self, s: f64, x: &[T], dx: &mut [T]) -> Result<(), FieldError> {
        self(s, x, dx)
    }
}

/// The diagonal diffusion `g(s, x)` of an Itô SDE `dx = f(s, x) ds + g(s, x) ⊙ dW`, with `W` a
/// standard Wiener process of the state's dimension (independent components).
pub trait Diffusion<T: Real> {
    /// Writes `g(s, x)` (one scale per state component) into `g`.
    fn eval(&mut self, s: f64, x: &[T], g: &mut [T]) -> Result<(), FieldError>;

    /// `true` when `g` does not depend on `x` (additive noise). Then Itô and Stratonovich
    /// calculus agree and Heun-type schemes converge to the Itô solution; the adaptive SDE
    /// solver requires it.
    fn is_additive(&self) -> bool;
}

/// Additive noise with one scale for every component: `g(s, x) = σ(s)`.
///
/// For XFlowMP's sampling SDE `dx = [v_θ + ½σ² s_θ] ds + σ dW` (design §3) this is
/// `ScalarDiffusion(|_| σ)`.
#[derive(Debug, Clone, Copy)]
pub struct ScalarDiffusion<G>(pub G);

impl<T: Real, G: FnMut(f64) -> f64> Diffusion<T> for ScalarDiffusion<G> {
    fn eval(&mut self, s: f64, _x: &[T], g: &mut [T]) -> Result<(), FieldError> {
        g.fill(T::of((self.0)(s)));
        Ok(())
    }

    fn is_additive(&self) -> bool {
        true
    }
}

/// A constraint imposed on the state after every accepted step (and on recorded snapshots of
/// adaptive solvers), for example resetting the start and goal samples of every motion
/// (inpainting).
///
/// Any `FnMut(f64, &mut [T]) -> Result<(), FieldError>` is a hook.
pub trait StepHook<T: Real> {
    /// Modifies the state `x` reached at flow time `s` in place.
    fn after_step(&mut self, s: f64, x: &mut [T]) -> Result<(), FieldError>;
}

impl<T: Real, F> StepHook<T> for F
where
    F: FnMut(f64, &mut [T]) -> Result<(), FieldError>,
{
    fn after_step(&mut self, s: f64, x: &mut [T]) -> Result<(), FieldError> {
        self(s, x)
    }
}
