//! SDE solvers: Ornstein–Uhlenbeck moments against closed form, strong order of Euler–Maruyama
//! on geometric Brownian motion, tolerance control of the adaptive scheme, reproducibility.
//!
//! Monte Carlo paths are the components of one state vector: the noise is diagonal, so
//! component `i` is an independent path.

use xflowmp_integrate::prelude::*;
use xflowmp_integrate::{solve_euler_maruyama, solve_stochastic_heun};

const THETA: f64 = 1.0;
const SIGMA: f64 = 0.8;
const X0: f64 = 1.5;

fn ou_drift(_s: f64, x: &[f64], dx: &mut [f64]) -> Result<(), FieldError> {
    for (d, v) in dx.iter_mut().zip(x) {
        *d = -THETA * v;
    }
    Ok(())
}

fn moments(x: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let m = x.iter().sum::<f64>() / n;
    let v = x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / (n - 1.0);
    (m, v)
}

/// OU at s = 1 from x0: mean x0 e^{−θ}, variance σ²(1 − e^{−2θ})/(2θ).
fn check_ou(x: &[f64], bias_allowance: f64, what: &str) {
    let n = x.len() as f64;
    let mean = X0 * (-THETA).exp();
    let var = SIGMA * SIGMA * (1.0 - (-2.0 * THETA).exp()) / (2.0 * THETA);
    let (m, v) = moments(x);
    // 4 standard errors of the Monte Carlo estimates, plus the scheme's O(h) bias
    let se_m = (var / n).sqrt();
    let se_v = var * (2.0 / (n - 1.0)).sqrt();
    assert!(
        (m - mean).abs() < 4.0 * se_m + bias_allowance * mean,
        "{what}: mean {m} vs {mean}"
    );
    assert!(
        (v - var).abs() < 4.0 * se_v + bias_allowance * var,
        "{what}: var {v} vs {var}"
    );
}

#[test]
fn euler_maruyama_matches_ou_moments() {
    let n = 20_000;
    let x0 = vec![X0; n];
    let mut g = ScalarDiffusion(|_s| SIGMA);
    let cfg = SolverConfig::EulerMaruyama { steps: 200 };
    let sol = integrate(
        &cfg,
        &mut ou_drift,
        Some(&mut g),
        &x0,
        (0.0, 1.0),
        42,
        RunOptions::default(),
    )
    .unwrap();
    assert_eq!(sol.stats.field_evals, 200);
    assert_eq!(sol.stats.diffusion_evals, 200);
    // EM's mean is x0 (1 − θh)^N: relative bias ≈ θ²h/2 = 0.25 %
    check_ou(&sol.state, 0.01, "euler-maruyama");
}

#[test]
fn adaptive_heun_matches_ou_moments() {
    let n = 20_000;
    let x0 = vec![X0; n];
    let mut g = ScalarDiffusion(|_s| SIGMA);
    let set = AdaptiveSdeSettings {
        rtol: 1e-3,
        atol: 1e-3,
        ..Default::default()
    };
    let mut path = BrownianPath::new(n, 0.0, 5);
    let sol = solve_stochastic_heun(
        &set,
        &mut ou_drift,
        &mut g,
        &x0,
        (0.0, 1.0),
        &mut path,
        RunOptions::default(),
    )
    .unwrap();
    let st = sol.stats;
    assert!(st.accepted_steps > 1);
    assert_eq!(
        st.field_evals,
        st.accepted_steps + 4 * (st.accepted_steps + st.rejected_steps)
    );
    check_ou(&sol.state, 0.005, "stochastic heun");
}

/// Geometric Brownian motion `dx = μx ds + σx dW`: `x(1) = x0 exp((μ − σ²/2) + σW(1))`.
struct Gbm(f64);

impl Diffusion<f64> for Gbm {
    fn eval(&mut self, _s: f64, x: &[f64], g: &mut [f64]) -> Result<(), FieldError> {
        for (g, v) in g.iter_mut().zip(x) {
            *g = self.0 * v;
        }
        Ok(())
    }
    fn is_additive(&self) -> bool {
        false
    }
}

#[test]
fn euler_maruyama_has_strong_order_one_half_on_gbm() {
    let (mu, sigma, n) = (0.5, 0.8, 4000);
    let x0 = vec![1.0; n];
    let mut drift = |_s: f64, x: &[f64], dx: &mut [f64]| -> Result<(), FieldError> {
        for (d, v) in dx.iter_mut().zip(x) {
            *d = mu * v;
        }
        Ok(())
    };
    let steps = [16usize, 32, 64, 128, 256];
    let mut errs = Vec::new();
    for (k, &m) in steps.iter().enumerate() {
        let mut path = BrownianPath::new(n, 0.0, 100 + k as u64);
        let sol = solve_euler_maruyama(
            m,
            &mut drift,
            &mut Gbm(sigma),
            &x0,
            (0.0, 1.0),
            &mut path,
            RunOptions::default(),
        )
        .unwrap();
        let mut w1 = vec![0.0; n];
        path.value_at(1.0, &mut w1).unwrap();
        let err = sol
            .state
            .iter()
            .zip(&w1)
            .map(|(x, w)| (x - ((mu - 0.5 * sigma * sigma) + sigma * w).exp()).abs())
            .sum::<f64>()
            / n as f64;
        errs.push(err);
    }
    let xs: Vec<f64> = steps.iter().map(|m| (1.0 / *m as f64).ln()).collect();
    let ys: Vec<f64> = errs.iter().map(|e| e.ln()).collect();
    let (mx, my) = (xs.iter().sum::<f64>() / 5.0, ys.iter().sum::<f64>() / 5.0);
    let slope = xs
        .iter()
        .zip(&ys)
        .map(|(x, y)| (x - mx) * (y - my))
        .sum::<f64>()
        / xs.iter().map(|x| (x - mx) * (x - mx)).sum::<f64>();
    eprintln!("EM on GBM: strong order {slope:.3}, errors {errs:?}");
    assert!(
        (slope - 0.5).abs() < 0.12,
        "strong order {slope}, errors {errs:?}"
    );
}

/// `x(s) = (1 + s) W(s) + sin(4s)` solves `dx = [(x − sin 4s)/(1 + s) + 4 cos 4s] ds + (1 + s) dW`,
/// so the exact endpoint needs only `W(1)`.
fn bridge_drift(s: f64, x: &[f64], dx: &mut [f64]) -> Result<(), FieldError> {
    for (d, v) in dx.iter_mut().zip(x) {
        *d = (v - (4.0 * s).sin()) / (1.0 + s) + 4.0 * (4.0 * s).cos();
    }
    Ok(())
}

#[test]
fn adaptive_sde_error_falls_with_tolerance() {
    let n = 2000;
    let x0 = vec![0.0; n];
    let mut prev_err = f64::INFINITY;
    let mut prev_evals = 0;
    for tol in [1e-1, 1e-2, 1e-3, 1e-4] {
        let mut errs = 0.0;
        let mut evals = 0;
        let mut rejected = 0;
        for seed in 0..3u64 {
            let set = AdaptiveSdeSettings {
                rtol: tol,
                atol: tol,
                max_steps: 100_000,
                ..Default::default()
            };
            let mut path = BrownianPath::new(n, 0.0, seed);
            let mut g = ScalarDiffusion(|s| 1.0 + s);
            let sol = solve_stochastic_heun(
                &set,
                &mut bridge_drift,
                &mut g,
                &x0,
                (0.0, 1.0),
                &mut path,
                RunOptions::default(),
            )
            .unwrap();
            let mut w1 = vec![0.0; n];
            path.value_at(1.0, &mut w1).unwrap();
            let exact: Vec<f64> = w1.iter().map(|w| 2.0 * w + 4.0f64.sin()).collect();
            errs += (sol
                .state
                .iter()
                .zip(&exact)
                .map(|(a, b)| (a - b) * (a - b))
                .sum::<f64>()
                / n as f64)
                .sqrt();
            evals += sol.stats.field_evals;
            rejected += sol.stats.rejected_steps;
        }
        let err = errs / 3.0;
        assert!(
            err < prev_err / 2.0,
            "tol {tol}: rms error {err} vs {prev_err}"
        );
        assert!(err < 20.0 * tol, "tol {tol}: rms error {err}");
        assert!(evals > prev_evals);
        eprintln!(
            "tol {tol:e}: rms error {err:.3e}, {evals} field calls, {rejected} rejected (3 seeds)"
        );
        prev_err = err;
        prev_evals = evals;
    }
}

#[test]
fn rejected_steps_keep_one_brownian_path() {
    // x-independent drift f = 50 cos(50 s) forces rejections; the noise part is exact, so
    // x(1) = x0 + sin(50) + σ W(1) up to the quadrature error of the drift.
    let n = 64;
    let x0 = vec![0.3; n];
    let mut f = |s: f64, _x: &[f64], dx: &mut [f64]| -> Result<(), FieldError> {
        dx.fill(50.0 * (50.0 * s).cos());
        Ok(())
    };
    let set = AdaptiveSdeSettings {
        rtol: 1e-6,
        atol: 1e-6,
        max_steps: 100_000,
        initial_step: 0.5,
        ..Default::default()
    };
    let mut path = BrownianPath::new(n, 0.0, 3);
    let sol = solve_stochastic_heun(
        &set,
        &mut f,
        &mut ScalarDiffusion(|_| 0.7),
        &x0,
        (0.0, 1.0),
        &mut path,
        RunOptions::default(),
    )
    .unwrap();
    assert!(sol.stats.rejected_steps > 0);
    let mut w1 = vec![0.0; n];
    path.value_at(1.0, &mut w1).unwrap();
    for (x, w) in sol.state.iter().zip(&w1) {
        assert!((x - (0.3 + 50.0f64.sin() + 0.7 * w)).abs() < 1e-4, "{x}");
    }
}

#[test]
fn seeds_reproduce_bit_for_bit() {
    let n = 500;
    let x0: Vec<f32> = (0..n).map(|i| (i as f32 * 0.37).sin()).collect();
    let mut f = |s: f64, x: &[f32], dx: &mut [f32]| -> Result<(), FieldError> {
        for (d, v) in dx.iter_mut().zip(x) {
            *d = -(v * v * v) + s as f32;
        }
        Ok(())
    };
    for cfg in [
        SolverConfig::EulerMaruyama { steps: 50 },
        SolverConfig::StochasticHeun(AdaptiveSdeSettings {
            rtol: 1e-3,
            atol: 1e-3,
            ..Default::default()
        }),
    ] {
        let run = |seed: u64, f: &mut dyn VectorField<f32>| {
            let mut g = ScalarDiffusion(|s: f64| 0.5 + s);
            let at = [0.5];
            integrate(
                &cfg,
                f,
                Some(&mut g),
                &x0,
                (0.0, 1.0),
                seed,
                RunOptions {
                    snapshots_at: &at,
                    hook: None,
                    ..Default::default()
                },
            )
            .unwrap()
        };
        let a = run(7, &mut f);
        let b = run(7, &mut f);
        let c = run(8, &mut f);
        assert_eq!(a.state, b.state, "{cfg:?}");
        assert_eq!(a.stats, b.stats);
        assert_eq!(a.snapshots, b.snapshots);
        assert_ne!(a.state, c.state);
        assert_eq!(a.snapshots[0].s, 0.5);
    }
}

#[test]
fn sde_hook_and_snapshots() {
    let n = 10;
    let x0 = vec![0.0; n];
    let mut calls = 0;
    let mut hook = |_s: f64, x: &mut [f64]| -> Result<(), FieldError> {
        calls += 1;
        x[0] = 2.0;
        Ok(())
    };
    let at = [0.25, 0.5];
    let set = AdaptiveSdeSettings::default();
    let mut path = BrownianPath::new(n, 0.0, 1);
    let sol = solve_stochastic_heun(
        &set,
        &mut ou_drift,
        &mut ScalarDiffusion(|_| 1.0),
        &x0,
        (0.0, 1.0),
        &mut path,
        RunOptions {
            snapshots_at: &at,
            hook: Some(&mut hook),
            ..Default::default()
        },
    )
    .unwrap();
    let st = sol.stats;
    assert_eq!(sol.state[0], 2.0);
    assert_eq!(st.hook_calls, st.accepted_steps);
    // the adaptive scheme stops exactly at snapshot times, after the hook
    assert_eq!(sol.snapshots.len(), 2);
    for (snap, t) in sol.snapshots.iter().zip(at) {
        assert_eq!(snap.s, t);
        assert_eq!(snap.state[0], 2.0);
    }

    assert_eq!(calls, st.accepted_steps);
}
