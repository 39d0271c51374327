//! Minibatch OT cost at training size: 128 × 128 motions of width L·3d = 1536 (L = 256, d = 2).
//! Run: `cargo bench -p xflowmp-bridge --bench coupling`.

use criterion::{criterion_group, criterion_main, Criterion};
use faer::Mat;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use xflowmp_bridge::coupling::{exact_assignment, sinkhorn, squared_distances, SinkhornSettings};
use xflowmp_bridge::Coupling;

fn bench(c: &mut Criterion) {
    let (b, w) = (128, 1536);
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let x0 = Mat::<f32>::from_fn(b, w, |_, _| rng.sample(StandardNormal));
    let x1 = Mat::<f32>::from_fn(b, w, |_, _| rng.gen_range(-1.0..1.0));
    let cost = squared_distances(&x0, &x1).unwrap();
    c.bench_function("squared_distances 128x128x1536", |bch| {
        bch.iter(|| squared_distances(&x0, &x1).unwrap())
    });
    c.bench_function("exact_assignment 128x128", |bch| {
        bch.iter(|| exact_assignment(&cost).unwrap())
    });
    c.bench_function(
        "exact OT coupling (cost + assignment) 128x128x1536",
        |bch| bch.iter(|| Coupling::ExactOt.pair(&x0, &x1, &mut rng).unwrap()),
    );
    let plan = sinkhorn(&cost, 2.0, SinkhornSettings::default()).unwrap();
    eprintln!(
        "sinkhorn reg = 2 (σ = 1): {} iterations, marginal error {:.2e}",
        plan.iterations, plan.marginal_error
    );
    c.bench_function(
        "sinkhorn coupling reg=2 (cost + plan + draw) 128x128x1536",
        |bch| {
            bch.iter(|| {
                Coupling::Sinkhorn { reg: 2.0 }
                    .pair(&x0, &x1, &mut rng)
                    .unwrap()
            })
        },
    );
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = bench
}
criterion_main!(benches);
