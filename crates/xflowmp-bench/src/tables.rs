//! Tables over stored `results.json` files: one benchmark's test results over several
//! training seeds of every method (each seed's MMD, TJ and EC, their means, a paired t of one
//! method against each other over the per-task seed means, and a Welch t over the seeds'
//! values), and two runs of the same methods compared, before → after, with the paired t of
//! `after − before` over the tasks.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use statrs::statistics::Statistics;
use xflowmp_bridge::Method;
use xflowmp_eval::{critical_t, paired_t, welch_t};

use crate::benchmark::Bench;
use crate::error::{bail, ensure, read_text, BenchError, OptionExt, Result, ResultExt};
use crate::protocol::{MethodResult, StageMetrics};

/// A table's label: the benchmark, and which stage of the motions it reads.
pub fn table_label(bench: Bench, before_repair: bool) -> String {
    let stage = if before_repair { ", before repair" } else { "" };
    format!("{}{stage}", bench.key())
}

/// One benchmark's metrics per method key from a `verify` results.json: after the repair, or
/// before it (after integration and projection) with `before_repair`.
pub fn read_stage(
    path: &Path,
    bench: Bench,
    before_repair: bool,
) -> Result<BTreeMap<String, StageMetrics>> {
    let text = read_text(path)?;
    let all: BTreeMap<String, BTreeMap<String, MethodResult>> = serde_json::from_str(&text)
        .with_context(|| format!("{} is not a `verify` results.json", path.display()))?;
    let results = all.get(bench.key()).ok_or_else(|| {
        BenchError::Missing(format!(
            "{} holds no {} results",
            path.display(),
            bench.key()
        ))
    })?;
    Ok(results
        .iter()
        .map(|(m, r)| {
            let s = if before_repair {
                r.without_repair.clone()
            } else {
                r.metrics.clone()
            };
            (m.clone(), s)
        })
        .collect())
}

/// A metric of the table: its name, its value over the tasks, and its per-task values.
pub type Metric = (
    &'static str,
    fn(&StageMetrics) -> f64,
    fn(&StageMetrics) -> &[f64],
);

/// The metrics the table shows: design §9's MMD, TJ and EC.
pub const METRICS: [Metric; 3] = [
    ("MMD", |s| s.mmd, |s| &s.per_task.mmd),
    ("TJ", |s| s.tj_mean, |s| &s.per_task.tj_mean),
    ("EC", |s| s.ec_mean, |s| &s.per_task.ec_mean),
];

/// The number of tasks every stage in `stages` (a label for the messages, the metrics) covers,
/// after checking that they share their test tasks: every metric has as many per-task values
/// as the first stage's MMD and, where two stages both record [`task_id`]s (files of newer versions), the ids are the same in the same order.
///
/// [`task_id`]: xflowmp_motion::Task::id
pub fn ensure_shared_tasks(stages: &[(String, &StageMetrics)]) -> Result<usize> {
    let (first_label, first) = stages.first().or_missing("no results to compare")?;
    let tasks = first.per_task.mmd.len();
    let ids = stages
        .iter()
        .find(|(_, st)| !st.per_task.task_ids.is_empty());
    for (label, st) in stages {
        for (name, _, per_task) in METRICS {
            ensure!(
                per_task(st).len() == tasks,
                "{label} has {} per-task {name} values, {first_label} has {tasks}: the runs \
                 must share their test tasks",
                per_task(st).len()
            );
        }
        if let Some((id_label, with_ids)) = ids {
            let (theirs, ours) = (&with_ids.per_task.task_ids, &st.per_task.task_ids);
            if let Some(k) = (0..tasks).find(|&k| !ours.is_empty() && ours.get(k) != theirs.get(k))
            {
                bail!(
                    "task {k} is {} in {label} and {} in {id_label}: the runs must share their \
                     test tasks",
                    ours.get(k).map_or("missing", String::as_str),
                    theirs.get(k).map_or("missing", String::as_str),
                );
            }
        }
    }
    Ok(tasks)
}

/// A metric's value as the tables print it: TJ (hundreds, its spread in the tens) with no
/// decimals, MMD and EC with three.
pub fn format_metric(name: &str, v: f64) -> String {
    if name == "TJ" {
        format!("{v:.0}")
    } else {
        format!("{v:.3}")
    }
}

/// Markdown table of `runs` (one map method key → metrics per seed, seed order): each method's
/// values per seed, its mean over seeds `x̄ = Σ_s x_s / S` (bold where it is the methods'
/// lowest; with the seeds' sample standard deviation of MMD), and for every other method `o`
/// the paired t over tasks of `d_k = x̄_{o,k} − x̄_{against,k}`, the per-task seed means
/// (positive: `against` is lower), with its 5 % critical value for `K − 1` degrees of freedom,
/// then the same pairs by [`welch_t`] over the seeds' values. Only methods present in every run
/// are shown; every run must cover the same number of tasks.
pub fn seed_table(
    label: &str,
    runs: &[BTreeMap<String, StageMetrics>],
    against: Method,
) -> Result<String> {
    ensure!(!runs.is_empty(), "no results to tabulate");
    let methods: Vec<Method> = Method::ALL
        .into_iter()
        .filter(|m| runs.iter().all(|r| r.contains_key(m.key())))
        .collect();
    ensure!(
        methods.contains(&against),
        "{} is not in every results file",
        against.key()
    );
    fn get(run: &BTreeMap<String, StageMetrics>, m: Method) -> &StageMetrics {
        &run[m.key()]
    }
    let stages: Vec<(String, &StageMetrics)> = std::iter::once(against)
        .chain(methods.iter().copied())
        .flat_map(|m| {
            runs.iter()
                .enumerate()
                .map(move |(s, run)| (format!("seed {s}'s {}", m.key()), get(run, m)))
        })
        .collect();
    let tasks = ensure_shared_tasks(&stages)?;
    let seeds = runs.len();
    let seed_list = (0..seeds)
        .map(|s| s.to_string())
        .collect::<Vec<_>>()
        .join(" / ");
    let mut t = String::new();
    let _ = writeln!(
        t,
        "| {label}, {tasks} test tasks | MMD | TJ | EC |\n|---|---|---|---|"
    );
    for &m in &methods {
        let cells: Vec<String> = METRICS
            .iter()
            .map(|(name, value, _)| {
                runs.iter()
                    .map(|r| format_metric(name, value(get(r, m))))
                    .collect::<Vec<_>>()
                    .join(" / ")
            })
            .collect();
        let _ = writeln!(
            t,
            "| {} seeds {seed_list} | {} |",
            m.short_name(),
            cells.join(" | ")
        );
    }
    // Seed means, task by task too: the seeds share their test tasks, so methods compare
    // task by task, as `verify`'s claims do for one seed.
    let means: std::collections::HashMap<Method, StageMetrics> = methods
        .iter()
        .map(|&m| {
            let stages: Vec<&StageMetrics> = runs.iter().map(|r| get(r, m)).collect();
            let mean = StageMetrics::seed_mean(&stages).or_missing("no seeds")?;
            Ok((m, mean))
        })
        .collect::<Result<_>>()?;
    // The lowest mean of each metric, bold in its row (all three metrics: lower is better).
    let lowest: Vec<f64> = METRICS
        .iter()
        .map(|(_, value, _)| means.values().map(value).fold(f64::INFINITY, f64::min))
        .collect();
    for &m in &methods {
        let mean = &means[&m];
        let sd = if seeds > 1 {
            runs.iter().map(|r| get(r, m).mmd).std_dev()
        } else {
            0.0
        };
        let cells: Vec<String> = METRICS
            .iter()
            .zip(&lowest)
            .map(|((name, value, _), &low)| {
                let cell = format_metric(name, value(mean));
                if value(mean) == low {
                    format!("**{cell}**")
                } else {
                    cell
                }
            })
            .collect();
        let _ = writeln!(
            t,
            "| {}, mean (seed sd of MMD) | {} ({sd:.3}) | {} | {} |",
            m.short_name(),
            cells[0],
            cells[1],
            cells[2]
        );
    }
    for &other in methods.iter().filter(|&&m| m != against) {
        let cells: Vec<String> = METRICS
            .iter()
            .map(|&(_, _, per_task)| {
                match paired_t(per_task(&means[&other]), per_task(&means[&against])) {
                    Some((_, t, critical)) if t.abs() > critical => format!("**{t:+.2}**"),
                    Some((_, t, _)) => format!("{t:+.2} (tie)"),
                    None => "–".to_string(),
                }
            })
            .collect();
        let _ = writeln!(
            t,
            "| {} against {}, paired t | {} |",
            against.short_name(),
            other.short_name(),
            cells.join(" | ")
        );
    }
    // The paired t above holds the trained models fixed; whether another training run of each
    // method would come out in the same order is a question about the seeds' spread.
    for &other in methods.iter().filter(|&&m| m != against) {
        let cells: Vec<String> = METRICS
            .iter()
            .map(|&(_, value, _)| {
                let of = |m: Method| runs.iter().map(|r| value(get(r, m))).collect::<Vec<_>>();
                match welch_t(&of(other), &of(against)) {
                    Some(w) if w.t.abs() > w.critical => {
                        format!("**{:+.2}** (ν {:.1})", w.t, w.dof)
                    }
                    Some(w) => format!("{:+.2} (tie, ν {:.1})", w.t, w.dof),
                    None => "–".to_string(),
                }
            })
            .collect();
        let _ = writeln!(
            t,
            "| {} against {}, over seeds (Welch t) | {} |",
            against.short_name(),
            other.short_name(),
            cells.join(" | ")
        );
    }
    if tasks >= 2 {
        let c = critical_t((tasks - 1) as f64);
        let _ = writeln!(
            t,
            "\nPaired t over the {tasks} tasks' seed means ({} degrees of freedom, 5 % critical \
             {c:.3}; positive: {} lower; bold: significant, or in the means' rows the lowest): the \
             trained models held fixed. Welch t over the {seeds} seeds' values of each method (ν: \
             Welch–Satterthwaite degrees of freedom): whether the gap exceeds what retraining \
             moves.",
            tasks - 1,
            against.short_name()
        );
    }
    Ok(t)
}

/// One method key → metrics map per run, as [`read_stage`] returns.
pub type Run = BTreeMap<String, StageMetrics>;

/// The methods present in every run of `runs`, checked to share their test tasks; with the
/// number of tasks.
fn shared_methods(runs: &[&Run]) -> Result<(Vec<Method>, usize)> {
    let methods: Vec<Method> = Method::ALL
        .into_iter()
        .filter(|m| runs.iter().all(|r| r.contains_key(m.key())))
        .collect();
    ensure!(!methods.is_empty(), "the runs share no method");
    let stages: Vec<(String, &StageMetrics)> = methods
        .iter()
        .flat_map(|m| {
            runs.iter().enumerate().map(move |(i, r)| {
                let side = if i % 2 == 0 { "before" } else { "after" };
                (
                    format!("pair {}'s {side}-run's {}", i / 2 + 1, m.key()),
                    &r[m.key()],
                )
            })
        })
        .collect();
    let tasks = ensure_shared_tasks(&stages)?;
    Ok((methods, tasks))
}

/// One cell: `x_before → x_after` and the paired t over the tasks of `after − before`, bold
/// when significant at 5 %.
fn change_cell(metric: &Metric, before: &StageMetrics, after: &StageMetrics) -> String {
    let &(name, value, per_task) = metric;
    let change = format!(
        "{} → {}",
        format_metric(name, value(before)),
        format_metric(name, value(after))
    );
    match paired_t(per_task(after), per_task(before)) {
        Some((_, t, c)) if t.abs() > c => format!("{change} (**t {t:+.2}**)"),
        Some((_, t, _)) => format!("{change} (t {t:+.2}, tie)"),
        None => change,
    }
}

/// The footnote of both tables: what the t is, its degrees of freedom and critical value.
fn t_footnote(tasks: usize, of: &str) -> String {
    if tasks < 2 {
        return String::new();
    }
    // The same tasks everywhere, so one critical value serves every cell.
    let critical = critical_t((tasks - 1) as f64);
    format!(
        "\nPaired t over the {tasks} tasks of after − before{of} ({} degrees of freedom, 5 % \
         critical {critical:.3}); negative: lower after; bold: significant.\n",
        tasks - 1
    )
}

/// Markdown table of the methods present in both runs: per metric `x_before → x_after` and the
/// paired t over the `K` tasks of `d_k = x_{after,k} − x_{before,k}` (negative: the later run
/// is lower), bold when `|t|` exceeds the 5 % critical value for `K − 1` degrees of freedom.
/// Both runs must cover the same test tasks in the same order: as many, and the same
/// [`task_id`](xflowmp_motion::Task::id)s where both files record them.
pub fn change_table(label: &str, before: &Run, after: &Run) -> Result<String> {
    let (methods, tasks) = shared_methods(&[before, after])?;
    let mut t = String::new();
    let _ = writeln!(
        t,
        "| {label}, {tasks} test tasks, before → after | MMD | TJ | EC |\n|---|---|---|---|"
    );
    for &m in &methods {
        let cells: Vec<String> = METRICS
            .iter()
            .map(|metric| change_cell(metric, &before[m.key()], &after[m.key()]))
            .collect();
        let _ = writeln!(t, "| {} | {} |", m.short_name(), cells.join(" | "));
    }
    t.push_str(&t_footnote(tasks, ""));
    Ok(t)
}

/// One Markdown table per metric over several `(before, after)` pairs (say one per training
/// seed, on the same test tasks): a row per method present in every run, a column per pair
/// with its [`change_table`] cell, and a last column for the pairs' means, `x̄ = Σ_p x_p / P`
/// before → after, with the paired t over the tasks of the per-task means
/// `d_k = x̄_{after,k} − x̄_{before,k}` ([`StageMetrics::seed_mean`]): whether the change holds
/// task by task on average over the pairs.
pub fn pairs_change_table(
    label: &str,
    pairs: &[(&Run, &Run)],
    labels: &[String],
) -> Result<String> {
    ensure!(
        labels.len() == pairs.len(),
        "{} labels for {} pairs",
        labels.len(),
        pairs.len()
    );
    let runs: Vec<&Run> = pairs.iter().flat_map(|&(b, a)| [b, a]).collect();
    let (methods, tasks) = shared_methods(&runs)?;
    let mean_of = |m: Method, after: bool| -> Result<StageMetrics> {
        let stages: Vec<&StageMetrics> = pairs
            .iter()
            .map(|&(b, a)| &(if after { a } else { b })[m.key()])
            .collect();
        StageMetrics::seed_mean(&stages).or_missing("the pairs' runs do not share their tasks")
    };
    let means = methods
        .iter()
        .map(|&m| Ok((mean_of(m, false)?, mean_of(m, true)?)))
        .collect::<Result<Vec<_>>>()?;
    let mut t = String::new();
    for metric in &METRICS {
        let _ = writeln!(
            t,
            "| {label} {}, {tasks} test tasks, before → after | {} | mean of the pairs |\n\
             |---|{}---|",
            metric.0,
            labels.join(" | "),
            "---|".repeat(pairs.len())
        );
        for (&m, (before, after)) in methods.iter().zip(&means) {
            let cells: Vec<String> = pairs
                .iter()
                .map(|(b, a)| change_cell(metric, &b[m.key()], &a[m.key()]))
                .chain([change_cell(metric, before, after)])
                .collect();
            let _ = writeln!(t, "| {} | {} |", m.short_name(), cells.join(" | "));
        }
        let _ = writeln!(t);
    }
    t.push_str(t_footnote(tasks, ", in the mean column of the pairs' per-task means").trim_start());
    Ok(t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::PerTask;

    /// A stage whose per-task MMD is `per_task`, its TJ ten times that and its EC the same
    /// (also used by `compare`'s tests).
    fn stage(per_task: &[f64]) -> StageMetrics {
        let mean = per_task.iter().sum::<f64>() / per_task.len() as f64;
        StageMetrics {
            mmd: mean,
            tj_mean: 10.0 * mean,
            ec_mean: mean,
            per_task: PerTask {
                mmd: per_task.to_vec(),
                tj_mean: per_task.iter().map(|x| 10.0 * x).collect(),
                ec_mean: per_task.to_vec(),
                ..PerTask::default()
            },
            ..StageMetrics::default()
        }
    }

    fn run(fm: &[f64], xf: &[f64]) -> BTreeMap<String, StageMetrics> {
        BTreeMap::from([
            ("fm".to_string(), stage(fm)),
            ("xflowmp".to_string(), stage(xf)),
        ])
    }

    #[test]
    fn the_seed_table_averages_seeds_and_pairs_the_per_task_seed_means() {
        // FM's per-task seed means are (2, 2, 2), XFlowMP's (1, 1, 1.5): d = (1, 1, 0.5),
        // d̄ = 5/6, s_d = √(1/12), t = d̄ / (s_d/√3) = 5; critical for 2 dof 4.303.
        let runs = [
            run(&[1.0, 2.0, 3.0], &[1.0, 1.0, 1.0]),
            run(&[3.0, 2.0, 1.0], &[1.0, 1.0, 2.0]),
        ];
        let t = seed_table("rpm", &runs, Method::XFlowMp).unwrap();
        assert!(t.contains("| rpm, 3 test tasks |"), "{t}");
        assert!(
            t.contains("| FM seeds 0 / 1 | 2.000 / 2.000 | 20 / 20 | 2.000 / 2.000 |"),
            "{t}"
        );
        assert!(
            t.contains("| XFlowMP seeds 0 / 1 | 1.000 / 1.333 | 10 / 13 | 1.000 / 1.333 |"),
            "{t}"
        );
        // Mean MMD 7/6 and seed sd |4/3 − 1| / √2 = 0.236.
        assert!(
            t.contains(
                "| XFlowMP, mean (seed sd of MMD) | **1.167** (0.236) | **12** | **1.167** |"
            ),
            "{t}"
        );
        // FM's means (2, 20, 2) are the higher: not bold.
        assert!(
            t.contains("| FM, mean (seed sd of MMD) | 2.000 (0.000) | 20 | 2.000 |"),
            "{t}"
        );
        // t is scale-free: TJ's (ten times) is the same 5.
        assert!(
            t.contains("| XFlowMP against FM, paired t | **+5.00** | **+5.00** | **+5.00** |"),
            "{t}"
        );
        assert!(t.contains("critical 4.303"), "{t}");
        // Over seeds FM's MMD (2, 2) does not vary and XFlowMP's (1, 4/3) has variance 1/18:
        // se² = (1/18)/2, t = (2 − 7/6)/(1/6) = 5, ν = 1 (critical 12.706): a tie.
        assert!(
            t.contains(
                "| XFlowMP against FM, over seeds (Welch t) | +5.00 (tie, ν 1.0) | \
                 +5.00 (tie, ν 1.0) | +5.00 (tie, ν 1.0) |"
            ),
            "{t}"
        );
    }

    #[test]
    fn runs_on_other_tasks_or_without_the_method_are_refused() {
        let short = run(&[1.0, 2.0], &[1.0, 1.0]);
        let runs = [run(&[1.0, 2.0, 3.0], &[1.0, 1.0, 1.0]), short];
        let err = seed_table("rpm", &runs, Method::XFlowMp)
            .unwrap_err()
            .to_string();
        assert!(err.contains("share their test tasks"), "{err}");
        let err = seed_table("rpm", &runs[..1], Method::Si)
            .unwrap_err()
            .to_string();
        assert!(err.contains("si is not in every results file"), "{err}");
        assert!(seed_table("rpm", &[], Method::XFlowMp).is_err());
    }

    #[test]
    fn runs_with_as_many_but_other_tasks_are_refused_by_their_ids() {
        let with_ids = |ids: &[&str]| {
            let mut st = stage(&[1.0, 2.0]);
            st.per_task.task_ids = ids.iter().map(|s| s.to_string()).collect();
            st
        };
        let (a, b) = (with_ids(&["0:aa", "1:bb"]), with_ids(&["0:aa", "1:bb"]));
        let (other, old) = (with_ids(&["0:aa", "1:cc"]), stage(&[1.0, 2.0]));
        let label = |l: &str| l.to_string();
        assert_eq!(
            ensure_shared_tasks(&[(label("a"), &a), (label("b"), &b)]).unwrap(),
            2
        );
        let err = ensure_shared_tasks(&[(label("a"), &a), (label("other"), &other)])
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("task 1 is 1:cc in other and 1:bb in a") && err.contains("share their"),
            "{err}"
        );
        // Files from before the ids pass on their counts alone, beside either kind.
        ensure_shared_tasks(&[(label("old"), &old), (label("a"), &a), (label("b"), &b)]).unwrap();
        let err =
            ensure_shared_tasks(&[(label("old"), &old), (label("a"), &a), (label("o"), &other)])
                .unwrap_err()
                .to_string();
        assert!(err.contains("task 1 is 1:cc in o and 1:bb in a"), "{err}");
        // And through the table.
        let runs = [
            BTreeMap::from([("xflowmp".to_string(), a.clone())]),
            BTreeMap::from([("xflowmp".to_string(), other.clone())]),
        ];
        assert!(seed_table("rpm", &runs, Method::XFlowMp).is_err());
    }

    #[test]
    fn the_change_table_pairs_after_minus_before_task_by_task() {
        // FM: after − before d = (−1, −1, −0.5): d̄ = −5/6, s_d = √(1/12), t = −5 (critical
        // 4.303 for 2 dof), significant. XFlowMP: d = (0.1, −0.1, 0): t = 0, a tie.
        let before = BTreeMap::from([
            ("fm".to_string(), stage(&[2.0, 2.0, 2.0])),
            ("xflowmp".to_string(), stage(&[1.0, 1.0, 1.0])),
            ("si".to_string(), stage(&[1.0, 1.0, 1.0])),
        ]);
        let after = BTreeMap::from([
            ("fm".to_string(), stage(&[1.0, 1.0, 1.5])),
            ("xflowmp".to_string(), stage(&[1.1, 0.9, 1.0])),
        ]);
        let t = change_table("lasa", &before, &after).unwrap();
        assert!(t.contains("| lasa, 3 test tasks, before → after |"), "{t}");
        // t is scale-free: TJ's (ten times) is the same −5.
        assert!(
            t.contains(
                "| FM | 2.000 → 1.167 (**t -5.00**) | 20 → 12 (**t -5.00**) | \
                 2.000 → 1.167 (**t -5.00**) |"
            ),
            "{t}"
        );
        assert!(
            t.contains("| XFlowMP | 1.000 → 1.000 (t +0.00, tie) |"),
            "{t}"
        );
        // SI is in one run only, so it is left out.
        assert!(!t.contains("| SI |"), "{t}");
        assert!(t.contains("critical 4.303"), "{t}");
    }

    #[test]
    fn the_pairs_table_adds_a_column_of_the_pairs_means() {
        // FM, pair 1: d = (−1, −1, −0.5), t = −5 (as above). Pair 2: d = (0.1, −0.1, 0), t = 0.
        // The means go (1.5, 1.5, 1.5) → (1.05, 0.95, 1.25): d = (−0.45, −0.55, −0.25),
        // d̄ = −5/12, s_d = √(0.07/3), t = d̄/(s_d/√3) = −4.72 (critical 4.303).
        let fm = |per_task: &[f64]| BTreeMap::from([("fm".to_string(), stage(per_task))]);
        let (b1, a1) = (fm(&[2.0, 2.0, 2.0]), fm(&[1.0, 1.0, 1.5]));
        let (b2, a2) = (fm(&[1.0, 1.0, 1.0]), fm(&[1.1, 0.9, 1.0]));
        let labels = ["seed 0".to_string(), "seed 1".to_string()];
        let t = pairs_change_table("lasa", &[(&b1, &a1), (&b2, &a2)], &labels).unwrap();
        assert!(
            t.contains(
                "| lasa MMD, 3 test tasks, before → after | seed 0 | seed 1 | mean of the pairs |\n\
                 |---|---|---|---|\n\
                 | FM | 2.000 → 1.167 (**t -5.00**) | 1.000 → 1.000 (t +0.00, tie) | \
                 1.500 → 1.083 (**t -4.72**) |"
            ),
            "{t}"
        );
        // One table per metric; TJ's values are ten times, its t the same.
        assert!(
            t.contains("| lasa TJ, 3 test tasks") && t.contains("15 → 11 (**t -4.72**)"),
            "{t}"
        );
        assert!(t.contains("| lasa EC, 3 test tasks"), "{t}");
        assert!(t.contains("critical 4.303"), "{t}");
        let err = pairs_change_table("lasa", &[(&b1, &a1), (&b2, &a2)], &labels[..1])
            .unwrap_err()
            .to_string();
        assert!(err.contains("1 labels for 2 pairs"), "{err}");
        // Every run of every pair must hold the same tasks.
        let short = fm(&[1.0, 1.0]);
        let err = pairs_change_table("lasa", &[(&b1, &a1), (&b2, &short)], &labels)
            .unwrap_err()
            .to_string();
        assert!(err.contains("share their test tasks"), "{err}");
    }

    #[test]
    fn runs_on_other_tasks_or_without_shared_methods_are_refused() {
        let before = BTreeMap::from([("fm".to_string(), stage(&[1.0, 2.0, 3.0]))]);
        let short = BTreeMap::from([("fm".to_string(), stage(&[1.0, 2.0]))]);
        let err = change_table("rpm", &before, &short)
            .unwrap_err()
            .to_string();
        assert!(err.contains("share their test tasks"), "{err}");
        let other = BTreeMap::from([("si".to_string(), stage(&[1.0, 2.0, 3.0]))]);
        let err = change_table("rpm", &before, &other)
            .unwrap_err()
            .to_string();
        assert!(err.contains("share no method"), "{err}");
    }
}
