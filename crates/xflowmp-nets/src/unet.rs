//! The temporal U-Net: its layer graph, parameter list, and one forward pass written once for
//! every [`Backend`] (the dfdx tape for training, the tape-free fast path for sampling).
//!
//! Conditioning: `e_s = MLP_t(sinusoidal(s))`, `e_𝒯 = MLP_𝒯([q_start, q_goal]) (+ T[class])`,
//! `c = silu(e_s + e_𝒯)`; every residual block computes FiLM `(a, h) = W_b c + b_b` and
//! modulates its first group norm: `z = GN(x)(1 + a) + h`.
//!
//! Residual block (`C_in → C_out`): `y = act(GN₂(conv₂(act(FiLM(GN₁(conv₁ x)))))) + R x`, with
//! kernel-`K` convolutions and `R` a pointwise convolution when `C_in ≠ C_out` (identity
//! otherwise).

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::kernels::conv::ConvGeom;
use crate::{Activation, NetError, Real, UNetConfig};
use xflowmp_motion::Task;

/// Index of a parameter tensor in a [`UNet`]'s parameter list.
pub type ParamId = usize;

/// How a parameter is initialised.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Init {
    /// `U(−b, b)` with `b = 1/√fan_in` (PyTorch's default for convolutions and linear layers).
    Uniform(f64),
    /// All ones (group-norm scale).
    Ones,
    /// All zeros (group-norm shift).
    Zeros,
    /// `N(0, σ²)` (embedding table).
    Normal(f64),
}

/// Name, shape and initialisation of one parameter tensor.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamSpec {
    /// Hierarchical name, e.g. `down.1.block.0.conv1.weight`.
    pub name: String,
    /// Shape (row-major). Convolution weights are `(K·C_in, C_out)`, linear weights `(I, O)`.
    pub shape: Vec<usize>,
    /// Initialisation.
    pub init: Init,
}

impl ParamSpec {
    /// Number of elements.
    pub fn numel(&self) -> usize {
        self.shape.iter().product()
    }
}

/// A convolution layer.
#[derive(Debug, Clone)]
pub(crate) struct Conv {
    pub w: ParamId,
    pub b: ParamId,
    pub g: ConvGeom,
}

/// A fused group norm (+ FiLM) + activation.
#[derive(Debug, Clone)]
pub(crate) struct Norm {
    pub gamma: ParamId,
    pub beta: ParamId,
    pub c: usize,
}

/// An affine layer.
#[derive(Debug, Clone)]
pub(crate) struct Lin {
    pub w: ParamId,
    pub b: ParamId,
    pub i: usize,
    pub o: usize,
}

/// A FiLM-modulated residual block.
#[derive(Debug, Clone)]
pub(crate) struct ResBlock {
    pub conv1: Conv,
    pub norm1: Norm,
    pub film: Lin,
    pub conv2: Conv,
    pub norm2: Norm,
    pub skip: Option<Conv>,
}

#[derive(Debug, Clone)]
pub(crate) struct Level {
    pub blocks: Vec<ResBlock>,
    pub down: Option<Conv>,
}

/// The operations a forward pass needs; implemented by the dfdx tape and by the fast path.
///
/// Values are `(B, L, C)` activations (`L = 1` for vectors).
pub(crate) trait Backend<E: Real> {
    /// An activation.
    type V: Clone;
    fn input(&mut self, data: Vec<E>, b: usize, l: usize, c: usize) -> Result<Self::V, NetError>;
    fn conv(&mut self, x: Self::V, c: &Conv) -> Result<Self::V, NetError>;
    fn norm(
        &mut self,
        x: Self::V,
        n: &Norm,
        film: Option<Self::V>,
        groups: usize,
        act: Activation,
    ) -> Result<Self::V, NetError>;
    fn linear(&mut self, x: Self::V, l: &Lin) -> Result<Self::V, NetError>;
    fn act(&mut self, x: Self::V, a: Activation) -> Result<Self::V, NetError>;
    fn add(&mut self, a: Self::V, b: Self::V) -> Result<Self::V, NetError>;
    fn concat(&mut self, a: Self::V, b: Self::V) -> Result<Self::V, NetError>;
    /// Nearest-neighbour up-sampling to length `len ∈ {2l − 1, 2l}` (the skip's length).
    fn upsample(&mut self, x: Self::V, len: usize) -> Result<Self::V, NetError>;
    /// The horizon length `L` of an activation.
    fn len_of(x: &Self::V) -> usize;
    fn gather(&mut self, table: ParamId, e: usize, ids: &[usize]) -> Result<Self::V, NetError>;
}

/// `Ok` when `len` is a length that a stride-2 halving maps to `l` (`⌈len/2⌉ = l`).
pub(crate) fn check_upsample_len(l: usize, len: usize) -> Result<(), NetError> {
    if len == 2 * l || len + 1 == 2 * l {
        Ok(())
    } else {
        Err(NetError::shape("up-sampled length", 2 * l, len))
    }
}

/// The layer graph of a temporal U-Net built from a [`UNetConfig`].
#[derive(Debug, Clone)]
pub struct UNet {
    cfg: UNetConfig,
    specs: Vec<ParamSpec>,
    time1: Lin,
    time2: Lin,
    task1: Lin,
    task2: Lin,
    class_table: Option<ParamId>,
    levels: Vec<Level>,
    ups: Vec<Vec<ResBlock>>,
    final_conv: Conv,
    final_norm: Norm,
    out_conv: Conv,
}

struct Builder {
    specs: Vec<ParamSpec>,
}

impl Builder {
    fn push(&mut self, name: String, shape: Vec<usize>, init: Init) -> ParamId {
        self.specs.push(ParamSpec { name, shape, init });
        self.specs.len() - 1
    }
    fn conv(&mut self, name: &str, cin: usize, cout: usize, k: usize, stride: usize) -> Conv {
        let bound = 1.0 / ((k * cin) as f64).sqrt();
        let w = self.push(
            format!("{name}.weight"),
            vec![k * cin, cout],
            Init::Uniform(bound),
        );
        let b = self.push(format!("{name}.bias"), vec![cout], Init::Uniform(bound));
        Conv {
            w,
            b,
            g: ConvGeom {
                cin,
                cout,
                k,
                stride,
                pad: (k - 1) / 2,
            },
        }
    }
    fn lin(&mut self, name: &str, i: usize, o: usize) -> Lin {
        let bound = 1.0 / (i as f64).sqrt();
        let w = self.push(format!("{name}.weight"), vec![i, o], Init::Uniform(bound));
        let b = self.push(format!("{name}.bias"), vec![o], Init::Uniform(bound));
        Lin { w, b, i, o }
    }
    fn norm(&mut self, name: &str, c: usize) -> Norm {
        let gamma = self.push(format!("{name}.gamma"), vec![c], Init::Ones);
        let beta = self.push(format!("{name}.beta"), vec![c], Init::Zeros);
        Norm { gamma, beta, c }
    }
    fn block(&mut self, name: &str, cin: usize, cout: usize, cfg: &UNetConfig) -> ResBlock {
        ResBlock {
            conv1: self.conv(&format!("{name}.conv1"), cin, cout, cfg.kernel, 1),
            norm1: self.norm(&format!("{name}.norm1"), cout),
            film: self.lin(&format!("{name}.film"), cfg.emb_dim, 2 * cout),
            conv2: self.conv(&format!("{name}.conv2"), cout, cout, cfg.kernel, 1),
            norm2: self.norm(&format!("{name}.norm2"), cout),
            skip: (cin != cout).then(|| self.conv(&format!("{name}.skip"), cin, cout, 1, 1)),
        }
    }
}

impl UNet {
    /// Builds the layer graph (no weights: see [`UNet::init_params`]).
    pub fn new(cfg: &UNetConfig) -> Result<Self, NetError> {
        cfg.validate()?;
        let mut bd = Builder { specs: Vec::new() };
        let e = cfg.emb_dim;
        let time1 = bd.lin("time.mlp1", e, e);
        let time2 = bd.lin("time.mlp2", e, e);
        let task1 = bd.lin("task.mlp1", cfg.task_dim, e);
        let class_table = (cfg.num_classes > 0).then(|| {
            bd.push(
                "task.class_table".into(),
                vec![cfg.num_classes, e],
                Init::Normal(1.0),
            )
        });
        let task2 = bd.lin("task.mlp2", e, e);
        let widths = cfg.widths();
        let n = widths.len();
        let mut levels = Vec::new();
        let mut cprev = cfg.in_channels;
        for (i, &w) in widths.iter().enumerate() {
            let mut blocks = Vec::new();
            for j in 0..cfg.blocks_per_level {
                blocks.push(bd.block(&format!("down.{i}.block.{j}"), cprev, w, cfg));
                cprev = w;
            }
            let down = (i + 1 < n).then(|| bd.conv(&format!("down.{i}.downsample"), w, w, 3, 2));
            levels.push(Level { blocks, down });
        }
        let mut ups = Vec::new();
        for i in (0..n.saturating_sub(1)).rev() {
            let mut blocks = Vec::new();
            let mut cin = widths[i + 1] + widths[i];
            for j in 0..cfg.blocks_per_level {
                blocks.push(bd.block(&format!("up.{i}.block.{j}"), cin, widths[i], cfg));
                cin = widths[i];
            }
            ups.push(blocks);
        }
        let w0 = widths[0];
        let final_conv = bd.conv("final.conv", w0, w0, cfg.kernel, 1);
        let final_norm = bd.norm("final.norm", w0);
        let out_conv = bd.conv("final.out", w0, cfg.out_channels, 1, 1);
        Ok(Self {
            cfg: cfg.clone(),
            specs: bd.specs,
            time1,
            time2,
            task1,
            task2,
            class_table,
            levels,
            ups,
            final_conv,
            final_norm,
            out_conv,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &UNetConfig {
        &self.cfg
    }

    /// The parameter list, in a fixed order.
    pub fn specs(&self) -> &[ParamSpec] {
        &self.specs
    }

    /// Total number of parameters.
    pub fn num_params(&self) -> usize {
        self.specs.iter().map(ParamSpec::numel).sum()
    }

    /// Fresh parameters drawn from each tensor's [`Init`].
    pub fn init_params<E: Real, R: Rng>(&self, rng: &mut R) -> Vec<Vec<E>> {
        self.specs
            .iter()
            .map(|s| {
                (0..s.numel())
                    .map(|_| match s.init {
                        Init::Uniform(b) => E::of(rng.gen_range(-b..b)),
                        Init::Ones => E::ONE,
                        Init::Zeros => E::ZERO,
                        Init::Normal(sd) => {
                            let z: f64 = StandardNormal.sample(rng);
                            E::of(sd * z)
                        }
                    })
                    .collect()
            })
            .collect()
    }

    /// Multiply-adds of the convolutions and linear layers of one forward pass on `b` motions of
    /// length `len` (the dense-FLOP count is twice this).
    pub fn macs(&self, b: usize, len: usize) -> usize {
        let mut total = 0;
        let lin = |l: &Lin| b * l.i * l.o;
        total += lin(&self.time1) + lin(&self.time2) + lin(&self.task1) + lin(&self.task2);
        let block = |r: &ResBlock, l: usize| {
            r.conv1.g.macs(b, l)
                + r.conv2.g.macs(b, l)
                + r.skip.as_ref().map_or(0, |s| s.g.macs(b, l))
                + lin(&r.film)
        };
        let mut l = len;
        let mut skip_lens = Vec::new();
        for lv in &self.levels {
            for r in &lv.blocks {
                total += block(r, l);
            }
            if let Some(d) = &lv.down {
                total += d.g.macs(b, l);
                skip_lens.push(l);
                l = d.g.out_len(l); // ⌈l/2⌉
            }
        }
        for blocks in &self.ups {
            l = skip_lens.pop().unwrap_or(l);
            for r in blocks {
                total += block(r, l);
            }
        }
        total + self.final_conv.g.macs(b, len) + self.out_conv.g.macs(b, len)
    }

    /// Conditioning inputs of a batch: the sinusoidal embedding of `s` (`B × emb_dim`), the task
    /// vectors `[q_start, q_goal]` (`B × task_dim`) and the class ids (when the net has a table).
    #[allow(clippy::type_complexity)]
    pub(crate) fn conditioning<E: Real>(
        &self,
        s: &[f32],
        tasks: &[Task],
    ) -> Result<(Vec<E>, Vec<E>, Option<Vec<usize>>), NetError> {
        let b = s.len();
        if tasks.len() != b {
            return Err(NetError::shape("tasks (one per sample)", b, tasks.len()));
        }
        if let Some(v) = s.iter().find(|v| !v.is_finite()) {
            return Err(NetError::NonFinite(format!("flow time s = {v}")));
        }
        let e = self.cfg.emb_dim;
        let mut temb = vec![E::ZERO; b * e];
        crate::kernels::elementwise::sinusoidal(s, e, &mut temb);
        let td = self.cfg.task_dim;
        let mut tin = Vec::with_capacity(b * td);
        let mut ids = Vec::with_capacity(b);
        for t in tasks {
            if t.start.len() + t.goal.len() != td {
                return Err(NetError::shape(
                    "task [start, goal] length",
                    td,
                    t.start.len() + t.goal.len(),
                ));
            }
            tin.extend(t.start.iter().chain(&t.goal).map(|&v| E::of(v as f64)));
            if self.cfg.num_classes > 0 {
                match t.class_id {
                    Some(id) if id < self.cfg.num_classes => ids.push(id),
                    Some(id) => {
                        return Err(NetError::ClassId {
                            id,
                            classes: self.cfg.num_classes,
                        })
                    }
                    None => {
                        return Err(NetError::Task(
                            "the network has a class table but a task has no class id".into(),
                        ))
                    }
                }
            }
        }
        if tin.iter().any(|v| !v.f64().is_finite()) {
            return Err(NetError::NonFinite("task start/goal".into()));
        }
        Ok((temb, tin, (self.cfg.num_classes > 0).then_some(ids)))
    }

    /// One forward pass `x (B, L, C_in) ↦ (B, L, C_out)` on backend `be`.
    pub(crate) fn forward<E: Real, B: Backend<E>>(
        &self,
        be: &mut B,
        x: B::V,
        temb: Vec<E>,
        task_in: Vec<E>,
        ids: Option<&[usize]>,
    ) -> Result<B::V, NetError> {
        let cfg = &self.cfg;
        let b = temb.len() / cfg.emb_dim;
        let act = cfg.activation;
        // conditioning vector c = silu(MLP_t(emb(s)) + MLP_𝒯(task))
        let t = be.input(temb, b, 1, cfg.emb_dim)?;
        let t = be.linear(t, &self.time1)?;
        let t = be.act(t, Activation::Silu)?;
        let t = be.linear(t, &self.time2)?;
        let k = be.input(task_in, b, 1, cfg.task_dim)?;
        let mut k = be.linear(k, &self.task1)?;
        if let (Some(table), Some(ids)) = (self.class_table, ids) {
            let g = be.gather(table, cfg.emb_dim, ids)?;
            k = be.add(k, g)?;
        }
        let k = be.act(k, Activation::Silu)?;
        let k = be.linear(k, &self.task2)?;
        let c = be.add(t, k)?;
        let c = be.act(c, Activation::Silu)?;

        let mut h = x;
        let mut skips = Vec::new();
        for lv in &self.levels {
            for r in &lv.blocks {
                h = self.block(be, h, &c, r, act)?;
            }
            if let Some(d) = &lv.down {
                skips.push(h.clone());
                h = be.conv(h, d)?;
            }
        }
        for blocks in &self.ups {
            let skip = skips
                .pop()
                .ok_or_else(|| NetError::Config("internal: skip stack empty".into()))?;
            h = be.upsample(h, B::len_of(&skip))?;
            h = be.concat(h, skip)?;
            for r in blocks {
                h = self.block(be, h, &c, r, act)?;
            }
        }
        let h = be.conv(h, &self.final_conv)?;
        let h = be.norm(h, &self.final_norm, None, cfg.groups, act)?;
        be.conv(h, &self.out_conv)
    }

    fn block<E: Real, B: Backend<E>>(
        &self,
        be: &mut B,
        x: B::V,
        c: &B::V,
        r: &ResBlock,
        act: Activation,
    ) -> Result<B::V, NetError> {
        let film = be.linear(c.clone(), &r.film)?;
        let res = match &r.skip {
            Some(s) => be.conv(x.clone(), s)?,
            None => x.clone(),
        };
        let h = be.conv(x, &r.conv1)?;
        let h = be.norm(h, &r.norm1, Some(film), self.cfg.groups, act)?;
        let h = be.conv(h, &r.conv2)?;
        let h = be.norm(h, &r.norm2, None, self.cfg.groups, act)?;
        be.add(h, res)
    }
}
