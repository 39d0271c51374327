//! Properties of the B-spline motion space: exact maps, fit, endpoints, errors.

use approx::assert_relative_eq;
use proptest::prelude::*;
use xflowmp_motion::spline::SUPPORTED_DEGREES;
use xflowmp_motion::{Channel, MotionError, MotionLayout, MotionSpace, SplineBasis, SplineSpace};

/// A valid `(p, K, L, d)` with `p + 1 ≤ K ≤ L ≤ 64`.
fn shape() -> impl Strategy<Value = (usize, usize, usize, usize)> {
    (3usize..=5, 0usize..=16, 0usize..=40, 1usize..=3)
        .prop_map(|(p, dk, dl, d)| (p, p + 1 + dk, p + 1 + dk + dl, d))
}

/// A well-conditioned fit shape: `p + 1 ≤ K`, `2K ≤ L`.
fn fit_shape() -> impl Strategy<Value = (usize, usize, usize, usize)> {
    (3usize..=5, 0usize..=16, 0usize..=40, 1usize..=3)
        .prop_map(|(p, dk, dl, d)| (p, p + 1 + dk, 2 * (p + 1 + dk) + dl, d))
}

fn coeffs(k: usize, d: usize, raw: &[f32]) -> Vec<f32> {
    raw.iter().copied().cycle().take(k * d).collect()
}

fn basis(p: usize, k: usize, l: usize) -> SplineBasis {
    SplineSpace::new(k, p, l).unwrap().basis(l).unwrap()
}

/// `q(u) = Σ_k N_k(u) c_k` for one coordinate, in f64, off the grid.
fn spline_at(space: &SplineSpace, c: &[f64], u: f64, order: usize) -> f64 {
    let n = space.basis_at(u).unwrap();
    n[order].iter().zip(c).map(|(a, b)| a * b).sum()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn fit_of_own_grid_image_returns_the_spline(
        (p, k, l, d) in fit_shape(),
        raw in prop::collection::vec(-2.0f32..2.0, 1..64),
    ) {
        let lay = MotionLayout::new(l, d).unwrap();
        let b = basis(p, k, l);
        let c = coeffs(k, d, &raw);
        let grid = b.to_grid(&lay, &c).unwrap();
        let fit = b.fit(&lay, &grid, &c[..d], &c[(k - 1) * d..]).unwrap();
        for (x, y) in fit.iter().zip(&c) {
            prop_assert!((x - y).abs() < 1e-5, "fit {x} vs {y} (p={p} K={k} L={l})");
        }
    }

    #[test]
    fn maps_equal_analytic_derivatives(
        (p, k, l, _d) in shape(),
        raw in prop::collection::vec(-2.0f64..2.0, 1..64),
    ) {
        let space = SplineSpace::new(k, p, l).unwrap();
        let b = space.basis(l).unwrap();
        let c: Vec<f64> = raw.iter().copied().cycle().take(k).collect();
        let h = 1e-6;
        for li in 1..l - 1 {
            let u = li as f64 / (l - 1) as f64;
            // Off-grid central differences of the spline and of its analytic derivative.
            let fd1 = (spline_at(&space, &c, u + h, 0) - spline_at(&space, &c, u - h, 0)) / (2.0 * h);
            let fd2 = (spline_at(&space, &c, u + h, 1) - spline_at(&space, &c, u - h, 1)) / (2.0 * h);
            let v: f64 = b.row(Channel::Velocity, li).iter().zip(&c).map(|(a, x)| a * x).sum();
            let a: f64 = b.row(Channel::Acceleration, li).iter().zip(&c).map(|(a, x)| a * x).sum();
            let s1: f64 = b.row(Channel::Velocity, li).iter().map(|x| x.abs()).sum::<f64>() * 2.0;
            let s2: f64 = b.row(Channel::Acceleration, li).iter().map(|x| x.abs()).sum::<f64>() * 2.0;
            prop_assert!((v - fd1).abs() <= 1e-6 * (1.0 + s1), "q̇ {v} vs fd {fd1}");
            // The third derivative jumps at knots, so the difference of q̇ is only O(h) there.
            prop_assert!((a - fd2).abs() <= 1e-4 * (1.0 + s2), "q̈ {a} vs fd {fd2}");
        }
    }

    #[test]
    fn off_grid_derivatives_are_finite_differences(
        p in 3usize..=5, dk in 0usize..=12, u in 0.001f64..0.999,
    ) {
        let space = SplineSpace::new(p + 1 + dk, p, 64).unwrap();
        let n = space.basis_at(u).unwrap();
        let (lo, hi) = (space.basis_at(u - 1e-6).unwrap(), space.basis_at(u + 1e-6).unwrap());
        for i in 0..space.control_points {
            let fd1 = (hi[0][i] - lo[0][i]) / 2e-6;
            let fd2 = (hi[1][i] - lo[1][i]) / 2e-6;
            prop_assert!((n[1][i] - fd1).abs() < 1e-5 * (1.0 + n[1][i].abs()));
            prop_assert!((n[2][i] - fd2).abs() < 1e-3 * (1.0 + n[2][i].abs()));
        }
    }

    #[test]
    fn partition_of_unity((p, k, l, _d) in shape()) {
        let b = basis(p, k, l);
        for li in 0..l {
            let s0: f64 = b.row(Channel::Position, li).iter().sum();
            let s1: f64 = b.row(Channel::Velocity, li).iter().sum();
            let s2: f64 = b.row(Channel::Acceleration, li).iter().sum();
            prop_assert!((s0 - 1.0).abs() < 1e-12);
            prop_assert!(s1.abs() < 1e-9 * (1.0 + k as f64));
            prop_assert!(s2.abs() < 1e-7 * (1.0 + (k * k) as f64));
            prop_assert!(b.row(Channel::Position, li).iter().all(|&x| x >= 0.0));
        }
    }

    #[test]
    fn endpoints_interpolate_exactly(
        (p, k, l, d) in shape(),
        raw in prop::collection::vec(-2.0f32..2.0, 1..64),
        noise in prop::collection::vec(-1.0f32..1.0, 1..64),
    ) {
        let lay = MotionLayout::new(l, d).unwrap();
        let b = basis(p, k, l);
        // Clamped knots: first and last rows of B0 are unit vectors, bit for bit.
        let mut e0 = vec![0.0; k];
        e0[0] = 1.0;
        let mut e1 = vec![0.0; k];
        e1[k - 1] = 1.0;
        prop_assert_eq!(b.row(Channel::Position, 0), &e0[..]);
        prop_assert_eq!(b.row(Channel::Position, l - 1), &e1[..]);
        let c = coeffs(k, d, &raw);
        let grid = b.to_grid(&lay, &c).unwrap();
        for j in 0..d {
            prop_assert_eq!(grid[lay.index(0, Channel::Position, j)], c[j]);
            prop_assert_eq!(grid[lay.index(l - 1, Channel::Position, j)], c[(k - 1) * d + j]);
        }
        // fit() keeps start and goal bit-exact even when the motion disagrees with them.
        let motion: Vec<f32> = grid.iter().zip(noise.iter().cycle()).map(|(x, n)| x + n).collect();
        let start: Vec<f32> = (0..d).map(|j| 0.3 + j as f32 * 0.1).collect();
        let goal: Vec<f32> = (0..d).map(|j| -0.7 + j as f32 * 0.01).collect();
        let fit = b.fit(&lay, &motion, &start, &goal).unwrap();
        prop_assert_eq!(&fit[..d], &start[..]);
        prop_assert_eq!(&fit[(k - 1) * d..], &goal[..]);
        let back = b.to_grid(&lay, &fit).unwrap();
        for j in 0..d {
            prop_assert_eq!(back[lay.index(0, Channel::Position, j)], start[j]);
            prop_assert_eq!(back[lay.index(l - 1, Channel::Position, j)], goal[j]);
        }
    }

    #[test]
    fn polynomials_of_degree_p_are_reproduced(
        (p, k, l, _d) in fit_shape(),
        a in prop::collection::vec(-1.0f64..1.0, 6),
    ) {
        let lay = MotionLayout::new(l, 1).unwrap();
        let b = basis(p, k, l);
        let poly = |u: f64, order: usize| -> f64 {
            (order..=p).map(|e| {
                let f: f64 = (0..order).map(|r| (e - r) as f64).product();
                a[e] * f * u.powi((e - order) as i32)
            }).sum()
        };
        let mut motion = vec![0.0f32; lay.width()];
        for li in 0..l {
            let u = li as f64 / (l - 1) as f64;
            motion[lay.index(li, Channel::Position, 0)] = poly(u, 0) as f32;
        }
        let fit = b.fit(&lay, &motion, &[poly(0.0, 0) as f32], &[poly(1.0, 0) as f32]).unwrap();
        let grid = b.to_grid(&lay, &fit).unwrap();
        let s1: f64 = (0..l).map(|li| b.row(Channel::Velocity, li).iter().map(|x| x.abs()).sum::<f64>()).fold(0.0, f64::max);
        let s2: f64 = (0..l).map(|li| b.row(Channel::Acceleration, li).iter().map(|x| x.abs()).sum::<f64>()).fold(0.0, f64::max);
        for li in 0..l {
            let u = li as f64 / (l - 1) as f64;
            for (c, order, tol) in [(Channel::Position, 0, 1e-5), (Channel::Velocity, 1, 1e-5 * s1), (Channel::Acceleration, 2, 1e-5 * s2)] {
                let got = grid[lay.index(li, c, 0)] as f64;
                let want = poly(u, order);
                prop_assert!((got - want).abs() <= tol + 1e-5 * want.abs(), "{c:?} at u={u}: {got} vs {want}");
            }
        }
    }

    #[test]
    fn adjoint_is_the_transpose(
        (p, k, l, d) in shape(),
        raw in prop::collection::vec(-2.0f32..2.0, 1..64),
        graw in prop::collection::vec(-1.0f32..1.0, 1..97),
    ) {
        let lay = MotionLayout::new(l, d).unwrap();
        let b = basis(p, k, l);
        let c = coeffs(k, d, &raw);
        let g: Vec<f32> = graw.iter().copied().cycle().take(lay.width()).collect();
        let ac = b.to_grid(&lay, &c).unwrap();
        let atg = b.adjoint(&lay, &g).unwrap();
        prop_assert_eq!(atg.len(), k * d);
        let lhs: f64 = ac.iter().zip(&g).map(|(x, y)| *x as f64 * *y as f64).sum();
        let rhs: f64 = c.iter().zip(&atg).map(|(x, y)| *x as f64 * *y as f64).sum();
        // Both sides are sums of f32-rounded terms: the tolerance scales with their magnitudes.
        let scale: f64 = 1.0
            + ac.iter().zip(&g).map(|(x, y)| (*x as f64 * *y as f64).abs()).sum::<f64>()
            + c.iter().zip(&atg).map(|(x, y)| (*x as f64 * *y as f64).abs()).sum::<f64>();
        prop_assert!((lhs - rhs).abs() <= 1e-5 * scale, "{lhs} vs {rhs}");
    }
}

#[test]
fn cubic_with_four_points_is_a_bezier_curve() {
    let l = 9;
    let b = basis(3, 4, l);
    assert_eq!(b.knots(), &[0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0]);
    for li in 0..l {
        let u = li as f64 / (l - 1) as f64;
        let w = 1.0 - u;
        let b0 = [w * w * w, 3.0 * u * w * w, 3.0 * u * u * w, u * u * u];
        let b1 = [
            -3.0 * w * w,
            3.0 * w * w - 6.0 * u * w,
            6.0 * u * w - 3.0 * u * u,
            3.0 * u * u,
        ];
        let b2 = [6.0 * w, 6.0 * u - 12.0 * w, 6.0 * w - 12.0 * u, 6.0 * u];
        for (c, want) in [
            (Channel::Position, b0),
            (Channel::Velocity, b1),
            (Channel::Acceleration, b2),
        ] {
            for (got, want) in b.row(c, li).iter().zip(want) {
                assert_relative_eq!(*got, want, epsilon = 1e-12);
            }
        }
    }
    // u = 1/2: (1, 3, 3, 1)/8, derivatives (−3, −3, 3, 3)/4 and (3, −3, −3, 3).
    let n = SplineSpace::new(4, 3, 4).unwrap().basis_at(0.5).unwrap();
    assert_eq!(n[0], vec![0.125, 0.375, 0.375, 0.125]);
    assert_eq!(n[1], vec![-0.75, -0.75, 0.75, 0.75]);
    assert_eq!(n[2], vec![3.0, -3.0, -3.0, 3.0]);
}

#[test]
fn uniform_cubic_hand_values() {
    // K = 5, p = 3: knots (0,0,0,0, 1/2, 1,1,1,1). At the interior knot u = 1/2 the
    // non-zero basis values are N_1 = 1/4, N_2 = 1/2, N_3 = 1/4 (N_0 = N_4 = 0).
    let space = SplineSpace::new(5, 3, 5).unwrap();
    assert_eq!(
        space.knots(),
        vec![0.0, 0.0, 0.0, 0.0, 0.5, 1.0, 1.0, 1.0, 1.0]
    );
    let n = space.basis_at(0.5).unwrap();
    for (got, want) in n[0].iter().zip([0.0, 0.25, 0.5, 0.25, 0.0]) {
        assert_relative_eq!(*got, want, epsilon = 1e-15);
    }
    // Symmetry: N'_k(1/2) = −N'_{4−k}(1/2), N''_k(1/2) = N''_{4−k}(1/2).
    for i in 0..5 {
        assert_relative_eq!(n[1][i], -n[1][4 - i], epsilon = 1e-12);
        assert_relative_eq!(n[2][i], n[2][4 - i], epsilon = 1e-12);
    }
    // Clamped end slope: q'(0) = p/(t_{p+1} − t_1)·(c_1 − c_0) = 6 (c_1 − c_0).
    let n0 = space.basis_at(0.0).unwrap();
    assert_relative_eq!(n0[1][0], -6.0, epsilon = 1e-12);
    assert_relative_eq!(n0[1][1], 6.0, epsilon = 1e-12);
}

#[test]
fn every_admissible_space_factorises() {
    for p in SUPPORTED_DEGREES {
        for l in p + 1..=40 {
            for k in p + 1..=l {
                let b = SplineBasis::new(
                    SplineSpace {
                        control_points: k,
                        degree: p,
                    },
                    l,
                );
                assert!(b.is_ok(), "p={p} K={k} L={l}: {b:?}");
                let cond = b.unwrap().fit_condition();
                assert!(cond >= 1.0 && cond.is_finite());
                if 2 * k <= l {
                    assert!(cond < 20.0, "p={p} K={k} L={l}: condition {cond}");
                }
            }
        }
    }
    // K close to L is ill-conditioned; beyond MAX_FIT_CONDITION it is a typed error.
    let r = SplineBasis::new(
        SplineSpace {
            control_points: 64,
            degree: 5,
        },
        64,
    );
    assert!(matches!(r, Err(MotionError::InvalidSpline(_))), "{r:?}");
}

#[test]
fn interpolating_spaces_round_trip_within_their_conditioning() {
    // K = L: the fit interpolates; accuracy is the f32 rounding times the condition number.
    for (p, l) in [(3, 8), (3, 16), (3, 32), (4, 16), (5, 16)] {
        let lay = MotionLayout::new(l, 2).unwrap();
        let b = basis(p, l, l);
        let c: Vec<f32> = (0..2 * l).map(|i| (i as f32 * 1.7).sin()).collect();
        let grid = b.to_grid(&lay, &c).unwrap();
        let fit = b.fit(&lay, &grid, &c[..2], &c[2 * (l - 1)..]).unwrap();
        let tol = 1e-6 * b.fit_condition() as f32;
        for (x, y) in fit.iter().zip(&c) {
            assert!((x - y).abs() < tol, "p={p} L={l}: {x} vs {y}, tol {tol}");
        }
    }
}

#[test]
fn motion_space_widths_and_validation() {
    let lay = MotionLayout::new(32, 7).unwrap();
    assert_eq!(MotionSpace::Grid.model_width(&lay), 32 * 21);
    assert_eq!(MotionSpace::default(), MotionSpace::Grid);
    assert!(MotionSpace::Grid.is_grid());
    let s = MotionSpace::Spline(SplineSpace {
        control_points: 12,
        degree: 3,
    });
    assert_eq!(s.model_width(&lay), 12 * 7);
    assert!(s.validate(&lay).is_ok());
    let short = MotionLayout::new(8, 7).unwrap();
    assert!(matches!(
        s.validate(&short),
        Err(MotionError::InvalidSpline(_))
    ));
    assert!(MotionSpace::Grid.validate(&short).is_ok());
}

#[test]
fn bad_spaces_are_typed_errors() {
    assert!(matches!(
        SplineSpace::new(3, 3, 16),
        Err(MotionError::InvalidSpline(_))
    ));
    assert!(matches!(
        SplineSpace::new(5, 5, 16),
        Err(MotionError::InvalidSpline(_))
    ));
    assert!(matches!(
        SplineSpace::new(0, 3, 16),
        Err(MotionError::InvalidSpline(_))
    ));
    assert!(matches!(
        SplineSpace::new(17, 3, 16),
        Err(MotionError::InvalidSpline(_))
    ));
    for p in [0, 1, 2, 6, 7, usize::MAX] {
        assert!(matches!(
            SplineSpace::new(8, p, 16),
            Err(MotionError::UnsupportedDegree { degree, .. }) if degree == p
        ));
    }
    assert!(matches!(
        SplineSpace::new(4, 3, 1),
        Err(MotionError::InvalidLayout(_))
    ));
    assert!(SplineSpace::new(usize::MAX, 3, 16).is_err());
    // A deserialised (unchecked) space is checked again where it is used.
    let bad = SplineSpace {
        control_points: 2,
        degree: 3,
    };
    assert!(bad.basis(16).is_err());
    assert!(bad.basis_at(0.5).is_err());
    let ok = SplineSpace::new(6, 4, 16).unwrap();
    assert!(matches!(
        ok.basis_at(1.5),
        Err(MotionError::OutOfRange { .. })
    ));
    assert!(matches!(
        ok.basis_at(-1e-9),
        Err(MotionError::OutOfRange { .. })
    ));
    assert!(matches!(
        ok.basis_at(f64::NAN),
        Err(MotionError::NonFinite(_))
    ));
    assert!(ok.basis_at(0.0).is_ok() && ok.basis_at(1.0).is_ok());
}

#[test]
fn bad_slices_are_typed_errors() {
    let lay = MotionLayout::new(16, 2).unwrap();
    let b = basis(3, 8, 16);
    let c = vec![0.1f32; 16];
    let mut out = vec![0.0f32; lay.width()];
    assert!(b.grid_motion(&lay, &c, &mut out).is_ok());
    let shape = |r: Result<_, MotionError>| matches!(r, Err(MotionError::ShapeMismatch { .. }));
    assert!(shape(b.grid_motion(&lay, &c[..15], &mut out)));
    assert!(shape(b.grid_motion(&lay, &c, &mut out[1..])));
    let other = MotionLayout::new(17, 2).unwrap();
    let mut out17 = vec![0.0f32; other.width()];
    assert!(shape(b.grid_motion(&other, &c, &mut out17)));
    let m = vec![0.0f32; lay.width()];
    assert!(shape(
        b.fit(&lay, &m[1..], &[0.0, 0.0], &[0.0, 0.0]).map(|_| ())
    ));
    assert!(shape(b.fit(&lay, &m, &[0.0], &[0.0, 0.0]).map(|_| ())));
    assert!(shape(
        b.fit(&lay, &m, &[0.0, 0.0], &[0.0, 0.0, 0.0]).map(|_| ())
    ));
    assert!(shape(
        b.fit(&other, &out17, &[0.0, 0.0], &[0.0, 0.0]).map(|_| ())
    ));
    assert!(shape(b.adjoint(&lay, &m[2..]).map(|_| ())));
    assert!(shape(b.adjoint(&other, &out17).map(|_| ())));
    // Non-finite input.
    let mut nan = m.clone();
    nan[lay.index(3, Channel::Position, 1)] = f32::NAN;
    assert!(matches!(
        b.fit(&lay, &nan, &[0.0, 0.0], &[0.0, 0.0]),
        Err(MotionError::NonFinite(_))
    ));
    assert!(matches!(
        b.fit(&lay, &m, &[f32::INFINITY, 0.0], &[0.0, 0.0]),
        Err(MotionError::NonFinite(_))
    ));
    assert!(matches!(
        b.adjoint(&lay, &nan),
        Err(MotionError::NonFinite(_))
    ));
    let mut cn = c.clone();
    cn[5] = f32::NAN;
    assert!(matches!(
        b.grid_motion(&lay, &cn, &mut out),
        Err(MotionError::NonFinite(_))
    ));
    // NaN in an unused (velocity) channel does not disturb the position fit.
    let mut vnan = m.clone();
    vnan[lay.index(3, Channel::Velocity, 1)] = f32::NAN;
    assert!(b.fit(&lay, &vnan, &[0.0, 0.0], &[0.0, 0.0]).is_ok());
    assert!(b.row(Channel::Position, 16).is_empty());
}

#[test]
fn accessors_agree() {
    let l = 20;
    let b = basis(5, 9, l);
    assert_eq!(b.len(), l);
    assert!(!b.is_empty());
    assert_eq!(b.control_points(), 9);
    assert_eq!(
        b.space(),
        SplineSpace {
            control_points: 9,
            degree: 5
        }
    );
    assert_eq!(b.knots().len(), 9 + 5 + 1);
    for c in Channel::ALL {
        let m = b.mat(c);
        assert_eq!((m.nrows(), m.ncols()), (l, 9));
        assert_eq!(b.matrix(c).len(), l * 9);
        for li in 0..l {
            for k in 0..9 {
                assert_eq!(m[(li, k)], b.row(c, li)[k]);
                assert_eq!(b.matrix(c)[li * 9 + k], b.row(c, li)[k]);
            }
        }
    }
    let lay = MotionLayout::new(l, 3).unwrap();
    assert_eq!(b.coeff_width(&lay), 27);
}
