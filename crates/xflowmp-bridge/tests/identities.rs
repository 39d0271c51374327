//! The identities of design §3, for every method, as property tests, plus hand-computed values.

use approx::assert_relative_eq;
use proptest::prelude::*;
use xflowmp_bridge::prelude::*;
use xflowmp_bridge::S_CLAMP;
use xflowmp_motion::MotionLayout;

/// Every preset, XFlowMP at each order, and constant-σ variants of the baselines.
fn bridges() -> Vec<(String, Bridge)> {
    let mut v: Vec<(String, Bridge)> = Method::ALL
        .iter()
        .map(|m| (m.key().to_string(), Bridge::preset(*m)))
        .collect();
    for k in 1..=3 {
        v.push((format!("xflowmp-k{k}"), Bridge::xflowmp(0.7, k).unwrap()));
    }
    for m in [Method::OtCfm, Method::Si] {
        let mut b = Bridge::preset(m);
        b.noise = NoiseSchedule::Constant { sigma: 0.3 };
        b.score_head = true;
        v.push((format!("{}-sigma0.3", m.key()), b));
    }
    v
}

fn layout() -> MotionLayout {
    MotionLayout::new(3, 2).unwrap()
}

fn vec_strategy() -> impl Strategy<Value = Vec<f64>> {
    proptest::collection::vec(-2.0f64..2.0, 18)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn endpoints(x0 in vec_strategy(), x1 in vec_strategy(), eps in vec_strategy()) {
        let lay = layout();
        for (name, b) in bridges() {
            let at0 = b.sample_at(&lay, 0.0, &x0, &x1, &eps).unwrap();
            let at1 = b.sample_at(&lay, 1.0, &x0, &x1, &eps).unwrap();
            let sigma_end = b.noise.sigma(0.0);
            let sigma_min = if let MeanPath::FlowMatching { sigma_min } = b.path { sigma_min } else { 0.0 };
            for i in 0..lay.width() {
                prop_assert!((at0.x_s[i] - (x0[i] + sigma_end * eps[i])).abs() < 1e-12, "{} x_0", name);
                prop_assert!((at1.x_s[i] - (x1[i] + sigma_min * x0[i] + sigma_end * eps[i])).abs() < 1e-12, "{} x_1", name);
            }
        }
    }

    #[test]
    fn drift_is_the_s_derivative_of_x_s(x0 in vec_strategy(), x1 in vec_strategy(), eps in vec_strategy(), s in 0.02f64..0.98) {
        let lay = layout();
        let h = 1e-6;
        for (name, b) in bridges() {
            let t = b.sample_at(&lay, s, &x0, &x1, &eps).unwrap();
            let hi = b.sample_at(&lay, s + h, &x0, &x1, &eps).unwrap();
            let lo = b.sample_at(&lay, s - h, &x0, &x1, &eps).unwrap();
            for i in 0..lay.width() {
                let fd = (hi.x_s[i] - lo.x_s[i]) / (2.0 * h);
                prop_assert!((fd - t.drift[i]).abs() < 1e-5 * (1.0 + fd.abs()), "{}: u = {} but dx_s/ds = {}", name, t.drift[i], fd);
            }
        }
    }

    #[test]
    fn score_is_the_gradient_of_the_gaussian_log_density(x0 in vec_strategy(), x1 in vec_strategy(), eps in vec_strategy(), s in 0.02f64..0.98) {
        let lay = layout();
        let h = 1e-5;
        for (name, b) in bridges() {
            if !b.has_score() { continue; }
            let t = b.sample_at(&lay, s, &x0, &x1, &eps).unwrap();
            let zero = vec![0.0; lay.width()];
            let mu = b.sample_at(&lay, s, &x0, &x1, &zero).unwrap().x_s;
            let sigma = t.sigma;
            // log N(x; μ, σ² I) up to a constant.
            let log_p = |x: &[f64]| -> f64 { -x.iter().zip(&mu).map(|(a, m)| (a - m) * (a - m)).sum::<f64>() / (2.0 * sigma * sigma) };
            let score = t.score.as_ref().unwrap();
            for i in 0..lay.width() {
                let (mut up, mut dn) = (t.x_s.clone(), t.x_s.clone());
                up[i] += h;
                dn[i] -= h;
                let fd = (log_p(&up) - log_p(&dn)) / (2.0 * h);
                prop_assert!((fd - score[i]).abs() < 1e-5 * (1.0 + fd.abs()), "{}: score {} vs FD {}", name, score[i], fd);
            }
            prop_assert!((t.lambda - sigma * sigma).abs() < 1e-15);
        }
    }
}

#[test]
fn hand_computed_values() {
    // L = 2, d = 1: one motion is [q0, q̇0, q̈0, q1, q̇1, q̈1].
    let lay = MotionLayout::new(2, 1).unwrap();
    let x0 = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
    let x1 = [10.0, 20.0, 30.0, 40.0, 50.0, 60.0];
    let eps = [0.5; 6];

    // XFlowMP, σ = 1, k = 3, s = ½: μ_q = 0.875·1 + 0.375·2 + 0.0625·3 + 0.125·10 = 3.0625,
    // σ_s = ½, σ̇_s = 0; μ̇_q = −0.75·1 + 0.25·2 + 0.125·3 + 0.75·10 = 7.625.
    let t = Bridge::xflowmp(1.0, 3)
        .unwrap()
        .sample_at(&lay, 0.5, &x0, &x1, &eps)
        .unwrap();
    assert_relative_eq!(t.x_s[0], 3.0625 + 0.25);
    assert_relative_eq!(t.drift[0], 7.625);
    assert_relative_eq!(t.x_s[1], 11.25); // velocity channel is linear: ½·2 + ½·20 + ½·½
    assert_relative_eq!(t.drift[1], 18.0);
    assert_relative_eq!(t.score.as_ref().unwrap()[0], -1.0);
    assert_relative_eq!(t.lambda, 0.25);

    // XFlowMP, σ = 1, k = 2, s = ¼: μ_q = 0.9375·1 + 0.1875·2 + 0.0625·10 = 1.9375,
    // σ_s = √(3/16), σ̇_s = ½ / (2√(3/16)) = 1/√3; μ̇_q = −0.5 + 0.5·2 + 0.5·10 = 5.5.
    let t = Bridge::xflowmp(1.0, 2)
        .unwrap()
        .sample_at(&lay, 0.25, &x0, &x1, &eps)
        .unwrap();
    assert_relative_eq!(
        t.x_s[0],
        1.9375 + 0.5 * (3.0f64 / 16.0).sqrt(),
        epsilon = 1e-12
    );
    assert_relative_eq!(t.drift[0], 5.5 + 0.5 / 3.0f64.sqrt(), epsilon = 1e-12);

    // FM, s = ½: μ = (1 − 0.9999·½)·1 + ½·10 = 5.50005; u = −0.9999 + 10.
    let t = Bridge::preset(Method::Fm)
        .sample_at(&lay, 0.5, &x0, &x1, &eps)
        .unwrap();
    assert_relative_eq!(t.x_s[0], 5.50005, epsilon = 1e-12);
    assert_relative_eq!(t.drift[0], 9.0001, epsilon = 1e-12);
    assert!(t.score.is_none());

    // SI, s = ⅓: μ = cos(π/6) + sin(π/6)·10; u = −(π/2)·½ + (π/2)·cos(π/6)·10.
    let t = Bridge::preset(Method::Si)
        .sample_at(&lay, 1.0 / 3.0, &x0, &x1, &eps)
        .unwrap();
    assert_relative_eq!(t.x_s[0], 0.75f64.sqrt() + 5.0, epsilon = 1e-12);
    assert_relative_eq!(t.drift[0], 12.818_096_8, epsilon = 1e-6);

    // OT-CFM, s = ¼: μ = 0.75 + 2.5; u = 9; no noise reaches x_s.
    let t = Bridge::preset(Method::OtCfm)
        .sample_at(&lay, 0.25, &x0, &x1, &eps)
        .unwrap();
    assert_relative_eq!(t.x_s[0], 3.25);
    assert_relative_eq!(t.drift[0], 9.0);
    assert_eq!(t.sigma, 0.0);
}

#[test]
fn bad_inputs_are_typed_errors() {
    let lay = layout();
    let b = Bridge::preset(Method::XFlowMp);
    let ok = vec![0.0f32; lay.width()];
    assert!(matches!(
        b.sample_at(&lay, 1.5, &ok, &ok, &ok),
        Err(BridgeError::FlowTimeOutOfRange(_))
    ));
    assert!(matches!(
        b.sample_at(&lay, f64::NAN, &ok, &ok, &ok),
        Err(BridgeError::FlowTimeOutOfRange(_))
    ));
    assert!(b.sample_at(&lay, 0.5, &ok[1..], &ok, &ok).is_err());
    let mut nan = ok.clone();
    nan[3] = f32::NAN;
    assert!(matches!(
        b.sample_at(&lay, 0.5, &ok, &nan, &ok),
        Err(BridgeError::NonFinite("x1"))
    ));
    assert!(Bridge::xflowmp(-1.0, 3).is_err());
    assert!(Bridge::xflowmp(1.0, 0).is_err());
    let mut no_noise_score = Bridge::preset(Method::Fm);
    no_noise_score.score_head = true;
    assert!(no_noise_score.validate().is_err());
    let err = "nope".parse::<Method>().unwrap_err().to_string();
    assert_eq!(
        err,
        "unknown method 'nope': expected one of fm, otcfm, si, xflowmp"
    );
    assert_eq!("XFlowMP".parse::<Method>().unwrap(), Method::XFlowMp);
}

#[test]
fn clamped_terms_stay_finite_at_the_ends() {
    let lay = layout();
    let b = Bridge::preset(Method::XFlowMp);
    let v = vec![0.3f32; lay.width()];
    for s in [0.0, S_CLAMP / 2.0, 1.0] {
        let t = b.sample_at(&lay, s, &v, &v, &v).unwrap();
        assert!(t
            .drift
            .iter()
            .chain(t.score.as_ref().unwrap())
            .all(|x| x.is_finite()));
    }
}
