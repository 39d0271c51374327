//! Bad arguments and failing fields give typed errors, never a panic or an endless loop.

use xflowmp_integrate::prelude::*;
use xflowmp_integrate::{solve_euler_maruyama, solve_stochastic_heun, solve_tsit45, MAX_STEPS};

fn decay(_s: f64, x: &[f64], dx: &mut [f64]) -> Result<(), FieldError> {
    for (d, v) in dx.iter_mut().zip(x) {
        *d = -v;
    }
    Ok(())
}

fn all_configs() -> Vec<SolverConfig> {
    vec![
        SolverConfig::Euler { steps: 10 },
        SolverConfig::Heun { steps: 10 },
        SolverConfig::Rk4 { steps: 10 },
        SolverConfig::Tsit45(Tsit45Settings::default()),
        SolverConfig::EulerMaruyama { steps: 10 },
        SolverConfig::StochasticHeun(AdaptiveSdeSettings::default()),
    ]
}

/// Runs `cfg` with a unit diffusion when it is an SDE.
fn run(
    cfg: &SolverConfig,
    f: &mut dyn VectorField<f64>,
    x0: &[f64],
    range: (f64, f64),
    opts: RunOptions<'_, f64>,
) -> Result<Solution<f64>, IntegrateError> {
    let mut g = ScalarDiffusion(|_| 1.0);
    let d: Option<&mut dyn Diffusion<f64>> = if cfg.is_stochastic() {
        Some(&mut g)
    } else {
        None
    };
    integrate(cfg, f, d, x0, range, 1, opts)
}

#[test]
fn zero_steps_are_rejected() {
    for cfg in [
        SolverConfig::Euler { steps: 0 },
        SolverConfig::Heun { steps: 0 },
        SolverConfig::Rk4 { steps: 0 },
        SolverConfig::EulerMaruyama { steps: 0 },
    ] {
        let e = run(&cfg, &mut decay, &[1.0], (0.0, 1.0), RunOptions::default()).unwrap_err();
        assert!(matches!(e, IntegrateError::ZeroSteps(0)), "{cfg:?}: {e}");
    }
    // a negative step count cannot even be read from a config
    assert!(serde_json::from_str::<SolverConfig>(r#"{"solver":"rk4","steps":-3}"#).is_err());
}

/// `rk4` with 10⁹ steps used to run indefinitely; every fixed-step solver
/// refuses more than `MAX_STEPS` before calling the field, and the adaptive solvers refuse a
/// step cap above it.
#[test]
fn step_counts_over_the_cap_are_refused_before_integrating() {
    for cfg in [
        SolverConfig::Euler {
            steps: 1_000_000_000,
        },
        SolverConfig::Heun {
            steps: 1_000_000_000,
        },
        SolverConfig::Rk4 {
            steps: 1_000_000_000,
        },
        SolverConfig::EulerMaruyama {
            steps: MAX_STEPS + 1,
        },
    ] {
        let mut calls = 0usize;
        let mut f = |_s: f64, x: &[f64], dx: &mut [f64]| -> Result<(), FieldError> {
            calls += 1;
            dx.copy_from_slice(x);
            Ok(())
        };
        let e = run(&cfg, &mut f, &[1.0], (0.0, 1.0), RunOptions::default()).unwrap_err();
        assert!(
            matches!(e, IntegrateError::TooManySteps { max: MAX_STEPS, .. }),
            "{cfg:?}: {e}"
        );
        assert_eq!(calls, 0, "{cfg:?}");
    }
    let tsit = Tsit45Settings {
        max_steps: MAX_STEPS + 1,
        ..Tsit45Settings::default()
    };
    let heun = AdaptiveSdeSettings {
        max_steps: MAX_STEPS + 1,
        ..AdaptiveSdeSettings::default()
    };
    for cfg in [
        SolverConfig::Tsit45(tsit),
        SolverConfig::StochasticHeun(heun),
    ] {
        let e = run(&cfg, &mut decay, &[1.0], (0.0, 1.0), RunOptions::default()).unwrap_err();
        assert!(
            matches!(
                e,
                IntegrateError::InvalidSetting {
                    name: "max_steps",
                    ..
                }
            ),
            "{cfg:?}: {e}"
        );
    }
    // The cap itself is allowed.
    let ok = SolverConfig::Euler { steps: 1000 };
    assert!(run(&ok, &mut decay, &[1.0], (0.0, 1.0), RunOptions::default()).is_ok());
}

#[test]
fn bad_ranges_are_rejected() {
    for cfg in all_configs() {
        for range in [
            (1.0, 0.0),
            (0.5, 0.5),
            (f64::NAN, 1.0),
            (0.0, f64::INFINITY),
        ] {
            let e = run(&cfg, &mut decay, &[1.0], range, RunOptions::default()).unwrap_err();
            assert!(
                matches!(e, IntegrateError::InvalidRange { .. }),
                "{cfg:?} {range:?}: {e}"
            );
        }
    }
}

#[test]
fn bad_states_are_rejected() {
    for cfg in all_configs() {
        let e = run(
            &cfg,
            &mut decay,
            &[1.0, f64::NAN],
            (0.0, 1.0),
            RunOptions::default(),
        )
        .unwrap_err();
        assert!(
            matches!(e, IntegrateError::NonFiniteInitialState { index: 1 }),
            "{cfg:?}: {e}"
        );
        let e = run(&cfg, &mut decay, &[], (0.0, 1.0), RunOptions::default()).unwrap_err();
        assert!(matches!(e, IntegrateError::EmptyState), "{cfg:?}: {e}");
    }
}

#[test]
fn a_field_returning_nan_stops_every_solver() {
    for cfg in all_configs() {
        let mut calls = 0usize;
        // finite until s passes 0.3, then NaN (as a broken network would)
        let mut f = |s: f64, x: &[f64], dx: &mut [f64]| -> Result<(), FieldError> {
            calls += 1;
            for (d, v) in dx.iter_mut().zip(x) {
                *d = if s > 0.3 { f64::NAN } else { -v };
            }
            Ok(())
        };
        let e = run(&cfg, &mut f, &[1.0, 2.0], (0.0, 1.0), RunOptions::default()).unwrap_err();
        match e {
            IntegrateError::FieldNonFinite { s } => assert!(s > 0.3, "{cfg:?}: {s}"),
            other => panic!("{cfg:?}: {other}"),
        }
        // the first bad value ends the solve: no retries on NaN
        assert!(calls < 100, "{cfg:?}: {calls} calls");
    }
}

#[derive(Debug)]
struct NetDown;
impl std::fmt::Display for NetDown {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "network down")
    }
}
impl std::error::Error for NetDown {}

#[test]
fn a_field_error_is_passed_on() {
    for cfg in all_configs() {
        let mut calls = 0usize;
        let mut f = |_s: f64, x: &[f64], dx: &mut [f64]| -> Result<(), FieldError> {
            calls += 1;
            if calls > 3 {
                return Err(Box::new(NetDown));
            }
            dx.copy_from_slice(x);
            Ok(())
        };
        let e = run(&cfg, &mut f, &[1.0], (0.0, 1.0), RunOptions::default()).unwrap_err();
        match &e {
            IntegrateError::Field { source, .. } => assert_eq!(source.to_string(), "network down"),
            other => panic!("{cfg:?}: {other}"),
        }
        assert!(e.to_string().contains("network down"));
        assert_eq!(calls, 4, "{cfg:?}");
    }
}

#[test]
fn a_blow_up_ends_with_an_error() {
    // x' = x² from x = 1 blows up at s = 1; integrate to s = 2
    let mut f = |_s: f64, x: &[f64], dx: &mut [f64]| -> Result<(), FieldError> {
        for (d, v) in dx.iter_mut().zip(x) {
            *d = v * v;
        }
        Ok(())
    };
    for cfg in all_configs() {
        let cfg = match cfg {
            SolverConfig::Tsit45(_) => SolverConfig::Tsit45(Tsit45Settings {
                max_steps: 200,
                ..Default::default()
            }),
            SolverConfig::StochasticHeun(_) => SolverConfig::StochasticHeun(AdaptiveSdeSettings {
                max_steps: 300,
                ..Default::default()
            }),
            SolverConfig::Euler { .. } => SolverConfig::Euler { steps: 2000 },
            SolverConfig::EulerMaruyama { .. } => SolverConfig::EulerMaruyama { steps: 2000 },
            c => c,
        };
        // 50 components: with noise, some path surely blows up
        let e = run(&cfg, &mut f, &[1.0; 50], (0.0, 2.0), RunOptions::default()).unwrap_err();
        assert!(
            matches!(
                e,
                IntegrateError::FieldNonFinite { .. }
                    | IntegrateError::Diverged { .. }
                    | IntegrateError::StepCapReached { .. }
                    | IntegrateError::StepTooSmall { .. }
                    | IntegrateError::Diffsol(_)
            ),
            "{cfg:?}: {e}"
        );
    }
}

#[test]
fn step_caps_bound_adaptive_solvers() {
    let mut stiff = |_s: f64, x: &[f64], dx: &mut [f64]| -> Result<(), FieldError> {
        for (d, v) in dx.iter_mut().zip(x) {
            *d = -1e4 * v;
        }
        Ok(())
    };
    let set = Tsit45Settings {
        rtol: 1e-8,
        atol: 1e-8,
        max_steps: 5,
    };
    let e = solve_tsit45(&set, &mut stiff, &[1.0], (0.0, 1.0), RunOptions::default()).unwrap_err();
    assert!(
        matches!(e, IntegrateError::StepCapReached { max_steps: 5, .. }),
        "{e}"
    );
    let set = AdaptiveSdeSettings {
        max_steps: 5,
        ..Default::default()
    };
    let mut path = BrownianPath::new(1, 0.0, 0);
    let e = solve_stochastic_heun(
        &set,
        &mut stiff,
        &mut ScalarDiffusion(|_| 1.0),
        &[1.0],
        (0.0, 1.0),
        &mut path,
        RunOptions::default(),
    )
    .unwrap_err();
    assert!(
        matches!(e, IntegrateError::StepCapReached { max_steps: 5, .. }),
        "{e}"
    );
}

#[test]
fn bad_settings_are_rejected() {
    let bad_tsit = [
        Tsit45Settings {
            rtol: 0.0,
            ..Default::default()
        },
        Tsit45Settings {
            rtol: f64::NAN,
            ..Default::default()
        },
        Tsit45Settings {
            atol: -1.0,
            ..Default::default()
        },
        Tsit45Settings {
            max_steps: 0,
            ..Default::default()
        },
    ];
    for set in bad_tsit {
        let e =
            solve_tsit45(&set, &mut decay, &[1.0], (0.0, 1.0), RunOptions::default()).unwrap_err();
        assert!(
            matches!(e, IntegrateError::InvalidSetting { .. }),
            "{set:?}: {e}"
        );
    }
    let bad_sde = [
        AdaptiveSdeSettings {
            rtol: -1.0,
            ..Default::default()
        },
        AdaptiveSdeSettings {
            atol: 0.0,
            ..Default::default()
        },
        AdaptiveSdeSettings {
            initial_step: 0.0,
            ..Default::default()
        },
        AdaptiveSdeSettings {
            min_step: f64::NAN,
            ..Default::default()
        },
        AdaptiveSdeSettings {
            max_steps: 0,
            ..Default::default()
        },
    ];
    for set in bad_sde {
        let mut path = BrownianPath::new(1, 0.0, 0);
        let e = solve_stochastic_heun(
            &set,
            &mut decay,
            &mut ScalarDiffusion(|_| 1.0),
            &[1.0],
            (0.0, 1.0),
            &mut path,
            RunOptions::default(),
        )
        .unwrap_err();
        assert!(
            matches!(e, IntegrateError::InvalidSetting { .. }),
            "{set:?}: {e}"
        );
    }
}

#[test]
fn diffusion_mismatches_are_rejected() {
    let mut g = ScalarDiffusion(|_| 1.0);
    let e = integrate(
        &SolverConfig::Rk4 { steps: 2 },
        &mut decay,
        Some(&mut g),
        &[1.0],
        (0.0, 1.0),
        0,
        RunOptions::default(),
    )
    .unwrap_err();
    assert!(
        matches!(e, IntegrateError::UnusedDiffusion { solver: "rk4" }),
        "{e}"
    );
    let e = integrate(
        &SolverConfig::EulerMaruyama { steps: 2 },
        &mut decay,
        None,
        &[1.0],
        (0.0, 1.0),
        0,
        RunOptions::default(),
    )
    .unwrap_err();
    assert!(matches!(e, IntegrateError::MissingDiffusion { .. }), "{e}");

    struct Mult;
    impl Diffusion<f64> for Mult {
        fn eval(&mut self, _s: f64, x: &[f64], g: &mut [f64]) -> Result<(), FieldError> {
            g.copy_from_slice(x);
            Ok(())
        }
        fn is_additive(&self) -> bool {
            false
        }
    }
    let mut path = BrownianPath::new(1, 0.0, 0);
    let e = solve_stochastic_heun(
        &AdaptiveSdeSettings::default(),
        &mut decay,
        &mut Mult,
        &[1.0],
        (0.0, 1.0),
        &mut path,
        RunOptions::default(),
    )
    .unwrap_err();
    assert!(matches!(e, IntegrateError::NonAdditiveNoise), "{e}");

    let mut nan_g = ScalarDiffusion(|s| if s > 0.5 { f64::NAN } else { 1.0 });
    let mut path = BrownianPath::new(1, 0.0, 0);
    let e = solve_euler_maruyama(
        10,
        &mut decay,
        &mut nan_g,
        &[1.0],
        (0.0, 1.0),
        &mut path,
        RunOptions::default(),
    )
    .unwrap_err();
    assert!(
        matches!(e, IntegrateError::DiffusionNonFinite { .. }),
        "{e}"
    );

    let mut path = BrownianPath::new(3, 0.0, 0);
    let e = solve_euler_maruyama(
        10,
        &mut decay,
        &mut ScalarDiffusion(|_| 1.0),
        &[1.0],
        (0.0, 1.0),
        &mut path,
        RunOptions::default(),
    )
    .unwrap_err();
    assert!(
        matches!(e, IntegrateError::BrownianDimension { path: 3, state: 1 }),
        "{e}"
    );
}

#[test]
fn bad_snapshot_times_and_failing_hooks() {
    for cfg in all_configs() {
        for at in [[1.5], [f64::NAN], [-0.1]] {
            let opts = RunOptions {
                snapshots_at: &at,
                hook: None,
                ..Default::default()
            };
            let e = run(&cfg, &mut decay, &[1.0], (0.0, 1.0), opts).unwrap_err();
            assert!(
                matches!(e, IntegrateError::InvalidSnapshotTime { .. }),
                "{cfg:?}: {e}"
            );
        }
        let mut hook = |_s: f64, _x: &mut [f64]| -> Result<(), FieldError> {
            Err("constraint infeasible".into())
        };
        let opts = RunOptions {
            snapshots_at: &[],
            hook: Some(&mut hook),
            ..Default::default()
        };
        let e = run(&cfg, &mut decay, &[1.0], (0.0, 1.0), opts).unwrap_err();
        assert!(matches!(e, IntegrateError::Hook { .. }), "{cfg:?}: {e}");
        let mut nan_hook = |_s: f64, x: &mut [f64]| -> Result<(), FieldError> {
            x[0] = f64::NAN;
            Ok(())
        };
        let opts = RunOptions {
            snapshots_at: &[],
            hook: Some(&mut nan_hook),
            ..Default::default()
        };
        let e = run(&cfg, &mut decay, &[1.0], (0.0, 1.0), opts).unwrap_err();
        assert!(matches!(e, IntegrateError::Diverged { .. }), "{cfg:?}: {e}");
    }
}
