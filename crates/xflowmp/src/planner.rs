use std::path::Path;
use std::time::Instant;

use faer::{MatMut, MatRef};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use rayon::prelude::*;
use xflowmp_bridge::{Bridge, DATA_PARAM_GAP};
use xflowmp_eval::{judge_sample, SampleVerdict};
use xflowmp_integrate::{
    integrate, FieldError, RunOptions, ScalarDiffusion, Snapshot, Solution, SolveStats,
};
use xflowmp_limits::{Limits, LimitsError, ProjectionReport, Projector, StateTracking};
use xflowmp_motion::{
    Channel, ChannelScale, MotionBatch, MotionLayout, MotionSpace, Normaliser, SplineCodec, Task,
};
use xflowmp_nets::{FastNet, Model};

use crate::guidance::{self, Smoother};
use crate::{
    DriftForm, Environment, PlanError, ProjectionSpace, RepairError, SamplerSettings, SettingsError,
};

/// Wall times of the stages of one [`Planner::plan`] call, in seconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PlanTiming {
    /// Noise → motion integration (network calls and guidance included) and the decoding of
    /// a spline model's states.
    pub integrate_s: f64,
    /// Dynamic-limit projection.
    pub project_s: f64,
    /// Checks (the integrated samples' verdicts, then the projected ones') and repair.
    pub repair_s: f64,
    /// The whole call.
    pub total_s: f64,
}

/// The samples of one task and what became of them.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The task, normalised units.
    pub task: Task,
    /// Final motions (normalised units): projected and repaired where that was needed.
    pub motions: MotionBatch,
    /// The motions as integration produced them, with only the endpoints set to the task.
    pub raw: MotionBatch,
    /// Verdicts on `raw` (empty without an environment).
    pub raw_verdicts: Vec<SampleVerdict>,
    /// The motions after the dynamic-limit projection and before any repair (a sample whose
    /// projection failed, or all of them with projection off, as in `raw`): what the paper
    /// evaluates, which has no repair step.
    pub projected: MotionBatch,
    /// Verdicts on `projected` (empty without an environment).
    pub projected_verdicts: Vec<SampleVerdict>,
    /// Verdicts on `motions` (empty without an environment).
    pub verdicts: Vec<SampleVerdict>,
    /// Per sample: the projection report, or why projection failed (`None`: not projected).
    pub projection: Vec<Option<Result<ProjectionReport, LimitsError>>>,
    /// Per sample: whether the SQP repair replaced it.
    pub repaired: Vec<bool>,
    /// Per sample: why its repair failed (`None`: no repair was needed or tried, or it
    /// succeeded; empty without an environment).
    pub repair_errors: Vec<Option<RepairError>>,
    /// Solver counters (`field_evals` counts drift calls: one field-network pass each, plus a
    /// score-network pass when [`Plan::score_evals`] says so).
    pub solver: SolveStats,
    /// Score-network passes: one per drift call for the SDE form and the paper's Algorithm 1
    /// when the bridge has diffusion `g ≠ 0` (the drift `v_θ ± ½g² s_θ`), zero otherwise.
    pub score_evals: usize,
    /// Stage times.
    pub timing: PlanTiming,
    /// Intermediate states at the requested flow times (see [`Planner::plan_recording`]).
    pub snapshots: Vec<Snapshot<f32>>,
}

impl Plan {
    /// Network passes of the integration, the planner's dominant cost: field passes (one per
    /// drift call) plus score passes ([`Plan::score_evals`]). XFlowMP's SDE at `n` steps costs
    /// `2n`, an ODE at `n` drift calls `n`.
    pub fn network_evals(&self) -> usize {
        self.solver.field_evals + self.score_evals
    }

    /// Number of samples whose final verdict is a success.
    pub fn successes(&self) -> usize {
        self.verdicts.iter().filter(|v| v.success()).count()
    }

    /// The final motions in physical units (positions, velocities and accelerations per
    /// second), one flat `L·3d` vector each.
    pub fn physical(&self, normaliser: &Normaliser) -> Result<Vec<Vec<f32>>, PlanError> {
        Self::to_physical(&self.motions, normaliser)
    }

    /// Any batch of the plan (`motions`, `projected`, `raw`) in physical units, as
    /// [`Plan::physical`].
    pub fn to_physical(
        batch: &MotionBatch,
        normaliser: &Normaliser,
    ) -> Result<Vec<Vec<f32>>, PlanError> {
        let layout = batch.layout();
        (0..batch.batch())
            .map(|i| {
                let mut m = batch.row_vec(i);
                normaliser.denormalise_motion(&layout, &mut m)?;
                Ok(m)
            })
            .collect()
    }
}

/// Metadata key of the sampler settings chosen for a weights file.
pub const SAMPLER_INFO_KEY: &str = "xflowmp.sampler";

/// Metadata key of the dynamic limits (normalised units) recorded with a weights file, e.g.
/// those the training demonstrations respect ([`Limits::from_demonstrations`]).
pub const LIMITS_INFO_KEY: &str = "xflowmp.limits";

/// The limits recorded in a model's metadata, if any.
pub fn recorded_limits(model: &Model) -> Result<Option<Limits>, PlanError> {
    recorded(model, LIMITS_INFO_KEY)
}

/// The sampler settings recorded in a model's metadata, if any.
pub fn recorded_settings(model: &Model) -> Result<Option<SamplerSettings>, PlanError> {
    recorded(model, SAMPLER_INFO_KEY)
}

/// The JSON record under `key` of a model's metadata, parsed; a bad record is a typed error.
fn recorded<T: serde::de::DeserializeOwned>(
    model: &Model,
    key: &str,
) -> Result<Option<T>, PlanError> {
    model
        .info
        .get(key)
        .map(|text| {
            serde_json::from_str(text).map_err(|source| {
                PlanError::from(SettingsError::BadRecord {
                    key: key.to_owned(),
                    source,
                })
            })
        })
        .transpose()
}

/// The planner: noise → integration of the learned field → endpoints → dynamic-limit projection
/// (Euclidean or tracking the generated `q̇, q̈`: [`SamplerSettings::derivative_tracking`]) →
/// checks → SQP repair of samples still in collision (from an RRT detour when the SQP from the
/// sample stalls) → projection of the repaired motion, alternating with repair up to three
/// times, so that it also keeps the rate limits (design §3, §4, §7). A repaired motion is kept
/// only when it is feasible.
pub struct Planner {
    bridge: Bridge,
    layout: MotionLayout,
    /// The layout of the states the networks integrate (`layout` for a grid model).
    state_layout: MotionLayout,
    /// The decoder of a spline model's states (`None` for a grid model).
    codec: Option<SplineCodec>,
    normaliser: Option<Normaliser>,
    channel_scale: ChannelScale,
    num_classes: usize,
    field: FastNet,
    score: Option<FastNet>,
    projector: Projector,
    /// The projection in a spline model's coefficient space, built on first use
    /// ([`ProjectionSpace::Spline`]) from `projector`'s limits and tracking.
    coefficient_projector: Option<Projector>,
    environment: Option<Box<dyn Environment>>,
    /// Called before every field evaluation ([`Planner::with_progress`]).
    progress: Option<Box<ProgressFn>>,
    /// How to sample; may be changed between calls.
    pub settings: SamplerSettings,
}

/// A progress observer of the integration: called before every field evaluation with the
/// flow time `s` and the number of field evaluations so far in this plan (this one included).
pub type ProgressFn = dyn FnMut(f64, usize) + Send;

impl Planner {
    /// A planner over a loaded model. The projection starts with positions in `[-1, 1]` and no
    /// dynamic limit ([`Planner::with_limits`] sets real ones).
    pub fn from_model(model: Model, settings: SamplerSettings) -> Result<Self, PlanError> {
        let layout = model.layout;
        let state_layout = model.state_layout()?;
        let codec = match model.space {
            MotionSpace::Grid => None,
            MotionSpace::Spline(space) => Some(SplineCodec::new(space, layout)?),
        };
        let d = layout.dof;
        let limits = Limits::new(
            vec![-1.0; d],
            vec![1.0; d],
            vec![f64::INFINITY; d],
            vec![f64::INFINITY; d],
        )?;
        Ok(Self {
            bridge: model.bridge,
            layout,
            state_layout,
            codec,
            normaliser: model.normaliser.clone(),
            channel_scale: model.channel_scale,
            num_classes: model.field.unet().config().num_classes,
            field: FastNet::new(&model.field),
            score: model.score.as_ref().map(FastNet::new),
            projector: Projector::new(layout, limits)?,
            coefficient_projector: None,
            environment: None,
            progress: None,
            settings,
        })
    }

    /// Loads a self-describing weights file (`xflowmp-nets` format) with explicit settings.
    pub fn load(path: &Path, settings: SamplerSettings) -> Result<Self, PlanError> {
        Self::from_model(Model::load(path)?, settings)
    }

    /// Loads a weights file with the sampler settings recorded in it (metadata key
    /// [`SAMPLER_INFO_KEY`], written by `cargo xtask ablate --adopt`), or
    /// [`SamplerSettings::default`] when it records none.
    /// Dynamic limits recorded under [`LIMITS_INFO_KEY`] (normalised units) become the
    /// projection's limits.
    pub fn load_recorded(path: &Path) -> Result<Self, PlanError> {
        Self::from_model_recorded(Model::load(path)?)
    }

    /// [`Planner::load_recorded`] for a model already in memory: its recorded sampler settings
    /// (else the defaults) and recorded dynamic limits (else `[-1, 1]` without rate limits).
    pub fn from_model_recorded(model: Model) -> Result<Self, PlanError> {
        let settings = recorded_settings(&model)?.unwrap_or_default();
        settings.validate()?;
        let limits = recorded_limits(&model)?;
        let planner = Self::from_model(model, settings)?;
        match limits {
            Some(l) => planner.with_limits(l),
            None => Ok(planner),
        }
    }

    /// Sets the environment used for task checks, verdicts and repair.
    pub fn with_environment(mut self, env: Box<dyn Environment>) -> Result<Self, PlanError> {
        check_environment_dof(env.as_ref(), &self.layout)?;
        self.environment = Some(env);
        Ok(self)
    }

    /// Sets an observer of the integration's progress ([`ProgressFn`]), e.g. to report a long
    /// integration; it only watches, and the plan is the same with or without it.
    pub fn with_progress(mut self, observer: Box<ProgressFn>) -> Self {
        self.progress = Some(observer);
        self
    }

    /// Sets the limits of the projection, in normalised units ([`Limits::normalised`]
    /// converts physical ones).
    pub fn with_limits(mut self, limits: Limits) -> Result<Self, PlanError> {
        self.projector = Projector::new(self.layout, limits)?;
        self.coefficient_projector = None;
        Ok(self)
    }

    /// The motion layout of the model.
    pub fn layout(&self) -> MotionLayout {
        self.layout
    }

    /// The layout of the states the networks integrate: [`Planner::layout`] for a grid model,
    /// `(K, d)` for a spline model, whose states are decoded to grid motions right after
    /// integration ([`SplineCodec`]).
    pub fn state_layout(&self) -> MotionLayout {
        self.state_layout
    }

    /// The space the networks learn in (the grid, or a spline space whose states are decoded).
    pub fn space(&self) -> MotionSpace {
        self.codec
            .as_ref()
            .map_or(MotionSpace::Grid, |c| MotionSpace::Spline(c.space()))
    }

    /// The data normaliser recorded in the model, if any.
    pub fn normaliser(&self) -> Option<&Normaliser> {
        self.normaliser.as_ref()
    }

    /// The bridge the model was trained with.
    pub fn bridge(&self) -> &Bridge {
        &self.bridge
    }

    /// Whether [`Planner::plan`] with the current settings evaluates the score net: once per
    /// drift call when the drift has a score term, i.e. the form is the SDE `v + ½g²s_θ` or
    /// the paper's Algorithm 1 `v − ½g²s_θ`, the diffusion `g ≠ 0`, and the model has a score
    /// net. Then [`Plan::score_evals`] equals the field passes; else it is 0.
    pub fn evaluates_score(&self) -> bool {
        self.settings.form != DriftForm::ProbabilityFlow
            && self.bridge.diffusion() != 0.0
            && self.score.is_some()
    }

    /// The environment, if one was set.
    pub fn environment(&self) -> Option<&dyn Environment> {
        self.environment.as_deref()
    }

    /// Checks a task against the model and the environment.
    pub fn validate_task(&self, task: &Task) -> Result<(), PlanError> {
        let d = self.layout.dof;
        if task.start.len() != d || task.goal.len() != d {
            return Err(PlanError::InvalidTask(format!(
                "start/goal have {}/{} coordinates, the model plans for d = {d}",
                task.start.len(),
                task.goal.len()
            )));
        }
        if task.start.iter().chain(&task.goal).any(|v| !v.is_finite()) {
            return Err(PlanError::InvalidTask("start or goal is not finite".into()));
        }
        match (self.num_classes, task.class_id) {
            (0, Some(c)) => {
                return Err(PlanError::InvalidTask(format!(
                    "class id {c} given, but the model is not class-conditioned"
                )))
            }
            (n, None) if n > 0 => {
                return Err(PlanError::InvalidTask(format!(
                    "the model needs a class id in 0..{n}"
                )))
            }
            (n, Some(c)) if c >= n => {
                return Err(PlanError::InvalidTask(format!(
                    "class id {c} is outside 0..{n}"
                )))
            }
            _ => {}
        }
        if let Some(env) = &self.environment {
            env.check_endpoint("start", &task.start)?;
            env.check_endpoint("goal", &task.goal)?;
        }
        Ok(())
    }

    /// Plans `n` motions for `task` (normalised units) with noise drawn from `seed`.
    pub fn plan(&mut self, task: &Task, n: usize, seed: u64) -> Result<Plan, PlanError> {
        self.plan_recording(task, n, seed, &[])
    }

    /// Reflow pairs (Liu et al. 2023) of this planner's flow for `task`: `n` starting states
    /// `z0 = τ z`, `z ~ N(0, I)`, drawn from `seed` as [`Planner::plan`] draws them, and the
    /// states `z1` the settings' sampler (solver, form, guidance) integrates them to. Both are
    /// in the networks' model space (`[q, q̇/s_v, q̈/s_a]` on the grid, or a spline model's
    /// states), taken before anything the planner does after integration (endpoints,
    /// decoding, projection, repair). A field trained on their straight interpolants
    /// (`xflowmp_nets::PairedSource`) carries each `z0` to its `z1` along straighter paths, so
    /// a solver of fewer steps gets there; with guidance on, it also learns the guided ends.
    pub fn flow_pairs(
        &mut self,
        task: &Task,
        n: usize,
        seed: u64,
    ) -> Result<(MotionBatch, MotionBatch), PlanError> {
        let settings = self.checked_settings(task, n)?;
        let (x0, solution) = self.integrate_states(task, n, seed, &[], &settings)?;
        let layout = self.state_layout;
        Ok((
            state_batch(layout, n, &x0)?,
            state_batch(layout, n, &solution.state)?,
        ))
    }

    /// The states this planner's flow passes through for `task`: `n` samples drawn from `seed`
    /// as [`Planner::plan`] draws them, integrated with the settings' sampler, and their states
    /// at each flow time of `at` (in the settings' `s_range`), in the networks' model space:
    /// one batch per time, in ascending `s`. The rows where a guided training
    /// (`xflowmp_nets::Trainer::with_guide_states`) pulls the field, on the flow the planner
    /// actually follows.
    pub fn flow_states(
        &mut self,
        task: &Task,
        n: usize,
        seed: u64,
        at: &[f64],
    ) -> Result<Vec<(f64, MotionBatch)>, PlanError> {
        let settings = self.checked_settings(task, n)?;
        let (_, solution) = self.integrate_states(task, n, seed, at, &settings)?;
        solution
            .snapshots
            .into_iter()
            .map(|snap| Ok((snap.s, state_batch(self.state_layout, n, &snap.state)?)))
            .collect()
    }

    /// [`Planner::plan`], also keeping the integration state at the flow times `snapshots_at`
    /// (for pictures of the evolution from noise to motion).
    pub fn plan_recording(
        &mut self,
        task: &Task,
        n: usize,
        seed: u64,
        snapshots_at: &[f64],
    ) -> Result<Plan, PlanError> {
        let t0 = Instant::now();
        let settings = self.checked_settings(task, n)?;
        let tracking = state_tracking(&self.channel_scale, &settings);
        let (layout, state_layout) = (self.layout, self.state_layout);
        let (_, solution) = self.integrate_states(task, n, seed, snapshots_at, &settings)?;
        let b = n;
        let tasks = vec![task.clone(); b];
        let t_integrated = Instant::now();
        let score_evals = if self.evaluates_score() {
            solution.stats.field_evals
        } else {
            0
        };

        // The networks work in model space [q, q̇/s_v, q̈/s_a]; everything after is normalised,
        // and a spline model's states are decoded to grid motions here.
        let mut state = solution.state;
        self.channel_scale.from_model(&state_layout, &mut state);
        set_endpoints(&state_layout, task, &mut state);
        let state = self.decode_states(state)?;
        let mut snapshots = solution.snapshots;
        for snap in &mut snapshots {
            self.channel_scale
                .from_model(&state_layout, &mut snap.state);
            snap.state = self.decode_states(std::mem::take(&mut snap.state))?;
        }
        let w = layout.width();
        let rows: Vec<Vec<f32>> = state.chunks(w).map(<[f32]>::to_vec).collect();
        let raw = MotionBatch::from_rows(layout, &rows)?;
        let judge = |m: &[f32]| -> Result<Option<SampleVerdict>, PlanError> {
            match &self.environment {
                Some(env) => Ok(Some(judge_sample(env.as_ref(), &layout, task, m)?)),
                None => Ok(None),
            }
        };
        // Judging is a function of each motion alone, so the samples are judged in parallel.
        let raw_verdicts: Vec<SampleVerdict> = rows
            .par_iter()
            .map(|m| judge(m))
            .collect::<Result<Vec<_>, _>>()?
            .into_iter()
            .flatten()
            .collect();
        let t_judged = Instant::now();

        let mut motions = rows.clone();
        let mut projection = vec![None; b];
        if settings.project {
            if tracking != self.projector.tracking() {
                self.projector = self.projector.clone().with_tracking(tracking)?;
            }
            let projector = match (settings.projection_space, &self.codec) {
                (ProjectionSpace::Spline, Some(codec)) => {
                    let stale = self
                        .coefficient_projector
                        .as_ref()
                        .is_none_or(|p| p.tracking() != tracking);
                    if stale {
                        let grid = self.projector.clone();
                        self.coefficient_projector = Some(grid.in_spline_space(codec.basis())?);
                    }
                    self.coefficient_projector
                        .as_ref()
                        .unwrap_or(&self.projector)
                }
                _ => &self.projector,
            };
            let projected = projector.project_batch(&raw, &tasks)?;
            for (i, report) in projected.reports.into_iter().enumerate() {
                if report.is_ok() {
                    motions[i] = projected.motions.row_vec(i);
                }
                projection[i] = Some(report);
            }
        }
        let t_projected = Instant::now();
        let projected = MotionBatch::from_rows(layout, &motions)?;

        // Samples are repaired independently and the repair is a deterministic function of
        // the motion (fixed RRT seeds), so running them in parallel changes no result.
        let environment = self.environment.as_deref();
        let projector = &self.projector;
        let outcomes = motions
            .par_iter_mut()
            .map(|m| repair_sample(projector, environment, &layout, task, &settings, m))
            .collect::<Result<Vec<_>, PlanError>>()?;
        let mut repaired = vec![false; b];
        let mut verdicts = Vec::with_capacity(b);
        let mut projected_verdicts = Vec::with_capacity(b);
        let mut repair_errors = Vec::with_capacity(b);
        for (i, outcome) in outcomes.into_iter().enumerate() {
            if let Some(o) = outcome {
                projected_verdicts.push(o.projected);
                verdicts.push(o.verdict);
                repaired[i] = o.repaired;
                repair_errors.push(o.error);
            }
        }
        let motions = MotionBatch::from_rows(layout, &motions)?;
        let t_end = Instant::now();
        Ok(Plan {
            task: task.clone(),
            motions,
            raw,
            raw_verdicts,
            projected,
            projected_verdicts,
            verdicts,
            projection,
            repaired,
            repair_errors,
            solver: solution.stats,
            score_evals,
            timing: PlanTiming {
                integrate_s: (t_integrated - t0).as_secs_f64(),
                project_s: (t_projected - t_judged).as_secs_f64(),
                repair_s: (t_end - t_projected + (t_judged - t_integrated)).as_secs_f64(),
                total_s: (t_end - t0).as_secs_f64(),
            },
            snapshots,
        })
    }
}

impl Planner {
    /// The sampler settings, checked against the task, the sample count and the model.
    fn checked_settings(&self, task: &Task, n: usize) -> Result<SamplerSettings, PlanError> {
        self.validate_task(task)?;
        if n == 0 {
            return Err(SettingsError::NoSamples.into());
        }
        let settings = self.settings.clone();
        settings.validate()?;
        if settings.projection_space == ProjectionSpace::Spline && self.codec.is_none() {
            return Err(SettingsError::SplineProjectionOfGridModel.into());
        }
        let stochastic = settings.solver.is_stochastic();
        let g = self.bridge.diffusion();
        match settings.form {
            DriftForm::Sde if !stochastic => {
                return Err(SettingsError::SdeNeedsStochasticSolver.into())
            }
            DriftForm::ProbabilityFlow | DriftForm::PaperAlgorithm1 if stochastic => {
                return Err(SettingsError::StochasticSolverNeedsSde.into())
            }
            // With g = 0 (the baselines' deterministic paths) the score term ½g² s_θ vanishes
            // and the SDE is the ODE, so a model without a score can run it: the harness gives
            // every method of a benchmark the same sampler, stochastic or not.
            DriftForm::Sde | DriftForm::PaperAlgorithm1 if self.score.is_none() && g != 0.0 => {
                return Err(SettingsError::NoScoreNetwork {
                    form: settings.form,
                    diffusion: g,
                }
                .into())
            }
            _ => {}
        }
        Ok(settings)
    }

    /// Draws the `n` starting states `x0 = τ z`, `z ~ N(0, I)` (seeded by `seed`), and
    /// integrates the field from them with `settings`' solver, form and guidance: the starts
    /// and the solution, in the networks' model space (row-major, `n × state width`).
    fn integrate_states(
        &mut self,
        task: &Task,
        n: usize,
        seed: u64,
        snapshots_at: &[f64],
        settings: &SamplerSettings,
    ) -> Result<(Vec<f32>, Solution<f32>), PlanError> {
        let tau = settings.prior_scale;
        let stochastic = settings.solver.is_stochastic();
        let g = self.bridge.diffusion();
        // A spline model's states are decoded with the projection's derivative tracking: the
        // control points that also follow the generated derivative channels.
        let tracking = state_tracking(&self.channel_scale, settings);
        let want = [tracking.velocity, tracking.acceleration];
        if let Some(codec) = self.codec.as_ref().filter(|c| c.tracking() != want) {
            self.codec = Some(codec.clone().with_tracking(want[0], want[1])?);
        }
        let layout = self.layout;
        // The networks integrate states of `state_layout`: the grid motion itself, or a spline's.
        let state_layout = self.state_layout;
        let codec = self.codec.as_ref();
        let (b, w) = (n, state_layout.width());
        let tasks = vec![task.clone(); b];
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let x0: Vec<f32> = (0..b * w)
            .map(|_| tau as f32 * rng.sample::<f32, _>(StandardNormal))
            .collect();
        let score_sign = match settings.form {
            DriftForm::ProbabilityFlow => 0.0,
            DriftForm::Sde => 0.5 * g * g,
            DriftForm::PaperAlgorithm1 => -0.5 * g * g,
        } as f32;

        let field_net = &mut self.field;
        let mut progress = self.progress.as_mut();
        let mut evaluations = 0usize;
        let (field_param, path) = (self.bridge.field_param, self.bridge.path);
        let mut score_net = self.score.as_mut();
        let mut s_rows = vec![0f32; b];
        let mut score_buf = vec![0f32; b * w];
        // Guidance needs a world with obstacles; without an environment it has nothing to push.
        let guide = settings.guidance.zip(self.environment.as_deref());
        let smoother = Smoother::new(guide.map_or(0.0, |(g, _)| g.smoothing));
        let channel_scale = self.channel_scale;
        let mut x1_hat = vec![0f32; if guide.is_some() { b * w } else { 0 }];
        let mut field = |s: f64, x: &[f32], dx: &mut [f32]| -> Result<(), FieldError> {
            evaluations += 1;
            if let Some(observe) = progress.as_mut() {
                observe(s, evaluations);
            }
            s_rows.fill(s as f32);
            let xm = MatRef::from_row_major_slice(x, b, w);
            field_net.forward(
                xm,
                &s_rows,
                &tasks,
                MatMut::from_row_major_slice_mut(dx, b, w),
            )?;
            let guided = guide.filter(|(g, _)| g.active_at(s));
            let data_map = field_param.map(&path, s);
            if guided.is_some() && data_map.is_some() {
                x1_hat.copy_from_slice(dx);
            }
            // Data parameterisation: the net gave x̂1; the drift is A x_s + B x̂1.
            if let Some(map) = data_map {
                for (xr, dr) in x.chunks_exact(w).zip(dx.chunks_exact_mut(w)) {
                    map.apply_in_place(&state_layout, xr, dr);
                }
            }
            if let Some((g, env)) = guided {
                // Guidance moves the end point the drift points at, through the mean path's
                // map: with the velocity parameterisation it is read off the drift first.
                let map = data_map.unwrap_or_else(|| path.prediction_map(s, DATA_PARAM_GAP));
                if data_map.is_none() {
                    for ((xr, dr), yr) in x
                        .chunks_exact(w)
                        .zip(dx.chunks_exact(w))
                        .zip(x1_hat.chunks_exact_mut(w))
                    {
                        map.endpoint(&state_layout, xr, dr, yr)?;
                    }
                }
                // Samples are pushed independently; the push is a function of the sample.
                x1_hat
                    .par_chunks_mut(w)
                    .zip(dx.par_chunks_mut(w))
                    .try_for_each(|(y, dr)| -> Result<(), PlanError> {
                        let space = guidance::PushSpace {
                            layout: &layout,
                            codec,
                            channel_scale: &channel_scale,
                        };
                        if guidance::push_endpoint(env, &space, task, &g, &smoother, y)? {
                            map.shift_endpoint(&state_layout, y, g.strength, dr);
                        }
                        Ok(())
                    })?;
            }
            if score_sign != 0.0 {
                if let Some(net) = score_net.as_deref_mut() {
                    let out = MatMut::from_row_major_slice_mut(&mut score_buf, b, w);
                    net.forward(xm, &s_rows, &tasks, out)?;
                    for (d, sc) in dx.iter_mut().zip(&score_buf) {
                        *d += score_sign * sc;
                    }
                }
            }
            Ok(())
        };
        let mut inpaint = |_s: f64, x: &mut [f32]| -> Result<(), FieldError> {
            set_endpoints(&state_layout, task, x);
            Ok(())
        };
        let mut diffusion = ScalarDiffusion(move |_s: f64| g);
        let opts = RunOptions {
            snapshots_at,
            hook: if settings.inpaint {
                Some(&mut inpaint)
            } else {
                None
            },
            time_grid: settings.time_grid,
        };
        let solution = integrate(
            &settings.solver,
            &mut field,
            if stochastic {
                Some(&mut diffusion)
            } else {
                None
            },
            &x0,
            settings.s_range,
            seed,
            opts,
        )?;
        Ok((x0, solution))
    }

    /// Row-major states (normalised units) as grid motions: themselves for a grid model, the
    /// decoded splines of a spline model (whose endpoints are its end control points).
    fn decode_states(&self, states: Vec<f32>) -> Result<Vec<f32>, PlanError> {
        let Some(codec) = &self.codec else {
            return Ok(states);
        };
        let (ws, w) = (self.state_layout.width(), self.layout.width());
        let mut out = vec![0.0; states.len() / ws.max(1) * w];
        for (z, m) in states.chunks_exact(ws).zip(out.chunks_exact_mut(w)) {
            codec.decode(z, m)?;
        }
        Ok(out)
    }
}

/// What [`repair_sample`] did to one motion.
struct RepairOutcome {
    /// The verdict after the projection, before any repair.
    projected: SampleVerdict,
    /// The verdict of the motion returned.
    verdict: SampleVerdict,
    /// Whether the motion returned is a repair.
    repaired: bool,
    /// Why the repair failed, when one was tried and failed.
    error: Option<RepairError>,
}

/// Judges one projected motion and, when it collides and `settings.repair` is on, replaces it
/// by the environment's repair if that is a success, projecting the repair once more (up to
/// three repair–projection rounds). `None` without an environment (nothing to judge by).
fn repair_sample(
    projector: &Projector,
    environment: Option<&dyn Environment>,
    layout: &MotionLayout,
    task: &Task,
    settings: &SamplerSettings,
    m: &mut Vec<f32>,
) -> Result<Option<RepairOutcome>, PlanError> {
    let Some(env) = environment else {
        return Ok(None);
    };
    let judge = |m: &[f32]| judge_sample(env, layout, task, m);
    let projected = judge(m)?;
    let mut outcome = RepairOutcome {
        projected,
        verdict: projected,
        repaired: false,
        error: None,
    };
    if !settings.repair || projected.collision_free {
        return Ok(Some(outcome));
    }
    let fixed = match env.repair(layout, m, settings.repair_weight) {
        Ok(fixed) => fixed,
        Err(e) => {
            outcome.error = Some(e);
            return Ok(Some(outcome));
        }
    };
    let fixed_verdict = judge(&fixed)?;
    if !fixed_verdict.success() {
        outcome.error = Some(RepairError::Rejected {
            verdict: fixed_verdict,
        });
        return Ok(Some(outcome));
    }
    *m = fixed;
    outcome.verdict = fixed_verdict;
    outcome.repaired = true;
    // The repair QP knows no rate limits, and half-spaces added round by round can leave a
    // spike (TJ 3e7 seen on validation). Project the repaired motion as well; keep that only if
    // it is still feasible.
    if settings.project {
        let mut candidate = m.clone();
        for _ in 0..3 {
            let Ok((limited, _)) = projector.project(&candidate, task) else {
                break;
            };
            let limited_verdict = judge(&limited)?;
            if limited_verdict.success() {
                *m = limited;
                outcome.verdict = limited_verdict;
                break;
            }
            let Ok(again) = env.repair(layout, &limited, settings.repair_weight) else {
                break;
            };
            candidate = again;
        }
    }
    Ok(Some(outcome))
}

/// `n` row-major states of `layout` as a batch.
fn state_batch(layout: MotionLayout, n: usize, v: &[f32]) -> Result<MotionBatch, PlanError> {
    let w = layout.width();
    Ok(MotionBatch::from_mat(
        layout,
        faer::Mat::from_fn(n, w, |i, k| v[i * w + k]),
    )?)
}

/// Refuses an environment whose dimension is not the model's motions'.
pub(crate) fn check_environment_dof(
    env: &dyn Environment,
    layout: &MotionLayout,
) -> Result<(), PlanError> {
    if env.dof() != layout.dof {
        return Err(SettingsError::DimensionMismatch {
            environment: env.name(),
            environment_dof: env.dof(),
            model_dof: layout.dof,
        }
        .into());
    }
    Ok(())
}

/// The derivative tracking of the projection and of a spline model's decoding: the settings'
/// weight `β` over the model's channel scales `s_v`, `s_a`.
pub(crate) fn state_tracking(
    channel_scale: &ChannelScale,
    settings: &SamplerSettings,
) -> StateTracking {
    let [_, s_v, s_a] = channel_scale.scale.map(f64::from);
    StateTracking::from_channel_scales(settings.derivative_tracking, s_v, s_a)
}

/// Writes the task's start and goal into the first and last position samples of every motion
/// in a row-major batch.
pub(crate) fn set_endpoints(layout: &MotionLayout, task: &Task, x: &mut [f32]) {
    let last = layout.len - 1;
    for row in x.chunks_mut(layout.width()) {
        for j in 0..layout.dof {
            row[layout.index(0, Channel::Position, j)] = task.start[j];
            row[layout.index(last, Channel::Position, j)] = task.goal[j];
        }
    }
}
