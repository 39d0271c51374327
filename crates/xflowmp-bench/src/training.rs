//! Training one method on one benchmark: the data set (or LASA's validation split), the
//! bridge and U-Net of the options, the trainer (new or resumed, with snapshots and a
//! learning-rate cooldown), and the weights file with its records (training, demonstration
//! limits).

use std::path::{Path, PathBuf};
use std::time::Instant;

use xflowmp::{recorded_settings, GuidedDrift};
use xflowmp_bridge::{Bridge, Coupling, CouplingScope, FieldParam, Method, DATA_PARAM_GAP};
use xflowmp_motion::{ChannelScale, MotionBatch, MotionSpace, SplineCodec, SplineSpace};
use xflowmp_nets::{
    AdamConfig, ArchPreset, GuideSpace, GuideStates, LrSchedule, MemorySource, Model, TrainConfig,
    Trainer, UNetConfig,
};

use crate::benchmark::{
    check_recorded_bench, planner_of_model, shipped_weights, workspace_root, Bench,
    TRAINING_INFO_KEY,
};
use crate::error::{bail, create_dir_all, ensure, BenchError, OptionExt, Result, ResultExt};

/// Margin over the demonstrations' largest |q̃'| and |q̃''| of the recorded limits.
pub const DEMO_LIMIT_MARGIN: f64 = 1.25;

/// Runs of motions of one task per minibatch when the coupling pairs within tasks.
pub const TASK_SCOPED_MOTIONS_PER_TASK: usize = 8;

/// What to train, as `cargo xtask train`'s options give it ([`TrainOptions::default`] holds
/// the command's defaults).
#[derive(Debug, Clone, PartialEq)]
pub struct TrainOptions {
    /// Benchmark.
    pub bench: Bench,
    /// Method.
    pub method: Method,
    /// Total optimiser steps (a resumed run continues to this count).
    pub steps: u64,
    /// Minibatch size.
    pub batch: usize,
    /// Architecture preset (default: the benchmark's, [`Bench::default_preset`]).
    pub preset: Option<ArchPreset>,
    /// XFlowMP's σ (ignored by the baselines).
    pub sigma: f64,
    /// XFlowMP's interpolant order k (ignored by the baselines).
    pub order: u8,
    /// Seed of initialisation and batches.
    pub seed: u64,
    /// Continue from the checkpoint.
    pub resume: bool,
    /// With `resume`: continue from this checkpoint instead of the run's own.
    pub resume_from: Option<PathBuf>,
    /// Also keep the checkpoint as it stands after this many steps ([`snapshot_path`]).
    pub snapshot_at: Option<u64>,
    /// Use the small smoke-test dataset.
    pub quick: bool,
    /// LASA only: train on the validation split's training set.
    pub validation_model: bool,
    /// Where to write the EMA weights (default: the shipped weights' place, or for a validation
    /// model the run folder).
    pub out: Option<PathBuf>,
    /// Name suffix of the checkpoint.
    pub tag: Option<String>,
    /// What the field network outputs: `data` or `velocity`.
    pub param: String,
    /// The method's coupling replaced.
    pub coupling: Option<Coupling>,
    /// Which rows the coupling may pair (default: the method's).
    pub coupling_scope: Option<CouplingScope>,
    /// Minibatches in runs of this many motions of one task (default:
    /// [`TASK_SCOPED_MOTIONS_PER_TASK`] for a task-scoped coupling, else 1).
    pub motions_per_task: Option<usize>,
    /// The space the networks learn in.
    pub space: MotionSpace,
    /// Adam learning rate.
    pub lr: f64,
    /// Cool the learning rate down linearly from this step to zero at `steps`.
    pub lr_cooldown_from: Option<u64>,
    /// Start the networks from this weights file's (same architecture, bridge and space)
    /// instead of the seed's initialisation: a fine-tune.
    pub init_from: Option<PathBuf>,
    /// Distil the sampler's cost guidance into the field with this weight `w` of the guide term
    /// (`xflowmp_nets::guide`): the guidance recorded in `init_from`, else in the shipped weights
    /// of the benchmark and method.
    pub guide_weight: Option<f64>,
    /// With `guide_weight`: apply the guide term at the states of the start weights' own
    /// unguided flow instead of the bridge batch's rows, this many samples per training task
    /// ([`guide_states`]).
    pub guide_states: Option<usize>,
    /// With `guide_weight`: where the guide term measures its pull (drift or end-point units).
    pub guide_space: GuideSpace,
}

impl Default for TrainOptions {
    /// `cargo xtask train`'s defaults: XFlowMP on RobotPointMass, 3000 steps of batch 32, σ 0.1,
    /// order 1, seed 0, the velocity parameterisation, the grid, learning rate 10⁻³.
    fn default() -> Self {
        Self {
            bench: Bench::Rpm,
            method: Method::XFlowMp,
            steps: 3000,
            batch: 32,
            preset: None,
            sigma: 0.1,
            order: 1,
            seed: 0,
            resume: false,
            resume_from: None,
            snapshot_at: None,
            quick: false,
            validation_model: false,
            out: None,
            tag: None,
            param: "velocity".into(),
            coupling: None,
            coupling_scope: None,
            motions_per_task: None,
            space: MotionSpace::Grid,
            lr: 1e-3,
            lr_cooldown_from: None,
            init_from: None,
            guide_weight: None,
            guide_states: None,
            guide_space: GuideSpace::Drift,
        }
    }
}

impl TrainOptions {
    /// The defaults for one benchmark, method and step count.
    pub fn defaults(bench: Bench, method: Method, steps: u64) -> Self {
        Self {
            bench,
            method,
            steps,
            ..Self::default()
        }
    }
}

/// Trains `args` and writes the weights (returned: where), reporting progress lines through
/// `report`.
pub fn train(args: &TrainOptions, mut report: impl FnMut(&str)) -> Result<PathBuf> {
    let data = if args.validation_model {
        ensure!(
            args.bench == Bench::Lasa && !args.quick,
            "--validation-model is for LASA (RobotPointMass and Kinova validate on other task \
             draws with the shipped models)"
        );
        Bench::lasa_validation_dataset()?
    } else {
        args.bench.dataset(args.quick)?
    };
    let (grid_motions, tasks, normaliser) = data.train_batch();
    let grid = grid_motions.layout();
    // The dynamic limits the demonstrations respect (normalised units), recorded with the
    // weights: the projection's limits where the robot has none of its own (see Bench::limits).
    let demo_limits =
        xflowmp_limits::Limits::from_demonstrations(&grid_motions, DEMO_LIMIT_MARGIN)?;
    // The states the networks learn: the grid motions, or their spline states.
    let mut motions = match args.space {
        MotionSpace::Grid => grid_motions,
        MotionSpace::Spline(space) => {
            SplineCodec::new(space, grid)?.encode_batch(&grid_motions, &tasks)?
        }
    };
    let layout = motions.layout();
    // Train in model space: each derivative channel divided by its RMS (see ChannelScale).
    let scale = ChannelScale::of_batch(&motions)?;
    scale.batch_to_model(&mut motions);
    report(&format!("channel scales (q, q̇, q̈): {:?}", scale.scale));
    report(&format!(
        "{}: {} training motions of L = {}, d = {}; the networks learn {:?} states of {} points",
        args.bench.key(),
        motions.batch(),
        grid.len,
        grid.dof,
        args.space,
        layout.len
    ));
    let param = match args.param.as_str() {
        "data" => FieldParam::Data {
            gap: DATA_PARAM_GAP,
        },
        "velocity" => FieldParam::Velocity,
        other => bail!("--param '{other}': expected data or velocity"),
    };
    let mut bridge = match args.method {
        Method::XFlowMp => Bridge::xflowmp(args.sigma, args.order)?,
        m => Bridge::preset(m),
    }
    .with_field_param(param)?;
    if let Some(scope) = args.coupling_scope {
        bridge = bridge.with_coupling_scope(scope);
    }
    if let Some(coupling) = &args.coupling {
        bridge.coupling = *coupling;
        bridge.validate()?;
    }
    let preset = args.preset.unwrap_or(args.bench.default_preset());
    let arch = UNetConfig::preset(preset, layout, args.bench.num_classes());
    let cfg = TrainConfig {
        batch_size: args.batch,
        seed: args.seed,
        checkpoint_every: 500,
        adam: AdamConfig {
            lr: args.lr,
            ..AdamConfig::default()
        },
        ..TrainConfig::default()
    };
    let tag = args
        .tag
        .as_ref()
        .map(|t| format!("-{t}"))
        .unwrap_or_default();
    let validation = if args.validation_model {
        "-validation"
    } else {
        ""
    };
    let run_dir = workspace_root().join("target/xflowmp-train");
    let run_name = format!(
        "{}-{}{tag}{validation}",
        args.bench.key(),
        args.method.key()
    );
    let ckpt = run_dir.join(format!("{run_name}.ckpt.safetensors"));
    if let Some(dir) = ckpt.parent() {
        create_dir_all(dir)?;
    }
    let mut trainer = if args.resume {
        let from = args.resume_from.as_deref().unwrap_or(&ckpt);
        let t =
            Trainer::resume(from).with_context(|| format!("resuming from {}", from.display()))?;
        check_resumed(&t, args, &arch, layout, from)?;
        t
    } else {
        Trainer::new(&arch, bridge, layout, Some(normaliser.clone()), cfg)?
            .with_channel_scale(scale)
            .with_space(args.space, grid)?
    };
    if let Some(from) = args.lr_cooldown_from {
        trainer = trainer.with_lr_schedule(LrSchedule::Cooldown {
            from,
            to: args.steps,
        })?;
    }
    // A fine-tune keeps the sampler its start recorded (`xflowmp.sampler`): the planner of the
    // new weights samples as the old ones did until `ablate --adopt` chooses again.
    let (mut start, mut start_record) = (None, None);
    if let Some(path) = &args.init_from {
        ensure!(
            !args.resume,
            "--init-from starts a new run from a weights file; --resume continues a checkpoint"
        );
        let model = Model::load(path).with_context(|| format!("loading {}", path.display()))?;
        check_recorded_bench(&model, args.bench)?;
        trainer = trainer
            .with_weights(&model)
            .with_context(|| format!("starting from {}", path.display()))?;
        // The start's own training record, so the new record tells the whole recipe.
        start_record = model
            .info
            .get(TRAINING_INFO_KEY)
            .map(|text| serde_json::from_str::<serde_json::Value>(text))
            .transpose()
            .context("the start weights' training record is not JSON")?;
        start = Some((path.clone(), model));
    }
    let inherited_sampler = start
        .as_ref()
        .and_then(|(_, m)| m.info.get(xflowmp::SAMPLER_INFO_KEY).cloned());
    let guidance = match args.guide_weight {
        Some(weight) => {
            // The guidance (and the guide states' flow) of the start, else of the shipped weights.
            let (from, source) = match start {
                Some(start) => start,
                None => {
                    let path = shipped_weights(args.bench, args.method);
                    let model = Model::load(&path)
                        .with_context(|| format!("loading {}", path.display()))?;
                    (path, model)
                }
            };
            let settings = recorded_settings(&source)?.or_missing(
                "--guide-weight: the weights record no sampler to take the guidance from",
            )?;
            let guide = GuidedDrift::new(
                &trainer.model(),
                &settings,
                args.bench.environment(&normaliser)?,
            )
            .with_context(|| format!("the guidance recorded in {}", from.display()))?;
            trainer = trainer
                .with_guide(Box::new(guide), weight)?
                .with_guide_space(args.guide_space)?;
            if let Some(per_task) = args.guide_states {
                let t0 = Instant::now();
                let states =
                    guide_states(args.bench, source, &data.train.tasks, per_task, args.seed)?;
                report(&format!(
                    "guide states: {} from {per_task} unguided flows of each of the training \
                     tasks ({}) in {:.1} s",
                    states.len(),
                    from.display(),
                    t0.elapsed().as_secs_f64()
                ));
                trainer = trainer.with_guide_states(states, args.batch)?;
            }
            settings.guidance
        }
        None => {
            ensure!(
                args.guide_states.is_none(),
                "--guide-states needs --guide-weight"
            );
            None
        }
    };
    // From the trainer's bridge: a resumed run keeps the checkpoint's coupling scope.
    let motions_per_task = args
        .motions_per_task
        .unwrap_or(match trainer.bridge().coupling_scope {
            CouplingScope::Task => TASK_SCOPED_MOTIONS_PER_TASK,
            CouplingScope::Batch => 1,
        });
    let mut source = MemorySource::new(motions, tasks)?.with_motions_per_task(motions_per_task)?;
    report(&format!(
        "{} tasks; coupling {:?} {}; minibatches in runs of up to {motions_per_task} motions of a task",
        source.task_count(),
        trainer.bridge().coupling,
        match trainer.bridge().coupling_scope {
            CouplingScope::Task => "within each task",
            CouplingScope::Batch => "batch-wide",
        }
    ));
    let t0 = Instant::now();
    if let Some(at) = args.snapshot_at {
        ensure!(
            trainer.step_count() < at && at < args.steps,
            "--snapshot-at {at} is not between the run's current step {} and its end {}",
            trainer.step_count(),
            args.steps
        );
        // Two legs of one trainer are one run: the state, RNG included, carries over.
        trainer.train_until(&mut source, at, Some(&ckpt))?;
        let snapshot = snapshot_path(&run_dir, &run_name, at);
        trainer.save_checkpoint(&snapshot)?;
        report(&format!("step {at} snapshot → {}", snapshot.display()));
    }
    trainer.train_until(&mut source, args.steps, Some(&ckpt))?;
    let out = args.out.clone().unwrap_or_else(|| {
        if args.validation_model {
            run_dir.join(format!("{run_name}.safetensors"))
        } else {
            shipped_weights(args.bench, args.method)
        }
    });
    if let Some(dir) = out.parent() {
        create_dir_all(dir)?;
    }
    let mut model = trainer.ema_model()?;
    let wall = t0.elapsed().as_secs_f64();
    let train_time = trainer.train_time_s();
    // What reproduces these weights: the command's settings, the data, the machine. The wall
    // time is this leg's; `train_time_s` sums every logged step, a resumed run's earlier legs too.
    let record = serde_json::json!({
        "command": "cargo xtask train",
        "bench": args.bench.key(),
        "method": args.method.key(),
        "steps": trainer.step_count(),
        "batch": trainer.config().batch_size,
        "preset": preset_name(trainer.arch(), layout, args.bench.num_classes()),
        "sigma": args.sigma,
        "order": args.order,
        "param": args.param,
        "space": trainer.space(),
        "lr": trainer.config().adam.lr,
        "lr_schedule": trainer.config().lr_schedule,
        "motions_per_task": motions_per_task,
        "seed": trainer.config().seed,
        "resumed": args.resume,
        "dataset": data.meta.generator_config,
        "dataset_seed": data.meta.seed,
        "wall_time_s": wall,
        "train_time_s": train_time,
        "threads": rayon::current_num_threads(),
        "machine": machine(),
        "final_loss": trainer.log().last().map(|s| s.loss),
        "init_from": args.init_from.as_ref().map(|p| p.display().to_string()),
        "init_record": start_record,
        "guide_weight": args.guide_weight,
        "guide_states_per_task": args.guide_states,
        "guide_space": args.guide_weight.map(|_| args.guide_space),
        "guidance": guidance,
    });
    model
        .info
        .insert(TRAINING_INFO_KEY.into(), record.to_string());
    model.info.insert(
        xflowmp::LIMITS_INFO_KEY.into(),
        serde_json::to_string(&demo_limits)?,
    );
    if let Some(sampler) = inherited_sampler {
        model.info.insert(xflowmp::SAMPLER_INFO_KEY.into(), sampler);
    }
    model.save(&out)?;
    let last = trainer.log().last().map(|s| s.loss).unwrap_or(f64::NAN);
    report(&format!(
        "trained {} steps in {wall:.1} s ({train_time:.1} s of steps over every leg; final loss \
         {last:.4}); weights → {}",
        trainer.step_count(),
        out.display()
    ));
    Ok(out)
}

/// Flow times of the guide states: the guided part of the flow, every 0.1 from the guidance's
/// start `s₀` to 0.9.
fn guide_state_times(start: f64) -> Vec<f64> {
    (0..10)
        .map(|k| 0.1 * k as f64)
        .filter(|&s| s + 1e-9 >= start && s <= 0.9 + 1e-9)
        .collect()
}

/// The guide states of [`TrainOptions::guide_states`]: for each of the (distinct) `tasks`, the
/// planner of `model` on `bench` with its recorded sampler without the guidance draws
/// `per_task` samples (seed `seed + k` for the `k`-th task) and their states at the guided flow
/// times (every 0.1 from the recorded guidance's start `s₀` to 0.9), in model space. The
/// states a guided sampler would bend, so the guide term teaches the field where its own flow
/// goes wrong.
pub fn guide_states(
    bench: Bench,
    model: Model,
    tasks: &[xflowmp_motion::Task],
    per_task: usize,
    seed: u64,
) -> Result<GuideStates> {
    ensure!(per_task > 0, "--guide-states must be at least 1");
    let mut planner = planner_of_model(bench, model, None)?;
    let start = planner
        .settings
        .guidance
        .or_missing("guide states: the weights record no guidance")?
        .start;
    planner.settings.guidance = None;
    let at = guide_state_times(start);
    let (mut rows, mut times, mut of) = (Vec::new(), Vec::new(), Vec::new());
    for (k, task) in tasks.iter().enumerate() {
        for (s, batch) in planner.flow_states(task, per_task, seed.wrapping_add(k as u64), &at)? {
            for i in 0..batch.batch() {
                rows.push(batch.row_vec(i));
                times.push(s as f32);
                of.push(task.clone());
            }
        }
    }
    let layout = planner.state_layout();
    Ok(GuideStates::new(
        MotionBatch::from_rows(layout, &rows)?,
        times,
        of,
    )?)
}

/// `grid` or `spline:K[:p]` (degree 3 unless given); the horizon is checked by the trainer.
pub fn parse_space(s: &str) -> Result<MotionSpace> {
    if s == "grid" {
        return Ok(MotionSpace::Grid);
    }
    let parts: Vec<&str> = s.split(':').collect();
    let number = |t: &str, what: &str| {
        t.parse::<usize>()
            .map_err(|_| BenchError::Invalid(format!("'{s}': {what} '{t}' is not a whole number")))
    };
    match parts.as_slice() {
        ["spline", k] | ["spline", k, ""] => Ok(MotionSpace::Spline(SplineSpace {
            control_points: number(k, "K")?,
            degree: 3,
        })),
        ["spline", k, p] => Ok(MotionSpace::Spline(SplineSpace {
            control_points: number(k, "K")?,
            degree: number(p, "the degree")?,
        })),
        _ => Err(BenchError::Invalid(format!(
            "'{s}': expected grid or spline:K[:p]"
        ))),
    }
}

/// A resumed run trains with the checkpoint's batch size, architecture and seed, so a
/// command line asking for others is refused rather than silently ignored (and wrongly
/// recorded): `--batch` must equal the checkpoint's, `--preset` (when given) must build its
/// architecture, and `--seed` must be its seed.
fn check_resumed(
    t: &Trainer,
    args: &TrainOptions,
    arch: &UNetConfig,
    layout: xflowmp_motion::MotionLayout,
    from: &Path,
) -> Result<()> {
    let cfg = t.config();
    ensure!(
        cfg.batch_size == args.batch,
        "--batch {} differs from the checkpoint's batch size {} ({}): resume with --batch {}, \
         or start a new run (without --resume, or under another --tag)",
        args.batch,
        cfg.batch_size,
        from.display(),
        cfg.batch_size
    );
    if let Some(p) = args.preset {
        ensure!(
            t.arch() == arch,
            "--preset {} does not match the checkpoint's architecture ({}, {}): resume without \
             --preset, or start a new run",
            format!("{p:?}").to_lowercase(),
            preset_name(t.arch(), layout, args.bench.num_classes()),
            from.display()
        );
    }
    ensure!(
        cfg.seed == args.seed,
        "--seed {} differs from the checkpoint's seed {} ({}): resume with --seed {}",
        args.seed,
        cfg.seed,
        from.display(),
        cfg.seed
    );
    ensure!(
        t.space() == args.space,
        "--space {:?} differs from the checkpoint's {:?} ({}): resume with its space",
        args.space,
        t.space(),
        from.display()
    );
    Ok(())
}

/// The preset whose architecture `arch` is, or `custom`.
fn preset_name(arch: &UNetConfig, layout: xflowmp_motion::MotionLayout, classes: usize) -> String {
    [
        ArchPreset::Tiny,
        ArchPreset::Default,
        ArchPreset::Large,
        ArchPreset::Deep,
        ArchPreset::Compact,
    ]
    .into_iter()
    .find(|&p| UNetConfig::preset(p, layout, classes) == *arch)
    .map_or("custom".into(), |p| format!("{p:?}").to_lowercase())
}

/// Where `--snapshot-at` keeps the checkpoint of run `run_name` at `step`.
pub fn snapshot_path(run_dir: &Path, run_name: &str, step: u64) -> PathBuf {
    run_dir.join(format!("{run_name}.step{step}.ckpt.safetensors"))
}

/// The CPU model and core count.
fn machine() -> String {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    format!("{}, {cores} cores", crate::perf::cpu_model())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn train_quietly(args: TrainOptions) -> Result<PathBuf> {
        train(&args, |_| {})
    }

    #[test]
    fn a_validation_model_is_only_for_lasa() {
        for (bench, quick) in [
            (Bench::Rpm, false),
            (Bench::Kinova, false),
            (Bench::Lasa, true),
        ] {
            let mut args = TrainOptions::defaults(bench, Method::Fm, 1);
            args.validation_model = true;
            args.quick = quick;
            let err = train_quietly(args).unwrap_err().to_string();
            assert!(err.contains("--validation-model is for LASA"), "{err}");
        }
    }

    /// Issue 46, cases 5 and 7: `--resume` without a checkpoint says so, and `--resume` with
    /// another `--batch`, `--preset` or `--seed` than the checkpoint's is refused; the record
    /// holds the values the run trained with.
    #[test]
    fn resume_refuses_flags_it_would_ignore() {
        let dir = std::env::temp_dir().join(format!("xflowmp-train-flags-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let tag = format!("flags-{}", std::process::id());
        let args = || {
            let mut a = TrainOptions::defaults(Bench::Rpm, Method::Fm, 2);
            a.quick = true;
            a.preset = Some(ArchPreset::Tiny);
            a.batch = 8;
            a.tag = Some(tag.clone());
            a.out = Some(dir.join("flags.safetensors"));
            a
        };
        let mut first = args();
        first.resume = true;
        let err = crate::error::chain(&train_quietly(first).unwrap_err());
        assert!(err.contains("no checkpoint at"), "{err}");
        train_quietly(args()).unwrap();
        let refused = |edit: &dyn Fn(&mut TrainOptions), needle: &str| {
            let mut a = args();
            a.resume = true;
            a.steps = 3;
            edit(&mut a);
            let err = crate::error::chain(&train_quietly(a).unwrap_err());
            assert!(err.contains(needle), "{err}");
        };
        refused(&|a| a.batch = 16, "--batch 16 differs");
        refused(
            &|a| a.preset = Some(ArchPreset::Default),
            "--preset default does not match",
        );
        refused(&|a| a.seed = 9, "--seed 9 differs");
        let mut ok = args();
        ok.resume = true;
        ok.steps = 3;
        ok.preset = None;
        train_quietly(ok).unwrap();
        let m = xflowmp_nets::Model::load(&dir.join("flags.safetensors")).unwrap();
        let rec: serde_json::Value = serde_json::from_str(&m.info[TRAINING_INFO_KEY]).unwrap();
        assert_eq!(rec["batch"], 8);
        assert_eq!(rec["preset"], "tiny");
        let ckpt = workspace_root()
            .join("target/xflowmp-train")
            .join(format!("rpm-fm-{tag}.ckpt.safetensors"));
        std::fs::remove_file(Trainer::log_path(&ckpt)).ok();
        std::fs::remove_file(ckpt).ok();
        std::fs::remove_dir_all(&dir).ok();
    }

    /// `--init-from` starts from a weights file and records it (its own training record
    /// included) and keeps its sampler; `--guide-weight` takes the guidance from that sampler,
    /// `--guide-states` adds the states of its own flow; flags that cannot work are refused.
    #[test]
    fn a_fine_tune_starts_from_its_weights_and_distils_their_guidance() {
        let dir = std::env::temp_dir().join(format!("xflowmp-train-init-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let args = |tag: &str, out: &str| {
            let mut a = TrainOptions::defaults(Bench::Rpm, Method::XFlowMp, 2);
            a.quick = true;
            a.preset = Some(ArchPreset::Tiny);
            a.batch = 8;
            a.tag = Some(format!("{tag}-{}", std::process::id()));
            a.out = Some(dir.join(out));
            a
        };
        let start = train_quietly(args("init-start", "start.safetensors")).unwrap();
        // Without a recorded sampler there is no guidance to distil.
        let mut guided = args("init-guided", "guided.safetensors");
        guided.init_from = Some(start.clone());
        guided.guide_weight = Some(1.0);
        let err = crate::error::chain(&train_quietly(guided.clone()).unwrap_err());
        assert!(err.contains("record no sampler"), "{err}");
        // Record one, with guidance, in the start weights.
        let mut model = Model::load(&start).unwrap();
        let sampler = xflowmp::SamplerSettings {
            solver: xflowmp_integrate::SolverConfig::Euler { steps: 4 },
            guidance: Some(xflowmp::Guidance {
                start: 0.5,
                strength: 1.0,
                clearance: 0.03,
                smoothing: 4.0,
                iterations: 2,
                stride: 1,
            }),
            ..xflowmp::SamplerSettings::default()
        };
        let sampler_json = serde_json::to_string(&sampler).unwrap();
        model
            .info
            .insert(xflowmp::SAMPLER_INFO_KEY.into(), sampler_json.clone());
        model.save(&start).unwrap();
        guided.guide_states = Some(1);
        let out = train_quietly(guided).unwrap();
        let tuned = Model::load(&out).unwrap();
        assert_eq!(tuned.info[xflowmp::SAMPLER_INFO_KEY], sampler_json);
        let rec: serde_json::Value = serde_json::from_str(&tuned.info[TRAINING_INFO_KEY]).unwrap();
        assert_eq!(rec["init_from"], start.display().to_string());
        assert_eq!(rec["init_record"]["steps"], 2);
        assert_eq!(rec["guide_weight"], 1.0);
        assert_eq!(rec["guide_states_per_task"], 1);
        assert_eq!(rec["guidance"]["smoothing"], 4.0);
        // Refused: guide states without a guide weight, and a fine-tune that also resumes.
        let mut states_alone = args("init-states", "states.safetensors");
        states_alone.guide_states = Some(1);
        let err = train_quietly(states_alone).unwrap_err().to_string();
        assert!(err.contains("--guide-states needs --guide-weight"), "{err}");
        let mut both = args("init-start", "both.safetensors");
        both.init_from = Some(start.clone());
        both.resume = true;
        both.steps = 3;
        let err = crate::error::chain(&train_quietly(both).unwrap_err());
        assert!(err.contains("--init-from starts a new run"), "{err}");
        let run_dir = workspace_root().join("target/xflowmp-train");
        for tag in ["init-start", "init-guided"] {
            let ckpt = run_dir.join(format!(
                "rpm-xflowmp-{tag}-{}.ckpt.safetensors",
                std::process::id()
            ));
            std::fs::remove_file(Trainer::log_path(&ckpt)).ok();
            std::fs::remove_file(ckpt).ok();
        }
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_run_branched_from_a_snapshot_is_the_run_that_never_stopped() {
        let dir = std::env::temp_dir().join(format!("xflowmp-train-snap-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let run = |tag: &str, out: &str| {
            let mut args = TrainOptions::defaults(Bench::Rpm, Method::XFlowMp, 6);
            args.quick = true;
            args.preset = Some(ArchPreset::Tiny);
            args.batch = 8;
            args.tag = Some(format!("{tag}-{}", std::process::id()));
            args.out = Some(dir.join(out));
            args
        };
        // Six steps in one run, keeping the step-3 checkpoint...
        let mut whole = run("snap-whole", "whole.safetensors");
        whole.snapshot_at = Some(3);
        train_quietly(whole).unwrap();
        let run_dir = workspace_root().join("target/xflowmp-train");
        let whole_name = format!("rpm-xflowmp-snap-whole-{}", std::process::id());
        let snapshot = snapshot_path(&run_dir, &whole_name, 3);
        assert_eq!(Trainer::resume(&snapshot).unwrap().step_count(), 3);
        // ...and a second run under another name continued from that snapshot.
        let mut branch = run("snap-branch", "branch.safetensors");
        branch.resume = true;
        branch.resume_from = Some(snapshot.clone());
        train_quietly(branch).unwrap();
        let load = |f: &str| xflowmp_nets::Model::load(&dir.join(f)).unwrap();
        let (a, b) = (load("whole.safetensors"), load("branch.safetensors"));
        assert_eq!(
            a.field.params(),
            b.field.params(),
            "EMA field weights differ"
        );
        assert_eq!(
            a.score.as_ref().unwrap().params(),
            b.score.as_ref().unwrap().params()
        );
        // A snapshot outside the run's steps is refused before training.
        let mut late = run("snap-late", "late.safetensors");
        late.snapshot_at = Some(6);
        let err = train_quietly(late).unwrap_err().to_string();
        assert!(err.contains("--snapshot-at 6"), "{err}");
        for name in [
            whole_name,
            format!("rpm-xflowmp-snap-branch-{}", std::process::id()),
        ] {
            let ckpt = run_dir.join(format!("{name}.ckpt.safetensors"));
            std::fs::remove_file(Trainer::log_path(&ckpt)).ok();
            std::fs::remove_file(ckpt).ok();
        }
        std::fs::remove_file(Trainer::log_path(&snapshot)).ok();
        std::fs::remove_file(snapshot).ok();
        std::fs::remove_dir_all(&dir).ok();
    }
}
