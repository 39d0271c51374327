//! The evaluation protocol: `n` samples per task with seed = task index, design §9's metrics of
//! the final motions and of the motions before repair (and, for a guided sampler, of the
//! unguided planner on the same noise), and the rows of `results.json` they fill.

use serde::Serialize;
use xflowmp::Planner;
use xflowmp_data::{Split, TaskGroup};
use xflowmp_eval::{energy, jerkiness, mmd_terms, SampleVerdict, Stats};
use xflowmp_motion::{MotionBatch, MotionLayout};

use crate::error::{OptionExt, Result};

/// One row of `results.json` (the schema of the planner issue; the stage metrics are
/// flattened into it).
#[derive(Debug, Clone, Default, Serialize, serde::Deserialize)]
pub struct MethodResult {
    /// MMD, TJ, EC and feasibility of the final motions (after projection and repair).
    #[serde(flatten)]
    pub metrics: StageMetrics,
    /// Test tasks evaluated.
    pub tasks_total: usize,
    /// Share of all samples drawn that succeed as integrated (endpoints set, before projection).
    pub sample_success_rate_raw: f64,
    /// Share of all samples drawn that succeed only thanks to the repair (a subset of
    /// `sample_success_rate`); beyond the schema, so the repair's part is visible.
    pub sample_repaired_rate: f64,
    /// Largest distance of a final motion's end from its goal (normalised units).
    pub goal_error_max: f64,
    /// Median wall time of one planning call over the tasks, seconds.
    pub plan_time_median_s: f64,
    /// Standard deviation of the planning calls' wall times, seconds.
    pub plan_time_std_s: f64,
    /// Rayon threads the planner ran on.
    pub threads: usize,
    /// The same metrics before the repair (beyond the schema): after integration,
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

impl MethodResult {
    /// The lines `cargo xtask verify` prints on one method of one benchmark: the final
    /// motions, the motions before repair, and (guided) the unguided planner before repair.
    pub fn summary(&self, bench: &str, method: &str) -> String {
        let (r, m, w) = (self, &self.metrics, &self.without_repair);
        let mut text = format!(
            "{:5} {:8} MMD {:8.3}  TJ {:9.3}±{:<8.3} EC {:9.3}±{:<8.3} feasible {}/{}  success {:.2} (raw {:.2}, repaired {:.2})  time {:.3} s\n\
             {:5} {:8} before repair: MMD {:8.3}  TJ {:9.3}  EC {:9.3}  feasible {}/{}  success {:.2}",
            bench, method, m.mmd, m.tj_mean, m.tj_std, m.ec_mean, m.ec_std, m.tasks_feasible,
            r.tasks_total, m.sample_success_rate, r.sample_success_rate_raw,
            r.sample_repaired_rate, r.plan_time_median_s,
            bench, method, w.mmd, w.tj_mean, w.ec_mean, w.tasks_feasible, r.tasks_total,
            w.sample_success_rate
        );
        if let Some(u) = &r.unguided {
            let w = &u.before_repair;
            text += &format!(
                "\n{:5} {:8} unguided, before repair: MMD {:8.3}  TJ {:9.3}  EC {:9.3}  feasible {}/{}  success {:.2}  time {:.3} s",
                bench, method, w.mmd, w.tj_mean, w.ec_mean, w.tasks_feasible, r.tasks_total,
                w.sample_success_rate, u.plan_time_median_s
            );
        }
        text
    }
}

/// The unguided planner's stage beside a guided one ([`MethodResult::unguided`]).
#[derive(Debug, Clone, Default, Serialize, serde::Deserialize)]
pub struct UnguidedStage {
    /// Metrics of the unguided motions after integration, endpoints and projection.
    pub before_repair: StageMetrics,
    /// Median wall time of the unguided plan (everything included), seconds.
    pub plan_time_median_s: f64,
}

/// Design §9's quality and feasibility metrics of the motions at one stage of the planner.
#[derive(Debug, Clone, Default, Serialize, serde::Deserialize)]
pub struct StageMetrics {
    /// Mean over the tasks of each task's MMD against its experts.
    pub mmd: f64,
    /// Mean TJ over every sample.
    pub tj_mean: f64,
    /// Standard deviation of TJ over every sample.
    pub tj_std: f64,
    /// Mean EC over every sample.
    pub ec_mean: f64,
    /// Standard deviation of EC over every sample.
    pub ec_std: f64,
    /// Tasks with at least one successful sample.
    pub tasks_feasible: usize,
    /// Share of the samples judged a success.
    pub sample_success_rate: f64,
    /// Per test task (in order): MMD and the mean TJ and EC of its samples. Every method is
    /// evaluated on the same tasks, so the claims compare methods task by task (paired).
    pub per_task: PerTask,
}

/// Per-task values of one stage's metrics (beyond the schema).
#[derive(Debug, Clone, Default, Serialize, serde::Deserialize)]
pub struct PerTask {
    /// Each task's id ([`xflowmp_motion::Task::id`]), so runs compared task by task can be checked to hold the same
    /// tasks, not just as many. Empty in results files of older versions.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub task_ids: Vec<String>,
    /// Each task's MMD.
    pub mmd: Vec<f64>,
    /// Each task's mean TJ over its samples.
    pub tj_mean: Vec<f64>,
    /// Each task's mean EC over its samples.
    pub ec_mean: Vec<f64>,
    /// The MMD's kernel means ([`xflowmp_eval::MmdTerms`]; `mmd = generated − 2 cross +
    /// reference`), to tell a method whose samples spread more from one that misses the
    /// experts. Empty in results files of older versions.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub mmd_generated: Vec<f64>,
    /// The kernel mean between the samples and the experts.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub mmd_cross: Vec<f64>,
    /// The kernel mean among the experts.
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

/// Replaces each group's experts by every motion of the task's class in `splits`.
pub fn class_references(splits: &[&Split], groups: &mut [TaskGroup]) -> Result<()> {
    for g in groups.iter_mut() {
        let class = g
            .task
            .class_id
            .or_missing("a LASA task without a shape id")?;
        let mut rows = Vec::new();
        for split in splits {
            let motions = split.task_of.iter().take(split.motions.batch());
            for (i, &k) in motions.enumerate() {
                if split.tasks.get(k).and_then(|t| t.class_id) == Some(class) {
                    rows.push(split.motions.row_vec(i));
                }
            }
        }
        g.experts = MotionBatch::from_rows(g.experts.layout(), &rows)?;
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
    /// What went wrong without stopping the evaluation (a sample whose projection failed is
    /// kept as generated), one line each.
    pub warnings: Vec<String>,
}

/// Per-sample TJ, EC and verdict counts, and per-task MMD, TJ and EC, of one view of the plans
/// (raw, before repair, final).
#[derive(Debug, Clone, Default)]
pub struct Tally {
    /// TJ of every sample, task after task.
    pub tjs: Vec<f64>,
    /// EC of every sample, task after task.
    pub ecs: Vec<f64>,
    /// Per-task MMD (and its terms), mean TJ and mean EC, with the tasks' ids.
    pub per_task: PerTask,
    /// Samples judged a success.
    pub ok: usize,
    /// Tasks with at least one successful sample.
    pub tasks_feasible: usize,
    /// Samples tallied.
    pub total: usize,
}

impl Tally {
    /// Adds one task's `motions` (their `verdicts`), against the task's `experts` for the MMD.
    pub fn add(
        &mut self,
        layout: &MotionLayout,
        motions: &MotionBatch,
        verdicts: &[SampleVerdict],
        experts: &[Vec<f32>],
        task_id: &str,
    ) -> Result<()> {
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

    /// The per-task MMD's statistics over the tasks.
    pub fn mmd(&self) -> Result<Stats> {
        Stats::of(&self.per_task.mmd).or_missing("no tasks")
    }
    /// TJ's statistics over every sample.
    pub fn tj(&self) -> Result<Stats> {
        Stats::of(&self.tjs).or_missing("no samples")
    }
    /// EC's statistics over every sample.
    pub fn ec(&self) -> Result<Stats> {
        Stats::of(&self.ecs).or_missing("no samples")
    }
    /// The share of samples judged a success, `ok / total`.
    pub fn success_rate(&self) -> f64 {
        self.ok as f64 / self.total.max(1) as f64
    }
    /// The stage's metrics: the mean per-task MMD, TJ and EC over the samples, the counts.
    pub fn metrics(&self) -> Result<StageMetrics> {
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

/// Plans `n` samples for every task (seed = task index) and computes design §9's metrics, for
/// the final motions and for the motions before repair.
pub fn evaluate_planner(
    planner: &mut Planner,
    groups: &[TaskGroup],
    n: usize,
    threads: usize,
    unguided: Unguided,
) -> Result<Evaluation> {
    let layout = planner.layout();
    let guided = planner.settings.clone();
    let compare = unguided == Unguided::Compare && guided.guidance.is_some();
    let unguided = compare.then(|| xflowmp::SamplerSettings {
        guidance: None,
        ..guided.clone()
    });
    // Warm-up: buffers and thread pools.
    let first = groups.first().or_missing("no tasks to evaluate")?;
    planner.plan(&first.task, n, u64::MAX)?;
    let mut warnings = Vec::new();
    let (mut fin, mut projected, mut raw) = (Tally::default(), Tally::default(), Tally::default());
    let (mut unguided_projected, mut unguided_times) = (Tally::default(), vec![]);
    let (mut times, mut goal_max, mut repaired) = (vec![], 0.0f64, 0usize);
    let (mut evals, mut network_evals) = (0usize, 0usize);
    for (k, g) in groups.iter().enumerate() {
        let id = g.task.id(g.index);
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
                warnings.push(format!(
                    "task {k}, sample {i}: projection failed ({e}); kept as generated"
                ));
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
    let t = Stats::of(&times).or_missing("no tasks")?;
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
                    plan_time_median_s: Stats::of(&unguided_times).or_missing("no tasks")?.median,
                }),
                None => None,
            },
        },
        mmd_raw: raw.mmd()?.mean,
        tj_raw_median: raw.tj()?.median,
        field_evals: evals as f64 / groups.len() as f64,
        network_evals: network_evals as f64 / groups.len() as f64,
        warnings,
    })
}

/// TJ and EC statistics over every expert motion of `groups`: the values a perfect planner
/// would reach on those tasks.
pub fn expert_stats(groups: &[TaskGroup]) -> Result<(Stats, Stats)> {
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
        Stats::of(&tj).or_missing("no experts")?,
        Stats::of(&ec).or_missing("no experts")?,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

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
}
