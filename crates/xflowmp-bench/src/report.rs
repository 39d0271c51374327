//! The results report of `cargo xtask verify`: per benchmark the table of every method beside
//! the experts' reference, the paper's table, the paper's claims checked task by task (paired t
//! over the test tasks), the motions before repair, and a guided planner's three stages.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use xflowmp_data::TaskGroup;
use xflowmp_eval::paired_t;

use crate::benchmark::workspace_root;
use crate::error::Result;
use crate::protocol::{expert_stats, MethodResult, StageMetrics};

/// The paper's RobotPointMass table (design §10): method, MMD, TJ, EC, feasible, time.
pub const PAPER_RPM: [(&str, &str, &str, &str, &str, &str); 4] = [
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

/// The paper's LASA table (design §10), same columns.
pub const PAPER_LASA: [(&str, &str, &str, &str, &str, &str); 4] = [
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
pub fn claims_markdown(bench: &str, rows: &BTreeMap<&str, MethodResult>, stage: &str) -> String {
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
pub fn without_repair_markdown(bench: &str, rows: &BTreeMap<&str, MethodResult>) -> String {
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
        let _ = writeln!(s, "| {m} | {} |", stage_cells(w, r.tasks_total, 2));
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
pub fn stages_markdown(rows: &BTreeMap<&str, MethodResult>) -> String {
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
                "| {m} | {name} | {} | {time:.3} |",
                stage_cells(w, r.tasks_total, 3)
            );
        }
    }
    s
}

/// One stage's cells of the tables above: `MMD | TJ ± sd | EC ± sd | feasible/total | samples
/// ok`, the last with `rate_digits` decimals.
fn stage_cells(w: &StageMetrics, tasks_total: usize, rate_digits: usize) -> String {
    format!(
        "{:.3} | {:.3} ± {:.3} | {:.3} ± {:.3} | {}/{} | {:.*}",
        w.mmd,
        w.tj_mean,
        w.tj_std,
        w.ec_mean,
        w.ec_std,
        w.tasks_feasible,
        tasks_total,
        rate_digits,
        w.sample_success_rate
    )
}

/// TJ and EC of the test experts themselves, as a table row ([`expert_stats`]).
pub fn expert_reference(groups: &[TaskGroup]) -> Result<String> {
    let (t, e) = expert_stats(groups)?;
    Ok(format!(
        "| experts (reference) | 0 | {:.3} ± {:.3} | {:.3} ± {:.3} | – | – | – | – | – |",
        t.mean, t.std, e.mean, e.std
    ))
}

/// The results document: the run's settings, then per benchmark its sampler, the table of
/// every method beside the experts' reference, the paper's table and claims (2-D benchmarks),
/// the motions before repair when any sample was repaired, a guided planner's stages, the
/// sampler ablation that chose the defaults (`docs/ablation-<bench>-xflowmp.md`), and a link
/// to the hand-written reading of the numbers.
pub fn results_markdown(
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
         heading{weights_note}; then projection and repair). All metrics in the normalised units of design §2 (positions in [-1, 1], \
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
    // The hand-written reading of these numbers is a document of its own, beside this one.
    let _ = writeln!(
        s,
        "## Reading the numbers\n\nThe hand-written reading of these tables is in \
         [results-analysis.md](results-analysis.md)."
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::StageMetrics;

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
    fn the_stage_tables_print_their_cells_to_fixed_digits() {
        let stage = |mmd: f64, ok: f64| StageMetrics {
            mmd,
            tj_mean: 12.34567,
            tj_std: 1.5,
            ec_mean: 4.0,
            ec_std: 0.25,
            tasks_feasible: 7,
            sample_success_rate: ok,
            ..StageMetrics::default()
        };
        let mut r = result(0.5, 10.0, 3.0, 10, 1.0);
        r.without_repair = stage(0.81234, 0.4567);
        r.plan_time_median_s = 0.2;
        r.unguided = Some(crate::protocol::UnguidedStage {
            before_repair: stage(1.0, 0.0),
            plan_time_median_s: 0.1234,
        });
        let rows = BTreeMap::from([("xflowmp", r)]);
        let md = without_repair_markdown("rpm", &rows);
        assert!(
            md.contains("| xflowmp | 0.812 | 12.346 ± 1.500 | 4.000 ± 0.250 | 7/10 | 0.46 |\n"),
            "{md}"
        );
        let md = stages_markdown(&rows);
        for row in [
            "| xflowmp | unguided, before repair | 1.000 | 12.346 ± 1.500 | 4.000 ± 0.250 | 7/10 | 0.000 | 0.123 |\n",
            "| xflowmp | guided, before repair | 0.812 | 12.346 ± 1.500 | 4.000 ± 0.250 | 7/10 | 0.457 | 0.200 |\n",
            "| xflowmp | guided, final | 0.500 | 10.000 ± 0.000 | 3.000 ± 0.000 | 10/10 | 1.000 | 0.200 |\n",
        ] {
            assert!(md.contains(row), "{row} not in {md}");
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
