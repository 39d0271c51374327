//! Reflow (Liu et al. 2023, "Flow straight and fast"): a student field trained on a teacher's
//! own flow pairs, so that a solver of fewer steps reaches the teacher's ends.
//!
//! For every training task `𝒯` the teacher's planner draws starting states `z0 = τ z`,
//! `z ~ N(0, I)`, and integrates them with its recorded sampler, guidance included unless
//! switched off, to `z1` ([`xflowmp::Planner::flow_pairs`], model space). The student is
//! flow matching on the straight line between each pair,
//!
//! ```text
//! x_s = (1 − (1 − σ_min) s) z0 + s z1,    u = z1 − (1 − σ_min) z0,
//! ```
//!
//! with no coupling: the pairs are given ([`xflowmp_nets::PairedSource`]). A field that fits
//! these lines carries `z0` to `z1` along nearly straight paths, where one Euler step is
//! already exact, and, trained on guided ends, it has learnt what the guidance pushed. The
//! student starts from the teacher's field weights ([`Trainer::with_field_weights`]), keeps its
//! architecture, space, normaliser and channel scales, and records the teacher's sampler with
//! the student's solver and without a score term.

use std::path::{Path, PathBuf};
use std::time::Instant;

use xflowmp::{DriftForm, SAMPLER_INFO_KEY};
use xflowmp_bridge::{Bridge, Method};
use xflowmp_integrate::SolverConfig;
use xflowmp_motion::{MotionBatch, Task};
use xflowmp_nets::{AdamConfig, LrSchedule, Model, PairedSource, TrainConfig, Trainer};

use crate::benchmark::{recorded_planner, workspace_root, Bench, TRAINING_INFO_KEY};
use crate::error::{create_dir_all, ensure, OptionExt, Result, ResultExt};

/// What [`reflow`] trains, as `cargo xtask reflow`'s options give it.
#[derive(Debug, Clone, PartialEq)]
pub struct ReflowOptions {
    /// The teacher's weights file (its training record names the benchmark).
    pub teacher: PathBuf,
    /// Pairs drawn per training task.
    pub pairs_per_task: usize,
    /// Whether the pairs' ends are the guided ones (the teacher's recorded guidance); `false`
    /// integrates the teacher's field alone.
    pub guided: bool,
    /// Training steps of the student.
    pub steps: u64,
    /// Cool the learning rate down linearly to zero from this step.
    pub lr_cooldown_from: Option<u64>,
    /// Minibatch size.
    pub batch: usize,
    /// Adam's learning rate.
    pub lr: f64,
    /// Seed of the pairs and of the training run.
    pub seed: u64,
    /// The solver the student records for sampling.
    pub solver: SolverConfig,
    /// Where the student's EMA weights go.
    pub out: PathBuf,
}

/// The pairs of a teacher's flow over `tasks`: `per_task` of each, the planner seeded with
/// `seed + k` for task `k`, as `(starts, ends, tasks)` in the teacher's model space.
pub fn teacher_pairs(
    planner: &mut xflowmp::Planner,
    tasks: &[Task],
    per_task: usize,
    seed: u64,
) -> Result<(MotionBatch, MotionBatch, Vec<Task>)> {
    ensure!(per_task > 0, "pairs per task must be at least 1");
    ensure!(!tasks.is_empty(), "no training tasks to draw pairs for");
    let (mut starts, mut ends, mut of) = (Vec::new(), Vec::new(), Vec::new());
    for (k, task) in tasks.iter().enumerate() {
        let (z0, z1) = planner
            .flow_pairs(task, per_task, seed.wrapping_add(k as u64))
            .with_context(|| format!("pairs of training task {k}"))?;
        for i in 0..per_task {
            starts.push(z0.row_vec(i));
            ends.push(z1.row_vec(i));
            of.push(task.clone());
        }
    }
    let layout = planner.state_layout();
    Ok((
        MotionBatch::from_rows(layout, &starts)?,
        MotionBatch::from_rows(layout, &ends)?,
        of,
    ))
}

/// Trains the reflow student of `opts.teacher` on its benchmark's training tasks and writes
/// it to `opts.out`, with a training record (`"command": "cargo xtask reflow"`, the teacher,
/// the pairs) and the teacher's sampler with `opts.solver` and the probability-flow form.
/// `report` receives progress lines.
pub fn reflow(opts: &ReflowOptions, mut report: impl FnMut(&str)) -> Result<PathBuf> {
    ensure!(opts.steps > 0, "--steps must be at least 1");
    let teacher = Model::load(&opts.teacher)
        .with_context(|| format!("loading {}", opts.teacher.display()))?;
    let bench = Bench::recorded_in(&teacher)?
        .or_missing("the teacher's training record names no benchmark")?;
    let mut planner = recorded_planner(&opts.teacher)?;
    if !opts.guided {
        planner.settings.guidance = None;
    }
    let data = bench.dataset(false)?;
    let tasks: Vec<Task> = data.train.by_task().into_iter().map(|g| g.task).collect();
    let t0 = Instant::now();
    let (starts, ends, pair_tasks) =
        teacher_pairs(&mut planner, &tasks, opts.pairs_per_task, opts.seed)?;
    let pairs_s = t0.elapsed().as_secs_f64();
    report(&format!(
        "{}: {} pairs of {} training tasks from {} ({}guided, {:?}) in {pairs_s:.1} s",
        bench.key(),
        ends.batch(),
        tasks.len(),
        opts.teacher.display(),
        if opts.guided { "" } else { "un" },
        planner.settings.solver,
    ));

    let layout = ends.layout();
    let bridge = Bridge::preset(Method::Fm).with_field_param(teacher.bridge.field_param)?;
    let cfg = TrainConfig {
        batch_size: opts.batch,
        seed: opts.seed,
        checkpoint_every: 500,
        adam: AdamConfig {
            lr: opts.lr,
            ..AdamConfig::default()
        },
        ..TrainConfig::default()
    };
    let mut trainer = Trainer::new(
        teacher.field.config(),
        bridge,
        layout,
        teacher.normaliser.clone(),
        cfg,
    )?
    .with_channel_scale(teacher.channel_scale)
    .with_space(teacher.space, teacher.layout)?
    .with_field_weights(&teacher.field)?;
    if let Some(from) = opts.lr_cooldown_from {
        trainer = trainer.with_lr_schedule(LrSchedule::Cooldown {
            from,
            to: opts.steps,
        })?;
    }
    let mut source = PairedSource::new(starts, ends, pair_tasks)?;
    let ckpt = run_checkpoint(bench, &opts.out);
    if let Some(dir) = ckpt.parent() {
        create_dir_all(dir)?;
    }
    let t1 = Instant::now();
    trainer.train_until(&mut source, opts.steps, Some(&ckpt))?;
    let wall = t1.elapsed().as_secs_f64();

    let mut student = trainer.ema_model()?;
    student.info = teacher.info.clone();
    let mut settings = planner.settings.clone();
    settings.solver = opts.solver;
    settings.form = DriftForm::ProbabilityFlow;
    student
        .info
        .insert(SAMPLER_INFO_KEY.into(), serde_json::to_string(&settings)?);
    let record = serde_json::json!({
        "command": "cargo xtask reflow",
        "bench": bench.key(),
        "method": "reflow",
        "teacher": opts.teacher.display().to_string(),
        "pairs": source.len(),
        "pairs_per_task": opts.pairs_per_task,
        "guided_pairs": opts.guided,
        "pairs_s": pairs_s,
        "steps": trainer.step_count(),
        "batch": opts.batch,
        "lr": opts.lr,
        "lr_schedule": trainer.config().lr_schedule,
        "seed": opts.seed,
        "wall_time_s": wall,
        "threads": rayon::current_num_threads(),
        "final_loss": trainer.log().last().map(|s| s.loss),
    });
    student
        .info
        .insert(TRAINING_INFO_KEY.into(), record.to_string());
    if let Some(dir) = opts.out.parent() {
        create_dir_all(dir)?;
    }
    student.save(&opts.out)?;
    report(&format!(
        "trained {} steps in {wall:.1} s (final loss {:.4}); student → {}",
        trainer.step_count(),
        trainer.log().last().map_or(f64::NAN, |s| s.loss),
        opts.out.display()
    ));
    Ok(opts.out.clone())
}

/// The student's checkpoint: `target/xflowmp-train/<bench>-reflow-<out stem>.ckpt.safetensors`.
fn run_checkpoint(bench: Bench, out: &Path) -> PathBuf {
    let stem = out
        .file_stem()
        .map_or("student".into(), |s| s.to_string_lossy().into_owned());
    workspace_root()
        .join("target/xflowmp-train")
        .join(format!("{}-reflow-{stem}.ckpt.safetensors", bench.key()))
}
