//! Finite-difference (f64, central differences) checks of every layer's backward pass and of
//! the whole network, through the dfdx tape.

use std::cell::RefCell;
use std::rc::Rc;

use dfdx::prelude::Cpu;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::kernels::conv::ConvGeom;
use crate::tape::{Act, Scratch, TapeBackend};
use crate::unet::{Backend, Conv, Lin, Norm};
use crate::{Activation, NetError};

type Shape3 = (usize, usize, usize);

fn rand_vec(rng: &mut ChaCha8Rng, n: usize, scale: f64) -> Vec<f64> {
    (0..n).map(|_| rng.gen_range(-scale..scale)).collect()
}

/// Checks `d/dθ Σ w·op(inputs; θ)` against central differences for every input and parameter
/// entry (or `max_entries` random entries per tensor).
fn check<F>(
    params: Vec<Vec<f64>>,
    inputs: Vec<(Vec<f64>, Shape3)>,
    op: F,
    max_entries: usize,
    seed: u64,
) where
    F: Fn(&mut TapeBackend<f64>, Vec<Act<f64>>) -> Result<Act<f64>, NetError>,
{
    let dev = Cpu::default();
    let scratch = Rc::new(RefCell::new(Scratch::default()));
    let eval = |params: &[Vec<f64>],
                inputs: &[(Vec<f64>, Shape3)]|
     -> (TapeBackend<f64>, Act<f64>, Vec<Act<f64>>) {
        let mut be = TapeBackend::new(&dev, params, scratch.clone());
        let acts: Vec<Act<f64>> = inputs
            .iter()
            .map(|(v, (b, l, c))| be.input(v.clone(), *b, *l, *c).unwrap())
            .collect();
        let out = op(&mut be, acts.clone()).unwrap();
        (be, out, acts)
    };
    let (be, out, acts) = eval(&params, &inputs);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let w = rand_vec(&mut rng, out.v.len(), 1.0);
    let f = |params: &[Vec<f64>], inputs: &[(Vec<f64>, Shape3)]| -> f64 {
        let (_, o, _) = eval(params, inputs);
        o.v.iter().zip(&w).map(|(a, b)| a * b).sum()
    };
    let (gp, gx) = be.backward_weighted(out, w.clone(), &acts).unwrap();
    let h = 1e-6;
    let cmp = |name: String, analytic: f64, numeric: f64| {
        let tol = 1e-6 * (1.0 + numeric.abs().max(analytic.abs()));
        assert!(
            (analytic - numeric).abs() <= tol,
            "{name}: analytic {analytic:.9e} vs finite difference {numeric:.9e}"
        );
    };
    let pick = |n: usize, rng: &mut ChaCha8Rng| -> Vec<usize> {
        if n <= max_entries {
            (0..n).collect()
        } else {
            (0..max_entries).map(|_| rng.gen_range(0..n)).collect()
        }
    };
    for (pi, p) in params.iter().enumerate() {
        for k in pick(p.len(), &mut rng) {
            let mut pp = params.clone();
            pp[pi][k] = p[k] + h;
            let fp = f(&pp, &inputs);
            pp[pi][k] = p[k] - h;
            let fm = f(&pp, &inputs);
            cmp(format!("param {pi}[{k}]"), gp[pi][k], (fp - fm) / (2.0 * h));
        }
    }
    for (ii, (x, _)) in inputs.iter().enumerate() {
        for k in pick(x.len(), &mut rng) {
            let mut xx = inputs.clone();
            xx[ii].0[k] = x[k] + h;
            let fp = f(&params, &xx);
            xx[ii].0[k] = x[k] - h;
            let fm = f(&params, &xx);
            cmp(format!("input {ii}[{k}]"), gx[ii][k], (fp - fm) / (2.0 * h));
        }
    }
}

fn conv_case(cin: usize, cout: usize, k: usize, stride: usize, b: usize, l: usize, seed: u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let g = ConvGeom {
        cin,
        cout,
        k,
        stride,
        pad: (k - 1) / 2,
    };
    let params = vec![
        rand_vec(&mut rng, k * cin * cout, 0.5),
        rand_vec(&mut rng, cout, 0.5),
    ];
    let x = rand_vec(&mut rng, b * l * cin, 1.0);
    let cv = Conv { w: 0, b: 1, g };
    check(
        params,
        vec![(x, (b, l, cin))],
        move |be, a| be.conv(a[0].clone(), &cv),
        usize::MAX,
        seed,
    );
}

#[test]
fn conv_kernel5_gradients() {
    conv_case(3, 4, 5, 1, 2, 7, 1);
}

#[test]
fn conv_strided_gradients() {
    conv_case(3, 2, 3, 2, 2, 8, 2);
}

#[test]
fn conv_pointwise_gradients() {
    conv_case(5, 3, 1, 1, 3, 4, 3);
}

fn norm_case(film: bool, act: Activation, seed: u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (b, l, c, groups) = (2, 5, 6, 3);
    let params = vec![rand_vec(&mut rng, c, 1.5), rand_vec(&mut rng, c, 0.5)];
    let mut inputs = vec![(rand_vec(&mut rng, b * l * c, 2.0), (b, l, c))];
    if film {
        inputs.push((rand_vec(&mut rng, b * 2 * c, 0.7), (b, 1, 2 * c)));
    }
    let n = Norm {
        gamma: 0,
        beta: 1,
        c,
    };
    check(
        params,
        inputs,
        move |be, a| be.norm(a[0].clone(), &n, a.get(1).cloned(), groups, act),
        usize::MAX,
        seed,
    );
}

#[test]
fn group_norm_silu_gradients() {
    norm_case(false, Activation::Silu, 4);
}

#[test]
fn group_norm_film_mish_gradients() {
    norm_case(true, Activation::Mish, 5);
}

#[test]
fn group_norm_film_silu_gradients() {
    norm_case(true, Activation::Silu, 6);
}

#[test]
fn linear_gradients() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let (i, o, b) = (4, 3, 5);
    let params = vec![rand_vec(&mut rng, i * o, 1.0), rand_vec(&mut rng, o, 1.0)];
    let ln = Lin { w: 0, b: 1, i, o };
    check(
        params,
        vec![(rand_vec(&mut rng, b * i, 1.0), (b, 1, i))],
        move |be, a| be.linear(a[0].clone(), &ln),
        usize::MAX,
        7,
    );
}

#[test]
fn elementwise_gradients() {
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let s = (2, 4, 3);
    let x = rand_vec(&mut rng, 24, 3.0);
    let y = rand_vec(&mut rng, 24, 3.0);
    for a in [Activation::Silu, Activation::Mish] {
        check(
            vec![],
            vec![(x.clone(), s)],
            move |be, v| be.act(v[0].clone(), a),
            usize::MAX,
            8,
        );
    }
    check(
        vec![],
        vec![(x.clone(), s), (y.clone(), s)],
        |be, v| be.add(v[0].clone(), v[1].clone()),
        usize::MAX,
        9,
    );
    let z = rand_vec(&mut rng, 16, 1.0);
    check(
        vec![],
        vec![(x.clone(), s), (z, (2, 4, 2))],
        |be, v| be.concat(v[0].clone(), v[1].clone()),
        usize::MAX,
        10,
    );
    check(
        vec![],
        vec![(x.clone(), s)],
        |be, v| be.upsample(v[0].clone(), 2 * s.1),
        usize::MAX,
        11,
    );
    // to an odd length: the last input sample is repeated once only
    check(
        vec![],
        vec![(x.clone(), s)],
        |be, v| be.upsample(v[0].clone(), 2 * s.1 - 1),
        usize::MAX,
        12,
    );
    // an act used twice by one op and by two ops: gradients must add up
    check(
        vec![],
        vec![(x, s)],
        |be, v| {
            let a = be.act(v[0].clone(), Activation::Silu)?;
            let b = be.add(a.clone(), a.clone())?;
            be.add(b, v[0].clone())
        },
        usize::MAX,
        12,
    );
}

#[test]
fn gather_gradients() {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let table = rand_vec(&mut rng, 4 * 3, 1.0);
    check(
        vec![table],
        vec![],
        |be, _| be.gather(0, 3, &[2, 0, 2]),
        usize::MAX,
        13,
    );
}

#[test]
fn loss_gradients() {
    let mut rng = ChaCha8Rng::seed_from_u64(14);
    let (b, n) = (3, 4);
    let u = rand_vec(&mut rng, b * n, 1.0);
    let eps = rand_vec(&mut rng, b * n, 1.0);
    let sigma = vec![0.3, 0.0, 1.2];
    let inputs = vec![
        (rand_vec(&mut rng, b * n, 1.0), (b, 1, n)),
        (rand_vec(&mut rng, b * n, 1.0), (b, 1, n)),
    ];
    check(
        vec![],
        inputs,
        move |be, a| {
            Ok(be
                .loss(
                    Some((a[0].clone(), u.clone())),
                    Some((a[1].clone(), sigma.clone(), eps.clone())),
                )?
                .0)
        },
        usize::MAX,
        14,
    );
}

/// The guide term on top of a field loss: `loss + w · mean‖x − t‖²` with `t` held fixed, so
/// its finite differences are those of the op with a constant target.
#[test]
fn pull_gradients() {
    let mut rng = ChaCha8Rng::seed_from_u64(16);
    let (b, n) = (2, 5);
    let u = rand_vec(&mut rng, b * n, 1.0);
    let t = rand_vec(&mut rng, b * n, 1.0);
    let inputs = vec![
        (rand_vec(&mut rng, b * n, 1.0), (b, 1, n)),
        (rand_vec(&mut rng, b * n, 1.0), (b, 1, n)),
    ];
    check(
        vec![],
        inputs,
        move |be, a| {
            let (loss, _, _) = be.loss(Some((a[0].clone(), u.clone())), None)?;
            Ok(be.pull(loss, a[1].clone(), t.clone(), 0.7)?.0)
        },
        usize::MAX,
        16,
    );
}

#[test]
fn pull_value_by_hand() {
    let dev = Cpu::default();
    let mut be = TapeBackend::<f64>::new(&dev, &[], Rc::new(RefCell::new(Scratch::default())));
    let v = be.input(vec![1.0, 2.0], 1, 1, 2).unwrap();
    let x = be.input(vec![0.5, -1.0, 3.0, 0.0], 2, 1, 2).unwrap();
    // field: ((1 − 0)² + (2 − 2)²)/2 = 0.5; pull: 2 · ((0.5 − 1.5)² + 0 + (3 − 1)² + 0)/4 = 2.5
    let (loss, fm, _) = be.loss(Some((v, vec![0.0, 2.0])), None).unwrap();
    let (sum, term) = be.pull(loss, x, vec![1.5, -1.0, 1.0, 0.0], 2.0).unwrap();
    assert!(
        (fm - 0.5).abs() < 1e-12 && (term - 2.5).abs() < 1e-12,
        "{fm} {term}"
    );
    assert!((sum.v[0] - 3.0).abs() < 1e-12, "{}", sum.v[0]);
    // A target of the wrong length is a shape error, not a panic.
    let (loss, _, _) = {
        let v = be.input(vec![1.0], 1, 1, 1).unwrap();
        be.loss(Some((v, vec![0.0])), None).unwrap()
    };
    let y = be.input(vec![1.0, 2.0], 1, 1, 2).unwrap();
    assert!(matches!(
        be.pull(loss, y, vec![0.0], 1.0),
        Err(NetError::Shape { .. })
    ));
}

#[test]
fn channel_map_gradients() {
    // Two rows of L = 2, d = 2 (C = 6), each with its own non-symmetric 3 × 3 map.
    let maps = vec![
        [[1.5, -0.3, 0.2], [0.0, 2.0, 0.0], [0.0, 0.0, -0.7]],
        [[0.1, 0.4, -1.2], [0.0, 0.9, 0.0], [0.5, 0.0, 3.0]],
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(15);
    let inputs = vec![(rand_vec(&mut rng, 2 * 2 * 6, 1.0), (2, 2, 6))];
    check(
        vec![],
        inputs,
        move |be, a| be.map_channels(a[0].clone(), &maps),
        usize::MAX,
        15,
    );
}

#[test]
fn channel_map_value_by_hand() {
    let dev = Cpu::default();
    let mut be = TapeBackend::<f64>::new(&dev, &[], Rc::new(RefCell::new(Scratch::default())));
    // One row, L = 1, d = 1: channels (q, q̇, q̈) = (1, 2, 3).
    let x = be.input(vec![1.0, 2.0, 3.0], 1, 1, 3).unwrap();
    let m = [[1.0, 1.0, 1.0], [0.0, 2.0, 0.0], [0.0, 0.0, 3.0]];
    let y = be.map_channels(x, &[m]).unwrap();
    assert_eq!(y.v.as_slice(), &[6.0, 4.0, 9.0]);
}

#[test]
fn loss_value_by_hand() {
    let dev = Cpu::default();
    let mut be = TapeBackend::<f64>::new(&dev, &[], Rc::new(RefCell::new(Scratch::default())));
    let v = be.input(vec![1.0, 2.0, 0.0, 0.0], 2, 1, 2).unwrap();
    let s = be.input(vec![1.0, 1.0, 2.0, 0.0], 2, 1, 2).unwrap();
    // ‖v−u‖² mean: ((1−0)² + (2−1)² + 0 + (0−2)²)/4 = 6/4
    // (σ ŝ + ε)² mean with σ = (0.5, 2), ε = (1, −1, 0, 3): (1.5² + (−0.5)² + 4² + 3²)/4 = 27.5/4
    let (_, fm, sm) = be
        .loss(
            Some((v, vec![0.0, 1.0, 0.0, 2.0])),
            Some((s, vec![0.5, 2.0], vec![1.0, -1.0, 0.0, 3.0])),
        )
        .unwrap();
    assert!(
        (fm - 1.5).abs() < 1e-12 && (sm - 27.5 / 4.0).abs() < 1e-12,
        "{fm} {sm}"
    );
}

#[test]
fn whole_network_gradients() {
    use crate::unet::UNet;
    use crate::{ArchPreset, UNetConfig};
    use xflowmp_motion::{MotionLayout, Task};
    let layout = MotionLayout::new(8, 2).unwrap();
    let mut cfg = UNetConfig::preset(ArchPreset::Tiny, layout, 3);
    cfg.blocks_per_level = 2; // exercises identity residuals too
    let unet = UNet::new(&cfg).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(15);
    let params: Vec<Vec<f64>> = unet.init_params(&mut rng);
    let tasks = vec![
        Task::with_class(vec![0.1, -0.2], vec![0.5, 0.4], Some(2)).unwrap(),
        Task::with_class(vec![-0.3, 0.2], vec![0.0, -0.9], Some(0)).unwrap(),
    ];
    let s = [0.3f32, 0.8];
    let (temb, tin, ids) = unet.conditioning::<f64>(&s, &tasks).unwrap();
    let x = rand_vec(&mut rng, 2 * 8 * 6, 1.0);
    check(
        params,
        vec![(x, (2, 8, 6))],
        move |be, a| unet.forward(be, a[0].clone(), temb.clone(), tin.clone(), ids.as_deref()),
        6,
        15,
    );
}

#[test]
fn deep_network_gradients() {
    // Four levels (the deep preset's shape at a test's size): the skip stack of several
    // halvings and doublings, where the tiny preset has only one.
    use crate::unet::UNet;
    use crate::{ArchPreset, UNetConfig};
    use xflowmp_motion::{MotionLayout, Task};
    let layout = MotionLayout::new(16, 2).unwrap();
    let mut cfg = UNetConfig::preset(ArchPreset::Tiny, layout, 0);
    cfg.mults = vec![1, 2, 2, 2];
    let unet = UNet::new(&cfg).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(16);
    let params: Vec<Vec<f64>> = unet.init_params(&mut rng);
    let tasks = vec![Task::new(vec![0.1, -0.2], vec![0.5, 0.4]).unwrap()];
    let s = [0.6f32];
    let (temb, tin, ids) = unet.conditioning::<f64>(&s, &tasks).unwrap();
    let x = rand_vec(&mut rng, 16 * 6, 1.0);
    check(
        params,
        vec![(x, (1, 16, 6))],
        move |be, a| unet.forward(be, a[0].clone(), temb.clone(), tin.clone(), ids.as_deref()),
        6,
        16,
    );
}
