//! `cargo xtask sample`: plans one task with the shipped (or given) weights, writes the plan as
//! JSON and a picture.

use std::path::PathBuf;

use anyhow::{bail, Context};
use serde_json::json;
use xflowmp_bridge::Method;
use xflowmp_motion::Task;

use crate::bench::{parse_point, shipped_weights, Bench, SamplerArgs};
use crate::plot::{draw_plan, plan_title, PlanView};

/// Options of `sample`.
#[derive(Debug, clap::Args)]
pub struct SampleArgs {
    /// Benchmark.
    #[arg(long, value_enum, default_value = "rpm")]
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

/// The first held-out test task of the default RobotPointMass dataset (rounded), across
/// EnvDense2D's middle. (The corner-to-corner task (−0.9, −0.9) → (0.9, 0.9) is harder than the
/// training tasks: no shipped model plans it feasibly yet.)
pub const RPM_DEFAULT_TASK: ([f64; 2], [f64; 2]) = ([0.305, -0.142], [-0.700, 0.131]);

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
            let task = &data.test.tasks[0];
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
    let physical = plan.physical(&normaliser)?;
    let layout = plan.motions.layout();
    // Without an environment there are no verdicts: every sample counts as drawn, not judged.
    let feasible: Vec<bool> = if plan.verdicts.is_empty() {
        vec![false; plan.motions.batch()]
    } else {
        plan.verdicts.iter().map(|v| v.success()).collect()
    };
    let doc = json!({
        "bench": args.bench.key(),
        "method": args.method.key(),
        "weights": weights.display().to_string(),
        "units": "physical (positions as the data set's, time in seconds over T)",
        "duration_s": normaliser.duration,
        "len": layout.len,
        "dof": layout.dof,
        "start": start,
        "goal": goal,
        "shape": args.shape,
        "normaliser": normaliser,
        "seed": args.seed,
        "samples": plan.motions.batch(),
        "successes": plan.successes(),
        "raw_successes": plan.raw_verdicts.iter().filter(|v| v.success()).count(),
        "projected_successes": plan.projected_verdicts.iter().filter(|v| v.success()).count(),
        "guidance": planner.settings.guidance,
        "repaired": plan.repaired.iter().filter(|r| **r).count(),
        "timing": plan.timing,
        "field_evaluations": plan.solver.field_evals,
        "score_evaluations": plan.score_evals,
        "verdicts": plan.verdicts,
        "feasible": feasible,
        "motions": physical,
        "projected_motions": xflowmp::Plan::to_physical(&plan.projected, &normaliser)?,
        "raw_motions": xflowmp::Plan::to_physical(&plan.raw, &normaliser)?,
    });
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
    use xflowmp_kinova::{JointTrajectory, Scene};
    let (best, motion) = best_arm_motion(plan, normaliser)?;
    let scene = Scene::gen3_shelf()?;
    let ros = JointTrajectory::from_motion(&scene.chain().joint_names(), &motion, "base_link")?;
    let path = args.out.with_extension("ros.json");
    write_atomic(&path, ros.to_json()?.as_bytes())?;
    eprintln!("ROS JointTrajectory (sample {best}) → {}", path.display());
    Ok(())
}

/// The first feasible sample of an arm plan (else the first), in physical units.
pub fn best_arm_motion(
    plan: &xflowmp::Plan,
    normaliser: &xflowmp_motion::Normaliser,
) -> anyhow::Result<(usize, xflowmp_kinova::JointMotion)> {
    let best = plan.verdicts.iter().position(|v| v.success()).unwrap_or(0);
    let layout = plan.motions.layout();
    let motion = xflowmp_kinova::JointMotion::from_normalised(
        normaliser,
        &layout,
        &plan.motions.row_vec(best),
    )?;
    Ok((best, motion))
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

/// Writes `bytes` to `path` through a temporary file and a rename
/// ([`xflowmp_data::dataset::write_atomic`]: a temporary name per write, removed when the write
/// fails, so a failure leaves neither it nor a half-replaced output).
pub fn write_atomic(path: &std::path::Path, bytes: &[u8]) -> anyhow::Result<()> {
    xflowmp_data::dataset::write_atomic(path, bytes)
        .with_context(|| format!("writing {}", path.display()))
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
        // `sample`'s planner (load_planner: recorded sampler, benchmark environment and
        // limits) against the README's and `examples/plan_one_task.rs`'s: load_recorded and
        // the EnvDense2D world.
        let weights = shipped_weights(Bench::Rpm, xflowmp_bridge::Method::XFlowMp);
        let mut cli = crate::bench::load_planner(Bench::Rpm, &weights, None).unwrap();
        let library = xflowmp::Planner::load_recorded(&weights).unwrap();
        let normaliser = library.normaliser().cloned().unwrap();
        let world = xflowmp::CheckerEnvironment::new(
            xflowmp_world::Env2D::default(),
            normaliser.clone(),
            "EnvDense2D",
        );
        let mut library = library.with_environment(Box::new(world)).unwrap();
        assert_eq!(library.settings, cli.settings);
        let task = Task::new(
            normaliser.normalise_position(&RPM_DEFAULT_TASK.0).unwrap(),
            normaliser.normalise_position(&RPM_DEFAULT_TASK.1).unwrap(),
        )
        .unwrap();
        let (a, b) = (
            cli.plan(&task, 4, 0).unwrap(),
            library.plan(&task, 4, 0).unwrap(),
        );
        for i in 0..4 {
            assert_eq!(a.motions.row_vec(i), b.motions.row_vec(i), "sample {i}");
        }
        assert_eq!(a.verdicts, b.verdicts);
    }

    #[test]
    fn a_failed_write_leaves_no_temporary_file() {
        let dir = std::env::temp_dir().join(format!("xflowmp-sample-{}", std::process::id()));
        // The target is a folder, so the rename over it fails after the temporary file exists.
        let target = dir.join("plan.json");
        std::fs::create_dir_all(&target).unwrap();
        assert!(write_atomic(&target, b"{}").is_err());
        // Nothing but the target is left in its folder.
        let left: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(left, vec![std::ffi::OsString::from("plan.json")]);
        assert!(target.is_dir());
        std::fs::remove_dir_all(&dir).unwrap();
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
