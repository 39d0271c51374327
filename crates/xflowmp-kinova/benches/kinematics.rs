//! Criterion benches of the Gen3 kinematics: FK of all frames, the Jacobian, IK of reachable
//! poses, and the scene clearance.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use xflowmp_kinova::prelude::*;

fn random_configurations(c: &Chain, count: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..count)
        .map(|_| {
            c.ranges()
                .iter()
                .map(|r| rng.gen_range(r.lower.max(-3.1)..r.upper.min(3.1)))
                .collect()
        })
        .collect()
}

fn kinematics(cr: &mut Criterion) {
    let c = Chain::gen3().unwrap();
    let qs = random_configurations(&c, 64, 1);
    let mut poses = Vec::new();
    let mut k = 0;
    cr.bench_function("gen3 fk all 9 frames", |b| {
        b.iter(|| {
            k = (k + 1) % qs.len();
            c.forward_kinematics_into(black_box(&qs[k]), &mut poses)
                .unwrap();
            black_box(&poses);
        })
    });
    cr.bench_function("gen3 jacobian 6x7", |b| {
        b.iter(|| {
            k = (k + 1) % qs.len();
            black_box(c.jacobian(black_box(&qs[k])).unwrap());
        })
    });
    // IK of FK(random q) from the home configuration: reachable poses.
    let targets: Vec<_> = random_configurations(&c, 64, 2)
        .iter()
        .map(|q| c.end_pose(q).unwrap())
        .collect();
    let config = IkConfig::default();
    cr.bench_function("gen3 ik reachable pose", |b| {
        b.iter(|| {
            k = (k + 1) % targets.len();
            black_box(
                c.inverse_kinematics(&targets[k], &GEN3_HOME, &config)
                    .unwrap(),
            );
        })
    });
    let scene = Scene::gen3_shelf().unwrap();
    cr.bench_function("shelf scene clearance", |b| {
        b.iter(|| {
            k = (k + 1) % qs.len();
            black_box(scene.clearance(black_box(&qs[k])));
        })
    });
    cr.bench_function("shelf scene is_collision_free", |b| {
        b.iter(|| {
            k = (k + 1) % qs.len();
            black_box(scene.is_collision_free(black_box(&qs[k])));
        })
    });
    cr.bench_function("shelf scene contacts within 0.05 m", |b| {
        b.iter(|| {
            k = (k + 1) % qs.len();
            black_box(scene.checker().contacts(black_box(&qs[k]), 0.05).unwrap());
        })
    });
}

criterion_group!(benches, kinematics);
criterion_main!(benches);
