//! `cargo xtask ablate`: the sampler ablation that chooses the planner's default settings
//! (ODE or SDE, solver, steps, drift form, inpainting, the projection's derivative tracking β),
//! measured on a validation split whose tasks are in neither the training nor the test set.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::Context;
use serde::Serialize;
use xflowmp::{DriftForm, SamplerSettings};
use xflowmp_bridge::Method;
use xflowmp_data::lasa::LasaConfig;
use xflowmp_data::{KinovaShelfConfig, TaskGroup};
use xflowmp_integrate::{AdaptiveSdeSettings, SolverConfig, TimeGrid, Tsit45Settings};

use crate::bench::{file_label, load_planner, rpm_config, shipped_weights, workspace_root, Bench};
use crate::sample::write_atomic;
use crate::train::TRAINING_INFO_KEY;
use crate::verify::{class_references, evaluate_planner, MethodResult};

/// Options of `ablate`.
#[derive(Debug, clap::Args)]
pub struct AblateArgs {
    /// Benchmark (validation splits: [`validation_groups`]; LASA's needs a validation model).
    #[arg(long, value_enum, default_value = "rpm")]
    pub bench: Bench,
    /// Method whose shipped weights are ablated.
    #[arg(long, default_value = "xflowmp")]
    pub method: Method,
    /// Weights file (default: the shipped weights of the method).
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// Validation tasks.
    #[arg(long, default_value_t = 10)]
    pub tasks: usize,
    /// Samples per task.
    #[arg(long, default_value_t = 25)]
    pub n: usize,
    /// Write the table to docs/ablation-<bench>-<method>.md (else only print it).
    #[arg(long)]
    pub write: bool,
    /// Record the best row's settings in the weights file (`xflowmp.sampler`), so the planner
    /// and the xtask use them by default.
    #[arg(long)]
    pub adopt: bool,
    /// Evaluate one row only, the settings recorded in the weights file (else the planner's
    /// defaults): compares weights files (order k, σ, steps) on the validation split.
    #[arg(long)]
    pub single: bool,
    /// With `--single`: one row per repair weight `w` (`SamplerSettings::repair_weight`), e.g.
    /// `1e-2,1e-3,1e-4`.
    #[arg(long, value_delimiter = ',')]
    pub repair_weight: Vec<f64>,
    /// With `--single`: one row per projection tracking weight β
    /// (`SamplerSettings::derivative_tracking`), e.g. `0,0.1,1` (with `--repair-weight`, one
    /// row per pair).
    #[arg(long, value_delimiter = ',')]
    pub tracking: Vec<f64>,
    /// With `--single`: this solver (JSON, as `sample --solver`) instead of the recorded one,
    /// with the probability-flow drift for an ODE solver and the SDE drift for a stochastic one.
    #[arg(long)]
    pub solver: Option<String>,
    /// With `--single`: this time grid (JSON, as `sample --time-grid`).
    #[arg(long, value_parser = crate::bench::parse_time_grid)]
    pub time_grid: Option<TimeGrid>,
    /// Tasks to evaluate on: `validation` (unseen tasks, the default) or `train` (tasks of
    /// the training split, see [`train_groups`], with their training experts as the MMD
    /// reference). The gap between the two separates underfitting from a failure to generalise
    /// to new tasks.
    #[arg(long, value_enum, default_value = "validation")]
    pub split: Split,
}

/// Which tasks `ablate` evaluates on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Split {
    /// Tasks drawn with seed 1 ([`validation_groups`]): in neither the training nor the test
    /// set.
    Validation,
    /// Tasks of the training split (seen in training; [`train_groups`]).
    Train,
}

/// One row of the ablation.
#[derive(Debug, Serialize)]
struct Row {
    label: String,
    settings: SamplerSettings,
    field_evals: f64,
    mmd_raw: f64,
    mmd_se: f64,
    mmd_before_repair_se: f64,
    tj_raw_median: f64,
    #[serde(flatten)]
    result: MethodResult,
}

/// The validation split: tasks in neither the training nor the test set, with their experts
/// as the MMD reference. RobotPointMass: `tasks` tasks drawn with another seed (1; training and
/// test use 0). Kinova: the same, `tasks` rounded up to a whole number per shelf cell (6
/// cells, so 10 gives 12), with one training task per cell that nothing uses (the generator
/// needs one). LASA: its 30 shapes are all in training, so its validation tasks are a second
/// held-out demonstration of each shape ([`LasaConfig::validation`]: demo 5, the test demo 6
/// in neither split), `tasks` of them spread over the shapes, the reference every demo 0–5 of
/// the shape. Only a model trained without demo 5 (`train --validation-model`) may be
/// measured there; `weights` is checked for it.
pub fn validation_groups(
    bench: Bench,
    tasks: usize,
    weights: &std::path::Path,
) -> anyhow::Result<Vec<TaskGroup>> {
    anyhow::ensure!(tasks > 0, "ask for at least one validation task");
    let data = match bench {
        Bench::Rpm => {
            let mut cfg = rpm_config(false);
            cfg.seed = VALIDATION_SEED;
            cfg.train_tasks = 1;
            cfg.test_tasks = tasks;
            cfg.load_or_generate()
                .with_context(|| format!("validation split {}", cfg.cache_path().display()))?
        }
        Bench::Kinova => {
            let cfg = kinova_validation_config(tasks);
            cfg.load_or_generate()
                .with_context(|| format!("validation split {}", cfg.cache_path().display()))?
        }
        Bench::Lasa => {
            ensure_trained_on(weights, &LasaConfig::validation())?;
            let data = Bench::lasa_validation_dataset()?;
            let mut spread = spread_over(data.test.by_task(), tasks, "validation")?;
            class_references(&[&data.train, &data.test], &mut spread)?;
            return Ok(spread);
        }
    };
    Ok(data.test.by_task())
}

/// Fails unless the weights' training record names the LASA data set `cfg`: a model that has
/// seen a split's held-out demonstrations says nothing about generalising to them.
fn ensure_trained_on(weights: &std::path::Path, cfg: &LasaConfig) -> anyhow::Result<()> {
    let model = xflowmp_nets::Model::load(weights)?;
    let record: Option<LasaConfig> = model
        .info
        .get(TRAINING_INFO_KEY)
        .and_then(|r| serde_json::from_str::<serde_json::Value>(r).ok())
        .and_then(|r| serde_json::from_value(r.get("dataset")?.clone()).ok());
    anyhow::ensure!(
        record.as_ref() == Some(cfg),
        "{} was trained on LASA data {record:?}, not on the validation split's training set \
         {cfg:?}: its validation demonstrations were seen in training. Train a validation \
         model with `cargo xtask train --bench lasa --validation-model --method …` and pass it \
         with --weights",
        weights.display()
    );
    Ok(())
}

/// `tasks` of `groups`, evenly spaced (LASA's tasks run shape by shape, so they cover the
/// shapes).
fn spread_over<T: Clone>(groups: Vec<T>, tasks: usize, split: &str) -> anyhow::Result<Vec<T>> {
    let n = groups.len();
    anyhow::ensure!(
        n >= tasks,
        "the {split} split has {n} tasks, fewer than the {tasks} asked for"
    );
    Ok((0..tasks).map(|i| groups[i * n / tasks].clone()).collect())
}

/// Seed of the validation splits (training and test use 0).
const VALIDATION_SEED: u64 = 1;

/// The Kinova shelf settings of the validation split: the benchmark's, with
/// [`VALIDATION_SEED`], one training task per cell and `⌈tasks / cells⌉` test tasks per cell.
/// The split's own duration `T` may differ from the training set's; the normalised motions
/// (over `u ∈ [0, 1]`) that MMD compares do not depend on it.
fn kinova_validation_config(tasks: usize) -> KinovaShelfConfig {
    let mut cfg = KinovaShelfConfig::default();
    cfg.seed = VALIDATION_SEED;
    cfg.train_tasks_per_mode = 1;
    cfg.test_tasks_per_mode = tasks.div_ceil(cfg.modes.len());
    cfg
}

/// `tasks` tasks of the training split, with their training experts as the MMD reference.
/// RobotPointMass and Kinova: the first ones (independent draws; Kinova's cycle through the
/// shelf cells). LASA: evenly spaced over the split, whose tasks run shape by shape, so that
/// they cover the shapes; as `verify` does on the test tasks, the reference is every
/// demonstration of the task's shape, here the training ones only (six), so that nothing of
/// the test split enters.
pub fn train_groups(bench: Bench, tasks: usize) -> anyhow::Result<Vec<TaskGroup>> {
    anyhow::ensure!(tasks > 0, "ask for at least one training task");
    let data = bench.dataset(false)?;
    let groups = data.train.by_task();
    Ok(match bench {
        Bench::Lasa => {
            let mut spread = spread_over(groups, tasks, "training")?;
            class_references(&[&data.train], &mut spread)?;
            spread
        }
        Bench::Rpm | Bench::Kinova => {
            let n = groups.len();
            anyhow::ensure!(
                n >= tasks,
                "the training split has {n} tasks, fewer than the {tasks} asked for"
            );
            groups.into_iter().take(tasks).collect()
        }
    })
}

/// The settings compared: every solver of the integrate crate at a few budgets, both drift forms
/// that keep the marginals (and the paper's Algorithm 1 where there is a score), inpainting, all
/// with the default projection (β = [`SamplerSettings::default`]'s); then β itself on two
/// solvers.
fn grid(has_score: bool) -> Vec<(String, SamplerSettings)> {
    let base = SamplerSettings::default();
    let ode = |solver: SolverConfig| SamplerSettings {
        solver,
        form: DriftForm::ProbabilityFlow,
        ..base.clone()
    };
    let mut g = vec![
        (
            "ODE euler ×10".into(),
            ode(SolverConfig::Euler { steps: 10 }),
        ),
        (
            "ODE euler ×40".into(),
            ode(SolverConfig::Euler { steps: 40 }),
        ),
        ("ODE heun ×10".into(), ode(SolverConfig::Heun { steps: 10 })),
        ("ODE rk4 ×5".into(), ode(SolverConfig::Rk4 { steps: 5 })),
        ("ODE rk4 ×10".into(), ode(SolverConfig::Rk4 { steps: 10 })),
        ("ODE rk4 ×25".into(), ode(SolverConfig::Rk4 { steps: 25 })),
        (
            "ODE euler ×10, grid ρ 2".into(),
            SamplerSettings {
                time_grid: TimeGrid::Power { rho: 2.0 },
                ..ode(SolverConfig::Euler { steps: 10 })
            },
        ),
        (
            "ODE euler ×10, grid ρ 3".into(),
            SamplerSettings {
                time_grid: TimeGrid::Power { rho: 3.0 },
                ..ode(SolverConfig::Euler { steps: 10 })
            },
        ),
        (
            "ODE rk4 ×5, grid ρ 2".into(),
            SamplerSettings {
                time_grid: TimeGrid::Power { rho: 2.0 },
                ..ode(SolverConfig::Rk4 { steps: 5 })
            },
        ),
        (
            "ODE tsit45 rtol 1e-3".into(),
            ode(SolverConfig::Tsit45(Tsit45Settings {
                rtol: 1e-3,
                atol: 1e-4,
                ..Tsit45Settings::default()
            })),
        ),
        (
            "ODE rk4 ×10 + inpainting".into(),
            SamplerSettings {
                inpaint: true,
                ..ode(SolverConfig::Rk4 { steps: 10 })
            },
        ),
    ];
    if has_score {
        let sde = |solver: SolverConfig| SamplerSettings {
            solver,
            form: DriftForm::Sde,
            ..base.clone()
        };
        g.push((
            "SDE euler–maruyama ×40".into(),
            sde(SolverConfig::EulerMaruyama { steps: 40 }),
        ));
        g.push((
            "SDE euler–maruyama ×100".into(),
            sde(SolverConfig::EulerMaruyama { steps: 100 }),
        ));
        g.push((
            "SDE stochastic heun rtol 1e-2".into(),
            sde(SolverConfig::StochasticHeun(AdaptiveSdeSettings {
                rtol: 1e-2,
                atol: 1e-3,
                ..AdaptiveSdeSettings::default()
            })),
        ));
        g.push((
            "paper Alg. 1 (v − ½σ²s) rk4 ×10".into(),
            SamplerSettings {
                form: DriftForm::PaperAlgorithm1,
                ..ode(SolverConfig::Rk4 { steps: 10 })
            },
        ));
    }
    let tsit45 = ode(SolverConfig::Tsit45(Tsit45Settings {
        rtol: 1e-3,
        atol: 1e-4,
        ..Tsit45Settings::default()
    }));
    for (label, solver, beta) in [
        ("ODE tsit45 rtol 1e-3", &tsit45, 0.0),
        ("ODE tsit45 rtol 1e-3", &tsit45, 0.1),
        ("ODE tsit45 rtol 1e-3", &tsit45, 10.0),
        ("ODE rk4 ×10", &ode(SolverConfig::Rk4 { steps: 10 }), 0.0),
    ] {
        g.push((
            format!("{label}, projection β {beta}"),
            SamplerSettings {
                derivative_tracking: beta,
                ..solver.clone()
            },
        ));
    }
    g
}

pub fn run(args: AblateArgs) -> anyhow::Result<()> {
    let weights = args
        .weights
        .clone()
        .unwrap_or_else(|| shipped_weights(args.bench, args.method));
    anyhow::ensure!(
        args.split == Split::Validation || args.bench == Bench::Lasa || !(args.write || args.adopt),
        "--write and --adopt choose the planner's defaults, which must be measured on the \
         validation split, not on training tasks (only LASA may choose on its training tasks: \
         its validation split measures models trained without it, not the shipped ones)"
    );
    anyhow::ensure!(
        args.single || (args.solver.is_none() && args.time_grid.is_none()),
        "--solver and --time-grid choose the row of --single; the full grid has its own rows"
    );
    let groups = match args.split {
        Split::Validation => validation_groups(args.bench, args.tasks, &weights)?,
        Split::Train => train_groups(args.bench, args.tasks)?,
    };
    let threads = rayon::current_num_threads();
    let mut planner = load_planner(args.bench, &weights, Some(&SamplerSettings::default()))?;
    let has_score = planner.bridge().has_score();
    let mut rows = Vec::new();
    let rows_to_run = if args.single {
        let model = xflowmp_nets::Model::load(&weights)?;
        let recorded = xflowmp::recorded_settings(&model)?;
        let label = if recorded.is_some() {
            "recorded settings"
        } else {
            "default settings"
        };
        let mut settings = recorded.unwrap_or_default();
        let mut label = label.to_string();
        if let Some(j) = &args.solver {
            settings.solver = crate::bench::parse_solver(j)?;
            settings.form = crate::bench::default_form(&settings.solver);
            label = format!("{label}, solver {j}");
        }
        if let Some(g) = args.time_grid {
            settings.time_grid = g;
            label = format!("{label}, grid {}", serde_json::to_string(&g)?);
        }
        // One row per (repair weight, β) pair; an empty list keeps the settings' own value.
        let weights = values_or(&args.repair_weight, settings.repair_weight);
        let betas = values_or(&args.tracking, settings.derivative_tracking);
        let mut rows = Vec::new();
        for &w in &weights {
            for &beta in &betas {
                let mut row_label = label.clone();
                if !args.repair_weight.is_empty() {
                    row_label = format!("{row_label}, repair w {w:e}");
                }
                if !args.tracking.is_empty() {
                    row_label = format!("{row_label}, projection β {beta}");
                }
                let row = SamplerSettings {
                    repair_weight: w,
                    derivative_tracking: beta,
                    ..settings.clone()
                };
                rows.push((row_label, row));
            }
        }
        rows
    } else {
        grid(has_score)
    };
    for (label, settings) in rows_to_run {
        planner.settings = settings.clone();
        let e = evaluate_planner(&mut planner, &groups, args.n, threads)
            .with_context(|| format!("ablation row '{label}'"))?;
        eprintln!(
            "{label:34} evals {:6.1}  MMD {:7.3} (raw {:7.3})  TJ raw median {:10.3e}  feasible {}/{}  ok {:.2} (raw {:.2})  {:.3} s",
            e.field_evals, e.result.metrics.mmd, e.mmd_raw, e.tj_raw_median, e.result.metrics.tasks_feasible,
            e.result.tasks_total, e.result.metrics.sample_success_rate, e.result.sample_success_rate_raw,
            e.result.plan_time_median_s
        );
        let w = &e.result.without_repair;
        eprintln!(
            "{:34} before repair: MMD {:7.3}  TJ {:9.3}  EC {:7.3}  feasible {}/{}  ok {:.2}",
            "",
            w.mmd,
            w.tj_mean,
            w.ec_mean,
            w.tasks_feasible,
            e.result.tasks_total,
            w.sample_success_rate
        );
        rows.push(Row {
            label,
            settings,
            field_evals: e.field_evals,
            mmd_raw: e.mmd_raw,
            mmd_se: e.mmd_se,
            mmd_before_repair_se: e.mmd_before_repair_se,
            tj_raw_median: e.tj_raw_median,
            result: e.result,
        });
    }
    let name = format!("ablation-{}-{}", args.bench.key(), args.method.key());
    let json = workspace_root().join(format!("target/verify/{name}.json"));
    std::fs::create_dir_all(json.parent().context("no folder")?)?;
    write_atomic(&json, serde_json::to_string_pretty(&rows)?.as_bytes())?;
    let best = best_row(&rows, groups.len() * args.n).context("no ablation rows")?;
    let mut md = markdown(
        args.bench,
        args.split,
        &rows,
        &weights,
        groups.len(),
        args.n,
        threads,
    );
    let _ = writeln!(
        md,
        "\nChosen (one-standard-error rule, three times: the rows within one binomial standard \
         error of the highest share of samples feasible after projection and repair tie; among \
         them those within one standard error (over tasks) of the lowest MMD; among those the \
         ones within one standard error of the lowest MMD before repair; then the most feasible \
         tasks, the fewest field evaluations, the lowest MMD): **{}**.",
        rows[best].label
    );
    if args.adopt {
        let mut model = xflowmp_nets::Model::load(&weights)?;
        model.info.insert(
            xflowmp::SAMPLER_INFO_KEY.into(),
            serde_json::to_string(&rows[best].settings)?,
        );
        model.save(&weights)?;
        eprintln!("adopted '{}' → {}", rows[best].label, weights.display());
    }
    println!("{md}");
    if args.write {
        let path = workspace_root().join(format!("docs/{name}.md"));
        write_atomic(&path, md.as_bytes())?;
        eprintln!("table → {}", path.display());
    }
    Ok(())
}

/// Index of the best row, by the one-standard-error rule applied three times. Quality first:
/// the rows whose sample success rate is within one binomial standard error `√(p(1−p)/N)` of
/// the best rate `p` (`N` samples drawn) tie, since differences that size are noise; among
/// them, the rows whose MMD after repair is within one standard error (over tasks) of the
/// lowest tie again; among those, the rows whose MMD before repair (after the projection alone)
/// is within one standard error of their lowest. The last step keeps the planner from choosing
/// a sampler whose samples only the repair makes look good: the network's motions should tie
/// too. Among what is left, the most feasible tasks, then the fewest field evaluations (the
/// cost, deterministic unlike wall time), then the lowest MMD win.
fn best_row(rows: &[Row], samples: usize) -> Option<usize> {
    let best = rows
        .iter()
        .map(|r| r.result.metrics.sample_success_rate)
        .fold(f64::NAN, f64::max);
    let se = (best * (1.0 - best) / samples.max(1) as f64).sqrt();
    let successful: Vec<usize> = (0..rows.len())
        .filter(|&i| rows[i].result.metrics.sample_success_rate >= best - se)
        .collect();
    let after_repair = within_one_se_of_lowest(&successful, |i| {
        (rows[i].result.metrics.mmd, rows[i].mmd_se)
    });
    let before_repair = within_one_se_of_lowest(&after_repair, |i| {
        (
            rows[i].result.without_repair.mmd,
            rows[i].mmd_before_repair_se,
        )
    });
    let key = |r: &Row| {
        (
            -(r.result.metrics.tasks_feasible as f64),
            r.field_evals,
            r.result.metrics.mmd,
        )
    };
    before_repair.into_iter().min_by(|&a, &b| {
        key(&rows[a])
            .partial_cmp(&key(&rows[b]))
            .unwrap_or(std::cmp::Ordering::Equal)
    })
}

/// `values`, or `own` alone when there are none.
fn values_or(values: &[f64], own: f64) -> Vec<f64> {
    if values.is_empty() {
        vec![own]
    } else {
        values.to_vec()
    }
}

/// The candidates whose value is at most the lowest value plus that row's standard error
/// (`value_and_se(i) = (value, se)`).
fn within_one_se_of_lowest(
    candidates: &[usize],
    value_and_se: impl Fn(usize) -> (f64, f64),
) -> Vec<usize> {
    let (lowest, se) = candidates
        .iter()
        .map(|&i| value_and_se(i))
        .fold((f64::INFINITY, 0.0), |a, b| if b.0 < a.0 { b } else { a });
    candidates
        .iter()
        .copied()
        .filter(|&i| value_and_se(i).0 <= lowest + se)
        .collect()
}

fn markdown(
    bench: Bench,
    split: Split,
    rows: &[Row],
    weights: &std::path::Path,
    tasks: usize,
    n: usize,
    threads: usize,
) -> String {
    let mut s = String::new();
    let split = match split {
        Split::Validation if bench == Bench::Lasa => format!(
            "validation tasks (lasa: demo {} of each shape, held out of the validation model's \
             training set, as is the test demo; the MMD reference is the shape's demos 0–{0})",
            LasaConfig::VALIDATION_DEMO
        ),
        Split::Validation => format!(
            "validation tasks ({}, seed {VALIDATION_SEED}: in neither the training nor the test set)",
            bench.key()
        ),
        Split::Train => format!(
            "training tasks ({}: seen in training; the MMD reference is the training experts)",
            bench.key()
        ),
    };
    let plural = if threads == 1 { "" } else { "s" };
    let file = file_label(weights);
    let _ = writeln!(
        s,
        "Sampler ablation of `{file}` on {tasks} {split}, {n} samples each, {threads} rayon thread{plural} \
         (`cargo xtask ablate --write`). \"raw\" is the network's output with endpoints set; the \
         \"before repair\" columns are after the projection; the others after projection and \
         repair. β is the projection's derivative \
         tracking (`SamplerSettings::derivative_tracking`; 0 = Euclidean projection of the \
         positions).\n"
    );
    let _ = writeln!(
        s,
        "| sampler | β | field evals | MMD | MMD raw | MMD before repair | TJ | TJ before repair | EC | TJ raw median | feasible tasks | samples ok (raw) | time median (s) |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for r in rows {
        let _ = writeln!(
            s,
            "| {} | {} | {:.0} | {:.3} | {:.3} | {:.3} | {:.3e} | {:.3e} | {:.2} | {:.3e} | {}/{} | {:.2} ({:.2}) | {:.3} |",
            r.label,
            r.settings.derivative_tracking,
            r.field_evals,
            r.result.metrics.mmd,
            r.mmd_raw,
            r.result.without_repair.mmd,
            r.result.metrics.tj_mean,
            r.result.without_repair.tj_mean,
            r.result.metrics.ec_mean,
            r.tj_raw_median,
            r.result.metrics.tasks_feasible,
            r.result.tasks_total,
            r.result.metrics.sample_success_rate,
            r.result.sample_success_rate_raw,
            r.result.plan_time_median_s
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::verify::StageMetrics;

    fn row(label: &str, success: f64, tasks: usize, evals: f64, mmd: f64) -> Row {
        Row {
            label: label.into(),
            settings: SamplerSettings::default(),
            field_evals: evals,
            mmd_raw: mmd,
            mmd_se: 0.02,
            mmd_before_repair_se: 0.02,
            tj_raw_median: 0.0,
            result: MethodResult {
                metrics: StageMetrics {
                    mmd,
                    sample_success_rate: success,
                    tasks_feasible: tasks,
                    ..StageMetrics::default()
                },
                tasks_total: 10,
                // Unless a test says otherwise, the repair leaves the MMD alone.
                without_repair: StageMetrics {
                    mmd,
                    ..StageMetrics::default()
                },
                ..MethodResult::default()
            },
        }
    }

    fn before_repair(mut r: Row, mmd: f64) -> Row {
        r.result.without_repair.mmd = mmd;
        r
    }

    #[test]
    fn one_standard_error_rule_prefers_the_cheaper_tie() {
        // N = 250: p = 0.30 has SE 0.029, so 0.28 ties and 0.25 does not; MMD SE 0.02.
        let rows = vec![
            row("accurate", 0.30, 10, 136.0, 1.34),
            row("cheap tie", 0.28, 10, 20.0, 1.35),
            row("cheapest, worse", 0.25, 10, 10.0, 1.30),
            row("tie, fewer tasks", 0.29, 9, 5.0, 1.34),
            row("cheap, blurry", 0.29, 10, 10.0, 1.40),
        ];
        // "cheap, blurry" ties on success but its MMD is beyond 1.34 + 0.02.
        assert_eq!(best_row(&rows, 250), Some(1));
        // With ten times the samples the SE shrinks to 0.009 and only the best remains.
        assert_eq!(best_row(&rows, 2500), Some(0));
        assert_eq!(best_row(&[], 250), None);
    }

    #[test]
    fn a_sampler_that_only_ties_after_the_repair_loses() {
        // After repair all three tie (1.34 … 1.35, SE 0.02); before repair the cheapest is
        // 0.08 above the lowest (beyond its SE), so the next-cheapest wins.
        let rows = vec![
            before_repair(row("accurate", 1.0, 10, 40.0, 1.34), 1.40),
            before_repair(row("cheap", 1.0, 10, 20.0, 1.35), 1.41),
            before_repair(
                row("cheapest, repaired into shape", 1.0, 10, 10.0, 1.34),
                1.48,
            ),
        ];
        assert_eq!(best_row(&rows, 250), Some(1));
        // Before-repair values within the SE of each other change nothing: the cheapest wins.
        let rows = vec![
            before_repair(row("accurate", 1.0, 10, 40.0, 1.34), 1.40),
            before_repair(row("cheapest", 1.0, 10, 10.0, 1.35), 1.415),
        ];
        assert_eq!(best_row(&rows, 250), Some(1));
    }

    #[test]
    fn within_one_se_uses_the_lowest_rows_error() {
        let values = [(1.0, 0.1), (1.09, 0.5), (1.11, 0.0)];
        assert_eq!(
            within_one_se_of_lowest(&[0, 1, 2], |i| values[i]),
            vec![0, 1]
        );
        assert_eq!(within_one_se_of_lowest(&[2], |i| values[i]), vec![2]);
        assert!(within_one_se_of_lowest(&[], |i| values[i]).is_empty());
    }

    #[test]
    fn kinovas_validation_split_is_another_seed_with_whole_cells() {
        let test = KinovaShelfConfig::default();
        for (asked, per_cell) in [(1, 1), (6, 1), (7, 2), (10, 2), (12, 2)] {
            let cfg = kinova_validation_config(asked);
            assert_eq!(cfg.test_tasks_per_mode, per_cell, "{asked} tasks");
            assert_eq!(cfg.test_tasks(), per_cell * test.modes.len());
            assert_eq!(cfg.train_tasks_per_mode, 1);
            assert_ne!(
                cfg.seed, test.seed,
                "the validation tasks must be other draws"
            );
            assert_ne!(cfg.cache_path(), test.cache_path());
            // Everything else is the benchmark's.
            assert_eq!(cfg.planner, test.planner);
            assert_eq!(cfg.modes, test.modes);
        }
    }

    #[test]
    fn lasas_validation_split_takes_only_a_model_that_has_not_seen_it() {
        // The shipped LASA weights were trained on demos 0–5: refused, with what to do.
        let shipped = shipped_weights(Bench::Lasa, Method::XFlowMp);
        let err = validation_groups(Bench::Lasa, 10, &shipped)
            .unwrap_err()
            .to_string();
        assert!(err.contains("--validation-model"), "{err}");
        // The same network recorded as trained on the validation split's training set passes
        // the check; a missing record does not.
        let mut model = xflowmp_nets::Model::load(&shipped).unwrap();
        let dir = std::env::temp_dir().join(format!("xflowmp-ablate-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("lasa-validation.safetensors");
        let record = serde_json::json!({ "dataset": LasaConfig::validation() });
        model
            .info
            .insert(TRAINING_INFO_KEY.into(), record.to_string());
        model.save(&path).unwrap();
        ensure_trained_on(&path, &LasaConfig::validation()).unwrap();
        assert!(ensure_trained_on(&path, &LasaConfig::default()).is_err());
        model.info.remove(TRAINING_INFO_KEY);
        model.save(&path).unwrap();
        assert!(ensure_trained_on(&path, &LasaConfig::validation()).is_err());
        std::fs::remove_dir_all(&dir).ok();

        let none = validation_groups(Bench::Kinova, 0, &shipped)
            .unwrap_err()
            .to_string();
        assert!(none.contains("at least one"), "{none}");
    }

    #[test]
    fn tasks_are_spread_evenly_over_the_split() {
        let shapes: Vec<usize> = (0..30).collect();
        assert_eq!(
            spread_over(shapes.clone(), 4, "validation").unwrap(),
            [0, 7, 15, 22]
        );
        assert_eq!(
            spread_over(shapes.clone(), 30, "validation").unwrap(),
            shapes
        );
        let err = spread_over(shapes, 31, "validation")
            .unwrap_err()
            .to_string();
        assert!(err.contains("fewer than the 31"), "{err}");
    }
}
