//! The sampling path: the U-Net forward pass without an autograd tape.
//!
//! Weights are copied once into contiguous buffers in exactly the layout the gemm reads
//! (`(K·C_in) × C_out` row-major for convolutions), activation buffers come from a pool that
//! persists across calls (an ODE/SDE solver calls [`FastNet::forward`] many times with the same
//! shapes, so after the first call nothing is allocated), and work is split across the batch
//! with rayon when `B > 1` (one single-threaded gemm per sample), inside the gemm when `B = 1`.
//! The kernels are the same as the training path's, so the two agree to rounding.

use std::rc::Rc;

use faer::{MatMut, MatRef};
use rayon::prelude::*;
use xflowmp_motion::Task;

use crate::kernels::{conv, elementwise as ew, linear, norm, Par};
use crate::unet::{check_upsample_len, Backend, Conv, Lin, Norm, ParamId, UNet};
use crate::{Activation, NetError, Network, UNetConfig};

/// An activation of the fast path.
#[derive(Clone)]
pub(crate) struct FV {
    data: Rc<Vec<f32>>,
    b: usize,
    l: usize,
    c: usize,
}

/// A free list of buffers.
#[derive(Default)]
struct Pool {
    free: Vec<Vec<f32>>,
}

impl Pool {
    /// A buffer of length `n` (contents unspecified).
    fn take(&mut self, n: usize) -> Vec<f32> {
        // best fit: the smallest free buffer with enough capacity, else the largest one
        let pick = self
            .free
            .iter()
            .enumerate()
            .filter(|(_, v)| v.capacity() >= n)
            .min_by_key(|(_, v)| v.capacity())
            .map(|(i, _)| i)
            .or_else(|| {
                self.free
                    .iter()
                    .enumerate()
                    .max_by_key(|(_, v)| v.capacity())
                    .map(|(i, _)| i)
            });
        let mut v = match pick {
            Some(i) => self.free.swap_remove(i),
            None => Vec::new(),
        };
        v.resize(n, 0.0);
        v
    }
    fn put(&mut self, v: FV) {
        if let Ok(buf) = Rc::try_unwrap(v.data) {
            self.free.push(buf);
        }
    }
}

struct FastBackend<'a> {
    params: &'a [Vec<f32>],
    pool: &'a mut Pool,
    cols: &'a mut Vec<f32>,
    rstd: &'a mut Vec<f32>,
}

impl FastBackend<'_> {
    fn wrap(&self, data: Vec<f32>, b: usize, l: usize, c: usize) -> FV {
        FV {
            data: Rc::new(data),
            b,
            l,
            c,
        }
    }
}

impl Backend<f32> for FastBackend<'_> {
    type V = FV;

    fn input(&mut self, data: Vec<f32>, b: usize, l: usize, c: usize) -> Result<FV, NetError> {
        if data.len() != b * l * c {
            return Err(NetError::shape("network input", b * l * c, data.len()));
        }
        Ok(self.wrap(data, b, l, c))
    }

    fn conv(&mut self, x: FV, cv: &Conv) -> Result<FV, NetError> {
        let g = cv.g;
        if x.c != g.cin {
            return Err(NetError::shape("conv input channels", g.cin, x.c));
        }
        let (b, l_in) = (x.b, x.l);
        let l_out = g.out_len(l_in);
        let (w, bias) = (&self.params[cv.w], &self.params[cv.b]);
        let mut out = self.pool.take(b * l_out * g.cout);
        // per-sample gemm on the implicit im2col view of a zero-padded copy (see
        // `conv::forward_view`): 1× instead of K× the activation is copied
        let per = (l_in + 2 * g.pad) * g.cin;
        if self.cols.len() < b * per {
            self.cols.resize(b * per, 0.0);
        }
        if b > 1 {
            out.par_chunks_mut(l_out * g.cout)
                .zip(x.data.par_chunks(l_in * g.cin))
                .zip(self.cols[..b * per].par_chunks_mut(per))
                .for_each(|((ob, xb), pb)| {
                    conv::forward_view(xb, l_in, &g, w, bias, ob, pb, Par::Seq)
                });
        } else {
            conv::forward_view(&x.data, l_in, &g, w, bias, &mut out, self.cols, Par::Rayon);
        }
        self.pool.put(x);
        Ok(self.wrap(out, b, l_out, g.cout))
    }

    fn norm(
        &mut self,
        x: FV,
        n: &Norm,
        film: Option<FV>,
        groups: usize,
        act: Activation,
    ) -> Result<FV, NetError> {
        if x.c != n.c {
            return Err(NetError::shape("norm channels", n.c, x.c));
        }
        let (b, l, c) = (x.b, x.l, x.c);
        let g = norm::NormGeom { l, c, groups, act };
        if self.rstd.len() < b * groups {
            self.rstd.resize(b * groups, 0.0);
        }
        let mut out = self.pool.take(b * l * c);
        norm::forward(
            &g,
            b,
            &x.data,
            &self.params[n.gamma],
            &self.params[n.beta],
            film.as_ref().map(|f| f.data.as_slice()),
            &mut out,
            None,
            self.rstd,
            Par::Rayon,
        );
        self.pool.put(x);
        if let Some(f) = film {
            self.pool.put(f);
        }
        Ok(self.wrap(out, b, l, c))
    }

    fn linear(&mut self, x: FV, ln: &Lin) -> Result<FV, NetError> {
        if x.c != ln.i {
            return Err(NetError::shape("linear input width", ln.i, x.c));
        }
        let rows = x.b * x.l;
        let mut out = self.pool.take(rows * ln.o);
        linear::forward(
            &x.data,
            rows,
            ln.i,
            ln.o,
            &self.params[ln.w],
            &self.params[ln.b],
            &mut out,
            Par::Seq,
        );
        let (b, l) = (x.b, x.l);
        self.pool.put(x);
        Ok(self.wrap(out, b, l, ln.o))
    }

    fn act(&mut self, x: FV, a: Activation) -> Result<FV, NetError> {
        let mut out = self.pool.take(x.data.len());
        ew::act_forward(a, &x.data, &mut out);
        let (b, l, c) = (x.b, x.l, x.c);
        self.pool.put(x);
        Ok(self.wrap(out, b, l, c))
    }

    fn add(&mut self, a: FV, b: FV) -> Result<FV, NetError> {
        if a.data.len() != b.data.len() {
            return Err(NetError::shape("sum operands", a.data.len(), b.data.len()));
        }
        let mut out = self.pool.take(a.data.len());
        for ((o, &x), &y) in out.iter_mut().zip(a.data.iter()).zip(b.data.iter()) {
            *o = x + y;
        }
        let (bb, l, c) = (a.b, a.l, a.c);
        self.pool.put(a);
        self.pool.put(b);
        Ok(self.wrap(out, bb, l, c))
    }

    fn concat(&mut self, a: FV, b: FV) -> Result<FV, NetError> {
        if a.b != b.b || a.l != b.l {
            return Err(NetError::shape(
                "skip connection length",
                a.b * a.l,
                b.b * b.l,
            ));
        }
        let mut out = self.pool.take(a.b * a.l * (a.c + b.c));
        ew::concat_forward(&a.data, a.c, &b.data, b.c, &mut out);
        let (bb, l, c) = (a.b, a.l, a.c + b.c);
        self.pool.put(a);
        self.pool.put(b);
        Ok(self.wrap(out, bb, l, c))
    }

    fn upsample(&mut self, x: FV, len: usize) -> Result<FV, NetError> {
        check_upsample_len(x.l, len)?;
        let mut out = self.pool.take(x.b * len * x.c);
        ew::upsample_forward(&x.data, x.b, x.l, x.c, len, &mut out);
        let (b, c) = (x.b, x.c);
        self.pool.put(x);
        Ok(self.wrap(out, b, len, c))
    }

    fn len_of(x: &FV) -> usize {
        x.l
    }

    fn gather(&mut self, table: ParamId, e: usize, ids: &[usize]) -> Result<FV, NetError> {
        let t = &self.params[table];
        let k = t.len() / e;
        if let Some(&bad) = ids.iter().find(|&&i| i >= k) {
            return Err(NetError::ClassId {
                id: bad,
                classes: k,
            });
        }
        let mut out = self.pool.take(ids.len() * e);
        ew::gather_forward(t, e, ids, &mut out);
        Ok(self.wrap(out, ids.len(), 1, e))
    }
}

/// The tape-free forward pass of a [`Network`], for the sampler.
pub struct FastNet {
    unet: UNet,
    params: Vec<Vec<f32>>,
    pool: Pool,
    cols: Vec<f32>,
    rstd: Vec<f32>,
    xin: Vec<f32>,
}

impl FastNet {
    /// Packs the weights of `net` once.
    pub fn new(net: &Network<f32>) -> Self {
        Self {
            unet: net.unet().clone(),
            params: net.params().to_vec(),
            pool: Pool::default(),
            cols: Vec::new(),
            rstd: Vec::new(),
            xin: Vec::new(),
        }
    }

    /// The architecture.
    pub fn config(&self) -> &UNetConfig {
        self.unet.config()
    }

    /// `out (B × L·C_out) ← net(x (B × L·C_in), s, 𝒯)`: one evaluation of the field (or score)
    /// at flow times `s` (one per row) for tasks `tasks` (one per row).
    pub fn forward(
        &mut self,
        x: MatRef<'_, f32>,
        s: &[f32],
        tasks: &[Task],
        mut out: MatMut<'_, f32>,
    ) -> Result<(), NetError> {
        let cfg = self.unet.config().clone();
        let (b, w) = (x.nrows(), x.ncols());
        if w % cfg.in_channels != 0 {
            return Err(NetError::Shape {
                what: format!("motion width (a multiple of C_in = {})", cfg.in_channels),
                expected: cfg.in_channels * (w / cfg.in_channels).max(1),
                got: w,
            });
        }
        let len = w / cfg.in_channels;
        cfg.check_len(len)?;
        if s.len() != b {
            return Err(NetError::shape("flow times s", b, s.len()));
        }
        let wo = len * cfg.out_channels;
        if out.nrows() != b || out.ncols() != wo {
            return Err(NetError::shape(
                "output matrix (rows·cols)",
                b * wo,
                out.nrows() * out.ncols(),
            ));
        }
        let (temb, tin, ids) = self.unet.conditioning::<f32>(s, tasks)?;
        // faer matrices are column-major: gather rows into the channels-last buffer
        let mut xin = std::mem::take(&mut self.xin);
        xin.resize(b * w, 0.0);
        for k in 0..w {
            for i in 0..b {
                xin[i * w + k] = x[(i, k)];
            }
        }
        let mut be = FastBackend {
            params: &self.params,
            pool: &mut self.pool,
            cols: &mut self.cols,
            rstd: &mut self.rstd,
        };
        let xv = be.input(xin, b, len, cfg.in_channels)?;
        let y = self.unet.forward(&mut be, xv, temb, tin, ids.as_deref())?;
        for k in 0..wo {
            for i in 0..b {
                out[(i, k)] = y.data[i * wo + k];
            }
        }
        be.pool.put(y);
        // the input buffer went through the pool; keep one buffer for the next call's input
        self.xin = self.pool.take(b * w);
        Ok(())
    }
}
