//! Generic URDF chains: hand-computed kinematics of small robots and typed errors for broken
//! files.

use approx::assert_abs_diff_eq;
use xflowmp_kinova::prelude::*;

/// A planar 2R arm (links 1.0 and 0.5 along x, axes z) with a prismatic tool slide along x.
const PLANAR: &str = r#"<robot name="planar">
  <link name="base"/>
  <link name="upper"><collision><geometry><cylinder radius="0.1" length="1.0"/></geometry></collision></link>
  <link name="lower"/>
  <link name="tool"/>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="upper"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="1" velocity="2"/>
  </joint>
  <joint name="elbow" type="revolute">
    <origin xyz="1 0 0"/><parent link="upper"/><child link="lower"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="1" velocity="2"/>
  </joint>
  <joint name="slide" type="prismatic">
    <origin xyz="0.5 0 0"/><parent link="lower"/><child link="tool"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="0.2" effort="1" velocity="0.1"/>
  </joint>
</robot>"#;

#[test]
fn planar_arm_fk_by_hand() {
    let c = Chain::from_urdf_str(PLANAR).unwrap();
    assert_eq!(c.dof(), 3);
    let (a, b, s) = (0.4f64, -1.1f64, 0.15f64);
    let p = c.end_pose(&[a, b, s]).unwrap().translation.vector;
    // x = l1 cos a + (l2 + s) cos(a + b), y likewise with sines.
    assert_abs_diff_eq!(p.x, a.cos() + (0.5 + s) * (a + b).cos(), epsilon = 1e-12);
    assert_abs_diff_eq!(p.y, a.sin() + (0.5 + s) * (a + b).sin(), epsilon = 1e-12);
    assert_abs_diff_eq!(p.z, 0.0, epsilon = 1e-12);
    // Jacobian column of the slide: the unit direction of the forearm.
    let j = c.jacobian(&[a, b, s]).unwrap();
    assert_abs_diff_eq!(j[(0, 2)], (a + b).cos(), epsilon = 1e-12);
    assert_abs_diff_eq!(j[(1, 2)], (a + b).sin(), epsilon = 1e-12);
    assert_abs_diff_eq!(j[(5, 2)], 0.0);
    // Shoulder column: ẑ × p.
    assert_abs_diff_eq!(j[(0, 0)], -p.y, epsilon = 1e-12);
    assert_abs_diff_eq!(j[(1, 0)], p.x, epsilon = 1e-12);
    assert_abs_diff_eq!(j[(5, 0)], 1.0);
}

#[test]
fn cylinder_collision_becomes_covering_spheres() {
    let c = Chain::from_urdf_str(PLANAR).unwrap();
    let spheres = &c.links()[1].spheres;
    // length 1.0, radius 0.1: 11 centres spaced 0.1 along local z, radius √(0.1² + 0.05²).
    assert_eq!(spheres.len(), 11);
    assert_abs_diff_eq!(spheres[0].center.z, -0.5, epsilon = 1e-12);
    assert_abs_diff_eq!(spheres[10].center.z, 0.5, epsilon = 1e-12);
    assert_abs_diff_eq!(
        spheres[3].radius,
        (0.01f64 + 0.0025).sqrt(),
        epsilon = 1e-12
    );
    // Every point of the cylinder surface lies inside some sphere.
    for k in 0..=100 {
        let z = -0.5 + k as f64 * 0.01;
        let p = Point3::new(0.1, 0.0, z);
        assert!(
            spheres
                .iter()
                .any(|s| (p - s.center).norm() <= s.radius + 1e-12),
            "z = {z}"
        );
    }
}

#[test]
fn a_tree_needs_a_tip() {
    let tree = r#"<robot name="tree">
      <link name="b"/><link name="l"/><link name="r"/>
      <joint name="jl" type="continuous"><parent link="b"/><child link="l"/><axis xyz="0 0 1"/></joint>
      <joint name="jr" type="continuous"><parent link="b"/><child link="r"/><axis xyz="0 0 1"/></joint>
    </robot>"#;
    assert!(matches!(
        Chain::from_urdf_str(tree),
        Err(KinError::Structure(_))
    ));
    let robot = urdf_rs_read(tree);
    let c = Chain::from_urdf_robot(&robot, Some("r")).unwrap();
    assert_eq!(c.joint_names(), vec!["jr".to_string()]);
    // Continuous joints are planned within ±2π.
    assert_abs_diff_eq!(c.upper_limits()[0], 2.0 * std::f64::consts::PI);
    // No velocity limit in the file: asking for one names the joint.
    assert!(
        matches!(c.velocity_limits(), Err(KinError::JointField { ref joint, .. }) if joint == "jr")
    );
    assert!(matches!(
        Chain::from_urdf_robot(&robot, Some("nope")),
        Err(KinError::UnknownName { .. })
    ));
}

fn urdf_rs_read(text: &str) -> urdf_rs::Robot {
    urdf_rs::read_from_string(text).unwrap()
}

#[test]
fn malformed_urdfs_are_typed_errors() {
    // Not XML at all.
    assert!(matches!(
        Chain::from_urdf_str("<robot name='x'><link"),
        Err(KinError::UrdfParse(_))
    ));
    // A joint without parent.
    let no_parent = r#"<robot name="x"><link name="a"/><link name="b"/>
        <joint name="j" type="fixed"><child link="b"/></joint></robot>"#;
    assert!(matches!(
        Chain::from_urdf_str(no_parent),
        Err(KinError::UrdfParse(_))
    ));
    // A revolute joint without <limit>: lower = upper = 0 is no usable range.
    let no_limit = r#"<robot name="x"><link name="a"/><link name="b"/>
        <joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/></joint></robot>"#;
    match Chain::from_urdf_str(no_limit) {
        Err(KinError::JointField { joint, problem }) => {
            assert_eq!(joint, "j");
            assert!(problem.contains("lower < upper"), "{problem}");
        }
        other => panic!("expected a joint-field error, got {other:?}"),
    }
    // A zero axis on a movable joint.
    let zero_axis = r#"<robot name="x"><link name="a"/><link name="b"/>
        <joint name="j" type="continuous"><parent link="a"/><child link="b"/><axis xyz="0 0 0"/></joint></robot>"#;
    assert!(matches!(
        Chain::from_urdf_str(zero_axis),
        Err(KinError::JointField { .. })
    ));
    // A joint naming a link that does not exist.
    let dangling = r#"<robot name="x"><link name="a"/>
        <joint name="j" type="fixed"><parent link="a"/><child link="ghost"/></joint></robot>"#;
    assert!(matches!(
        Chain::from_urdf_str(dangling),
        Err(KinError::Structure(_))
    ));
    // Unsupported joint types.
    let floating = r#"<robot name="x"><link name="a"/><link name="b"/>
        <joint name="j" type="floating"><parent link="a"/><child link="b"/></joint></robot>"#;
    assert!(matches!(
        Chain::from_urdf_str(floating),
        Err(KinError::JointField { .. })
    ));
    // A missing file.
    assert!(matches!(
        Chain::from_urdf_file("/nonexistent/robot.urdf"),
        Err(KinError::UrdfIo { .. })
    ));
}
