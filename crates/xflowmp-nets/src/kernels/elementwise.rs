//! Small memory-bound layers: activation, sum, channel concatenation, up-sampling, table
//! look-up and the sinusoidal time embedding.

use super::norm::act_and_grad;
use crate::{Activation, Real};

/// `y = act(x)` element-wise.
pub fn act_forward<E: Real>(a: Activation, x: &[E], y: &mut [E]) {
    for (o, &v) in y.iter_mut().zip(x) {
        *o = super::norm::act(a, v);
    }
}

/// `∂x += act'(x) ∂y`.
pub fn act_backward<E: Real>(a: Activation, x: &[E], dy: &[E], dx: &mut [E]) {
    for ((d, &v), &g) in dx.iter_mut().zip(x).zip(dy) {
        *d += act_and_grad(a, v).1 * g;
    }
}

/// `∂x += ∂y` (the backward of a sum, for each addend).
pub fn add_into<E: Real>(dst: &mut [E], src: &[E]) {
    for (d, &s) in dst.iter_mut().zip(src) {
        *d += s;
    }
}

/// Channel concatenation of `a: (R, Ca)` and `b: (R, Cb)` into `(R, Ca + Cb)`, `R = B·L`.
pub fn concat_forward<E: Real>(a: &[E], ca: usize, b: &[E], cb: usize, out: &mut [E]) {
    let c = ca + cb;
    for (r, o) in out.chunks_mut(c).enumerate() {
        o[..ca].copy_from_slice(&a[r * ca..(r + 1) * ca]);
        o[ca..].copy_from_slice(&b[r * cb..(r + 1) * cb]);
    }
}

/// Backward of [`concat_forward`]: splits `∂out` and adds the parts.
pub fn concat_backward<E: Real>(
    dout: &[E],
    ca: usize,
    cb: usize,
    da: Option<&mut [E]>,
    db: Option<&mut [E]>,
) {
    let c = ca + cb;
    let rows = dout.len() / c;
    if let Some(da) = da {
        for r in 0..rows {
            add_into(&mut da[r * ca..(r + 1) * ca], &dout[r * c..r * c + ca]);
        }
    }
    if let Some(db) = db {
        for r in 0..rows {
            add_into(
                &mut db[r * cb..(r + 1) * cb],
                &dout[r * c + ca..(r + 1) * c],
            );
        }
    }
}

/// Nearest-neighbour up-sampling along the horizon to length `lt ∈ {2l − 1, 2l}`:
/// `y[b, i, c] = x[b, ⌊i/2⌋, c]` for `i < lt` (the odd case undoes a stride-2 halving of an
/// odd length, `⌈lt/2⌉ = l`).
pub fn upsample_forward<E: Real>(x: &[E], nb: usize, l: usize, c: usize, lt: usize, y: &mut [E]) {
    for b in 0..nb {
        for i in 0..lt {
            let src = &x[(b * l + i / 2) * c..(b * l + i / 2 + 1) * c];
            y[(b * lt + i) * c..(b * lt + i + 1) * c].copy_from_slice(src);
        }
    }
}

/// `∂x[b, ⌊i/2⌋, c] += ∂y[b, i, c]` for `i < lt`.
pub fn upsample_backward<E: Real>(
    dy: &[E],
    nb: usize,
    l: usize,
    c: usize,
    lt: usize,
    dx: &mut [E],
) {
    for b in 0..nb {
        for i in 0..lt {
            let d = &mut dx[(b * l + i / 2) * c..(b * l + i / 2 + 1) * c];
            for (di, g) in d
                .iter_mut()
                .zip(&dy[(b * lt + i) * c..(b * lt + i + 1) * c])
            {
                *di += *g;
            }
        }
    }
}

/// Table look-up `y[b, :] = T[ids[b], :]` with `T: K × e`.
pub fn gather_forward<E: Real>(table: &[E], e: usize, ids: &[usize], y: &mut [E]) {
    for (b, &id) in ids.iter().enumerate() {
        y[b * e..(b + 1) * e].copy_from_slice(&table[id * e..(id + 1) * e]);
    }
}

/// `∂T[ids[b], :] += ∂y[b, :]`.
pub fn gather_backward<E: Real>(dy: &[E], e: usize, ids: &[usize], dtable: &mut [E]) {
    for (b, &id) in ids.iter().enumerate() {
        add_into(&mut dtable[id * e..(id + 1) * e], &dy[b * e..(b + 1) * e]);
    }
}

/// Sinusoidal embedding of the flow time: with `τ = 1000 s`, `h = dim/2` and
/// `f_k = 10000^{−k/(h−1)}` (`f_0 = 1` when `h = 1`):
/// `emb = [sin(τ f_0) … sin(τ f_{h−1}), cos(τ f_0) … cos(τ f_{h−1})]`.
pub fn sinusoidal<E: Real>(s: &[f32], dim: usize, out: &mut [E]) {
    let h = dim / 2;
    for (b, &sv) in s.iter().enumerate() {
        let tau = 1000.0 * sv as f64;
        for k in 0..h {
            let f = if h > 1 {
                (-(10000f64.ln()) * k as f64 / (h - 1) as f64).exp()
            } else {
                1.0
            };
            out[b * dim + k] = E::of((tau * f).sin());
            out[b * dim + h + k] = E::of((tau * f).cos());
        }
    }
}
