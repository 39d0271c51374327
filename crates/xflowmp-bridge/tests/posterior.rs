//! The Bayes-optimal end point `E[x1 | x_s]` over a finite set of experts, against hand
//! computations.

use proptest::prelude::*;
use xflowmp_bridge::{Bridge, Method};
use xflowmp_motion::MotionLayout;

#[test]
fn one_candidate_is_its_own_posterior_mean() {
    let layout = MotionLayout::new(4, 2).unwrap();
    let x1: Vec<f64> = (0..layout.width()).map(|i| (i as f64).sin()).collect();
    let x_s: Vec<f64> = (0..layout.width()).map(|i| (i as f64).cos()).collect();
    for m in Method::ALL {
        let mut out = vec![0.0; layout.width()];
        Bridge::preset(m)
            .posterior_mean(&layout, 0.4, &x_s, &[&x1], &mut out)
            .unwrap();
        for (a, b) in out.iter().zip(&x1) {
            assert!((a - b).abs() < 1e-12, "{m:?}");
        }
    }
}

proptest! {
    /// Flow matching's path has `x_s | x1 ~ N(s x1, a² I)`, `a = 1 − (1 − σ_min) s`: the
    /// weights of two candidates are `exp(−‖x_s − s x1^m‖² / 2a²)`, normalised.
    #[test]
    fn two_candidates_by_hand(
        s in 0.05f64..0.95,
        x_s in prop::collection::vec(-2.0f64..2.0, 6),
        u in prop::collection::vec(-1.0f64..1.0, 6),
        v in prop::collection::vec(-1.0f64..1.0, 6),
    ) {
        let layout = MotionLayout::new(2, 1).unwrap();
        let bridge = Bridge::preset(Method::Fm);
        let a = 1.0 - (1.0 - xflowmp_bridge::FM_SIGMA_MIN) * s;
        let e = |x1: &[f64]| -> f64 {
            -x_s.iter().zip(x1).map(|(x, y)| (x - s * y).powi(2)).sum::<f64>() / (2.0 * a * a)
        };
        let (eu, ev) = (e(&u), e(&v));
        let top = eu.max(ev);
        let (wu, wv) = ((eu - top).exp(), (ev - top).exp());
        let mut out = vec![0.0; 6];
        bridge.posterior_mean(&layout, s, &x_s, &[&u, &v], &mut out).unwrap();
        for i in 0..6 {
            let want = (wu * u[i] + wv * v[i]) / (wu + wv);
            prop_assert!((out[i] - want).abs() < 1e-9, "{} vs {want}", out[i]);
        }
    }
}

#[test]
fn a_noiseless_state_of_one_candidate_picks_it() {
    // Close to the data end, x_s = s·x1 of the first candidate leaves the second no weight.
    let layout = MotionLayout::new(8, 1).unwrap();
    let u: Vec<f64> = (0..24).map(|i| (i as f64 * 0.3).sin()).collect();
    let v: Vec<f64> = u.iter().map(|x| -x).collect();
    let s = 0.9;
    let x_s: Vec<f64> = u.iter().map(|x| s * x).collect();
    let mut out = vec![0.0; 24];
    Bridge::preset(Method::XFlowMp)
        .posterior_mean(&layout, s, &x_s, &[&u, &v], &mut out)
        .unwrap();
    for (a, b) in out.iter().zip(&u) {
        assert!((a - b).abs() < 1e-9);
    }
}

#[test]
fn bad_input_is_a_typed_error() {
    let layout = MotionLayout::new(2, 1).unwrap();
    let x = vec![0.0f64; 6];
    let mut out = vec![0.0; 6];
    let b = Bridge::preset(Method::Fm);
    assert!(b.posterior_mean(&layout, 1.0, &x, &[&x], &mut out).is_err());
    assert!(b.posterior_mean(&layout, 1.5, &x, &[&x], &mut out).is_err());
    assert!(b.posterior_mean(&layout, 0.5, &x, &[], &mut out).is_err());
    assert!(b
        .posterior_mean(&layout, 0.5, &x[..5], &[&x], &mut out)
        .is_err());
    let nan = vec![f64::NAN; 6];
    assert!(b
        .posterior_mean(&layout, 0.5, &x, &[&nan], &mut out)
        .is_err());
}
