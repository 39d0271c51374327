//! The sampler ablation: its rows (one sampler, or one trained model, measured on a split),
//! the grid of samplers compared, rows stored and read back (one run per training seed
//! averaged task by task), and the rule that chooses among them, with its constants.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use xflowmp::{DriftForm, Guidance, Planner, ProjectionSpace, SamplerSettings};
use xflowmp_data::lasa::LasaConfig;
use xflowmp_data::TaskGroup;
use xflowmp_eval::paired_t;
use xflowmp_integrate::{AdaptiveSdeSettings, SolverConfig, TimeGrid, Tsit45Settings};

use crate::benchmark::Bench;
use crate::error::{bail, ensure, write_atomic, OptionExt, Result, ResultExt};
use crate::protocol::{
    evaluate_planner, expert_stats, MethodResult, StageMetrics, Unguided, UnguidedStage,
};
use crate::splits::{Split, VALIDATION_SEED};

/// One row of the ablation: a sampler (or a trained model) and what it measured.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Row {
    /// What the row is, for the table.
    pub label: String,
    /// The sampler settings measured.
    pub settings: SamplerSettings,
    /// Mean field evaluations (drift calls) per planning call.
    pub field_evals: f64,
    /// Field plus score passes per planning call: the cost [`cheapest_of_the_last_stage`]
    /// compares. NaN in rows read from a file written before it existed, until
    /// [`count_network_passes`] fills it.
    #[serde(default = "not_counted")]
    pub network_evals: f64,
    /// MMD of the raw samples (network output with endpoints set).
    pub mmd_raw: f64,
    /// Median TJ of the raw samples.
    pub tj_raw_median: f64,
    /// Samples drawn per task (`--n`); `None` in rows stored by older versions, which did not
    /// record it.
    #[serde(default)]
    pub samples_per_task: Option<usize>,
    /// What the row was measured on (`None` in rows stored by older versions and in rows
    /// averaged over seeds): [`resumed_rows`] checks it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measured_on: Option<MeasuredOn>,
    /// In a row averaged over seeds ([`mean_over_seeds`]), the rayon threads each seed's row
    /// was measured with (`result.threads` keeps the first's); empty otherwise.
    #[serde(skip)]
    pub seed_threads: Vec<usize>,
    /// The metrics, as a `results.json` row.
    #[serde(flatten)]
    pub result: MethodResult,
}

impl Row {
    /// Two lines on the measured row: its cost, MMD (raw too), raw TJ, feasibility and time,
    /// then the motions before repair.
    pub fn summary(&self) -> String {
        let (m, w) = (&self.result.metrics, &self.result.without_repair);
        format!(
            "{:34} network evals {:6.1}  MMD {:7.3} (raw {:7.3})  TJ raw median {:10.3e}  feasible {}/{}  ok {:.2} (raw {:.2})  {:.3} s\n\
             {:34} before repair: MMD {:7.3}  TJ {:9.3}  EC {:7.3}  feasible {}/{}  ok {:.2}",
            self.label, self.network_evals, m.mmd, self.mmd_raw, self.tj_raw_median,
            m.tasks_feasible, self.result.tasks_total, m.sample_success_rate,
            self.result.sample_success_rate_raw, self.result.plan_time_median_s,
            "", w.mmd, w.tj_mean, w.ec_mean, w.tasks_feasible, self.result.tasks_total,
            w.sample_success_rate
        )
    }
}

/// The weights and split a row was measured on; with the row's task count and samples per
/// task, what a resumed grid must share with the rows it keeps.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct MeasuredOn {
    /// SHA-256 of the weights file, lowercase hex.
    pub weights_sha256: String,
    /// `validation` or `train` ([`Split`]).
    pub split: String,
}

impl MeasuredOn {
    /// The weights file at `weights` (hashed) and `split`.
    pub fn new(weights: &Path, split: Split) -> Result<Self> {
        Ok(Self {
            weights_sha256: xflowmp_data::hash::sha256_file(weights)
                .with_context(|| format!("hashing {}", weights.display()))?,
            split: split.key().into(),
        })
    }
}

/// The settings compared: every solver of the integrate crate at a few budgets, both drift forms
/// that keep the marginals (and the paper's Algorithm 1 where there is a score), inpainting, all
/// with the projection's β = `beta`; then other values of β itself on two solvers.
pub fn grid(has_score: bool, beta: f64) -> Vec<(String, SamplerSettings)> {
    let base = SamplerSettings {
        derivative_tracking: beta,
        ..SamplerSettings::default()
    };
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

/// The rows of `--from-json`: one stored run's as they are, or, for one run per training seed
/// (the same grid, the same rows in the same order), each row's mean over the runs
/// ([`mean_over_seeds`]), so that one sampler is chosen for every seed's model.
pub fn seed_mean_rows(
    paths: &[PathBuf],
    planner: &mut Planner,
    tasks: usize,
    n: usize,
) -> Result<Vec<Row>> {
    ensure!(!paths.is_empty(), "no stored runs to read");
    let mut runs = Vec::with_capacity(paths.len());
    for path in paths {
        runs.push(stored_rows(path, planner, tasks, n)?);
    }
    if runs.len() == 1 {
        return Ok(runs.remove(0));
    }
    let labels: Vec<String> = runs[0].iter().map(|r| r.label.clone()).collect();
    for (path, run) in paths.iter().zip(&runs).skip(1) {
        ensure!(
            run.len() == labels.len() && run.iter().zip(&labels).all(|(r, l)| &r.label == l),
            "{} holds other rows than {}: one run per seed, of the same grid in the same order",
            path.display(),
            paths[0].display()
        );
    }
    let mut per_row: Vec<Vec<Row>> = labels.iter().map(|_| Vec::new()).collect();
    for run in runs {
        for (i, row) in run.into_iter().enumerate() {
            per_row[i].push(row);
        }
    }
    labels
        .iter()
        .zip(per_row)
        .map(|(label, rows)| mean_over_seeds(label, rows))
        .collect()
}

/// The candidates of `--compare` ([`compared_candidate`]), which must share their sampler, and
/// the fewest seeds any of them has.
pub fn compared_candidates(
    specs: &[String],
    planner: &mut Planner,
    tasks: usize,
    n: usize,
) -> Result<(Vec<Row>, usize)> {
    let mut rows: Vec<Row> = Vec::new();
    let mut seeds = usize::MAX;
    for spec in specs {
        let (row, row_seeds) = compared_candidate(spec, planner, tasks, n)?;
        if let Some(first) = rows.first() {
            ensure!(
                row.settings == first.settings,
                "'{}' and '{}' were measured with different samplers: --compare compares \
                 models under one sampler",
                first.label,
                row.label
            );
        }
        seeds = seeds.min(row_seeds);
        rows.push(row);
    }
    Ok((rows, seeds))
}

/// One candidate of `--compare`, `LABEL=FILE,FILE,…`: the mean over its files' rows (one row
/// each, stored by `ablate --single` on `tasks` tasks) and the number of files (seeds).
pub fn compared_candidate(
    spec: &str,
    planner: &mut Planner,
    tasks: usize,
    n: usize,
) -> Result<(Row, usize)> {
    let (label, files) = spec.split_once('=').with_context(|| {
        format!("--compare '{spec}' is not LABEL=FILE[,FILE…] (one stored row per seed)")
    })?;
    let mut rows = Vec::new();
    for file in files.split(',').filter(|f| !f.is_empty()) {
        let path = Path::new(file);
        let mut stored = stored_rows(path, planner, tasks, n)?;
        ensure!(
            stored.len() == 1,
            "{file} holds {} rows: --compare takes one row per file (from `ablate --single`)",
            stored.len()
        );
        rows.append(&mut stored);
    }
    let seeds = rows.len();
    Ok((mean_over_seeds(label, rows)?, seeds))
}

/// The row of a candidate measured once per training seed (`rows`, on the same tasks with
/// the same sampler): every metric is the mean over the seeds, task by task too
/// ([`StageMetrics::seed_mean`]; the fewest feasible tasks of any seed), the worst goal error,
/// and the mean of the medians for the raw TJ and the plan time. The rule then compares
/// candidates on their per-task seed means, as `cargo xtask seeds` compares methods.
pub fn mean_over_seeds(label: &str, rows: Vec<Row>) -> Result<Row> {
    let first = rows
        .first()
        .context("a candidate needs at least one file")?;
    for r in &rows[1..] {
        ensure!(
            r.settings == first.settings
                && r.result.tasks_total == first.result.tasks_total
                && r.samples_per_task == first.samples_per_task,
            "the seeds of '{label}' were not measured alike: '{}' and '{}' differ in sampler \
             settings or tasks",
            first.label,
            r.label
        );
    }
    let seeds = rows.len() as f64;
    let mean = |value: fn(&Row) -> f64| rows.iter().map(value).sum::<f64>() / seeds;
    let stage = |stage: fn(&Row) -> &StageMetrics| {
        let stages: Vec<&StageMetrics> = rows.iter().map(stage).collect();
        StageMetrics::seed_mean(&stages)
            .with_context(|| format!("the seeds of '{label}' have different per-task lists"))
    };
    let result = MethodResult {
        metrics: stage(|r| &r.result.metrics)?,
        without_repair: stage(|r| &r.result.without_repair)?,
        tasks_total: first.result.tasks_total,
        sample_success_rate_raw: mean(|r| r.result.sample_success_rate_raw),
        sample_repaired_rate: mean(|r| r.result.sample_repaired_rate),
        goal_error_max: rows
            .iter()
            .map(|r| r.result.goal_error_max)
            .fold(0.0, f64::max),
        plan_time_median_s: mean(|r| r.result.plan_time_median_s),
        plan_time_std_s: mean(|r| r.result.plan_time_std_s),
        threads: first.result.threads,
        unguided: unguided_seed_mean(&rows),
    };
    Ok(Row {
        label: format!(
            "{label} ({} seed{})",
            rows.len(),
            if rows.len() == 1 { "" } else { "s" }
        ),
        settings: first.settings.clone(),
        field_evals: mean(|r| r.field_evals),
        network_evals: mean(|r| r.network_evals),
        mmd_raw: mean(|r| r.mmd_raw),
        tj_raw_median: mean(|r| r.tj_raw_median),
        samples_per_task: first.samples_per_task,
        measured_on: None,
        seed_threads: thread_counts(&rows),
        result,
    })
}

/// The mean over seeds of the rows' unguided stages ([`StageMetrics::seed_mean`] and the mean
/// of the median plan times), when every row has one.
fn unguided_seed_mean(rows: &[Row]) -> Option<UnguidedStage> {
    let stages: Vec<&UnguidedStage> = rows
        .iter()
        .map(|r| r.result.unguided.as_ref())
        .collect::<Option<_>>()?;
    let before: Vec<&StageMetrics> = stages.iter().map(|u| &u.before_repair).collect();
    Some(UnguidedStage {
        before_repair: StageMetrics::seed_mean(&before)?,
        plan_time_median_s: stages.iter().map(|u| u.plan_time_median_s).sum::<f64>()
            / stages.len() as f64,
    })
}

/// The distinct rayon thread counts `rows` were measured with, each seed's for rows averaged
/// over seeds, in increasing order.
pub fn thread_counts(rows: &[Row]) -> Vec<usize> {
    let mut counts: Vec<usize> = rows
        .iter()
        .flat_map(|r| {
            if r.seed_threads.is_empty() {
                vec![r.result.threads]
            } else {
                r.seed_threads.clone()
            }
        })
        .collect();
    counts.sort_unstable();
    counts.dedup();
    counts
}

/// The value of [`Row::network_evals`] not yet counted.
fn not_counted() -> f64 {
    f64::NAN
}

/// Sets each row's network passes the way the planner counts them (field passes, twice when
/// the row's settings evaluate the score net too), for rows that were stored without them.
pub fn count_network_passes(rows: &mut [Row], planner: &mut Planner) {
    for row in rows.iter_mut().filter(|r| r.network_evals.is_nan()) {
        planner.settings = row.settings.clone();
        let per_field_pass = if planner.evaluates_score() { 2.0 } else { 1.0 };
        row.network_evals = per_field_pass * row.field_evals;
    }
}

/// The rows stored at `path` by an earlier run on `tasks` tasks with `n` samples each (checked
/// where the rows record it), with their network passes.
pub fn stored_rows(path: &Path, planner: &mut Planner, tasks: usize, n: usize) -> Result<Vec<Row>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut rows: Vec<Row> = serde_json::from_str(&text)
        .with_context(|| format!("{} is not a stored ablation", path.display()))?;
    ensure!(!rows.is_empty(), "{} holds no rows", path.display());
    for r in &rows {
        ensure!(
            r.result.tasks_total == tasks && r.result.metrics.per_task.mmd.len() == tasks,
            "row '{}' of {} was measured on {} tasks, not the {tasks} asked for (pass the \
             stored run's --tasks)",
            r.label,
            path.display(),
            r.result.tasks_total
        );
        ensure!(
            r.samples_per_task.is_none_or(|stored| stored == n),
            "row '{}' of {} drew {} samples per task, not the {n} asked for (pass the stored \
             run's --n)",
            r.label,
            path.display(),
            r.samples_per_task.unwrap_or_default()
        );
    }
    count_network_passes(&mut rows, planner);
    Ok(rows)
}

/// What [`measure_rows`] reports as it goes.
#[derive(Debug, Clone, Copy)]
pub enum Progress<'a> {
    /// `stored` of the grid's `total` rows were read back from the rows file `path`.
    Resumed {
        /// Rows already measured.
        stored: usize,
        /// Rows of the grid.
        total: usize,
        /// The rows file.
        path: &'a Path,
    },
    /// A row was measured (and stored, with a rows file).
    Measured(&'a Row),
    /// Something went wrong without stopping the row (see `Evaluation::warnings`).
    Warning(&'a str),
}

impl std::fmt::Display for Progress<'_> {
    /// One line on a resumed grid, a warning, or the two lines of [`Row::summary`].
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Progress::Resumed {
                stored,
                total,
                path,
            } => write!(
                f,
                "{stored} of {total} rows already measured in {}",
                path.display()
            ),
            Progress::Warning(w) => write!(f, "warning: {w}"),
            Progress::Measured(row) => f.write_str(&row.summary()),
        }
    }
}

/// Measures the rows `rows_to_run` (label and settings) on `groups`, `n` samples per task
/// ([`evaluate_planner`], without the unguided comparison), each recording `measured_on`.
/// With `rows_file`, the rows are stored there as each is measured and, when it already holds
/// rows of this grid ([`resumed_rows`]), only the rows after them are measured.
#[allow(clippy::too_many_arguments)]
pub fn measure_rows(
    planner: &mut Planner,
    groups: &[TaskGroup],
    n: usize,
    threads: usize,
    rows_to_run: Vec<(String, SamplerSettings)>,
    measured_on: &MeasuredOn,
    rows_file: Option<&Path>,
    mut progress: impl FnMut(Progress<'_>),
) -> Result<Vec<Row>> {
    let mut rows = Vec::new();
    if let Some(path) = rows_file.filter(|p| p.exists()) {
        rows = stored_rows(path, planner, groups.len(), n)?;
        resumed_rows(&rows, &rows_to_run, measured_on)
            .with_context(|| format!("resuming the grid stored in {}", path.display()))?;
        progress(Progress::Resumed {
            stored: rows.len(),
            total: rows_to_run.len(),
            path,
        });
    }
    let done = rows.len();
    for (label, settings) in rows_to_run.into_iter().skip(done) {
        planner.settings = settings.clone();
        let e = evaluate_planner(planner, groups, n, threads, Unguided::Skip)
            .with_context(|| format!("ablation row '{label}'"))?;
        for w in &e.warnings {
            progress(Progress::Warning(w));
        }
        rows.push(Row {
            label,
            settings,
            field_evals: e.field_evals,
            network_evals: e.network_evals,
            mmd_raw: e.mmd_raw,
            tj_raw_median: e.tj_raw_median,
            samples_per_task: Some(n),
            measured_on: Some(measured_on.clone()),
            seed_threads: Vec::new(),
            result: e.result,
        });
        if let Some(path) = rows_file {
            write_atomic(path, serde_json::to_string_pretty(&rows)?.as_bytes())
                .with_context(|| format!("storing the rows in {}", path.display()))?;
        }
        if let Some(row) = rows.last() {
            progress(Progress::Measured(row));
        }
    }
    Ok(rows)
}

/// Checks that `stored`, rows an interrupted run kept in its `--rows-file`, are the first rows
/// of `grid` (same labels and settings, in order) measured on `measured_on` (same weights and
/// split), so that measuring the rest completes the same grid. The task count and samples per
/// task are checked where the rows are read ([`stored_rows`]).
pub fn resumed_rows(
    stored: &[Row],
    grid: &[(String, SamplerSettings)],
    measured_on: &MeasuredOn,
) -> Result<()> {
    ensure!(
        stored.len() <= grid.len(),
        "{} rows stored, the grid asked for has {}",
        stored.len(),
        grid.len()
    );
    for (i, (row, (label, settings))) in stored.iter().zip(grid).enumerate() {
        ensure!(
            &row.label == label,
            "stored row {i} is '{}', the grid's row {i} is '{label}' (another grid: pass another \
             --rows-file)",
            row.label
        );
        ensure!(
            &row.settings == settings,
            "stored row {i} '{label}' was measured with other settings than the grid's ({} \
             against {}; another --tracking?)",
            serde_json::to_string(&row.settings)?,
            serde_json::to_string(settings)?
        );
        match &row.measured_on {
            Some(on) if on == measured_on => {}
            Some(on) => bail!(
                "stored row '{label}' was measured on weights {} ({} split), not on {} ({} \
                 split)",
                on.weights_sha256,
                on.split,
                measured_on.weights_sha256,
                measured_on.split
            ),
            None => bail!(
                "stored row '{label}' does not record the weights it was measured on, so it \
                 cannot be resumed"
            ),
        }
    }
    Ok(())
}

/// Settings measured on weights of this `bridge` and `layout` may be recorded in `target` only
/// if it is the same method (bridge) on the same layout: a sampler chosen for one method's
/// networks says nothing about another's.
pub fn ensure_same_kind(
    bridge: &xflowmp_bridge::Bridge,
    layout: &xflowmp_motion::MotionLayout,
    space: xflowmp_motion::MotionSpace,
    target: &xflowmp_nets::Model,
) -> Result<()> {
    ensure!(
        *bridge == target.bridge,
        "the measured weights' bridge {bridge:?} is not the target's {:?}",
        target.bridge
    );
    ensure!(
        *layout == target.layout,
        "the measured weights' layout {layout:?} is not the target's {:?}",
        target.layout
    );
    ensure!(
        space == target.space,
        "the measured weights' space {space:?} is not the target's {:?}",
        target.space
    );
    Ok(())
}

/// A row is not a candidate when its motions' mean TJ (after projection and repair) exceeds
/// this multiple of the experts' mean TJ on the same tasks: an order of magnitude jerkier than
/// the demonstrations is not a motion a user wants, whatever its MMD (on LASA the Euclidean
/// projection, β = 0, keeps the network's white noise, TJ ≈ 2·10⁷ against the experts' 10³,
/// and tied the lowest MMD).
pub const SMOOTHNESS_GUARD: f64 = 10.0;

/// A guided row is not a candidate when its motions' mean TJ *before* the repair exceeds this
/// multiple of the experts' mean TJ: guidance that clears the obstacles by bending the samples
/// sharply would hand the user a jerkier plan than the repair does (the guidance issue's bound
/// on guided motions, 3× the experts').
pub const GUIDED_SMOOTHNESS_GUARD: f64 = 3.0;

/// Two rows tie on MMD when the higher mean is within this fraction of the lower, whatever
/// the paired test says: retraining the same configuration with another seed moves MMD by more
/// (LASA XFlowMP over three seeds 0.948 ± 0.015, RobotPointMass FM two seeds 3 % apart), so a
/// smaller sampler difference is not one a user can rely on, and without the margin a
/// consistent 0.1 % difference decided alone, before TJ and EC were weighed.
pub const MMD_PRACTICAL_MARGIN: f64 = 0.01;

/// The rule that chooses a row, in stages, each keeping the rows it does not drop (returned in
/// order and named, for [`rule_trace`]; [`cheapest_of_the_last_stage`] then picks the winner).
/// Smoothness first: rows whose mean TJ is above
/// [`SMOOTHNESS_GUARD`] × `experts_tj` are dropped (unless every row is). Then quality, each
/// step keeping the rows that tie with the best: the sample success rate within one binomial
/// standard error `√(p(1−p)/N)` of the best rate `p` (`N` samples drawn); the MMD after repair
/// not significantly above the lowest row's; among those, the MMD before repair (after the
/// projection alone) not significantly above their lowest (this step keeps the planner from
/// choosing a sampler whose samples only the repair makes look good); among those, the TJ
/// after repair, then the EC after repair, each not significantly above the lowest left (the
/// issue's three metrics in its order, MMD first: a rule in which only the guard looked at
/// TJ took the cheapest of samplers that tied on MMD however much jerkier).
/// "Not significantly above" is `verify`'s test of the paper's claims ([`tied_with_lowest`]):
/// every row is measured on the same tasks with the same seeds, so rows are compared task by
/// task; for the two MMD steps a mean within [`MMD_PRACTICAL_MARGIN`] of the lowest ties too.
/// Among what is left, the most feasible tasks, then the fewest network passes per plan (the
/// cost, deterministic unlike wall time: field passes plus score passes, so XFlowMP's SDE at
/// `n` steps costs `2n`; rows of older versions counted the field passes only), then the lowest MMD
/// win ([`cheapest_of_the_last_stage`]).
pub fn rule_stages(rows: &[Row], samples: usize, experts_tj: f64) -> Vec<Stage> {
    let all: Vec<usize> = (0..rows.len()).collect();
    let smooth: Vec<usize> = all
        .iter()
        .copied()
        .filter(|&i| rows[i].result.metrics.tj_mean <= SMOOTHNESS_GUARD * experts_tj)
        .filter(|&i| {
            rows[i].settings.guidance.is_none()
                || rows[i].result.without_repair.tj_mean <= GUIDED_SMOOTHNESS_GUARD * experts_tj
        })
        .collect();
    let candidates = if smooth.is_empty() { all } else { smooth };
    let best = candidates
        .iter()
        .map(|&i| rows[i].result.metrics.sample_success_rate)
        .fold(f64::NAN, f64::max);
    let se = (best * (1.0 - best) / samples.max(1) as f64).sqrt();
    let successful: Vec<usize> = candidates
        .iter()
        .copied()
        .filter(|&i| rows[i].result.metrics.sample_success_rate >= best - se)
        .collect();
    let mut stages = vec![
        ("smoothness guard", candidates),
        ("success rate", successful),
    ];
    // The same tie test on each per-task metric in turn: MMD after repair, MMD before it (both
    // with the practical margin), TJ, EC.
    let per_task_metrics: [(&str, PerTaskMetric, f64); 4] = [
        (
            "MMD after repair",
            |r| &r.result.metrics.per_task.mmd,
            MMD_PRACTICAL_MARGIN,
        ),
        (
            "MMD before repair",
            |r| &r.result.without_repair.per_task.mmd,
            MMD_PRACTICAL_MARGIN,
        ),
        ("TJ", |r| &r.result.metrics.per_task.tj_mean, 0.0),
        ("EC", |r| &r.result.metrics.per_task.ec_mean, 0.0),
    ];
    for (name, metric, margin) in per_task_metrics {
        let kept = tied_with_lowest(&stages[stages.len() - 1].1, margin, |i| metric(&rows[i]));
        stages.push((name, kept));
    }
    stages
}

/// The index of the best row: among those the last of [`rule_stages`] kept, the most feasible
/// tasks, then the fewest network passes, then the lowest MMD.
pub fn cheapest_of_the_last_stage(rows: &[Row], stages: &[Stage]) -> Option<usize> {
    let tied = stages.last().map_or(&[][..], |(_, kept)| kept.as_slice());
    let key = |r: &Row| {
        (
            -(r.result.metrics.tasks_feasible as f64),
            r.network_evals,
            r.result.metrics.mmd,
        )
    };
    tied.iter().copied().min_by(|&a, &b| {
        key(&rows[a])
            .partial_cmp(&key(&rows[b]))
            .unwrap_or(std::cmp::Ordering::Equal)
    })
}

/// One line per stage of the rule: the rows each stage dropped, by label.
pub fn rule_trace(rows: &[Row], stages: &[Stage]) -> String {
    let mut before: Vec<usize> = (0..rows.len()).collect();
    let mut s = String::from("How the rule got there, stage by stage:\n");
    for (name, kept) in stages {
        let dropped: Vec<&str> = before
            .iter()
            .filter(|i| !kept.contains(i))
            .map(|&i| rows[i].label.as_str())
            .collect();
        let dropped = if dropped.is_empty() {
            "none".to_string()
        } else {
            dropped.join("; ")
        };
        let _ = writeln!(s, "- {name}: {} left; dropped: {dropped}", kept.len());
        before = kept.clone();
    }
    s
}

/// One stage of the rule: its name and the rows (indices) it kept.
pub type Stage = (&'static str, Vec<usize>);

/// One per-task metric of a row (the values of its tasks, in order).
pub type PerTaskMetric = fn(&Row) -> &[f64];

/// The values `--single` crosses: one row per combination, an empty list keeping the
/// settings' own value.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RowLists {
    /// Repair weights `w` (`SamplerSettings::repair_weight`).
    pub repair_weight: Vec<f64>,
    /// Projection tracking weights β (`SamplerSettings::derivative_tracking`).
    pub tracking: Vec<f64>,
    /// Prior scales τ (`SamplerSettings::prior_scale`).
    pub prior_scale: Vec<f64>,
    /// Guidance settings (`None`: off).
    pub guidance: Vec<Option<Guidance>>,
    /// Projection spaces.
    pub projection_space: Vec<ProjectionSpace>,
}

/// `--single`'s rows: one per combination of the `--repair-weight`, `--tracking` and
/// `--prior-scale` values (an empty list keeps `settings`' own value), each labelled by the
/// values its list gave.
pub fn single_rows(
    lists: &RowLists,
    settings: &SamplerSettings,
    label: &str,
) -> Vec<(String, SamplerSettings)> {
    let weights = values_or(&lists.repair_weight, settings.repair_weight);
    let betas = values_or(&lists.tracking, settings.derivative_tracking);
    let taus = values_or(&lists.prior_scale, settings.prior_scale);
    let guidances: Vec<Option<Guidance>> = if lists.guidance.is_empty() {
        vec![settings.guidance]
    } else {
        lists.guidance.clone()
    };
    let spaces = values_or(&lists.projection_space, settings.projection_space);
    let mut rows = Vec::new();
    for &w in &weights {
        for &beta in &betas {
            for ((&tau, &guidance), &space) in taus
                .iter()
                .flat_map(|t| guidances.iter().map(move |g| (t, g)))
                .flat_map(|tg| spaces.iter().map(move |s| (tg, s)))
            {
                let mut row_label = label.to_string();
                if !lists.repair_weight.is_empty() {
                    row_label = format!("{row_label}, repair w {w:e}");
                }
                if !lists.tracking.is_empty() {
                    row_label = format!("{row_label}, projection β {beta}");
                }
                if !lists.prior_scale.is_empty() {
                    row_label = format!("{row_label}, prior τ {tau}");
                }
                if !lists.guidance.is_empty() {
                    row_label = format!("{row_label}, {}", guidance_label(guidance.as_ref()));
                }
                if !lists.projection_space.is_empty() {
                    row_label = format!("{row_label}, projection in {space:?} space");
                }
                let row = SamplerSettings {
                    repair_weight: w,
                    derivative_tracking: beta,
                    prior_scale: tau,
                    guidance,
                    projection_space: space,
                    ..settings.clone()
                };
                rows.push((row_label, row));
            }
        }
    }
    rows
}

/// A row label's words for a guidance setting.
pub fn guidance_label(guidance: Option<&Guidance>) -> String {
    match guidance {
        None => "guidance off".into(),
        Some(g) => {
            let mut label = format!(
                "guidance s₀ {} λ {} c {} σ {} n {}",
                g.start, g.strength, g.clearance, g.smoothing, g.iterations
            );
            if g.stride != 1 {
                label += &format!(" k {}", g.stride);
            }
            label
        }
    }
}

/// `values`, or `own` alone when there are none.
fn values_or<T: Copy>(values: &[T], own: T) -> Vec<T> {
    if values.is_empty() {
        vec![own]
    } else {
        values.to_vec()
    }
}

/// The candidates whose per-task values (the same tasks, in order) are not significantly above
/// those of the candidate with the lowest mean: with `d_t = v_i,t − v_low,t` over `k` tasks,
/// candidate `i` ties when `d̄ ≤ t_{0.975, k−1} · s_d / √k` (the two-sided 5 % paired t test,
/// [`paired_t`], that `verify` applies to the paper's claims), or when its mean is within the
/// relative `margin` of the lowest, `v̄_i ≤ (1 + margin) · v̄_low`. With fewer than two tasks
/// there is no spread to test against, so only the lowest mean and the margin count.
pub fn tied_with_lowest<'a>(
    candidates: &[usize],
    margin: f64,
    per_task: impl Fn(usize) -> &'a [f64],
) -> Vec<usize> {
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let Some(&lowest) = candidates
        .iter()
        .min_by(|&&a, &&b| mean(per_task(a)).total_cmp(&mean(per_task(b))))
    else {
        return vec![];
    };
    let lowest_mean = mean(per_task(lowest));
    candidates
        .iter()
        .copied()
        .filter(|&i| {
            let own_mean = mean(per_task(i));
            i == lowest
                || own_mean <= (1.0 + margin) * lowest_mean
                || match paired_t(per_task(i), per_task(lowest)) {
                    Some((d, t, critical)) => d <= 0.0 || t <= critical,
                    None => own_mean <= lowest_mean,
                }
        })
        .collect()
}

/// What the rows of a table are.
pub enum Subject {
    /// Samplers of one weights file (its name), or the means over `seeds` stored runs, one per
    /// training seed's model (`--from-json A,B`), whose choice `--adopt` records in it or, with
    /// `--adopt-into`, in `adopted_into` (LASA's validation model measures for the shipped one).
    Samplers {
        /// The measured weights file's name.
        weights: String,
        /// Training seeds averaged per row.
        seeds: usize,
        /// The weights file the choice is recorded in, when not the measured one.
        adopted_into: Option<String>,
    },
    /// Trained models under one sampler (its settings), each the mean over its seeds.
    Models {
        /// The sampler's settings as one line of JSON.
        sampler: String,
    },
}

/// The settings of a row as one line of JSON, for the table's heading.
pub fn sampler_label(settings: &SamplerSettings) -> Result<String> {
    Ok(serde_json::to_string(settings)?)
}

/// The ablation's table: what its rows are (`subject`), on which `split` of `bench` with
/// `tasks` tasks and `n` samples each and the thread counts, the command that made it, then one
/// row per sampler or model (β, network passes, MMD raw / before / after repair, TJ, EC,
/// feasibility, time).
pub fn markdown(
    bench: Bench,
    split: Split,
    subject: &Subject,
    rows: &[Row],
    tasks: usize,
    n: usize,
    command: &str,
) -> String {
    let mut s = String::new();
    let threads = thread_counts(rows);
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
    let threads = match threads.as_slice() {
        [1] => "1 rayon thread".to_string(),
        [one] => format!("{one} rayon threads"),
        [first @ .., last] => format!(
            "{} and {last} rayon threads, rows or seeds measured with different counts and \
             the time column mixing them",
            first
                .iter()
                .map(usize::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        ),
        [] => "no rows".to_string(),
    };
    let (intro, first_column) = match subject {
        Subject::Samplers {
            weights,
            seeds: 1,
            adopted_into,
        } => (
            match adopted_into {
                Some(target) => {
                    format!("Sampler ablation of `{weights}` (the choice adopted into `{target}`)")
                }
                None => format!("Sampler ablation of `{weights}`"),
            },
            "sampler",
        ),
        Subject::Samplers {
            weights,
            seeds,
            adopted_into,
        } => (
            format!(
                "Sampler ablation over {seeds} training seeds' models, each row the mean of one \
                 stored run per seed task by task (`--from-json`; the choice is for `{}`),",
                adopted_into.as_ref().unwrap_or(weights)
            ),
            "sampler",
        ),
        Subject::Models { sampler } => (
            format!(
                "Comparison of trained models, each row the mean over its training seeds task by \
                 task, with the sampler `{sampler}`,"
            ),
            "model",
        ),
    };
    let _ = writeln!(
        s,
        "{intro} on {tasks} {split}, {n} samples each, {threads} \
         (`{command}`). \"raw\" is the network's output with endpoints set; the \
         \"before repair\" columns are after the projection; the others after projection and \
         repair. β is the projection's derivative \
         tracking (`SamplerSettings::derivative_tracking`; 0 = Euclidean projection of the \
         positions).\n"
    );
    let _ = writeln!(
        s,
        "| {first_column} | β | network evals | MMD | MMD raw | MMD before repair | TJ | TJ before repair | EC | TJ raw median | feasible tasks | samples ok (raw) | before repair: feasible tasks, samples ok | time median (s) |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for r in rows {
        let _ = writeln!(
            s,
            "| {} | {} | {:.0} | {:.3} | {:.3} | {:.3} | {:.3e} | {:.3e} | {:.2} | {:.3e} | {}/{} | {:.2} ({:.2}) | {}/{}, {:.3} | {:.3} |",
            r.label,
            r.settings.derivative_tracking,
            r.network_evals,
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
            r.result.without_repair.tasks_feasible,
            r.result.tasks_total,
            r.result.without_repair.sample_success_rate,
            r.result.plan_time_median_s
        );
    }
    s
}

/// The settings `--single` starts from, with their label: those recorded in the weights
/// file (`recorded settings`), else the planner's defaults (`default settings`); then
/// `solver` (with the drift form [`crate::sampler::default_form`] pairs with it; its label is
/// `solver_text`) and `time_grid` when given, each named in the label.
pub fn single_base(
    weights: &Path,
    solver: Option<(SolverConfig, &str)>,
    time_grid: Option<TimeGrid>,
) -> Result<(String, SamplerSettings)> {
    let model = xflowmp_nets::Model::load(weights)
        .with_context(|| format!("loading {}", weights.display()))?;
    let recorded = xflowmp::recorded_settings(&model)?;
    let mut label = match recorded {
        Some(_) => "recorded settings".to_string(),
        None => "default settings".to_string(),
    };
    let mut settings = recorded.unwrap_or_default();
    if let Some((solver, text)) = solver {
        settings.form = crate::sampler::default_form(&solver);
        settings.solver = solver;
        label = format!("{label}, solver {text}");
    }
    if let Some(g) = time_grid {
        settings.time_grid = g;
        label = format!("{label}, grid {}", serde_json::to_string(&g)?);
    }
    Ok((label, settings))
}

/// What the rule chose among a table's rows.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    /// The rule's stages and the rows each kept ([`rule_stages`]).
    pub stages: Vec<Stage>,
    /// The index of the chosen row ([`cheapest_of_the_last_stage`]).
    pub best: usize,
    /// The experts' mean TJ on the tasks, which the smoothness guard scales.
    pub experts_tj: f64,
}

/// Applies the rule to `rows` measured on `groups` with `n` samples per task and `seeds`
/// training seeds per row (every sample of every seed counts towards the binomial standard
/// error).
pub fn decide(rows: &[Row], groups: &[TaskGroup], n: usize, seeds: usize) -> Result<Decision> {
    let (experts_tj, _) = expert_stats(groups)?;
    let samples = groups.len() * n * seeds;
    let stages = rule_stages(rows, samples, experts_tj.mean);
    let best = cheapest_of_the_last_stage(rows, &stages).or_missing("no ablation rows")?;
    Ok(Decision {
        stages,
        best,
        experts_tj: experts_tj.mean,
    })
}

/// The paragraph that states the rule and its choice, then the rule's trace ([`rule_trace`]).
pub fn decision_markdown(rows: &[Row], decision: &Decision) -> String {
    let mut md = String::new();
    let _ = writeln!(
        md,
        "\nChosen (rows more than {SMOOTHNESS_GUARD}× as jerky as the experts (mean TJ \
         {:.3e}) are dropped; of the rest, those within one binomial standard error of the \
         highest share of samples feasible after projection and repair tie; among them those \
         whose MMD is not significantly above the lowest, task by task (paired t, 5 %, as \
         `verify`'s claims), or within {:.0} % of it; among those the same for the MMD \
         before repair, then (without the margin) for the TJ and then the EC after repair; \
         then the most feasible tasks, the fewest network passes (field plus score), the lowest MMD): **{}**.",
        decision.experts_tj,
        MMD_PRACTICAL_MARGIN * 100.0,
        rows.get(decision.best).map_or("none", |r| r.label.as_str())
    );
    let _ = write!(md, "\n{}", rule_trace(rows, &decision.stages));
    md
}

/// Records `settings` as the sampler of the weights file `target` (`xflowmp.sampler`), which
/// must hold the same method on the same layout and space as `measured`, the planner the
/// settings were measured with on the weights file `weights` ([`ensure_same_kind`]; not checked
/// when `target` is `weights`).
pub fn adopt_settings(
    measured: &Planner,
    weights: &Path,
    target: &Path,
    settings: &SamplerSettings,
) -> Result<()> {
    let mut model = xflowmp_nets::Model::load(target)
        .with_context(|| format!("weights to adopt into {}", target.display()))?;
    if target != weights {
        ensure_same_kind(
            measured.bridge(),
            &measured.layout(),
            measured.space(),
            &model,
        )
        .with_context(|| format!("adopting into {}", target.display()))?;
    }
    model.info.insert(
        xflowmp::SAMPLER_INFO_KEY.into(),
        serde_json::to_string(settings)?,
    );
    model.save(target)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::benchmark::{load_planner, shipped_weights};
    use crate::protocol::PerTask;
    use approx::assert_relative_eq;
    use xflowmp_bridge::Method;

    /// A row measured on four tasks, its per-task MMD [`per_task`]`(mmd, 0)` after repair and,
    /// unless a test says otherwise, before it (the repair leaves the MMD alone), with TJ 1.
    fn row(label: &str, success: f64, tasks: usize, evals: f64, mmd: f64) -> Row {
        let stage = |mmd: f64| StageMetrics {
            mmd,
            tj_mean: 1.0,
            sample_success_rate: success,
            tasks_feasible: tasks,
            per_task: PerTask {
                mmd: per_task(mmd, 0.0),
                ..Default::default()
            },
            ..StageMetrics::default()
        };
        Row {
            label: label.into(),
            settings: SamplerSettings::default(),
            field_evals: evals,
            network_evals: evals,
            mmd_raw: mmd,
            tj_raw_median: 0.0,
            samples_per_task: Some(25),
            measured_on: None,
            seed_threads: Vec::new(),
            result: MethodResult {
                metrics: stage(mmd),
                tasks_total: 10,
                without_repair: stage(mmd),
                ..MethodResult::default()
            },
        }
    }

    /// Four task values with mean `mean`: the task-to-task spread (shared by every row, so it
    /// cancels in the paired difference) plus `noise` on alternate tasks.
    fn per_task(mean: f64, noise: f64) -> Vec<f64> {
        vec![
            mean - 0.3 + noise,
            mean + 0.3 - noise,
            mean - 0.1 + noise,
            mean + 0.1 - noise,
        ]
    }

    /// The same row with `noise` on its per-task MMD, after and before repair.
    fn noisy(mut r: Row, noise: f64) -> Row {
        for stage in [&mut r.result.metrics, &mut r.result.without_repair] {
            stage.per_task.mmd = per_task(stage.mmd, noise);
        }
        r
    }

    fn before_repair(mut r: Row, mmd: f64) -> Row {
        r.result.without_repair.mmd = mmd;
        r.result.without_repair.per_task.mmd = per_task(mmd, 0.0);
        r
    }

    fn jerky(mut r: Row, tj: f64) -> Row {
        r.result.metrics.tj_mean = tj;
        r
    }

    /// The rule end to end, as `finish` applies it.
    fn best_row(rows: &[Row], samples: usize, experts_tj: f64) -> Option<usize> {
        cheapest_of_the_last_stage(rows, &rule_stages(rows, samples, experts_tj))
    }

    #[test]
    fn the_cheaper_row_wins_a_tie_and_loses_a_consistent_difference() {
        // N = 250: p = 0.30 has SE 0.029, so 0.28 ties and 0.25 does not.
        let rows = vec![
            row("accurate", 0.30, 10, 136.0, 1.34),
            // 0.02 above on average, ±0.05 task by task: d = (0.07, −0.03, 0.07, −0.03),
            // s_d = 0.058, t = 0.02/(0.058/2) = 0.69 < 3.18: a tie.
            noisy(row("cheap tie", 0.28, 10, 20.0, 1.36), 0.05),
            row("cheapest, less often feasible", 0.25, 10, 10.0, 1.30),
            row("tie, fewer tasks", 0.29, 9, 5.0, 1.34),
            // 0.02 above on every task: s_d = 0, a consistent difference.
            row("cheap, consistently blurrier", 0.29, 10, 10.0, 1.36),
        ];
        assert_eq!(best_row(&rows, 250, 1.0), Some(1));
        // With ten times the samples the binomial SE shrinks to 0.009 and only the best remains.
        assert_eq!(best_row(&rows, 2500, 1.0), Some(0));
        assert_eq!(best_row(&[], 250, 1.0), None);
    }

    #[test]
    fn a_sampler_that_only_ties_after_the_repair_loses() {
        // After repair all three tie (identical per task); before repair the cheapest is
        // 0.08 above the lowest on every task, so the next-cheapest wins.
        let rows = vec![
            before_repair(row("accurate", 1.0, 10, 40.0, 1.34), 1.40),
            before_repair(row("cheap", 1.0, 10, 20.0, 1.34), 1.40),
            before_repair(
                row("cheapest, repaired into shape", 1.0, 10, 10.0, 1.34),
                1.48,
            ),
        ];
        assert_eq!(best_row(&rows, 250, 1.0), Some(1));
    }

    #[test]
    fn motions_far_jerkier_than_the_experts_are_not_candidates() {
        // The white-noise row has the lowest MMD on every task, but a TJ 10⁴ × the experts'.
        let rows = vec![
            jerky(row("white noise", 1.0, 10, 10.0, 1.30), 1e4),
            row("smooth", 1.0, 10, 10.0, 1.34),
        ];
        assert_eq!(best_row(&rows, 250, 1.0), Some(1));
        // Exactly at the guard is allowed; if every row is too jerky, the rule still chooses.
        let rows = vec![
            jerky(row("at the guard", 1.0, 10, 10.0, 1.30), SMOOTHNESS_GUARD),
            row("smooth", 1.0, 10, 10.0, 1.34),
        ];
        assert_eq!(best_row(&rows, 250, 1.0), Some(0));
        assert_eq!(best_row(&rows, 250, 1e-3), Some(0));
    }

    /// `r` with per-task TJ and EC after repair `per_task(tj, 0)` and `per_task(ec, 0)`.
    fn smoothness(mut r: Row, tj: f64, ec: f64) -> Row {
        let m = &mut r.result.metrics;
        (m.tj_mean, m.ec_mean) = (tj, ec);
        m.per_task.tj_mean = per_task(tj, 0.0);
        m.per_task.ec_mean = per_task(ec, 0.0);
        r
    }

    #[test]
    fn among_mmd_ties_a_consistently_jerkier_or_costlier_sampler_loses() {
        // Every row has the same per-task MMD, before and after repair; the third row's TJ is
        // 20 above the lowest on average but ±60 task by task: d = (80, −40, 80, −40),
        // t = 20/(69.3/2) = 0.58, a TJ tie.
        let rows = |third_ec: f64| {
            let mut noisy_tj = smoothness(row("noisy TJ", 1.0, 10, 20.0, 1.34), 120.0, third_ec);
            noisy_tj.result.metrics.per_task.tj_mean = per_task(120.0, 60.0);
            vec![
                smoothness(row("smooth", 1.0, 10, 40.0, 1.34), 100.0, 4.0),
                // TJ 10 above the lowest on every task: significant, however cheap.
                smoothness(row("cheap, jerkier", 1.0, 10, 10.0, 1.34), 110.0, 4.0),
                noisy_tj,
            ]
        };
        // The noisy-TJ row ties on TJ and is cheaper than the smooth one, so it wins...
        assert_eq!(best_row(&rows(4.0), 250, 1e3), Some(2));
        // ...unless its EC is 0.1 above on every task: the EC step drops it.
        assert_eq!(best_row(&rows(4.1), 250, 1e3), Some(0));
    }

    #[test]
    fn the_trace_names_the_stage_each_row_dropped_at() {
        let mut rows = vec![
            jerky(row("white noise", 1.0, 10, 10.0, 1.30), 2e4),
            smoothness(row("smooth", 1.0, 10, 40.0, 1.34), 100.0, 4.0),
            smoothness(row("cheap, jerkier", 1.0, 10, 10.0, 1.34), 110.0, 4.0),
            smoothness(row("rarely feasible", 0.5, 10, 10.0, 1.34), 100.0, 4.0),
        ];
        rows[0].result.metrics.per_task.tj_mean = per_task(2e4, 0.0);
        let stages = rule_stages(&rows, 250, 1e3);
        assert_eq!(
            stages,
            vec![
                ("smoothness guard", vec![1, 2, 3]),
                ("success rate", vec![1, 2]),
                ("MMD after repair", vec![1, 2]),
                ("MMD before repair", vec![1, 2]),
                ("TJ", vec![1]),
                ("EC", vec![1]),
            ]
        );
        assert_eq!(best_row(&rows, 250, 1e3), Some(1));
        let trace = rule_trace(&rows, &stages);
        assert!(trace.contains("- smoothness guard: 3 left; dropped: white noise\n"));
        assert!(trace.contains("- success rate: 2 left; dropped: rarely feasible\n"));
        assert!(trace.contains("- MMD after repair: 2 left; dropped: none\n"));
        assert!(trace.contains("- TJ: 1 left; dropped: cheap, jerkier\n"));
    }

    #[test]
    fn the_cost_counts_the_score_passes_of_the_sde() {
        // Equal on every metric: the SDE at 40 drift calls runs 80 network passes (field and
        // score each call), more than the ODE's 60, so the ODE is the cheaper.
        let mut sde = smoothness(row("SDE ×40", 1.0, 10, 40.0, 1.34), 100.0, 4.0);
        sde.network_evals = 80.0;
        let ode = smoothness(row("ODE ×60", 1.0, 10, 60.0, 1.34), 100.0, 4.0);
        assert_eq!(best_row(&[sde, ode], 250, 1e3), Some(1));
    }

    #[test]
    fn an_mmd_within_the_practical_margin_lets_smoothness_decide() {
        // "sharp" is 0.5 % below "smooth" on every task, before and after repair: significant
        // to the paired test (s_d = 0) but inside the 1 % margin, so the TJ step decides.
        let sharp = 1.34 / (1.0 + MMD_PRACTICAL_MARGIN / 2.0);
        let rows = |smooth_mmd: f64| {
            vec![
                smoothness(row("sharp, jerky", 1.0, 10, 10.0, sharp), 200.0, 4.0),
                smoothness(row("smooth", 1.0, 10, 40.0, smooth_mmd), 100.0, 4.0),
            ]
        };
        assert_eq!(best_row(&rows(1.34), 250, 1e3), Some(1));
        // 2 % above on every task is outside the margin: MMD decides, as before.
        assert_eq!(best_row(&rows(sharp * 1.02), 250, 1e3), Some(0));
    }

    #[test]
    fn a_tie_is_the_paired_t_test_against_the_lowest() {
        let lowest = per_task(1.0, 0.0);
        // d = (0.02, 0.02, 0.02, 0.02): s_d = 0, significant however small.
        let consistent = per_task(1.02, 0.0);
        // d = (0.2, −0.1, 0.2, −0.1): d̄ = 0.05, s_d = 0.173, t = 0.58: a tie.
        let noisy = per_task(1.05, 0.15);
        // d̄ = 0.5 with the same noise: t = 5.8 > 3.18.
        let far = per_task(1.5, 0.15);
        let values = [consistent, lowest, noisy, far];
        let v = |i: usize| values[i].as_slice();
        assert_eq!(tied_with_lowest(&[0, 1, 2, 3], 0.0, v), vec![1, 2]);
        assert_eq!(tied_with_lowest(&[0, 3], 0.0, v), vec![0]);
        assert!(tied_with_lowest(&[], 0.0, v).is_empty());
        // A margin of 3 % makes the consistent 2 % a tie; 1 % does not, and 60 % takes all.
        assert_eq!(tied_with_lowest(&[0, 1, 2, 3], 0.03, v), vec![0, 1, 2]);
        assert_eq!(tied_with_lowest(&[0, 1, 2, 3], 0.01, v), vec![1, 2]);
        assert_eq!(tied_with_lowest(&[0, 1, 2, 3], 0.6, v), vec![0, 1, 2, 3]);
        // One task: no spread, only the lowest is kept, unless the other is within the margin.
        let one = [vec![1.0], vec![1.01]];
        assert_eq!(
            tied_with_lowest(&[0, 1], 0.0, |i| one[i].as_slice()),
            vec![0]
        );
        assert_eq!(
            tied_with_lowest(&[0, 1], 0.02, |i| one[i].as_slice()),
            vec![0, 1]
        );
    }

    #[test]
    fn the_grids_solver_rows_take_the_asked_beta_and_its_beta_rows_keep_theirs() {
        let default_beta = SamplerSettings::default().derivative_tracking;
        for (has_score, beta) in [(true, 0.0003), (false, default_beta)] {
            let rows = grid(has_score, beta);
            let (beta_rows, solver_rows): (Vec<_>, Vec<_>) = rows
                .iter()
                .partition(|(label, _)| label.contains("projection β"));
            assert_eq!(beta_rows.len(), 4);
            assert!(solver_rows
                .iter()
                .all(|(_, s)| s.derivative_tracking == beta));
            let betas: Vec<f64> = beta_rows
                .iter()
                .map(|(_, s)| s.derivative_tracking)
                .collect();
            assert_eq!(betas, [0.0, 0.1, 10.0, 0.0]);
            // Only a score net gets the SDE and Algorithm 1 rows.
            let sde = rows
                .iter()
                .any(|(_, s)| s.form != DriftForm::ProbabilityFlow);
            assert_eq!(sde, has_score);
        }
    }

    #[test]
    fn settings_are_adopted_only_into_weights_of_the_same_method_and_layout() {
        let load =
            |bench, method| xflowmp_nets::Model::load(&shipped_weights(bench, method)).unwrap();
        let lasa_xf = load(Bench::Lasa, Method::XFlowMp);
        let same_kind = |target: &xflowmp_nets::Model| {
            ensure_same_kind(&lasa_xf.bridge, &lasa_xf.layout, lasa_xf.space, target)
        };
        same_kind(&lasa_xf).unwrap();
        let err = same_kind(&load(Bench::Lasa, Method::Fm)).unwrap_err();
        assert!(err.to_string().contains("bridge"), "{err}");
        let err = same_kind(&load(Bench::Rpm, Method::XFlowMp)).unwrap_err();
        assert!(err.to_string().contains("layout"), "{err}");
        let mut spline = lasa_xf.clone();
        spline.space = xflowmp_motion::MotionSpace::Spline(xflowmp_motion::SplineSpace {
            control_points: 128,
            degree: 5,
        });
        let err = same_kind(&spline).unwrap_err();
        assert!(err.to_string().contains("space"), "{err}");
    }

    #[test]
    fn stored_rows_are_read_back_and_their_network_passes_counted_from_their_settings() {
        let dir = std::env::temp_dir().join(format!("xflowmp-ablate-json-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("ablation.json");
        // Rows as older versions stored them: no `network_evals`.
        let sde = SamplerSettings {
            solver: SolverConfig::EulerMaruyama { steps: 40 },
            form: DriftForm::Sde,
            ..SamplerSettings::default()
        };
        let mut rows = vec![row("ode", 1.0, 4, 20.0, 0.5), row("sde", 1.0, 4, 40.0, 0.4)];
        rows[1].settings = sde.clone();
        for r in &mut rows {
            r.result.tasks_total = 4;
        }
        let mut json: serde_json::Value = serde_json::to_value(&rows).unwrap();
        for r in json.as_array_mut().unwrap() {
            let r = r.as_object_mut().unwrap();
            r.remove("network_evals").unwrap();
            r.remove("samples_per_task").unwrap();
        }
        std::fs::write(&path, serde_json::to_string(&json).unwrap()).unwrap();
        // XFlowMP's SDE evaluates the score net at every field pass; its ODE does not.
        let mut xflowmp = load_planner(
            Bench::Rpm,
            &shipped_weights(Bench::Rpm, Method::XFlowMp),
            None,
        )
        .unwrap();
        // Nor the samples per task: any --n is taken on trust.
        let read = stored_rows(&path, &mut xflowmp, 4, 10).unwrap();
        assert_eq!(read.len(), 2);
        assert_eq!((read[0].network_evals, read[1].network_evals), (20.0, 80.0));
        assert_eq!(read[1].settings, sde);
        assert_eq!(read[1].result.metrics.per_task.mmd, per_task(0.4, 0.0));
        // FM's path has g = 0 and no score net: the SDE form costs its field passes only.
        let mut fm =
            load_planner(Bench::Rpm, &shipped_weights(Bench::Rpm, Method::Fm), None).unwrap();
        let read = stored_rows(&path, &mut fm, 4, 25).unwrap();
        assert_eq!(read[1].network_evals, 40.0);
        // A count already stored is kept, and the wrong task count is refused.
        let stored = serde_json::to_string(&rows).unwrap();
        std::fs::write(
            &path,
            stored.replace("\"network_evals\":40.0", "\"network_evals\":7.0"),
        )
        .unwrap();
        assert_eq!(
            stored_rows(&path, &mut xflowmp, 4, 25).unwrap()[1].network_evals,
            7.0
        );
        let err = stored_rows(&path, &mut xflowmp, 5, 25)
            .unwrap_err()
            .to_string();
        assert!(err.contains("4 tasks"), "{err}");
        // Rows that record their samples per task refuse another --n.
        let err = stored_rows(&path, &mut xflowmp, 4, 10)
            .unwrap_err()
            .to_string();
        assert!(err.contains("25 samples per task"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_compared_candidate_is_the_mean_of_its_seeds_task_by_task() {
        // Seed 0: per-task MMD (0.7, 1.3, 0.9, 1.1); seed 1: 2 + noise 0.1, i.e.
        // (1.8, 2.2, 2.0, 2.0). Their task means: (1.25, 1.75, 1.45, 1.55), mean 1.5.
        let mut seed0 = row("20000 steps, seed 0", 0.9, 10, 20.0, 1.0);
        let mut seed1 = noisy(row("20000 steps, seed 1", 0.7, 9, 20.0, 2.0), 0.1);
        seed0.result.goal_error_max = 1e-9;
        seed1.result.goal_error_max = 3e-9;
        let mean = mean_over_seeds("20000 steps", vec![seed0, seed1]).unwrap();
        assert_eq!(mean.label, "20000 steps (2 seeds)");
        let m = &mean.result.metrics;
        assert_relative_eq!(m.mmd, 1.5);
        for (got, want) in m.per_task.mmd.iter().zip([1.25, 1.75, 1.45, 1.55]) {
            assert_relative_eq!(*got, want, epsilon = 1e-12);
        }
        assert_relative_eq!(mean.result.without_repair.per_task.mmd[1], 1.75);
        assert_relative_eq!(m.sample_success_rate, 0.8);
        // A count of tasks is not averaged: the fewest any seed had.
        assert_eq!(m.tasks_feasible, 9);
        assert_eq!(mean.result.goal_error_max, 3e-9);
        // Seeds measured with other settings, or on other tasks, are not one candidate.
        let mut other = row("seed 1", 1.0, 10, 20.0, 1.0);
        other.settings.derivative_tracking = 0.5;
        let err = mean_over_seeds("x", vec![row("seed 0", 1.0, 10, 20.0, 1.0), other])
            .unwrap_err()
            .to_string();
        assert!(err.contains("not measured alike"), "{err}");
        let mut short = row("seed 1", 1.0, 10, 20.0, 1.0);
        short.result.metrics.per_task.mmd.pop();
        assert!(mean_over_seeds("x", vec![row("seed 0", 1.0, 10, 20.0, 1.0), short]).is_err());
        assert!(mean_over_seeds("x", vec![]).is_err());
    }

    #[test]
    fn from_json_with_one_run_per_seed_averages_each_row_over_the_runs() {
        let dir = std::env::temp_dir().join(format!("xflowmp-ablate-seeds-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let store = |name: &str, rows: &[Row]| {
            let path = dir.join(name);
            std::fs::write(&path, serde_json::to_string(rows).unwrap()).unwrap();
            path
        };
        let grid = |label: &str, mmd: f64| {
            let mut r = row(label, 1.0, 4, 20.0, mmd);
            r.result.tasks_total = 4;
            r.result.threads = 2;
            r
        };
        let on_one_thread = |mut r: Row| {
            r.result.threads = 1;
            r
        };
        let seed0 = store("s0.json", &[grid("euler", 1.0), grid("rk4", 3.0)]);
        let seed1 = store(
            "s1.json",
            &[grid("euler", 2.0), grid("rk4", 1.0)].map(on_one_thread),
        );
        let swapped = store("sw.json", &[grid("rk4", 1.0), grid("euler", 2.0)]);
        let mut planner = load_planner(
            Bench::Rpm,
            &shipped_weights(Bench::Rpm, Method::XFlowMp),
            None,
        )
        .unwrap();
        // One file: its rows as stored.
        let one = seed_mean_rows(std::slice::from_ref(&seed0), &mut planner, 4, 25).unwrap();
        assert_eq!(one[1].label, "rk4");
        assert_relative_eq!(one[1].result.metrics.mmd, 3.0);
        // Two: each row the mean of its seeds, (1 + 2) / 2 and (3 + 1) / 2.
        let both = seed_mean_rows(&[seed0.clone(), seed1], &mut planner, 4, 25).unwrap();
        assert_eq!(both[0].label, "euler (2 seeds)");
        assert_relative_eq!(both[0].result.metrics.mmd, 1.5);
        assert_relative_eq!(both[1].result.metrics.mmd, 2.0);
        // Its table says the rows are means over seeds, not one file's.
        let subject = Subject::Samplers {
            weights: "rpm-xflowmp.safetensors".into(),
            seeds: 2,
            adopted_into: None,
        };
        let threads = thread_counts(&both);
        assert_eq!(threads, [1, 2]);
        let table = markdown(
            Bench::Rpm,
            Split::Validation,
            &subject,
            &both,
            4,
            25,
            "cargo xtask ablate --from-json …",
        );
        assert!(
            table.starts_with("Sampler ablation over 2 training seeds' models"),
            "{table}"
        );
        assert!(
            table.contains("(`cargo xtask ablate --from-json …`)"),
            "{table}"
        );
        assert!(
            table.contains("the choice is for `rpm-xflowmp.safetensors`"),
            "{table}"
        );
        // Seeds measured with different thread counts are said to be.
        assert!(table.contains("1 and 2 rayon threads"), "{table}");
        // A choice adopted into another file (LASA's validation model measures for the
        // shipped one) names the file that receives it, for one seed and for several.
        for seeds in [1, 2] {
            let adopted = Subject::Samplers {
                weights: "lasa-xflowmp-seed0.safetensors".into(),
                seeds,
                adopted_into: Some("lasa-xflowmp.safetensors".into()),
            };
            let table = markdown(
                Bench::Lasa,
                Split::Validation,
                &adopted,
                &both,
                4,
                25,
                "cargo xtask ablate",
            );
            let named = if seeds == 1 {
                "Sampler ablation of `lasa-xflowmp-seed0.safetensors` (the choice adopted into \
                 `lasa-xflowmp.safetensors`)"
            } else {
                "the choice is for `lasa-xflowmp.safetensors`"
            };
            assert!(table.contains(named), "{table}");
        }
        assert_eq!(thread_counts(&one), [2]);
        // Rows in another order are not the same grid.
        let err = seed_mean_rows(&[seed0, swapped], &mut planner, 4, 25)
            .unwrap_err()
            .to_string();
        assert!(err.contains("other rows"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn single_rows_cross_the_listed_values_and_keep_the_rest() {
        let args = RowLists {
            tracking: vec![0.0, 0.001],
            prior_scale: vec![1.0, 0.7],
            ..RowLists::default()
        };
        let own = SamplerSettings {
            repair_weight: 1e-2,
            ..SamplerSettings::default()
        };
        let rows = single_rows(&args, &own, "recorded settings");
        let got: Vec<(&str, f64, f64, f64)> = rows
            .iter()
            .map(|(l, s)| {
                (
                    l.as_str(),
                    s.derivative_tracking,
                    s.prior_scale,
                    s.repair_weight,
                )
            })
            .collect();
        assert_eq!(
            got,
            [
                (
                    "recorded settings, projection β 0, prior τ 1",
                    0.0,
                    1.0,
                    1e-2
                ),
                (
                    "recorded settings, projection β 0, prior τ 0.7",
                    0.0,
                    0.7,
                    1e-2
                ),
                (
                    "recorded settings, projection β 0.001, prior τ 1",
                    0.001,
                    1.0,
                    1e-2
                ),
                (
                    "recorded settings, projection β 0.001, prior τ 0.7",
                    0.001,
                    0.7,
                    1e-2
                ),
            ]
        );
        // Without lists: the settings' own row, labelled as they are.
        assert_eq!(
            single_rows(&RowLists::default(), &own, "recorded settings"),
            [("recorded settings".to_string(), own.clone())]
        );
    }

    #[test]
    fn compare_reads_one_stored_row_per_seed() {
        let dir =
            std::env::temp_dir().join(format!("xflowmp-ablate-compare-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let store = |name: &str, rows: &[Row]| {
            let path = dir.join(name);
            std::fs::write(&path, serde_json::to_string(rows).unwrap()).unwrap();
            path.display().to_string()
        };
        let one = |mmd: f64| {
            let mut r = row("recorded settings", 1.0, 4, 20.0, mmd);
            r.result.tasks_total = 4;
            r
        };
        let a = store("a.json", &[one(1.0)]);
        let b = store("b.json", &[one(2.0)]);
        let two = store("two.json", &[one(1.0), one(2.0)]);
        let mut planner = load_planner(
            Bench::Rpm,
            &shipped_weights(Bench::Rpm, Method::XFlowMp),
            None,
        )
        .unwrap();
        let (r, seeds) =
            compared_candidate(&format!("25000 steps={a},{b}"), &mut planner, 4, 25).unwrap();
        assert_eq!((seeds, r.label.as_str()), (2, "25000 steps (2 seeds)"));
        assert_relative_eq!(r.result.metrics.mmd, 1.5);
        let err = compared_candidate(&format!("x={a},{two}"), &mut planner, 4, 25)
            .unwrap_err()
            .to_string();
        assert!(err.contains("one row per file"), "{err}");
        let err = compared_candidate(&a, &mut planner, 4, 25)
            .unwrap_err()
            .to_string();
        assert!(err.contains("LABEL=FILE"), "{err}");
        assert!(compared_candidate(&format!("x={a}"), &mut planner, 5, 25).is_err());
        // Candidates share one sampler; the fewest seeds count for the standard error.
        let mut other = one(1.0);
        other.settings.derivative_tracking = 0.5;
        let c = store("c.json", &[other]);
        let specs = |third: &str| {
            vec![
                format!("20000 steps={a},{b}"),
                format!("25000 steps={a}"),
                third.to_string(),
            ]
        };
        let (rows, seeds) =
            compared_candidates(&specs(&format!("30000 steps={b}")), &mut planner, 4, 25).unwrap();
        assert_eq!((rows.len(), seeds), (3, 1));
        let err = compared_candidates(&specs(&format!("β 0.5={c}")), &mut planner, 4, 25)
            .unwrap_err()
            .to_string();
        assert!(err.contains("different samplers"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// `--rows-file`: rows an interrupted run stored resume the grid only if they are its
    /// first rows, measured on the same weights and split; anything else is refused.
    #[test]
    fn a_grid_resumes_only_from_its_own_first_rows() {
        let on = |sha: &str, split: &str| MeasuredOn {
            weights_sha256: sha.into(),
            split: split.into(),
        };
        let grid: Vec<(String, SamplerSettings)> = grid(true, 1.0);
        let stored = |labels: &[&str], measured_on: Option<MeasuredOn>| -> Vec<Row> {
            labels
                .iter()
                .map(|l| {
                    let settings = grid.iter().find(|(g, _)| g == l).unwrap().1.clone();
                    Row {
                        settings,
                        measured_on: measured_on.clone(),
                        ..row(l, 1.0, 10, 10.0, 1.0)
                    }
                })
                .collect()
        };
        let first: Vec<&str> = grid.iter().take(3).map(|(l, _)| l.as_str()).collect();
        let here = on("ab12", "validation");
        resumed_rows(&[], &grid, &here).unwrap();
        resumed_rows(&stored(&first, Some(here.clone())), &grid, &here).unwrap();
        let all: Vec<&str> = grid.iter().map(|(l, _)| l.as_str()).collect();
        resumed_rows(&stored(&all, Some(here.clone())), &grid, &here).unwrap();

        let refused = |rows: Vec<Row>| resumed_rows(&rows, &grid, &here).unwrap_err().to_string();
        let skipped = [first[0], first[2]];
        assert!(refused(stored(&skipped, Some(here.clone()))).contains("stored row 1"));
        let other_weights = refused(stored(&first, Some(on("cd34", "validation"))));
        assert!(other_weights.contains("cd34"), "{other_weights}");
        let other_split = refused(stored(&first, Some(on("ab12", "train"))));
        assert!(other_split.contains("train split"), "{other_split}");
        assert!(refused(stored(&first, None)).contains("does not record"));
        let mut retuned = stored(&first, Some(here.clone()));
        retuned[1].settings.derivative_tracking += 1.0;
        assert!(refused(retuned).contains("other settings"));
        let mut too_many = stored(&all, Some(here.clone()));
        too_many.push(stored(&first, Some(here.clone())).remove(0));
        assert!(refused(too_many).contains("rows stored"));
    }
}
