//! `cargo xtask train`: trains the field (and score) networks of one method on one benchmark.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use xflowmp_bridge::{Bridge, Coupling, CouplingScope, FieldParam, Method, DATA_PARAM_GAP};
use xflowmp_motion::{ChannelScale, MotionSpace, SplineCodec, SplineSpace};
use xflowmp_nets::{
    AdamConfig, ArchPreset, LrSchedule, MemorySource, TrainConfig, Trainer, UNetConfig,
};

use crate::bench::{shipped_weights, workspace_root, Bench};

/// Margin over the demonstrations' largest |q̃'| and |q̃''| of the recorded limits.
pub const DEMO_LIMIT_MARGIN: f64 = 1.25;

/// Info key of the weights' training record (the command's settings, the data set's config,
/// the machine), written by `train` and read by `ablate` to check what a model has seen.
pub const TRAINING_INFO_KEY: &str = "xflowmp.training";

/// Runs of motions of one task per minibatch when the coupling pairs within tasks.
pub const TASK_SCOPED_MOTIONS_PER_TASK: usize = 8;

/// Options of `train`.
#[derive(Debug, clap::Args)]
pub struct TrainArgs {
    /// Benchmark.
    #[arg(long, value_enum, default_value = "rpm")]
    pub bench: Bench,
    /// Method: fm, otcfm, si or xflowmp.
    #[arg(long, default_value = "xflowmp")]
    pub method: Method,
    /// Total optimiser steps (a resumed run continues to this count).
    #[arg(long, default_value_t = 3000)]
    pub steps: u64,
    /// Minibatch size.
    #[arg(long, default_value_t = 32)]
    pub batch: usize,
    /// Architecture preset: tiny, default, large, deep or compact (default: the benchmark's, see
    /// `Bench::default_preset`).
    #[arg(long)]
    pub preset: Option<ArchPreset>,
    /// XFlowMP's σ (ignored by the baselines). The SPEC's default is 1.0; 0.1 is what the shipped
    /// weights use: at σ = 1 the Brownian-bridge term σ̇_s ε of the drift target has variance
    /// ≈ 4.8 σ² per element averaged over s and dominated the field loss (batch means 1.6–11 at
    /// 9000 steps); σ = 0.1 reached in 2000 steps the raw-sample TJ that σ = 1 had at 9000.
    #[arg(long, default_value_t = 0.1)]
    pub sigma: f64,
    /// XFlowMP's interpolant order k (ignored by the baselines). The paper's is 3
    /// (`xflowmp_bridge::XFLOWMP_DEFAULT_ORDER`); 1 is what the shipped weights use: at 20000
    /// RobotPointMass steps it had validation MMD 0.837 against k = 3's 0.912 (raw 0.994
    /// against 1.093; `docs/results-history.md`), and its linear position path is exact for a
    /// fixed-step Euler step where order 3's is stiff near s = 1.
    #[arg(long, default_value_t = 1)]
    pub order: u8,
    /// Seed of initialisation and batches.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Continue from the checkpoint.
    #[arg(long)]
    pub resume: bool,
    /// With `--resume`: continue from this checkpoint (e.g. a `--snapshot-at` copy of another
    /// run) instead of the run's own; checkpoints and loss log are then written under this
    /// run's name. So one prefix trains several lengths: the run to 20000 steps cooled down
    /// from 15000 keeps a snapshot at 15000, and `--resume --resume-from SNAPSHOT --steps 25000
    /// --lr-cooldown-from 20000 --tag …` branches the 25000-step model from it, bit for bit the
    /// run that never stopped.
    #[arg(long, requires = "resume")]
    pub resume_from: Option<PathBuf>,
    /// Also keep the checkpoint as it stands after this many steps, as
    /// `<run>.step<N>.ckpt.safetensors` beside the run's checkpoint (with its loss log), for
    /// `--resume-from`.
    #[arg(long)]
    pub snapshot_at: Option<u64>,
    /// Use the small smoke-test dataset.
    #[arg(long)]
    pub quick: bool,
    /// LASA only: train on the validation split's training set (demos 0–4 of each shape;
    /// `LasaConfig::validation`), for settings that need a model which has not seen the
    /// validation demonstrations, such as the training length (`ablate --bench lasa --weights
    /// …`). Default output `target/xflowmp-train/lasa-<method>[-<tag>]-validation.safetensors`.
    #[arg(long)]
    pub validation_model: bool,
    /// Where to write the EMA weights (default: fixtures/weights/<bench>-<method>.safetensors).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Name suffix of the checkpoint, to keep experiments apart
    /// (`target/xflowmp-train/<bench>-<method>[-<tag>].ckpt.safetensors`).
    #[arg(long)]
    pub tag: Option<String>,
    /// What the field network outputs: `data` (x̂1, mapped to the drift; see
    /// `xflowmp_bridge::prediction`) or `velocity` (the drift itself).
    #[arg(long, default_value = "velocity")]
    pub param: String,
    /// Override the method's coupling, as JSON: '{"kind":"independent"}', '{"kind":"exact_ot"}'
    /// or '{"kind":"sinkhorn","reg":0.02}' (default: the method's, SPEC §3).
    #[arg(long)]
    pub coupling: Option<String>,
    /// Which rows the coupling may pair: `batch` (any, as torchcfm does) or `task` (only motions
    /// of the same task, so the training noise given a task stays N(0, I); see
    /// `xflowmp_bridge::CouplingScope`). Default: the method's (XFlowMP `task`, baselines
    /// `batch`).
    #[arg(long)]
    pub coupling_scope: Option<CouplingScope>,
    /// Draw minibatches in runs of this many motions of one task (1: uniformly over motions).
    /// A task-scoped coupling pairs nothing unless a batch holds several motions of a task.
    /// Default: 8 for a task-scoped coupling (4 tasks a batch of 32; 4 and 8 measured alike on
    /// validation), else 1.
    #[arg(long)]
    pub motions_per_task: Option<usize>,
    /// The space the networks learn in: `grid` (the `L·3d` motion itself, the paper's) or
    /// `spline:K[:p]`, the states `[c, G1 c, G2 c]` of a clamped uniform B-spline of `K`
    /// control points and degree `p` (default 3) on `K` points (`xflowmp_motion::SplineCodec`;
    /// `cargo xtask spline-fit` measures the fit error of each `K` on the training experts).
    #[arg(long, default_value = "grid", value_parser = parse_space)]
    pub space: MotionSpace,
    /// Adam learning rate (1e-3 halved the field loss at 500 steps against 2e-4 and denoised
    /// better at 1000 steps than 2e-4 at 2000: `examples/denoise_probe.rs`).
    #[arg(long, default_value_t = 1e-3)]
    pub lr: f64,
    /// Cool the learning rate down linearly from this step to zero at `--steps` (the
    /// warm-up–stable–decay schedule without warm-up; `xflowmp_nets::LrSchedule`). With
    /// `--resume`, a constant-rate checkpoint is cooled down from where it stands.
    #[arg(long)]
    pub lr_cooldown_from: Option<u64>,
}

impl TrainArgs {
    /// The command-line defaults for one benchmark, method and step count.
    pub fn defaults(bench: Bench, method: Method, steps: u64) -> Self {
        use clap::Parser;
        #[derive(clap::Parser)]
        struct Wrapper {
            #[command(flatten)]
            args: TrainArgs,
        }
        let mut args = Wrapper::parse_from(["train"]).args;
        args.bench = bench;
        args.method = method;
        args.steps = steps;
        args
    }
}

pub fn run(args: TrainArgs) -> anyhow::Result<()> {
    let data = if args.validation_model {
        anyhow::ensure!(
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
    eprintln!("channel scales (q, q̇, q̈): {:?}", scale.scale);
    eprintln!(
        "{}: {} training motions of L = {}, d = {}; the networks learn {:?} states of {} points",
        args.bench.key(),
        motions.batch(),
        grid.len,
        grid.dof,
        args.space,
        layout.len
    );
    let param = match args.param.as_str() {
        "data" => FieldParam::Data {
            gap: DATA_PARAM_GAP,
        },
        "velocity" => FieldParam::Velocity,
        other => anyhow::bail!("--param '{other}': expected data or velocity"),
    };
    let mut bridge = match args.method {
        Method::XFlowMp => Bridge::xflowmp(args.sigma, args.order)?,
        m => Bridge::preset(m),
    }
    .with_field_param(param)?;
    if let Some(scope) = args.coupling_scope {
        bridge = bridge.with_coupling_scope(scope);
    }
    if let Some(json) = &args.coupling {
        bridge.coupling = serde_json::from_str::<Coupling>(json)
            .with_context(|| format!("--coupling '{json}'"))?;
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
    std::fs::create_dir_all(ckpt.parent().context("checkpoint path has no folder")?)?;
    let mut trainer = if args.resume {
        let from = args.resume_from.as_deref().unwrap_or(&ckpt);
        let t =
            Trainer::resume(from).with_context(|| format!("resuming from {}", from.display()))?;
        check_resumed(&t, &args, &arch, layout, from)?;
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
    // From the trainer's bridge: a resumed run keeps the checkpoint's coupling scope.
    let motions_per_task = args
        .motions_per_task
        .unwrap_or(match trainer.bridge().coupling_scope {
            CouplingScope::Task => TASK_SCOPED_MOTIONS_PER_TASK,
            CouplingScope::Batch => 1,
        });
    let mut source = MemorySource::new(motions, tasks)?.with_motions_per_task(motions_per_task)?;
    eprintln!(
        "{} tasks; coupling {:?} {}; minibatches in runs of up to {motions_per_task} motions of a task",
        source.task_count(),
        trainer.bridge().coupling,
        match trainer.bridge().coupling_scope {
            CouplingScope::Task => "within each task",
            CouplingScope::Batch => "batch-wide",
        }
    );
    let t0 = Instant::now();
    if let Some(at) = args.snapshot_at {
        anyhow::ensure!(
            trainer.step_count() < at && at < args.steps,
            "--snapshot-at {at} is not between the run's current step {} and its end {}",
            trainer.step_count(),
            args.steps
        );
        // Two legs of one trainer are one run: the state, RNG included, carries over.
        trainer.train_until(&mut source, at, Some(&ckpt))?;
        let snapshot = snapshot_path(&run_dir, &run_name, at);
        trainer.save_checkpoint(&snapshot)?;
        eprintln!("step {at} snapshot → {}", snapshot.display());
    }
    trainer.train_until(&mut source, args.steps, Some(&ckpt))?;
    let out = args.out.unwrap_or_else(|| {
        if args.validation_model {
            run_dir.join(format!("{run_name}.safetensors"))
        } else {
            shipped_weights(args.bench, args.method)
        }
    });
    if let Some(dir) = out.parent() {
        std::fs::create_dir_all(dir)?;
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
    });
    model
        .info
        .insert(TRAINING_INFO_KEY.into(), record.to_string());
    model.info.insert(
        xflowmp::LIMITS_INFO_KEY.into(),
        serde_json::to_string(&demo_limits)?,
    );
    model.save(&out)?;
    let last = trainer.log().last().map(|s| s.loss).unwrap_or(f64::NAN);
    eprintln!(
        "trained {} steps in {wall:.1} s ({train_time:.1} s of steps over every leg; final loss \
         {last:.4}); weights → {}",
        trainer.step_count(),
        out.display()
    );
    Ok(())
}

/// `grid` or `spline:K[:p]` (degree 3 unless given); the horizon is checked by the trainer.
fn parse_space(s: &str) -> Result<MotionSpace, String> {
    if s == "grid" {
        return Ok(MotionSpace::Grid);
    }
    let parts: Vec<&str> = s.split(':').collect();
    let number = |t: &str, what: &str| {
        t.parse::<usize>()
            .map_err(|_| format!("'{s}': {what} '{t}' is not a whole number"))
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
        _ => Err(format!("'{s}': expected grid or spline:K[:p]")),
    }
}

/// A resumed run trains with the checkpoint's batch size, architecture and seed, so a
/// command line asking for others is refused rather than silently ignored (and wrongly
/// recorded): `--batch` must equal the checkpoint's, `--preset` (when given) must build its
/// architecture, and `--seed` must be its seed.
fn check_resumed(
    t: &Trainer,
    args: &TrainArgs,
    arch: &UNetConfig,
    layout: xflowmp_motion::MotionLayout,
    from: &Path,
) -> anyhow::Result<()> {
    let cfg = t.config();
    anyhow::ensure!(
        cfg.batch_size == args.batch,
        "--batch {} differs from the checkpoint's batch size {} ({}): resume with --batch {}, \
         or start a new run (without --resume, or under another --tag)",
        args.batch,
        cfg.batch_size,
        from.display(),
        cfg.batch_size
    );
    if let Some(p) = args.preset {
        anyhow::ensure!(
            t.arch() == arch,
            "--preset {} does not match the checkpoint's architecture ({}, {}): resume without \
             --preset, or start a new run",
            format!("{p:?}").to_lowercase(),
            preset_name(t.arch(), layout, args.bench.num_classes()),
            from.display()
        );
    }
    anyhow::ensure!(
        cfg.seed == args.seed,
        "--seed {} differs from the checkpoint's seed {} ({}): resume with --seed {}",
        args.seed,
        cfg.seed,
        from.display(),
        cfg.seed
    );
    anyhow::ensure!(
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

    #[test]
    fn a_validation_model_is_only_for_lasa() {
        for (bench, quick) in [
            (Bench::Rpm, false),
            (Bench::Kinova, false),
            (Bench::Lasa, true),
        ] {
            let mut args = TrainArgs::defaults(bench, Method::Fm, 1);
            args.validation_model = true;
            args.quick = quick;
            let err = run(args).unwrap_err().to_string();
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
            let mut a = TrainArgs::defaults(Bench::Rpm, Method::Fm, 2);
            a.quick = true;
            a.preset = Some(ArchPreset::Tiny);
            a.batch = 8;
            a.tag = Some(tag.clone());
            a.out = Some(dir.join("flags.safetensors"));
            a
        };
        let mut first = args();
        first.resume = true;
        let err = format!("{:#}", run(first).unwrap_err());
        assert!(err.contains("no checkpoint at"), "{err}");
        run(args()).unwrap();
        let refused = |edit: &dyn Fn(&mut TrainArgs), needle: &str| {
            let mut a = args();
            a.resume = true;
            a.steps = 3;
            edit(&mut a);
            let err = format!("{:#}", run(a).unwrap_err());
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
        run(ok).unwrap();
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

    #[test]
    fn a_run_branched_from_a_snapshot_is_the_run_that_never_stopped() {
        let dir = std::env::temp_dir().join(format!("xflowmp-train-snap-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let run = |tag: &str, out: &str| {
            let mut args = TrainArgs::defaults(Bench::Rpm, Method::XFlowMp, 6);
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
        super::run(whole).unwrap();
        let run_dir = workspace_root().join("target/xflowmp-train");
        let whole_name = format!("rpm-xflowmp-snap-whole-{}", std::process::id());
        let snapshot = snapshot_path(&run_dir, &whole_name, 3);
        assert_eq!(Trainer::resume(&snapshot).unwrap().step_count(), 3);
        // ...and a second run under another name continued from that snapshot.
        let mut branch = run("snap-branch", "branch.safetensors");
        branch.resume = true;
        branch.resume_from = Some(snapshot.clone());
        super::run(branch).unwrap();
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
        let err = super::run(late).unwrap_err().to_string();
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
