//! The state-tracking projection: `J(q) = ‖q − q̂‖² + w_v‖D₁q − q̂'‖² + w_a‖D₂q − q̂''‖²`
//! under the endpoints and limits.

use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use xflowmp_limits::prelude::*;
use xflowmp_motion::{diff, Channel, MotionLayout, Task};

/// `J(q)` of one coordinate (`L` values each) computed directly from the operators.
fn objective(q: &[f64], q_hat: &[f64], v: &[f64], a: &[f64], w: StateTracking, h: f64) -> f64 {
    let len = q.len();
    let sq = |x: Vec<f64>, t: &[f64]| x.iter().zip(t).map(|(x, t)| (x - t).powi(2)).sum::<f64>();
    let track: f64 = (1..len - 1).map(|l| (q[l] - q_hat[l]).powi(2)).sum();
    track
        + w.velocity * sq(DiffOperator::velocity(len, h).apply(q).unwrap(), v)
        + w.acceleration * sq(DiffOperator::acceleration(len, h).apply(q).unwrap(), a)
}

/// Column `j` of a sample-major `L·d` array.
fn column(x: &[f64], d: usize, j: usize) -> Vec<f64> {
    x.iter().skip(j).step_by(d).copied().collect()
}

fn wide_limits(d: usize) -> Limits {
    Limits::uniform(d, -100.0, 100.0, 1e9, 1e12).unwrap()
}

#[test]
fn three_samples_match_the_hand_solved_minimiser() {
    // L = 3, h = 1/2: one free sample x = q_1. With k = 1/(2h) = 1 the velocity rows are
    // (−3k, 4k, −k), (−k, 0, k), (k, −4k, 3k) and the acceleration rows are all
    // (1, −2, 1)/h² = (4, −8, 4). Each row is a_r·x + e_r with e_r = (endpoint part − target):
    // J'(x) = 0 gives x = (x̂ − w_v Σ a_r e_r − w_a Σ b_r f_r) / (1 + w_v Σ a_r² + w_a Σ b_r²).
    let lay = MotionLayout::new(3, 1).unwrap();
    let (s, g) = (0.2, -0.4);
    let (x_hat, v, a) = (0.3, [0.5, -1.0, 0.25], [2.0, -3.0, 1.0]);
    let w = StateTracking {
        velocity: 0.7,
        acceleration: 0.05,
    };
    let vel_rows = [(4.0, -3.0 * s - g), (0.0, -s + g), (-4.0, s + 3.0 * g)];
    let (mut num, mut den) = (x_hat, 1.0);
    for ((ar, er), t) in vel_rows.iter().zip(v) {
        num -= w.velocity * ar * (er - t);
        den += w.velocity * ar * ar;
    }
    for t in a {
        let (br, fr) = (-8.0, 4.0 * s + 4.0 * g - t);
        num -= w.acceleration * br * fr;
        den += w.acceleration * br * br;
    }
    let expected = num / den;

    let p = Projector::new(lay, wide_limits(1))
        .unwrap()
        .with_tracking(w)
        .unwrap();
    let (q, report) = p
        .project_state(&[9.0, x_hat, 9.0], &v, &a, &[s], &[g])
        .unwrap();
    assert!((q[1] - expected).abs() < 1e-9, "{} vs {expected}", q[1]);
    assert_eq!((q[0], q[2]), (s, g));
    assert_eq!(report.after.max(), 0.0);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    /// Without active limits the result is the stationary point of `J`: every coordinate
    /// direction raises `J` by the curvature term only (checked by central differences of `J`).
    #[test]
    fn unconstrained_result_is_stationary(
        seed in 0u64..1000,
        wv in 0.0f64..2.0,
        wa in 0.0f64..0.01,
    ) {
        let (len, d) = (12, 2);
        let lay = MotionLayout::new(len, d).unwrap();
        let h = lay.du();
        let w = StateTracking { velocity: wv, acceleration: wa };
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut draw = |scale: f64| -> Vec<f64> {
            (0..len * d).map(|_| scale * rng.gen_range(-1.0..1.0)).collect()
        };
        let (q_hat, v, a) = (draw(0.5), draw(2.0), draw(20.0));
        let (s, g) = (vec![0.1, -0.2], vec![-0.3, 0.4]);
        let p = Projector::new(lay, wide_limits(d)).unwrap().with_tracking(w).unwrap();
        let (q, _) = p.project_state(&q_hat, &v, &a, &s, &g).unwrap();
        for j in 0..d {
            let (qj, hj, vj, aj) = (column(&q, d, j), column(&q_hat, d, j), column(&v, d, j), column(&a, d, j));
            let scale = 1.0 + objective(&qj, &hj, &vj, &aj, w, h);
            for l in 1..len - 1 {
                let eps = 1e-4;
                let at = |delta: f64| {
                    let mut x = qj.clone();
                    x[l] += delta;
                    objective(&x, &hj, &vj, &aj, w, h)
                };
                let grad = (at(eps) - at(-eps)) / (2.0 * eps);
                prop_assert!(grad.abs() < 1e-5 * scale, "∂J/∂q[{l},{j}] = {grad}");
            }
        }
    }

    /// With active limits the result satisfies them and is no worse than the straight line,
    /// which is always feasible.
    #[test]
    fn limited_result_is_feasible_and_beats_the_line(seed in 0u64..1000) {
        let (len, d) = (32, 2);
        let lay = MotionLayout::new(len, d).unwrap();
        let h = lay.du();
        let limits = Limits::uniform(d, -1.0, 1.0, 3.0, 30.0).unwrap();
        let w = StateTracking::from_channel_scales(1.0, 1.5, 25.0);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut draw = |scale: f64| -> Vec<f64> {
            (0..len * d).map(|_| scale * rng.gen_range(-1.0..1.0)).collect()
        };
        let (q_hat, v, a) = (draw(0.8), draw(5.0), draw(200.0));
        let (s, g) = (vec![-0.5, 0.5], vec![0.5, -0.25]);
        let p = Projector::new(lay, limits).unwrap().with_tracking(w).unwrap();
        let (q, report) = p.project_state(&q_hat, &v, &a, &s, &g).unwrap();
        prop_assert_eq!(report.after.max(), 0.0, "{:?}", report.after);
        for j in 0..d {
            let (qj, hj, vj, aj) = (column(&q, d, j), column(&q_hat, d, j), column(&v, d, j), column(&a, d, j));
            let line: Vec<f64> = (0..len).map(|l| s[j] + (g[j] - s[j]) * l as f64 / (len - 1) as f64).collect();
            let (jq, jl) = (objective(&qj, &hj, &vj, &aj, w, h), objective(&line, &hj, &vj, &aj, w, h));
            prop_assert!(jq <= jl * (1.0 + 1e-6), "J(q) = {jq} > J(line) = {jl}");
        }
    }
}

#[test]
fn tracking_the_true_derivatives_removes_position_noise() {
    // q* = smoothstep; q̂ = q* + white noise; the derivative channels are exact. The tracking
    // projection must land much closer to q* than the Euclidean one, which keeps the noise.
    let (len, d) = (128, 1);
    let lay = MotionLayout::new(len, d).unwrap();
    let h = lay.du();
    let truth: Vec<f64> = (0..len)
        .map(|l| {
            let u = l as f64 * h;
            3.0 * u * u - 2.0 * u * u * u - 0.5
        })
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let q_hat: Vec<f64> = truth
        .iter()
        .map(|t| t + 0.02 * rng.gen_range(-1.0..1.0))
        .collect();
    let (v, a) = (
        diff::first_derivative(&truth, h),
        diff::second_derivative(&truth, h),
    );
    let limits = Limits::uniform(1, -1.0, 1.0, 10.0, 100.0).unwrap();
    let (s, g) = ([truth[0]], [truth[len - 1]]);
    let rms = |q: &[f64]| {
        (q.iter()
            .zip(&truth)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            / len as f64)
            .sqrt()
    };
    let euclid = Projector::new(lay, limits.clone()).unwrap();
    let (q0, _) = euclid.project_state(&q_hat, &v, &a, &s, &g).unwrap();
    let tracked = euclid
        .with_tracking(StateTracking::from_channel_scales(1.0, 1.5, 6.0))
        .unwrap();
    let (q1, _) = tracked.project_state(&q_hat, &v, &a, &s, &g).unwrap();
    assert!(rms(&q1) < 0.1 * rms(&q0), "{} vs {}", rms(&q1), rms(&q0));
}

#[test]
fn feasible_positions_are_their_own_projection_under_any_tracking() {
    // project_positions takes q̂'s own differences as targets, so J vanishes at q̂.
    let lay = MotionLayout::new(64, 2).unwrap();
    let (s, g) = ([-0.5, 0.25], [0.5, -0.75]);
    let mut q = vec![0.0; 128];
    for l in 0..64 {
        let u = l as f64 / 63.0;
        for j in 0..2 {
            q[l * 2 + j] = s[j] + (g[j] - s[j]) * (3.0 * u * u - 2.0 * u * u * u);
        }
    }
    let p = Projector::new(lay, Limits::uniform(2, -1.0, 1.0, 2.0, 8.0).unwrap())
        .unwrap()
        .with_tracking(StateTracking {
            velocity: 3.0,
            acceleration: 0.1,
        })
        .unwrap();
    let (out, report) = p.project_positions(&q, &s, &g).unwrap();
    assert_eq!(out, q);
    assert_eq!(report.status, SolveStatus::Trivial);
}

#[test]
fn project_uses_the_motion_channels() {
    // The same positions with different velocity channels project differently under tracking.
    let lay = MotionLayout::new(16, 1).unwrap();
    let task = Task::new(vec![-0.5], vec![0.5]).unwrap();
    let mut m = vec![0.0f32; lay.width()];
    for l in 0..16 {
        m[lay.index(l, Channel::Position, 0)] = -0.5 + l as f32 / 15.0;
        m[lay.index(l, Channel::Velocity, 0)] = 1.0;
    }
    let p = Projector::new(lay, Limits::uniform(1, -1.0, 1.0, 5.0, 100.0).unwrap())
        .unwrap()
        .with_tracking(StateTracking {
            velocity: 1.0,
            acceleration: 0.0,
        })
        .unwrap();
    let (a, _) = p.project(&m, &task).unwrap();
    // The line's velocity is exactly 1: with velocity targets 1 it is the minimiser.
    for l in 0..16 {
        let i = lay.index(l, Channel::Position, 0);
        assert!(
            (a[i] - m[i]).abs() < 1e-5,
            "sample {l}: {} vs {}",
            a[i],
            m[i]
        );
    }
    for l in 0..16 {
        m[lay.index(l, Channel::Velocity, 0)] = 3.0;
    }
    let (b, _) = p.project(&m, &task).unwrap();
    let moved: f32 = (0..16)
        .map(|l| {
            (b[lay.index(l, Channel::Position, 0)] - m[lay.index(l, Channel::Position, 0)]).abs()
        })
        .sum();
    assert!(moved > 0.1, "velocity targets ignored (moved {moved})");
}

#[test]
fn bad_tracking_input_is_a_typed_error() {
    let lay = MotionLayout::new(8, 2).unwrap();
    let p = Projector::new(lay, wide_limits(2)).unwrap();
    for (v, a) in [(-1.0, 0.0), (0.0, f64::NAN), (f64::INFINITY, 0.0)] {
        let e = p
            .clone()
            .with_tracking(StateTracking {
                velocity: v,
                acceleration: a,
            })
            .unwrap_err();
        assert!(matches!(e, LimitsError::OutOfRange { .. }), "{e}");
    }
    let q = vec![0.0; 16];
    let (s, g) = ([0.0, 0.0], [0.1, 0.1]);
    let e = p.project_state(&q, &q[..15], &q, &s, &g).unwrap_err();
    assert!(matches!(e, LimitsError::ShapeMismatch { .. }), "{e}");
    let mut nan = q.clone();
    nan[3] = f64::NAN;
    let e = p.project_state(&q, &q, &nan, &s, &g).unwrap_err();
    assert!(matches!(e, LimitsError::NonFinite { .. }), "{e}");
}
