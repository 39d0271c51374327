//! The training path: every layer is a custom dfdx operation on dfdx 0.13's autograd tape.
//!
//! dfdx provides the tape ([`OwnedTape`]), the gradient store ([`Gradients`]) and
//! `backward()`; the forward and backward arithmetic of each layer are the explicit kernels of
//! [`crate::kernels`]. Each op records one backward closure that takes the input gradients out of
//! the store, *adds* its contribution (never overwrites: design §5's slice trap) and puts them back.
//!
//! Why not dfdx modules: dfdx 0.13 parameters must have compile-time shapes
//! (`TensorOptions` is `#[non_exhaustive]` with `ConstShape`-only constructors), which rules out
//! an architecture chosen from a serde config; its `Adam` keeps its moments private (no resume)
//! and its safetensors writer stores no metadata. So parameters are flat runtime-shaped dfdx
//! tensors, and Adam, EMA and safetensors I/O live in this crate.

use std::cell::RefCell;
use std::rc::Rc;
use std::sync::Arc;

use dfdx::prelude::{
    Backward, Cpu, Gradients, OwnedTape, PutTape, ReshapeTo, Tape, Tensor, TensorFromVec,
    ZerosTensor,
};

use crate::kernels::{conv, elementwise as ew, linear, norm, Par};
use crate::unet::{Backend, Conv, Lin, Norm, ParamId};
use crate::{Activation, NetError, Real};

type T1<E> = Tensor<(usize,), E, Cpu>;

/// An activation on the tape: the dfdx tensor (its id keys the gradient) and a shared copy of
/// its values for the kernels (dfdx 0.13 exposes no borrow of a tensor's buffer).
#[derive(Clone)]
pub(crate) struct Act<E: Real> {
    pub t: T1<E>,
    pub v: Arc<Vec<E>>,
    pub b: usize,
    pub l: usize,
    pub c: usize,
}

/// Scratch buffers shared by the forward pass and the backward closures (which run one after
/// another), kept across training steps so the im2col matrices do not page-fault every step.
#[derive(Default)]
pub(crate) struct Scratch<E> {
    a: Vec<E>,
    b: Vec<E>,
}

impl<E: Real> Scratch<E> {
    fn two(&mut self, na: usize, nb: usize) -> (&mut [E], &mut [E]) {
        if self.a.len() < na {
            self.a.resize(na, E::ZERO);
        }
        if self.b.len() < nb {
            self.b.resize(nb, E::ZERO);
        }
        (&mut self.a[..na], &mut self.b[..nb])
    }
}

/// The dfdx-tape backend of [`crate::unet::UNet::forward`].
pub(crate) struct TapeBackend<E: Real> {
    dev: Cpu,
    tape: OwnedTape<E, Cpu>,
    params: Vec<(T1<E>, Arc<Vec<E>>)>,
    scratch: Rc<RefCell<Scratch<E>>>,
}

impl<E: Real> TapeBackend<E>
where
    Cpu: TensorFromVec<E>,
{
    /// A tape over parameters `params` (copied into fresh leaf tensors).
    pub fn new(dev: &Cpu, params: &[Vec<E>], scratch: Rc<RefCell<Scratch<E>>>) -> Self {
        let params = params
            .iter()
            .map(|p| {
                let n = p.len();
                (dev.tensor_from_vec(p.clone(), (n,)), Arc::new(p.clone()))
            })
            .collect();
        Self {
            dev: dev.clone(),
            tape: OwnedTape::default(),
            params,
            scratch,
        }
    }

    fn param(&self, id: ParamId) -> (T1<E>, Arc<Vec<E>>) {
        self.params[id].clone()
    }
}

/// `dst += M src` (or `Mᵀ src`) for one flat motion of `d` coordinates, channels `[q, q̇, q̈]`:
/// the per-sample-and-coordinate 3 × 3 channel map of [`TapeBackend::map_channels`].
pub(crate) fn add_channel_map<E: Real>(
    m: &[[f64; 3]; 3],
    transpose: bool,
    d: usize,
    src: &[E],
    dst: &mut [E],
) {
    for (sr, dr) in src.chunks_exact(3 * d).zip(dst.chunks_exact_mut(3 * d)) {
        for j in 0..d {
            let v = [sr[j].f64(), sr[d + j].f64(), sr[2 * d + j].f64()];
            for c in 0..3 {
                let acc: f64 = (0..3)
                    .map(|k| if transpose { m[k][c] } else { m[c][k] } * v[k])
                    .sum();
                dr[c * d + j] += E::of(acc);
            }
        }
    }
}

/// The gradient buffer of `t` in the store (allocated as zeros when absent).
fn grad_buf<'a, E: Real>(
    grads: &'a mut Gradients<E, Cpu>,
    t: &T1<E>,
) -> Result<&'a mut Vec<E>, dfdx::tensor::CpuError> {
    let g = grads.get_or_alloc_mut(t)?;
    Ok(&mut **g)
}

/// Identity of a value buffer (clones of one act share it): the dedup key of [`TapeBackend::record`].
fn key<E>(v: &Arc<Vec<E>>) -> usize {
    Arc::as_ptr(v) as usize
}

impl<E: Real> TapeBackend<E>
where
    Cpu: TensorFromVec<E>,
{
    /// Records `out` as the result of an op over `inputs`; `bwd(dout, grads)` must add the
    /// input gradients into `grads[i]` (same order as `inputs`).
    fn record<F>(
        &mut self,
        out: Vec<E>,
        (b, l, c): (usize, usize, usize),
        inputs: Vec<(T1<E>, usize)>,
        bwd: F,
    ) -> Result<Act<E>, NetError>
    where
        F: 'static + FnOnce(&[E], &mut [Vec<E>]),
    {
        let n = out.len();
        // a cached dfdx buffer (recycled across steps) rather than a fresh clone: no page faults
        let mut t: T1<E> = self.dev.try_zeros_like(&(n,))?;
        t.copy_from(&out);
        let out_t = t.clone();
        self.tape
            .add_backward_op(move |grads: &mut Gradients<E, Cpu>| {
                let mut taken: Vec<Vec<E>> = Vec::with_capacity(inputs.len());
                let mut first: Vec<usize> = Vec::with_capacity(inputs.len());
                for (i, (t, key)) in inputs.iter().enumerate() {
                    // the same tensor twice in one op gets a private buffer, summed back below
                    match inputs[..i].iter().position(|u| u.1 == *key) {
                        Some(j) => {
                            first.push(j);
                            taken.push(vec![E::ZERO; taken[j].len()]);
                        }
                        None => {
                            first.push(i);
                            let g = grad_buf(grads, t)?;
                            taken.push(std::mem::take(g));
                        }
                    }
                }
                let g = grad_buf(grads, &out_t)?;
                let dout = std::mem::take(g);
                bwd(&dout, &mut taken);
                let g = grad_buf(grads, &out_t)?;
                *g = dout;
                for i in (0..inputs.len()).rev() {
                    let v = std::mem::take(&mut taken[i]);
                    if first[i] != i {
                        ew::add_into(&mut taken[first[i]], &v);
                    } else {
                        let g = grad_buf(grads, &inputs[i].0)?;
                        *g = v;
                    }
                }
                Ok(())
            });
        Ok(Act {
            t,
            v: Arc::new(out),
            b,
            l,
            c,
        })
    }

    /// The x̂1-part of the data parameterisation (`xflowmp_bridge::FieldParam::Data`), per row
    /// `i`: `v_i = B_i x̂1_i`, with `B_i` a 3 × 3 matrix over the channels `[q, q̇, q̈]` of each
    /// sample and coordinate (the caller folds `A_i x_s` into the target). Backward: `Bᵢᵀ`.
    pub fn map_channels(&mut self, x: Act<E>, b: &[[[f64; 3]; 3]]) -> Result<Act<E>, NetError> {
        if b.len() != x.b || !x.c.is_multiple_of(3) {
            return Err(NetError::shape(
                "channel maps (one per row, C = 3d)",
                x.b,
                b.len(),
            ));
        }
        let (rows, d) = (x.b, x.c / 3);
        let per = x.l * x.c;
        let apply = move |m: &[[f64; 3]; 3], transpose: bool, src: &[E], dst: &mut [E]| {
            add_channel_map(m, transpose, d, src, dst)
        };
        let mut out = vec![E::ZERO; x.v.len()];
        for r in 0..rows {
            apply(
                &b[r],
                false,
                &x.v[r * per..(r + 1) * per],
                &mut out[r * per..(r + 1) * per],
            );
        }
        let maps = b.to_vec();
        self.record(
            out,
            (x.b, x.l, x.c),
            vec![(x.t, key(&x.v))],
            move |dy, gr| {
                for (r, m) in maps.iter().enumerate() {
                    let span = r * per..(r + 1) * per;
                    apply(m, true, &dy[span.clone()], &mut gr[0][span]);
                }
            },
        )
    }

    /// Mean-squared loss of design §3 in its stable form:
    /// `𝓛 = mean_{i,k} (v_ik − u_ik)² + mean_{i,k} (σ_i ŝ_ik + ε_ik)²`; either term may be absent
    /// (the motion field and the score network share no weights, so each can be
    /// back-propagated on its own tape). Returns the loss act (one element) and the two terms.
    #[allow(clippy::type_complexity)]
    pub fn loss(
        &mut self,
        field: Option<(Act<E>, Vec<E>)>,
        score: Option<(Act<E>, Vec<E>, Vec<E>)>,
    ) -> Result<(Act<E>, f64, f64), NetError> {
        let mut inputs = Vec::new();
        let fterm = match field {
            Some((v, u)) => {
                let n = v.v.len();
                if u.len() != n {
                    return Err(NetError::shape("drift target u", n, u.len()));
                }
                let inv = E::ONE / E::of(n as f64);
                let fm =
                    v.v.iter()
                        .zip(&u)
                        .fold(E::ZERO, |s, (&a, &b)| s + (a - b) * (a - b))
                        * inv;
                inputs.push((v.t.clone(), key(&v.v)));
                Some((v.v.clone(), u, inv, fm))
            }
            None => None,
        };
        let sterm = match score {
            Some((s, sigma, eps)) => {
                let n = s.v.len();
                if eps.len() != n {
                    return Err(NetError::shape("noise ε", n, eps.len()));
                }
                if sigma.len() != s.b {
                    return Err(NetError::shape("σ_s (one per sample)", s.b, sigma.len()));
                }
                let per = n / s.b;
                let inv = E::ONE / E::of(n as f64);
                let mut acc = E::ZERO;
                for (k, (&sv, &e)) in s.v.iter().zip(&eps).enumerate() {
                    let r = sigma[k / per] * sv + e;
                    acc += r * r;
                }
                inputs.push((s.t.clone(), key(&s.v)));
                Some((s.v.clone(), sigma, eps, per, inv, acc * inv))
            }
            None => None,
        };
        let fm = fterm.as_ref().map_or(E::ZERO, |f| f.3);
        let sm = sterm.as_ref().map_or(E::ZERO, |s| s.5);
        let out = self.record(vec![fm + sm], (1, 1, 1), inputs, move |d, g| {
            let mut gi = 0;
            if let Some((vv, u, inv, _)) = fterm {
                let two = E::of(2.0) * inv * d[0];
                for ((gk, &a), &b) in g[0].iter_mut().zip(vv.iter()).zip(&u) {
                    *gk += two * (a - b);
                }
                gi = 1;
            }
            if let Some((sv, sigma, eps, per, inv, _)) = sterm {
                let two = E::of(2.0) * inv * d[0];
                for (k, gk) in g[gi].iter_mut().enumerate() {
                    let s = sigma[k / per];
                    *gk += two * s * (s * sv[k] + eps[k]);
                }
            }
        })?;
        Ok((out, fm.f64(), sm.f64()))
    }

    /// `loss + w · mean ‖x − sg(t)‖²` over the `n` elements of `x`, with the target `t` held
    /// fixed (no gradient): the guide term of [`crate::guide`]. Returns the sum and the added
    /// term's value. Backward: `loss` gets `d`, `x` gets `2 w d (x − t) / n`.
    pub fn pull(
        &mut self,
        loss: Act<E>,
        x: Act<E>,
        target: Vec<E>,
        weight: E,
    ) -> Result<(Act<E>, f64), NetError> {
        let n = x.v.len();
        if target.len() != n || loss.v.len() != 1 {
            return Err(NetError::shape("pull target", n, target.len()));
        }
        let inv = E::ONE / E::of(n as f64);
        let term = weight
            * x.v
                .iter()
                .zip(&target)
                .fold(E::ZERO, |s, (&a, &b)| s + (a - b) * (a - b))
            * inv;
        let xv = x.v.clone();
        let out = self.record(
            vec![loss.v[0] + term],
            (1, 1, 1),
            vec![(loss.t.clone(), key(&loss.v)), (x.t.clone(), key(&x.v))],
            move |d, g| {
                g[0][0] += d[0];
                let two = E::of(2.0) * weight * inv * d[0];
                for ((gk, &a), &b) in g[1].iter_mut().zip(xv.iter()).zip(&target) {
                    *gk += two * (a - b);
                }
            },
        )?;
        Ok((out, term.f64()))
    }

    /// Runs backward from the one-element `loss` and returns the gradient of every parameter.
    pub fn backward(self, loss: Act<E>) -> Result<Vec<Vec<E>>, NetError> {
        let scalar = loss.t.try_reshape_like(&())?.put_tape(self.tape);
        let mut grads = scalar.try_backward()?;
        self.params
            .iter()
            .map(|(t, _)| {
                let g = grad_buf(&mut grads, t)?;
                Ok(g.clone())
            })
            .collect()
    }

    /// Runs backward from a weighted sum `Σ wᵢ outᵢ` of an output act (for gradient checks):
    /// returns the parameter gradients and the gradients of `inputs`.
    #[cfg(test)]
    #[allow(clippy::type_complexity)]
    pub fn backward_weighted(
        mut self,
        out: Act<E>,
        w: Vec<E>,
        inputs: &[Act<E>],
    ) -> Result<(Vec<Vec<E>>, Vec<Vec<E>>), NetError> {
        let val = out.v.iter().zip(&w).fold(E::ZERO, |s, (&a, &b)| s + a * b);
        let loss = self.record(
            vec![val],
            (1, 1, 1),
            vec![(out.t.clone(), key(&out.v))],
            move |d, g| {
                for (gk, &wk) in g[0].iter_mut().zip(&w) {
                    *gk += d[0] * wk;
                }
            },
        )?;
        let scalar = loss.t.try_reshape_like(&())?.put_tape(self.tape);
        let mut grads = scalar.try_backward()?;
        let gx = inputs
            .iter()
            .map(|a| Ok(grad_buf(&mut grads, &a.t)?.clone()))
            .collect::<Result<Vec<_>, NetError>>()?;
        let gp = self
            .params
            .iter()
            .map(|(t, _)| Ok(grad_buf(&mut grads, t)?.clone()))
            .collect::<Result<Vec<_>, NetError>>()?;
        Ok((gp, gx))
    }
}

impl<E: Real> Backend<E> for TapeBackend<E>
where
    Cpu: TensorFromVec<E>,
{
    type V = Act<E>;

    fn input(&mut self, data: Vec<E>, b: usize, l: usize, c: usize) -> Result<Act<E>, NetError> {
        if data.len() != b * l * c {
            return Err(NetError::shape("network input", b * l * c, data.len()));
        }
        let n = data.len();
        let t = self.dev.try_tensor_from_vec(data.clone(), (n,))?;
        Ok(Act {
            t,
            v: Arc::new(data),
            b,
            l,
            c,
        })
    }

    fn conv(&mut self, x: Act<E>, cv: &Conv) -> Result<Act<E>, NetError> {
        let g = cv.g;
        if x.c != g.cin {
            return Err(NetError::shape("conv input channels", g.cin, x.c));
        }
        let (b, l_in) = (x.b, x.l);
        let l_out = g.out_len(l_in);
        let (wt, w) = self.param(cv.w);
        let (bt, bias) = self.param(cv.b);
        let mut out = vec![E::ZERO; b * l_out * g.cout];
        {
            let mut s = self.scratch.borrow_mut();
            let (cols, _) = s.two(b * l_out * g.kc(), 0);
            conv::forward(&x.v, b, l_in, &g, &w, &bias, &mut out, cols, Par::Rayon);
        }
        let xv = x.v.clone();
        let scratch = self.scratch.clone();
        self.record(
            out,
            (b, l_out, g.cout),
            vec![(x.t, key(&x.v)), (wt, key(&w)), (bt, key(&bias))],
            move |dy, gr| {
                let mut s = scratch.borrow_mut();
                let n = b * l_out * g.kc();
                let (cols, dcols) = s.two(n, n);
                let (gx, rest) = gr.split_at_mut(1);
                let (gw, gb) = rest.split_at_mut(1);
                conv::backward(
                    &xv,
                    b,
                    l_in,
                    &g,
                    &w,
                    dy,
                    Some(&mut gx[0]),
                    &mut gw[0],
                    &mut gb[0],
                    cols,
                    dcols,
                    Par::Rayon,
                );
            },
        )
    }

    fn norm(
        &mut self,
        x: Act<E>,
        n: &Norm,
        film: Option<Act<E>>,
        groups: usize,
        act: Activation,
    ) -> Result<Act<E>, NetError> {
        if x.c != n.c {
            return Err(NetError::shape("norm channels", n.c, x.c));
        }
        let (b, l, c) = (x.b, x.l, x.c);
        if let Some(f) = &film {
            if f.b != b || f.l * f.c != 2 * c {
                return Err(NetError::shape(
                    "FiLM (scale, shift) width",
                    2 * c,
                    f.l * f.c,
                ));
            }
        }
        let g = norm::NormGeom { l, c, groups, act };
        let (gt, gamma) = self.param(n.gamma);
        let (btn, beta) = self.param(n.beta);
        let mut out = vec![E::ZERO; b * l * c];
        let mut xhat = vec![E::ZERO; b * l * c];
        let mut rstd = vec![E::ZERO; b * groups];
        let fv = film.as_ref().map(|f| f.v.clone());
        norm::forward(
            &g,
            b,
            &x.v,
            &gamma,
            &beta,
            fv.as_deref().map(|v| v.as_slice()),
            &mut out,
            Some(&mut xhat),
            &mut rstd,
            Par::Rayon,
        );
        let mut inputs = vec![(x.t, key(&x.v)), (gt, key(&gamma)), (btn, key(&beta))];
        if let Some(f) = &film {
            inputs.push((f.t.clone(), key(&f.v)));
        }
        let scratch = self.scratch.clone();
        self.record(out, (b, l, c), inputs, move |dy, gr| {
            let mut s = scratch.borrow_mut();
            let (sc, _) = s.two(b * (l * c + 2 * c), 0);
            let (gx, rest) = gr.split_at_mut(1);
            let (gg, rest) = rest.split_at_mut(1);
            let (gbeta, gf) = rest.split_at_mut(1);
            norm::backward(
                &g,
                b,
                &xhat,
                &rstd,
                &gamma,
                &beta,
                fv.as_deref().map(|v| v.as_slice()),
                dy,
                &mut gx[0],
                &mut gg[0],
                &mut gbeta[0],
                gf.first_mut().map(|v| v.as_mut_slice()),
                sc,
            );
        })
    }

    fn linear(&mut self, x: Act<E>, ln: &Lin) -> Result<Act<E>, NetError> {
        let rows = x.b * x.l;
        if x.c != ln.i {
            return Err(NetError::shape("linear input width", ln.i, x.c));
        }
        let (wt, w) = self.param(ln.w);
        let (bt, bias) = self.param(ln.b);
        let mut out = vec![E::ZERO; rows * ln.o];
        linear::forward(&x.v, rows, ln.i, ln.o, &w, &bias, &mut out, Par::Seq);
        let xv = x.v.clone();
        let (i, o) = (ln.i, ln.o);
        self.record(
            out,
            (x.b, x.l, o),
            vec![(x.t, key(&x.v)), (wt, key(&w)), (bt, key(&bias))],
            move |dy, gr| {
                let (gx, rest) = gr.split_at_mut(1);
                let (gw, gb) = rest.split_at_mut(1);
                linear::backward(
                    &xv,
                    rows,
                    i,
                    o,
                    &w,
                    dy,
                    Some(&mut gx[0]),
                    &mut gw[0],
                    &mut gb[0],
                    Par::Seq,
                );
            },
        )
    }

    fn act(&mut self, x: Act<E>, a: Activation) -> Result<Act<E>, NetError> {
        let mut out = vec![E::ZERO; x.v.len()];
        ew::act_forward(a, &x.v, &mut out);
        let xv = x.v.clone();
        self.record(
            out,
            (x.b, x.l, x.c),
            vec![(x.t, key(&x.v))],
            move |dy, gr| {
                ew::act_backward(a, &xv, dy, &mut gr[0]);
            },
        )
    }

    fn add(&mut self, a: Act<E>, b: Act<E>) -> Result<Act<E>, NetError> {
        if a.v.len() != b.v.len() {
            return Err(NetError::shape("sum operands", a.v.len(), b.v.len()));
        }
        let out: Vec<E> = a.v.iter().zip(b.v.iter()).map(|(&x, &y)| x + y).collect();
        self.record(
            out,
            (a.b, a.l, a.c),
            vec![(a.t, key(&a.v)), (b.t, key(&b.v))],
            move |dy, gr| {
                ew::add_into(&mut gr[0], dy);
                ew::add_into(&mut gr[1], dy);
            },
        )
    }

    fn concat(&mut self, a: Act<E>, b: Act<E>) -> Result<Act<E>, NetError> {
        if a.b != b.b || a.l != b.l {
            return Err(NetError::shape(
                "skip connection length",
                a.b * a.l,
                b.b * b.l,
            ));
        }
        let (ca, cb) = (a.c, b.c);
        let mut out = vec![E::ZERO; a.b * a.l * (ca + cb)];
        ew::concat_forward(&a.v, ca, &b.v, cb, &mut out);
        self.record(
            out,
            (a.b, a.l, ca + cb),
            vec![(a.t, key(&a.v)), (b.t, key(&b.v))],
            move |dy, gr| {
                let (ga, gb) = gr.split_at_mut(1);
                ew::concat_backward(dy, ca, cb, Some(&mut ga[0]), Some(&mut gb[0]));
            },
        )
    }

    fn upsample(&mut self, x: Act<E>, len: usize) -> Result<Act<E>, NetError> {
        crate::unet::check_upsample_len(x.l, len)?;
        let (b, l, c) = (x.b, x.l, x.c);
        let mut out = vec![E::ZERO; b * len * c];
        ew::upsample_forward(&x.v, b, l, c, len, &mut out);
        self.record(out, (b, len, c), vec![(x.t, key(&x.v))], move |dy, gr| {
            ew::upsample_backward(dy, b, l, c, len, &mut gr[0]);
        })
    }

    fn len_of(x: &Act<E>) -> usize {
        x.l
    }

    fn gather(&mut self, table: ParamId, e: usize, ids: &[usize]) -> Result<Act<E>, NetError> {
        let (tt, tv) = self.param(table);
        let k = tv.len() / e;
        if let Some(&bad) = ids.iter().find(|&&i| i >= k) {
            return Err(NetError::ClassId {
                id: bad,
                classes: k,
            });
        }
        let mut out = vec![E::ZERO; ids.len() * e];
        ew::gather_forward(&tv, e, ids, &mut out);
        let ids = ids.to_vec();
        let b = ids.len();
        self.record(out, (b, 1, e), vec![(tt, key(&tv))], move |dy, gr| {
            ew::gather_backward(dy, e, &ids, &mut gr[0]);
        })
    }
}
