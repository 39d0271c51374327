//! `cargo xtask compare`: two `verify` runs of the same methods on the same test tasks (say the
//! 3000- and the 4500-step models of one seed), each method's MMD, TJ and EC before → after with
//! the paired t of `after − before` over the tasks: did the change move a method, task by task?
//!
//! `seeds` compares methods within runs; this compares runs within a method, so the claims the
//! docs make about a retraining ("SI's MMD fell significantly, t −3.14") are recomputed from the
//! stored results files by one command.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::PathBuf;

use xflowmp_bridge::Method;

use crate::bench::Bench;
use crate::seeds::{
    ensure_shared_tasks, format_metric, print_and_write, read_stage, table_label, METRICS,
};
use crate::verify::{critical_t, paired_t, StageMetrics};

/// Options of `compare`.
#[derive(Debug, clap::Args)]
pub struct CompareArgs {
    /// Benchmark whose results are read.
    #[arg(long, value_enum, default_value = "rpm")]
    pub bench: Bench,
    /// The earlier run's `results.json` (written by `cargo xtask verify`).
    pub before: PathBuf,
    /// The later run's `results.json`, on the same test tasks.
    pub after: PathBuf,
    /// The metrics before the repair (after integration and projection) instead of after.
    #[arg(long)]
    pub before_repair: bool,
    /// Also write the table to this file.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn run(args: CompareArgs) -> anyhow::Result<()> {
    let before = read_stage(&args.before, args.bench, args.before_repair)?;
    let after = read_stage(&args.after, args.bench, args.before_repair)?;
    let mut table = change_table(
        &table_label(args.bench, args.before_repair),
        &before,
        &after,
    )?;
    let _ = writeln!(
        table,
        "\nBefore: `{}`; after: `{}`.",
        args.before.display(),
        args.after.display()
    );
    print_and_write(&table, args.out.as_deref())
}

/// Markdown table of the methods present in both runs: per metric `x_before → x_after` and the
/// paired t over the `K` tasks of `d_k = x_{after,k} − x_{before,k}` (negative: the later run
/// is lower), bold when `|t|` exceeds the 5 % critical value for `K − 1` degrees of freedom.
/// Both runs must cover the same test tasks in the same order: as many, and the same
/// [`task_id`](crate::verify::task_id)s where both files record them.
pub fn change_table(
    label: &str,
    before: &BTreeMap<String, StageMetrics>,
    after: &BTreeMap<String, StageMetrics>,
) -> anyhow::Result<String> {
    let methods: Vec<Method> = Method::ALL
        .into_iter()
        .filter(|m| before.contains_key(m.key()) && after.contains_key(m.key()))
        .collect();
    anyhow::ensure!(!methods.is_empty(), "the two runs share no method");
    let stages: Vec<(String, &StageMetrics)> = methods
        .iter()
        .flat_map(|m| {
            [
                (format!("the before-run's {}", m.key()), &before[m.key()]),
                (format!("the after-run's {}", m.key()), &after[m.key()]),
            ]
        })
        .collect();
    let tasks = ensure_shared_tasks(&stages)?;
    let mut t = String::new();
    let _ = writeln!(
        t,
        "| {label}, {tasks} test tasks, before → after | MMD | TJ | EC |\n|---|---|---|---|"
    );
    // The same tasks on both sides, so one critical value serves every cell.
    let critical = (tasks >= 2).then(|| critical_t((tasks - 1) as f64));
    for &m in &methods {
        let (b, a) = (&before[m.key()], &after[m.key()]);
        let cells: Vec<String> = METRICS
            .iter()
            .map(|&(name, value, per_task)| {
                let change = format!(
                    "{} → {}",
                    format_metric(name, value(b)),
                    format_metric(name, value(a))
                );
                match paired_t(per_task(a), per_task(b)) {
                    Some((_, t, c)) if t.abs() > c => format!("{change} (**t {t:+.2}**)"),
                    Some((_, t, _)) => format!("{change} (t {t:+.2}, tie)"),
                    None => change,
                }
            })
            .collect();
        let _ = writeln!(t, "| {} | {} |", m.short_name(), cells.join(" | "));
    }
    if let Some(critical) = critical {
        let _ = writeln!(
            t,
            "\nPaired t over the {tasks} tasks of after − before ({} degrees of freedom, 5 % \
             critical {critical:.3}; negative: lower after; bold: significant).",
            tasks - 1
        );
    }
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
