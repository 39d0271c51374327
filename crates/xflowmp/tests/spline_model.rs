//! A spline-space model end to end: experts encoded as spline states, a tiny model trained on
//! them, saved and loaded with its space, and planned with (guided) sampling. The planner's
//! motions are grid motions whose derivative channels are the exact derivatives of their
//! positions, because they are decoded splines.

use xflowmp::prelude::*;
use xflowmp_bridge::{Bridge, Method};
use xflowmp_data::PointMassConfig;
use xflowmp_motion::{
    Channel, ChannelScale, MotionLayout, MotionSpace, Normaliser, SplineCodec, SplineSpace,
};
use xflowmp_nets::{ArchPreset, MemorySource, Model, TrainConfig, Trainer, UNetConfig};
use xflowmp_world::Env2D;

const LEN: usize = 32;
const K: usize = 8;

fn space() -> SplineSpace {
    SplineSpace::new(K, 3, LEN).unwrap()
}

/// Three tasks × three experts at L = 32, encoded on K = 8 points; a tiny XFlowMP model
/// trained 60 steps on the states.
fn trained() -> (Model, Normaliser, Vec<Task>) {
    let mut cfg = PointMassConfig {
        train_tasks: 3,
        test_tasks: 1,
        experts_per_task: 3,
        progress: false,
        ..PointMassConfig::default()
    };
    cfg.planner.len = LEN;
    let data = cfg.generate().expect("experts");
    let (grid, motion_tasks, normaliser) = data.train_batch();
    let codec = SplineCodec::new(space(), grid.layout()).unwrap();
    let mut states = codec.encode_batch(&grid, &motion_tasks).unwrap();
    let state_layout = states.layout();
    assert_eq!(state_layout, MotionLayout::new(K, 2).unwrap());
    let scale = ChannelScale::of_batch(&states).unwrap();
    scale.batch_to_model(&mut states);
    let arch = UNetConfig::preset(ArchPreset::Tiny, state_layout, 0);
    let train = TrainConfig {
        batch_size: 6,
        seed: 3,
        progress: false,
        checkpoint_every: 0,
        ..TrainConfig::default()
    };
    let mut trainer = Trainer::new(
        &arch,
        Bridge::preset(Method::XFlowMp),
        state_layout,
        Some(normaliser.clone()),
        train,
    )
    .unwrap()
    .with_channel_scale(scale)
    .with_space(MotionSpace::Spline(space()), grid.layout())
    .unwrap();
    let mut source = MemorySource::new(states, motion_tasks).unwrap();
    trainer.train_until(&mut source, 60, None).unwrap();
    let tasks = data
        .train
        .by_task()
        .iter()
        .map(|g| g.task.clone())
        .collect();
    (trainer.ema_model().unwrap(), normaliser, tasks)
}

/// Guided sampling's settings in these tests (short horizon: σ 4, 3 rounds).
fn guidance() -> Guidance {
    Guidance {
        start: 0.5,
        strength: 1.0,
        clearance: 0.03,
        smoothing: 4.0,
        iterations: 3,
        stride: 1,
    }
}

#[test]
fn a_spline_model_plans_grid_motions_that_are_decoded_splines() {
    let (model, normaliser, tasks) = trained();
    assert_eq!(model.layout, MotionLayout::new(LEN, 2).unwrap());
    assert_eq!(model.state_layout().unwrap().len, K);

    // The space survives the file.
    let path = std::env::temp_dir().join(format!(
        "xflowmp-spline-model-{}.safetensors",
        std::process::id()
    ));
    model.save(&path).unwrap();
    let loaded = Model::load(&path);
    std::fs::remove_file(&path).unwrap();
    let loaded = loaded.unwrap();
    assert_eq!(loaded.space, MotionSpace::Spline(space()));
    assert_eq!(loaded.layout, model.layout);

    let settings = SamplerSettings {
        guidance: Some(guidance()),
        ..SamplerSettings::default()
    };
    let mut planner = Planner::from_model(loaded, settings)
        .unwrap()
        .with_environment(Box::new(CheckerEnvironment::new(
            Env2D::default(),
            normaliser,
            "EnvDense2D",
        )))
        .unwrap();
    assert_eq!(planner.state_layout().len, K);
    let task = &tasks[0];
    let plan = planner.plan(task, 4, 7).unwrap();
    let layout = planner.layout();
    let codec = SplineCodec::new(space(), layout).unwrap();
    assert_eq!(plan.raw.layout(), layout);
    assert_eq!(plan.raw_verdicts.len(), 4);
    for i in 0..4 {
        let m = plan.raw.row_vec(i);
        for j in 0..2 {
            assert_eq!(m[layout.index(0, Channel::Position, j)], task.start[j]);
            assert_eq!(m[layout.index(LEN - 1, Channel::Position, j)], task.goal[j]);
        }
        // A decoded spline: encoding and decoding it again changes nothing (so q̇ and q̈ are
        // B1 c and B2 c of the same c as q).
        let mut again = vec![0.0; layout.width()];
        codec
            .decode(
                &codec.encode(&m, &task.start, &task.goal).unwrap(),
                &mut again,
            )
            .unwrap();
        for (a, b) in again.iter().zip(&m) {
            assert!((a - b).abs() < 1e-3 * (1.0 + b.abs()), "{a} vs {b}");
        }
    }
    // The same seed plans the same motions.
    let again = planner.plan(task, 4, 7).unwrap();
    assert_eq!(again.raw.mat(), plan.raw.mat());
}

#[test]
fn a_space_that_does_not_fit_the_trainer_is_refused() {
    let state = MotionLayout::new(K, 2).unwrap();
    let arch = UNetConfig::preset(ArchPreset::Tiny, state, 0);
    let trainer = Trainer::new(
        &arch,
        Bridge::preset(Method::Fm),
        state,
        None,
        TrainConfig {
            progress: false,
            ..TrainConfig::default()
        },
    )
    .unwrap();
    // K = 8 states do not stand for a spline of 12 control points.
    let other = SplineSpace::new(12, 3, LEN).unwrap();
    assert!(trainer
        .with_space(
            MotionSpace::Spline(other),
            MotionLayout::new(LEN, 2).unwrap()
        )
        .is_err());
}

/// `GuidedDrift` gives training the drift change guided sampling makes: the shifted drift
/// points at the end point moved by the guidance push, which keeps clearer of the obstacles;
/// in a world without obstacles, and before the guidance's start, nothing is pushed.
#[test]
fn the_guided_drift_moves_the_end_point_clear_of_the_obstacles() {
    use xflowmp_bridge::DATA_PARAM_GAP;
    use xflowmp_motion::diff::fill_derivatives;
    use xflowmp_nets::DriftGuide;

    let (model, normaliser, tasks) = trained();
    let guidance = guidance();
    let settings = SamplerSettings {
        guidance: Some(guidance),
        ..SamplerSettings::default()
    };
    let dense = |env: Env2D| -> Box<dyn Environment> {
        Box::new(CheckerEnvironment::new(
            env,
            normaliser.clone(),
            "EnvDense2D",
        ))
    };
    let guide = xflowmp::GuidedDrift::new(&model, &settings, dense(Env2D::default())).unwrap();
    assert!(!guide.active_at(0.49) && guide.active_at(0.5));
    // Without guidance settings there is nothing to distil.
    assert!(xflowmp::GuidedDrift::new(
        &model,
        &SamplerSettings::default(),
        dense(Env2D::default())
    )
    .is_err());

    let (layout, state_layout) = (model.layout, model.state_layout().unwrap());
    let codec = SplineCodec::new(space(), layout).unwrap();
    let task = &tasks[0];
    // The end point: the straight line from start to goal, as a model-space state.
    let mut line = vec![0.0f32; layout.width()];
    for l in 0..LEN {
        let u = l as f32 / (LEN - 1) as f32;
        for j in 0..2 {
            line[layout.index(l, Channel::Position, j)] =
                task.start[j] + u * (task.goal[j] - task.start[j]);
        }
    }
    fill_derivatives(&layout, &mut line).unwrap();
    let mut x1 = codec.encode(&line, &task.start, &task.goal).unwrap();
    model.channel_scale.to_model(&state_layout, &mut x1);
    // A state at s = 0.8 and the drift that points at that end point.
    let s = 0.8;
    let x_s: Vec<f32> = (0..x1.len())
        .map(|i| ((i * 7919 % 101) as f32 / 101.0 - 0.5) * 0.4)
        .collect();
    let map = model.bridge.path.prediction_map(s, DATA_PARAM_GAP);
    let mut v = vec![0.0f32; x1.len()];
    map.apply(&state_layout, &x_s, &x1, &mut v);

    let cost_of = |state: &[f32]| {
        let mut y = state.to_vec();
        model.channel_scale.from_model(&state_layout, &mut y);
        let mut grid = vec![0.0f32; layout.width()];
        codec.decode(&y, &mut grid).unwrap();
        dense(Env2D::default())
            .clearance_cost(&layout, &grid, guidance.clearance, None)
            .unwrap()
    };
    let before = cost_of(&x1);
    assert!(
        before > 0.0,
        "the straight line keeps clear: pick another task"
    );

    let mut shift = vec![0.0f32; v.len()];
    assert!(guide.drift_shift(s, &x_s, &v, task, &mut shift).unwrap());
    let guided: Vec<f32> = v.iter().zip(&shift).map(|(a, b)| a + b).collect();
    let mut moved = vec![0.0f32; v.len()];
    map.endpoint(&state_layout, &x_s, &guided, &mut moved)
        .unwrap();
    let after = cost_of(&moved);
    assert!(after < 0.5 * before, "cost {before} → {after}");
    // The task's ends stay where they are.
    for j in 0..2 {
        let first = state_layout.index(0, Channel::Position, j);
        let last = state_layout.index(K - 1, Channel::Position, j);
        assert!((moved[first] - x1[first]).abs() < 1e-4);
        assert!((moved[last] - x1[last]).abs() < 1e-4);
    }

    // No obstacles: no push, and the shift stays zero.
    let empty = Env2D {
        obstacles: Vec::new(),
        ..Env2D::default()
    };
    let free = xflowmp::GuidedDrift::new(&model, &settings, dense(empty)).unwrap();
    let mut none = vec![0.0f32; v.len()];
    assert!(!free.drift_shift(s, &x_s, &v, task, &mut none).unwrap());
    assert!(none.iter().all(|&d| d == 0.0));
    // A drift of another length is a typed error.
    assert!(guide
        .drift_shift(s, &x_s, &v[1..], task, &mut shift[1..])
        .is_err());
}
