//! Minibatch construction: shapes, pairing, seeds, and that the coupling does its job.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use xflowmp_bridge::coupling::{assignment_cost, squared_distances};
use xflowmp_bridge::prelude::*;
use xflowmp_bridge::S_CLAMP;
use xflowmp_motion::{MotionBatch, MotionLayout};

fn data(b: usize) -> MotionBatch {
    let lay = MotionLayout::new(8, 2).unwrap();
    let rows: Vec<Vec<f32>> = (0..b)
        .map(|i| {
            (0..lay.width())
                .map(|k| ((i * 7 + k * 3) % 11) as f32 / 5.0 - 1.0)
                .collect()
        })
        .collect();
    MotionBatch::from_rows(lay, &rows).unwrap()
}

#[test]
fn shapes_ranges_and_reproducibility() {
    let x1 = data(16);
    for m in Method::ALL {
        let b = Bridge::preset(m);
        let t = b
            .training_batch(&x1, &mut ChaCha8Rng::seed_from_u64(3))
            .unwrap();
        assert_eq!(t.x_s.nrows(), 16);
        assert_eq!(t.drift.ncols(), x1.layout().width());
        assert_eq!(t.data_index.len(), 16);
        assert!(t.data_index.iter().all(|&j| j < 16));
        assert!(t
            .s
            .iter()
            .all(|&s| (S_CLAMP as f32..=1.0 - S_CLAMP as f32).contains(&s)));
        for (sig, lam) in t.sigma.iter().zip(&t.lambda) {
            let expect = if b.has_score() { sig * sig } else { 0.0 };
            assert!((lam - expect).abs() <= 1e-6 * expect.max(1e-6));
        }
        let again = b
            .training_batch(&x1, &mut ChaCha8Rng::seed_from_u64(3))
            .unwrap();
        assert_eq!(t.x_s, again.x_s, "{m}: same seed must give the same batch");
        assert_eq!(t.data_index, again.data_index);
    }
}

#[test]
fn independent_and_exact_couplings_use_each_data_row_once() {
    let x1 = data(12);
    for m in [Method::Fm, Method::Si, Method::OtCfm] {
        let t = Bridge::preset(m)
            .training_batch(&x1, &mut ChaCha8Rng::seed_from_u64(5))
            .unwrap();
        let mut idx = t.data_index.clone();
        idx.sort_unstable();
        assert_eq!(idx, (0..12).collect::<Vec<_>>(), "{m}");
    }
}

#[test]
fn ot_pairs_are_cheaper_than_independent_pairs() {
    // The batch draws x0 first from the RNG, so the same seed reproduces it here.
    let x1 = data(32);
    let w = x1.layout().width();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let x0 = faer::Mat::<f32>::from_fn(32, w, |_, _| rng.sample(StandardNormal));
    let cost = squared_distances(&x0, x1.mat()).unwrap();
    let t = Bridge::preset(Method::OtCfm)
        .training_batch(&x1, &mut ChaCha8Rng::seed_from_u64(9))
        .unwrap();
    // Linear path: x_s = (1−s) x0 + s x1, so row k must come from x0 row k and x1 row data_index[k].
    for k in 0..32 {
        let (s, j) = (t.s[k], t.data_index[k]);
        for c in 0..w {
            let expect = (1.0 - s) * x0[(k, c)] + s * x1.mat()[(j, c)];
            assert!((t.x_s[(k, c)] - expect).abs() < 1e-5);
        }
    }
    let ot = assignment_cost(&cost, &t.data_index);
    let identity = assignment_cost(&cost, &(0..32).collect::<Vec<_>>());
    assert!(
        ot < identity,
        "OT pairing cost {ot} should be below the identity pairing {identity}"
    );
}

#[test]
fn empty_and_nan_batches_are_errors() {
    let lay = MotionLayout::new(4, 1).unwrap();
    let empty = MotionBatch::zeros(lay, 0);
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    assert!(matches!(
        Bridge::preset(Method::Fm).training_batch(&empty, &mut rng),
        Err(BridgeError::EmptyBatch(_))
    ));
    let mut bad = MotionBatch::zeros(lay, 2);
    bad.mat_mut()[(0, 0)] = f32::NAN;
    assert!(Bridge::preset(Method::XFlowMp)
        .training_batch(&bad, &mut rng)
        .is_err());
}

#[test]
fn xflowmp_couples_within_tasks_and_the_baselines_batch_wide() {
    for m in Method::ALL {
        let expect = if m == Method::XFlowMp {
            CouplingScope::Task
        } else {
            CouplingScope::Batch
        };
        assert_eq!(Bridge::preset(m).coupling_scope, expect, "{m}");
    }
    assert_eq!(
        Bridge::xflowmp(0.1, 3).unwrap().coupling_scope,
        CouplingScope::Task
    );
    // Files written before the scope existed were trained batch-wide, and read so.
    let mut json = serde_json::to_value(Bridge::preset(Method::XFlowMp)).unwrap();
    json.as_object_mut().unwrap().remove("coupling_scope");
    let old: Bridge = serde_json::from_value(json).unwrap();
    assert_eq!(old.coupling_scope, CouplingScope::Batch);
}

#[test]
fn task_scoped_couplings_pair_within_tasks() {
    let x1 = data(12);
    let tasks: Vec<usize> = (0..12).map(|i| i % 3).collect();
    for m in [Method::OtCfm, Method::XFlowMp] {
        let scoped = Bridge::preset(m).with_coupling_scope(CouplingScope::Task);
        let t = scoped
            .training_batch_in_tasks(&x1, Some(&tasks), &mut ChaCha8Rng::seed_from_u64(4))
            .unwrap();
        assert_eq!(t.data_index.len(), 12);
        // Each task keeps its four rows: the conditioning task of every sample is unchanged in
        // count, so the task distribution of training is the batch's.
        for g in 0..3 {
            let n = t.data_index.iter().filter(|&&j| tasks[j] == g).count();
            assert_eq!(n, 4, "{m}: task {g}");
        }
        // Batch scope ignores the ids, and a batch without ids is one task.
        let batch = Bridge::preset(m).with_coupling_scope(CouplingScope::Batch);
        let one_task = scoped
            .training_batch(&x1, &mut ChaCha8Rng::seed_from_u64(4))
            .unwrap();
        let a = batch
            .training_batch_in_tasks(&x1, Some(&tasks), &mut ChaCha8Rng::seed_from_u64(4))
            .unwrap();
        let b = batch
            .training_batch(&x1, &mut ChaCha8Rng::seed_from_u64(4))
            .unwrap();
        assert_eq!(a.x_s, b.x_s);
        assert_eq!(one_task.x_s, b.x_s);
    }
}

/// Mean projection of each paired noise row on its data row's direction, `x0_i · x1_j / ‖x1_j‖`,
/// over `batches` minibatches of 32 Gaussian motions with all-distinct tasks.
fn noise_shift_towards_data(scope: CouplingScope, batches: u64) -> f64 {
    let lay = MotionLayout::new(64, 2).unwrap();
    let (b, w) = (32, lay.width());
    let tasks: Vec<usize> = (0..b).collect();
    let mut total = 0.0;
    for seed in 0..batches {
        let mut rng = ChaCha8Rng::seed_from_u64(100 + seed);
        let x0 = faer::Mat::<f64>::from_fn(b, w, |_, _| rng.sample(StandardNormal));
        let x1 = faer::Mat::<f64>::from_fn(b, w, |_, _| rng.sample(StandardNormal));
        let pairs = match scope {
            CouplingScope::Batch => Coupling::ExactOt.pair(&x0, &x1, &mut rng),
            CouplingScope::Task => Coupling::ExactOt.pair_in_groups(&x0, &x1, &tasks, &mut rng),
        }
        .unwrap();
        for (i, j) in pairs {
            let norm = (0..w).map(|c| x1[(j, c)] * x1[(j, c)]).sum::<f64>().sqrt();
            total += (0..w).map(|c| x0[(i, c)] * x1[(j, c)]).sum::<f64>() / norm;
        }
    }
    total / (b as f64 * batches as f64)
}

#[test]
fn batch_wide_ot_skews_the_noise_a_task_trains_with() {
    // Under N(0, I) noise the projection is N(0, 1). Batch-wide OT picks for each motion the
    // noise rows leaning towards it, so the noise a task trains with is shifted along its motion
    // (what the field never sees at sampling time); pairing within tasks keeps it at 0.
    let batch = noise_shift_towards_data(CouplingScope::Batch, 10);
    let task = noise_shift_towards_data(CouplingScope::Task, 10);
    eprintln!("noise shift along the data: batch-wide OT {batch:.3}, within tasks {task:.3}");
    assert!(batch > 0.8, "batch-wide OT shift {batch}");
    // 320 draws of N(0, 1): the mean has sd 0.056.
    assert!(task.abs() < 0.25, "task-scoped shift {task}");
}

#[test]
fn given_pairs_are_interpolated_row_by_row_without_a_coupling() {
    // FM's path with x0 given: x_s = (1 − (1 − σ_min)s) x0 + s x1, drift x1 − (1 − σ_min) x0
    // (σ_s = 0, so ε does not enter), for row i of x0 with row i of x1.
    let x1 = data(6);
    let lay = x1.layout();
    let rows: Vec<Vec<f32>> = (0..6)
        .map(|i| {
            (0..lay.width())
                .map(|k| ((i + 2 * k) % 5) as f32 - 2.0)
                .collect()
        })
        .collect();
    let x0 = MotionBatch::from_rows(lay, &rows).unwrap();
    let b = Bridge::preset(Method::Fm);
    let t = b
        .training_batch_from_pairs(&x0, &x1, &mut ChaCha8Rng::seed_from_u64(5))
        .unwrap();
    assert_eq!(t.data_index, [0, 1, 2, 3, 4, 5]);
    let sigma_min = 1e-4f64;
    for i in 0..6 {
        let s = f64::from(t.s[i]);
        for k in 0..lay.width() {
            let (a, c) = (f64::from(x0.mat()[(i, k)]), f64::from(x1.mat()[(i, k)]));
            let xs = (1.0 - (1.0 - sigma_min) * s) * a + s * c;
            let u = c - (1.0 - sigma_min) * a;
            assert!(
                (f64::from(t.x_s[(i, k)]) - xs).abs() < 1e-5,
                "x_s row {i} col {k}"
            );
            assert!(
                (f64::from(t.drift[(i, k)]) - u).abs() < 1e-5,
                "drift row {i} col {k}"
            );
        }
    }
    // The same seed, the same batch; starts of another shape are refused.
    let again = b
        .training_batch_from_pairs(&x0, &x1, &mut ChaCha8Rng::seed_from_u64(5))
        .unwrap();
    assert_eq!(again.x_s, t.x_s);
    let short = MotionBatch::from_rows(lay, &rows[..5]).unwrap();
    assert!(matches!(
        b.training_batch_from_pairs(&short, &x1, &mut ChaCha8Rng::seed_from_u64(5)),
        Err(BridgeError::ShapeMismatch { .. })
    ));
    let mut nan = rows.clone();
    nan[2][3] = f32::NAN;
    let nan = MotionBatch::from_rows(lay, &nan).unwrap();
    assert!(b
        .training_batch_from_pairs(&nan, &x1, &mut ChaCha8Rng::seed_from_u64(5))
        .is_err());
}
