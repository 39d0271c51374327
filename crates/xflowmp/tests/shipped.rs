//! The shipped RobotPointMass XFlowMP weights load as a self-describing file and plan: every sample
//! drawn is reported and hits the task exactly. (Their samples are not feasible yet: see
//! docs/results.md; a feasibility assertion belongs here once the model is trained long enough.)

use std::path::Path;

use xflowmp::prelude::*;
use xflowmp_data::Env2D;
use xflowmp_motion::Channel;

#[test]
fn shipped_rpm_weights_load_and_plan() {
    let weights = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fixtures/weights/rpm-xflowmp.safetensors");
    let planner = Planner::load(&weights, SamplerSettings::default())
        .unwrap_or_else(|e| panic!("{}: {e}", weights.display()));
    assert_eq!(
        planner.bridge(),
        &xflowmp_bridge::Bridge::preset(xflowmp_bridge::Method::XFlowMp)
    );
    let normaliser = planner
        .normaliser()
        .cloned()
        .expect("the file records its normaliser");
    let mut planner = planner
        .with_environment(Box::new(CheckerEnvironment::new(
            Env2D::default(),
            normaliser.clone(),
            "EnvDense2D",
        )))
        .unwrap();
    let layout = planner.layout();
    assert_eq!((layout.len, layout.dof), (256, 2));
    let task = Task::new(
        normaliser.normalise_position(&[-0.9, -0.9]).unwrap(),
        normaliser.normalise_position(&[0.9, 0.9]).unwrap(),
    )
    .unwrap();
    let plan = planner.plan(&task, 25, 0).unwrap();
    assert_eq!(plan.verdicts.len(), 25);
    for i in 0..25 {
        let m = plan.motions.row_vec(i);
        for j in 0..2 {
            assert_eq!(m[layout.index(0, Channel::Position, j)], task.start[j]);
            assert_eq!(m[layout.index(255, Channel::Position, j)], task.goal[j]);
        }
        assert!(m.iter().all(|v| v.is_finite()));
    }
}
