//! The shipped RobotPointMass weights load as self-describing files with their recorded limits
//! and sampler settings, and plan: every sample drawn is reported, hits the task exactly, and the
//! fixed task of `cargo xtask sample` gets at least one feasible motion (collision free, inside
//! the workspace, on the goal) after projection and repair.

use std::path::{Path, PathBuf};

use xflowmp::prelude::*;
use xflowmp_bridge::{MeanPath, Method};
use xflowmp_data::Env2D;
use xflowmp_motion::Channel;

/// The task `cargo xtask sample --bench rpm` plans by default (physical units): the first
/// held-out test task, rounded.
const TASK: ([f64; 2], [f64; 2]) = ([0.305, -0.142], [-0.700, 0.131]);

fn weights(method: Method) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fixtures/weights")
        .join(format!("rpm-{}.safetensors", method.key()))
}

fn planner(method: Method) -> Planner {
    let path = weights(method);
    let planner =
        Planner::load_recorded(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let normaliser = planner
        .normaliser()
        .cloned()
        .expect("the file records its normaliser");
    planner
        .with_environment(Box::new(CheckerEnvironment::new(
            Env2D::default(),
            normaliser,
            "EnvDense2D",
        )))
        .unwrap()
}

#[test]
fn shipped_xflowmp_weights_plan_the_default_task_feasibly() {
    let mut planner = planner(Method::XFlowMp);
    let bridge = *planner.bridge();
    assert!(bridge.has_score());
    assert_eq!(bridge.path, MeanPath::Motion { order: 1 });
    let normaliser = planner.normaliser().cloned().unwrap();
    let layout = planner.layout();
    assert_eq!((layout.len, layout.dof), (256, 2));
    let task = Task::new(
        normaliser.normalise_position(&TASK.0).unwrap(),
        normaliser.normalise_position(&TASK.1).unwrap(),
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
    assert!(
        plan.successes() >= 1,
        "no feasible sample of 25 for the default task"
    );
}

#[test]
fn every_shipped_rpm_model_loads_with_its_records() {
    for method in Method::ALL {
        let path = weights(method);
        let model =
            xflowmp_nets::Model::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert!(
            model.info.contains_key("xflowmp.training"),
            "{method}: no training record"
        );
        assert!(
            model.info.contains_key(xflowmp::LIMITS_INFO_KEY),
            "{method}: no demonstration limits"
        );
        assert_eq!(model.score.is_some(), method == Method::XFlowMp);
    }
}
