//! The benchmark cases `vs_expert_rpm` and `vs_expert_kinova`: the learned planner against the
//! project's own expert planner (RRT-Connect, shortcuts, SQP smoothing: the one that made the
//! training data) on the same test tasks, 25 motions a task each, with no Python.
//!
//! * `ours_s`: the median over tasks of one [`xflowmp::Planner::plan`] call with the shipped
//!   XFlowMP weights and everything recorded in them (integration, projection, checks,
//!   repair), the tasks one after another, each call using every thread of the pool.
//! * `expert_s`: the expert planner's time per task when the tasks are planned in parallel over
//!   the same pool (one task per thread, as the data generator runs it): the wall time of all
//!   tasks divided by their number, so both sides use the whole machine.
//! * `ratio = expert_s / ours_s`, and each side's share of motions that the benchmark's judge
//!   finds feasible (collision free, within the bounds, at the goal). An expert task that
//!   found fewer than 25 motions counts the missing ones as infeasible.
//! * `ours_no_repair_s`, `ours_no_repair_feasible`: the same planner and tasks with the repair
//!   off (integration, projection and checks): the network's own plan, whose motions are
//!   then not all feasible.

use std::time::Instant;

use rayon::prelude::*;
use serde_json::{json, Value};
use xflowmp_bridge::Method;
use xflowmp_data::{plan_experts, ExpertConfig};
use xflowmp_eval::judge_sample;
use xflowmp_motion::Task;
use xflowmp_world::{timing::motion_from_positions, CollisionChecker};

use crate::benchmark::{
    file_label, gen3_checker, load_planner, rpm_config, shipped_weights, Bench,
};
use crate::error::{bail, OptionExt, Result};

/// Motions per task on both sides.
pub const MOTIONS_PER_TASK: usize = 25;

/// Measures one benchmark's case (RobotPointMass or Kinova); the JSON of `bench.json`.
pub fn measure(bench: Bench, seed: u64) -> Result<Value> {
    let weights = shipped_weights(bench, Method::XFlowMp);
    let mut planner = load_planner(bench, &weights, None)?;
    let normaliser = planner
        .normaliser()
        .cloned()
        .or_missing("weights without a normaliser")?;
    let data = bench.dataset(false)?;
    let tasks: Vec<Task> = data.test.tasks.clone();
    let layout = planner.layout();

    // Our median plan time over the tasks and our feasible motions, with or without repair.
    let recorded_repair = planner.settings.repair;
    let mut ours_side = |repair: bool| -> Result<(f64, usize)> {
        planner.settings.repair = repair;
        let mut times = Vec::with_capacity(tasks.len());
        let mut ok = 0usize;
        for (k, task) in tasks.iter().enumerate() {
            let t0 = Instant::now();
            let plan = planner.plan(task, MOTIONS_PER_TASK, seed + k as u64)?;
            times.push(t0.elapsed().as_secs_f64());
            ok += plan.successes();
        }
        times.sort_by(f64::total_cmp);
        let median = times
            .get(times.len() / 2)
            .copied()
            .or_missing("no test tasks")?;
        Ok((median, ok))
    };
    let (ours_s, ours_ok) = ours_side(recorded_repair)?;
    let (bare_s, bare_ok) = ours_side(false)?;
    planner.settings.repair = recorded_repair;

    let env = planner
        .environment()
        .or_missing("the planner has no environment to judge by")?;
    let expert =
        |checker: &(dyn CollisionChecker + Sync), cfg: &ExpertConfig| -> Result<(f64, usize)> {
            let t0 = Instant::now();
            let found = tasks
                .par_iter()
                .enumerate()
                .map(|(k, task)| -> Result<Vec<Vec<f64>>> {
                    let start = normaliser.denormalise_position(&task.start)?;
                    let goal = normaliser.denormalise_position(&task.goal)?;
                    let experts = plan_experts(
                        checker,
                        &start,
                        &goal,
                        MOTIONS_PER_TASK,
                        seed + k as u64,
                        cfg,
                    )?;
                    Ok(experts.into_iter().map(|e| e.positions).collect())
                })
                .collect::<Result<Vec<_>>>()?;
            let per_task = t0.elapsed().as_secs_f64() / tasks.len().max(1) as f64;
            let mut ok = 0;
            for (task, motions) in tasks.iter().zip(found) {
                for positions in motions {
                    let q = normaliser.normalise_positions(&positions)?;
                    let m = motion_from_positions(&layout, &q)?;
                    ok += usize::from(judge_sample(env, &layout, task, &m)?.success());
                }
            }
            Ok((per_task, ok))
        };
    let (expert_s, expert_ok) = match bench {
        Bench::Rpm => {
            let cfg = rpm_config(false);
            expert(&cfg.env.build(), &cfg.planner)?
        }
        Bench::Kinova => {
            let cfg = xflowmp_data::KinovaShelfConfig::default();
            expert(gen3_checker()?, &cfg.planner)?
        }
        Bench::Lasa => bail!("LASA has no expert planner (its experts are recordings)"),
    };
    let total = (tasks.len() * MOTIONS_PER_TASK) as f64;
    Ok(json!({
        "ours_s": ours_s,
        "expert_s": expert_s,
        "ratio": expert_s / ours_s,
        "ours_feasible": ours_ok as f64 / total,
        "ours_no_repair_s": bare_s,
        "ours_no_repair_feasible": bare_ok as f64 / total,
        "expert_feasible": expert_ok as f64 / total,
        "tasks": tasks.len(),
        "motions_per_task": MOTIONS_PER_TASK,
        "weights": file_label(&weights),
        "threads": rayon::current_num_threads(),
    }))
}
