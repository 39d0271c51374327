//! Solver overhead next to a field call of network-like cost.
//!
//! The field is a two-layer linear map `dx = (x W₁) W₂` on a `25 × 1536` f32 state (batch 25 of
//! `L·3d = 1536`, the default network's batch and width), `W₁: 1536 × 640`, `W₂: 640 × 1536`,
//! single-threaded faer matmuls: ≈ 0.1 GFLOP, ≈ 2 ms a call here. The overhead printed after the
//! criterion runs is (solver wall time − time inside field calls) / time inside field calls, both
//! taken in the same run so that other load on the machine cancels.
//!
//! Run: `cargo bench -p xflowmp-integrate --bench overhead`.

use std::hint::black_box;
use std::time::Instant;

use faer::reborrow::{Reborrow, ReborrowMut};

use criterion::{criterion_group, Criterion};
use faer::{Accum, MatMut, MatRef, Par};
use xflowmp_integrate::prelude::*;
use xflowmp_integrate::{solve_fixed, solve_tsit45};

const B: usize = 25;
const W: usize = 1536;
const H: usize = 640;

struct DenseField {
    w1: Vec<f32>,
    w2: Vec<f32>,
    hidden: Vec<f32>,
}

impl DenseField {
    fn new() -> Self {
        // a contraction-ish map with entries ~ ±0.5/√W so the state stays O(1)
        let scale = 0.5 / (W as f32).sqrt();
        let w1 = (0..W * H)
            .map(|i| scale * (((i * 7919) % 1000) as f32 / 500.0 - 1.0))
            .collect();
        let w2 = (0..H * W)
            .map(|i| scale * (((i * 104_729) % 1000) as f32 / 500.0 - 1.0))
            .collect();
        Self {
            w1,
            w2,
            hidden: vec![0.0; B * H],
        }
    }
}

impl VectorField<f32> for DenseField {
    fn eval(&mut self, _s: f64, x: &[f32], dx: &mut [f32]) -> Result<(), FieldError> {
        let x = MatRef::from_row_major_slice(x, B, W);
        let w1 = MatRef::from_row_major_slice(&self.w1, W, H);
        let w2 = MatRef::from_row_major_slice(&self.w2, H, W);
        let mut h = MatMut::from_row_major_slice_mut(&mut self.hidden, B, H);
        faer::linalg::matmul::matmul(h.rb_mut(), Accum::Replace, x, w1, 1.0, Par::Seq);
        let d = MatMut::from_row_major_slice_mut(dx, B, W);
        faer::linalg::matmul::matmul(d, Accum::Replace, h.rb(), w2, 1.0, Par::Seq);
        Ok(())
    }
}

fn x0() -> Vec<f32> {
    (0..B * W).map(|i| ((i as f32) * 0.013).sin()).collect()
}

fn tsit() -> Tsit45Settings {
    Tsit45Settings {
        rtol: 1e-3,
        atol: 1e-3,
        max_steps: 1000,
    }
}

fn bench(c: &mut Criterion) {
    let mut field = DenseField::new();
    let x = x0();
    let mut dx = vec![0.0f32; B * W];
    let mut g = c.benchmark_group("overhead");
    g.sample_size(10);
    g.bench_function("field_call", |b| {
        b.iter(|| field.eval(0.5, black_box(&x), &mut dx).unwrap())
    });
    g.bench_function("rk4_10_steps", |b| {
        b.iter(|| {
            solve_fixed(
                FixedMethod::Rk4,
                10,
                &mut field,
                black_box(&x),
                (0.0, 1.0),
                RunOptions::default(),
            )
            .unwrap()
        })
    });
    g.bench_function("tsit45_rtol1e-3", |b| {
        b.iter(|| {
            solve_tsit45(
                &tsit(),
                &mut field,
                black_box(&x),
                (0.0, 1.0),
                RunOptions::default(),
            )
            .unwrap()
        })
    });
    g.finish();
}

/// A field that accumulates the wall time spent inside its calls, so the solver's own time is
/// measured in the same run (robust to other load on the machine).
struct Timed<F> {
    inner: F,
    inside: f64,
}

impl<F: VectorField<f32> + ?Sized> VectorField<f32> for Timed<&mut F> {
    fn eval(&mut self, s: f64, x: &[f32], dx: &mut [f32]) -> Result<(), FieldError> {
        let t = Instant::now();
        let r = self.inner.eval(s, x, dx);
        self.inside += t.elapsed().as_secs_f64();
        r
    }
}

/// Median over `reps` runs of (total time, time inside the field, field calls).
fn overhead(
    name: &str,
    reps: usize,
    field: &mut Timed<&mut DenseField>,
    mut run: impl FnMut(&mut Timed<&mut DenseField>) -> usize,
) {
    let mut ratios = Vec::new();
    let mut totals = Vec::new();
    let mut evals = 0;
    for _ in 0..reps {
        field.inside = 0.0;
        let t = Instant::now();
        evals = run(field);
        let total = t.elapsed().as_secs_f64();
        ratios.push((total - field.inside) / field.inside);
        totals.push(total);
    }
    ratios.sort_by(f64::total_cmp);
    totals.sort_by(f64::total_cmp);
    println!(
        "{name}: {:.1} ms total for {evals} field calls ({:.2} ms a call), solver overhead {:.2} % (median of {reps})",
        totals[reps / 2] * 1e3,
        totals[reps / 2] * 1e3 / evals as f64,
        100.0 * ratios[reps / 2]
    );
}

/// The solver's own cost per field call in absolute terms: a nearly free field (`dx = −x`) on
/// the same state, time minus time inside the field.
fn own_cost(reps: usize) {
    let x = x0();
    let mut cheap = |_s: f64, x: &[f32], dx: &mut [f32]| -> Result<(), FieldError> {
        for (d, v) in dx.iter_mut().zip(x) {
            *d = -*v;
        }
        Ok(())
    };
    let tsit = |tol: f64| {
        SolverConfig::Tsit45(Tsit45Settings {
            rtol: tol,
            atol: tol,
            max_steps: 1000,
        })
    };
    let cases: [(&str, SolverConfig); 6] = [
        ("rk4 x10", SolverConfig::Rk4 { steps: 10 }),
        ("tsit45 1e-3", tsit(1e-3)),
        ("tsit45 1e-5", tsit(1e-5)),
        ("tsit45 1e-7", tsit(1e-7)),
        (
            "euler-maruyama x40",
            SolverConfig::EulerMaruyama { steps: 40 },
        ),
        (
            "stochastic heun",
            SolverConfig::StochasticHeun(AdaptiveSdeSettings::default()),
        ),
    ];
    for (name, cfg) in cases {
        let mut f = Timed {
            inner: &mut cheap,
            inside: 0.0,
        };
        let mut per_call = Vec::new();
        let mut evals = 0;
        for _ in 0..reps {
            f.inside = 0.0;
            let mut g = ScalarDiffusion(|_| 0.1);
            let d: Option<&mut dyn Diffusion<f32>> = if cfg.is_stochastic() {
                Some(&mut g)
            } else {
                None
            };
            let t = Instant::now();
            let sol = integrate(&cfg, &mut f, d, &x, (0.0, 1.0), 1, RunOptions::default()).unwrap();
            evals = sol.stats.field_evals;
            per_call.push((t.elapsed().as_secs_f64() - f.inside) / evals as f64);
        }
        per_call.sort_by(f64::total_cmp);
        println!(
            "{name}: solver's own time {:.1} µs per field call, {evals} calls (25 × 1536 f32, median of {reps})",
            per_call[reps / 2] * 1e6
        );
    }
}

/// What the SDE solvers pay per step whatever the field: one Brownian increment (`B·L·3d`
/// Gaussian draws from ChaCha8 through the bridge bookkeeping).
fn brownian_cost(reps: usize) {
    let n = B * W;
    let mut out = vec![0.0f32; n];
    let mut best = f64::INFINITY;
    for r in 0..reps {
        let mut p = BrownianPath::<f32>::new(n, 0.0, r as u64);
        let t = Instant::now();
        for k in 0..10 {
            p.increment(k as f64 * 0.1, (k + 1) as f64 * 0.1, &mut out)
                .unwrap();
            p.forget_before((k + 1) as f64 * 0.1);
        }
        best = best.min(t.elapsed().as_secs_f64() / 10.0);
    }
    println!(
        "brownian increment, {n} f32 components: {:.0} µs ({:.1} ns a draw, best of {reps})",
        best * 1e6,
        best * 1e9 / n as f64
    );
}

fn report() {
    brownian_cost(9);
    own_cost(9);
    let mut dense = DenseField::new();
    let mut field = Timed {
        inner: &mut dense,
        inside: 0.0,
    };
    let x = x0();
    let reps = 7;
    println!("state 25 × 1536 f32; field: 2 single-threaded faer matmuls (1536 → {H} → 1536)");
    overhead("rk4, 10 steps", reps, &mut field, |f| {
        solve_fixed(
            FixedMethod::Rk4,
            10,
            f,
            &x,
            (0.0, 1.0),
            RunOptions::default(),
        )
        .unwrap()
        .stats
        .field_evals
    });
    overhead("heun, 20 steps", reps, &mut field, |f| {
        solve_fixed(
            FixedMethod::Heun,
            20,
            f,
            &x,
            (0.0, 1.0),
            RunOptions::default(),
        )
        .unwrap()
        .stats
        .field_evals
    });
    overhead("euler, 40 steps", reps, &mut field, |f| {
        solve_fixed(
            FixedMethod::Euler,
            40,
            f,
            &x,
            (0.0, 1.0),
            RunOptions::default(),
        )
        .unwrap()
        .stats
        .field_evals
    });
    overhead("tsit45 rtol=atol=1e-3", reps, &mut field, |f| {
        solve_tsit45(&tsit(), f, &x, (0.0, 1.0), RunOptions::default())
            .unwrap()
            .stats
            .field_evals
    });
    overhead("tsit45 rtol=atol=1e-5", reps, &mut field, |f| {
        let set = Tsit45Settings {
            rtol: 1e-5,
            atol: 1e-5,
            max_steps: 1000,
        };
        solve_tsit45(&set, f, &x, (0.0, 1.0), RunOptions::default())
            .unwrap()
            .stats
            .field_evals
    });
    overhead("tsit45 1e-3 + hook + 3 snapshots", reps, &mut field, |f| {
        let mut pin = |_s: f64, x: &mut [f32]| -> Result<(), FieldError> {
            x[0] = 0.0;
            Ok(())
        };
        let opts = RunOptions {
            snapshots_at: &[0.25, 0.5, 0.75],
            hook: Some(&mut pin),
            ..Default::default()
        };
        solve_tsit45(&tsit(), f, &x, (0.0, 1.0), opts)
            .unwrap()
            .stats
            .field_evals
    });
    overhead("euler-maruyama, 40 steps", reps, &mut field, |f| {
        let mut g = ScalarDiffusion(|_| 0.1);
        let cfg = SolverConfig::EulerMaruyama { steps: 40 };
        integrate(
            &cfg,
            f,
            Some(&mut g),
            &x,
            (0.0, 1.0),
            1,
            RunOptions::default(),
        )
        .unwrap()
        .stats
        .field_evals
    });
    overhead(
        "stochastic heun (default settings)",
        reps,
        &mut field,
        |f| {
            let mut g = ScalarDiffusion(|_| 0.1);
            let cfg = SolverConfig::StochasticHeun(AdaptiveSdeSettings::default());
            integrate(
                &cfg,
                f,
                Some(&mut g),
                &x,
                (0.0, 1.0),
                1,
                RunOptions::default(),
            )
            .unwrap()
            .stats
            .field_evals
        },
    );
}

criterion_group!(benches, bench);

fn main() {
    benches();
    criterion::Criterion::default()
        .configure_from_args()
        .final_summary();
    report();
}
