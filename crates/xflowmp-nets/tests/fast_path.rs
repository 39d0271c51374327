//! The tape-free sampling path equals the dfdx forward on the same weights.

use faer::Mat;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use xflowmp_motion::{MotionLayout, Task};
use xflowmp_nets::prelude::*;

fn tasks(rng: &mut ChaCha8Rng, b: usize, d: usize, classes: usize) -> Vec<Task> {
    (0..b)
        .map(|_| {
            let s = (0..d).map(|_| rng.gen_range(-1.0..1.0)).collect();
            let g = (0..d).map(|_| rng.gen_range(-1.0..1.0)).collect();
            let c = (classes > 0).then(|| rng.gen_range(0..classes));
            Task::with_class(s, g, c).unwrap()
        })
        .collect()
}

fn rel_err(a: &Mat<f32>, b: &Mat<f32>) -> f64 {
    let (mut num, mut den) = (0.0f64, 0.0f64);
    for j in 0..a.ncols() {
        for i in 0..a.nrows() {
            let (x, y) = (a[(i, j)] as f64, b[(i, j)] as f64);
            num += (x - y) * (x - y);
            den += y * y;
        }
    }
    (num / den.max(1e-30)).sqrt()
}

#[test]
fn fast_path_equals_tape_forward() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    // 250 and 1000 have odd lengths at the deeper levels (…, 125, 63, 32)
    let cases: [(ArchPreset, usize, &[usize]); 3] = [
        (ArchPreset::Default, 0, &[256, 250]),
        (ArchPreset::Large, 30, &[256, 1000]),
        (ArchPreset::Deep, 0, &[256, 1000]),
    ];
    for (preset, classes, lens) in cases {
        for &len in lens {
            let layout = MotionLayout::new(len, 2).unwrap();
            let cfg = UNetConfig::preset(preset, layout, classes);
            let net = Network::<f32>::new(&cfg, 11).unwrap();
            let mut fast = FastNet::new(&net);
            for b in [1usize, 25] {
                let x = Mat::<f32>::from_fn(b, layout.width(), |_, _| rng.gen_range(-2.0..2.0));
                let s: Vec<f32> = (0..b).map(|_| rng.gen_range(0.0..1.0)).collect();
                let t = tasks(&mut rng, b, 2, classes);
                let want = net.forward_tape(x.as_ref(), &s, &t).unwrap();
                let mut got = Mat::<f32>::zeros(b, layout.width());
                // twice: the second call runs on recycled buffers
                for _ in 0..2 {
                    fast.forward(x.as_ref(), &s, &t, got.as_mut()).unwrap();
                    let e = rel_err(&got, &want);
                    assert!(e <= 1e-4, "{preset:?} L={len} B={b}: relative error {e:e}");
                }
            }
        }
    }
}

#[test]
fn fast_path_rejects_bad_inputs() {
    let layout = MotionLayout::new(16, 2).unwrap();
    let cfg = UNetConfig::preset(ArchPreset::Tiny, layout, 0);
    let net = Network::<f32>::new(&cfg, 1).unwrap();
    let mut fast = FastNet::new(&net);
    let t = vec![Task::new(vec![0.0; 2], vec![0.5; 2]).unwrap()];
    let mut out = Mat::<f32>::zeros(1, layout.width());
    // L = 1 is shorter than the tiny preset's factor 2
    let x = Mat::<f32>::zeros(1, 6);
    let mut out1 = Mat::<f32>::zeros(1, 6);
    assert!(matches!(
        fast.forward(x.as_ref(), &[0.5], &t, out1.as_mut()),
        Err(NetError::Horizon { len: 1, factor: 2 })
    ));
    let x = Mat::<f32>::zeros(1, layout.width());
    assert!(matches!(
        fast.forward(x.as_ref(), &[0.5, 0.1], &t, out.as_mut()),
        Err(NetError::Shape { .. })
    ));
    let bad = vec![Task::new(vec![0.0; 3], vec![0.5; 3]).unwrap()];
    assert!(fast
        .forward(x.as_ref(), &[0.5], &bad, out.as_mut())
        .is_err());
    assert!(net.forward_tape(x.as_ref(), &[f32::NAN], &t).is_err());
    // a class table needs class ids in range
    let cfg = UNetConfig::preset(ArchPreset::Tiny, layout, 3);
    let net = Network::<f32>::new(&cfg, 1).unwrap();
    let mut fast = FastNet::new(&net);
    let no_class = vec![Task::new(vec![0.0; 2], vec![0.5; 2]).unwrap()];
    assert!(matches!(
        fast.forward(x.as_ref(), &[0.5], &no_class, out.as_mut()),
        Err(NetError::Task(_))
    ));
    let big = vec![Task::with_class(vec![0.0; 2], vec![0.5; 2], Some(3)).unwrap()];
    assert!(matches!(
        fast.forward(x.as_ref(), &[0.5], &big, out.as_mut()),
        Err(NetError::ClassId { id: 3, classes: 3 })
    ));
}

#[test]
fn preset_sizes() {
    let layout = MotionLayout::new(256, 2).unwrap();
    let n = |p| {
        Network::<f32>::new(&UNetConfig::preset(p, layout, 0), 0)
            .unwrap()
            .num_params()
    };
    let (tiny, default, large) = (
        n(ArchPreset::Tiny),
        n(ArchPreset::Default),
        n(ArchPreset::Large),
    );
    eprintln!("parameters: tiny {tiny}, default {default}, large {large}");
    assert!(
        (300_000..=420_000).contains(&default),
        "default preset has {default} parameters"
    );
    assert!(tiny < 20_000 && large > 4 * default);
}
