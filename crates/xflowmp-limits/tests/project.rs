//! Behaviour and optimality of the projection onto endpoints and dynamic limits.

use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use xflowmp_limits::prelude::*;
use xflowmp_motion::{diff, Channel, MotionBatch, MotionLayout, Normaliser, Task};

/// Every constraint of `limits` holds for positions `q` (`L·d`, sample-major) with step `h`,
/// up to `tol` relative to the bound (absolute below 1).
fn assert_feasible(limits: &Limits, len: usize, q: &[f64], h: f64, tol: f64) {
    let d = limits.dof();
    let ok = |x: f64, b: f64| x.abs() <= b + tol * b.max(1.0);
    for j in 0..d {
        let qj: Vec<f64> = (0..len).map(|l| q[l * d + j]).collect();
        for &x in &qj {
            assert!(
                x <= limits.upper[j] + tol && x >= limits.lower[j] - tol,
                "position {x}"
            );
        }
        for x in DiffOperator::velocity(len, h).apply(&qj).unwrap() {
            assert!(ok(x, limits.v_max[j]), "velocity {x} > {}", limits.v_max[j]);
        }
        for x in DiffOperator::acceleration(len, h).apply(&qj).unwrap() {
            assert!(
                ok(x, limits.a_max[j]),
                "acceleration {x} > {}",
                limits.a_max[j]
            );
        }
        if let Some(jm) = &limits.j_max {
            for x in DiffOperator::jerk(len, h).apply(&qj).unwrap() {
                assert!(ok(x, jm[j]), "jerk {x} > {}", jm[j]);
            }
        }
    }
}

fn noisy_line(
    len: usize,
    d: usize,
    start: &[f64],
    goal: &[f64],
    amp: f64,
    rng: &mut ChaCha8Rng,
) -> Vec<f64> {
    let mut q = vec![0.0; len * d];
    for l in 0..len {
        let u = l as f64 / (len - 1) as f64;
        for j in 0..d {
            q[l * d + j] = start[j] + (goal[j] - start[j]) * u + amp * rng.gen_range(-1.0..1.0);
        }
    }
    q
}

fn to_motion(lay: MotionLayout, q: &[f64]) -> Vec<f32> {
    let mut m = vec![0.0f32; lay.width()];
    for l in 0..lay.len {
        for j in 0..lay.dof {
            m[lay.index(l, Channel::Position, j)] = q[l * lay.dof + j] as f32;
        }
    }
    diff::fill_derivatives(&lay, &mut m).unwrap();
    m
}

#[test]
fn feasible_motion_comes_back_unchanged() {
    // A smoothstep q(u) = s + (g − s)(3u² − 2u³): |q'| ≤ 1.5|Δ|, |q''| ≤ 6|Δ|, inside the box.
    let lay = MotionLayout::new(64, 2).unwrap();
    let (s, g) = ([-0.5f32, 0.25], [0.5f32, -0.75]);
    let mut m = vec![0.0f32; lay.width()];
    for l in 0..lay.len {
        let u = l as f32 / 63.0;
        for j in 0..2 {
            m[lay.index(l, Channel::Position, j)] =
                s[j] + (g[j] - s[j]) * (3.0 * u * u - 2.0 * u * u * u);
        }
    }
    diff::fill_derivatives(&lay, &mut m).unwrap();
    let p = Projector::new(lay, Limits::uniform(2, -1.0, 1.0, 2.0, 8.0).unwrap()).unwrap();
    let (out, report) = p
        .project(&m, &Task::new(s.to_vec(), g.to_vec()).unwrap())
        .unwrap();
    for (k, (a, b)) in out.iter().zip(&m).enumerate() {
        assert!(
            (a - b).abs() <= 1e-6 * b.abs().max(1.0),
            "entry {k}: {a} vs {b}"
        );
    }
    assert_eq!(report.distance, 0.0);
    assert_eq!(report.after.max(), 0.0);
    assert_eq!(report.status, SolveStatus::Trivial);
}

#[test]
fn infeasible_motion_moves_to_the_limits() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let lay = MotionLayout::new(128, 2).unwrap();
    let limits = Limits::uniform(2, -1.0, 1.0, 3.0, 40.0).unwrap();
    let p = Projector::new(lay, limits.clone()).unwrap();
    let (s, g) = (vec![-0.9, 0.1], vec![0.9, -0.2]);
    let q = noisy_line(128, 2, &s, &g, 0.05, &mut rng);
    let (x, r) = p.project_positions(&q, &s, &g).unwrap();
    assert!(r.before.acceleration > 100.0);
    assert_eq!(r.after.max(), 0.0, "{:?}", r.after);
    assert_eq!(r.status, SolveStatus::Solved);
    assert!(r.iterations > 0 && r.distance > 0.0);
    assert_feasible(&limits, 128, &x, lay.du(), 0.0);
    assert_eq!((&x[..2], &x[254..]), (&s[..], &g[..]));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 40, ..ProptestConfig::default() })]

    #[test]
    fn random_motions_satisfy_every_limit(
        len in 3usize..90, d in 1usize..4, seed in 0u64..1_000_000,
        v_slack in 1.05f64..4.0, a_max in 0.5f64..80.0, jerk in proptest::option::of(5.0f64..2000.0),
        amp in 0.0f64..0.3,
    ) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let lay = MotionLayout::new(len, d).unwrap();
        let start: Vec<f64> = (0..d).map(|_| rng.gen_range(-0.9..0.9)).collect();
        let goal: Vec<f64> = (0..d).map(|_| rng.gen_range(-0.9..0.9)).collect();
        let v_max: Vec<f64> = (0..d).map(|j| (goal[j] - start[j]).abs() * v_slack + 0.05).collect();
        let mut limits = Limits::new(vec![-1.0; d], vec![1.0; d], v_max, vec![a_max; d]).unwrap();
        if let Some(jm) = jerk {
            limits = limits.with_jerk(vec![jm; d]).unwrap();
        }
        let p = Projector::new(lay, limits.clone()).unwrap();
        let q = noisy_line(len, d, &start, &goal, amp, &mut rng);
        let (x, r) = p.project_positions(&q, &start, &goal).unwrap();
        for j in 0..d {
            prop_assert_eq!(x[j], start[j]);
            prop_assert_eq!(x[(len - 1) * d + j], goal[j]);
        }
        assert_feasible(&limits, len, &x, lay.du(), 1e-6);
        prop_assert!(r.after.max() <= 1e-6, "{:?}", r.after);
        // The flat-motion path stores the same positions and consistent derivatives.
        let task = Task::new(start.iter().map(|&v| v as f32).collect(), goal.iter().map(|&v| v as f32).collect()).unwrap();
        let (m, _) = p.project(&to_motion(lay, &q), &task).unwrap();
        for j in 0..d {
            let qj: Vec<f64> = lay.extract(&m, Channel::Position, j).iter().map(|&v| v as f64).collect();
            let vj = lay.extract(&m, Channel::Velocity, j);
            for (a, b) in vj.iter().zip(diff::first_derivative(&qj, lay.du())) {
                // f32 rounding of positions, amplified by 1/Δu.
                prop_assert!((*a as f64 - b).abs() <= 1e-6 * (len as f64) * (1.0 + b.abs()));
            }
            for &v in &vj {
                prop_assert!((v as f64).abs() <= limits.v_max[j] * (1.0 + 1e-6));
            }
            for &a in &lay.extract(&m, Channel::Acceleration, j) {
                prop_assert!((a as f64).abs() <= a_max * (1.0 + 1e-6));
            }
        }
    }
}

/// Hildreth's dual coordinate ascent for `min ½‖x − x̂‖²  s.t.  Gx ≤ h` (dense, slow, exact
/// in the limit): an independent reference that shares no code with clarabel.
fn hildreth(x_hat: &[f64], g: &[Vec<f64>], h: &[f64]) -> Vec<f64> {
    let mut x = x_hat.to_vec();
    let mut lam = vec![0.0; g.len()];
    let norms: Vec<f64> = g.iter().map(|r| r.iter().map(|c| c * c).sum()).collect();
    for _ in 0..400_000 {
        let mut change = 0.0f64;
        for i in 0..g.len() {
            let gx: f64 = g[i].iter().zip(&x).map(|(a, b)| a * b).sum();
            let new = (lam[i] + (gx - h[i]) / norms[i]).max(0.0);
            let dl = new - lam[i];
            if dl != 0.0 {
                for (xk, gk) in x.iter_mut().zip(&g[i]) {
                    *xk -= dl * gk;
                }
                lam[i] = new;
                change = change.max(dl.abs() * norms[i].sqrt());
            }
        }
        if change < 1e-15 {
            break;
        }
    }
    x
}

#[test]
fn optimal_against_a_dense_reference() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let len = 9;
    let h = 1.0 / 8.0;
    for case in 0..6 {
        let (s, g): (f64, f64) = (rng.gen_range(-0.8..0.8), rng.gen_range(-0.8..0.8));
        // Cases 3…5 have loose derivative limits and a bulge through the upper bound, so that
        // the position rows bind; cases 0…2 mostly exercise velocity and acceleration.
        let bulge = case >= 3;
        let v_max = (g - s).abs() * 1.3 + if bulge { 6.0 } else { 0.2 };
        let a_max = if bulge {
            rng.gen_range(40.0..60.0)
        } else {
            rng.gen_range(2.0..20.0)
        };
        let mut limits = Limits::new(vec![-0.9], vec![0.9], vec![v_max], vec![a_max]).unwrap();
        if case % 2 == 1 {
            limits = limits.with_jerk(vec![rng.gen_range(300.0..600.0)]).unwrap();
        }
        let mut q_hat = noisy_line(len, 1, &[s], &[g], 0.4, &mut rng);
        if bulge {
            // A bulge through the upper bound 0.9: the position rows must bind.
            for (l, q) in q_hat.iter_mut().enumerate() {
                *q += 1.2 * (std::f64::consts::PI * l as f64 / (len - 1) as f64).sin();
            }
        }
        // Dense rows over all L samples, endpoints as two inequalities each.
        let mut rows: Vec<Vec<f64>> = Vec::new();
        let mut rhs = Vec::new();
        let two_sided = |op: DiffOperator, b: f64, rows: &mut Vec<Vec<f64>>, rhs: &mut Vec<f64>| {
            for st in op.rows() {
                let mut r = vec![0.0; len];
                for &(k, c) in st {
                    r[k] = c;
                }
                rows.push(r.clone());
                rhs.push(b);
                rows.push(r.iter().map(|c| -c).collect());
                rhs.push(b);
            }
        };
        two_sided(
            DiffOperator::velocity(len, h),
            limits.v_max[0],
            &mut rows,
            &mut rhs,
        );
        two_sided(
            DiffOperator::acceleration(len, h),
            limits.a_max[0],
            &mut rows,
            &mut rhs,
        );
        if let Some(j) = &limits.j_max {
            two_sided(DiffOperator::jerk(len, h), j[0], &mut rows, &mut rhs);
        }
        for l in 0..len {
            let mut e = vec![0.0; len];
            e[l] = 1.0;
            rows.push(e.clone());
            rhs.push(0.9);
            rows.push(e.iter().map(|c| -c).collect());
            rhs.push(0.9);
        }
        for (l, v) in [(0, s), (len - 1, g)] {
            let mut e = vec![0.0; len];
            e[l] = 1.0;
            rows.push(e.clone());
            rhs.push(v);
            rows.push(e.iter().map(|c| -c).collect());
            rhs.push(-v);
        }
        let reference = hildreth(&q_hat, &rows, &rhs);
        let p = Projector::new(MotionLayout::new(len, 1).unwrap(), limits).unwrap();
        let (x, _) = p.project_positions(&q_hat, &[s], &[g]).unwrap();
        for (a, b) in x.iter().zip(&reference) {
            assert!((a - b).abs() < 1e-6, "case {case}: {x:?} vs {reference:?}");
        }
        if bulge {
            let top = x.iter().cloned().fold(f64::MIN, f64::max);
            assert!(
                (top - 0.9).abs() < 1e-7,
                "case {case}: bound not active, max {top}"
            );
        }
    }
}

#[test]
fn unreachable_goal_names_the_velocity_limit_and_joint() {
    let lay = MotionLayout::new(50, 7).unwrap();
    let mut v = vec![2.0; 7];
    v[5] = 0.5;
    let p = Projector::new(
        lay,
        Limits::new(vec![-1.0; 7], vec![1.0; 7], v, vec![100.0; 7]).unwrap(),
    )
    .unwrap();
    let start = vec![0.0; 7];
    let goal = vec![0.6; 7];
    let q = vec![0.0; 50 * 7];
    match p.project_positions(&q, &start, &goal) {
        Err(e @ LimitsError::GoalUnreachable { coordinate: 5, .. }) => {
            assert!(e.to_string().contains("velocity limit binds"), "{e}");
        }
        other => panic!("expected GoalUnreachable for joint 5, got {other:?}"),
    }
    let mut goal = vec![0.0; 7];
    goal[2] = 1.5;
    assert!(matches!(
        p.project_positions(&q, &start, &goal),
        Err(LimitsError::EndpointOutOfBounds {
            endpoint: "goal",
            coordinate: 2,
            ..
        })
    ));
}

#[test]
fn nan_and_shape_errors() {
    let lay = MotionLayout::new(10, 2).unwrap();
    let p = Projector::new(lay, Limits::uniform(2, -1.0, 1.0, 5.0, 50.0).unwrap()).unwrap();
    let task = Task::new(vec![0.0, 0.0], vec![0.1, 0.1]).unwrap();
    let mut m = vec![0.0f32; lay.width()];
    m[17] = f32::NAN;
    assert!(matches!(
        p.project(&m, &task),
        Err(LimitsError::NonFinite {
            what: "motion",
            index: 17
        })
    ));
    assert!(p.project(&m[..10], &task).is_err());
    let t3 = Task::new(vec![0.0; 3], vec![0.0; 3]).unwrap();
    assert!(p.project(&vec![0.0; lay.width()], &t3).is_err());
    assert!(Projector::new(lay, Limits::uniform(3, -1.0, 1.0, 5.0, 50.0).unwrap()).is_err());
    assert!(p
        .project_positions(&[0.0; 20], &[f64::NAN, 0.0], &[0.0, 0.0])
        .is_err());
}

#[test]
fn seven_joints_with_physical_limits() {
    // Kinova-Gen3-like joint limits (rad, rad/s, rad/s²), T = 4 s; the conversion to normalised
    // units is checked end to end by denormalising the projected motion.
    let lower = vec![-2.6, -2.2, -2.6, -2.5, -2.6, -2.0, -2.6];
    let upper = vec![2.6, 2.2, 2.6, 2.5, 2.6, 2.0, 2.6];
    let v_max = vec![1.39, 1.39, 1.39, 1.39, 1.22, 1.22, 1.22];
    let a_max = vec![5.2, 5.2, 5.2, 5.2, 10.0, 10.0, 10.0];
    let physical = Limits::new(lower.clone(), upper.clone(), v_max.clone(), a_max.clone()).unwrap();
    let norm = Normaliser::from_bounds(&lower, &upper, 4.0).unwrap();
    let lay = MotionLayout::new(96, 7).unwrap();
    let p = Projector::from_physical(lay, &physical, &norm).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let start: Vec<f64> = (0..7).map(|_| rng.gen_range(-0.5..0.5)).collect();
    let goal: Vec<f64> = (0..7).map(|_| rng.gen_range(-0.5..0.5)).collect();
    let q = noisy_line(96, 7, &start, &goal, 0.03, &mut rng);
    let task = Task::new(
        start.iter().map(|&v| v as f32).collect(),
        goal.iter().map(|&v| v as f32).collect(),
    )
    .unwrap();
    let (mut m, r) = p.project(&to_motion(lay, &q), &task).unwrap();
    assert!(r.before.max() > 0.0 && r.after.max() == 0.0, "{r:?}");
    norm.denormalise_motion(&lay, &mut m).unwrap();
    for j in 0..7 {
        for l in 0..96 {
            let (pos, vel, acc) = (
                m[lay.index(l, Channel::Position, j)] as f64,
                m[lay.index(l, Channel::Velocity, j)] as f64,
                m[lay.index(l, Channel::Acceleration, j)] as f64,
            );
            assert!(pos >= lower[j] - 1e-5 && pos <= upper[j] + 1e-5);
            assert!(
                vel.abs() <= v_max[j] * (1.0 + 1e-5),
                "joint {j} sample {l}: q̇ = {vel}"
            );
            assert!(
                acc.abs() <= a_max[j] * (1.0 + 1e-5),
                "joint {j} sample {l}: q̈ = {acc}"
            );
        }
    }
    // Some joint must actually sit on its own (smaller) limit, or the test proves little.
    let tight = (0..7).any(|j| {
        (0..96).any(|l| (m[lay.index(l, Channel::Acceleration, j)] as f64).abs() > 0.99 * a_max[j])
    });
    assert!(tight);
}

#[test]
fn batch_matches_single_and_keeps_failures() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let lay = MotionLayout::new(40, 2).unwrap();
    let p = Projector::new(lay, Limits::uniform(2, -1.0, 1.0, 1.5, 30.0).unwrap()).unwrap();
    let mut rows = Vec::new();
    let mut tasks = Vec::new();
    for i in 0..6 {
        let mut s = vec![rng.gen_range(-0.5..0.5), rng.gen_range(-0.5..0.5)];
        let mut g = vec![rng.gen_range(-0.5..0.5), rng.gen_range(-0.5..0.5)];
        if i == 3 {
            // A jump of 2 > v_max·T = 1.5.
            (s, g) = (vec![1.0, -1.0], vec![-1.0, 1.0]);
        }
        rows.push(to_motion(lay, &noisy_line(40, 2, &s, &g, 0.05, &mut rng)));
        tasks.push(
            Task::new(
                s.iter().map(|&v| v as f32).collect(),
                g.iter().map(|&v| v as f32).collect(),
            )
            .unwrap(),
        );
    }
    let batch = MotionBatch::from_rows(lay, &rows).unwrap();
    let out = p.project_batch(&batch, &tasks).unwrap();
    for i in 0..6 {
        if i == 3 {
            assert!(matches!(
                out.reports[i],
                Err(LimitsError::GoalUnreachable { .. })
            ));
            assert_eq!(out.motions.row_vec(i), rows[i]);
        } else {
            let (single, rep) = p.project(&rows[i], &tasks[i]).unwrap();
            assert_eq!(out.motions.row_vec(i), single);
            assert_eq!(out.reports[i].as_ref().unwrap(), &rep);
        }
    }
    assert!(p.project_batch(&batch, &tasks[..2]).is_err());
}

#[test]
fn two_samples_only_fix_the_endpoints() {
    let lay = MotionLayout::new(2, 1).unwrap();
    let p = Projector::new(lay, Limits::uniform(1, -1.0, 1.0, 1.0, 1.0).unwrap()).unwrap();
    let (x, r) = p.project_positions(&[5.0, 5.0], &[0.0], &[0.5]).unwrap();
    assert_eq!(x, vec![0.0, 0.5]);
    assert_eq!(r.status, SolveStatus::Trivial);
    assert!(p.project_positions(&[0.0, 0.0], &[0.0], &[1.0]).is_ok());
    assert!(p.project_positions(&[0.0, 0.0], &[-0.5], &[1.0]).is_err());
}
