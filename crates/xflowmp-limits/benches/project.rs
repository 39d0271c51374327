//! Projection cost per motion and for a batch of 25, and one smoothing (SQP) solve (design §7 targets: L = 256, d = 2 < 10 ms;
//! d = 7 < 30 ms; L = 1000, d = 2 < 60 ms).
//!
//! The motions are noisy curves in normalised units (a straight line plus a slow wiggle plus
//! white noise of 0.02), the kind a partly converged generator emits: many rows are active.
//! Their velocity and acceleration channels hold the wiggle's exact derivatives plus 2 % noise,
//! the targets of the state-tracking rows (`_tracking`: β = 1 with channel scales 1.5 and 25,
//! RobotPointMass's).

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use xflowmp_limits::prelude::*;
use xflowmp_motion::{Channel, MotionBatch, MotionLayout, Task};

fn motion(lay: MotionLayout, rng: &mut ChaCha8Rng) -> (Vec<f32>, Task) {
    let d = lay.dof;
    let start: Vec<f32> = (0..d).map(|_| rng.gen_range(-0.8..0.8)).collect();
    let goal: Vec<f32> = (0..d).map(|_| rng.gen_range(-0.8..0.8)).collect();
    let mut m = vec![0.0f32; lay.width()];
    let w = 3.0 * std::f32::consts::TAU;
    for j in 0..d {
        let phase = rng.gen_range(0.0..std::f32::consts::TAU);
        for l in 0..lay.len {
            let u = l as f32 / (lay.len - 1) as f32;
            let q = start[j]
                + (goal[j] - start[j]) * u
                + 0.1 * (w * u + phase).sin()
                + rng.gen_range(-0.02..0.02);
            let v = (goal[j] - start[j]) + 0.1 * w * (w * u + phase).cos();
            let a = -0.1 * w * w * (w * u + phase).sin();
            m[lay.index(l, Channel::Position, j)] = q;
            m[lay.index(l, Channel::Velocity, j)] = v * (1.0 + rng.gen_range(-0.02..0.02));
            m[lay.index(l, Channel::Acceleration, j)] = a * (1.0 + rng.gen_range(-0.02..0.02));
        }
    }
    (m, Task::new(start, goal).unwrap())
}

fn projector(lay: MotionLayout) -> Projector {
    // Per-joint limits: v_max 4…5.2, a_max 50…68 (normalised units).
    let d = lay.dof;
    let v: Vec<f64> = (0..d).map(|j| 4.0 + 0.2 * j as f64).collect();
    let a: Vec<f64> = (0..d).map(|j| 50.0 + 3.0 * j as f64).collect();
    let limits = Limits::new(vec![-1.0; d], vec![1.0; d], v, a).unwrap();
    Projector::new(lay, limits).unwrap()
}

fn bench(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut g = c.benchmark_group("project");
    g.sample_size(20);
    for (len, dof) in [(256, 2), (256, 7), (1000, 2)] {
        let lay = MotionLayout::new(len, dof).unwrap();
        let p = projector(lay);
        let (m, t) = motion(lay, &mut rng);
        g.bench_function(format!("L{len}_d{dof}"), |b| {
            b.iter(|| p.project(black_box(&m), &t).unwrap())
        });
        let tracked = p
            .clone()
            .with_tracking(StateTracking::from_channel_scales(1.0, 1.5, 25.0))
            .unwrap();
        g.bench_function(format!("L{len}_d{dof}_tracking"), |b| {
            b.iter(|| tracked.project(black_box(&m), &t).unwrap())
        });
    }
    let lay = MotionLayout::new(256, 2).unwrap();
    let p = projector(lay);
    let (rows, tasks): (Vec<_>, Vec<_>) = (0..25).map(|_| motion(lay, &mut rng)).unzip();
    let batch = MotionBatch::from_rows(lay, &rows).unwrap();
    g.bench_function("batch25_L256_d2", |b| {
        b.iter(|| p.project_batch(black_box(&batch), &tasks).unwrap())
    });
    g.finish();

    // One SQP step of the expert smoother: L = 256, d = 2, limits and 40 half-spaces.
    let len = 256;
    let dt = 1.0 / (len as f64 - 1.0);
    let q_ref: Vec<f64> = (0..len)
        .flat_map(|l| {
            let u = l as f64 * dt;
            [-0.8 + 1.6 * u, 0.05 * (9.0 * u).sin()]
        })
        .collect();
    let halfspaces = (108..148)
        .map(|l| HalfSpace {
            sample: l,
            normal: vec![0.0, 1.0],
            offset: 0.2,
        })
        .collect();
    let problem = SmoothingProblem {
        len,
        dof: 2,
        dt,
        q_ref,
        weight: 1e-3,
        endpoints: Endpoints {
            start: vec![-0.8, 0.0],
            goal: vec![0.8, 0.0],
        },
        limits: Some(Limits::uniform(2, -1.0, 1.0, 4.0, 60.0).unwrap()),
        halfspaces,
        smoothness: Smoothness::Absolute,
        forward_velocity: false,
    };
    let mut g = c.benchmark_group("smoothing");
    g.sample_size(20);
    g.bench_function("L256_d2_40halfspaces", |b| {
        b.iter(|| black_box(&problem).solve().unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
