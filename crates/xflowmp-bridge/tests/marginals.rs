//! Which sampling SDE keeps the bridge's marginals (design §3)?
//!
//! A linear-Gaussian case: x0 ~ N(0, 1), x1 ~ N(m1, v1), independent coupling, linear mean path,
//! Brownian-bridge noise σ_s = g √(s(1−s)). The marginals p_s are Gaussian, so the marginal drift
//! u(x, s) = E[u | x_s = x] and score ∇log p_s(x) = E[−ε/σ_s | x_s = x] are affine in x. At every
//! step we fit them by least squares to the bridge's own conditional targets (what a network
//! learns), then push an ensemble from s = 0 to s = 1 with
//!
//! * the probability-flow ODE     dx = u ds,
//! * the SDE                      dx = (u + ½g² ∇log p) ds + g dW,
//! * the paper's Algorithm 1      dx = (u − ½g² ∇log p) ds (no noise),
//!
//! and compare the ensemble's mean and variance with the data's. The first two reproduce
//! (m1, v1); the third inflates the variance by at least g²: its variance obeys
//! dv/ds = v̇_s + g² v/v_s ≥ v̇_s + g² while v ≥ v_s (Fokker–Planck: ∂p = −∇·(p u) + ½g² Δp for the
//! bridge's own density, not the bridge's ∂p = −∇·(p u)).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use xflowmp_bridge::prelude::*;
use xflowmp_motion::MotionLayout;

const M1: f64 = 2.0;
const V1: f64 = 0.25;
const G: f64 = 1.0;

/// Least-squares line y ≈ a + b x.
fn fit(x: &[f64], y: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let sxx: f64 = x.iter().map(|a| (a - mx) * (a - mx)).sum();
    let b = sxy / sxx;
    (my - b * mx, b)
}

fn moments(x: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let m = x.iter().sum::<f64>() / n;
    (
        m,
        x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / (n - 1.0),
    )
}

#[derive(Clone, Copy, PartialEq)]
enum Form {
    Ode,
    Sde,
    PaperAlgorithm1,
}

fn simulate(form: Form, seed: u64) -> (f64, f64) {
    let bridge = Bridge {
        coupling: Coupling::Independent,
        path: MeanPath::Linear,
        noise: NoiseSchedule::BrownianBridge { sigma: G },
        score_head: true,
        field_param: xflowmp_bridge::FieldParam::Velocity,
        coupling_scope: xflowmp_bridge::CouplingScope::Batch,
    };
    // One scalar coordinate: the smallest layout, with the other channels ignored.
    let lay = MotionLayout::new(2, 1).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (steps, regress_n, particles) = (200, 4000, 20_000);
    let h = 1.0 / steps as f64;
    let mut x: Vec<f64> = (0..particles).map(|_| rng.sample(StandardNormal)).collect();
    let mut xs = vec![0.0; regress_n];
    let mut us = vec![0.0; regress_n];
    let mut scores = vec![0.0; regress_n];
    for n in 0..steps {
        let s = (n as f64 + 0.5) * h;
        for k in 0..regress_n {
            let mut x0 = [0.0; 6];
            let mut x1 = [0.0; 6];
            let mut eps = [0.0; 6];
            x0[0] = rng.sample(StandardNormal);
            x1[0] = M1 + V1.sqrt() * rng.sample::<f64, _>(StandardNormal);
            eps[0] = rng.sample(StandardNormal);
            let t = bridge.sample_at(&lay, s, &x0, &x1, &eps).unwrap();
            xs[k] = t.x_s[0];
            us[k] = t.drift[0];
            scores[k] = t.score.unwrap()[0];
        }
        let (ua, ub) = fit(&xs, &us);
        let (sa, sb) = fit(&xs, &scores);
        for xi in x.iter_mut() {
            let u = ua + ub * *xi;
            let score = sa + sb * *xi;
            *xi += match form {
                Form::Ode => u * h,
                Form::Sde => {
                    (u + 0.5 * G * G * score) * h
                        + G * h.sqrt() * rng.sample::<f64, _>(StandardNormal)
                }
                Form::PaperAlgorithm1 => (u - 0.5 * G * G * score) * h,
            };
        }
    }
    moments(&x)
}

#[test]
fn ode_and_sde_keep_the_marginals_the_paper_form_does_not() {
    let (m_ode, v_ode) = simulate(Form::Ode, 1);
    let (m_sde, v_sde) = simulate(Form::Sde, 2);
    let (m_alg, v_alg) = simulate(Form::PaperAlgorithm1, 3);
    eprintln!("ODE ({m_ode:.4}, {v_ode:.4})  SDE ({m_sde:.4}, {v_sde:.4})  Alg.1 ({m_alg:.4}, {v_alg:.4})  target ({M1}, {V1})");
    for (name, m, v) in [("ODE", m_ode, v_ode), ("SDE", m_sde, v_sde)] {
        assert!((m - M1).abs() < 0.03, "{name} mean {m}");
        assert!((v - V1).abs() < 0.03, "{name} variance {v}");
    }
    // Same mean (the extra drift is odd about it), variance inflated by at least g².
    assert!((m_alg - M1).abs() < 0.05, "Algorithm 1 mean {m_alg}");
    assert!(
        v_alg > V1 + 0.9 * G * G,
        "Algorithm 1 variance {v_alg} should be inflated by ≥ g²"
    );
}
