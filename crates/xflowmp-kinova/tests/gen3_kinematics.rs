//! Forward kinematics and Jacobian of the Kinova Gen3 against design §8 and finite differences.

use approx::assert_abs_diff_eq;
use proptest::prelude::*;
use xflowmp_kinova::prelude::*;
use xflowmp_kinova::CONTINUOUS_RANGE;

fn gen3() -> Chain {
    Chain::gen3().expect("embedded Gen3 URDF parses")
}

#[test]
fn fk_at_zero_matches_kinova_table() {
    let pose = gen3().end_pose(&[0.0; 7]).unwrap();
    let p = pose.translation.vector;
    // design §8: (0, −0.02486, 1.18738) m, given to 1e-5 m.
    assert_abs_diff_eq!(p.x, 0.0, epsilon = 1e-5);
    assert_abs_diff_eq!(p.y, -0.02486, epsilon = 1e-5);
    assert_abs_diff_eq!(p.z, 1.18738, epsilon = 1e-5);
    // Identity rotation up to the literal 3.1416 / 1.5708 of the file (≈ 7e-6 rad).
    assert!(
        pose.rotation.angle() < 1e-4,
        "rotation angle {}",
        pose.rotation.angle()
    );
}

#[test]
#[allow(clippy::approx_constant)] // 0.4342 is design §8.3's coordinate, not log10(e)
fn fk_at_home_matches_kinova_table() {
    let p = gen3().end_pose(&GEN3_HOME).unwrap().translation.vector;
    // design §8: "about (0.4561, 0.0020, 0.4342)", four decimals; we get (0.456100, 0.001987,
    // 0.434190).
    assert_abs_diff_eq!(p.x, 0.4561, epsilon = 1e-4);
    assert_abs_diff_eq!(p.y, 0.0020, epsilon = 1e-4);
    assert_abs_diff_eq!(p.z, 0.4342, epsilon = 1e-4);
}

#[test]
fn gen3_joints_limits_and_names() {
    let c = gen3();
    assert_eq!(c.dof(), 7);
    assert_eq!(c.links().len(), 9);
    assert_eq!(c.links()[c.tip()].name, "end_effector_link");
    assert_eq!(
        c.joint_names(),
        (1..=7).map(|k| format!("joint_{k}")).collect::<Vec<_>>()
    );
    let lo = c.lower_limits();
    let hi = c.upper_limits();
    for (k, bound) in [
        (0, None),
        (1, Some(2.24)),
        (2, None),
        (3, Some(2.57)),
        (4, None),
        (5, Some(2.09)),
        (6, None),
    ] {
        let b = bound.unwrap_or(CONTINUOUS_RANGE);
        assert_abs_diff_eq!(lo[k], -b);
        assert_abs_diff_eq!(hi[k], b);
    }
    assert_eq!(
        c.velocity_limits().unwrap(),
        vec![1.3963, 1.3963, 1.3963, 1.3963, 1.2218, 1.2218, 1.2218]
    );
}

#[test]
fn fixture_file_and_embedded_copy_agree() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../fixtures/kinova_gen3/gen3_7dof.urdf"
    );
    assert_eq!(Chain::from_urdf_file(path).unwrap(), gen3());
}

#[test]
fn every_link_frame_is_returned() {
    let c = gen3();
    let poses = c.forward_kinematics(&[0.0; 7]).unwrap();
    assert_eq!(poses.len(), 9);
    // Joint 1 sits 0.15643 above the base; joint 2 a further 0.12838 (flipped frame).
    assert_abs_diff_eq!(poses[1].translation.vector.z, 0.15643, epsilon = 1e-12);
    assert_abs_diff_eq!(
        poses[2].translation.vector.z,
        0.15643 + 0.12838,
        epsilon = 1e-6
    );
}

#[test]
fn fk_rejects_bad_configurations() {
    let c = gen3();
    assert!(matches!(
        c.end_pose(&[0.0; 6]),
        Err(KinError::Dimension {
            expected: 7,
            got: 6,
            ..
        })
    ));
    assert!(matches!(
        c.end_pose(&[0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0]),
        Err(KinError::NonFinite(_))
    ));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    /// Columns of the geometric Jacobian equal central differences of FK: linear rows against
    /// `(p(q+εe_k) − p(q−εe_k))/2ε`, angular rows against `log(R(q+εe_k) R(q−εe_k)ᵀ)/2ε`.
    #[test]
    fn jacobian_matches_finite_differences(q in proptest::collection::vec(-2.0f64..2.0, 7)) {
        let c = gen3();
        let jac = c.jacobian(&q).unwrap();
        let eps = 1e-6;
        for k in 0..7 {
            let mut qp = q.clone();
            let mut qm = q.clone();
            qp[k] += eps;
            qm[k] -= eps;
            let tp = c.end_pose(&qp).unwrap();
            let tm = c.end_pose(&qm).unwrap();
            let v = (tp.translation.vector - tm.translation.vector) / (2.0 * eps);
            let w = (tp.rotation * tm.rotation.inverse()).scaled_axis() / (2.0 * eps);
            for r in 0..3 {
                prop_assert!((jac[(r, k)] - v[r]).abs() < 1e-6, "linear ({r},{k}): {} vs {}", jac[(r, k)], v[r]);
                prop_assert!((jac[(r + 3, k)] - w[r]).abs() < 1e-6, "angular ({r},{k}): {} vs {}", jac[(r + 3, k)], w[r]);
            }
        }
    }
}
