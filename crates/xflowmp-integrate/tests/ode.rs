//! ODE solvers against closed-form solutions: observed orders, tolerance tracking, snapshots,
//! hooks and statistics.

use xflowmp_integrate::prelude::*;
use xflowmp_integrate::{solve_fixed, solve_tsit45};

/// `dx_j/ds = cos(s)·x_j + a_j·s`: non-autonomous, every component a different `a_j`.
/// Solution with `x(0) = x0`: `x(s) = e^{sin s}(x0 + a ∫₀ˢ u e^{−sin u} du)`; we use `a = 0` for
/// the order tests (closed form `x0·e^{sin s}`) and a rotating linear system below.
fn growth(s: f64, x: &[f64], dx: &mut [f64]) -> Result<(), FieldError> {
    for (d, v) in dx.iter_mut().zip(x) {
        *d = s.cos() * v;
    }
    Ok(())
}

fn growth_exact(s: f64, x0: &[f64]) -> Vec<f64> {
    x0.iter().map(|v| v * s.sin().exp()).collect()
}

/// A rotation `ẋ = ω J x` in each pair of components: `x(s) = R(ωs) x0`.
fn rotation(_s: f64, x: &[f64], dx: &mut [f64]) -> Result<(), FieldError> {
    for (d, v) in dx.chunks_exact_mut(2).zip(x.chunks_exact(2)) {
        d[0] = -3.0 * v[1];
        d[1] = 3.0 * v[0];
    }
    Ok(())
}

fn rotation_exact(s: f64, x0: &[f64]) -> Vec<f64> {
    let (c, si) = ((3.0 * s).cos(), (3.0 * s).sin());
    x0.chunks_exact(2)
        .flat_map(|v| [c * v[0] - si * v[1], si * v[0] + c * v[1]])
        .collect()
}

fn max_err(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// Least-squares slope of log(error) against log(h).
fn observed_order(ns: &[usize], errs: &[f64]) -> f64 {
    let pts: Vec<(f64, f64)> = ns
        .iter()
        .zip(errs)
        .map(|(n, e)| ((1.0 / *n as f64).ln(), e.ln()))
        .collect();
    let m = pts.len() as f64;
    let (mx, my) = (
        pts.iter().map(|p| p.0).sum::<f64>() / m,
        pts.iter().map(|p| p.1).sum::<f64>() / m,
    );
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx) * (p.0 - mx)).sum();
    sxy / sxx
}

fn order_of(method: FixedMethod, ns: &[usize]) -> (f64, f64) {
    let x0 = [1.0, -0.5, 2.0, 0.25];
    let mut eg = Vec::new();
    let mut er = Vec::new();
    for &n in ns {
        let sol = solve_fixed(
            method,
            n,
            &mut growth,
            &x0,
            (0.0, 2.0),
            RunOptions::default(),
        )
        .unwrap();
        assert_eq!(sol.stats.field_evals, n * method.stages());
        assert_eq!(sol.stats.accepted_steps, n);
        eg.push(max_err(&sol.state, &growth_exact(2.0, &x0)));
        let sol = solve_fixed(
            method,
            n,
            &mut rotation,
            &x0,
            (0.0, 1.0),
            RunOptions::default(),
        )
        .unwrap();
        er.push(max_err(&sol.state, &rotation_exact(1.0, &x0)));
    }
    (observed_order(ns, &eg), observed_order(ns, &er))
}

#[test]
fn euler_is_first_order() {
    let (a, b) = order_of(FixedMethod::Euler, &[64, 128, 256, 512]);
    assert!((a - 1.0).abs() < 0.1 && (b - 1.0).abs() < 0.1, "{a} {b}");
}

#[test]
fn heun_is_second_order() {
    let (a, b) = order_of(FixedMethod::Heun, &[32, 64, 128, 256]);
    assert!((a - 2.0).abs() < 0.1 && (b - 2.0).abs() < 0.1, "{a} {b}");
}

#[test]
fn rk4_is_fourth_order() {
    let (a, b) = order_of(FixedMethod::Rk4, &[8, 16, 32, 64]);
    eprintln!("rk4 observed orders {a:.3} {b:.3}");
    assert!((a - 4.0).abs() < 0.2 && (b - 4.0).abs() < 0.2, "{a} {b}");
}

#[test]
fn one_euler_step_by_hand() {
    // x' = cos(s) x from s = 0.5, x = 2, h = 0.25: x1 = 2 + 0.25·cos(0.5)·2
    let sol = solve_fixed(
        FixedMethod::Euler,
        1,
        &mut growth,
        &[2.0],
        (0.5, 0.75),
        RunOptions::default(),
    )
    .unwrap();
    assert_eq!(sol.state[0], 2.0 + 0.25 * 0.5f64.cos() * 2.0);
}

#[test]
fn f32_state_converges_too() {
    let mut f = |s: f64, x: &[f32], dx: &mut [f32]| -> Result<(), FieldError> {
        for (d, v) in dx.iter_mut().zip(x) {
            *d = s.cos() as f32 * v;
        }
        Ok(())
    };
    let sol = solve_fixed(
        FixedMethod::Rk4,
        20,
        &mut f,
        &[1.0f32; 100],
        (0.0, 2.0),
        RunOptions::default(),
    )
    .unwrap();
    let exact = 2.0f64.sin().exp();
    for v in &sol.state {
        assert!((*v as f64 - exact).abs() < 1e-5, "{v} {exact}");
    }
    let sol = solve_tsit45(
        &Tsit45Settings {
            rtol: 1e-6,
            atol: 1e-6,
            max_steps: 1000,
        },
        &mut f,
        &[1.0f32; 100],
        (0.0, 2.0),
        RunOptions::default(),
    )
    .unwrap();
    for v in &sol.state {
        assert!((*v as f64 - exact).abs() < 1e-4, "{v} {exact}");
    }
}

#[test]
fn tsit45_error_tracks_tolerance() {
    let x0 = [1.0, -0.5, 2.0, 0.25];
    let mut prev = f64::INFINITY;
    let mut prev_evals = 0;
    for tol in [1e-3, 1e-5, 1e-7, 1e-9] {
        let set = Tsit45Settings {
            rtol: tol,
            atol: tol,
            max_steps: 100_000,
        };
        let sol =
            solve_tsit45(&set, &mut rotation, &x0, (0.0, 1.0), RunOptions::default()).unwrap();
        let err = max_err(&sol.state, &rotation_exact(1.0, &x0));
        let st = sol.stats;
        // FSAL: 2 calls to choose h0, then 6 per attempted step
        assert_eq!(
            st.field_evals,
            2 + 6 * (st.accepted_steps + st.rejected_steps),
            "{st:?}"
        );
        eprintln!("tsit45 tol {tol:e}: err {err:.3e}, {st:?}");
        assert!(err < 100.0 * tol, "tol {tol}: err {err}");
        assert!(err < prev / 10.0, "tol {tol}: err {err} vs previous {prev}");
        assert!(st.field_evals > prev_evals);
        prev = err;
        prev_evals = st.field_evals;
    }
}

#[test]
fn snapshots_follow_the_solution() {
    let x0 = [1.0, 0.0];
    let at = [0.5, 0.0, 1.0, 0.25];
    for config in [
        SolverConfig::Rk4 { steps: 40 },
        SolverConfig::Tsit45(Tsit45Settings {
            rtol: 1e-8,
            atol: 1e-8,
            max_steps: 10_000,
        }),
    ] {
        let opts = RunOptions {
            snapshots_at: &at,
            hook: None,
            ..Default::default()
        };
        let sol = integrate(&config, &mut rotation, None, &x0, (0.0, 1.0), 0, opts).unwrap();
        let times: Vec<f64> = sol.snapshots.iter().map(|s| s.s).collect();
        assert_eq!(times, vec![0.0, 0.25, 0.5, 1.0]);
        for snap in &sol.snapshots {
            let e = max_err(&snap.state, &rotation_exact(snap.s, &x0));
            assert!(e < 1e-5, "{config:?} at {}: {e}", snap.s);
        }
        assert_eq!(sol.snapshots[3].state, sol.state);
    }
}

#[test]
fn snapshots_between_grid_points_are_linear_interpolants() {
    let x0 = [1.0];
    let opts = RunOptions {
        snapshots_at: &[0.3],
        hook: None,
        ..Default::default()
    };
    let sol = solve_fixed(FixedMethod::Euler, 2, &mut growth, &x0, (0.0, 1.0), opts).unwrap();
    // grid 0, 0.5, 1: x(0.5) = 1 + 0.5 = 1.5; snapshot at 0.3 = 0.4·1 + 0.6·1.5
    assert!((sol.snapshots[0].state[0] - (0.4 + 0.6 * 1.5)).abs() < 1e-15);
}

#[test]
fn hook_constrains_every_step() {
    // x0' = -x0 and x1' = x0 coupled; the hook pins x0 = 1 (inpainting a start value).
    let mut f = |_s: f64, x: &[f64], dx: &mut [f64]| -> Result<(), FieldError> {
        dx[0] = -x[0];
        dx[1] = x[0];
        Ok(())
    };
    let mut seen = Vec::new();
    let mut hook = |s: f64, x: &mut [f64]| -> Result<(), FieldError> {
        seen.push(s);
        x[0] = 1.0;
        Ok(())
    };
    let sol = solve_fixed(
        FixedMethod::Euler,
        10,
        &mut f,
        &[1.0, 0.0],
        (0.0, 1.0),
        RunOptions {
            snapshots_at: &[],
            hook: Some(&mut hook),
            ..Default::default()
        },
    )
    .unwrap();
    // with x0 held at 1, every Euler step adds h·1 to x1
    assert_eq!(sol.state[0], 1.0);
    assert!((sol.state[1] - 1.0).abs() < 1e-12);
    assert_eq!(sol.stats.hook_calls, 10);
    assert_eq!(seen.len(), 10);
    assert_eq!(*seen.last().unwrap(), 1.0);

    // Tsit45: the hook runs after every accepted step and costs one extra call each (FSAL)
    let mut count = 0usize;
    let mut hook = |_s: f64, x: &mut [f64]| -> Result<(), FieldError> {
        count += 1;
        x[0] = 1.0;
        Ok(())
    };
    let set = Tsit45Settings {
        rtol: 1e-8,
        atol: 1e-8,
        max_steps: 10_000,
    };
    let sol = solve_tsit45(
        &set,
        &mut f,
        &[1.0, 0.0],
        (0.0, 1.0),
        RunOptions {
            snapshots_at: &[],
            hook: Some(&mut hook),
            ..Default::default()
        },
    )
    .unwrap();
    let st = sol.stats;
    assert_eq!(sol.state[0], 1.0);
    // x0 is reset to 1 at every step start, so x1 grows at rate ≈ 1 (≥ e^{-h} within steps)
    assert!(
        sol.state[1] > 0.9 && sol.state[1] <= 1.0 + 1e-9,
        "{}",
        sol.state[1]
    );
    assert_eq!(st.hook_calls, st.accepted_steps);
    assert_eq!(
        st.field_evals,
        2 + 6 * (st.accepted_steps + st.rejected_steps) + (st.accepted_steps - 1)
    );

    assert_eq!(count, st.accepted_steps);
}

#[test]
fn a_hook_that_changes_nothing_changes_nothing() {
    let x0 = [1.0, -0.5];
    let set = Tsit45Settings {
        rtol: 1e-6,
        atol: 1e-6,
        max_steps: 10_000,
    };
    let plain = solve_tsit45(&set, &mut rotation, &x0, (0.0, 1.0), RunOptions::default()).unwrap();
    let mut noop = |_s: f64, _x: &mut [f64]| -> Result<(), FieldError> { Ok(()) };
    let hooked = solve_tsit45(
        &set,
        &mut rotation,
        &x0,
        (0.0, 1.0),
        RunOptions {
            snapshots_at: &[],
            hook: Some(&mut noop),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(plain.state, hooked.state);
    assert_eq!(plain.stats.accepted_steps, hooked.stats.accepted_steps);
}

#[test]
fn config_round_trips_through_json() {
    let configs = [
        SolverConfig::Euler { steps: 3 },
        SolverConfig::Heun { steps: 4 },
        SolverConfig::Rk4 { steps: 10 },
        SolverConfig::Tsit45(Tsit45Settings::default()),
        SolverConfig::EulerMaruyama { steps: 100 },
        SolverConfig::StochasticHeun(AdaptiveSdeSettings::default()),
    ];
    for c in configs {
        let j = serde_json::to_string(&c).unwrap();
        assert!(j.contains(&format!("\"solver\":\"{}\"", c.name())), "{j}");
        let back: SolverConfig = serde_json::from_str(&j).unwrap();
        assert_eq!(back, c);
    }
    let c: SolverConfig = serde_json::from_str(r#"{"solver":"rk4","steps":7}"#).unwrap();
    assert_eq!(c, SolverConfig::Rk4 { steps: 7 });
    assert!(serde_json::from_str::<SolverConfig>(r#"{"solver":"rk5","steps":7}"#).is_err());
}

#[test]
fn integrate_dispatches_to_the_same_solver() {
    let x0 = [1.0, -0.5];
    for (config, method, n) in [
        (SolverConfig::Euler { steps: 7 }, FixedMethod::Euler, 7),
        (SolverConfig::Heun { steps: 5 }, FixedMethod::Heun, 5),
        (SolverConfig::Rk4 { steps: 3 }, FixedMethod::Rk4, 3),
    ] {
        let a = integrate(
            &config,
            &mut rotation,
            None,
            &x0,
            (0.0, 1.0),
            9,
            RunOptions::default(),
        )
        .unwrap();
        let b = solve_fixed(
            method,
            n,
            &mut rotation,
            &x0,
            (0.0, 1.0),
            RunOptions::default(),
        )
        .unwrap();
        assert_eq!(a.state, b.state);
        assert_eq!(a.stats, b.stats);
    }
}
