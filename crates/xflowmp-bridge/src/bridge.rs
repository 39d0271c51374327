//! The bridge: coupling + mean path + noise schedule (+ score head), and the targets it trains.

use faer::Mat;
use rand::Rng;
use rand_distr::StandardNormal;
use xflowmp_motion::{Channel, MotionBatch, MotionLayout};

use crate::method::{preset_parts, preset_scope, xflowmp_parts};
use crate::{
    BridgeError, Coupling, CouplingScope, FieldParam, MeanPath, Method, NoiseSchedule, Real,
};

/// How far flow time is kept from 0 and 1 where a term divides by `s(1−s)` (design §3).
pub const S_CLAMP: f64 = 1e-5;

/// A bridge between noise (`s = 0`) and data (`s = 1`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Bridge {
    /// Pairing of noise and data within a minibatch.
    pub coupling: Coupling,
    /// Mean path `μ_s`.
    pub path: MeanPath,
    /// Noise scale `σ_s`.
    pub noise: NoiseSchedule,
    /// Whether a score network `s_θ ≈ ∇log p_s` is trained beside the motion field.
    pub score_head: bool,
    /// What the field network outputs (the drift, or `x̂1` mapped to the drift); files written
    /// before this field existed read as [`FieldParam::Velocity`].
    #[serde(default)]
    pub field_param: FieldParam,
    /// Which rows the coupling may pair: the whole minibatch, or only rows of one task (see
    /// [`CouplingScope`]); files written before this field existed read as `Batch`.
    #[serde(default)]
    pub coupling_scope: CouplingScope,
}

/// What [`Bridge::sample_at`] returns for one motion at one flow time.
#[derive(Debug, Clone, PartialEq)]
pub struct BridgeSample<T> {
    /// `x_s = μ_s + σ_s ε`.
    pub x_s: Vec<T>,
    /// Drift target `u = μ̇_s + σ̇_s ε`.
    pub drift: Vec<T>,
    /// Score target `−ε/σ_s` (only where the method has a score head and `σ_s > 0`).
    pub score: Option<Vec<T>>,
    /// `σ_s`.
    pub sigma: f64,
    /// Score-loss weight `λ(s) = σ_s²` (0 without a score head).
    pub lambda: f64,
}

/// One minibatch of training inputs and targets, produced by [`Bridge::training_batch`].
///
/// The score loss `λ(s) ‖s_θ − (−ε/σ_s)‖²` equals `‖σ_s s_θ + ε‖²`, the stable form a trainer
/// should compute from `sigma` and `eps`.
#[derive(Debug, Clone)]
pub struct TrainingBatch {
    /// Sample `i` pairs with data row `data_index[i]`: that row's task conditions it.
    pub data_index: Vec<usize>,
    /// Flow time per sample, in `[S_CLAMP, 1 − S_CLAMP]`.
    pub s: Vec<f32>,
    /// Network input `x_s`, `B × L·3d`.
    pub x_s: Mat<f32>,
    /// Drift target `u`, `B × L·3d`.
    pub drift: Mat<f32>,
    /// The noise `ε`, `B × L·3d`.
    pub eps: Mat<f32>,
    /// `σ_s` per sample.
    pub sigma: Vec<f32>,
    /// `λ(s) = σ_s²` per sample (0 where there is no score head).
    pub lambda: Vec<f32>,
}

fn check_s(s: f64) -> Result<(), BridgeError> {
    if !(0.0..=1.0).contains(&s) {
        return Err(BridgeError::FlowTimeOutOfRange(s));
    }
    Ok(())
}

fn check_finite<T: Real>(what: &'static str, v: &[T]) -> Result<(), BridgeError> {
    if v.iter().any(|x| !x.to_f64().is_finite()) {
        return Err(BridgeError::NonFinite(what));
    }
    Ok(())
}

impl Bridge {
    /// The design §3 preset of a method. The baselines couple batch-wide, as published;
    /// XFlowMP couples within each task (see [`CouplingScope`] for why).
    pub fn preset(method: Method) -> Self {
        let (coupling, path, noise, score_head) = preset_parts(method);
        Self {
            coupling,
            path,
            noise,
            score_head,
            field_param: FieldParam::Velocity,
            coupling_scope: preset_scope(method),
        }
    }

    /// The same bridge with the field network read as `param`.
    pub fn with_field_param(mut self, param: FieldParam) -> Result<Self, BridgeError> {
        param.validate()?;
        self.field_param = param;
        Ok(self)
    }

    /// The same bridge with the coupling restricted to `scope`.
    pub fn with_coupling_scope(mut self, scope: CouplingScope) -> Self {
        self.coupling_scope = scope;
        self
    }

    /// XFlowMP with diffusion `σ` and interpolant order `k`: Sinkhorn with reg `2σ²` within
    /// each task, `σ_s = σ √(s(1−s))`, score head.
    pub fn xflowmp(sigma: f64, order: u8) -> Result<Self, BridgeError> {
        let (coupling, path, noise, score_head) = xflowmp_parts(sigma, order);
        let b = Self {
            coupling,
            path,
            noise,
            score_head,
            field_param: FieldParam::Velocity,
            coupling_scope: preset_scope(Method::XFlowMp),
        };
        b.validate()?;
        Ok(b)
    }

    /// Checks every part's parameters, and that a score head has noise to learn from.
    pub fn validate(&self) -> Result<(), BridgeError> {
        self.coupling.validate()?;
        self.path.validate()?;
        self.noise.validate()?;
        self.field_param.validate()?;
        if self.score_head && !self.noise.is_stochastic() {
            return Err(BridgeError::InvalidParameter {
                name: "σ",
                value: 0.0,
                why: "a score head needs σ > 0",
            });
        }
        Ok(())
    }

    /// Whether this bridge trains a score network.
    pub fn has_score(&self) -> bool {
        self.score_head
    }

    /// The lowest score loss `E‖σ_s s_θ + ε‖²` (per coordinate, as the trainer averages it)
    /// that any score network can reach at flow time `s` when the task fixes the data `x1` and
    /// the noise `x0 ~ N(0, I)` is independent of it. `None` without a score head or at
    /// `σ_s = 0`.
    ///
    /// At one sample and coordinate, with `x1` known, `x_s − b(s)x1 = M z + σ_s ε` where
    /// `z ~ N(0, I₃)` are x0's position, velocity and acceleration channels and `M` holds the
    /// path's noise weights (row q: `a, e, f` of [`crate::PathCoefficients`]; rows q̇, q̈: their `a`).
    /// The best score is `σ_s s* = −E[ε | x_s] = −σ_s C⁻¹(x_s − b x1)` with
    /// `C = MMᵀ + σ_s² I`, and the loss it leaves is
    ///
    /// `floor(s) = 1 − σ_s² tr(C⁻¹) / 3`.
    ///
    /// When `σ_s` is small against the noise still in `x_s`, `ε` is almost unidentifiable and
    /// the floor is near 1: a score loss near 1 is then what a perfect network reaches, not a
    /// failure to learn. Uncertainty in `x1` (several experts per task) only raises the floor.
    pub fn score_loss_floor(&self, s: f64) -> Option<f64> {
        let sigma = self.noise.sigma(s);
        if !self.score_head || sigma <= 0.0 || !(0.0..=1.0).contains(&s) {
            return None;
        }
        let m = self.noise_weights(s, false);
        let inv = inverse3(&covariance(&m, &m, sigma * sigma))?;
        let trace_inv = inv[0][0] + inv[1][1] + inv[2][2];
        Some(1.0 - sigma * sigma * trace_inv / 3.0)
    }

    /// The lowest field loss `E‖v_θ − u‖²` (per coordinate, as the trainer averages it) that
    /// any field network can reach at flow time `s ∈ (0, 1)` when the task fixes the data `x1`
    /// (one expert per task, as on LASA) and the noise `x0 ~ N(0, I)` is independent of it.
    /// `None` outside `(0, 1)`.
    ///
    /// At one sample and coordinate `x_s − b(s)x1 = M z + σ_s ε` and `u − ḃ(s)x1 = Ṁ z + σ̇_s ε`,
    /// with `z ~ N(0, I₃)` x0's three channels and `M`, `Ṁ` the path's noise weights and their
    /// s-derivatives (as in [`Bridge::score_loss_floor`]). The best field is `E[u | x_s]`, linear
    /// for Gaussians, and the loss it leaves is the conditional variance
    ///
    /// `floor(s) = tr(Σ_uu − Σ_ux Σ_xx⁻¹ Σ_xu) / 3`,  `Σ_xx = MMᵀ + σ_s² I`,
    /// `Σ_ux = ṀMᵀ + σ̇_s σ_s I`,  `Σ_uu = ṀṀᵀ + σ̇_s² I`.
    ///
    /// Without bridge noise (FM, OT-CFM and SI at σ = 0) `x_s` determines `z`, so the floor is 0:
    /// a known `x1` leaves nothing unpredictable. XFlowMP's `σ̇_s ε` is not: for k = 1 the
    /// floor is `σ² / (4s(1 − s + σ² s))`, which grows as `1/s` near `s = 0`, where `σ̇_s`
    /// diverges and `ε` hides under `x0`. Several experts per task only raise the floor.
    pub fn field_loss_floor(&self, s: f64) -> Option<f64> {
        if !(s > 0.0 && s < 1.0) {
            return None;
        }
        let (sigma, sigma_dot) = (self.noise.sigma(s), self.noise.sigma_dot(s));
        let (m, m_dot) = (self.noise_weights(s, false), self.noise_weights(s, true));
        let xx = covariance(&m, &m, sigma * sigma);
        let ux = covariance(&m_dot, &m, sigma_dot * sigma);
        let uu = covariance(&m_dot, &m_dot, sigma_dot * sigma_dot);
        // tr(Σ_ux Σ_xx⁻¹ Σ_xu) = Σ_i r_iᵀ Σ_xx⁻¹ r_i over the rows r_i of Σ_ux.
        let xx_inv = inverse3(&xx)?;
        let explained: f64 = ux
            .iter()
            .map(|r| {
                (0..3)
                    .flat_map(|j| (0..3).map(move |k| (j, k)))
                    .map(|(j, k)| r[j] * xx_inv[j][k] * r[k])
                    .sum::<f64>()
            })
            .sum();
        let total: f64 = (0..3).map(|i| uu[i][i]).sum();
        Some(((total - explained) / 3.0).max(0.0))
    }

    /// The Bayes-optimal end point `E[x1 | x_s]` when `x1` is drawn uniformly from a finite
    /// set of `candidates` (a task's experts) and `x0 ~ N(0, I)` independently of it, written
    /// into `out`.
    ///
    /// At one sample and coordinate the three channels are `x_s = M x0 + diag(b) x1 + σ_s ε`
    /// (`M` the path's weights of x0's channels, `b` its weight of x1 per channel), so
    /// `x_s | x1 ~ N(diag(b) x1, Σ)` with `Σ = M Mᵀ + σ_s² I`, the same 3 × 3 block at every
    /// sample. The posterior weights are `w_m ∝ exp(−½ Σ_{l,j} r_mᵀ Σ⁻¹ r_m)`,
    /// `r_m = x_s − diag(b) x1^m`, and `E[x1 | x_s] = Σ_m w_m x1^m` (log-sum-exp in f64). A
    /// trained field's implied end point cannot beat this on average: it is the floor of the
    /// denoising error. `s` must lie in `[0, 1)`: at `s = 1` the state is the end point.
    pub fn posterior_mean<T: Real>(
        &self,
        layout: &MotionLayout,
        s: f64,
        x_s: &[T],
        candidates: &[&[T]],
        out: &mut [T],
    ) -> Result<(), BridgeError> {
        check_s(s)?;
        let singular = BridgeError::InvalidParameter {
            name: "s",
            value: s,
            why: "the posterior mean needs x_s to carry noise (s < 1)",
        };
        if s >= 1.0 {
            return Err(singular);
        }
        if candidates.is_empty() {
            return Err(BridgeError::EmptyBatch("posterior candidates"));
        }
        let w = layout.width();
        layout.check_width("x_s", x_s.len())?;
        layout.check_width("posterior output", out.len())?;
        check_finite("x_s", x_s)?;
        for c in candidates {
            layout.check_width("posterior candidate", c.len())?;
            check_finite("posterior candidate", c)?;
        }
        let sigma = self.noise.sigma(s);
        let m = self.noise_weights(s, false);
        let inv = inverse3(&covariance(&m, &m, sigma * sigma)).ok_or(singular)?;
        let b: [f64; 3] = Channel::ALL.map(|c| self.path.coefficients(s, c).x1);
        let (d, ch) = (layout.dof, layout.channels());
        let log_w: Vec<f64> = candidates
            .iter()
            .map(|x1| {
                let mut e = 0.0;
                for l in 0..layout.len {
                    for j in 0..d {
                        let r: [f64; 3] = std::array::from_fn(|c| {
                            let i = l * ch + c * d + j;
                            x_s[i].to_f64() - b[c] * x1[i].to_f64()
                        });
                        for (p, rp) in r.iter().enumerate() {
                            for (q, rq) in r.iter().enumerate() {
                                e += rp * inv[p][q] * rq;
                            }
                        }
                    }
                }
                -0.5 * e
            })
            .collect();
        let top = log_w.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let weights: Vec<f64> = log_w.iter().map(|v| (v - top).exp()).collect();
        let total: f64 = weights.iter().sum();
        for i in 0..w {
            let v: f64 = candidates
                .iter()
                .zip(&weights)
                .map(|(x1, wm)| wm * x1[i].to_f64())
                .sum();
            out[i] = T::from_f64(v / total);
        }
        Ok(())
    }

    /// `M`: the weights of x0's channels `[q, q̇, q̈]` in each channel of `μ_s` at one sample and
    /// coordinate (row = channel of `μ_s`), or in `μ̇_s` (`Ṁ`) when `derivative`.
    fn noise_weights(&self, s: f64, derivative: bool) -> [[f64; 3]; 3] {
        let mut m = [[0.0f64; 3]; 3];
        for (row, channel) in Channel::ALL.into_iter().enumerate() {
            let c = if derivative {
                self.path.coefficients_dot(s, channel)
            } else {
                self.path.coefficients(s, channel)
            };
            m[row][row] += c.x0;
            m[row][Channel::Velocity as usize] += c.x0_vel;
            m[row][Channel::Acceleration as usize] += c.x0_acc;
        }
        m
    }

    /// Diffusion `g` of the sampling SDE `dx = [v_θ + ½ g² s_θ] ds + g dW`.
    pub fn diffusion(&self) -> f64 {
        self.noise.diffusion()
    }

    /// `x_s`, the drift target and (with a score head) the score target for one motion.
    ///
    /// `x_s` is evaluated at `s` exactly (so `x_0 = x0` and `x_1 = μ_1`); the terms that divide
    /// by `s(1 − s)` (σ̇_s of the Brownian bridge, the score `−ε/σ_s`) use `s` clamped into
    /// `[S_CLAMP, 1 − S_CLAMP]`.
    pub fn sample_at<T: Real>(
        &self,
        layout: &MotionLayout,
        s: f64,
        x0: &[T],
        x1: &[T],
        eps: &[T],
    ) -> Result<BridgeSample<T>, BridgeError> {
        check_s(s)?;
        layout.check_width("x0", x0.len())?;
        layout.check_width("x1", x1.len())?;
        layout.check_width("ε", eps.len())?;
        check_finite("x0", x0)?;
        check_finite("x1", x1)?;
        check_finite("ε", eps)?;
        let w = layout.width();
        let mut out = BridgeSample {
            x_s: vec![T::from_f64(0.0); w],
            drift: vec![T::from_f64(0.0); w],
            score: self.score_head.then(|| vec![T::from_f64(0.0); w]),
            sigma: 0.0,
            lambda: 0.0,
        };
        let (sigma, lambda) = self.fill(
            layout,
            s,
            x0,
            x1,
            eps,
            &mut out.x_s,
            &mut out.drift,
            out.score.as_deref_mut(),
        );
        out.sigma = sigma;
        out.lambda = lambda;
        Ok(out)
    }

    /// The unchecked core of [`Bridge::sample_at`]; returns `(σ_s, λ(s))`.
    #[allow(clippy::too_many_arguments)]
    fn fill<T: Real>(
        &self,
        layout: &MotionLayout,
        s: f64,
        x0: &[T],
        x1: &[T],
        eps: &[T],
        x_s: &mut [T],
        drift: &mut [T],
        score: Option<&mut [T]>,
    ) -> (f64, f64) {
        let sigma = self.noise.sigma(s);
        let s_c = s.clamp(S_CLAMP, 1.0 - S_CLAMP);
        let sigma_dot = self.noise.sigma_dot(s_c);
        self.path.apply(layout, s, false, x0, x1, x_s);
        self.path.apply(layout, s, true, x0, x1, drift);
        if sigma != 0.0 || sigma_dot != 0.0 {
            for i in 0..x_s.len() {
                let e = eps[i].to_f64();
                x_s[i] = T::from_f64(x_s[i].to_f64() + sigma * e);
                drift[i] = T::from_f64(drift[i].to_f64() + sigma_dot * e);
            }
        }
        if let Some(score) = score {
            let sigma_c = self.noise.sigma(s_c);
            for i in 0..score.len() {
                score[i] = T::from_f64(-eps[i].to_f64() / sigma_c);
            }
        }
        let lambda = if self.score_head { sigma * sigma } else { 0.0 };
        (sigma, lambda)
    }

    /// One training minibatch from data `x1` (`B × L·3d`): draws `x0 ~ N(0, I)`, pairs it with
    /// the data by the coupling, draws `s ~ U[S_CLAMP, 1 − S_CLAMP]` and `ε ~ N(0, I)` per pair,
    /// and evaluates `x_s`, the drift target, `σ_s` and `λ(s)`.
    ///
    /// The rows carry no task: the batch is unconditional, one task, so a task-scoped coupling
    /// pairs batch-wide. For conditional data use [`Bridge::training_batch_in_tasks`].
    pub fn training_batch<R: Rng + ?Sized>(
        &self,
        x1: &MotionBatch,
        rng: &mut R,
    ) -> Result<TrainingBatch, BridgeError> {
        self.training_batch_in_tasks(x1, None, rng)
    }

    /// [`Bridge::training_batch`] with `tasks[i]`, the task (group) id of data row `i`: under
    /// [`CouplingScope::Task`] noise row `i` is drawn for that task and pairs only within it
    /// ([`Coupling::pair_in_groups`]); under [`CouplingScope::Batch`] the ids are not used.
    /// `None` means one task for the whole batch.
    pub fn training_batch_in_tasks<R: Rng + ?Sized>(
        &self,
        x1: &MotionBatch,
        tasks: Option<&[usize]>,
        rng: &mut R,
    ) -> Result<TrainingBatch, BridgeError> {
        let (b, layout) = self.check_training_data(x1)?;
        let w = layout.width();
        let x0 = Mat::<f32>::from_fn(b, w, |_, _| rng.sample(StandardNormal));
        let pairs = match (self.coupling_scope, tasks) {
            (CouplingScope::Task, Some(ids)) => {
                self.coupling.pair_in_groups(&x0, x1.mat(), ids, rng)?
            }
            (CouplingScope::Batch, _) | (CouplingScope::Task, None) => {
                self.coupling.pair(&x0, x1.mat(), rng)?
            }
        };
        self.batch_of_pairs(layout, &x0, x1.mat(), pairs, rng)
    }

    /// A training minibatch of given pairs: row `i` of `x0` (noise, or the start of a flow)
    /// goes with row `i` of `x1`, no coupling. For reflow (Liu et al. 2023): the pairs
    /// `(z0, z1)` are a trained flow's own start and end states, and a field trained on their
    /// interpolants is straighter, so fewer solver steps reach the same end points. Draws
    /// `s ~ U[S_CLAMP, 1 − S_CLAMP]` and `ε ~ N(0, I)` per pair as
    /// [`Bridge::training_batch_in_tasks`] does.
    pub fn training_batch_from_pairs<R: Rng + ?Sized>(
        &self,
        x0: &MotionBatch,
        x1: &MotionBatch,
        rng: &mut R,
    ) -> Result<TrainingBatch, BridgeError> {
        let (b, layout) = self.check_training_data(x1)?;
        if x0.layout() != layout || x0.batch() != b {
            return Err(BridgeError::ShapeMismatch {
                what: "the starts paired with the training data",
                expected: b * layout.width(),
                got: x0.batch() * x0.layout().width(),
            });
        }
        x0.check_finite("paired starts x0")?;
        self.batch_of_pairs(
            layout,
            x0.mat(),
            x1.mat(),
            (0..b).map(|i| (i, i)).collect(),
            rng,
        )
    }

    /// A valid bridge and a non-empty, finite batch of training data: its size and layout.
    fn check_training_data(&self, x1: &MotionBatch) -> Result<(usize, MotionLayout), BridgeError> {
        self.validate()?;
        if x1.batch() == 0 {
            return Err(BridgeError::EmptyBatch("training data"));
        }
        x1.check_finite("training data x1")?;
        Ok((x1.batch(), x1.layout()))
    }

    /// The training batch of `pairs` `(i, j)`: noise row `i` of `x0` with data row `j` of `x1`.
    fn batch_of_pairs<R: Rng + ?Sized>(
        &self,
        layout: MotionLayout,
        x0: &Mat<f32>,
        x1: &Mat<f32>,
        pairs: Vec<(usize, usize)>,
        rng: &mut R,
    ) -> Result<TrainingBatch, BridgeError> {
        let (b, w) = (pairs.len(), layout.width());
        let mut out = TrainingBatch {
            data_index: Vec::with_capacity(b),
            s: Vec::with_capacity(b),
            x_s: Mat::zeros(b, w),
            drift: Mat::zeros(b, w),
            eps: Mat::zeros(b, w),
            sigma: Vec::with_capacity(b),
            lambda: Vec::with_capacity(b),
        };
        let (mut a, mut c, mut e) = (vec![0f32; w], vec![0f32; w], vec![0f32; w]);
        let (mut xs, mut u) = (vec![0f32; w], vec![0f32; w]);
        for (k, (i, j)) in pairs.into_iter().enumerate() {
            let s = rng.gen_range(S_CLAMP..=1.0 - S_CLAMP);
            for col in 0..w {
                a[col] = x0[(i, col)];
                c[col] = x1[(j, col)];
                e[col] = rng.sample(StandardNormal);
            }
            let (sigma, lambda) = self.fill(&layout, s, &a, &c, &e, &mut xs, &mut u, None);
            for col in 0..w {
                out.x_s[(k, col)] = xs[col];
                out.drift[(k, col)] = u[col];
                out.eps[(k, col)] = e[col];
            }
            out.data_index.push(j);
            out.s.push(s as f32);
            out.sigma.push(sigma as f32);
            out.lambda.push(lambda as f32);
        }
        Ok(out)
    }
}

/// `A Bᵀ + n I`: the covariance of `A z + a ε` and `B z + b ε` for `z ~ N(0, I₃)` and a shared
/// `ε ~ N(0, I₃)`, with `n = a b`.
fn covariance(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3], n: f64) -> [[f64; 3]; 3] {
    let mut c = [[0.0f64; 3]; 3];
    for (i, row) in c.iter_mut().enumerate() {
        for (j, x) in row.iter_mut().enumerate() {
            *x = (0..3).map(|k| a[i][k] * b[j][k]).sum::<f64>();
        }
        row[i] += n;
    }
    c
}

/// The inverse of a 3 × 3 matrix by its adjugate, `C⁻¹ = adj(C) / det C`; `None` when `C` is
/// singular (a noise-free path at `s = 1`). Written out because the closed form for 3 × 3 is
/// exact and allocation-free, where faer's dense factorisations are built for large matrices.
pub(crate) fn inverse3(c: &[[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    // Cofactor of entry (i, j): the signed minor, by cyclic indices.
    let cofactor = |i: usize, j: usize| {
        let (i1, i2, j1, j2) = ((i + 1) % 3, (i + 2) % 3, (j + 1) % 3, (j + 2) % 3);
        c[i1][j1] * c[i2][j2] - c[i1][j2] * c[i2][j1]
    };
    let det: f64 = (0..3).map(|j| c[0][j] * cofactor(0, j)).sum();
    if det.abs() <= f64::MIN_POSITIVE || !det.is_finite() {
        return None;
    }
    let mut inv = [[0.0f64; 3]; 3];
    for (i, row) in inv.iter_mut().enumerate() {
        for (j, x) in row.iter_mut().enumerate() {
            *x = cofactor(j, i) / det;
        }
    }
    Some(inv)
}
