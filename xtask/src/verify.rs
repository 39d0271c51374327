//! `cargo xtask verify`: the evaluation protocol of SPEC §9 on the held-out test tasks, for every
//! method whose weights exist, written to `target/verify/results.json` and `docs/results.md`.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::Context;
use serde::Serialize;
use statrs::distribution::ContinuousCDF as _;
use xflowmp::Planner;
use xflowmp_bridge::Method;
use xflowmp_eval::{energy, jerkiness, mmd_terms, Stats};

use crate::bench::{file_label, load_planner, shipped_weights, workspace_root, Bench, SamplerArgs};
use crate::sample::write_atomic;

/// Options of `verify`.
#[derive(Debug, clap::Args)]
pub struct VerifyArgs {
    /// Benchmarks (default: all three). docs/results.md is written only by a run of all three;
    /// a run of some writes its table to target/verify/results.md.
    #[arg(long, value_enum)]
    pub bench: Vec<Bench>,
    /// Test tasks per benchmark (default: every held-out test task: RobotPointMass 20, LASA 30,
    /// Kinova 12). Ten tasks could not tell most methods apart (FM's lead over XFlowMP on
    /// RobotPointMass was once a tie over 10 tasks and significant over 20).
    #[arg(long)]
    pub tasks: Option<usize>,
    /// Samples per task.
    #[arg(long, default_value_t = 25)]
    pub n: usize,
    /// Fewer tasks (3) and samples (8), for a smoke run; results are not written to docs/.
    #[arg(long)]
    pub quick: bool,
    /// Train every selected method afresh (`cargo xtask train` with its defaults) into the
    /// shipped weights' place before evaluating.
    #[arg(long)]
    pub retrain: bool,
    /// Steps per method for `--retrain`.
    #[arg(long, default_value_t = 4000)]
    pub retrain_steps: u64,
    /// Methods (default: all four).
    #[arg(long)]
    pub method: Vec<Method>,
    /// Folder of `<bench>-<method>.safetensors` files to evaluate instead of the shipped
    /// `fixtures/weights/` (your own training runs, other seeds). The table then goes to
    /// target/verify/results.md, and docs/ and its figures are left alone.
    #[arg(long, conflicts_with = "retrain")]
    pub weights_dir: Option<PathBuf>,
    #[command(flatten)]
    pub sampler: SamplerArgs,
}

impl VerifyArgs {
    /// The weights file `verify` evaluates for `bench` and `method`.
    fn weights(&self, bench: Bench, method: Method) -> PathBuf {
        match &self.weights_dir {
            Some(dir) => dir.join(format!("{}-{}.safetensors", bench.key(), method.key())),
            None => shipped_weights(bench, method),
        }
    }
}

/// One row of `results.json` (the schema of the planner issue; the stage metrics are
/// flattened into it).
#[derive(Debug, Clone, Default, Serialize, serde::Deserialize)]
pub struct MethodResult {
    /// MMD, TJ, EC and feasibility of the final motions (after projection and repair).
    #[serde(flatten)]
    pub metrics: StageMetrics,
    pub tasks_total: usize,
    pub sample_success_rate_raw: f64,
    /// Share of all samples drawn that succeed only thanks to the repair (a subset of
    /// `sample_success_rate`); beyond the issue's schema, so the repair's part is visible.
    pub sample_repaired_rate: f64,
    pub goal_error_max: f64,
    pub plan_time_median_s: f64,
    pub plan_time_std_s: f64,
    pub threads: usize,
    /// The same metrics before the repair (beyond the issue's schema): after integration,
    /// endpoints and the dynamic-limit projection. That is the paper's protocol, which has no
    /// repair step, and the part of the result that is the networks' own (the repair is the
    /// same for every method).
    pub without_repair: StageMetrics,
    /// With guidance on: the same planner with guidance off on the same tasks and noise, its
    /// motions before repair (the paper's unguided protocol) and its plan time, so the
    /// guidance's gain and cost come from one run. `None` when the sampler is unguided
    /// (`without_repair` is then that stage).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub unguided: Option<UnguidedStage>,
}

/// The unguided planner's stage beside a guided one ([`MethodResult::unguided`]).
#[derive(Debug, Clone, Default, Serialize, serde::Deserialize)]
pub struct UnguidedStage {
    /// Metrics of the unguided motions after integration, endpoints and projection.
    pub before_repair: StageMetrics,
    /// Median wall time of the unguided plan (everything included), seconds.
    pub plan_time_median_s: f64,
}

/// SPEC §9's quality and feasibility metrics of the motions at one stage of the planner.
#[derive(Debug, Clone, Default, Serialize, serde::Deserialize)]
pub struct StageMetrics {
    pub mmd: f64,
    pub tj_mean: f64,
    pub tj_std: f64,
    pub ec_mean: f64,
    pub ec_std: f64,
    pub tasks_feasible: usize,
    pub sample_success_rate: f64,
    /// Per test task (in order): MMD and the mean TJ and EC of its samples. Every method is
    /// evaluated on the same tasks, so the claims compare methods task by task (paired).
    pub per_task: PerTask,
}

/// Per-task values of one stage's metrics (beyond the issue's schema).
#[derive(Debug, Clone, Default, Serialize, serde::Deserialize)]
pub struct PerTask {
    /// Each task's [`task_id`], so runs compared task by task can be checked to hold the same
    /// tasks, not just as many. Empty in results files of older versions.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub task_ids: Vec<String>,
    pub mmd: Vec<f64>,
    pub tj_mean: Vec<f64>,
    pub ec_mean: Vec<f64>,
    /// The MMD's kernel means ([`xflowmp_eval::MmdTerms`]; `mmd = generated − 2 cross +
    /// reference`), to tell a method whose samples spread more from one that misses the
    /// experts. Empty in results files of older versions.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub mmd_generated: Vec<f64>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub mmd_cross: Vec<f64>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub mmd_reference: Vec<f64>,
}

impl StageMetrics {
    /// The mean over training seeds of one method's `stages`, measured on the same tasks in
    /// the same order: every value `x̄ = Σ_s x_s / S` and every per-task value
    /// `x̄_k = Σ_s x_{s,k} / S`, except `tasks_feasible`, the fewest any seed had (a count of
    /// tasks is not averaged). The standard deviations are averaged too, so `tj_std` is the
    /// mean spread within a seed, not that of the pooled samples. `None` when `stages` is empty,
    /// their per-task lists differ in length, or their task ids differ (where every stage has
    /// them).
    pub fn seed_mean(stages: &[&StageMetrics]) -> Option<StageMetrics> {
        let first = stages.first()?;
        let ids = &first.per_task.task_ids;
        let every_has_ids = stages.iter().all(|s| !s.per_task.task_ids.is_empty());
        if every_has_ids && stages.iter().any(|s| &s.per_task.task_ids != ids) {
            return None;
        }
        let seeds = stages.len() as f64;
        let mean = |value: fn(&StageMetrics) -> f64| -> f64 {
            stages.iter().map(|s| value(s)).sum::<f64>() / seeds
        };
        let per_task_mean = |values: fn(&StageMetrics) -> &[f64]| -> Option<Vec<f64>> {
            let tasks = values(first).len();
            if stages.iter().any(|s| values(s).len() != tasks) {
                return None;
            }
            Some(
                (0..tasks)
                    .map(|k| stages.iter().map(|s| values(s)[k]).sum::<f64>() / seeds)
                    .collect(),
            )
        };
        Some(StageMetrics {
            mmd: mean(|s| s.mmd),
            tj_mean: mean(|s| s.tj_mean),
            tj_std: mean(|s| s.tj_std),
            ec_mean: mean(|s| s.ec_mean),
            ec_std: mean(|s| s.ec_std),
            tasks_feasible: stages.iter().map(|s| s.tasks_feasible).min()?,
            sample_success_rate: mean(|s| s.sample_success_rate),
            per_task: PerTask {
                task_ids: if every_has_ids {
                    ids.clone()
                } else {
                    Vec::new()
                },
                mmd: per_task_mean(|s| &s.per_task.mmd)?,
                tj_mean: per_task_mean(|s| &s.per_task.tj_mean)?,
                ec_mean: per_task_mean(|s| &s.per_task.ec_mean)?,
                // Optional: empty unless every seed's file has them.
                mmd_generated: per_task_mean(|s| &s.per_task.mmd_generated).unwrap_or_default(),
                mmd_cross: per_task_mean(|s| &s.per_task.mmd_cross).unwrap_or_default(),
                mmd_reference: per_task_mean(|s| &s.per_task.mmd_reference).unwrap_or_default(),
            },
        })
    }
}

/// A task's identity in `results.json`: `"{index}:{hash}"`, its index in its split and the
/// 64-bit FNV-1a hash of the bits of its start and goal (f32) and its class id. Two runs can
/// have as many tasks and not the same ones (LASA's validation and test splits both have 30).
/// FNV-1a is written out because std's `DefaultHasher` is not promised to hash alike across
/// Rust releases, and stored ids must stay comparable.
pub fn task_id(index: usize, task: &xflowmp_motion::Task) -> String {
    let class = task.class_id.map_or(u64::MAX, |c| c as u64);
    let words = task
        .start
        .iter()
        .chain(&task.goal)
        .map(|x| u64::from(x.to_bits()))
        .chain([task.start.len() as u64, class]);
    let hash = fnv1a_64(words.flat_map(u64::to_le_bytes));
    format!("{index}:{hash:016x}")
}

/// 64-bit FNV-1a: `h ← (h ⊕ byte) · 0x100000001b3` from the offset basis `0xcbf29ce484222325`.
fn fnv1a_64(bytes: impl IntoIterator<Item = u8>) -> u64 {
    const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
    const PRIME: u64 = 0x0100_0000_01b3;
    bytes
        .into_iter()
        .fold(OFFSET, |h, byte| (h ^ u64::from(byte)).wrapping_mul(PRIME))
}

/// Paired comparison over tasks: the differences `d_k = a_k − b_k`, their mean, and the t
/// statistic `d̄ / (s_d/√K)` with the 5 % two-sided critical value for `K − 1` degrees of
/// freedom. `None` when fewer than two tasks are paired or the lengths differ.
pub fn paired_t(a: &[f64], b: &[f64]) -> Option<(f64, f64, f64)> {
    let k = a.len();
    if k < 2 || b.len() != k {
        return None;
    }
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    let mean = d.iter().sum::<f64>() / k as f64;
    let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (k - 1) as f64;
    let t = mean / (var / k as f64).sqrt();
    Some((mean, t, critical_t((k - 1) as f64)))
}

/// Student's two-sided 5 % critical value `t_{0.975, ν}` for `ν > 0` degrees of freedom, not
/// necessarily whole (Welch's ν is not); infinite, so nothing is significant, for `ν ≤ 0`.
pub fn critical_t(dof: f64) -> f64 {
    statrs::distribution::StudentsT::new(0.0, 1.0, dof)
        .map(|t| t.inverse_cdf(0.975))
        .unwrap_or(f64::INFINITY)
}

pub fn run(args: VerifyArgs) -> anyhow::Result<()> {
    let (tasks, n) = if args.quick {
        (Some(3), 8)
    } else {
        (args.tasks, args.n)
    };
    let benches = if args.bench.is_empty() {
        Bench::ALL.to_vec()
    } else {
        args.bench.clone()
    };
    let threads = rayon::current_num_threads();
    let mut results: BTreeMap<&str, BTreeMap<&str, MethodResult>> = BTreeMap::new();
    let mut references: BTreeMap<&str, String> = BTreeMap::new();
    let mut samplers: BTreeMap<&str, String> = BTreeMap::new();
    let mut missing = Vec::new();
    for bench in benches {
        let wanted = if args.method.is_empty() {
            Method::ALL.to_vec()
        } else {
            args.method.clone()
        };
        if args.retrain {
            for &method in &wanted {
                eprintln!("retraining {} on {}", method.key(), bench.key());
                crate::train::run(crate::train::TrainArgs::defaults(
                    bench,
                    method,
                    args.retrain_steps,
                ))?;
            }
        }
        let methods: Vec<Method> = wanted
            .into_iter()
            .filter(|m| {
                let ok = args.weights(bench, *m).exists();
                if !ok {
                    missing.push(format!("{}-{}", bench.key(), m.key()));
                }
                ok
            })
            .collect();
        if methods.is_empty() {
            continue;
        }
        let data = bench.dataset(false)?;
        let mut groups = data.test.by_task();
        if let Some(tasks) = tasks {
            groups.truncate(tasks);
        }
        if bench == Bench::Lasa {
            // One test demonstration per task is too few for an MMD reference: compare with all
            // demonstrations of the task's shape (train and test), as the issue asks.
            class_references(&[&data.train, &data.test], &mut groups)?;
        }
        let groups = &groups[..];
        references.insert(bench.key(), expert_reference(groups)?);
        let (settings, source) = protocol_settings(&args, bench)?;
        samplers.insert(bench.key(), describe_settings(&settings, &source)?);
        for method in methods {
            let r = load_planner(bench, &args.weights(bench, method), Some(&settings))
                .and_then(|mut planner| {
                    evaluate(
                        &mut planner,
                        bench,
                        method,
                        groups,
                        n,
                        threads,
                        !args.quick && args.weights_dir.is_none(),
                    )
                })
                .with_context(|| format!("verifying {} on {}", method, bench.key()))?;
            eprintln!(
                "{:5} {:8} MMD {:8.3}  TJ {:9.3}±{:<8.3} EC {:9.3}±{:<8.3} feasible {}/{}  success {:.2} (raw {:.2}, repaired {:.2})  time {:.3} s",
                bench.key(), method.key(), r.metrics.mmd, r.metrics.tj_mean, r.metrics.tj_std, r.metrics.ec_mean, r.metrics.ec_std,
                r.metrics.tasks_feasible, r.tasks_total, r.metrics.sample_success_rate, r.sample_success_rate_raw,
                r.sample_repaired_rate, r.plan_time_median_s
            );
            let w = &r.without_repair;
            eprintln!(
                "{:5} {:8} before repair: MMD {:8.3}  TJ {:9.3}  EC {:9.3}  feasible {}/{}  success {:.2}",
                bench.key(), method.key(), w.mmd, w.tj_mean, w.ec_mean, w.tasks_feasible,
                r.tasks_total, w.sample_success_rate
            );
            if let Some(u) = &r.unguided {
                let w = &u.before_repair;
                eprintln!(
                    "{:5} {:8} unguided, before repair: MMD {:8.3}  TJ {:9.3}  EC {:9.3}  feasible {}/{}  success {:.2}  time {:.3} s",
                    bench.key(), method.key(), w.mmd, w.tj_mean, w.ec_mean, w.tasks_feasible,
                    r.tasks_total, w.sample_success_rate, u.plan_time_median_s
                );
            }
            results
                .entry(bench.key())
                .or_default()
                .insert(method.key(), r);
        }
    }
    for m in &missing {
        eprintln!("no weights for {m}: not evaluated (train them with cargo xtask train)");
    }
    let out = workspace_root().join("target/verify/results.json");
    std::fs::create_dir_all(out.parent().context("results path has no folder")?)?;
    write_atomic(&out, serde_json::to_string_pretty(&results)?.as_bytes())?;
    eprintln!("results → {}", out.display());
    if !args.quick {
        let weights_note = match &args.weights_dir {
            Some(dir) => format!("; weights from `{}`", dir.display()),
            None => String::new(),
        };
        // docs/results.md is the record of a whole run; a run of some benchmarks only must not
        // replace it with a table that lacks the others.
        let all = results.len() == Bench::ALL.len() && args.weights_dir.is_none();
        let md = workspace_root().join(if all {
            "docs/results.md"
        } else {
            "target/verify/results.md"
        });
        write_atomic(
            &md,
            results_markdown(
                &results,
                &references,
                &samplers,
                &missing,
                n,
                threads,
                &weights_note,
            )
            .as_bytes(),
        )?;
        eprintln!("table → {}", md.display());
    }
    Ok(())
}

/// The sampler every method of `bench` gets: the settings recorded in the benchmark's XFlowMP
/// weights (the ones `cargo xtask ablate --adopt` chose for it): those of `--weights-dir` when
/// they record any, else the shipped ones; else the planner's defaults. Then the command line's
/// options, each replacing one field ([`crate::bench::SamplerArgs::apply_to_settings`]).
/// Returns the settings and where they came from.
fn protocol_settings(
    args: &VerifyArgs,
    bench: Bench,
) -> anyhow::Result<(xflowmp::SamplerSettings, String)> {
    let candidates = [
        args.weights(bench, Method::XFlowMp),
        shipped_weights(bench, Method::XFlowMp),
    ];
    let (mut settings, source) = match first_recorded_settings(&candidates)? {
        Some((s, name)) => (
            s,
            format!("XFlowMP's, recorded in `{name}` by `cargo xtask ablate --adopt`"),
        ),
        None => (
            xflowmp::SamplerSettings::default(),
            "the planner's defaults (no XFlowMP weights record a sampler)".to_string(),
        ),
    };
    let source = if args.sampler.apply_to_settings(&mut settings)? {
        format!("{source}, with the command line's overrides")
    } else {
        source
    };
    Ok((settings, source))
}

/// The sampler settings recorded in the first of `paths` that exists and records some, with
/// that file's name.
fn first_recorded_settings(
    paths: &[PathBuf],
) -> anyhow::Result<Option<(xflowmp::SamplerSettings, String)>> {
    for path in paths.iter().filter(|p| p.exists()) {
        let model = xflowmp_nets::Model::load(path)
            .with_context(|| format!("loading {}", path.display()))?;
        if let Some(s) = xflowmp::recorded_settings(&model)? {
            return Ok(Some((s, file_label(path))));
        }
    }
    Ok(None)
}

/// One line naming a sampler's settings and their source, for the results table.
fn describe_settings(s: &xflowmp::SamplerSettings, source: &str) -> anyhow::Result<String> {
    let mut text = format!(
        "`{}` ({:?} form, projection β {}, repair weight {:e}",
        serde_json::to_string(&s.solver)?,
        s.form,
        s.derivative_tracking,
        s.repair_weight
    );
    if s.time_grid != xflowmp_integrate::TimeGrid::Uniform {
        text += &format!(", time grid `{}`", serde_json::to_string(&s.time_grid)?);
    }
    if s.inpaint {
        text += ", endpoints inpainted after every step";
    }
    if s.prior_scale != 1.0 {
        text += &format!(", prior N(0, τ² I) with τ = {}", s.prior_scale);
    }
    if let Some(g) = &s.guidance {
        text += &format!(
            ", guided from s = {} (strength {}, clearance {}, smoothing σ {} samples, {} rounds",
            g.start, g.strength, g.clearance, g.smoothing, g.iterations
        );
        if g.stride != 1 {
            text += &format!(", the world asked at every {}th waypoint", g.stride);
        }
        text += ")";
    }
    Ok(format!("{text}): {source}"))
}

fn evaluate(
    planner: &mut xflowmp::Planner,
    bench: Bench,
    method: Method,
    groups: &[xflowmp_data::TaskGroup],
    n: usize,
    threads: usize,
    figures: bool,
) -> anyhow::Result<MethodResult> {
    if figures {
        let dir = workspace_root().join("docs/img");
        draw_figures(planner, bench, method, groups, &dir)?;
    }
    Ok(evaluate_planner(planner, groups, n, threads, Unguided::Compare)?.result)
}

/// Replaces each group's experts by every motion of the task's class in `splits`.
pub fn class_references(
    splits: &[&xflowmp_data::Split],
    groups: &mut [xflowmp_data::TaskGroup],
) -> anyhow::Result<()> {
    for g in groups.iter_mut() {
        let class = g.task.class_id.context("a LASA task without a shape id")?;
        let mut rows = Vec::new();
        for split in splits {
            for (i, &k) in split.task_of.iter().enumerate() {
                if split.tasks[k].class_id == Some(class) {
                    rows.push(split.motions.row_vec(i));
                }
            }
        }
        g.experts = xflowmp_motion::MotionBatch::from_rows(g.experts.layout(), &rows)?;
    }
    Ok(())
}

/// The metrics of one planner over some tasks, plus what the ablation also reports.
pub struct Evaluation {
    /// The `results.json` row.
    pub result: MethodResult,
    /// MMD of the raw samples (network output with endpoints set, before projection/repair).
    pub mmd_raw: f64,
    /// Median TJ of the raw samples.
    pub tj_raw_median: f64,
    /// Mean field evaluations (drift calls) per planning call.
    pub field_evals: f64,
    /// Mean network passes per planning call: field plus score passes
    /// ([`xflowmp::Plan::network_evals`]), the cost the ablation compares.
    pub network_evals: f64,
}

/// Per-sample TJ, EC and verdict counts, and per-task MMD, TJ and EC, of one view of the plans
/// (raw, before repair, final).
#[derive(Default)]
struct Tally {
    tjs: Vec<f64>,
    ecs: Vec<f64>,
    per_task: PerTask,
    ok: usize,
    tasks_feasible: usize,
    total: usize,
}

impl Tally {
    fn add(
        &mut self,
        layout: &xflowmp_motion::MotionLayout,
        motions: &xflowmp_motion::MotionBatch,
        verdicts: &[xflowmp_eval::SampleVerdict],
        experts: &[Vec<f32>],
        task_id: &str,
    ) -> anyhow::Result<()> {
        let rows: Vec<Vec<f32>> = (0..motions.batch()).map(|i| motions.row_vec(i)).collect();
        let terms = mmd_terms(layout, &rows, experts)?;
        let (tj0, ec0) = (self.tjs.len(), self.ecs.len());
        for m in &rows {
            self.tjs.push(jerkiness(layout, m)?);
            self.ecs.push(energy(layout, m)?);
        }
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
        self.per_task.task_ids.push(task_id.to_string());
        self.per_task.mmd.push(terms.mmd());
        self.per_task.mmd_generated.push(terms.generated);
        self.per_task.mmd_cross.push(terms.cross);
        self.per_task.mmd_reference.push(terms.reference);
        self.per_task.tj_mean.push(mean(&self.tjs[tj0..]));
        self.per_task.ec_mean.push(mean(&self.ecs[ec0..]));
        let ok = verdicts.iter().filter(|v| v.success()).count();
        self.ok += ok;
        self.tasks_feasible += usize::from(ok > 0);
        self.total += rows.len();
        Ok(())
    }

    fn mmd(&self) -> anyhow::Result<Stats> {
        Stats::of(&self.per_task.mmd).context("no tasks")
    }
    fn tj(&self) -> anyhow::Result<Stats> {
        Stats::of(&self.tjs).context("no samples")
    }
    fn ec(&self) -> anyhow::Result<Stats> {
        Stats::of(&self.ecs).context("no samples")
    }
    fn success_rate(&self) -> f64 {
        self.ok as f64 / self.total.max(1) as f64
    }
    fn metrics(&self) -> anyhow::Result<StageMetrics> {
        let (tj, ec) = (self.tj()?, self.ec()?);
        Ok(StageMetrics {
            mmd: self.mmd()?.mean,
            tj_mean: tj.mean,
            tj_std: tj.std,
            ec_mean: ec.mean,
            ec_std: ec.std,
            tasks_feasible: self.tasks_feasible,
            sample_success_rate: self.success_rate(),
            per_task: self.per_task.clone(),
        })
    }
}

/// Whether [`evaluate_planner`] also plans every task with guidance off, for
/// [`MethodResult::unguided`] (when the planner's settings are guided).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Unguided {
    /// Plan each task unguided too (the same noise), as `verify` reports it.
    Compare,
    /// Only the planner's own settings (an ablation row is one sampler).
    Skip,
}

/// Plans `n` samples for every task (seed = task index) and computes SPEC §9's metrics, for
/// the final motions and for the motions before repair.
pub fn evaluate_planner(
    planner: &mut Planner,
    groups: &[xflowmp_data::TaskGroup],
    n: usize,
    threads: usize,
    unguided: Unguided,
) -> anyhow::Result<Evaluation> {
    let layout = planner.layout();
    let guided = planner.settings.clone();
    let compare = unguided == Unguided::Compare && guided.guidance.is_some();
    let unguided = compare.then(|| xflowmp::SamplerSettings {
        guidance: None,
        ..guided.clone()
    });
    // Warm-up: buffers and thread pools.
    planner.plan(&groups[0].task, n, u64::MAX)?;
    let (mut fin, mut projected, mut raw) = (Tally::default(), Tally::default(), Tally::default());
    let (mut unguided_projected, mut unguided_times) = (Tally::default(), vec![]);
    let (mut times, mut goal_max, mut repaired) = (vec![], 0.0f64, 0usize);
    let (mut evals, mut network_evals) = (0usize, 0usize);
    for (k, g) in groups.iter().enumerate() {
        let id = task_id(g.index, &g.task);
        let experts: Vec<Vec<f32>> = (0..g.experts.batch())
            .map(|i| g.experts.row_vec(i))
            .collect();
        if let Some(settings) = &unguided {
            planner.settings = settings.clone();
            let plan = planner.plan(&g.task, n, k as u64);
            planner.settings = guided.clone();
            let plan = plan?;
            unguided_times.push(plan.timing.total_s);
            unguided_projected.add(
                &layout,
                &plan.projected,
                &plan.projected_verdicts,
                &experts,
                &id,
            )?;
        }
        let plan = planner.plan(&g.task, n, k as u64)?;
        times.push(plan.timing.total_s);
        evals += plan.solver.field_evals;
        network_evals += plan.network_evals();
        for (i, r) in plan.projection.iter().enumerate() {
            if let Some(Err(e)) = r {
                eprintln!(
                    "warning: task {k}, sample {i}: projection failed ({e}); kept as generated"
                );
            }
        }
        fin.add(&layout, &plan.motions, &plan.verdicts, &experts, &id)?;
        projected.add(
            &layout,
            &plan.projected,
            &plan.projected_verdicts,
            &experts,
            &id,
        )?;
        raw.add(&layout, &plan.raw, &plan.raw_verdicts, &experts, &id)?;
        repaired += plan.repaired.iter().filter(|&&r| r).count();
        goal_max = plan
            .verdicts
            .iter()
            .map(|v| v.goal_error)
            .fold(goal_max, f64::max);
    }
    let t = Stats::of(&times).context("no tasks")?;
    Ok(Evaluation {
        result: MethodResult {
            metrics: fin.metrics()?,
            tasks_total: groups.len(),
            sample_success_rate_raw: raw.success_rate(),
            sample_repaired_rate: repaired as f64 / fin.total.max(1) as f64,
            goal_error_max: goal_max,
            plan_time_median_s: t.median,
            plan_time_std_s: t.std,
            threads,
            without_repair: projected.metrics()?,
            unguided: match unguided {
                Some(_) => Some(UnguidedStage {
                    before_repair: unguided_projected.metrics()?,
                    plan_time_median_s: Stats::of(&unguided_times).context("no tasks")?.median,
                }),
                None => None,
            },
        },
        mmd_raw: raw.mmd()?.mean,
        tj_raw_median: raw.tj()?.median,
        field_evals: evals as f64 / groups.len() as f64,
        network_evals: network_evals as f64 / groups.len() as f64,
    })
}

/// Where a benchmark's figures are drawn: a 2-D benchmark's environment, or the arm's shelf
/// scene (end-effector paths in two views).
enum FigureCanvas {
    Plane(xflowmp_world::Env2D),
    Arm(Box<xflowmp_kinova::Scene>),
}

/// A group of motions (normalised units) in one colour, with its legend entry (the arm's
/// pictures have a legend; the 2-D ones name the colours in the title).
struct FigureLayer<'a> {
    motions: &'a xflowmp_motion::MotionBatch,
    rgb: [u8; 3],
    opacity: f64,
    label: &'a str,
}

impl FigureCanvas {
    fn draw(
        &self,
        normaliser: &xflowmp_motion::Normaliser,
        layers: &[FigureLayer<'_>],
        task: &xflowmp_motion::Task,
        title: &str,
        path: &std::path::Path,
    ) -> anyhow::Result<()> {
        match self {
            Self::Plane(env) => {
                let layers: Vec<_> = layers
                    .iter()
                    .map(|l| xflowmp_data::Layer {
                        motions: l.motions,
                        rgb: l.rgb,
                        opacity: l.opacity,
                    })
                    .collect();
                xflowmp_data::save_motions_svg(
                    path,
                    env,
                    normaliser,
                    &layers,
                    std::slice::from_ref(task),
                    title,
                )?;
            }
            Self::Arm(scene) => {
                let motions: Vec<Vec<xflowmp_kinova::JointMotion>> = layers
                    .iter()
                    .map(|l| {
                        (0..l.motions.batch())
                            .map(|i| {
                                xflowmp_kinova::JointMotion::from_normalised(
                                    normaliser,
                                    &l.motions.layout(),
                                    &l.motions.row_vec(i),
                                )
                            })
                            .collect()
                    })
                    .collect::<Result<_, _>>()?;
                let layers: Vec<_> = layers
                    .iter()
                    .zip(&motions)
                    .map(|(l, m)| xflowmp_kinova::plot::PathLayer {
                        motions: m,
                        rgb: l.rgb,
                        opacity: l.opacity,
                        label: l.label,
                    })
                    .collect();
                xflowmp_kinova::plot::write_paths_svg(scene, &layers, title, path)?;
            }
        }
        Ok(())
    }
}

/// The paper's Figures 3 and 2 for one method on one benchmark: the samples of the first three
/// test tasks over the environment with their experts, and (XFlowMP) the evolution from noise
/// over flow time. On the arm also, for the first task, the first feasible sample (else the
/// first) with its joint profiles against the limits (`kinova-<method>-task0-arm.svg`). The
/// SVG files go to `dir` (`verify`: `docs/img/`).
fn draw_figures(
    planner: &mut Planner,
    bench: Bench,
    method: Method,
    groups: &[xflowmp_data::TaskGroup],
    dir: &std::path::Path,
) -> anyhow::Result<()> {
    let normaliser = planner
        .normaliser()
        .cloned()
        .context("weights without a normaliser")?;
    let canvas = match bench.canvas(&normaliser) {
        Some(env) => FigureCanvas::Plane(env),
        None if bench == Bench::Kinova => {
            FigureCanvas::Arm(Box::new(xflowmp_kinova::Scene::gen3_shelf()?))
        }
        None => anyhow::bail!("a 2-D benchmark with a non-2-D normaliser"),
    };
    std::fs::create_dir_all(dir)?;
    for (k, g) in groups.iter().take(3).enumerate() {
        let plan = planner.plan(&g.task, 25, 1000 + k as u64)?;
        canvas.draw(
            &normaliser,
            &[
                FigureLayer {
                    motions: &g.experts,
                    rgb: [120, 120, 120],
                    opacity: 0.5,
                    label: "experts",
                },
                FigureLayer {
                    motions: &plan.motions,
                    rgb: [31, 119, 180],
                    opacity: 0.8,
                    label: "samples",
                },
            ],
            &g.task,
            &format!(
                "{} — test task {k}: experts (grey), samples (blue), {} of 25 feasible",
                method.key(),
                plan.successes()
            ),
            &dir.join(format!("{}-{}-task{k}.svg", bench.key(), method.key())),
        )?;
        if k == 0 && bench == Bench::Kinova {
            let feasible: Vec<bool> = plan.verdicts.iter().map(|v| v.success()).collect();
            let view = crate::plot::PlanView {
                bench,
                title: String::new(),
                normaliser: &normaliser,
                task: &plan.task,
                raw: &plan.raw,
                projected: &plan.projected,
                motions: &plan.motions,
                feasible: &feasible,
            };
            crate::plot::draw_plan(
                &view,
                &dir.join(format!("kinova-{}-task0-arm.svg", method.key())),
            )?;
        }
    }
    if method == Method::XFlowMp {
        let at = [0.25, 0.5, 0.75, 0.9];
        let plan = planner.plan_recording(&groups[0].task, 10, 2000, &at)?;
        let layout = planner.layout();
        for snap in &plan.snapshots {
            let rows: Vec<Vec<f32>> = snap
                .state
                .chunks(layout.width())
                .map(<[f32]>::to_vec)
                .collect();
            let batch = xflowmp_motion::MotionBatch::from_rows(layout, &rows)?;
            // Under the task's experts, so that the picture shows where the states are going;
            // purple, apart from the arm's red end pose and goal.
            canvas.draw(
                &normaliser,
                &[
                    FigureLayer {
                        motions: &batch,
                        rgb: [148, 103, 189],
                        opacity: 0.6,
                        label: "states",
                    },
                    FigureLayer {
                        motions: &groups[0].experts,
                        rgb: [60, 60, 60],
                        opacity: 0.9,
                        label: "experts",
                    },
                ],
                &groups[0].task,
                &format!(
                    "XFlowMP evolution at s = {:.2}: {} states (purple), experts (dark grey)",
                    snap.s,
                    batch.batch()
                ),
                &dir.join(format!(
                    "{}-xflowmp-evolution-s{:.2}.svg",
                    bench.key(),
                    snap.s
                )),
            )?;
        }
    }
    Ok(())
}

/// The paper's Table (SPEC §10): MMD, TJ, EC, feasible tasks, time, per benchmark.
/// The paper's RobotPointMass table (SPEC §10): method, MMD, TJ, EC, feasible, time.
const PAPER_RPM: [(&str, &str, &str, &str, &str, &str); 4] = [
    (
        "fm",
        "12590.54",
        "101.58 ± 7.55",
        "8695.78 ± 534.74",
        "0/10",
        "–",
    ),
    (
        "otcfm",
        "34.63",
        "0.17 ± 0.10",
        "15.93 ± 8.60",
        "5/10",
        "0.1911",
    ),
    (
        "si",
        "31.42",
        "0.11 ± 0.06",
        "9.83 ± 4.65",
        "10/10",
        "0.2477",
    ),
    (
        "xflowmp",
        "14.52",
        "0.07 ± 0.04",
        "5.91 ± 3.63",
        "10/10",
        "0.1687",
    ),
];

/// The paper's LASA table (SPEC §10), same columns.
const PAPER_LASA: [(&str, &str, &str, &str, &str, &str); 4] = [
    (
        "fm",
        "39.88",
        "2507.17 ± 176.03",
        "215263.84 ± 12407.40",
        "0/10",
        "–",
    ),
    (
        "otcfm",
        "20.18",
        "2.78 ± 1.73",
        "231.40 ± 158.54",
        "7/10",
        "0.1973",
    ),
    (
        "si",
        "19.07",
        "4.97 ± 4.39",
        "432.17 ± 360.72",
        "10/10",
        "0.2859",
    ),
    (
        "xflowmp",
        "18.83",
        "2.67 ± 1.31",
        "157.43 ± 97.16",
        "10/10",
        "0.2577",
    ),
];

/// The paper's claims checked against one benchmark's results: per metric, who wins here,
/// XFlowMP's gain over the best baseline `(best baseline − XFlowMP)/best baseline` (positive:
/// XFlowMP better) and whether that difference is significant, paired over the test tasks
/// ([`paired_t`]; a verdict whose difference is not is marked a tie); then feasibility. Empty
/// when XFlowMP or every baseline is missing.
fn claims_markdown(bench: &str, rows: &BTreeMap<&str, MethodResult>, stage: &str) -> String {
    let mut s = String::new();
    let Some(ours) = rows.get("xflowmp") else {
        return s;
    };
    let baselines: Vec<(&str, &MethodResult)> = rows
        .iter()
        .filter(|(m, _)| **m != "xflowmp")
        .map(|(m, r)| (*m, r))
        .collect();
    if baselines.is_empty() {
        return s;
    }
    let _ = writeln!(
        s,
        "\nThe paper's claims on {bench}, checked on the motions {stage} (computed by `verify` from the table above):\n\n\
         | claim | winner here | XFlowMP | best baseline | XFlowMP's gain | paired t over tasks (5 % critical) | verdict |\n|---|---|---|---|---|---|---|"
    );
    type Metric = fn(&MethodResult) -> f64;
    type PerTaskMetric = fn(&MethodResult) -> &[f64];
    let metrics: [(&str, Metric, PerTaskMetric); 3] = [
        ("lowest MMD", |r| r.metrics.mmd, |r| &r.metrics.per_task.mmd),
        (
            "lowest TJ",
            |r| r.metrics.tj_mean,
            |r| &r.metrics.per_task.tj_mean,
        ),
        (
            "lowest EC",
            |r| r.metrics.ec_mean,
            |r| &r.metrics.per_task.ec_mean,
        ),
    ];
    for (claim, f, per_task) in metrics {
        let winner = rows.iter().min_by(|a, b| f(a.1).total_cmp(&f(b.1)));
        let best = baselines.iter().min_by(|a, b| f(a.1).total_cmp(&f(b.1)));
        let (Some((winner, _)), Some((best_name, best))) = (winner, best) else {
            continue;
        };
        let gain = (f(best) - f(ours)) / f(best);
        let paired = paired_t(per_task(best), per_task(ours));
        let (t_cell, tie) = match paired {
            Some((_, t, critical)) => (format!("{t:+.2} (±{critical:.2})"), t.abs() < critical),
            None => ("–".to_string(), false),
        };
        let verdict = match (*winner == "xflowmp", tie) {
            (true, false) => "reproduced",
            (true, true) => "reproduced, but a tie (not significant)",
            (false, false) => "**not reproduced**",
            (false, true) => "**not reproduced**, but a tie (not significant)",
        };
        let _ = writeln!(
            s,
            "| XFlowMP has the {claim} | {winner} | {:.4} | {:.4} ({best_name}) | {:+.1} % | {t_cell} | {verdict} |",
            f(ours),
            f(best),
            100.0 * gain
        );
    }
    let all = ours.metrics.tasks_feasible == ours.tasks_total;
    let _ = writeln!(
        s,
        "| XFlowMP feasible on every test task | – | {}/{} | {} | – | – | {} |",
        ours.metrics.tasks_feasible,
        ours.tasks_total,
        baselines
            .iter()
            .map(|(m, r)| format!("{m} {}/{}", r.metrics.tasks_feasible, r.tasks_total))
            .collect::<Vec<_>>()
            .join(", "),
        if all {
            "reproduced"
        } else {
            "**not reproduced**"
        }
    );
    let every = ours.metrics.sample_success_rate >= 1.0;
    let _ = writeln!(
        s,
        "| every XFlowMP sample feasible {stage} | – | {:.1} % (raw {:.1} %) | {} | – | – | {} |",
        100.0 * ours.metrics.sample_success_rate,
        100.0 * ours.sample_success_rate_raw,
        baselines
            .iter()
            .map(|(m, r)| format!("{m} {:.1} %", 100.0 * r.metrics.sample_success_rate))
            .collect::<Vec<_>>()
            .join(", "),
        if every {
            "reproduced"
        } else {
            "**not reproduced**"
        }
    );
    s
}

/// The table and the claims for the motions before repair ([`MethodResult::without_repair`]).
fn without_repair_markdown(bench: &str, rows: &BTreeMap<&str, MethodResult>) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "\nBefore repair (integration, endpoints, projection; the paper's protocol has no repair, \
         and the repair is the same for every method):\n\n\
         | method | MMD | TJ | EC | feasible tasks | samples ok |\n|---|---|---|---|---|---|"
    );
    let mut view = BTreeMap::new();
    for (m, r) in rows {
        let w = &r.without_repair;
        let _ = writeln!(
            s,
            "| {m} | {:.3} | {:.3} ± {:.3} | {:.3} ± {:.3} | {}/{} | {:.2} |",
            w.mmd,
            w.tj_mean,
            w.tj_std,
            w.ec_mean,
            w.ec_std,
            w.tasks_feasible,
            r.tasks_total,
            w.sample_success_rate
        );
        view.insert(
            *m,
            MethodResult {
                metrics: w.clone(),
                ..r.clone()
            },
        );
    }
    s.push_str(&claims_markdown(
        bench,
        &view,
        "after projection, before repair",
    ));
    s
}

/// The three stages of a guided planner per method: unguided before repair (the paper's
/// protocol), guided before repair, and the final motions, with both plan times.
fn stages_markdown(rows: &BTreeMap<&str, MethodResult>) -> String {
    let mut s = String::from(
        "\nThree stages (the same tasks and noise; guidance off is the paper's protocol, which \
         has no repair; the final motions are the guided planner's after repair):\n\n\
         | method | stage | MMD | TJ | EC | feasible tasks | samples ok | time median (s) |\n\
         |---|---|---|---|---|---|---|---|\n",
    );
    for (m, r) in rows {
        let Some(u) = &r.unguided else { continue };
        let stages = [
            (
                "unguided, before repair",
                &u.before_repair,
                u.plan_time_median_s,
            ),
            (
                "guided, before repair",
                &r.without_repair,
                r.plan_time_median_s,
            ),
            ("guided, final", &r.metrics, r.plan_time_median_s),
        ];
        for (name, w, time) in stages {
            let _ = writeln!(
                s,
                "| {m} | {name} | {:.3} | {:.3} ± {:.3} | {:.3} ± {:.3} | {}/{} | {:.3} | {:.3} |",
                w.mmd,
                w.tj_mean,
                w.tj_std,
                w.ec_mean,
                w.ec_std,
                w.tasks_feasible,
                r.tasks_total,
                w.sample_success_rate,
                time
            );
        }
    }
    s
}

/// TJ and EC statistics over every expert motion of `groups`: the values a perfect planner
/// would reach on those tasks.
pub fn expert_stats(groups: &[xflowmp_data::TaskGroup]) -> anyhow::Result<(Stats, Stats)> {
    let (mut tj, mut ec) = (vec![], vec![]);
    for g in groups {
        let layout = g.experts.layout();
        for i in 0..g.experts.batch() {
            let m = g.experts.row_vec(i);
            tj.push(jerkiness(&layout, &m)?);
            ec.push(energy(&layout, &m)?);
        }
    }
    Ok((
        Stats::of(&tj).context("no experts")?,
        Stats::of(&ec).context("no experts")?,
    ))
}

/// TJ and EC of the test experts themselves, as a table row ([`expert_stats`]).
fn expert_reference(groups: &[xflowmp_data::TaskGroup]) -> anyhow::Result<String> {
    let (t, e) = expert_stats(groups)?;
    Ok(format!(
        "| experts (reference) | 0 | {:.3} ± {:.3} | {:.3} ± {:.3} | – | – | – | – | – |",
        t.mean, t.std, e.mean, e.std
    ))
}

fn results_markdown(
    results: &BTreeMap<&str, BTreeMap<&str, MethodResult>>,
    references: &BTreeMap<&str, String>,
    samplers: &BTreeMap<&str, String>,
    missing: &[String],
    n: usize,
    threads: usize,
    weights_note: &str,
) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# Results\n");
    let tasks = results
        .iter()
        .filter_map(|(bench, rows)| Some(format!("{bench} {}", rows.values().next()?.tasks_total)))
        .collect::<Vec<_>>()
        .join(", ");
    let plural = if threads == 1 { "" } else { "s" };
    let _ = writeln!(
        s,
        "Written by `cargo xtask verify` (held-out test tasks: {tasks}; {n} samples each, \
         {threads} thread{plural}, CPU; every method of a benchmark with the sampler named under its \
         heading{weights_note}; then projection and repair). All metrics in the normalised units of SPEC §2 (positions in [-1, 1], \
         time u ∈ [0, 1]); the paper's numbers are from an RTX 4090 with an unknown MMD scale, so \
         compare orderings, not values.\n"
    );
    for (bench, rows) in results {
        let _ = writeln!(s, "## {bench}\n");
        if let Some(sampler) = samplers.get(bench) {
            let _ = writeln!(s, "Sampler: {sampler}.\n");
        }
        let _ = writeln!(s, "| method | MMD | TJ | EC | feasible tasks | samples ok (raw) | of them repaired | goal err max | time median (s) |");
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
        if let Some(r) = references.get(bench) {
            let _ = writeln!(s, "{r}");
        }
        for (m, r) in rows {
            let _ = writeln!(
                s,
                "| {m} | {:.3} | {:.3} ± {:.3} | {:.3} ± {:.3} | {}/{} | {:.2} ({:.2}) | {:.2} | {:.2e} | {:.3} ± {:.3} |",
                r.metrics.mmd, r.metrics.tj_mean, r.metrics.tj_std, r.metrics.ec_mean, r.metrics.ec_std, r.metrics.tasks_feasible, r.tasks_total,
                r.metrics.sample_success_rate, r.sample_success_rate_raw, r.sample_repaired_rate, r.goal_error_max,
                r.plan_time_median_s, r.plan_time_std_s
            );
        }
        let paper = match *bench {
            "rpm" => Some(("RobotPointMass", &PAPER_RPM)),
            "lasa" => Some(("LASA", &PAPER_LASA)),
            _ => None,
        };
        if let Some((name, table)) = paper {
            let _ = writeln!(s, "\nThe paper ({name}):\n");
            let _ = writeln!(
                s,
                "| method | MMD | TJ | EC | feasible | time (s) |\n|---|---|---|---|---|---|"
            );
            for (m, a, b, c, d, e) in table {
                let _ = writeln!(s, "| {m} | {a} | {b} | {c} | {d} | {e} |");
            }
            s.push_str(&claims_markdown(bench, rows, "after projection and repair"));
            // Without any repaired sample the two views are the same table.
            if rows.values().any(|r| r.sample_repaired_rate > 0.0) {
                s.push_str(&without_repair_markdown(bench, rows));
            }
        }
        if rows.values().any(|r| r.unguided.is_some()) {
            s.push_str(&stages_markdown(rows));
        }
        let _ = writeln!(s);
    }
    if !missing.is_empty() {
        let _ = writeln!(
            s,
            "## Not evaluated\n\nNo shipped weights yet for: {}.\n",
            missing.join(", ")
        );
    }
    // Written by `cargo xtask ablate --write`: embedded so the table that chose the defaults
    // sits beside the results it produced.
    for bench in results.keys() {
        let path = workspace_root().join(format!("docs/ablation-{bench}-xflowmp.md"));
        if let Ok(table) = std::fs::read_to_string(&path) {
            let _ = writeln!(
                s,
                "## Sampler ablation ({bench}, validation split)\n\n{table}"
            );
        }
    }
    // The hand-written reading of these numbers; it names the run it describes.
    if let Ok(analysis) = std::fs::read_to_string(workspace_root().join("docs/results-analysis.md"))
    {
        let _ = writeln!(s, "{analysis}");
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn result(mmd: f64, tj: f64, ec: f64, feasible: usize, ok: f64) -> MethodResult {
        MethodResult {
            metrics: StageMetrics {
                mmd,
                tj_mean: tj,
                ec_mean: ec,
                tasks_feasible: feasible,
                sample_success_rate: ok,
                ..StageMetrics::default()
            },
            tasks_total: 10,
            ..MethodResult::default()
        }
    }

    #[test]
    fn claims_name_the_winner_and_the_gain_over_the_best_baseline() {
        let mut rows = BTreeMap::new();
        rows.insert("fm", result(2.0, 100.0, 5.0, 10, 0.9));
        rows.insert("si", result(1.0, 300.0, 8.0, 9, 0.8));
        rows.insert("xflowmp", result(1.5, 50.0, 4.0, 10, 1.0));
        let md = claims_markdown("rpm", &rows, "after projection and repair");
        // MMD: SI wins; XFlowMP is 50 % worse than the best baseline.
        assert!(md.contains("| XFlowMP has the lowest MMD | si | 1.5000 | 1.0000 (si) | -50.0 % | – | **not reproduced** |"), "{md}");
        // TJ: XFlowMP wins by (100 − 50)/100 = 50 %.
        assert!(md.contains("| XFlowMP has the lowest TJ | xflowmp | 50.0000 | 100.0000 (fm) | +50.0 % | – | reproduced |"), "{md}");
        assert!(md.contains("| XFlowMP feasible on every test task | – | 10/10 | fm 10/10, si 9/10 | – | – | reproduced |"), "{md}");
        assert!(md.contains("100.0 % (raw 0.0 %)"), "{md}");
        rows.remove("xflowmp");
        assert!(claims_markdown("rpm", &rows, "after projection and repair").is_empty());
    }

    #[derive(clap::Parser)]
    struct Cli {
        #[command(flatten)]
        verify: VerifyArgs,
    }

    #[test]
    fn every_method_gets_the_sampler_recorded_for_xflowmp_unless_told_otherwise() {
        use clap::Parser;
        use xflowmp_integrate::SolverConfig;
        let parse = |extra: &[&str]| {
            let mut argv = vec!["verify"];
            argv.extend_from_slice(extra);
            Cli::try_parse_from(argv).unwrap().verify
        };
        // The shipped RobotPointMass XFlowMP records the ablation's choice.
        let model =
            xflowmp_nets::Model::load(&shipped_weights(Bench::Rpm, Method::XFlowMp)).unwrap();
        let recorded = xflowmp::recorded_settings(&model).unwrap().unwrap();
        let (settings, source) = protocol_settings(&parse(&[]), Bench::Rpm).unwrap();
        assert_eq!(settings, recorded);
        assert!(source.contains("rpm-xflowmp.safetensors"), "{source}");
        // A solver on the command line replaces the recorded solver and nothing else.
        let (cli, source) = protocol_settings(
            &parse(&["--solver", r#"{"solver":"heun","steps":7}"#]),
            Bench::Rpm,
        )
        .unwrap();
        assert_ne!(recorded.solver, SolverConfig::Heun { steps: 7 });
        assert_eq!(cli.solver, SolverConfig::Heun { steps: 7 });
        assert_eq!(
            cli,
            xflowmp::SamplerSettings {
                solver: SolverConfig::Heun { steps: 7 },
                form: xflowmp::DriftForm::ProbabilityFlow,
                ..recorded.clone()
            }
        );
        assert!(source.contains("command line"), "{source}");
        // LASA records β = 0.001; a stochastic solver named on the command line keeps it and
        // takes the SDE form.
        let lasa =
            xflowmp_nets::Model::load(&shipped_weights(Bench::Lasa, Method::XFlowMp)).unwrap();
        let lasa_recorded = xflowmp::recorded_settings(&lasa).unwrap().unwrap();
        assert_ne!(
            lasa_recorded.derivative_tracking,
            xflowmp::SamplerSettings::default().derivative_tracking
        );
        let (lasa_cli, _) = protocol_settings(
            &parse(&["--solver", r#"{"solver":"euler_maruyama","steps":9}"#]),
            Bench::Lasa,
        )
        .unwrap();
        assert_eq!(
            lasa_cli.derivative_tracking,
            lasa_recorded.derivative_tracking
        );
        assert_eq!(lasa_cli.form, xflowmp::DriftForm::Sde);
        // A form alone keeps the recorded solver (RobotPointMass's RK4, which Algorithm 1 takes).
        let (formed, _) =
            protocol_settings(&parse(&["--form", "paper_algorithm1"]), Bench::Rpm).unwrap();
        assert_eq!(formed.form, xflowmp::DriftForm::PaperAlgorithm1);
        assert_eq!(formed.solver, recorded.solver);
        let (tracked, source) =
            protocol_settings(&parse(&["--tracking", "0.25"]), Bench::Rpm).unwrap();
        assert_eq!(tracked.derivative_tracking, 0.25);
        assert_eq!(tracked.solver, recorded.solver);
        assert!(source.contains("overrides"), "{source}");
        // A weights folder without an XFlowMP record: the shipped record still applies.
        let empty = std::env::temp_dir().join("xflowmp-verify-no-weights");
        let (from_shipped, _) = protocol_settings(
            &parse(&["--weights-dir", empty.to_str().unwrap()]),
            Bench::Rpm,
        )
        .unwrap();
        assert_eq!(from_shipped, recorded);
        // No file records any: the defaults (the caller says so).
        assert!(first_recorded_settings(&[empty.join("none.safetensors")])
            .unwrap()
            .is_none());
        let line = describe_settings(&settings, &source).unwrap();
        let solver = serde_json::to_string(&recorded.solver).unwrap();
        assert!(line.starts_with(&format!("`{solver}`")), "{line}");
        let inpainted = xflowmp::SamplerSettings {
            inpaint: true,
            ..recorded.clone()
        };
        let line = describe_settings(&inpainted, &source).unwrap();
        assert!(line.contains("inpainted"), "{line}");
        assert!(!describe_settings(&xflowmp::SamplerSettings::default(), "")
            .unwrap()
            .contains("inpainted"));
    }

    #[test]
    fn a_weights_folder_replaces_the_shipped_files_and_excludes_retraining() {
        use clap::Parser;
        let shipped = Cli::try_parse_from(["verify"]).unwrap().verify;
        assert_eq!(
            shipped.weights(Bench::Lasa, Method::Si),
            shipped_weights(Bench::Lasa, Method::Si)
        );
        let own = Cli::try_parse_from(["verify", "--weights-dir", "runs/seed1"])
            .unwrap()
            .verify;
        assert_eq!(
            own.weights(Bench::Rpm, Method::XFlowMp),
            PathBuf::from("runs/seed1/rpm-xflowmp.safetensors")
        );
        assert!(Cli::try_parse_from(["verify", "--weights-dir", "d", "--retrain"]).is_err());
    }

    #[test]
    fn seed_means_keep_the_mmd_terms_only_when_every_seed_has_them() {
        let stage = |mmd: f64, terms: bool| StageMetrics {
            mmd,
            per_task: PerTask {
                mmd: vec![mmd, mmd],
                tj_mean: vec![1.0, 1.0],
                ec_mean: vec![1.0, 1.0],
                mmd_generated: if terms { vec![mmd + 1.0; 2] } else { vec![] },
                mmd_cross: if terms { vec![0.5; 2] } else { vec![] },
                mmd_reference: if terms { vec![0.0; 2] } else { vec![] },
                ..PerTask::default()
            },
            ..StageMetrics::default()
        };
        let (a, b, old) = (stage(0.2, true), stage(0.4, true), stage(0.6, false));
        let both = StageMetrics::seed_mean(&[&a, &b]).unwrap();
        assert_relative_eq!(both.per_task.mmd[1], 0.3, epsilon = 1e-12);
        assert_relative_eq!(both.per_task.mmd_generated[0], 1.3, epsilon = 1e-12);
        assert_eq!(both.per_task.mmd_cross, vec![0.5, 0.5]);
        // A file from before the terms existed still averages; the terms are then dropped.
        let mixed = StageMetrics::seed_mean(&[&a, &old]).unwrap();
        assert_relative_eq!(mixed.mmd, 0.4, epsilon = 1e-12);
        assert!(mixed.per_task.mmd_generated.is_empty() && mixed.per_task.mmd_cross.is_empty());
        // and such a file reads without them.
        let json = serde_json::to_string(&old).unwrap();
        assert!(!json.contains("mmd_generated"));
        let back: StageMetrics = serde_json::from_str(&json).unwrap();
        assert!(back.per_task.mmd_reference.is_empty());
    }

    #[test]
    fn the_arm_gets_the_papers_figures_from_the_shipped_weights() {
        let weights = shipped_weights(Bench::Kinova, Method::XFlowMp);
        let mut planner = load_planner(Bench::Kinova, &weights, None).unwrap();
        let data = Bench::Kinova.dataset(false).unwrap();
        let groups = &data.test.by_task()[..1];
        let dir = std::env::temp_dir().join(format!("xflowmp-figures-{}", std::process::id()));
        draw_figures(&mut planner, Bench::Kinova, Method::XFlowMp, groups, &dir).unwrap();
        let read = |name: &str| {
            std::fs::read_to_string(dir.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
        };
        // Figure 3: every sample's end-effector path over the experts', in two views.
        let samples = read("kinova-xflowmp-task0.svg");
        assert!(samples.contains("xflowmp — test task 0: experts (grey), samples (blue)"));
        assert!(samples.contains("of 25 feasible"));
        let paths = |colour: &str| samples.matches(colour).count();
        // 25 samples and one legend entry, in each of the two views.
        assert_eq!(paths("stroke=\"#1F77B4\""), 2 * (25 + 1));
        // The one sample with its joint profiles.
        assert!(read("kinova-xflowmp-task0-arm.svg").contains("joint_7"));
        // Figure 2: the states at four flow times.
        for s in ["0.25", "0.50", "0.75", "0.90"] {
            let svg = read(&format!("kinova-xflowmp-evolution-s{s}.svg"));
            assert!(
                svg.contains(&format!("XFlowMP evolution at s = {s}: 10 states")),
                "{s}"
            );
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn fnv1a_matches_the_published_test_vectors() {
        // The FNV reference's 64-bit FNV-1a values.
        assert_eq!(fnv1a_64([]), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a_64(*b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fnv1a_64(*b"foobar"), 0x8594_4171_f739_67e8);
    }

    #[test]
    fn task_ids_tell_tasks_apart_and_repeat_for_the_same_task() {
        let task = |start: [f32; 2], goal: [f32; 2], class: Option<usize>| {
            xflowmp_motion::Task::with_class(start.to_vec(), goal.to_vec(), class).unwrap()
        };
        let a = task([0.1, 0.2], [0.9, 0.8], None);
        let id = task_id(3, &a);
        assert!(id.starts_with("3:") && id.len() == 2 + 16, "{id}");
        assert_eq!(task_id(3, &a.clone()), id);
        // Another index, start, goal (a swap too) or class is another task.
        assert_eq!(task_id(4, &a), format!("4:{}", &id[2..]));
        let moved = [
            // One ulp off.
            task(
                [0.1, f32::from_bits(0.2f32.to_bits() + 1)],
                [0.9, 0.8],
                None,
            ),
            task([0.9, 0.8], [0.1, 0.2], None),
            task([0.1, 0.2], [0.9, 0.8], Some(0)),
        ];
        for other in &moved {
            assert_ne!(task_id(3, other), id, "{other:?}");
        }
    }

    #[test]
    fn seed_means_refuse_seeds_on_other_tasks() {
        let stage = |ids: &[&str]| StageMetrics {
            per_task: PerTask {
                task_ids: ids.iter().map(|s| s.to_string()).collect(),
                mmd: vec![1.0, 2.0],
                tj_mean: vec![1.0, 2.0],
                ec_mean: vec![1.0, 2.0],
                ..PerTask::default()
            },
            ..StageMetrics::default()
        };
        let (a, b, c, old) = (
            stage(&["0:aa", "1:bb"]),
            stage(&["0:aa", "1:bb"]),
            stage(&["0:aa", "1:cc"]),
            stage(&[]),
        );
        let same = StageMetrics::seed_mean(&[&a, &b]).unwrap();
        assert_eq!(same.per_task.task_ids, a.per_task.task_ids);
        assert!(StageMetrics::seed_mean(&[&a, &c]).is_none());
        // A file from before the ids existed still averages, without ids.
        let mixed = StageMetrics::seed_mean(&[&a, &old]).unwrap();
        assert!(mixed.per_task.task_ids.is_empty());
        assert!(!serde_json::to_string(&old).unwrap().contains("task_ids"));
    }

    #[test]
    fn paired_t_by_hand() {
        // d = (1, 2, 3): mean 2, s_d = 1, t = 2/(1/√3) = 2√3; 2 degrees of freedom → 4.303.
        let (mean, t, critical) = paired_t(&[2.0, 4.0, 6.0], &[1.0, 2.0, 3.0]).unwrap();
        assert!((mean - 2.0).abs() < 1e-12);
        assert!((t - 2.0 * 3f64.sqrt()).abs() < 1e-12, "{t}");
        approx::assert_abs_diff_eq!(critical, 4.3027, epsilon = 1e-4);
        assert!(paired_t(&[1.0], &[2.0]).is_none());
        assert!(paired_t(&[1.0, 2.0], &[2.0]).is_none());
        // 40 tasks: t_{0.975, 39} = 2.0227, above the normal 1.96 it tends to.
        let a: Vec<f64> = (0..40).map(f64::from).collect();
        let b: Vec<f64> = a.iter().map(|x| x - 1.0 + 0.01 * (x % 3.0)).collect();
        approx::assert_abs_diff_eq!(paired_t(&a, &b).unwrap().2, 2.0227, epsilon = 1e-4);
        approx::assert_abs_diff_eq!(critical_t(1e6), 1.96, epsilon = 1e-3);
        // Whole ν of the old table, and no critical value without degrees of freedom.
        approx::assert_abs_diff_eq!(critical_t(1.0), 12.706, epsilon = 5e-4);
        approx::assert_abs_diff_eq!(critical_t(19.0), 2.093, epsilon = 5e-4);
        assert_eq!(critical_t(0.0), f64::INFINITY);
    }

    #[test]
    fn a_win_within_the_task_to_task_spread_is_called_a_tie() {
        let with_tasks = |mmd: Vec<f64>| {
            let mut r = result(
                mmd.iter().sum::<f64>() / mmd.len() as f64,
                1.0,
                1.0,
                10,
                1.0,
            );
            r.metrics.per_task.mmd = mmd;
            r
        };
        let mut rows = BTreeMap::new();
        // XFlowMP lower on average (1.0 against 1.1) but not task by task: d = (−0.3, 0.5, −0.3,
        // 0.5), s_d = 0.462, t = 0.1/(0.462/2) = 0.43.
        rows.insert("fm", with_tasks(vec![1.0, 1.2, 0.8, 1.4]));
        rows.insert("xflowmp", with_tasks(vec![1.3, 0.7, 1.1, 0.9]));
        let md = claims_markdown("rpm", &rows, "after projection and repair");
        assert!(
            md.contains("| XFlowMP has the lowest MMD | xflowmp | 1.0000 | 1.1000 (fm) | +9.1 % | +0.43 (±3.18) | reproduced, but a tie (not significant) |"),
            "{md}"
        );
        // Consistently lower on every task: significant.
        rows.insert("xflowmp", with_tasks(vec![0.9, 1.1, 0.7, 1.3]));
        let md = claims_markdown("rpm", &rows, "after projection and repair");
        assert!(md.contains("| reproduced |"), "{md}");
    }

    #[test]
    fn the_before_repair_claims_are_computed_from_the_before_repair_metrics() {
        let with_view = |r: MethodResult, mmd: f64, feasible: usize, ok: f64| MethodResult {
            without_repair: StageMetrics {
                mmd,
                tj_mean: 10.0 * mmd,
                ec_mean: mmd,
                tasks_feasible: feasible,
                sample_success_rate: ok,
                ..StageMetrics::default()
            },
            ..r
        };
        let mut rows = BTreeMap::new();
        // Final view: FM wins MMD; before repair XFlowMP does, and fewer tasks are feasible.
        rows.insert("fm", with_view(result(1.0, 1.0, 1.0, 10, 1.0), 3.0, 2, 0.1));
        rows.insert(
            "xflowmp",
            with_view(result(2.0, 2.0, 2.0, 10, 1.0), 2.0, 4, 0.25),
        );
        let md = without_repair_markdown("rpm", &rows);
        assert!(
            md.contains("| xflowmp | 2.000 | 20.000 ± 0.000 | 2.000 ± 0.000 | 4/10 | 0.25 |"),
            "{md}"
        );
        // (3 − 2)/3 = 33.3 % better than FM.
        assert!(md.contains("| XFlowMP has the lowest MMD | xflowmp | 2.0000 | 3.0000 (fm) | +33.3 % | – | reproduced |"), "{md}");
        assert!(md.contains("| XFlowMP feasible on every test task | – | 4/10 | fm 2/10 | – | – | **not reproduced** |"), "{md}");
        assert!(
            md.contains(
                "every XFlowMP sample feasible after projection, before repair | – | 25.0 %"
            ),
            "{md}"
        );
    }
}
