//! Inverse kinematics of the Gen3: random reachable poses, unreachable poses, the rest pull.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use xflowmp_kinova::prelude::*;
use xflowmp_kinova::JointKind;

/// A configuration drawn uniformly inside the joint limits (continuous joints in [−π, π]).
fn random_q(c: &Chain, rng: &mut ChaCha8Rng) -> Vec<f64> {
    c.movable_joints()
        .zip(c.ranges())
        .map(|(j, r)| match j.kind {
            JointKind::Continuous { .. } => {
                rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI)
            }
            _ => rng.gen_range(r.lower..r.upper),
        })
        .collect()
}

fn residual(c: &Chain, q: &[f64], target: &Isometry3<f64>) -> (f64, f64) {
    let p = c.end_pose(q).unwrap();
    (
        (p.translation.vector - target.translation.vector).norm(),
        (target.rotation * p.rotation.inverse()).angle(),
    )
}

#[test]
fn reaches_100_random_reachable_poses() {
    let c = Chain::gen3().unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for i in 0..100 {
        let q_true = random_q(&c, &mut rng);
        let target = c.end_pose(&q_true).unwrap();
        let config = IkConfig {
            seed: i,
            ..IkConfig::default()
        };
        let sol = c
            .inverse_kinematics(&target, &GEN3_HOME, &config)
            .unwrap_or_else(|e| panic!("pose {i} from q = {q_true:?}: {e}"));
        let (pos, rot) = residual(&c, &sol.q, &target);
        assert!(pos < 1e-3 && rot < 1e-2, "pose {i}: {pos} m, {rot} rad");
        assert!((pos - sol.position_error).abs() < 1e-12);
        assert!(
            c.within_limits(&sol.q),
            "pose {i}: {:?} outside the limits",
            sol.q
        );
    }
}

#[test]
fn ik_is_reproducible() {
    let c = Chain::gen3().unwrap();
    let target = c.end_pose(&[0.3, 0.5, -0.2, 1.4, 0.1, -0.7, 0.9]).unwrap();
    let config = IkConfig {
        seed: 3,
        ..IkConfig::default()
    };
    let a = c.inverse_kinematics(&target, &[0.0; 7], &config).unwrap();
    let b = c.inverse_kinematics(&target, &[0.0; 7], &config).unwrap();
    assert_eq!(a, b);
}

#[test]
fn unreachable_pose_reports_the_residual() {
    let c = Chain::gen3().unwrap();
    // 2 m above the base: the arm reaches at most ≈ 1.19 m.
    let target = Isometry3::translation(0.0, 0.0, 2.0);
    let config = IkConfig {
        max_seeds: 5,
        ..IkConfig::default()
    };
    match c.inverse_kinematics(&target, &[0.0; 7], &config) {
        Err(KinError::Unreachable {
            position_error,
            best,
            seeds,
            ..
        }) => {
            assert_eq!(seeds, 5);
            // The best the arm can do is stretch straight up: ≈ 2 − 1.187 m short.
            assert!(
                position_error > 0.8 && position_error < 0.85,
                "residual {position_error}"
            );
            assert!(c.within_limits(&best));
        }
        other => panic!("expected Unreachable, got {other:?}"),
    }
}

#[test]
fn bad_ik_inputs_are_errors() {
    let c = Chain::gen3().unwrap();
    let target = c.end_pose(&GEN3_HOME).unwrap();
    let cfg = IkConfig::default();
    assert!(matches!(
        c.inverse_kinematics(&target, &[0.0; 3], &cfg),
        Err(KinError::Dimension { .. })
    ));
    let nan = Isometry3::translation(f64::NAN, 0.0, 0.0);
    assert!(matches!(
        c.inverse_kinematics(&nan, &[0.0; 7], &cfg),
        Err(KinError::NonFinite(_))
    ));
    let bad = IkConfig {
        position_tolerance: 0.0,
        ..IkConfig::default()
    };
    assert!(matches!(
        c.inverse_kinematics(&target, &[0.0; 7], &bad),
        Err(KinError::InvalidParameter { .. })
    ));
    let none = IkConfig {
        max_seeds: 0,
        ..IkConfig::default()
    };
    assert!(c.inverse_kinematics(&target, &[0.0; 7], &none).is_err());
}

#[test]
fn a_solved_pose_needs_no_iteration() {
    let c = Chain::gen3().unwrap();
    let target = c.end_pose(&GEN3_HOME).unwrap();
    let sol = c
        .inverse_kinematics(&target, &GEN3_HOME, &IkConfig::default())
        .unwrap();
    assert_eq!(sol.iterations, 0);
    assert_eq!(sol.q, GEN3_HOME.to_vec());
}

#[test]
fn acceptance_test_filters_solutions() {
    let c = Chain::gen3().unwrap();
    let target = c.end_pose(&GEN3_HOME).unwrap();
    let cfg = IkConfig {
        max_seeds: 4,
        ..IkConfig::default()
    };
    // Refusing every solution is reported as such, not as an unreachable pose.
    assert!(matches!(
        c.inverse_kinematics_with(&target, &GEN3_HOME, &cfg, |_| false),
        Err(KinError::IkRejected { .. })
    ));
    // Accepting only solutions with joint 1 ≥ 0.5 cannot return the home (joint 1 = 0).
    if let Ok(sol) = c.inverse_kinematics_with(&target, &GEN3_HOME, &cfg, |q| q[0] >= 0.5) {
        assert!(sol.q[0] >= 0.5);
    }
}

#[test]
fn null_space_pull_moves_toward_rest() {
    // The Gen3 is redundant (7 joints, 6 pose constraints): among the solutions of one pose the
    // pull selects ones nearer the rest pose. Summed over several poses and starts, the pulled
    // solutions are closer to the rest pose than the unpulled ones.
    let c = Chain::gen3().unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let rest = GEN3_HOME.to_vec();
    let (mut with, mut without) = (0.0, 0.0);
    for i in 0..10 {
        let q: Vec<f64> = rest.iter().map(|r| r + rng.gen_range(-0.4..0.4)).collect();
        let target = c.end_pose(&q).unwrap();
        let start: Vec<f64> = rest.iter().map(|r| r + rng.gen_range(-0.6..0.6)).collect();
        let base = IkConfig {
            rest: Some(rest.clone()),
            seed: i,
            max_seeds: 1,
            max_iterations: 400,
            ..IkConfig::default()
        };
        let dist = |cfg: &IkConfig| -> Option<f64> {
            let s = c.inverse_kinematics(&target, &start, cfg).ok()?;
            Some(
                s.q.iter()
                    .zip(&rest)
                    .map(|(a, b)| (a - b).powi(2))
                    .sum::<f64>()
                    .sqrt(),
            )
        };
        let pulled = IkConfig {
            null_space_gain: 0.2,
            ..base.clone()
        };
        let free = IkConfig {
            null_space_gain: 0.0,
            ..base
        };
        if let (Some(a), Some(b)) = (dist(&pulled), dist(&free)) {
            with += a;
            without += b;
        }
    }
    assert!(without > 0.0, "no pose converged in both settings");
    assert!(with < without, "pulled {with} vs free {without}");
}
