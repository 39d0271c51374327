//! Plans one RobotPointMass task from the shipped XFlowMP weights, as `cargo xtask sample`
//! does: `xflowmp_bench::recorded_planner` applies the sampler settings and limits recorded in
//! the weights and the environment of the benchmark they record (EnvDense2D); 25 samples, seed
//! 0, the default task of `sample`. Prints what became of each sample.
//!
//! `cargo run --release -p xflowmp --example plan_one_task [-- weights.safetensors]`

use std::path::PathBuf;

use xflowmp::prelude::*;
use xflowmp_bench::{recorded_planner, RPM_DEFAULT_TASK};
use xflowmp_eval::SampleVerdict;

fn main() -> anyhow::Result<()> {
    let weights = std::env::args().nth(1).map_or_else(
        || {
            PathBuf::from(env!("CARGO_MANIFEST_DIR"))
                .join("../../fixtures/weights/rpm-xflowmp.safetensors")
        },
        PathBuf::from,
    );
    // The recorded sampler (solver, guidance, projection, repair), limits and benchmark.
    let mut planner = recorded_planner(&weights)?;
    let normaliser = planner
        .normaliser()
        .cloned()
        .ok_or_else(|| anyhow::anyhow!("{} records no normaliser", weights.display()))?;
    let (start, goal) = RPM_DEFAULT_TASK;
    let task = Task::new(
        normaliser.normalise_position(&start)?,
        normaliser.normalise_position(&goal)?,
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
