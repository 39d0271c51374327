//! Behaviour of the general smoothing QP.

use xflowmp_limits::prelude::*;

fn line(len: usize, a: f64, b: f64) -> Vec<f64> {
    (0..len)
        .map(|l| a + (b - a) * l as f64 / (len as f64 - 1.0))
        .collect()
}

fn problem(len: usize, q_ref: Vec<f64>, weight: f64) -> SmoothingProblem {
    SmoothingProblem {
        len,
        dof: 1,
        dt: 1.0 / (len as f64 - 1.0),
        q_ref,
        weight,
        endpoints: Endpoints {
            start: vec![0.0],
            goal: vec![1.0],
        },
        limits: None,
        halfspaces: vec![],
        smoothness: Smoothness::Absolute,
        forward_velocity: false,
    }
}

#[test]
fn unconstrained_solution_is_stationary() {
    // A wiggly reference; the optimum must have zero gradient of J in every free sample
    // (central finite differences of the objective).
    let len = 12;
    let q_ref: Vec<f64> = (0..len).map(|l| (l as f64 * 0.9).sin()).collect();
    let p = problem(len, q_ref, 0.3);
    let sol = p.solve_detailed().unwrap();
    assert_eq!(sol.positions[0], 0.0);
    assert_eq!(sol.positions[len - 1], 1.0);
    let eps = 1e-5;
    for l in 1..len - 1 {
        let mut plus = sol.positions.clone();
        let mut minus = sol.positions.clone();
        plus[l] += eps;
        minus[l] -= eps;
        let g = (p.objective(&plus) - p.objective(&minus)) / (2.0 * eps);
        assert!(g.abs() < 1e-6, "dJ/dq_{l} = {g}");
    }
    assert!((sol.objective - p.objective(&sol.positions)).abs() < 1e-12);
}

#[test]
fn pure_smoothing_gives_the_straight_line() {
    // With w = 0 the minimiser of Σ(Δ²q)² with fixed ends is the line (Δ²q = 0).
    let len = 20;
    let p = problem(len, vec![7.0; len], 0.0);
    let q = p.solve().unwrap();
    for (a, b) in q.iter().zip(line(len, 0.0, 1.0)) {
        assert!((a - b).abs() < 1e-7, "{a} vs {b}");
    }
}

#[test]
fn halfspace_couples_coordinates() {
    // 2-D, straight reference along x at y = 0; demand x + y ≥ 1.2 at the middle sample,
    // where the line has x = 0.5: the solution must move and satisfy it (active).
    let len = 9;
    let mut q_ref = Vec::new();
    for x in line(len, 0.0, 1.0) {
        q_ref.extend([x, 0.0]);
    }
    let p = SmoothingProblem {
        len,
        dof: 2,
        dt: 0.125,
        q_ref,
        weight: 1.0,
        endpoints: Endpoints {
            start: vec![0.0, 0.0],
            goal: vec![1.0, 0.0],
        },
        limits: Some(Limits::uniform(2, -2.0, 2.0, 50.0, 1e3).unwrap()),
        smoothness: Smoothness::Absolute,
        forward_velocity: false,
        halfspaces: vec![HalfSpace {
            sample: 4,
            normal: vec![1.0, 1.0],
            offset: 1.2,
        }],
    };
    let q = p.solve().unwrap();
    let lhs = q[8] + q[9];
    assert!((lhs - 1.2).abs() < 1e-6, "active half-space: {lhs}");
    assert!(
        q[8] > 0.5 && q[9] > 0.0,
        "both coordinates move: {:?}",
        &q[8..10]
    );
    assert_eq!(&q[16..18], &[1.0, 0.0]);
}

#[test]
fn unreachable_halfspace_names_acceleration() {
    // start = goal = 0, q_mid ≥ 5 with |q̈| ≤ 1 over T = 1: the highest reachable point is
    // 1/8, so the problem is infeasible and the certificate involves a_max and the half-space.
    let len = 21;
    let mut p = problem(len, vec![0.0; len], 1.0);
    p.endpoints.goal = vec![0.0];
    p.limits = Some(
        Limits::new(
            vec![f64::NEG_INFINITY],
            vec![f64::INFINITY],
            vec![f64::INFINITY],
            vec![1.0],
        )
        .unwrap(),
    );
    p.halfspaces.push(HalfSpace {
        sample: 10,
        normal: vec![1.0],
        offset: 5.0,
    });
    match p.solve() {
        Err(LimitsError::Infeasible { binding, .. }) => {
            assert!(binding.contains(&LimitKind::Acceleration), "{binding:?}");
            assert!(binding.contains(&LimitKind::HalfSpace), "{binding:?}");
        }
        other => panic!("expected Infeasible, got {other:?}"),
    }
    // The same with offset 0.1 < 1/8 is feasible and reaches at least 0.1.
    p.halfspaces[0].offset = 0.1;
    let q = p.solve().unwrap();
    assert!(q[10] >= 0.1 - 1e-8);
}

#[test]
fn bad_inputs_are_typed_errors() {
    let len = 6;
    let mut p = problem(len, vec![0.0; len], 1.0);
    p.q_ref[3] = f64::NAN;
    assert!(matches!(
        p.solve(),
        Err(LimitsError::NonFinite {
            what: "q_ref",
            index: 3
        })
    ));
    let mut p = problem(len, vec![0.0; len], 1.0);
    p.halfspaces.push(HalfSpace {
        sample: 0,
        normal: vec![1.0],
        offset: 0.5,
    });
    assert!(matches!(
        p.solve(),
        Err(LimitsError::HalfSpaceAtEndpoint {
            index: 0,
            sample: 0,
            ..
        })
    ));
    let mut p = problem(len, vec![0.0; len], 1.0);
    p.halfspaces.push(HalfSpace {
        sample: len,
        normal: vec![1.0],
        offset: 0.5,
    });
    assert!(matches!(p.solve(), Err(LimitsError::ShapeMismatch { .. })));
    let mut p = problem(len, vec![0.0; len], 1.0);
    p.limits = Some(Limits::uniform(1, -1.0, 1.0, 0.5, 10.0).unwrap());
    assert!(matches!(
        p.solve(),
        Err(LimitsError::GoalUnreachable { coordinate: 0, .. })
    ));
    let mut p = problem(len, vec![0.0; len], -1.0);
    assert!(matches!(p.solve(), Err(LimitsError::OutOfRange { .. })));
    p.weight = 1.0;
    p.dt = 0.0;
    assert!(matches!(p.solve(), Err(LimitsError::OutOfRange { .. })));
    let p = problem(1, vec![0.0], 1.0);
    assert!(matches!(p.solve(), Err(LimitsError::Motion(_))));
}

#[test]
fn two_samples_are_just_the_endpoints() {
    let p = problem(2, vec![3.0, 3.0], 1.0);
    let s = p.solve_detailed().unwrap();
    assert_eq!(s.positions, vec![0.0, 1.0]);
    assert_eq!(s.status, SolveStatus::Trivial);
}

/// A wiggly 1-D reference from 0 to 1 (`L` samples).
fn wiggle(len: usize) -> Vec<f64> {
    line(len, 0.0, 1.0)
        .into_iter()
        .enumerate()
        .map(|(l, x)| x + 0.2 * (6.0 * std::f64::consts::PI * l as f64 / (len as f64 - 1.0)).sin())
        .collect()
}

#[test]
fn deviation_smoothness_keeps_an_unconstrained_reference_exactly() {
    let len = 40;
    let q_ref = wiggle(len);
    for w in [0.0, 1e-5, 1e-2] {
        let mut p = problem(len, q_ref.clone(), w);
        p.smoothness = Smoothness::Deviation;
        let sol = p.solve_detailed().unwrap();
        for (a, b) in sol.positions.iter().zip(&q_ref) {
            assert!((a - b).abs() < 1e-8, "w = {w}: {a} against {b}");
        }
        assert!(sol.objective.abs() < 1e-12);
        // The experts' absolute form flattens the same reference.
        p.smoothness = Smoothness::Absolute;
        let flat = p.solve().unwrap();
        let moved = flat
            .iter()
            .zip(&q_ref)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        if w < 1e-4 {
            assert!(
                moved > 0.1,
                "w = {w}: absolute smoothing moved only {moved}"
            );
        }
    }
}

#[test]
fn deviation_smoothness_spreads_a_forced_change_over_about_the_predicted_width() {
    // Lift the middle sample of the wiggle by 0.1: with Σ‖Δ²(q − q_ref)‖² + w‖q − q_ref‖²
    // the deviation is a smooth bump of half-width ≈ (16/w)^¼ samples, so at w = 1e-6
    // (≈ 63 samples) it is nearly as large 10 samples away, while at w = 10 it is a spike.
    let len = 201;
    let q_ref = wiggle(len);
    let mid = 100;
    let lifted = |w: f64| {
        let mut p = problem(len, q_ref.clone(), w);
        p.smoothness = Smoothness::Deviation;
        p.halfspaces = vec![HalfSpace {
            sample: mid,
            normal: vec![1.0],
            offset: q_ref[mid] + 0.1,
        }];
        let q = p.solve().unwrap();
        let dev: Vec<f64> = q.iter().zip(&q_ref).map(|(a, b)| a - b).collect();
        assert!(dev[mid] >= 0.1 - 1e-7, "the half-space holds: {}", dev[mid]);
        dev
    };
    let wide = lifted(1e-6);
    assert!(
        wide[mid + 10] > 0.8 * wide[mid],
        "{} of {}",
        wide[mid + 10],
        wide[mid]
    );
    let narrow = lifted(10.0);
    assert!(
        narrow[mid + 10].abs() < 0.05 * narrow[mid],
        "{} of {}",
        narrow[mid + 10],
        narrow[mid]
    );
    // The objective reported is J at the solution: Σ(Δ²dev)² + w‖dev‖² (endpoints fixed).
    let mut p = problem(len, q_ref.clone(), 1e-6);
    p.smoothness = Smoothness::Deviation;
    let q: Vec<f64> = q_ref.iter().zip(&wide).map(|(a, b)| a + b).collect();
    let d2: f64 = xflowmp_motion::diff::second_derivative(&wide, 1.0)
        .iter()
        .map(|a| a * a)
        .sum();
    let track: f64 = wide.iter().map(|a| a * a).sum();
    assert!((p.objective(&q) - (d2 + 1e-6 * track)).abs() < 1e-12);
}

#[test]
fn forward_velocity_rows_bound_every_step_where_the_central_rows_let_steps_through() {
    // A smoothstep from 0 to 1 over 65 samples (peak speed 1.5), speeds bounded by 1.1,
    // samples 21..32 pushed 0.03 above it, deviation smoothing. The central rows bound the
    // mean of two steps, so single steps exceed 1.1 (by 2 % here; an arm's repair reached
    // 25 %, an odd–even zigzag with TJ ≈ 4000); the forward rows bound every step.
    let len = 65;
    let q_ref: Vec<f64> = line(len, 0.0, 1.0)
        .iter()
        .map(|u| u * u * (3.0 - 2.0 * u))
        .collect();
    let mut p = problem(len, q_ref.clone(), 0.1);
    p.smoothness = Smoothness::Deviation;
    p.limits = Some(Limits::uniform(1, -2.0, 2.0, 1.1, f64::INFINITY).unwrap());
    p.halfspaces = (len / 3..len / 2)
        .map(|l| HalfSpace {
            sample: l,
            normal: vec![1.0],
            offset: q_ref[l] + 0.03,
        })
        .collect();
    let fastest_step = |q: &[f64]| {
        q.windows(2)
            .map(|w| (w[1] - w[0]).abs() / p.dt)
            .fold(0.0f64, f64::max)
    };
    let central_only = p.solve().unwrap();
    assert!(
        fastest_step(&central_only) > 1.1 * 1.01,
        "the central rows alone kept every step within the bound: {}",
        fastest_step(&central_only)
    );
    p.forward_velocity = true;
    let q = p.solve().unwrap();
    assert!(
        fastest_step(&q) <= 1.1 * (1.0 + 1e-6),
        "a step at {}",
        fastest_step(&q)
    );
    for h in &p.halfspaces {
        assert!(q[h.sample] >= h.offset - 1e-7, "half-space at {}", h.sample);
    }
    // The motion's own (central and end) velocity stencils hold as well.
    let v = DiffOperator::velocity(len, p.dt).apply(&q).unwrap();
    assert!(v.iter().all(|x| x.abs() <= 1.1 * (1.0 + 1e-6)), "{v:?}");
}
