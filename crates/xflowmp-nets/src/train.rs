//! Training: bridge batches → loss `mean‖v_θ − u‖² + mean‖σ_s s_θ + ε‖²` (plus, with a
//! [`DriftGuide`], the guide term `w · mean‖v_θ − sg(v_θ + Δv)‖²` of [`crate::guide`]) on the
//! dfdx tape → global-norm clipping → Adam → EMA; resumable checkpoints and a CSV loss log.

use std::cell::RefCell;
use std::path::{Path, PathBuf};
use std::rc::Rc;
use std::time::Instant;

use dfdx::prelude::{Cache, Cpu};
use faer::Mat;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use xflowmp_bridge::{Bridge, FieldParam};
use xflowmp_motion::{ChannelScale, MotionLayout, MotionSpace, Normaliser, Task};

use crate::guide::{DriftGuide, GuideSpace, GuideStates, WeightedGuide};
use crate::io::{
    push_net, remove_orphaned_tmp, write_atomic, write_file, Model, NamedTensor, Parsed,
};
use crate::kernels::elementwise::add_into;
use crate::optim::{clip, ema_update, global_norm, Adam, AdamConfig, LrSchedule};
use crate::source::BatchSource;
use crate::tape::{add_channel_map, Scratch, TapeBackend};
use crate::unet::Backend;
use crate::{NetError, Network, UNetConfig};

/// Training hyper-parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    /// Motions per minibatch.
    pub batch_size: usize,
    /// Adam settings.
    pub adam: AdamConfig,
    /// Maximum global gradient norm (≤ 0: no clipping).
    pub grad_clip: f64,
    /// EMA decay of the sampling weights.
    pub ema_decay: f64,
    /// Seed of initialisation and of every random draw of training.
    pub seed: u64,
    /// Write a checkpoint every this many steps (0: only at the end of `train_until`).
    pub checkpoint_every: u64,
    /// Show a progress bar.
    pub progress: bool,
    /// Learning rate over the steps (checkpoints before it existed read as constant).
    #[serde(default)]
    pub lr_schedule: LrSchedule,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            batch_size: 32,
            adam: AdamConfig::default(),
            grad_clip: 1.0,
            ema_decay: 0.999,
            seed: 0,
            checkpoint_every: 1000,
            progress: true,
            lr_schedule: LrSchedule::Constant,
        }
    }
}

/// Steps between flushes of dfdx's buffer cache (see [`Trainer::step`]).
const CACHE_FLUSH_EVERY: u64 = 20;

/// What one step measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepStats {
    /// Step number after the update (1-based).
    pub step: u64,
    /// Total loss.
    pub loss: f64,
    /// `mean‖v_θ − u‖²`.
    pub field_loss: f64,
    /// `mean‖σ_s s_θ + ε‖²` (0 without a score head).
    pub score_loss: f64,
    /// The guide term: `w · mean‖Δv‖²`, or `w · mean‖B⁻¹Δv‖²` in end-point units (0 without a
    /// guide; [`Trainer::with_guide`], [`Trainer::with_guide_space`]).
    pub guide_loss: f64,
    /// Global gradient norm before clipping.
    pub grad_norm: f64,
    /// Training throughput of the step.
    pub samples_per_s: f64,
}

#[derive(Serialize, Deserialize)]
struct TrainState {
    step: u64,
    adam_t: u64,
    cfg: TrainConfig,
    rng_seed: Vec<u8>,
    rng_stream: u64,
    rng_word_pos: String,
}

/// Trains a motion field (and a score network when the bridge has a score head).
pub struct Trainer {
    field: Network<f32>,
    score: Option<Network<f32>>,
    ema_field: Vec<Vec<f32>>,
    ema_score: Option<Vec<Vec<f32>>>,
    adam_field: Adam,
    adam_score: Option<Adam>,
    bridge: Bridge,
    /// Layout of the training states (the grid motions', or a spline space's states).
    layout: MotionLayout,
    /// The space of the states and the layout of the motions they stand for (recorded in the
    /// weights).
    space: MotionSpace,
    motion_layout: MotionLayout,
    normaliser: Option<Normaliser>,
    channel_scale: ChannelScale,
    cfg: TrainConfig,
    rng: ChaCha8Rng,
    step: u64,
    log: Vec<StepStats>,
    dev: Cpu,
    scratch: Rc<RefCell<Scratch<f32>>>,
    /// Guidance distilled into the field's loss (not part of a checkpoint: it holds a world).
    guide: Option<WeightedGuide>,
    /// The rows of the guide term, when not the bridge batch's ([`Trainer::with_guide_states`]),
    /// and how many are drawn a step.
    guide_states: Option<(GuideStates, usize)>,
}

/// A dfdx device that recycles tensor buffers across steps (fewer page faults).
fn cached_device() -> Cpu {
    let dev = Cpu::default();
    dev.enable_cache();
    dev
}

fn rows(m: &Mat<f32>) -> Vec<f32> {
    let (b, w) = (m.nrows(), m.ncols());
    let mut v = vec![0.0; b * w];
    for k in 0..w {
        for i in 0..b {
            v[i * w + k] = m[(i, k)];
        }
    }
    v
}

impl Trainer {
    /// A fresh trainer; networks initialised from `cfg.seed` (score net from `cfg.seed + 1`).
    pub fn new(
        arch: &UNetConfig,
        bridge: Bridge,
        layout: MotionLayout,
        normaliser: Option<Normaliser>,
        cfg: TrainConfig,
    ) -> Result<Self, NetError> {
        bridge
            .validate()
            .map_err(|e| NetError::Bridge(e.to_string()))?;
        if arch.in_channels != layout.channels() || arch.out_channels != layout.channels() {
            return Err(NetError::Config(format!(
                "channels in/out {}/{} do not match the layout's 3d = {}",
                arch.in_channels,
                arch.out_channels,
                layout.channels()
            )));
        }
        if arch.task_dim != 2 * layout.dof {
            return Err(NetError::Config(format!(
                "task_dim {} ≠ 2d = {}",
                arch.task_dim,
                2 * layout.dof
            )));
        }
        arch.check_len(layout.len)?;
        if cfg.batch_size == 0 {
            return Err(NetError::Config("batch_size = 0".into()));
        }
        let field = Network::new(arch, cfg.seed)?;
        let score = if bridge.has_score() {
            Some(Network::new(arch, cfg.seed.wrapping_add(1))?)
        } else {
            None
        };
        Ok(Self {
            dev: cached_device(),
            ema_field: field.params().to_vec(),
            ema_score: score.as_ref().map(|s| s.params().to_vec()),
            adam_field: Adam::new(cfg.adam, field.params()),
            adam_score: score.as_ref().map(|s| Adam::new(cfg.adam, s.params())),
            field,
            score,
            bridge,
            layout,
            space: MotionSpace::Grid,
            motion_layout: layout,
            normaliser,
            channel_scale: ChannelScale::IDENTITY,
            rng: ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x0078_666c_6f77_6d70),
            cfg,
            step: 0,
            log: Vec::new(),
            scratch: Rc::new(RefCell::new(Scratch::default())),
            guide: None,
            guide_states: None,
        })
    }

    /// Records the per-channel scales of the space the training data was put in (saved with
    /// the weights, so the planner can undo them); the trainer itself does not rescale.
    pub fn with_channel_scale(mut self, scale: ChannelScale) -> Self {
        self.channel_scale = scale;
        self
    }

    /// Declares the training states to be those of `space` for motions of `motion_layout`
    /// (recorded in the weights, so the planner decodes them): `space`'s state layout must be
    /// the trainer's. The default is the grid, with the states' layout.
    pub fn with_space(
        mut self,
        space: MotionSpace,
        motion_layout: MotionLayout,
    ) -> Result<Self, NetError> {
        let state = space
            .state_layout(&motion_layout)
            .map_err(|e| NetError::Config(e.to_string()))?;
        if state != self.layout {
            return Err(NetError::Config(format!(
                "the {space:?} states of motions (L = {}, d = {}) have layout (len = {}, d = {}), \
                 the trainer's is (len = {}, d = {})",
                motion_layout.len,
                motion_layout.dof,
                state.len,
                state.dof,
                self.layout.len,
                self.layout.dof
            )));
        }
        self.space = space;
        self.motion_layout = motion_layout;
        Ok(self)
    }

    /// Starts the field network from `field`'s weights instead of the seed's initialisation,
    /// e.g. a reflow student from its teacher's field (the EMA starts there too, and the
    /// optimiser afresh). `field` must have this trainer's architecture. Only before the first
    /// step: a trainer that has stepped keeps its weights.
    pub fn with_field_weights(mut self, field: &Network<f32>) -> Result<Self, NetError> {
        if self.step > 0 {
            return Err(NetError::Config(format!(
                "the field's starting weights can only be set before training (at step {})",
                self.step
            )));
        }
        if field.config() != self.field.config() {
            return Err(NetError::Config(format!(
                "starting weights of another architecture: {:?}, the trainer's {:?}",
                field.config(),
                self.field.config()
            )));
        }
        self.field = Network::from_params(self.field.unet().clone(), field.params().to_vec())?;
        self.ema_field = self.field.params().to_vec();
        self.adam_field = Adam::new(self.cfg.adam, self.field.params());
        Ok(self)
    }

    /// Starts the field and (when the bridge has one) the score network from `model`'s
    /// weights, e.g. to fine-tune a shipped model with a [`DriftGuide`]. `model` must have this
    /// trainer's architecture, bridge, space and channel scales. Only before the first step.
    pub fn with_weights(mut self, model: &Model) -> Result<Self, NetError> {
        if model.bridge != self.bridge
            || model.space != self.space
            || model.channel_scale != self.channel_scale
        {
            return Err(NetError::Config(format!(
                "starting weights of another model: bridge {:?}, space {:?}, channel scales {:?}; \
                 the trainer's {:?}, {:?}, {:?}",
                model.bridge,
                model.space,
                model.channel_scale.scale,
                self.bridge,
                self.space,
                self.channel_scale.scale
            )));
        }
        self = self.with_field_weights(&model.field)?;
        match (&self.score, &model.score) {
            (Some(mine), Some(theirs)) => {
                let net = Network::from_params(mine.unet().clone(), theirs.params().to_vec())?;
                self.ema_score = Some(net.params().to_vec());
                self.adam_score = Some(Adam::new(self.cfg.adam, net.params()));
                self.score = Some(net);
            }
            (None, None) => {}
            _ => {
                return Err(NetError::Config(
                    "starting weights with a score network where the trainer has none, or the \
                     other way round"
                        .into(),
                ))
            }
        }
        Ok(self)
    }

    /// Adds the guide term `w · mean‖v_θ − sg(v_θ + Δv)‖²` ([`crate::guide`]) to the field's
    /// loss from now on, `w = weight ≥ 0`. The guide reads the drift, so the field must output
    /// it (the velocity parameterisation). A checkpoint does not hold the guide: a resumed run
    /// that should go on guided is given it again.
    pub fn with_guide(mut self, guide: Box<dyn DriftGuide>, weight: f64) -> Result<Self, NetError> {
        if !(weight.is_finite() && weight >= 0.0) {
            return Err(NetError::Config(format!(
                "the guide weight must be finite and ≥ 0, got {weight}"
            )));
        }
        if self.bridge.field_param != FieldParam::Velocity {
            return Err(NetError::Config(
                "a drift guide needs a field that outputs the drift (the velocity \
                 parameterisation)"
                    .into(),
            ));
        }
        self.guide = Some(WeightedGuide {
            guide,
            weight,
            space: GuideSpace::Drift,
        });
        Ok(self)
    }

    /// Measures the guide term in `space` ([`GuideSpace`]; the default is the drift's units).
    /// Needs a guide ([`Trainer::with_guide`]).
    pub fn with_guide_space(mut self, space: GuideSpace) -> Result<Self, NetError> {
        match &mut self.guide {
            Some(g) => g.space = space,
            None => {
                return Err(NetError::Config(
                    "a guide space needs a guide (Trainer::with_guide first)".into(),
                ))
            }
        }
        Ok(self)
    }

    /// Applies the guide term at `rows` states a step drawn from `states` (uniformly, with
    /// replacement) instead of at the bridge batch's rows: `𝓛 = 𝓛_bridge + 𝓛_guide` with the
    /// guide term over the drawn states, e.g. the states the planner's own flow passes
    /// through (`xflowmp::Planner::flow_states`), where the sampler needs the field to keep
    /// clear. Needs a guide ([`Trainer::with_guide`]) and states of the trainer's layout.
    pub fn with_guide_states(mut self, states: GuideStates, rows: usize) -> Result<Self, NetError> {
        if self.guide.is_none() {
            return Err(NetError::Config(
                "guide states need a guide (Trainer::with_guide first)".into(),
            ));
        }
        if rows == 0 {
            return Err(NetError::Config("guide states: 0 rows a step".into()));
        }
        if states.layout() != self.layout {
            return Err(NetError::Source(format!(
                "guide states of layout {:?}, the trainer's is {:?}",
                states.layout(),
                self.layout
            )));
        }
        self.guide_states = Some((states, rows));
        Ok(self)
    }

    /// The space of the training states.
    pub fn space(&self) -> MotionSpace {
        self.space
    }

    /// Replaces the learning-rate schedule, e.g. to cool a resumed constant-rate run down.
    pub fn with_lr_schedule(mut self, schedule: LrSchedule) -> Result<Self, NetError> {
        schedule.validate().map_err(NetError::Config)?;
        self.cfg.lr_schedule = schedule;
        Ok(self)
    }

    /// The training settings (from the checkpoint when resumed).
    pub fn config(&self) -> &TrainConfig {
        &self.cfg
    }

    /// The architecture being trained (from the checkpoint when resumed).
    pub fn arch(&self) -> &UNetConfig {
        self.field.config()
    }

    /// The bridge being trained (from the checkpoint when resumed).
    pub fn bridge(&self) -> &Bridge {
        &self.bridge
    }

    /// Steps taken so far.
    pub fn step_count(&self) -> u64 {
        self.step
    }

    /// The loss log, one row per step.
    pub fn log(&self) -> &[StepStats] {
        &self.log
    }

    /// Seconds spent in the logged steps, `Σ batch / samples_per_s` over the log: a resumed
    /// run's earlier legs count too (their rows come back from the checkpoint's loss log, whose
    /// throughput keeps two decimals), checkpoint writes and data loading do not. A process
    /// stopped (SIGSTOP) inside a step counts the stop in that step's time. Rows whose logged
    /// throughput reads 0 (a step over `batch / 0.005` s, rounded away in a resumed log) have no
    /// finite time and are left out.
    pub fn train_time_s(&self) -> f64 {
        let batch = self.cfg.batch_size as f64;
        self.log
            .iter()
            .filter(|s| s.samples_per_s > 0.0)
            .map(|s| batch / s.samples_per_s)
            .sum()
    }

    /// The current (raw) networks as a model.
    pub fn model(&self) -> Model {
        Model {
            field: self.field.clone(),
            score: self.score.clone(),
            bridge: self.bridge,
            layout: self.motion_layout,
            space: self.space,
            normaliser: self.normaliser.clone(),
            channel_scale: self.channel_scale,
            info: Default::default(),
        }
    }

    /// The EMA weights as a model: what sampling should use.
    pub fn ema_model(&self) -> Result<Model, NetError> {
        let field = Network::from_params(self.field.unet().clone(), self.ema_field.clone())?;
        let score = match (&self.score, &self.ema_score) {
            (Some(s), Some(e)) => Some(Network::from_params(s.unet().clone(), e.clone())?),
            _ => None,
        };
        Ok(Model {
            field,
            score,
            bridge: self.bridge,
            layout: self.motion_layout,
            space: self.space,
            normaliser: self.normaliser.clone(),
            channel_scale: self.channel_scale,
            info: Default::default(),
        })
    }

    #[allow(clippy::too_many_arguments)]
    fn grads(
        &self,
        net: &Network<f32>,
        xs: Vec<f32>,
        s: &[f32],
        tasks: &[Task],
        field_target: Option<Vec<f32>>,
        score_target: Option<(Vec<f32>, Vec<f32>)>,
        field_maps: Option<&[[[f64; 3]; 3]]>,
        guide: Option<&WeightedGuide>,
    ) -> Result<(Vec<Vec<f32>>, f64, f64), NetError> {
        let b = s.len();
        let mut be = TapeBackend::new(&self.dev, net.params(), self.scratch.clone());
        let (temb, tin, ids) = net.unet().conditioning::<f32>(s, tasks)?;
        let x = be.input(xs.clone(), b, self.layout.len, self.layout.channels())?;
        let mut out = net.unet().forward(&mut be, x, temb, tin, ids.as_deref())?;
        if let Some(maps) = field_maps {
            out = be.map_channels(out, maps)?;
        }
        let drift = out.clone();
        let (mut loss, fm, sm) = match (field_target, score_target) {
            (Some(u), _) => be.loss(Some((out, u)), None)?,
            (None, Some((sigma, eps))) => be.loss(None, Some((out, sigma, eps)))?,
            // Rows of the guide term alone (guide states): it is added to a zero loss.
            (None, None) if guide.is_some() => (be.input(vec![0.0], 1, 1, 1)?, 0.0, 0.0),
            (None, None) => return Err(NetError::Config("internal: no loss term".into())),
        };
        let mut gm = 0.0;
        if let Some(g) = guide {
            let target = g.targets(&xs, &drift.v, s, tasks)?;
            let (pulled, target) = match g.space {
                GuideSpace::Drift => (drift, target),
                GuideSpace::EndPoint => {
                    // x̂1 = B⁻¹ v − B⁻¹ A x_s: the pull on x̂1 is the pull on B⁻¹ v (the A x_s
                    // part is the same in both), so the drift goes through B⁻¹ on the tape and
                    // the fixed target through the same maps off it.
                    let inverses = self.endpoint_maps(s)?;
                    let w = self.layout.width();
                    let mut mapped = vec![0f32; target.len()];
                    for ((m, t), y) in inverses
                        .iter()
                        .zip(target.chunks_exact(w))
                        .zip(mapped.chunks_exact_mut(w))
                    {
                        add_channel_map(m, false, self.layout.dof, t, y);
                    }
                    (be.map_channels(drift, &inverses)?, mapped)
                }
            };
            let (with_guide, term) = be.pull(loss, pulled, target, g.weight as f32)?;
            loss = with_guide;
            gm = term;
        }
        let value = fm + sm + gm;
        if !value.is_finite() {
            return Err(NetError::NonFinite(format!(
                "training loss at step {}",
                self.step + 1
            )));
        }
        Ok((be.backward(loss)?, fm + sm, gm))
    }

    /// `B(s)⁻¹` of the mean path's map at each row's flow time ([`GuideSpace::EndPoint`]).
    fn endpoint_maps(&self, s: &[f32]) -> Result<Vec<[[f64; 3]; 3]>, NetError> {
        s.iter()
            .map(|&si| {
                self.bridge
                    .path
                    .prediction_map(si as f64, xflowmp_bridge::DATA_PARAM_GAP)
                    .b_inverse()
                    .ok_or_else(|| {
                        NetError::Bridge(format!("the mean path's B is singular at s = {si}"))
                    })
            })
            .collect()
    }

    /// One optimisation step on a minibatch from `source`.
    pub fn step(&mut self, source: &mut dyn BatchSource) -> Result<StepStats, NetError> {
        let t0 = Instant::now();
        if source.layout() != self.layout {
            return Err(NetError::Source(format!(
                "layout {:?} differs from the trainer's {:?}",
                source.layout(),
                self.layout
            )));
        }
        let (x0, x1, tasks) = source.paired_batch(self.cfg.batch_size, &mut self.rng)?;
        if x1.layout() != self.layout {
            return Err(NetError::Source(format!(
                "batch layout {:?} differs from the trainer's {:?}",
                x1.layout(),
                self.layout
            )));
        }
        if tasks.len() != x1.batch() {
            return Err(NetError::shape(
                "tasks from the batch source",
                x1.batch(),
                tasks.len(),
            ));
        }
        let tb = match &x0 {
            Some(x0) => self
                .bridge
                .training_batch_from_pairs(x0, &x1, &mut self.rng),
            None => {
                let ids = crate::source::task_ids(&tasks);
                self.bridge
                    .training_batch_in_tasks(&x1, Some(&ids), &mut self.rng)
            }
        }
        .map_err(|e| NetError::Bridge(e.to_string()))?;
        let tb_tasks: Vec<Task> = tb.data_index.iter().map(|&j| tasks[j].clone()).collect();
        let xs = rows(&tb.x_s);
        // Data parameterisation: v_θ = A x_s + B x̂1, so the loss ‖v_θ − u‖² regresses B x̂1
        // on u − A x_s.
        let mut target = rows(&tb.drift);
        let maps: Option<Vec<[[f64; 3]; 3]>> = match self.bridge.field_param {
            FieldParam::Velocity => None,
            FieldParam::Data { gap } => {
                let w = self.layout.width();
                let mut bs = Vec::with_capacity(tb.s.len());
                for (i, &si) in tb.s.iter().enumerate() {
                    let m = self.bridge.path.prediction_map(si as f64, gap);
                    let span = i * w..(i + 1) * w;
                    let mut ax = vec![0f32; w];
                    let zero = vec![0f32; w];
                    m.apply(&self.layout, &xs[span.clone()], &zero, &mut ax);
                    for (t, a) in target[span].iter_mut().zip(&ax) {
                        *t -= a;
                    }
                    bs.push(m.b);
                }
                Some(bs)
            }
        };
        // The guide term sits on the bridge rows unless it has states of its own.
        let bridge_guide = self.guide.as_ref().filter(|_| self.guide_states.is_none());
        let (mut gf, fm, mut gm) = self.grads(
            &self.field,
            xs.clone(),
            &tb.s,
            &tb_tasks,
            Some(target),
            None,
            maps.as_deref(),
            bridge_guide,
        )?;
        if let Some((states, rows)) = &self.guide_states {
            let (xg, sg, tg) = states.draw(*rows, &mut self.rng);
            let (g, _, term) = self.grads(
                &self.field,
                xg,
                &sg,
                &tg,
                None,
                None,
                None,
                self.guide.as_ref(),
            )?;
            for (a, b) in gf.iter_mut().zip(&g) {
                add_into(a, b);
            }
            gm = term;
        }
        let (mut gs, sm) = match &self.score {
            Some(sn) => {
                let (g, v, _) = self.grads(
                    sn,
                    xs,
                    &tb.s,
                    &tb_tasks,
                    None,
                    Some((tb.sigma.clone(), rows(&tb.eps))),
                    None,
                    None,
                )?;
                (Some(g), v)
            }
            None => (None, 0.0),
        };
        let norm = match &gs {
            Some(g) => global_norm(&[&gf, g]),
            None => global_norm(&[&gf]),
        };
        match &mut gs {
            Some(g) => clip(&mut [&mut gf, g], self.cfg.grad_clip, norm),
            None => clip(&mut [&mut gf], self.cfg.grad_clip, norm),
        };
        let lr_factor = self.cfg.lr_schedule.factor(self.step);
        self.adam_field
            .step_scaled(self.field.params_mut(), &gf, lr_factor);
        ema_update(
            &mut self.ema_field,
            self.field.params(),
            self.cfg.ema_decay,
            self.step,
        );
        if let (Some(sn), Some(a), Some(g), Some(e)) = (
            &mut self.score,
            &mut self.adam_score,
            &gs,
            &mut self.ema_score,
        ) {
            a.step_scaled(sn.params_mut(), g, lr_factor);
            ema_update(e, sn.params(), self.cfg.ema_decay, self.step);
        }
        self.step += 1;
        // dfdx's buffer cache keeps every freed buffer, including those of tensors built from
        // our own Vecs that a later allocation never asks back for, so it grew ≈ 1.5 MB a step
        // per net (a 6000-step XFlowMP run reached 15 GB and was OOM-killed). Emptying it now
        // and then keeps the recycling and bounds the memory.
        if self.step.is_multiple_of(CACHE_FLUSH_EVERY) {
            self.dev
                .try_empty_cache()
                .map_err(|e| NetError::Config(format!("emptying dfdx's cache: {e:?}")))?;
        }
        let dt = t0.elapsed().as_secs_f64();
        let st = StepStats {
            step: self.step,
            loss: fm + sm + gm,
            field_loss: fm,
            score_loss: sm,
            guide_loss: gm,
            grad_norm: norm,
            samples_per_s: self.cfg.batch_size as f64 / dt.max(1e-9),
        };
        self.log.push(st);
        Ok(st)
    }

    /// Trains until `total_steps` steps have been taken (continuing after a resume), writing a
    /// checkpoint to `checkpoint` every `checkpoint_every` steps and at the end, with the loss
    /// log beside it.
    pub fn train_until(
        &mut self,
        source: &mut dyn BatchSource,
        total_steps: u64,
        checkpoint: Option<&Path>,
    ) -> Result<(), NetError> {
        let bar = if self.cfg.progress {
            let b = indicatif::ProgressBar::new(total_steps);
            if let Ok(style) = indicatif::ProgressStyle::with_template(
                "{elapsed_precise} [{bar:30}] {pos}/{len} {msg}",
            ) {
                b.set_style(style);
            }
            b
        } else {
            indicatif::ProgressBar::hidden()
        };
        bar.set_position(self.step);
        while self.step < total_steps {
            let st = self.step(source)?;
            bar.set_position(st.step);
            bar.set_message(format!(
                "loss {:.4} | {:.0} samples/s",
                st.loss, st.samples_per_s
            ));
            if let Some(p) = checkpoint {
                if self.cfg.checkpoint_every > 0 && st.step % self.cfg.checkpoint_every == 0 {
                    self.save_checkpoint(p)?;
                }
            }
        }
        bar.finish();
        if let Some(p) = checkpoint {
            self.save_checkpoint(p)?;
        }
        Ok(())
    }

    /// Path of the CSV loss log beside a checkpoint: `<checkpoint>.loss.csv`.
    pub fn log_path(checkpoint: &Path) -> PathBuf {
        let mut name = checkpoint
            .file_name()
            .map(|n| n.to_os_string())
            .unwrap_or_default();
        name.push(".loss.csv");
        checkpoint.with_file_name(name)
    }

    /// Writes a checkpoint (atomically): the EMA weights under `field.`/`score.` (so the file
    /// loads as a [`Model`]), the raw weights under `raw.`, the Adam moments under
    /// `adam.m.`/`adam.v.`, and the step, Adam step, training config and RNG state in the
    /// metadata key `xflowmp.train`; plus the CSV loss log beside it.
    ///
    /// The pair is committed log first: the log (every row up to this step) is renamed into
    /// place, then the checkpoint. A kill between the two leaves the previous checkpoint with a
    /// log that holds all of its rows (and more, which [`Trainer::resume`] drops), so a kill
    /// at any point leaves a consistent pair. Temporary files that a killed process left
    /// beside either file are removed.
    pub fn save_checkpoint(&self, path: &Path) -> Result<(), NetError> {
        let log_path = Self::log_path(path);
        remove_orphaned_tmp(path);
        remove_orphaned_tmp(&log_path);
        let mut csv =
            String::from("step,loss,field_loss,score_loss,grad_norm,samples_per_s,guide_loss\n");
        for s in &self.log {
            csv.push_str(&format!(
                "{},{:.8e},{:.8e},{:.8e},{:.6e},{:.2},{:.8e}\n",
                s.step,
                s.loss,
                s.field_loss,
                s.score_loss,
                s.grad_norm,
                s.samples_per_s,
                s.guide_loss
            ));
        }
        write_atomic(&log_path, csv.as_bytes())?;
        let ema = self.ema_model()?;
        let mut meta = ema.metadata()?;
        let state = TrainState {
            step: self.step,
            adam_t: self.adam_field.t,
            cfg: self.cfg.clone(),
            rng_seed: self.rng.get_seed().to_vec(),
            rng_stream: self.rng.get_stream(),
            rng_word_pos: self.rng.get_word_pos().to_string(),
        };
        meta.insert(
            "xflowmp.train".into(),
            serde_json::to_string(&state).map_err(|e| NetError::Metadata {
                field: "xflowmp.train".into(),
                problem: e.to_string(),
            })?,
        );
        let unet = self.field.unet();
        let mut t: Vec<NamedTensor<'_>> = Vec::new();
        push_net(&mut t, "field.", unet, &self.ema_field);
        push_net(&mut t, "raw.field.", unet, self.field.params());
        push_net(&mut t, "adam.m.field.", unet, &self.adam_field.m);
        push_net(&mut t, "adam.v.field.", unet, &self.adam_field.v);
        if let (Some(s), Some(e), Some(a)) = (&self.score, &self.ema_score, &self.adam_score) {
            push_net(&mut t, "score.", unet, e);
            push_net(&mut t, "raw.score.", unet, s.params());
            push_net(&mut t, "adam.m.score.", unet, &a.m);
            push_net(&mut t, "adam.v.score.", unet, &a.v);
        }
        write_file(path, &t, meta)
    }

    /// Resumes from a checkpoint written by [`Trainer::save_checkpoint`]: weights, EMA, Adam
    /// moments, step and RNG state; continuing gives the same result as never stopping.
    ///
    /// A missing checkpoint is [`NetError::NoCheckpoint`] (a run killed before its first
    /// checkpoint has none).
    pub fn resume(path: &Path) -> Result<Self, NetError> {
        if !path.exists() {
            return Err(NetError::NoCheckpoint {
                path: path.display().to_string(),
            });
        }
        remove_orphaned_tmp(path);
        remove_orphaned_tmp(&Self::log_path(path));
        let bytes = std::fs::read(path).map_err(|e| NetError::io(path, e))?;
        let file = Parsed::new(path, &bytes)?;
        let ema = file.model()?;
        let state_layout = ema.state_layout()?;
        let state: TrainState = file.meta_json("xflowmp.train")?;
        let unet = ema.field.unet().clone();
        let bad_state = |p: &str| NetError::Metadata {
            field: "xflowmp.train".into(),
            problem: p.into(),
        };
        let seed: [u8; 32] = state
            .rng_seed
            .as_slice()
            .try_into()
            .map_err(|_| bad_state("rng_seed is not 32 bytes"))?;
        let word_pos: u128 = state
            .rng_word_pos
            .parse()
            .map_err(|_| bad_state("rng_word_pos is not an integer"))?;
        let mut rng = ChaCha8Rng::from_seed(seed);
        rng.set_stream(state.rng_stream);
        rng.set_word_pos(word_pos);
        let field = Network::from_params(unet.clone(), file.net_params("raw.field.", &unet)?)?;
        let adam_field = Adam {
            cfg: state.cfg.adam,
            t: state.adam_t,
            m: file.net_params("adam.m.field.", &unet)?,
            v: file.net_params("adam.v.field.", &unet)?,
        };
        let (score, adam_score, ema_score) = if ema.bridge.has_score() {
            (
                Some(Network::from_params(
                    unet.clone(),
                    file.net_params("raw.score.", &unet)?,
                )?),
                Some(Adam {
                    cfg: state.cfg.adam,
                    t: state.adam_t,
                    m: file.net_params("adam.m.score.", &unet)?,
                    v: file.net_params("adam.v.score.", &unet)?,
                }),
                ema.score.map(|s| s.params().to_vec()),
            )
        } else {
            (None, None, None)
        };
        let log = read_log(&Self::log_path(path), state.step);
        Ok(Self {
            ema_field: ema.field.params().to_vec(),
            ema_score,
            adam_field,
            adam_score,
            field,
            score,
            bridge: ema.bridge,
            layout: state_layout,
            space: ema.space,
            motion_layout: ema.layout,
            normaliser: ema.normaliser,
            channel_scale: ema.channel_scale,
            cfg: state.cfg,
            rng,
            step: state.step,
            log,
            dev: cached_device(),
            scratch: Rc::new(RefCell::new(Scratch::default())),
            guide: None,
            guide_states: None,
        })
    }
}

/// Rows of an existing loss log up to `step` (a missing or unreadable log starts empty; logs
/// written before the guide term have six columns and read a guide loss of 0).
fn read_log(path: &Path, step: u64) -> Vec<StepStats> {
    let Ok(text) = std::fs::read_to_string(path) else {
        return Vec::new();
    };
    text.lines()
        .skip(1)
        .filter_map(|line| {
            let f: Vec<&str> = line.split(',').collect();
            if f.len() != 6 && f.len() != 7 {
                return None;
            }
            Some(StepStats {
                step: f[0].parse().ok()?,
                loss: f[1].parse().ok()?,
                field_loss: f[2].parse().ok()?,
                score_loss: f[3].parse().ok()?,
                grad_norm: f[4].parse().ok()?,
                samples_per_s: f[5].parse().ok()?,
                guide_loss: match f.get(6) {
                    Some(g) => g.parse().ok()?,
                    None => 0.0,
                },
            })
        })
        .filter(|s| s.step <= step)
        .collect()
}
