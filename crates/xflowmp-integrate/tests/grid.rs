//! `TimeGrid`: its points, first-order convergence of Euler on a power grid, the stiff noise
//! decay of XFlowMP's order-3 path that motivates it (hand-computed), and its rejection by the
//! adaptive solvers.

use approx::assert_relative_eq;
use proptest::prelude::*;
use xflowmp_integrate::prelude::*;
use xflowmp_integrate::{solve_fixed, solve_stochastic_heun, solve_tsit45};

/// The noise weight of XFlowMP's order-3 position path, `a(s) = 1 − s³`, as an ODE:
/// `da/ds = −3s²/(1 − s³) · a`, so `a(0) = 1` ends at `a(1) = 0`.
fn order3_noise(s: f64, x: &[f64], dx: &mut [f64]) -> Result<(), FieldError> {
    for (d, v) in dx.iter_mut().zip(x) {
        *d = -3.0 * s * s / (1.0 - s * s * s) * v;
    }
    Ok(())
}

fn euler(grid: TimeGrid, steps: usize, s_range: (f64, f64), x0: f64) -> f64 {
    let opts = RunOptions {
        time_grid: grid,
        ..Default::default()
    };
    let mut f = order3_noise;
    solve_fixed(FixedMethod::Euler, steps, &mut f, &[x0], s_range, opts)
        .unwrap()
        .state[0]
}

#[test]
fn one_euler_step_to_the_data_end_leaves_a_share_of_the_order3_noise() {
    // From s = 0.9 (a = 0.271) one step of h = 0.1: 0.271 − 0.1·3·0.81 = 0.028 = (1 − s)²(1 + 2s).
    let left = euler(TimeGrid::Uniform, 1, (0.9, 1.0), 1.0 - 0.9f64.powi(3));
    assert_relative_eq!(left, 0.1f64.powi(2) * 2.8, epsilon = 1e-12);
}

#[test]
fn a_power_grid_removes_the_order3_noise_that_equal_steps_leave() {
    let uniform = euler(TimeGrid::Uniform, 10, (0.0, 1.0), 1.0);
    let power = euler(TimeGrid::Power { rho: 3.0 }, 10, (0.0, 1.0), 1.0);
    // Equal steps: the last one alone leaves (0.1)²·2.8 of a(0.9)'s share.
    assert!(uniform > 0.01, "uniform leaves {uniform}");
    assert!(
        power.abs() < uniform / 10.0,
        "power {power} against uniform {uniform}"
    );
}

#[test]
fn grid_points() {
    let (s0, s1) = (1e-5, 1.0 - 1e-5);
    for n in [1, 2, 7, 10] {
        for i in 0..=n {
            let u = TimeGrid::Uniform.point(s0, s1, i, n);
            let expect = if i == n {
                s1
            } else {
                s0 + (s1 - s0) * (i as f64 / n as f64)
            };
            assert_eq!(u, expect, "uniform point {i} of {n}");
        }
        let p = TimeGrid::Power { rho: 2.0 };
        assert_eq!(p.point(s0, s1, 0, n), s0);
        assert_eq!(p.point(s0, s1, n, n), s1);
        let last = s1 - p.point(s0, s1, n - 1, n);
        assert_relative_eq!(last, (s1 - s0) / (n * n) as f64, max_relative = 1e-9);
    }
    assert_relative_eq!(
        TimeGrid::Power { rho: 1.0 }.point(0.0, 1.0, 3, 10),
        TimeGrid::Uniform.point(0.0, 1.0, 3, 10),
        epsilon = 1e-15
    );
}

#[test]
fn bad_exponents_are_rejected() {
    for rho in [0.5, 0.0, -1.0, f64::NAN, f64::INFINITY] {
        let opts = RunOptions {
            time_grid: TimeGrid::Power { rho },
            ..Default::default()
        };
        let mut f = order3_noise;
        let e = solve_fixed(FixedMethod::Euler, 4, &mut f, &[1.0], (0.0, 0.5), opts).unwrap_err();
        assert!(
            matches!(e, IntegrateError::InvalidSetting { .. }),
            "ρ {rho}: {e}"
        );
    }
}

#[test]
fn adaptive_solvers_reject_a_grid() {
    let grid = TimeGrid::Power { rho: 2.0 };
    let mut f = order3_noise;
    let opts = RunOptions {
        time_grid: grid,
        ..Default::default()
    };
    let e = solve_tsit45(&Tsit45Settings::default(), &mut f, &[1.0], (0.0, 0.5), opts).unwrap_err();
    assert!(
        matches!(e, IntegrateError::GridOfAdaptiveSolver { solver: "tsit45" }),
        "{e}"
    );
    let mut g = ScalarDiffusion(|_s: f64| 0.1);
    let mut path = BrownianPath::new(1, 0.0, 3);
    let opts = RunOptions {
        time_grid: grid,
        ..Default::default()
    };
    let e = solve_stochastic_heun(
        &AdaptiveSdeSettings::default(),
        &mut f,
        &mut g,
        &[1.0],
        (0.0, 0.5),
        &mut path,
        opts,
    )
    .unwrap_err();
    assert!(
        matches!(e, IntegrateError::GridOfAdaptiveSolver { .. }),
        "{e}"
    );
}

#[test]
fn grid_serde() {
    let g: TimeGrid = serde_json::from_str(r#"{"kind":"power","rho":3.0}"#).unwrap();
    assert_eq!(g, TimeGrid::Power { rho: 3.0 });
    assert_eq!(
        serde_json::to_string(&TimeGrid::Uniform).unwrap(),
        r#"{"kind":"uniform"}"#
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    /// Euler stays first order on a power grid: doubling the steps halves the error of
    /// `dx/ds = cos(s)·x` (exact `x0·e^{sin s}`) to within 10 %.
    #[test]
    fn euler_is_first_order_on_a_power_grid(rho in 1.0f64..4.0, x0 in 0.5f64..2.0) {
        let opts = |g| RunOptions { time_grid: g, ..Default::default() };
        let mut growth = |s: f64, x: &[f64], dx: &mut [f64]| -> Result<(), FieldError> {
            dx[0] = s.cos() * x[0];
            Ok(())
        };
        let exact = x0 * 1f64.sin().exp();
        let grid = TimeGrid::Power { rho };
        let e1 = (solve_fixed(FixedMethod::Euler, 200, &mut growth, &[x0], (0.0, 1.0), opts(grid)).unwrap().state[0] - exact).abs();
        let e2 = (solve_fixed(FixedMethod::Euler, 400, &mut growth, &[x0], (0.0, 1.0), opts(grid)).unwrap().state[0] - exact).abs();
        prop_assert!((e1 / e2 - 2.0).abs() < 0.2, "ρ {rho}: errors {e1} → {e2}");
    }
}
