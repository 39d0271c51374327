//! Affine layer `Y = X W + 1 bᵀ` with `X: n × i`, `W: i × o` (row-major), `b: o`.
//!
//! Backward: `∂W += Xᵀ ∂Y`, `∂b += 1ᵀ ∂Y`, `∂X += ∂Y Wᵀ`.

use super::matmul::{matmul, View};
use super::Par;
use crate::Real;

/// Forward `y = x W + b`.
#[allow(clippy::too_many_arguments)]
pub fn forward<E: Real>(
    x: &[E],
    n: usize,
    i: usize,
    o: usize,
    w: &[E],
    b: &[E],
    y: &mut [E],
    par: Par,
) {
    for r in 0..n {
        y[r * o..(r + 1) * o].copy_from_slice(b);
    }
    matmul(n, o, i, y, o, true, View::rm(x, i), View::rm(w, o), par);
}

/// Backward of [`forward`], adding into the gradients (`dx` may be skipped for data inputs).
#[allow(clippy::too_many_arguments)]
pub fn backward<E: Real>(
    x: &[E],
    n: usize,
    i: usize,
    o: usize,
    w: &[E],
    dy: &[E],
    dx: Option<&mut [E]>,
    dw: &mut [E],
    db: &mut [E],
    par: Par,
) {
    for r in 0..n {
        for (d, s) in db.iter_mut().zip(&dy[r * o..(r + 1) * o]) {
            *d += *s;
        }
    }
    matmul(i, o, n, dw, o, true, View::rm_t(x, i), View::rm(dy, o), par);
    if let Some(dx) = dx {
        matmul(n, i, o, dx, i, true, View::rm(dy, o), View::rm_t(w, o), par);
    }
}
