//! Pictures of plans, data and training: a plan's samples over its benchmark's canvas (or the
//! arm along one of them), a plan file written by `cargo xtask sample` read back, a benchmark's
//! experts, and training curves from the trainer's loss logs.

use std::path::Path;

use plotters::prelude::*;
use serde::Deserialize;
use xflowmp::Plan;
use xflowmp_bridge::Method;
use xflowmp_data::{save_motions_svg, Layer};
use xflowmp_motion::{MotionBatch, MotionLayout, Normaliser, Task};

use crate::benchmark::Bench;
use crate::error::{bail, ensure, read_text, BenchError, OptionExt, Result, ResultExt};

/// A dataset split.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DataSplit {
    /// The training split.
    Train,
    /// The held-out test split.
    Test,
}

impl DataSplit {
    /// The split's name.
    pub fn key(self) -> &'static str {
        match self {
            DataSplit::Train => "train",
            DataSplit::Test => "test",
        }
    }
}

/// A plan as its picture needs it, in normalised units.
pub struct PlanView<'a> {
    /// The benchmark (its canvas).
    pub bench: Bench,
    /// The picture's caption.
    pub title: String,
    /// The data's normaliser.
    pub normaliser: &'a Normaliser,
    /// The task planned.
    pub task: &'a Task,
    /// As integrated (endpoints set).
    pub raw: &'a MotionBatch,
    /// After the dynamic-limit projection, before any repair.
    pub projected: &'a MotionBatch,
    /// Final.
    pub motions: &'a MotionBatch,
    /// Per sample, whether its final motion is feasible.
    pub feasible: &'a [bool],
}

/// Draws a plan: a 2-D benchmark's samples over its canvas (grey as integrated, orange
/// projected, blue final), or the arm along the first feasible sample (else the first) over the
/// shelf. Returns the sample the arm picture shows (`None` for 2-D).
pub fn draw_plan(view: &PlanView<'_>, path: &Path) -> Result<Option<usize>> {
    if let Some(canvas) = view.bench.canvas(view.normaliser) {
        let layer = |motions, rgb, opacity| Layer {
            motions,
            rgb,
            opacity,
        };
        save_motions_svg(
            path,
            &canvas,
            view.normaliser,
            &[
                layer(view.raw, [150, 150, 150], 0.5),
                layer(view.projected, [255, 127, 14], 0.7),
                layer(view.motions, [31, 119, 180], 0.9),
            ],
            std::slice::from_ref(view.task),
            &view.title,
        )?;
        return Ok(None);
    }
    if view.motions.is_empty() {
        bail!("the plan has no samples to draw");
    }
    let best = view.feasible.iter().position(|f| *f).unwrap_or(0);
    write_arm_svg(view.normaliser, view.motions, best, path)?;
    Ok(Some(best))
}

/// The Gen3 along motion `index` of a normalised batch, over the shelf.
pub fn write_arm_svg(
    normaliser: &Normaliser,
    motions: &MotionBatch,
    index: usize,
    path: &Path,
) -> Result<()> {
    let motion = xflowmp_kinova::JointMotion::from_normalised(
        normaliser,
        &motions.layout(),
        &motions.row_vec(index),
    )?;
    let scene = xflowmp_kinova::Scene::gen3_shelf()?;
    xflowmp_kinova::plot::write_motion_svg(&scene, &motion, path)?;
    Ok(())
}

/// The fields of a plan file (`sample --out`) a picture needs. The motions are in physical
/// units; the file's normaliser brings them back to the network's.
#[derive(Debug, Deserialize)]
pub struct PlanFile {
    /// The benchmark's key.
    pub bench: String,
    /// The method's key.
    pub method: String,
    /// Samples per motion `L`.
    pub len: usize,
    /// Degrees of freedom `d`.
    pub dof: usize,
    /// The start, physical units.
    pub start: Vec<f64>,
    /// The goal, physical units.
    pub goal: Vec<f64>,
    /// LASA's shape id.
    #[serde(default)]
    pub shape: Option<usize>,
    /// The data's normaliser.
    pub normaliser: Normaliser,
    /// The final motions, physical units.
    pub motions: Vec<Vec<f32>>,
    /// The motions after projection, before repair.
    pub projected_motions: Vec<Vec<f32>>,
    /// The motions as integrated.
    pub raw_motions: Vec<Vec<f32>>,
    /// Per sample, whether its final motion is feasible.
    pub feasible: Vec<bool>,
}

impl PlanFile {
    /// Parses a plan file; files written before `sample` recorded the normaliser and the raw
    /// motions are refused with a note to re-run `sample`.
    pub fn parse(text: &str) -> Result<Self> {
        let plan: PlanFile = serde_json::from_str(text).context(
            "not a plan file of this version (re-write it with `cargo xtask sample --out`)",
        )?;
        let n = plan.motions.len();
        if plan.projected_motions.len() != n
            || plan.raw_motions.len() != n
            || plan.feasible.len() != n
        {
            bail!(
                "the plan's sample counts disagree: {n} final, {} projected, {} raw, {} verdicts",
                plan.projected_motions.len(),
                plan.raw_motions.len(),
                plan.feasible.len()
            );
        }
        Ok(plan)
    }

    /// The layout of its motions.
    pub fn layout(&self) -> Result<MotionLayout> {
        Ok(MotionLayout::new(self.len, self.dof)?)
    }

    /// Physical rows back to a normalised batch.
    pub fn normalised(&self, rows: &[Vec<f32>]) -> Result<MotionBatch> {
        let layout = self.layout()?;
        let rows = rows
            .iter()
            .map(|r| {
                let mut m = r.clone();
                self.normaliser.normalise_motion(&layout, &mut m)?;
                Ok(m)
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(MotionBatch::from_rows(layout, &rows)?)
    }

    /// The task, normalised.
    pub fn task(&self) -> Result<Task> {
        Ok(Task::with_class(
            self.normaliser.normalise_position(&self.start)?,
            self.normaliser.normalise_position(&self.goal)?,
            self.shape,
        )?)
    }

    /// Draws the plan as `sample` did.
    pub fn draw(&self, out: &Path) -> Result<()> {
        let bench: Bench = self.bench.parse()?;
        let (raw, projected, motions) = (
            self.normalised(&self.raw_motions)?,
            self.normalised(&self.projected_motions)?,
            self.normalised(&self.motions)?,
        );
        let task = self.task()?;
        let view = PlanView {
            bench,
            title: plan_title(
                &self.method,
                bench,
                self.feasible.iter().filter(|f| **f).count(),
                self.feasible.len(),
            ),
            normaliser: &self.normaliser,
            task: &task,
            raw: &raw,
            projected: &projected,
            motions: &motions,
            feasible: &self.feasible,
        };
        draw_plan(&view, out)?;
        Ok(())
    }
}

/// Where a plan came from, as its plan file records it.
#[derive(Debug, Clone, Copy)]
pub struct PlanOrigin<'a> {
    /// The benchmark.
    pub bench: Bench,
    /// The method.
    pub method: Method,
    /// The weights file.
    pub weights: &'a Path,
    /// The start, physical units.
    pub start: &'a [f64],
    /// The goal, physical units.
    pub goal: &'a [f64],
    /// LASA's shape id.
    pub shape: Option<usize>,
    /// The noise seed.
    pub seed: u64,
}

/// Per sample, whether its final motion is feasible; without an environment there are no
/// verdicts, and every sample counts as drawn, not judged (`false`).
pub fn plan_feasible(plan: &Plan) -> Vec<bool> {
    if plan.verdicts.is_empty() {
        vec![false; plan.motions.batch()]
    } else {
        plan.verdicts.iter().map(|v| v.success()).collect()
    }
}

/// The plan file of `plan` (what [`PlanFile::parse`] reads back, and more): its origin, the
/// layout and normaliser, the counts of each stage's successes, timing and network
/// evaluations, the verdicts, and the final, projected and raw motions in physical units.
pub fn plan_document(
    origin: &PlanOrigin<'_>,
    plan: &Plan,
    normaliser: &Normaliser,
    guidance: Option<xflowmp::Guidance>,
) -> Result<serde_json::Value> {
    let layout = plan.motions.layout();
    let successes =
        |verdicts: &[xflowmp_eval::SampleVerdict]| verdicts.iter().filter(|v| v.success()).count();
    Ok(serde_json::json!({
        "bench": origin.bench.key(),
        "method": origin.method.key(),
        "weights": origin.weights.display().to_string(),
        "units": "physical (positions as the data set's, time in seconds over T)",
        "duration_s": normaliser.duration,
        "len": layout.len,
        "dof": layout.dof,
        "start": origin.start,
        "goal": origin.goal,
        "shape": origin.shape,
        "normaliser": normaliser,
        "seed": origin.seed,
        "samples": plan.motions.batch(),
        "successes": plan.successes(),
        "raw_successes": successes(&plan.raw_verdicts),
        "projected_successes": successes(&plan.projected_verdicts),
        "guidance": guidance,
        "repaired": plan.repaired.iter().filter(|r| **r).count(),
        "timing": plan.timing,
        "field_evaluations": plan.solver.field_evals,
        "score_evaluations": plan.score_evals,
        "verdicts": plan.verdicts,
        "feasible": plan_feasible(plan),
        "motions": plan.physical(normaliser)?,
        "projected_motions": Plan::to_physical(&plan.projected, normaliser)?,
        "raw_motions": Plan::to_physical(&plan.raw, normaliser)?,
    }))
}

/// The first feasible sample of an arm plan (else the first) as a ROS `JointTrajectory` of the
/// Gen3's joints (frame `base_link`), with its index.
pub fn arm_trajectory(
    plan: &Plan,
    normaliser: &Normaliser,
) -> Result<(usize, xflowmp_kinova::JointTrajectory)> {
    let best = plan.verdicts.iter().position(|v| v.success()).unwrap_or(0);
    ensure!(best < plan.motions.batch(), "the plan has no samples");
    let motion = xflowmp_kinova::JointMotion::from_normalised(
        normaliser,
        &plan.motions.layout(),
        &plan.motions.row_vec(best),
    )?;
    let scene = xflowmp_kinova::Scene::gen3_shelf()?;
    let ros = xflowmp_kinova::JointTrajectory::from_motion(
        &scene.chain().joint_names(),
        &motion,
        "base_link",
    )?;
    Ok((best, ros))
}

/// The caption of a 2-D plan picture.
pub fn plan_title(method: &str, bench: Bench, feasible: usize, samples: usize) -> String {
    format!(
        "{method} on {}: {feasible} of {samples} samples feasible (grey: integrated, orange: projected, blue: final)",
        bench.key()
    )
}

/// Draws the experts of `tasks` tasks of a benchmark's split from task `first` on over its
/// canvas (the arm: along the first expert of the first task) to the SVG file `out`.
pub fn draw_experts(
    bench: Bench,
    split: DataSplit,
    first: usize,
    tasks: usize,
    quick: bool,
    out: &Path,
) -> Result<()> {
    let data = bench.dataset(quick)?;
    let normaliser = data.meta.normaliser.clone();
    let split_data = match split {
        DataSplit::Train => &data.train,
        DataSplit::Test => &data.test,
    };
    let groups = split_data.by_task();
    if first >= groups.len() || tasks == 0 {
        bail!(
            "the {} split of {} has {} tasks: --first {first} --tasks {tasks} draws none",
            split.key(),
            bench.key(),
            groups.len()
        );
    }
    let chosen = &groups[first..(first + tasks).min(groups.len())];
    match bench.canvas(&normaliser) {
        Some(canvas) => {
            // One batch of all the chosen tasks' experts, drawn in one colour.
            let rows: Vec<Vec<f32>> = chosen
                .iter()
                .flat_map(|g| (0..g.experts.batch()).map(|i| g.experts.row_vec(i)))
                .collect();
            let experts = MotionBatch::from_rows(split_data.motions.layout(), &rows)?;
            let task_list: Vec<Task> = chosen.iter().map(|g| g.task.clone()).collect();
            save_motions_svg(
                out,
                &canvas,
                &normaliser,
                &[Layer {
                    motions: &experts,
                    rgb: [31, 119, 180],
                    opacity: 0.7,
                }],
                &task_list,
                &format!(
                    "{}: {} experts of {} tasks {first}..{}",
                    bench.key(),
                    experts.batch(),
                    split.key(),
                    first + chosen.len()
                ),
            )?;
        }
        None => write_arm_svg(&normaliser, &chosen[0].experts, 0, out)?,
    }
    Ok(())
}

/// The columns of a training loss log (`step,loss,field_loss,score_loss,grad_norm,…`) that a
/// curve or `cargo xtask losses` needs.
#[derive(Debug, Clone, PartialEq)]
pub struct LossLog {
    /// The step of each row.
    pub step: Vec<f64>,
    /// The field loss of each row.
    pub field_loss: Vec<f64>,
    /// The score loss of each row (0 without a score head).
    pub score_loss: Vec<f64>,
    /// The gradient's global norm before clipping, where the log records it.
    pub grad_norm: Option<Vec<f64>>,
}

impl LossLog {
    /// Reads and parses the loss log at `path`, errors naming the file.
    pub fn read(path: &Path) -> Result<Self> {
        let text = read_text(path)?;
        Self::parse(&text).with_context(|| format!("loss log {}", path.display()))
    }

    /// Parses the CSV the trainer writes, finding columns by their header names.
    pub fn parse(text: &str) -> Result<Self> {
        let mut lines = text.lines().filter(|l| !l.trim().is_empty());
        let header: Vec<&str> = lines
            .next()
            .or_missing("empty loss log")?
            .split(',')
            .map(str::trim)
            .collect();
        let col = |name: &str| {
            header
                .iter()
                .position(|h| *h == name)
                .ok_or_else(|| BenchError::Missing(format!("the loss log has no `{name}` column")))
        };
        let (i_step, i_field, i_score) = (col("step")?, col("field_loss")?, col("score_loss")?);
        let i_grad = col("grad_norm").ok();
        let mut log = LossLog {
            step: Vec::new(),
            field_loss: Vec::new(),
            score_loss: Vec::new(),
            grad_norm: i_grad.map(|_| Vec::new()),
        };
        for (k, line) in lines.enumerate() {
            let cells: Vec<&str> = line.split(',').map(str::trim).collect();
            let cell = |i: usize| -> Result<f64> {
                let c = cells.get(i).ok_or_else(|| {
                    BenchError::Invalid(format!("row {}: {} cells", k + 2, cells.len()))
                })?;
                c.parse::<f64>().map_err(|_| {
                    BenchError::Invalid(format!("row {}: {c:?} is not a number", k + 2))
                })
            };
            log.step.push(cell(i_step)?);
            log.field_loss.push(cell(i_field)?);
            log.score_loss.push(cell(i_score)?);
            if let (Some(i), Some(g)) = (i_grad, log.grad_norm.as_mut()) {
                g.push(cell(i)?);
            }
        }
        if log.step.is_empty() {
            bail!("the loss log has a header but no rows");
        }
        Ok(log)
    }

    /// Whether a score head trained (any non-zero score loss).
    pub fn has_score(&self) -> bool {
        self.score_loss.iter().any(|v| *v != 0.0)
    }
}

/// Trailing moving average: `m_i = mean(x_{i−w+1..=i})`, over fewer values at the start.
pub fn moving_average(x: &[f64], window: usize) -> Vec<f64> {
    let w = window.max(1);
    let mut sum = 0.0;
    x.iter()
        .enumerate()
        .map(|(i, v)| {
            sum += v;
            if i >= w {
                sum -= x[i - w];
            }
            sum / (i + 1).min(w) as f64
        })
        .collect()
}

/// A run's name from its loss log's file name (`rpm-fm-deep.ckpt.safetensors.loss.csv` →
/// `rpm-fm-deep`).
pub fn run_name(path: &Path) -> String {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    name.split(".ckpt")
        .next()
        .unwrap_or(&name)
        .trim_end_matches(".loss.csv")
        .to_string()
}

fn perr(e: impl std::fmt::Display) -> BenchError {
    BenchError::Plot(e.to_string())
}

/// One line of the loss chart.
struct Curve {
    label: String,
    /// Index of its run (its colour).
    run: usize,
    /// The field loss (else the score loss).
    field: bool,
    points: Vec<(f64, f64)>,
}

/// The training curves of `logs` (labelled `names`) as SVG text.
pub fn loss_svg(logs: &[LossLog], names: &[String], window: usize) -> Result<String> {
    let mut curves = Vec::new();
    for (run, (log, name)) in logs.iter().zip(names).enumerate() {
        let curve = |what: &str, loss: &[f64], field: bool| Curve {
            label: format!("{name} {what}"),
            run,
            field,
            points: log
                .step
                .iter()
                .copied()
                .zip(moving_average(loss, window))
                .collect(),
        };
        curves.push(curve("field", &log.field_loss, true));
        if log.has_score() {
            curves.push(curve("score", &log.score_loss, false));
        }
    }
    let values = curves.iter().flat_map(|c| c.points.iter().map(|p| p.1));
    let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
    for v in values {
        if !(v.is_finite() && v > 0.0) {
            bail!("a loss of {v} cannot be drawn on a log scale");
        }
        lo = lo.min(v);
        hi = hi.max(v);
    }
    let max_step = curves
        .iter()
        .flat_map(|c| c.points.iter().map(|p| p.0))
        .fold(1.0f64, f64::max);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (760, 480)).into_drawing_area();
        root.fill(&WHITE).map_err(perr)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!("training loss (moving average over {window} steps)"),
                ("sans-serif", 18),
            )
            .margin(12)
            .x_label_area_size(32)
            .y_label_area_size(56)
            .build_cartesian_2d(0.0..max_step, (lo * 0.9..hi * 1.1).log_scale())
            .map_err(perr)?;
        chart
            .configure_mesh()
            .x_desc("step")
            .y_desc("loss")
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_label_formatter(&|y| format!("{y:.3}"))
            .draw()
            .map_err(perr)?;
        for c in curves {
            // A run's field and score curves share its colour.
            let colour = Palette99::pick(c.run).to_rgba();
            let style = if c.field {
                colour.stroke_width(2)
            } else {
                colour.mix(0.6).stroke_width(1)
            };
            chart
                .draw_series(LineSeries::new(c.points, style))
                .map_err(perr)?
                .label(c.label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], style));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(perr)?;
        root.present().map_err(perr)?;
    }
    Ok(svg)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::chain;

    #[test]
    fn moving_average_by_hand() {
        let m = moving_average(&[1.0, 2.0, 3.0, 4.0, 5.0], 2);
        assert_eq!(m, vec![1.0, 1.5, 2.5, 3.5, 4.5]);
        assert_eq!(moving_average(&[4.0, 8.0], 1), vec![4.0, 8.0]);
        assert_eq!(moving_average(&[3.0, 6.0, 9.0], 10), vec![3.0, 4.5, 6.0]);
    }

    #[test]
    fn loss_log_columns_are_found_by_name() {
        let text =
            "step,loss,field_loss,score_loss,grad_norm\n1,2.0,1.5,0.5,3\n2,1.0,0.75,0.25,2\n";
        let log = LossLog::parse(text).unwrap();
        assert_eq!(log.step, vec![1.0, 2.0]);
        assert_eq!(log.field_loss, vec![1.5, 0.75]);
        assert_eq!(log.score_loss, vec![0.5, 0.25]);
        assert!(log.has_score());
        let err = LossLog::parse("step,loss\n1,2\n").unwrap_err();
        assert!(chain(&err).contains("field_loss"), "{err:#}");
        let err = LossLog::parse("step,field_loss,score_loss\n1,x,0\n").unwrap_err();
        assert!(chain(&err).contains("row 2"), "{err:#}");
    }

    #[test]
    fn loss_chart_draws_every_run_and_refuses_non_positive_losses() {
        let log =
            LossLog::parse("step,field_loss,score_loss\n1,2.0,0\n2,1.0,0\n3,0.5,0\n").unwrap();
        let svg = loss_svg(&[log.clone(), log.clone()], &["a".into(), "b".into()], 2).unwrap();
        assert!(svg.contains("a field") && svg.contains("b field"));
        assert!(
            !svg.contains("a score"),
            "no score curve without a score head"
        );
        let mut bad = log;
        bad.field_loss[1] = 0.0;
        assert!(loss_svg(&[bad], &["a".into()], 1).is_err());
    }

    #[test]
    fn run_names_drop_the_checkpoint_suffixes() {
        assert_eq!(
            run_name(Path::new("target/x/rpm-fm-deep.ckpt.safetensors.loss.csv")),
            "rpm-fm-deep"
        );
        assert_eq!(run_name(Path::new("other.loss.csv")), "other");
    }

    #[test]
    fn a_plan_file_brings_its_physical_motions_back_to_normalised_units() {
        let normaliser = Normaliser::from_bounds(&[-2.0, 0.0], &[2.0, 4.0], 3.0).unwrap();
        let layout = MotionLayout::new(3, 2).unwrap();
        let normalised: Vec<f32> = (0..layout.width()).map(|i| 0.1 * i as f32 - 0.5).collect();
        let mut physical = normalised.clone();
        normaliser
            .denormalise_motion(&layout, &mut physical)
            .unwrap();
        let doc = serde_json::json!({
            "bench": "rpm", "method": "fm", "len": 3, "dof": 2,
            "start": [0.0, 1.0], "goal": [1.0, 3.0],
            "normaliser": normaliser,
            "motions": [physical.clone()],
            "projected_motions": [physical.clone()],
            "raw_motions": [physical],
            "feasible": [true],
        });
        let plan = PlanFile::parse(&doc.to_string()).unwrap();
        let back = plan.normalised(&plan.motions).unwrap().row_vec(0);
        for (a, b) in back.iter().zip(&normalised) {
            assert!((a - b).abs() < 1e-5, "{a} vs {b}");
        }
        let task = plan.task().unwrap();
        assert_eq!(
            task.start,
            normaliser.normalise_position(&[0.0, 1.0]).unwrap()
        );
        let mut short = doc.clone();
        short["feasible"] = serde_json::json!([]);
        let err = PlanFile::parse(&short.to_string()).unwrap_err();
        assert!(chain(&err).contains("disagree"), "{err:#}");
        let mut old = doc;
        old.as_object_mut().unwrap().remove("normaliser");
        assert!(PlanFile::parse(&old.to_string()).is_err());
    }
}
