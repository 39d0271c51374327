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

/// Above this `z`, `tanh(softplus(z)) = 1` to f64 precision and Mish is the identity.
const MISH_LINEAR: f64 = 40.0;

/// `(act(z), act'(z))`.
///
/// Mish uses one exponential: with `n = eᶻ(eᶻ + 2)`, `tanh(ln(1 + eᶻ)) = n/(n + 2)`, so
/// `mish(z) = z n/(n + 2)` and `mish'(z) = n/(n + 2) + 4 z eᶻ(eᶻ + 1)/(n + 2)²` (libm's
/// `tanh`/`log1p` made the fused norm three times slower than the convolutions).
#[inline]
pub fn act_and_grad<E: Real>(act: Activation, z: E) -> (E, E) {
    match act {
        Activation::Silu => {
            let sig = E::ONE / (E::ONE + (-z).exp());
            (z * sig, sig * (E::ONE + z * (E::ONE - sig)))
        }
        Activation::Mish => {
            if z > E::of(MISH_LINEAR) {
                return (z, E::ONE);
            }
            let e = z.exp();
            let n = e * (e + E::of(2.0));
            let d = n + E::of(2.0);
            let t = n / d;
            (z * t, t + E::of(4.0) * z * e * (e + E::ONE) / (d * d))
        }
    }
}

/// `act(z)` alone: the forward pass of the sampler and of training.
///
/// Branch-free so that the fused norm's last loop vectorises: [`Real::exp_fast`] instead of
/// libm's `exp` (a scalar call per value was a quarter of the sampler's time, issue #9), and
/// Mish's linear regime by clamping the exponent's argument (for `z ≥ 40`, `n/(n + 2)` rounds
/// to 1 in f32 and f64, so `mish(z) = z` as before).
#[inline]
pub fn act<E: Real>(a: Activation, z: E) -> E {
    match a {
        Activation::Silu => z / (E::ONE + (-z).exp_fast()),
        Activation::Mish => {
            let lin = E::of(MISH_LINEAR);
            let e = (if z > lin { lin } else { z }).exp_fast();
            let n = e * (e + E::of(2.0));
            z * n / (n + E::of(2.0))
        }
    }
}

#[cfg(test)]
mod act_tests {
    use super::*;

    #[test]
    fn mish_matches_its_definition_and_derivative() {
        for i in -400..=500 {
            let z = i as f64 * 0.1;
            let sp = if z > 30.0 { z } else { z.exp().ln_1p() };
            let want = z * sp.tanh();
            let (a, da) = act_and_grad(Activation::Mish, z);
            assert!((a - want).abs() <= 1e-12 * (1.0 + want.abs()), "mish({z})");
            assert!((act(Activation::Mish, z) - want).abs() <= 1e-12 * (1.0 + want.abs()));
            let h = 1e-6;
            let fd = (act(Activation::Mish, z + h) - act(Activation::Mish, z - h)) / (2.0 * h);
            assert!((da - fd).abs() <= 1e-6, "mish'({z}) = {da} vs {fd}");
            // f32 stays finite for large |z|
            let (a32, d32) = act_and_grad(Activation::Mish, z as f32 * 3.0);
            assert!(a32.is_finite() && d32.is_finite());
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

/// [`forward_one`] compiled for wider vector units, chosen at run time (the crate itself is
/// built for baseline x86-64, i.e. 4-wide SSE). The arithmetic is the same operation for
/// operation (Rust never fuses or reorders float operations), so every variant returns the
/// same bits; only the vector width of the per-channel loops changes.
#[allow(clippy::too_many_arguments)]
fn forward_one_dispatch<E: Real>(
    g: &NormGeom,
    x: &[E],
    gamma: &[E],
    beta: &[E],
    film: Option<&[E]>,
    out: &mut [E],
    xhat: Option<&mut [E]>,
    rstd: &mut [E],
) {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx512f")]
        #[allow(clippy::too_many_arguments)]
        unsafe fn wide<E: Real>(
            g: &NormGeom,
            x: &[E],
            gamma: &[E],
            beta: &[E],
            film: Option<&[E]>,
            out: &mut [E],
            xhat: Option<&mut [E]>,
            rstd: &mut [E],
        ) {
            forward_one(g, x, gamma, beta, film, out, xhat, rstd)
        }
        #[target_feature(enable = "avx2")]
        #[allow(clippy::too_many_arguments)]
        unsafe fn avx2<E: Real>(
            g: &NormGeom,
            x: &[E],
            gamma: &[E],
            beta: &[E],
            film: Option<&[E]>,
            out: &mut [E],
            xhat: Option<&mut [E]>,
            rstd: &mut [E],
        ) {
            forward_one(g, x, gamma, beta, film, out, xhat, rstd)
        }
        if std::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512F (checked just above).
            return unsafe { wide(g, x, gamma, beta, film, out, xhat, rstd) };
        }
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked just above).
            return unsafe { avx2(g, x, gamma, beta, film, out, xhat, rstd) };
        }
    }
    forward_one(g, x, gamma, beta, film, out, xhat, rstd)
}

/// Per-channel loops run over tiles of whole rows holding at least this many values. Row by
/// row their trip count is `C` (32 at the default width), below the minimum of the compiler's
/// vector loop (16 lanes × 4 interleaved with AVX-512), so everything ran in the scalar
/// remainder loop (perf, issue #9).
const TILE: usize = 64;

/// `v` (one value per channel) repeated to the tile length `t` (a multiple of `C`).
#[inline(always)]
fn tiled<E: Real>(v: &[E], t: usize) -> Vec<E> {
    v.iter().cycle().take(t).copied().collect()
}

/// Folds tiled per-channel accumulators back to one value per channel.
#[inline(always)]
fn untile<E: Real>(acc: &[E], c: usize) -> Vec<E> {
    let mut s = vec![E::ZERO; c];
    for ch in acc.chunks_exact(c) {
        for (a, &v) in s.iter_mut().zip(ch) {
            *a += v;
        }
    }
    s
}

#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn forward_one<E: Real>(
    g: &NormGeom,
    x: &[E],
    gamma: &[E],
    beta: &[E],
    film: Option<&[E]>,
    out: &mut [E],
    xhat: Option<&mut [E]>,
    rstd: &mut [E],
) {
    let (l, c) = (g.l, g.c);
    let cg = c / g.groups;
    let n = E::of((l * cg) as f64);
    // tiles of whole rows; `x.len()` is a multiple of `C`, so the remainder is whole rows too
    let t = c * TILE.div_ceil(c);
    let x = &x[..l * c];
    let rem = x.chunks_exact(t).remainder();
    // per-channel sums over the horizon, then groups
    let mut acc = vec![E::ZERO; t];
    for xc in x.chunks_exact(t) {
        for (a, &v) in acc.iter_mut().zip(xc) {
            *a += v;
        }
    }
    for row in rem.chunks_exact(c) {
        for (a, &v) in acc.iter_mut().zip(row) {
            *a += v;
        }
    }
    let sums = untile(&acc, c);
    let mut mu = vec![E::ZERO; g.groups];
    for grp in 0..g.groups {
        mu[grp] = sums[grp * cg..(grp + 1) * cg]
            .iter()
            .fold(E::ZERO, |s, &v| s + v)
            / n;
    }
    let mu_c: Vec<E> = (0..c).map(|ci| mu[ci / cg]).collect();
    let mu_t = tiled(&mu_c, t);
    // two-pass variance: stable for activations with a large mean
    acc.fill(E::ZERO);
    for xc in x.chunks_exact(t) {
        for ((a, &v), &m) in acc.iter_mut().zip(xc).zip(&mu_t) {
            let d = v - m;
            *a += d * d;
        }
    }
    for row in rem.chunks_exact(c) {
        for ((a, &v), &m) in acc.iter_mut().zip(row).zip(&mu_t) {
            let d = v - m;
            *a += d * d;
        }
    }
    let sq = untile(&acc, c);
    for grp in 0..g.groups {
        let q = sq[grp * cg..(grp + 1) * cg]
            .iter()
            .fold(E::ZERO, |s, &v| s + v);
        rstd[grp] = E::ONE / (q / n + E::of(GN_EPS)).sqrt();
    }
    // fold norm, affine and FiLM into z = x·A_c + B_c
    let mut am = vec![E::ZERO; c];
    let mut bm = vec![E::ZERO; c];
    for ci in 0..c {
        let r = rstd[ci / cg];
        let (sc, sh) = match film {
            Some(f) => (E::ONE + f[ci], f[c + ci]),
            None => (E::ONE, E::ZERO),
        };
        am[ci] = r * gamma[ci] * sc;
        bm[ci] = (beta[ci] - mu_c[ci] * r * gamma[ci]) * sc + sh;
    }
    let (am_t, bm_t) = (tiled(&am, t), tiled(&bm, t));
    let mut oc = out[..l * c].chunks_exact_mut(t);
    for (xc, o) in x.chunks_exact(t).zip(&mut oc) {
        affine_act(g.act, xc, &am_t, &bm_t, o);
    }
    affine_act(g.act, rem, &am_t, &bm_t, oc.into_remainder());
    if let Some(xs) = xhat {
        let r_t = tiled(&(0..c).map(|ci| rstd[ci / cg]).collect::<Vec<_>>(), t);
        let mut hc = xs[..l * c].chunks_exact_mut(t);
        for (xc, h) in x.chunks_exact(t).zip(&mut hc) {
            centre_scale(xc, &mu_t, &r_t, h);
        }
        centre_scale(rem, &mu_t, &r_t, hc.into_remainder());
    }
}

/// `out = act(x·a + b)` element-wise (`a`, `b` tiled per channel). A function rather than a
/// closure, so that it is inlined into the vector-width variants of [`forward_one_dispatch`].
#[inline(always)]
fn affine_act<E: Real>(act_: Activation, x: &[E], a: &[E], b: &[E], out: &mut [E]) {
    for (((o, &v), &a), &b) in out.iter_mut().zip(x).zip(a).zip(b) {
        *o = act(act_, v * a + b);
    }
}

/// `out = (x − m)·r` element-wise (`m`, `r` tiled per channel).
#[inline(always)]
fn centre_scale<E: Real>(x: &[E], m: &[E], r: &[E], out: &mut [E]) {
    for (((h, &v), &m), &r) in out.iter_mut().zip(x).zip(m).zip(r) {
        *h = (v - m) * r;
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
        forward_one_dispatch(g, xb, gamma, beta, fb, ob, xh, rb);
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
/// `dx` and `dfilm`. Loops run along contiguous rows with per-channel accumulators.
#[allow(clippy::too_many_arguments, clippy::needless_range_loop)]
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
    let c = g.c;
    let cg = c / g.groups;
    dgb.fill(E::ZERO);
    let (sc, sh): (Vec<E>, Vec<E>) = match film {
        Some(f) => (
            (0..c).map(|ci| E::ONE + f[ci]).collect(),
            f[c..2 * c].to_vec(),
        ),
        None => (vec![E::ONE; c], vec![E::ZERO; c]),
    };
    let mut dsc = vec![E::ZERO; c];
    let mut dsh = vec![E::ZERO; c];
    // pass 1: ∂z, then FiLM, γ, β gradients and ∂x̂ = ∂y·γ
    {
        let (dg, db) = dgb.split_at_mut(c);
        for ((xr, dr), dxr) in xhat
            .chunks_exact(c)
            .zip(dout.chunks_exact(c))
            .zip(dxhat.chunks_exact_mut(c))
        {
            for ci in 0..c {
                let xh = xr[ci];
                let y = xh * gamma[ci] + beta[ci];
                let (_, da) = act_and_grad(g.act, y * sc[ci] + sh[ci]);
                let dz = dr[ci] * da;
                dsc[ci] += dz * y;
                dsh[ci] += dz;
                let dy = dz * sc[ci];
                dg[ci] += dy * xh;
                db[ci] += dy;
                dxr[ci] = dy * gamma[ci];
            }
        }
    }
    if let Some(df) = dfilm {
        for ci in 0..c {
            df[ci] += dsc[ci];
            df[c + ci] += dsh[ci];
        }
    }
    // pass 2: ∂x = r (∂x̂ − mean ∂x̂ − x̂ mean(∂x̂ x̂)) per group
    let n = E::of((g.l * cg) as f64);
    let (mut s1, mut s2) = (vec![E::ZERO; c], vec![E::ZERO; c]);
    for (xr, dxr) in xhat.chunks_exact(c).zip(dxhat.chunks_exact(c)) {
        for ci in 0..c {
            s1[ci] += dxr[ci];
            s2[ci] += dxr[ci] * xr[ci];
        }
    }
    let mut m1 = vec![E::ZERO; c];
    let mut m2 = vec![E::ZERO; c];
    let mut r = vec![E::ZERO; c];
    for grp in 0..g.groups {
        let a = s1[grp * cg..(grp + 1) * cg]
            .iter()
            .fold(E::ZERO, |s, &v| s + v)
            / n;
        let b = s2[grp * cg..(grp + 1) * cg]
            .iter()
            .fold(E::ZERO, |s, &v| s + v)
            / n;
        for ci in grp * cg..(grp + 1) * cg {
            m1[ci] = a;
            m2[ci] = b;
            r[ci] = rstd[grp];
        }
    }
    for ((xr, dxr), gr) in xhat
        .chunks_exact(c)
        .zip(dxhat.chunks_exact(c))
        .zip(dx.chunks_exact_mut(c))
    {
        for ci in 0..c {
            gr[ci] += r[ci] * (dxr[ci] - m1[ci] - xr[ci] * m2[ci]);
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
