//! `cargo xtask seeds`: one benchmark's test results over several training seeds of every
//! method, as the table in `docs/results.md` ("Training seeds"): each seed's MMD, TJ and EC,
//! their means, a paired t of one method against each other over the per-task seed means (the
//! trained models held fixed), and a Welch t over the seeds' values (whether a gap exceeds what
//! retraining moves).
//!
//! The inputs are the `results.json` files `cargo xtask verify` writes, one per seed (seed 0 the
//! shipped weights' run, the others `verify --weights-dir DIR`), so the table is computed from
//! the stored measurements and anyone can recompute it.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context;
use statrs::statistics::Statistics;
use xflowmp_bridge::Method;

use crate::bench::Bench;
use crate::sample::write_atomic;
use crate::verify::{critical_t, paired_t, MethodResult, StageMetrics};

/// Options of `seeds`.
#[derive(Debug, clap::Args)]
pub struct SeedsArgs {
    /// Benchmark whose results are read.
    #[arg(long, value_enum, default_value = "rpm")]
    pub bench: Bench,
    /// `results.json` files written by `cargo xtask verify`, one per training seed, in seed
    /// order (`verify` always writes `target/verify/results.json`: copy it away between runs).
    #[arg(required = true, num_args = 1..)]
    pub results: Vec<PathBuf>,
    /// The metrics before the repair (after integration and projection) instead of after.
    #[arg(long)]
    pub before_repair: bool,
    /// The method compared with each of the others.
    #[arg(long, default_value = "xflowmp")]
    pub against: Method,
    /// Also write the table to this file.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn run(args: SeedsArgs) -> anyhow::Result<()> {
    let runs = args
        .results
        .iter()
        .map(|path| read_stage(path, args.bench, args.before_repair))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let table = seed_table(
        &table_label(args.bench, args.before_repair),
        &runs,
        args.against,
    )?;
    print_and_write(&table, args.out.as_deref())
}

/// A table's label: the benchmark, and which stage of the motions it reads.
pub fn table_label(bench: Bench, before_repair: bool) -> String {
    let stage = if before_repair { ", before repair" } else { "" };
    format!("{}{stage}", bench.key())
}

/// Prints `table` and, with `out`, also writes it there (atomically).
pub fn print_and_write(table: &str, out: Option<&Path>) -> anyhow::Result<()> {
    print!("{table}");
    if let Some(out) = out {
        write_atomic(out, table.as_bytes())?;
        eprintln!("table → {}", out.display());
    }
    Ok(())
}

/// One benchmark's metrics per method key from a `verify` results.json: after the repair, or
/// before it (after integration and projection) with `before_repair`.
pub fn read_stage(
    path: &Path,
    bench: Bench,
    before_repair: bool,
) -> anyhow::Result<BTreeMap<String, StageMetrics>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let all: BTreeMap<String, BTreeMap<String, MethodResult>> = serde_json::from_str(&text)
        .with_context(|| format!("{} is not a `verify` results.json", path.display()))?;
    let results = all
        .get(bench.key())
        .with_context(|| format!("{} holds no {} results", path.display(), bench.key()))?;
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
pub(crate) type Metric = (
    &'static str,
    fn(&StageMetrics) -> f64,
    fn(&StageMetrics) -> &[f64],
);

/// The metrics the table shows: SPEC §9's MMD, TJ and EC.
pub(crate) const METRICS: [Metric; 3] = [
    ("MMD", |s| s.mmd, |s| &s.per_task.mmd),
    ("TJ", |s| s.tj_mean, |s| &s.per_task.tj_mean),
    ("EC", |s| s.ec_mean, |s| &s.per_task.ec_mean),
];

/// The number of tasks every stage in `stages` (a label for the messages, the metrics) covers,
/// after checking that they share their test tasks: every metric has as many per-task values
/// as the first stage's MMD and, where two stages both record [`task_id`]s (files of newer versions), the ids are the same in the same order.
///
/// [`task_id`]: crate::verify::task_id
pub(crate) fn ensure_shared_tasks(stages: &[(String, &StageMetrics)]) -> anyhow::Result<usize> {
    let (first_label, first) = stages.first().context("no results to compare")?;
    let tasks = first.per_task.mmd.len();
    let ids = stages
        .iter()
        .find(|(_, st)| !st.per_task.task_ids.is_empty());
    for (label, st) in stages {
        for (name, _, per_task) in METRICS {
            anyhow::ensure!(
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
                anyhow::bail!(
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
) -> anyhow::Result<String> {
    anyhow::ensure!(!runs.is_empty(), "no results to tabulate");
    let methods: Vec<Method> = Method::ALL
        .into_iter()
        .filter(|m| runs.iter().all(|r| r.contains_key(m.key())))
        .collect();
    anyhow::ensure!(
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
            let mean = StageMetrics::seed_mean(&stages).context("no seeds")?;
            Ok((m, mean))
        })
        .collect::<anyhow::Result<_>>()?;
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

/// Welch's unpaired comparison of two samples, here one method's per-seed values against
/// another's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Welch {
    /// `t = (ā − b̄) / √(s_a²/n_a + s_b²/n_b)`.
    pub t: f64,
    /// Welch–Satterthwaite `ν = (v_a + v_b)² / (v_a²/(n_a − 1) + v_b²/(n_b − 1))`, `v = s²/n`.
    pub dof: f64,
    /// Two-sided 5 % critical value at `ν` degrees of freedom.
    pub critical: f64,
}

/// Welch's t of `a` against `b` (positive: `b` lower); `None` with fewer than two values on a
/// side or when neither side varies (the standard error is then 0).
pub fn welch_t(a: &[f64], b: &[f64]) -> Option<Welch> {
    // Sample variance with the n − 1 divisor (statrs), over n: the squared standard error.
    fn mean_and_var_of_mean(x: &[f64]) -> Option<(f64, f64)> {
        (x.len() >= 2).then(|| (x.mean(), x.variance() / x.len() as f64))
    }
    let (ma, va) = mean_and_var_of_mean(a)?;
    let (mb, vb) = mean_and_var_of_mean(b)?;
    let se2 = va + vb;
    if se2 <= 0.0 || !se2.is_finite() {
        return None;
    }
    let dof = se2.powi(2) / (va.powi(2) / (a.len() - 1) as f64 + vb.powi(2) / (b.len() - 1) as f64);
    Some(Welch {
        t: (ma - mb) / se2.sqrt(),
        dof,
        critical: critical_t(dof),
    })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::verify::PerTask;

    /// A stage whose per-task MMD is `per_task`, its TJ ten times that and its EC the same
    /// (also used by `compare`'s tests).
    pub(crate) fn stage(per_task: &[f64]) -> StageMetrics {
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
    fn welch_t_matches_a_hand_computed_case() {
        // a = (4, 6): mean 5, s² 2; b = (1, 2, 3): mean 2, s² 1. se² = 2/2 + 1/3 = 4/3,
        // t = 3/√(4/3) = 2.598; ν = (4/3)² / (1²/1 + (1/3)²/2) = 32/19 = 1.684.
        let w = welch_t(&[4.0, 6.0], &[1.0, 2.0, 3.0]).unwrap();
        approx::assert_relative_eq!(w.t, 3.0 / (4.0f64 / 3.0).sqrt(), max_relative = 1e-12);
        approx::assert_relative_eq!(w.dof, 32.0 / 19.0, max_relative = 1e-12);
        // Between the whole-ν values 12.706 (ν 1) and 4.303 (ν 2).
        assert!(4.303 < w.critical && w.critical < 12.706, "{}", w.critical);
        // Swapping the sides flips the sign only.
        let back = welch_t(&[1.0, 2.0, 3.0], &[4.0, 6.0]).unwrap();
        assert_eq!((back.t, back.dof), (-w.t, w.dof));
        // Equal sizes and variances: ν = 2(n − 1), the pooled test's.
        let w = welch_t(&[1.0, 2.0, 3.0], &[2.0, 3.0, 4.0]).unwrap();
        approx::assert_relative_eq!(w.dof, 4.0, max_relative = 1e-12);
        approx::assert_abs_diff_eq!(w.critical, 2.776, epsilon = 5e-4);
        // One seed a side, or no spread anywhere, leaves nothing to test.
        assert!(welch_t(&[1.0], &[1.0, 2.0]).is_none());
        assert!(welch_t(&[1.0, 1.0], &[2.0, 2.0]).is_none());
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
}
