//! The planner end to end on a tiny model: a handful of RobotPointMass experts, a few hundred
//! training steps, sampling with the ODE and the SDE, projection, checks, repair, evaluation;
//! and the planner's error cases. Nothing here depends on timing.

use std::sync::OnceLock;

use xflowmp::prelude::*;
use xflowmp_bridge::{Bridge, Method};
use xflowmp_data::PointMassConfig;
use xflowmp_eval::{energy, jerkiness, mmd};
use xflowmp_integrate::{AdaptiveSdeSettings, IntegrateError, SolverConfig, TimeGrid};
use xflowmp_motion::{Channel, ChannelScale, MotionLayout, Normaliser};
use xflowmp_nets::{ArchPreset, MemorySource, Model, TrainConfig, Trainer, UNetConfig};
use xflowmp_world::Env2D;

const LEN: usize = 32;

struct Fixture {
    model: Model,
    normaliser: Normaliser,
    tasks: Vec<Task>,
    experts: Vec<Vec<Vec<f32>>>,
}

/// Four tasks × three experts at L = 32, a tiny XFlowMP model trained 300 steps on them.
fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let mut cfg = PointMassConfig {
            train_tasks: 4,
            test_tasks: 1,
            experts_per_task: 3,
            progress: false,
            ..PointMassConfig::default()
        };
        cfg.planner.len = LEN;
        let data = cfg.generate().expect("experts for the fixture");
        let (mut motions, motion_tasks, normaliser) = data.train_batch();
        let groups = data.train.by_task();
        let layout = motions.layout();
        let scale = ChannelScale::of_batch(&motions).unwrap();
        scale.batch_to_model(&mut motions);
        let arch = UNetConfig::preset(ArchPreset::Tiny, layout, 0);
        let train = TrainConfig {
            batch_size: 8,
            seed: 1,
            progress: false,
            checkpoint_every: 0,
            ..TrainConfig::default()
        };
        let mut trainer = Trainer::new(
            &arch,
            Bridge::preset(Method::XFlowMp),
            layout,
            Some(normaliser.clone()),
            train,
        )
        .unwrap();
        let mut source = MemorySource::new(motions, motion_tasks).unwrap();
        trainer.train_until(&mut source, 300, None).unwrap();
        Fixture {
            model: trainer.ema_model().unwrap(),
            normaliser,
            tasks: groups.iter().map(|g| g.task.clone()).collect(),
            experts: groups
                .iter()
                .map(|g| {
                    (0..g.experts.batch())
                        .map(|i| g.experts.row_vec(i))
                        .collect()
                })
                .collect(),
        }
    })
}

fn planner(settings: SamplerSettings) -> Planner {
    let f = fixture();
    Planner::from_model(f.model.clone(), settings)
        .unwrap()
        .with_environment(Box::new(CheckerEnvironment::new(
            Env2D::default(),
            f.normaliser.clone(),
            "EnvDense2D",
        )))
        .unwrap()
}

fn position(layout: &MotionLayout, m: &[f32], l: usize) -> [f32; 2] {
    [
        m[layout.index(l, Channel::Position, 0)],
        m[layout.index(l, Channel::Position, 1)],
    ]
}

#[test]
fn plans_hit_the_task_stay_in_bounds_and_every_sample_is_reported() {
    let f = fixture();
    let mut p = planner(SamplerSettings::default());
    let layout = p.layout();
    let task = &f.tasks[0];
    let plan = p.plan(task, 12, 7).unwrap();
    assert_eq!(plan.motions.batch(), 12);
    assert_eq!(plan.verdicts.len(), 12, "every sample drawn gets a verdict");
    assert_eq!(plan.raw_verdicts.len(), 12);
    assert_eq!(plan.projected_verdicts.len(), 12);
    assert_eq!(plan.repair_errors.len(), 12);
    for i in 0..12 {
        let m = plan.motions.row_vec(i);
        assert_eq!(position(&layout, &m, 0), [task.start[0], task.start[1]]);
        assert_eq!(position(&layout, &m, LEN - 1), [task.goal[0], task.goal[1]]);
        for l in 0..LEN {
            let q = position(&layout, &m, l);
            assert!(
                q.iter().all(|v| (-1.0..=1.0).contains(v)),
                "sample {i} leaves the workspace at {l}: {q:?}"
            );
        }
        assert!(
            matches!(plan.projection[i], Some(Ok(_))),
            "projection of sample {i}: {:?}",
            plan.projection[i]
        );
        if let Some(e) = &plan.repair_errors[i] {
            assert!(
                !plan.repaired[i],
                "sample {i}: a failed repair replaces nothing"
            );
            assert!(
                !plan.projected_verdicts[i].collision_free,
                "only collisions are repaired"
            );
            assert!(!e.to_string().is_empty());
        }
        if plan.repaired[i] {
            assert!(
                plan.verdicts[i].success(),
                "a repaired sample is only kept when it succeeds"
            );
            assert!(
                !plan.projected_verdicts[i].collision_free,
                "only collisions are repaired"
            );
        } else {
            // Without repair the final motion is the projected one.
            assert_eq!(m, plan.projected.row_vec(i));
            assert_eq!(plan.verdicts[i], plan.projected_verdicts[i]);
        }
        assert!(plan.verdicts[i].goal_error < 1e-6);
    }
    // Metrics are computable on the output.
    let motions: Vec<Vec<f32>> = (0..12).map(|i| plan.motions.row_vec(i)).collect();
    assert!(mmd(&layout, &motions, &f.experts[0]).unwrap().is_finite());
    for m in &motions {
        assert!(jerkiness(&layout, m).unwrap().is_finite());
        assert!(energy(&layout, m).unwrap().is_finite());
    }
    // Physical units: RobotPointMass's normaliser maps [-1, 1] onto itself with T = 5 s.
    let phys = plan.physical(&f.normaliser).unwrap();
    let v_norm = plan.motions.row_vec(0)[layout.index(3, Channel::Velocity, 1)];
    let v_phys = phys[0][layout.index(3, Channel::Velocity, 1)];
    assert!((v_phys - v_norm / f.normaliser.duration as f32).abs() < 1e-5);
}

#[test]
fn the_same_seed_gives_the_same_plan() {
    let f = fixture();
    let mut p = planner(SamplerSettings::default());
    let a = p.plan(&f.tasks[1], 4, 3).unwrap();
    let b = p.plan(&f.tasks[1], 4, 3).unwrap();
    let c = p.plan(&f.tasks[1], 4, 4).unwrap();
    assert_eq!(a.raw.mat(), b.raw.mat(), "integration must be reproducible");
    assert_eq!(
        a.motions.mat(),
        b.motions.mat(),
        "projection and repair must be reproducible"
    );
    assert_ne!(a.raw.mat(), c.raw.mat());
}

#[test]
fn sde_and_adaptive_solvers_run_and_snapshots_are_kept() {
    let f = fixture();
    let sde = SamplerSettings {
        solver: SolverConfig::EulerMaruyama { steps: 20 },
        form: DriftForm::Sde,
        ..SamplerSettings::default()
    };
    let mut p = planner(sde);
    let plan = p.plan_recording(&f.tasks[2], 6, 1, &[0.25, 0.5]).unwrap();
    assert_eq!(plan.snapshots.len(), 2);
    assert_eq!(plan.solver.field_evals, 20);
    // Each SDE drift call runs the field and the score net.
    assert_eq!(plan.score_evals, 20);
    assert_eq!(plan.network_evals(), 40);
    p.settings.solver = SolverConfig::StochasticHeun(AdaptiveSdeSettings::default());
    assert_eq!(p.plan(&f.tasks[2], 3, 1).unwrap().motions.batch(), 3);
    p.settings = SamplerSettings {
        solver: SolverConfig::Tsit45(Default::default()),
        ..SamplerSettings::default()
    };
    let ode = p.plan(&f.tasks[2], 3, 1).unwrap();
    assert!(ode.solver.field_evals > 0);
    // The probability-flow ODE of a bridge with a score net does not call it.
    assert_eq!(ode.score_evals, 0);
    assert_eq!(ode.network_evals(), ode.solver.field_evals);
}

#[test]
fn bad_tasks_and_settings_are_typed_errors() {
    let f = fixture();
    let mut p = planner(SamplerSettings::default());
    let good = f.tasks[0].clone();
    let wrong_dim = Task::new(vec![0.0; 3], vec![0.0; 3]).unwrap();
    assert!(matches!(
        p.plan(&wrong_dim, 2, 0),
        Err(PlanError::InvalidTask(_))
    ));
    let mut nan = good.clone();
    nan.goal[1] = f32::NAN;
    assert!(matches!(p.plan(&nan, 2, 0), Err(PlanError::InvalidTask(_))));
    let classed = Task::with_class(good.start.clone(), good.goal.clone(), Some(2)).unwrap();
    assert!(matches!(
        p.plan(&classed, 2, 0),
        Err(PlanError::InvalidTask(_))
    ));
    // (−0.43378, 0.33346) is the centre of an EnvDense2D circle.
    let in_obstacle = Task::new(vec![-0.43378, 0.33346], good.goal.clone()).unwrap();
    assert!(matches!(
        p.plan(&in_obstacle, 2, 0),
        Err(PlanError::InvalidEndpoint { which: "start", .. })
    ));
    let outside = Task::new(good.start.clone(), vec![1.5, 0.0]).unwrap();
    assert!(matches!(
        p.plan(&outside, 2, 0),
        Err(PlanError::InvalidEndpoint { which: "goal", .. })
    ));
    assert!(matches!(
        p.plan(&good, 0, 0),
        Err(PlanError::Settings(SettingsError::NoSamples))
    ));
    p.settings.form = DriftForm::Sde; // with the default ODE solver
    assert!(matches!(
        p.plan(&good, 2, 0),
        Err(PlanError::Settings(SettingsError::SdeNeedsStochasticSolver))
    ));
    p.settings.form = DriftForm::ProbabilityFlow;
    p.settings.solver = SolverConfig::EulerMaruyama { steps: 4 };
    assert!(matches!(
        p.plan(&good, 2, 0),
        Err(PlanError::Settings(SettingsError::StochasticSolverNeedsSde))
    ));
    p.settings.projection_space = ProjectionSpace::Spline;
    p.settings.solver = SolverConfig::Rk4 { steps: 2 };
    assert!(matches!(
        p.plan(&good, 2, 0),
        Err(PlanError::Settings(
            SettingsError::SplineProjectionOfGridModel
        ))
    ));
    p.settings.projection_space = ProjectionSpace::Grid;
    let three_dof = CheckerEnvironment::new(
        xflowmp_world::ShelfChecker::gen3().unwrap(),
        Normaliser::from_bounds(&[-1.0; 7], &[1.0; 7], 1.0).unwrap(),
        "seven joints",
    );
    let e = planner(SamplerSettings::default())
        .with_environment(Box::new(three_dof))
        .err()
        .expect("a 7-dof world for a 2-dof model");
    assert!(
        matches!(
            e,
            PlanError::Settings(SettingsError::DimensionMismatch {
                environment_dof: 7,
                model_dof: 2,
                ..
            })
        ),
        "{e}"
    );
    p.settings.solver = SolverConfig::Rk4 { steps: 0 };
    assert!(matches!(p.plan(&good, 2, 0), Err(PlanError::Integrate(_))));
    assert!(Planner::load(
        std::path::Path::new("/nonexistent/weights.safetensors"),
        SamplerSettings::default()
    )
    .is_err());
}

#[test]
fn a_model_without_score_cannot_use_the_sde() {
    let f = fixture();
    let mut model = f.model.clone();
    model.score = None;
    let mut p = Planner::from_model(
        model,
        SamplerSettings {
            solver: SolverConfig::EulerMaruyama { steps: 4 },
            form: DriftForm::Sde,
            ..SamplerSettings::default()
        },
    )
    .unwrap();
    assert!(matches!(
        p.plan(&f.tasks[0], 2, 0),
        Err(PlanError::Settings(SettingsError::NoScoreNetwork { .. }))
    ));
}

#[test]
fn without_diffusion_euler_maruyama_is_euler() {
    // A deterministic bridge (FM, g = 0) has no score and needs none: its SDE is the
    // probability-flow ODE, and Euler–Maruyama with zero noise takes Euler's steps exactly.
    let f = fixture();
    let mut model = f.model.clone();
    model.bridge = Bridge::preset(Method::Fm);
    model.score = None;
    let plan_with = |solver: SolverConfig, form: DriftForm| {
        let settings = SamplerSettings {
            solver,
            form,
            ..SamplerSettings::default()
        };
        let mut p = Planner::from_model(model.clone(), settings).unwrap();
        p.plan(&f.tasks[0], 3, 7).unwrap()
    };
    let sde = plan_with(SolverConfig::EulerMaruyama { steps: 4 }, DriftForm::Sde);
    let ode = plan_with(SolverConfig::Euler { steps: 4 }, DriftForm::ProbabilityFlow);
    assert_eq!(sde.solver.field_evals, ode.solver.field_evals);
    assert_eq!((sde.score_evals, ode.score_evals), (0, 0));
    assert_eq!(sde.raw.mat(), ode.raw.mat());
    assert_eq!(sde.motions.mat(), ode.motions.mat());
}

#[test]
fn load_recorded_uses_the_settings_in_the_file() {
    let f = fixture();
    let dir = std::env::temp_dir().join(format!("xflowmp-planner-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let chosen = SamplerSettings {
        solver: SolverConfig::Euler { steps: 3 },
        ..SamplerSettings::default()
    };
    let mut model = f.model.clone();
    let plain = dir.join("plain.safetensors");
    model.save(&plain).unwrap();
    assert_eq!(
        Planner::load_recorded(&plain).unwrap().settings,
        SamplerSettings::default()
    );
    model.info.insert(
        xflowmp::SAMPLER_INFO_KEY.into(),
        serde_json::to_string(&chosen).unwrap(),
    );
    let with = dir.join("with.safetensors");
    model.save(&with).unwrap();
    let mut p = Planner::load_recorded(&with).unwrap();
    assert_eq!(p.settings, chosen);
    assert_eq!(p.plan(&f.tasks[0], 2, 0).unwrap().solver.field_evals, 3);
    model
        .info
        .insert(xflowmp::SAMPLER_INFO_KEY.into(), "{not json".into());
    let bad = dir.join("bad.safetensors");
    model.save(&bad).unwrap();
    assert!(matches!(
        Planner::load_recorded(&bad),
        Err(PlanError::Settings(_))
    ));
}

#[test]
fn the_data_parameterisation_plans_through_the_same_map() {
    // A model whose field predicts x̂1: the planner must apply A x_s + B x̂1, so an untrained
    // net's output of all zeros gives the drift A x_s, which carries x toward 0 (not x itself).
    let f = fixture();
    let mut model = f.model.clone();
    model.bridge = Bridge::preset(Method::Fm)
        .with_field_param(xflowmp_bridge::FieldParam::Data { gap: 0.05 })
        .unwrap();
    model.score = None;
    for p in model.field.params_mut() {
        p.iter_mut().for_each(|v| *v = 0.0);
    }
    let settings = SamplerSettings {
        project: false,
        repair: false,
        ..SamplerSettings::default()
    };
    let mut planner = Planner::from_model(model, settings).unwrap();
    let plan = planner.plan(&f.tasks[0], 3, 0).unwrap();
    // With x̂1 ≡ 0 the ODE is dx/ds = −x/(1 − s') (linear path), so the state shrinks to
    // ≈ 0.05·x0 (the map is frozen at s' = 0.95): every interior value is small.
    let layout = planner.layout();
    let m = plan.raw.row_vec(0);
    let interior = (1..layout.len - 1).map(|l| position(&layout, &m, l)[0].abs());
    let max = interior.fold(0f32, f32::max);
    assert!(max < 0.5, "interior max |q| = {max}");
}

#[test]
fn derivative_tracking_smooths_the_projection_and_old_records_read_as_euclidean() {
    // The same raw samples, projected in the Euclidean metric (β = 0) and tracking the generated
    // q̇, q̈ channels (β = 1): tracking must give smoother motions (lower mean TJ), both on
    // the task, from identical integrations.
    let f = fixture();
    let settings = |beta: f64| SamplerSettings {
        repair: false,
        derivative_tracking: beta,
        ..SamplerSettings::default()
    };
    let mut euclid = planner(settings(0.0));
    let a = euclid.plan(&f.tasks[2], 8, 11).unwrap();
    let mut tracked = planner(settings(1.0));
    let b = tracked.plan(&f.tasks[2], 8, 11).unwrap();
    assert_eq!(a.raw.mat(), b.raw.mat());
    let layout = euclid.layout();
    let mean_tj = |p: &Plan| {
        (0..p.motions.batch())
            .map(|i| jerkiness(&layout, &p.motions.row_vec(i)).unwrap())
            .sum::<f64>()
            / p.motions.batch() as f64
    };
    assert!(
        mean_tj(&b) < mean_tj(&a),
        "tracking TJ {} vs Euclidean {}",
        mean_tj(&b),
        mean_tj(&a)
    );
    for i in 0..8 {
        let m = b.motions.row_vec(i);
        assert_eq!(
            position(&layout, &m, 0),
            [f.tasks[2].start[0], f.tasks[2].start[1]]
        );
        assert_eq!(
            position(&layout, &m, LEN - 1),
            [f.tasks[2].goal[0], f.tasks[2].goal[1]]
        );
    }
    // Settings recorded before β existed carry no such field: they mean the Euclidean form.
    let mut old = serde_json::to_value(SamplerSettings::default()).unwrap();
    old.as_object_mut().unwrap().remove("derivative_tracking");
    let read: SamplerSettings = serde_json::from_value(old).unwrap();
    assert_eq!(read.derivative_tracking, 0.0);
}

#[test]
fn a_power_time_grid_moves_the_steps_and_old_records_read_as_uniform() {
    let f = fixture();
    let euler = |time_grid| SamplerSettings {
        solver: SolverConfig::Euler { steps: 6 },
        time_grid,
        ..SamplerSettings::default()
    };
    let a = planner(euler(TimeGrid::Uniform))
        .plan(&f.tasks[1], 4, 5)
        .unwrap();
    let b = planner(euler(TimeGrid::Power { rho: 3.0 }))
        .plan(&f.tasks[1], 4, 5)
        .unwrap();
    assert_eq!(a.solver.field_evals, 6);
    assert_eq!(b.solver.field_evals, 6);
    assert_ne!(
        a.raw.mat(),
        b.raw.mat(),
        "the field is called at other flow times"
    );
    // An adaptive solver chooses its own steps: a grid there is a typed error, not ignored.
    let mut p = planner(SamplerSettings {
        solver: SolverConfig::Tsit45(Default::default()),
        time_grid: TimeGrid::Power { rho: 2.0 },
        ..SamplerSettings::default()
    });
    assert!(matches!(
        p.plan(&f.tasks[1], 2, 0),
        Err(PlanError::Integrate(
            IntegrateError::GridOfAdaptiveSolver { .. }
        ))
    ));
    let mut old = serde_json::to_value(SamplerSettings::default()).unwrap();
    old.as_object_mut().unwrap().remove("time_grid");
    let read: SamplerSettings = serde_json::from_value(old).unwrap();
    assert_eq!(read.time_grid, TimeGrid::Uniform);
}

#[test]
fn the_prior_scale_scales_the_starting_noise_and_old_records_read_as_one() {
    let f = fixture();
    let scaled = |tau: f64| SamplerSettings {
        prior_scale: tau,
        ..SamplerSettings::default()
    };
    let s0 = SamplerSettings::default().s_range.0;
    let one = planner(scaled(1.0))
        .plan_recording(&f.tasks[3], 4, 7, &[s0])
        .unwrap();
    let half = planner(scaled(0.5))
        .plan_recording(&f.tasks[3], 4, 7, &[s0])
        .unwrap();
    // τ = 1 is the trained prior: the same plan as the default settings, bit for bit.
    let default = planner(SamplerSettings::default())
        .plan(&f.tasks[3], 4, 7)
        .unwrap();
    assert_eq!(one.raw.mat(), default.raw.mat());
    // The state at the first flow time is the prior's draw: τ times the same standard normal.
    let (a, b) = (&one.snapshots[0].state, &half.snapshots[0].state);
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(b) {
        assert!((0.5 * x - y).abs() <= 1e-6 * x.abs().max(1.0), "{x} {y}");
    }
    assert_ne!(one.raw.mat(), half.raw.mat());
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(matches!(
            planner(scaled(bad)).plan(&f.tasks[3], 2, 0),
            Err(PlanError::InvalidSetting {
                name: "prior_scale",
                ..
            })
        ));
    }
    let mut old = serde_json::to_value(SamplerSettings::default()).unwrap();
    old.as_object_mut().unwrap().remove("prior_scale");
    let read: SamplerSettings = serde_json::from_value(old).unwrap();
    assert_eq!(read.prior_scale, 1.0);
}

#[test]
fn flow_pairs_are_the_plans_own_starts_and_integrated_ends() {
    let f = fixture();
    let mut p = planner(SamplerSettings::default());
    let task = &f.tasks[1];
    let (z0, z1) = p.flow_pairs(task, 6, 11).unwrap();
    assert_eq!((z0.batch(), z1.batch()), (6, 6));
    assert_eq!(
        z0.layout(),
        p.layout(),
        "a grid model's states are grid motions"
    );
    // The same seed, the same pairs; the plan of that seed ends where they end. The position
    // channel's model scale is 1 and the plan sets only the endpoints after integration, so
    // the interior positions agree exactly.
    let (again0, again1) = p.flow_pairs(task, 6, 11).unwrap();
    assert!(again0.mat() == z0.mat() && again1.mat() == z1.mat());
    let plan = p.plan(task, 6, 11).unwrap();
    let layout = p.layout();
    for i in 0..6 {
        let (end, raw) = (z1.row_vec(i), plan.raw.row_vec(i));
        for l in 1..LEN - 1 {
            assert_eq!(
                position(&layout, &end, l),
                position(&layout, &raw, l),
                "sample {i}, l {l}"
            );
        }
    }
    // The starts are the prior's draws: τ z with z standard normal.
    let tau = p.settings.prior_scale as f32;
    let draws: Vec<f32> = (0..6).flat_map(|i| z0.row_vec(i)).collect();
    let mean = draws.iter().sum::<f32>() / draws.len() as f32;
    let var = draws.iter().map(|x| (x - mean).powi(2)).sum::<f32>() / draws.len() as f32;
    assert!(
        mean.abs() < 0.05 * tau && (var / (tau * tau) - 1.0).abs() < 0.1,
        "{mean} {var}"
    );
    assert!(matches!(
        p.flow_pairs(task, 0, 0),
        Err(PlanError::Settings(SettingsError::NoSamples))
    ));
}
