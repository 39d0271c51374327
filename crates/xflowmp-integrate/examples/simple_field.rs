//! Integrates a simple field with every solver and prints the error against the closed form.
//!
//! The field transports a batch of 2-D points along `dx/ds = A x` with `A` a rotation plus
//! contraction, `x(s) = e^{−s}·R(2s)·x0`; the SDE solvers add `σ dW` with small σ, so their
//! error is dominated by the noise (≈ σ·√(∫e^{−2(1−u)}du)).
//!
//! Run: `cargo run -p xflowmp-integrate --release --example simple_field`.

use xflowmp_integrate::prelude::*;

fn field(_s: f64, x: &[f32], dx: &mut [f32]) -> Result<(), FieldError> {
    for (d, p) in dx.chunks_exact_mut(2).zip(x.chunks_exact(2)) {
        d[0] = -p[0] - 2.0 * p[1];
        d[1] = 2.0 * p[0] - p[1];
    }
    Ok(())
}

fn exact(s: f64, x0: &[f32]) -> Vec<f32> {
    let (c, sn, k) = ((2.0 * s).cos(), (2.0 * s).sin(), (-s).exp());
    x0.chunks_exact(2)
        .flat_map(|p| {
            let (a, b) = (p[0] as f64, p[1] as f64);
            [(k * (c * a - sn * b)) as f32, (k * (sn * a + c * b)) as f32]
        })
        .collect()
}

fn main() -> Result<(), IntegrateError> {
    let batch = 25;
    let x0: Vec<f32> = (0..2 * batch).map(|i| ((i as f32) * 0.7).sin()).collect();
    let truth = exact(1.0, &x0);
    let configs = [
        SolverConfig::Euler { steps: 50 },
        SolverConfig::Heun { steps: 10 },
        SolverConfig::Rk4 { steps: 10 },
        SolverConfig::Tsit45(Tsit45Settings::default()),
        SolverConfig::EulerMaruyama { steps: 50 },
        SolverConfig::StochasticHeun(AdaptiveSdeSettings::default()),
    ];
    for cfg in configs {
        let mut noise = ScalarDiffusion(|_s| 0.01);
        let diffusion: Option<&mut dyn Diffusion<f32>> = if cfg.is_stochastic() {
            Some(&mut noise)
        } else {
            None
        };
        let opts = RunOptions {
            snapshots_at: &[0.5],
            hook: None,
            ..Default::default()
        };
        let sol = integrate(&cfg, &mut field, diffusion, &x0, (0.0, 1.0), 42, opts)?;
        let err = sol
            .state
            .iter()
            .zip(&truth)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        let mid = exact(0.5, &x0);
        let mid_err = sol.snapshots[0]
            .state
            .iter()
            .zip(&mid)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        let st = sol.stats;
        println!(
            "{:>16}: max error {err:.2e} (at s=0.5: {mid_err:.2e}); {} field calls, {} accepted, {} rejected",
            cfg.name(),
            st.field_evals,
            st.accepted_steps,
            st.rejected_steps
        );
    }
    Ok(())
}
