//! `Bridge::score_loss_floor` and `Bridge::field_loss_floor`: hand-computed values, their
//! order in σ, and agreement with the best linear score and field fitted to the bridge's own
//! samples (Monte Carlo).

use approx::assert_relative_eq;
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use xflowmp_bridge::prelude::*;
use xflowmp_motion::{Channel, MotionLayout};

#[test]
fn linear_order_one_by_hand() {
    // k = 1, σ = 1, s = ½: every channel is y = ½ z + ½ ε, so E[ε|y] = y and the loss left is
    // 1 − (¼)/(¼ + ¼) = ½.
    let b = Bridge::xflowmp(1.0, 1).unwrap();
    assert_relative_eq!(b.score_loss_floor(0.5).unwrap(), 0.5, epsilon = 1e-12);
}

#[test]
fn no_floor_without_a_score_head() {
    for m in [Method::Fm, Method::OtCfm, Method::Si] {
        assert_eq!(Bridge::preset(m).score_loss_floor(0.5), None, "{m:?}");
    }
    let b = Bridge::xflowmp(0.1, 3).unwrap();
    assert_eq!(b.score_loss_floor(0.0), None, "σ_0 = 0");
    assert_eq!(b.score_loss_floor(1.5), None, "outside [0, 1]");
}

/// Solves `A x = r` for a 3 × 3 `A` by Gaussian elimination with partial pivoting.
fn solve3(mut a: [[f64; 3]; 3], mut r: [f64; 3]) -> [f64; 3] {
    for c in 0..3 {
        let p = (c..3)
            .max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))
            .unwrap();
        a.swap(c, p);
        r.swap(c, p);
        for i in c + 1..3 {
            let (f, pivot) = (a[i][c] / a[c][c], a[c]);
            for (x, p) in a[i].iter_mut().zip(pivot).skip(c) {
                *x -= f * p;
            }
            r[i] -= f * r[c];
        }
    }
    let mut x = [0.0; 3];
    for i in (0..3).rev() {
        x[i] = (r[i] - (i + 1..3).map(|j| a[i][j] * x[j]).sum::<f64>()) / a[i][i];
    }
    x
}

/// The variance per coordinate that the best linear predictor from `x_s` leaves of the score's
/// noise `ε` (or, with `field`, of the drift target `u`), estimated on `len` samples of one
/// channel triple each that the bridge builds at `s` with `x1 = 0` (so `x_s = M z + σ_s ε`).
/// Linear is optimal for Gaussians, so this is the loss floor by Monte Carlo.
fn best_linear_residual(b: &Bridge, s: f64, field: bool, rng: &mut ChaCha8Rng) -> f64 {
    let len = 80_000;
    let lay = MotionLayout::new(len, 1).unwrap();
    let mut draw = || -> Vec<f64> {
        (0..lay.width())
            .map(|_| StandardNormal.sample(&mut *rng))
            .collect()
    };
    let (x0, eps) = (draw(), draw());
    let x1 = vec![0.0; lay.width()];
    let out = b.sample_at(&lay, s, &x0, &x1, &eps).unwrap();
    let target = if field { &out.drift } else { &eps };
    let at = |v: &[f64], l: usize| -> [f64; 3] { Channel::ALL.map(|c| v[lay.index(l, c, 0)]) };
    let (mut cyy, mut cty, mut var_t) = ([[0.0; 3]; 3], [[0.0; 3]; 3], 0.0);
    for l in 0..len {
        let (y, t) = (at(&out.x_s, l), at(target, l));
        for i in 0..3 {
            var_t += t[i] * t[i] / len as f64;
            for j in 0..3 {
                cyy[i][j] += y[i] * y[j] / len as f64;
                cty[i][j] += t[i] * y[j] / len as f64;
            }
        }
    }
    // Explained variance tr(Σ_ty Σ_yy⁻¹ Σ_yt), one channel of the target at a time.
    let explained: f64 = (0..3)
        .map(|c| {
            let w = solve3(cyy, cty[c]);
            (0..3).map(|j| w[j] * cty[c][j]).sum::<f64>()
        })
        .sum();
    (var_t - explained) / 3.0
}

#[test]
fn floor_matches_the_best_linear_score_on_bridge_samples() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for (sigma, order, s) in [(0.1, 3, 0.5), (1.0, 3, 0.3), (1.0, 1, 0.8), (0.3, 2, 0.9)] {
        let b = Bridge::xflowmp(sigma, order).unwrap();
        let monte_carlo = best_linear_residual(&b, s, false, &mut rng);
        let floor = b.score_loss_floor(s).unwrap();
        assert!(
            (monte_carlo - floor).abs() < 0.01,
            "σ {sigma} k {order} s {s}: Monte Carlo {monte_carlo:.4} against floor {floor:.4}"
        );
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn more_noise_is_easier_to_identify(s in 0.01f64..0.99, lo in 0.05f64..2.0, factor in 1.01f64..4.0, order in 1u8..=3) {
        let small = Bridge::xflowmp(lo, order).unwrap().score_loss_floor(s).unwrap();
        let large = Bridge::xflowmp(lo * factor, order).unwrap().score_loss_floor(s).unwrap();
        prop_assert!(small > 0.0 && small <= 1.0 && large > 0.0 && large <= 1.0);
        prop_assert!(large < small, "σ {lo} → {}: floor {small} → {large}", lo * factor);
    }
}

#[test]
fn field_floor_is_zero_without_bridge_noise_and_undefined_at_the_ends() {
    // x_s = a x0 + b x1 with a > 0 determines x0, so a known x1 leaves nothing to miss.
    for m in [Method::Fm, Method::OtCfm, Method::Si] {
        for s in [0.01, 0.5, 0.99] {
            let floor = Bridge::preset(m).field_loss_floor(s).unwrap();
            assert!(floor.abs() < 1e-12, "{m:?} s {s}: {floor}");
        }
    }
    let b = Bridge::xflowmp(0.1, 1).unwrap();
    assert_eq!(b.field_loss_floor(0.0), None);
    assert_eq!(b.field_loss_floor(1.0), None);
}

#[test]
fn field_floor_by_hand_at_one_half() {
    // k = 1, σ = 1, s = ½: every channel is x = ½ z + ½ ε and u = −z + 0·ε (σ̇_½ = 0), so
    // E[u | x] = −x and the loss left is Var(−z + x) = Var(½ε − ½z) = ½.
    let b = Bridge::xflowmp(1.0, 1).unwrap();
    assert_relative_eq!(b.field_loss_floor(0.5).unwrap(), 0.5, epsilon = 1e-12);
}

#[test]
fn field_floor_matches_the_best_linear_field_on_bridge_samples() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for (sigma, order, s) in [(0.1, 1, 0.05), (0.1, 3, 0.5), (1.0, 3, 0.3), (0.3, 2, 0.9)] {
        let b = Bridge::xflowmp(sigma, order).unwrap();
        let monte_carlo = best_linear_residual(&b, s, true, &mut rng);
        let floor = b.field_loss_floor(s).unwrap();
        assert!(
            (monte_carlo - floor).abs() < 0.02 * floor.max(0.05),
            "σ {sigma} k {order} s {s}: Monte Carlo {monte_carlo:.4} against floor {floor:.4}"
        );
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn order_one_field_floor_is_the_closed_form(s in 0.001f64..0.999, sigma in 0.01f64..2.0) {
        // k = 1: floor(s) = σ² / (4s(1 − s + σ² s)) (derived in the rustdoc).
        let floor = Bridge::xflowmp(sigma, 1).unwrap().field_loss_floor(s).unwrap();
        let closed = sigma * sigma / (4.0 * s * (1.0 - s + sigma * sigma * s));
        prop_assert!((floor - closed).abs() <= 1e-9 * closed.max(1.0), "{floor} against {closed}");
    }

    #[test]
    fn field_floor_grows_with_sigma(s in 0.01f64..0.99, lo in 0.05f64..2.0, factor in 1.01f64..4.0, order in 1u8..=3) {
        let small = Bridge::xflowmp(lo, order).unwrap().field_loss_floor(s).unwrap();
        let large = Bridge::xflowmp(lo * factor, order).unwrap().field_loss_floor(s).unwrap();
        prop_assert!(small > 0.0 && large > small, "σ {lo} → {}: floor {small} → {large}", lo * factor);
    }
}
