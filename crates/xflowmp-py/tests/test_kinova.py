"""The Kinova Gen3's kinematics and the ROS JointTrajectory export."""

import numpy as np
import pytest

import xflowmp


@pytest.fixture(scope="module")
def arm():
    return xflowmp.Gen3()


def test_forward_kinematics_gives_rigid_poses(arm):
    assert arm.dof == 7 and len(arm.joint_names) == 7
    assert arm.velocity_limits.shape == (7,) and (arm.velocity_limits > 0).all()
    assert (arm.lower_limits < arm.upper_limits).all()
    pose = arm.fk(arm.home)
    assert pose.shape == (4, 4)
    np.testing.assert_array_equal(pose[3], [0, 0, 0, 1])
    r = pose[:3, :3]
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
    links = arm.link_poses(arm.home)
    assert links.ndim == 3 and links.shape[1:] == (4, 4)
    np.testing.assert_allclose(links[-1], pose, atol=1e-12)


def test_the_jacobian_is_the_derivative_of_the_end_effector_position(arm):
    q = arm.home + 0.1
    jac = arm.jacobian(q)
    assert jac.shape == (6, 7)
    h = 1e-6
    for k in range(7):
        dq = np.zeros(7)
        dq[k] = h
        dp = (arm.fk(q + dq)[:3, 3] - arm.fk(q - dq)[:3, 3]) / (2 * h)
        np.testing.assert_allclose(jac[:3, k], dp, atol=1e-6)


def test_inverse_kinematics_reaches_a_reachable_pose_and_refuses_a_far_one(arm):
    target = arm.fk(arm.home + np.array([0.3, -0.2, 0.1, 0.2, -0.1, 0.1, 0.0]))
    solution = arm.ik(target)
    assert solution["position_error"] <= 1e-4 and solution["rotation_error"] <= 1e-3
    np.testing.assert_allclose(arm.fk(solution["q"])[:3, 3], target[:3, 3], atol=1e-4)
    far = target.copy()
    far[:3, 3] = [5.0, 0.0, 0.0]
    with pytest.raises(xflowmp.KinematicsError, match="IK did not reach the pose"):
        arm.ik(far, max_seeds=2)
    with pytest.raises(xflowmp.ArgumentError, match="^target: the upper-left 3 × 3 block is not a rotation"):
        arm.ik(np.diag([2.0, 1.0, 1.0, 1.0]))
    with pytest.raises(xflowmp.ShapeError, match=r"^q: expected shape \(7,\), got \(6,\)"):
        arm.fk(np.zeros(6))
    with pytest.raises(xflowmp.ShapeError, match=r"^target: expected shape \(4, 4\)"):
        arm.ik(np.eye(3))


def test_a_joint_motion_exports_as_a_ros_joint_trajectory(arm):
    L, T = 11, 2.0
    u = np.linspace(0.0, 1.0, L)[:, None]
    q = arm.home + u * 0.1
    motion = np.concatenate([q, np.full((L, 7), 0.1 / T), np.zeros((L, 7))], axis=1)
    msg = xflowmp.ros_joint_trajectory(motion, T)
    assert msg["joint_names"] == arm.joint_names
    assert msg["header"]["frame_id"] == "base_link"
    assert len(msg["points"]) == L
    last = msg["points"][-1]
    assert last["time_from_start"] == {"sec": 2, "nanosec": 0}
    np.testing.assert_allclose(last["positions"], q[-1])
    np.testing.assert_allclose(msg["points"][3]["velocities"], np.full(7, 0.05))
    assert last["effort"] == []
    with pytest.raises(xflowmp.ShapeError, match="^motion: expected one motion"):
        xflowmp.ros_joint_trajectory(motion[None].repeat(2, axis=0), T)
    with pytest.raises(xflowmp.ArgumentError, match="^joint_names: "):
        xflowmp.ros_joint_trajectory(motion, T, joint_names=["a"])
    with pytest.raises(xflowmp.ArgumentError, match="^duration: "):
        xflowmp.ros_joint_trajectory(motion, -1.0)
