//! `cargo xtask compare`: two `verify` runs of the same methods on the same test tasks (say the
//! 3000- and the 4500-step models of one seed), each method's MMD, TJ and EC before → after with
//! the paired t of `after − before` over the tasks: did the change move a method, task by task?
//! Given several such pairs (one per training seed), it tabulates each metric's change per pair
//! and over the pairs' means.
//!
//! `seeds` compares methods within runs; this compares runs within a method, so the claims the
//! docs make about a retraining ("SI's MMD fell significantly, t −3.14") are recomputed from the
//! stored results files by one command.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::Context;
use xflowmp_bridge::Method;

use crate::bench::Bench;
use crate::seeds::{
    ensure_shared_tasks, format_metric, print_and_write, read_stage, table_label, Metric, METRICS,
};
use crate::verify::{critical_t, paired_t, StageMetrics};

/// Options of `compare`.
#[derive(Debug, clap::Args)]
pub struct CompareArgs {
    /// Benchmark whose results are read.
    #[arg(long, value_enum, default_value = "rpm")]
    pub bench: Bench,
    /// `results.json` files (written by `cargo xtask verify`) in pairs, each the earlier run
    /// then the later one on the same test tasks: `BEFORE AFTER`, or one pair per training seed
    /// `BEFORE0 AFTER0 BEFORE1 AFTER1 …`.
    #[arg(required = true, num_args = 2.., value_names = ["BEFORE", "AFTER"])]
    pub runs: Vec<PathBuf>,
    /// With several pairs: the pairs' column headings, comma-separated (default: `pair 1`, …).
    #[arg(long, value_delimiter = ',')]
    pub labels: Vec<String>,
    /// The metrics before the repair (after integration and projection) instead of after.
    #[arg(long)]
    pub before_repair: bool,
    /// Also write the table to this file.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// One method key → metrics map per run, as [`read_stage`] returns.
type Run = BTreeMap<String, StageMetrics>;

pub fn run(args: CompareArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.runs.len().is_multiple_of(2),
        "compare takes results files in BEFORE AFTER pairs; {} files were given",
        args.runs.len()
    );
    let runs = args
        .runs
        .iter()
        .map(|path| read_stage(path, args.bench, args.before_repair))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let pairs: Vec<(&Run, &Run)> = runs.chunks(2).map(|p| (&p[0], &p[1])).collect();
    let label = table_label(args.bench, args.before_repair);
    let mut table = if let [(before, after)] = pairs[..] {
        change_table(&label, before, after)?
    } else {
        let labels = if args.labels.is_empty() {
            (1..=pairs.len()).map(|p| format!("pair {p}")).collect()
        } else {
            args.labels.clone()
        };
        pairs_change_table(&label, &pairs, &labels)?
    };
    let _ = writeln!(table);
    for (p, files) in args.runs.chunks(2).enumerate() {
        let lead = if pairs.len() > 1 {
            format!("Pair {}: before", p + 1)
        } else {
            "Before".to_string()
        };
        let _ = writeln!(
            table,
            "{lead}: `{}`; after: `{}`.",
            files[0].display(),
            files[1].display()
        );
    }
    print_and_write(&table, args.out.as_deref())
}

/// The methods present in every run of `runs`, checked to share their test tasks; with the
/// number of tasks.
fn shared_methods(runs: &[&Run]) -> anyhow::Result<(Vec<Method>, usize)> {
    let methods: Vec<Method> = Method::ALL
        .into_iter()
        .filter(|m| runs.iter().all(|r| r.contains_key(m.key())))
        .collect();
    anyhow::ensure!(!methods.is_empty(), "the runs share no method");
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
/// [`task_id`](crate::verify::task_id)s where both files record them.
pub fn change_table(label: &str, before: &Run, after: &Run) -> anyhow::Result<String> {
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
) -> anyhow::Result<String> {
    anyhow::ensure!(
        labels.len() == pairs.len(),
        "{} labels for {} pairs",
        labels.len(),
        pairs.len()
    );
    let runs: Vec<&Run> = pairs.iter().flat_map(|&(b, a)| [b, a]).collect();
    let (methods, tasks) = shared_methods(&runs)?;
    let mean_of = |m: Method, after: bool| -> anyhow::Result<StageMetrics> {
        let stages: Vec<&StageMetrics> = pairs
            .iter()
            .map(|&(b, a)| &(if after { a } else { b })[m.key()])
            .collect();
        StageMetrics::seed_mean(&stages).context("the pairs' runs do not share their tasks")
    };
    let means = methods
        .iter()
        .map(|&m| Ok((mean_of(m, false)?, mean_of(m, true)?)))
        .collect::<anyhow::Result<Vec<_>>>()?;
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
    use crate::seeds::tests::stage;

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
