//! Speed of the sampling path, the dfdx forward and a training step (default preset, L = 256),
//! and the f32 matmul peak that bounds them.
//!
//! `cargo bench -p xflowmp-nets --bench nets` (threads: rayon's default = all cores).

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use faer::Mat;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use xflowmp_bridge::{Bridge, Method};
use xflowmp_motion::{MotionBatch, MotionLayout, Task};
use xflowmp_nets::kernels::matmul::{matmul, View};
use xflowmp_nets::kernels::Par;
use xflowmp_nets::prelude::*;
use xflowmp_nets::unet::UNet;

fn inputs(layout: MotionLayout, b: usize, seed: u64) -> (Mat<f32>, Vec<f32>, Vec<Task>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let x = Mat::<f32>::from_fn(b, layout.width(), |_, _| rng.gen_range(-1.0..1.0));
    let s = (0..b).map(|_| rng.gen_range(0.0..1.0)).collect();
    let t = (0..b)
        .map(|_| {
            Task::new(
                vec![rng.gen_range(-1.0..1.0); 2],
                vec![rng.gen_range(-1.0..1.0); 2],
            )
            .unwrap()
        })
        .collect();
    (x, s, t)
}

fn bench(c: &mut Criterion) {
    eprintln!("rayon threads: {}", rayon::current_num_threads());
    let mut g = c.benchmark_group("nets");
    g.sample_size(10);
    g.measurement_time(std::time::Duration::from_secs(4));

    // matmul peak, f32 1024³
    let n = 1024;
    let a = vec![1.0f32; n * n];
    let bm = vec![0.5f32; n * n];
    let mut cm = vec![0.0f32; n * n];
    for (name, par) in [
        ("gemm_1024_1thread", Par::Seq),
        ("gemm_1024_pool", Par::Rayon),
    ] {
        g.bench_function(name, |bch| {
            bch.iter(|| {
                matmul(
                    n,
                    n,
                    n,
                    &mut cm,
                    n,
                    false,
                    View::rm(&a, n),
                    View::rm(&bm, n),
                    par,
                )
            })
        });
    }

    for len in [256usize, 1000] {
        let layout = MotionLayout::new(len, 2).unwrap();
        let cfg = UNetConfig::preset(ArchPreset::Default, layout, 0);
        let net = Network::<f32>::new(&cfg, 0).unwrap();
        let unet = UNet::new(&cfg).unwrap();
        eprintln!(
            "default preset L={len}: {} MAC per motion",
            unet.macs(1, len)
        );
        let mut fast = FastNet::new(&net);
        let batches: &[usize] = if len == 256 { &[1, 25] } else { &[1] };
        for &b in batches {
            let (x, s, t) = inputs(layout, b, 1);
            let mut out = Mat::<f32>::zeros(b, layout.width());
            g.bench_function(format!("fast_forward_L{len}_B{b}"), |bch| {
                bch.iter(|| fast.forward(x.as_ref(), &s, &t, out.as_mut()).unwrap())
            });
            if len == 256 {
                g.bench_function(format!("dfdx_forward_L{len}_B{b}"), |bch| {
                    bch.iter(|| net.forward_tape(x.as_ref(), &s, &t).unwrap())
                });
            }
        }
    }

    // one training step, batch 32, L = 256
    let layout = MotionLayout::new(256, 2).unwrap();
    let cfg = UNetConfig::preset(ArchPreset::Default, layout, 0);
    let (x, _, t) = inputs(layout, 64, 2);
    let data = MotionBatch::from_mat(layout, x).unwrap();
    for method in [Method::Fm, Method::XFlowMp] {
        let tc = TrainConfig {
            batch_size: 32,
            progress: false,
            checkpoint_every: 0,
            ..TrainConfig::default()
        };
        let mut tr = Trainer::new(&cfg, Bridge::preset(method), layout, None, tc).unwrap();
        let mut src = MemorySource::new(data.clone(), t.clone()).unwrap();
        g.bench_function(format!("train_step_{method:?}_B32_L256"), |bch| {
            bch.iter_batched(
                || (),
                |_| tr.step(&mut src).unwrap(),
                BatchSize::PerIteration,
            )
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
