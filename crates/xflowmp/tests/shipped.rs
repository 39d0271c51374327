//! The shipped RobotPointMass weights load as self-describing files with their recorded limits
//! and sampler settings, and plan: every sample drawn is reported, hits the task exactly, and the
//! fixed task of `cargo xtask sample` gets at least one feasible motion (collision free, inside
//! the workspace, on the goal) after projection and repair.

use std::path::{Path, PathBuf};

use xflowmp::prelude::*;
use xflowmp_bridge::{MeanPath, Method};
use xflowmp_motion::Channel;
use xflowmp_world::Env2D;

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

/// The guidance the RobotPointMass tests use: from `s = 0.5`, all of the push, 0.03 m clear,
/// smoothed over σ = 12 samples, six rounds.
fn guidance() -> Guidance {
    Guidance {
        start: 0.5,
        strength: 1.0,
        clearance: 0.03,
        smoothing: 12.0,
        iterations: 6,
        stride: 1,
    }
}

fn default_task(planner: &Planner) -> Task {
    let n = planner.normaliser().cloned().unwrap();
    Task::new(
        n.normalise_position(&TASK.0).unwrap(),
        n.normalise_position(&TASK.1).unwrap(),
    )
    .unwrap()
}

/// Mean clearance cost (c = 0.03) of a batch's motions in EnvDense2D.
fn mean_cost(planner: &Planner, batch: &xflowmp_motion::MotionBatch) -> f64 {
    let env = planner.environment().unwrap();
    let layout = planner.layout();
    (0..batch.batch())
        .map(|i| {
            env.clearance_cost(&layout, &batch.row_vec(i), 0.03, None)
                .unwrap()
        })
        .sum::<f64>()
        / batch.batch() as f64
}

#[test]
fn guidance_moves_the_samples_out_of_the_obstacles() {
    let mut planner = planner(Method::XFlowMp);
    planner.settings.guidance = None;
    let task = default_task(&planner);
    let unguided = planner.plan(&task, 12, 3).unwrap();
    planner.settings.guidance = Some(guidance());
    let guided = planner.plan(&task, 12, 3).unwrap();
    // Measured: the projected motions' mean cost falls about five-fold.
    let (before, after) = (
        mean_cost(&planner, &unguided.projected),
        mean_cost(&planner, &guided.projected),
    );
    assert!(after < 0.5 * before, "cost {before} → {after}");
    // The guided samples still hit the task, and the final motions are all feasible.
    assert_eq!(guided.successes(), 12);
    // Strength 0 is no guidance, bit for bit.
    planner.settings.guidance = Some(Guidance {
        strength: 0.0,
        ..guidance()
    });
    let off = planner.plan(&task, 12, 3).unwrap();
    assert_eq!(off.raw.mat(), unguided.raw.mat());
}

#[test]
fn guidance_in_a_world_without_obstacles_is_a_no_op() {
    let path = weights(Method::Fm);
    let planner = Planner::load_recorded(&path).unwrap();
    let normaliser = planner.normaliser().cloned().unwrap();
    let empty = Env2D {
        obstacles: Vec::new(),
        ..Env2D::default()
    };
    let mut planner = planner
        .with_environment(Box::new(CheckerEnvironment::new(
            empty, normaliser, "empty",
        )))
        .unwrap();
    let task = default_task(&planner);
    planner.settings.guidance = None;
    let unguided = planner.plan(&task, 4, 1).unwrap();
    planner.settings.guidance = Some(guidance());
    let guided = planner.plan(&task, 4, 1).unwrap();
    assert_eq!(guided.raw.mat(), unguided.raw.mat());
    assert_eq!(guided.motions.mat(), unguided.motions.mat());
}

#[test]
fn bad_guidance_is_refused_before_integrating_naming_the_setting() {
    let mut planner = planner(Method::Fm);
    let task = default_task(&planner);
    // Every setting's range is the unit tests' (`guidance.rs`); here the planner refuses one
    // before integrating anything.
    planner.settings.guidance = Some(Guidance {
        start: 1.0,
        ..guidance()
    });
    match planner.plan(&task, 2, 0) {
        Err(PlanError::InvalidSetting { name, .. }) => assert_eq!(name, "guidance.start"),
        other => panic!("{:?}", other.map(|p| p.successes())),
    }
    // The same check when a weights file records the settings.
    let mut model = xflowmp_nets::Model::load(&weights(Method::Fm)).unwrap();
    let bad = SamplerSettings {
        guidance: Some(Guidance {
            strength: -1.0,
            ..guidance()
        }),
        ..SamplerSettings::default()
    };
    model.info.insert(
        xflowmp::SAMPLER_INFO_KEY.into(),
        serde_json::to_string(&bad).unwrap(),
    );
    assert!(matches!(
        Planner::from_model_recorded(model),
        Err(PlanError::InvalidSetting {
            name: "guidance.strength",
            ..
        })
    ));
    // Settings recorded before guidance existed read as unguided.
    let old = serde_json::to_value(SamplerSettings::default()).unwrap();
    assert!(old.get("guidance").is_none());
    let read: SamplerSettings = serde_json::from_value(old).unwrap();
    assert_eq!(read.guidance, None);
}

#[test]
fn the_projection_in_coefficient_space_keeps_motions_splines_and_needs_a_spline_model() {
    // The RobotPointMass XFlowMP file is a spline model.
    let mut spline = planner(Method::XFlowMp);
    let task = default_task(&spline);
    spline.settings.repair = false;
    let on_grid = spline.plan(&task, 4, 3).unwrap();
    spline.settings.projection_space = ProjectionSpace::Spline;
    let in_coefficients = spline.plan(&task, 4, 3).unwrap();
    assert_eq!(in_coefficients.raw.row_vec(0), on_grid.raw.row_vec(0));
    for (a, b) in in_coefficients.projection.iter().zip(&on_grid.projection) {
        let (a, b) = (a.as_ref().unwrap().as_ref(), b.as_ref().unwrap().as_ref());
        let (a, b) = (a.unwrap(), b.unwrap());
        assert_eq!(a.after.max(), 0.0);
        // The grid QP's optimum is over a superset of the spline motions.
        assert!(
            a.distance >= b.distance - 1e-6,
            "{} < {}",
            a.distance,
            b.distance
        );
    }
    // The shipped LASA models are grid models.
    let lasa =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/weights/lasa-fm.safetensors");
    let mut grid_model = Planner::load_recorded(&lasa).unwrap();
    grid_model.settings.projection_space = ProjectionSpace::Spline;
    let lasa_task = Task::with_class(vec![0.0, 0.0], vec![0.1, 0.1], Some(0)).unwrap();
    let err = grid_model.plan(&lasa_task, 2, 0).unwrap_err();
    assert!(err.to_string().contains("spline model"), "{err}");
}

#[test]
fn a_progress_observer_sees_every_field_evaluation_and_changes_nothing() {
    let mut plain = planner(Method::Fm);
    plain.settings.repair = false;
    let task = default_task(&plain);
    let reference = plain.plan(&task, 3, 5).unwrap();
    let seen = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let log = seen.clone();
    let mut observed = planner(Method::Fm).with_progress(Box::new(move |s, n| {
        log.lock().unwrap().push((s, n));
    }));
    observed.settings.repair = false;
    let plan = observed.plan(&task, 3, 5).unwrap();
    assert_eq!(plan.raw.row_vec(2), reference.raw.row_vec(2));
    let seen = seen.lock().unwrap();
    assert_eq!(seen.len(), plan.solver.field_evals);
    assert!(seen.iter().enumerate().all(|(i, &(_, n))| n == i + 1));
    assert!(
        seen.windows(2).all(|w| w[0].0 <= w[1].0),
        "flow time never goes back"
    );
}
