//! Plans one RobotPointMass task from the shipped XFlowMP weights, as `cargo xtask sample`
//! does: the sampler settings and limits recorded in the weights, the EnvDense2D world, 25
//! samples, seed 0, the default task of `sample`. Prints what became of each sample.
//!
//! `cargo run --release -p xflowmp --example plan_one_task [-- weights.safetensors]`

use std::path::PathBuf;

use xflowmp::prelude::*;
use xflowmp_eval::SampleVerdict;
use xflowmp_world::Env2D;

/// `cargo xtask sample`'s default RobotPointMass task (physical units).
const START: [f64; 2] = [0.305, -0.142];
const GOAL: [f64; 2] = [-0.700, 0.131];

fn main() -> anyhow::Result<()> {
    let weights = std::env::args().nth(1).map_or_else(
        || {
            PathBuf::from(env!("CARGO_MANIFEST_DIR"))
                .join("../../fixtures/weights/rpm-xflowmp.safetensors")
        },
        PathBuf::from,
    );
    // The recorded sampler (solver, guidance, projection, repair) and limits.
    let planner = Planner::load_recorded(&weights)?;
    let normaliser = planner
        .normaliser()
        .cloned()
        .ok_or_else(|| anyhow::anyhow!("{} records no normaliser", weights.display()))?;
    let world = CheckerEnvironment::new(Env2D::default(), normaliser.clone(), "EnvDense2D");
    let mut planner = planner.with_environment(Box::new(world))?;
    let task = Task::new(
        normaliser.normalise_position(&START)?,
        normaliser.normalise_position(&GOAL)?,
    )?;
    let plan = planner.plan(&task, 25, 0)?;
    let feasible = |verdicts: &[SampleVerdict]| verdicts.iter().filter(|v| v.success()).count();
    println!(
        "{} of 25 samples feasible ({} as integrated, {} projected, {} repaired) in {:.3} s \
         (integration {:.3} s, projection {:.3} s, checks and repair {:.3} s)",
        plan.successes(),
        feasible(&plan.raw_verdicts),
        feasible(&plan.projected_verdicts),
        plan.repaired.iter().filter(|r| **r).count(),
        plan.timing.total_s,
        plan.timing.integrate_s,
        plan.timing.project_s,
        plan.timing.repair_s
    );
    // The first sample's positions in physical units, every 32nd waypoint.
    let physical = plan.physical(&normaliser)?;
    let layout = plan.motions.layout();
    let first: Vec<String> = (0..layout.len)
        .step_by(32)
        .map(|l| {
            let q = |j| physical[0][layout.index(l, xflowmp_motion::Channel::Position, j)];
            format!("({:.3}, {:.3})", q(0), q(1))
        })
        .collect();
    println!("sample 0: {}", first.join(" "));
    Ok(())
}
