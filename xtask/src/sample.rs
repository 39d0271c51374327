//! `cargo xtask sample`: plans one task with the shipped (or given) weights, writes the plan as
//! JSON and a picture.

use std::path::PathBuf;

use anyhow::{bail, Context};
use xflowmp_bridge::Method;
use xflowmp_motion::Task;

use xflowmp_bench::plots::{
    arm_trajectory, draw_plan, plan_document, plan_feasible, plan_title, PlanOrigin, PlanView,
};
use xflowmp_bench::{shipped_weights, write_atomic, Bench, RPM_DEFAULT_TASK};

use crate::args::{bench_parser, parse_point, SamplerArgs};

/// Options of `sample`.
#[derive(Debug, clap::Args)]
pub struct SampleArgs {
    /// Benchmark.
    #[arg(long, value_parser = bench_parser(), default_value = "rpm")]
    pub bench: Bench,
    /// Method whose shipped weights to use.
    #[arg(long, default_value = "xflowmp")]
    pub method: Method,
    /// Weights file (default: fixtures/weights/<bench>-<method>.safetensors).
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// Start position in physical units, "x,y" (default: a fixed free task of the benchmark);
    /// a leading minus needs no `=` (`--start -0.5,0.2`).
    #[arg(long, allow_hyphen_values = true)]
    pub start: Option<String>,
    /// Goal position in physical units.
    #[arg(long, allow_hyphen_values = true)]
    pub goal: Option<String>,
    /// LASA shape id (0..30).
    #[arg(long)]
    pub shape: Option<usize>,
    /// Number of samples.
    #[arg(long, default_value_t = 25)]
    pub n: usize,
    /// Noise seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Plan file (JSON).
    #[arg(long, default_value = "plan.json")]
    pub out: PathBuf,
    /// Picture (SVG): 2-D samples over the environment (RobotPointMass's obstacles, LASA's
    /// bounds), or the arm over the shelf; `cargo xtask plot plan` redraws it from the plan file.
    #[arg(long, default_value = "plan.svg")]
    pub plot: PathBuf,
    #[command(flatten)]
    pub sampler: SamplerArgs,
}

pub fn run(args: SampleArgs) -> anyhow::Result<()> {
    if args.out == args.plot {
        bail!(
            "--out and --plot are both {}: the picture would overwrite the plan",
            args.out.display()
        );
    }
    let weights = args
        .weights
        .clone()
        .unwrap_or_else(|| shipped_weights(args.bench, args.method));
    let planner = args.sampler.planner(args.bench, &weights)?;
    let s_range = planner.settings.s_range;
    let mut planner = planner.with_progress(integration_reporter(s_range));
    let normaliser = planner
        .normaliser()
        .cloned()
        .context("the weights file records no normaliser")?;
    let (start, goal) = match (&args.start, &args.goal) {
        (Some(s), Some(g)) => (parse_point(s)?, parse_point(g)?),
        (None, None) if args.bench == Bench::Rpm => {
            (RPM_DEFAULT_TASK.0.to_vec(), RPM_DEFAULT_TASK.1.to_vec())
        }
        (None, None) if args.bench == Bench::Kinova => {
            // The first held-out test task (home-like start, a block on the shelf).
            let data = args.bench.dataset(false)?;
            let task = data.test.tasks.first().context("no test tasks")?;
            (
                normaliser.denormalise_position(&task.start)?,
                normaliser.denormalise_position(&task.goal)?,
            )
        }
        (None, None) => bail!("give --start and --goal for {}", args.bench.key()),
        _ => bail!("give both --start and --goal, or neither"),
    };
    let task = Task::with_class(
        normaliser.normalise_position(&start)?,
        normaliser.normalise_position(&goal)?,
        args.shape,
    )?;
    let plan = planner.plan(&task, args.n, args.seed)?;
    let feasible = plan_feasible(&plan);
    let origin = PlanOrigin {
        bench: args.bench,
        method: args.method,
        weights: &weights,
        start: &start,
        goal: &goal,
        shape: args.shape,
        seed: args.seed,
    };
    let doc = plan_document(&origin, &plan, &normaliser, planner.settings.guidance)?;
    // The picture first: a plan file is replaced only when everything it describes was drawn.
    let shown = draw_plan(
        &PlanView {
            bench: args.bench,
            title: plan_title(args.method.key(), args.bench, plan.successes(), args.n),
            normaliser: &normaliser,
            task: &task,
            raw: &plan.raw,
            projected: &plan.projected,
            motions: &plan.motions,
            feasible: &feasible,
        },
        &args.plot,
    )?;
    write_atomic(&args.out, serde_json::to_string_pretty(&doc)?.as_bytes())?;
    match shown {
        Some(best) => eprintln!("picture (sample {best}) → {}", args.plot.display()),
        None => eprintln!("picture → {}", args.plot.display()),
    }
    if args.bench == Bench::Kinova {
        write_ros_trajectory(&args, &plan, &normaliser)?;
    }
    eprintln!(
        "{} of {} samples feasible ({} as integrated, {} projected, {} repaired) in {:.3} s; plan → {}",
        plan.successes(),
        args.n,
        plan.raw_verdicts.iter().filter(|v| v.success()).count(),
        plan.projected_verdicts.iter().filter(|v| v.success()).count(),
        plan.repaired.iter().filter(|r| **r).count(),
        plan.timing.total_s,
        args.out.display()
    );
    Ok(())
}

/// The arm's ROS `JointTrajectory` (`<out>.ros.json`): the first feasible sample, else the
/// first, as in the picture.
fn write_ros_trajectory(
    args: &SampleArgs,
    plan: &xflowmp::Plan,
    normaliser: &xflowmp_motion::Normaliser,
) -> anyhow::Result<()> {
    let (best, ros) = arm_trajectory(plan, normaliser)?;
    let path = args.out.with_extension("ros.json");
    write_atomic(&path, ros.to_json()?.as_bytes())?;
    eprintln!("ROS JointTrajectory (sample {best}) → {}", path.display());
    Ok(())
}

/// A progress observer that reports an integration running longer than two seconds on
/// stderr, at most once a second: the flow time reached, the field evaluations and an estimate
/// of the time left from the flow time still to go.
fn integration_reporter(s_range: (f64, f64)) -> Box<xflowmp::ProgressFn> {
    let start = std::time::Instant::now();
    let mut last = 0.0f64;
    Box::new(move |s: f64, evaluations: usize| {
        let elapsed = start.elapsed().as_secs_f64();
        if elapsed < 2.0 || elapsed - last < 1.0 {
            return;
        }
        last = elapsed;
        let (s0, s1) = s_range;
        let done = ((s - s0) / (s1 - s0)).clamp(1e-9, 1.0);
        eprintln!(
            "integrating: flow time s = {s:.3} of {s1}, {evaluations} field evaluations, \
             {elapsed:.1} s, about {:.0} s to go",
            elapsed * (1.0 - done) / done
        );
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        sample: SampleArgs,
    }

    #[test]
    fn the_library_planner_of_the_readme_plans_what_sample_plans() {
        // `sample`'s planner (its default options: the recorded sampler, the benchmark's
        // environment and limits) against the README's and `examples/plan_one_task.rs`'s:
        // `xflowmp_bench::recorded_planner` of the weights file alone.
        let cli = Cli::try_parse_from(["sample"]).unwrap().sample;
        let weights = shipped_weights(cli.bench, cli.method);
        let mut sample = cli.sampler.planner(cli.bench, &weights).unwrap();
        let mut library = xflowmp_bench::recorded_planner(&weights).unwrap();
        assert_eq!(library.settings, sample.settings);
        let normaliser = library.normaliser().cloned().unwrap();
        let task = Task::new(
            normaliser.normalise_position(&RPM_DEFAULT_TASK.0).unwrap(),
            normaliser.normalise_position(&RPM_DEFAULT_TASK.1).unwrap(),
        )
        .unwrap();
        let (a, b) = (
            sample.plan(&task, 4, cli.seed).unwrap(),
            library.plan(&task, 4, cli.seed).unwrap(),
        );
        for i in 0..4 {
            assert_eq!(a.motions.row_vec(i), b.motions.row_vec(i), "sample {i}");
        }
        assert_eq!(a.verdicts, b.verdicts);
    }

    #[test]
    fn the_plan_and_its_picture_must_be_two_files_and_coordinates_may_be_negative() {
        let cli = Cli::try_parse_from(["sample", "--out", "x.json", "--plot", "x.json"]).unwrap();
        let err = run(cli.sample).unwrap_err().to_string();
        assert!(err.contains("would overwrite"), "{err}");
        let cli =
            Cli::try_parse_from(["sample", "--start", "-0.5,0.2", "--goal", "-0.7,0.131"]).unwrap();
        assert_eq!(cli.sample.start.as_deref(), Some("-0.5,0.2"));
        assert_eq!(cli.sample.goal.as_deref(), Some("-0.7,0.131"));
    }
}
