//! The projection in spline-coefficient space (`Projector::in_spline_space`): the same grid
//! limits and objective, with the coefficients of a clamped spline as the variables.

use xflowmp_limits::prelude::*;
use xflowmp_motion::{diff, MotionLayout, SplineBasis, SplineSpace};

/// A fast wavy motion on `L` samples of one coordinate, from `s` to `g` (positions only).
fn wavy(len: usize, s: f64, g: f64, amplitude: f64) -> Vec<f64> {
    (0..len)
        .map(|l| {
            let u = l as f64 / (len - 1) as f64;
            s + (g - s) * u + amplitude * (std::f64::consts::PI * 6.0 * u).sin()
        })
        .collect()
}

/// The positions `B0 c` of coefficients `c` (`K`, one coordinate).
fn spline_positions(basis: &SplineBasis, c: &[f64]) -> Vec<f64> {
    let k = c.len();
    basis
        .matrix(xflowmp_motion::Channel::Position)
        .chunks_exact(k)
        .map(|row| row.iter().zip(c).map(|(b, c)| b * c).sum())
        .collect()
}

fn basis(k: usize, p: usize, len: usize) -> SplineBasis {
    SplineBasis::new(SplineSpace::new(k, p, len).unwrap(), len).unwrap()
}

#[test]
fn a_feasible_spline_is_its_own_projection() {
    let (len, k) = (128, 16);
    let b = basis(k, 3, len);
    let c: Vec<f64> = (0..k).map(|i| 0.3 * (i as f64 * 0.7).sin()).collect();
    let q_hat = spline_positions(&b, &c);
    let limits = Limits::uniform(1, -1.0, 1.0, 1e6, 1e9).unwrap();
    let layout = MotionLayout::new(len, 1).unwrap();
    let projector = Projector::new(layout, limits)
        .unwrap()
        .in_spline_space(&b)
        .unwrap();
    assert!(projector.is_in_spline_space());
    let (q, report) = projector
        .project_positions(&q_hat, &[c[0]], &[c[k - 1]])
        .unwrap();
    assert_eq!(
        report.iterations, 0,
        "no limit is active: no interior point"
    );
    for (a, e) in q.iter().zip(&q_hat) {
        assert!((a - e).abs() < 1e-9, "{a} against {e}");
    }
}

#[test]
fn the_coefficient_projection_meets_the_grid_limits_with_a_spline() {
    let (len, k, p) = (256, 32, 3);
    let b = basis(k, p, len);
    let layout = MotionLayout::new(len, 2).unwrap();
    let h = layout.du();
    // Velocity and acceleration limits well below what the wavy motions need.
    let limits = Limits::uniform(2, -1.0, 1.0, 3.0, 60.0).unwrap();
    let (s, g) = ([-0.5, 0.4], [0.6, -0.3]);
    let q_hat: Vec<f64> = {
        let a = wavy(len, s[0], g[0], 0.15);
        let b = wavy(len, s[1], g[1], -0.1);
        a.iter().zip(&b).flat_map(|(x, y)| [*x, *y]).collect()
    };
    for tracking in [
        StateTracking::default(),
        StateTracking::from_channel_scales(1.0, 1.6, 18.0),
    ] {
        let grid = Projector::new(layout, limits.clone())
            .unwrap()
            .with_tracking(tracking)
            .unwrap();
        let spline = grid.clone().in_spline_space(&b).unwrap();
        assert_eq!(spline.tracking(), tracking, "the tracking is kept");
        let (_, rg) = grid.project_positions(&q_hat, &s, &g).unwrap();
        let (qs, rs) = spline.project_positions(&q_hat, &s, &g).unwrap();
        assert!(rs.before.max() > 0.0, "the input violates the limits");
        assert_eq!(rs.after.max(), 0.0, "{:?}", rs.after);
        assert_eq!(rg.after.max(), 0.0);
        // Restricting the variables to the spline space cannot bring the motion closer.
        assert!(
            rs.distance >= rg.distance - 1e-9,
            "{} < {}",
            rs.distance,
            rg.distance
        );
        for j in 0..2 {
            let col: Vec<f64> = qs.iter().skip(j).step_by(2).copied().collect();
            assert_eq!(col[0], s[j]);
            assert_eq!(col[len - 1], g[j]);
            // The result is a spline of the basis: its least-squares fit reproduces it.
            let mut motion = vec![0.0f32; layout.width()];
            let one = MotionLayout::new(len, 1).unwrap();
            for (l, v) in col.iter().enumerate() {
                motion[one.index(l, xflowmp_motion::Channel::Position, 0)] = *v as f32;
            }
            let fit = b
                .fit(&one, &motion[..one.width()], &[s[j] as f32], &[g[j] as f32])
                .unwrap();
            let c: Vec<f64> = fit.iter().map(|&v| v as f64).collect();
            for (a, e) in spline_positions(&b, &c).iter().zip(&col) {
                assert!((a - e).abs() < 1e-5, "{a} against {e}");
            }
            // And it meets the velocity limit under the grid's own differences.
            let v = diff::first_derivative(&col, h);
            assert!(v.iter().all(|v| v.abs() <= 3.0 + 1e-9));
        }
    }
}

#[test]
fn a_basis_of_another_horizon_is_refused() {
    let layout = MotionLayout::new(64, 1).unwrap();
    let projector =
        Projector::new(layout, Limits::uniform(1, -1.0, 1.0, 5.0, 50.0).unwrap()).unwrap();
    assert!(matches!(
        projector.in_spline_space(&basis(16, 3, 100)),
        Err(LimitsError::ShapeMismatch { .. })
    ));
}
