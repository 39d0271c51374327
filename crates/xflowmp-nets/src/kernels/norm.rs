//! Group norm fused with FiLM and the activation, over channels-last `(B, L, C)`.
//!
//! For sample `b` and group `g` (channels `c ∈ g`, `n = L·C/G` values):
//! `μ = mean x`, `σ² = mean (x − μ)²`, `x̂ = (x − μ)/√(σ² + ε)`, `y = γ_c x̂ + β_c`,
//! FiLM `z = y (1 + a_{b,c}) + h_{b,c}` (scale `a`, shift `h`; `z = y` without FiLM), and
//! `out = act(z)`. Fused by hand so that one pass over memory does all four steps.

use rayon::prelude::*;

use super::Par;
use crate::{Activation, Real};

/// `ε` of the group norm.
pub const GN_EPS: f64 = 1e-5;

/// `(act(z), act'(z))`.
#[inline]
pub fn act_and_grad<E: Real>(act: Activation, z: E) -> (E, E) {
    let sig = E::ONE / (E::ONE + (-z).exp());
    match act {
        Activation::Silu => (z * sig, sig * (E::ONE + z * (E::ONE - sig))),
        Activation::Mish => {
            let zero = E::ZERO;
            let relu = if z > zero { z } else { zero };
            let sp = relu + (-z.abs()).exp().ln_1p();
            let t = sp.tanh();
            (z * t, t + z * (E::ONE - t * t) * sig)
        }
    }
}

/// `act(z)` alone.
#[inline]
pub fn act<E: Real>(a: Activation, z: E) -> E {
    match a {
        Activation::Silu => z / (E::ONE + (-z).exp()),
        Activation::Mish => {
            let relu = if z > E::ZERO { z } else { E::ZERO };
            z * (relu + (-z.abs()).exp().ln_1p()).tanh()
        }
    }
}

/// Shape and options of one fused norm.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NormGeom {
    /// Horizon length.
    pub l: usize,
    /// Channels.
    pub c: usize,
    /// Groups.
    pub groups: usize,
    /// Activation.
    pub act: Activation,
}

#[allow(clippy::too_many_arguments)]
fn forward_one<E: Real>(
    g: &NormGeom,
    x: &[E],
    gamma: &[E],
    beta: &[E],
    film: Option<&[E]>,
    out: &mut [E],
    mut xhat: Option<&mut [E]>,
    rstd: &mut [E],
) {
    let (l, c) = (g.l, g.c);
    let cg = c / g.groups;
    let n = E::of((l * cg) as f64);
    for grp in 0..g.groups {
        let c0 = grp * cg;
        let mut s = E::ZERO;
        for li in 0..l {
            for &v in &x[li * c + c0..li * c + c0 + cg] {
                s += v;
            }
        }
        let mu = s / n;
        // two-pass variance: stable for activations with a large mean
        let mut q = E::ZERO;
        for li in 0..l {
            for &v in &x[li * c + c0..li * c + c0 + cg] {
                let d = v - mu;
                q += d * d;
            }
        }
        let r = E::ONE / (q / n + E::of(GN_EPS)).sqrt();
        rstd[grp] = r;
        for li in 0..l {
            for ci in c0..c0 + cg {
                let i = li * c + ci;
                let xh = (x[i] - mu) * r;
                if let Some(xs) = xhat.as_deref_mut() {
                    xs[i] = xh;
                }
                let (sc, sh) = match film {
                    Some(f) => (E::ONE + f[ci], f[c + ci]),
                    None => (E::ONE, E::ZERO),
                };
                out[i] = act(g.act, (xh * gamma[ci] + beta[ci]) * sc + sh);
            }
        }
    }
}

/// Forward on `nb` samples. `film` is `nb × 2C` (scale then shift) or absent; `xhat`
/// (`nb·L·C`) is filled when given (the tape keeps it for backward); `rstd` is `nb·G`.
#[allow(clippy::too_many_arguments)]
pub fn forward<E: Real>(
    g: &NormGeom,
    nb: usize,
    x: &[E],
    gamma: &[E],
    beta: &[E],
    film: Option<&[E]>,
    out: &mut [E],
    xhat: Option<&mut [E]>,
    rstd: &mut [E],
    par: Par,
) {
    let lc = g.l * g.c;
    let (x, out, rstd) = (
        &x[..nb * lc],
        &mut out[..nb * lc],
        &mut rstd[..nb * g.groups],
    );
    let c2 = 2 * g.c;
    let one = |b: usize, xb: &[E], ob: &mut [E], xh: Option<&mut [E]>, rb: &mut [E]| {
        let fb = film.map(|f| &f[b * c2..(b + 1) * c2]);
        forward_one(g, xb, gamma, beta, fb, ob, xh, rb);
    };
    match (par, xhat) {
        (Par::Rayon, Some(xh)) if nb > 1 => {
            x.par_chunks(lc)
                .zip(out.par_chunks_mut(lc))
                .zip(xh[..nb * lc].par_chunks_mut(lc))
                .zip(rstd.par_chunks_mut(g.groups))
                .enumerate()
                .for_each(|(b, (((xb, ob), xh), rb))| one(b, xb, ob, Some(xh), rb));
        }
        (Par::Rayon, None) if nb > 1 => {
            x.par_chunks(lc)
                .zip(out.par_chunks_mut(lc))
                .zip(rstd.par_chunks_mut(g.groups))
                .enumerate()
                .for_each(|(b, ((xb, ob), rb))| one(b, xb, ob, None, rb));
        }
        (_, Some(xh)) => {
            for (b, (((xb, ob), xh), rb)) in x
                .chunks(lc)
                .zip(out.chunks_mut(lc))
                .zip(xh[..nb * lc].chunks_mut(lc))
                .zip(rstd.chunks_mut(g.groups))
                .enumerate()
            {
                one(b, xb, ob, Some(xh), rb);
            }
        }
        (_, None) => {
            for (b, ((xb, ob), rb)) in x
                .chunks(lc)
                .zip(out.chunks_mut(lc))
                .zip(rstd.chunks_mut(g.groups))
                .enumerate()
            {
                one(b, xb, ob, None, rb);
            }
        }
    }
}

/// Per-sample backward; writes this sample's `∂γ, ∂β` partials into `dgb` (`2C`), adds into
/// `dx` and `dfilm`.
#[allow(clippy::too_many_arguments)]
fn backward_one<E: Real>(
    g: &NormGeom,
    xhat: &[E],
    rstd: &[E],
    gamma: &[E],
    beta: &[E],
    film: Option<&[E]>,
    dout: &[E],
    dx: &mut [E],
    dfilm: Option<&mut [E]>,
    dgb: &mut [E],
    dxhat: &mut [E],
) {
    let (l, c) = (g.l, g.c);
    let cg = c / g.groups;
    dgb.fill(E::ZERO);
    let mut dfl = dfilm;
    // pass 1: ∂z, then ∂y, FiLM, γ, β gradients and ∂x̂ = ∂y·γ
    for li in 0..l {
        for ci in 0..c {
            let i = li * c + ci;
            let xh = xhat[i];
            let y = xh * gamma[ci] + beta[ci];
            let (sc, sh) = match film {
                Some(f) => (E::ONE + f[ci], f[c + ci]),
                None => (E::ONE, E::ZERO),
            };
            let z = y * sc + sh;
            let (_, da) = act_and_grad(g.act, z);
            let dz = dout[i] * da;
            if let Some(df) = dfl.as_deref_mut() {
                df[ci] += dz * y;
                df[c + ci] += dz;
            }
            let dy = dz * sc;
            dgb[ci] += dy * xh;
            dgb[c + ci] += dy;
            dxhat[i] = dy * gamma[ci];
        }
    }
    // pass 2: ∂x = r (∂x̂ − mean ∂x̂ − x̂ mean(∂x̂ x̂)) per group
    let n = E::of((l * cg) as f64);
    for grp in 0..g.groups {
        let c0 = grp * cg;
        let (mut s1, mut s2) = (E::ZERO, E::ZERO);
        for li in 0..l {
            for ci in c0..c0 + cg {
                let i = li * c + ci;
                s1 += dxhat[i];
                s2 += dxhat[i] * xhat[i];
            }
        }
        let (m1, m2, r) = (s1 / n, s2 / n, rstd[grp]);
        for li in 0..l {
            for ci in c0..c0 + cg {
                let i = li * c + ci;
                dx[i] += r * (dxhat[i] - m1 - xhat[i] * m2);
            }
        }
    }
}

/// Backward of [`forward`] on `nb` samples: adds into `dx`, `dgamma`, `dbeta` and `dfilm`.
/// `scratch` must hold `nb·(L·C + 2C)` values.
#[allow(clippy::too_many_arguments)]
pub fn backward<E: Real>(
    g: &NormGeom,
    nb: usize,
    xhat: &[E],
    rstd: &[E],
    gamma: &[E],
    beta: &[E],
    film: Option<&[E]>,
    dout: &[E],
    dx: &mut [E],
    dgamma: &mut [E],
    dbeta: &mut [E],
    dfilm: Option<&mut [E]>,
    scratch: &mut [E],
) {
    let (lc, c, c2) = (g.l * g.c, g.c, 2 * g.c);
    let (dxh, dgb) = scratch[..nb * (lc + c2)].split_at_mut(nb * lc);
    let work = |b: usize, dxb: &mut [E], dfb: Option<&mut [E]>, dgbb: &mut [E], dxhb: &mut [E]| {
        let fb = film.map(|f| &f[b * c2..(b + 1) * c2]);
        backward_one(
            g,
            &xhat[b * lc..(b + 1) * lc],
            &rstd[b * g.groups..(b + 1) * g.groups],
            gamma,
            beta,
            fb,
            &dout[b * lc..(b + 1) * lc],
            dxb,
            dfb,
            dgbb,
            dxhb,
        );
    };
    match dfilm {
        Some(df) => dx[..nb * lc]
            .par_chunks_mut(lc)
            .zip(df[..nb * c2].par_chunks_mut(c2))
            .zip(dgb.par_chunks_mut(c2))
            .zip(dxh.par_chunks_mut(lc))
            .enumerate()
            .for_each(|(b, (((dxb, dfb), dgbb), dxhb))| work(b, dxb, Some(dfb), dgbb, dxhb)),
        None => dx[..nb * lc]
            .par_chunks_mut(lc)
            .zip(dgb.par_chunks_mut(c2))
            .zip(dxh.par_chunks_mut(lc))
            .enumerate()
            .for_each(|(b, ((dxb, dgbb), dxhb))| work(b, dxb, None, dgbb, dxhb)),
    }
    for b in 0..nb {
        let p = &dgb[b * c2..(b + 1) * c2];
        for ci in 0..c {
            dgamma[ci] += p[ci];
            dbeta[ci] += p[c + ci];
        }
    }
}
