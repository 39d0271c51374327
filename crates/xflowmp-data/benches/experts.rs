//! Expert generation rate at L = 256 on EnvDense2D: tasks planned in parallel (rayon, all
//! threads), 10 experts each; criterion reports experts per second as its throughput.
//! `cargo bench -p xflowmp-data --bench experts`

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use xflowmp_data::pointmass::sample_task;
use xflowmp_data::prelude::*;
use xflowmp_world::prelude::*;

fn experts(c: &mut Criterion) {
    let env = EnvKind::Dense.build();
    let cfg = ExpertConfig::default();
    let (tasks, per_task) = (8usize, 10usize);
    let ends: Vec<_> = (0..tasks as u64)
        .map(|k| sample_task(&env, 1.0, 0.02, &mut ChaCha8Rng::seed_from_u64(k)).unwrap())
        .collect();
    let mut g = c.benchmark_group("experts");
    g.sample_size(10);
    g.throughput(Throughput::Elements((tasks * per_task) as u64));
    g.bench_function(
        format!(
            "{tasks} tasks x {per_task} experts, L=256, {} threads",
            rayon::current_num_threads()
        ),
        |b| {
            b.iter(|| {
                let n: usize = ends
                    .par_iter()
                    .enumerate()
                    .map(|(k, (s, goal))| {
                        plan_experts(&env, s, goal, per_task, k as u64, &cfg)
                            .unwrap()
                            .len()
                    })
                    .sum();
                assert_eq!(n, tasks * per_task);
            })
        },
    );
    g.finish();
}

criterion_group!(benches, experts);
criterion_main!(benches);
