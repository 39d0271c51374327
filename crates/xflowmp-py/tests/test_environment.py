"""The benchmarks' worlds: signed distances, the collision check, the clearance cost and its
gradient, in physical units."""

import numpy as np
import pytest

import xflowmp

CIRCLE = [0.33135, 0.62881]  # an EnvDense2D circle of radius 0.125


def line(a, b, n=64):
    u = np.linspace(0.0, 1.0, n)[:, None]
    return (1 - u) * np.asarray(a) + u * np.asarray(b)


def test_signed_distance_and_its_gradient_at_a_circle():
    env = xflowmp.Environment.point_mass()
    assert (env.name, env.dof, env.margin) == ("EnvDense2D", 2, 0.01)
    np.testing.assert_array_equal(env.lower, [-1.0, -1.0])
    assert env.signed_distance(CIRCLE) == pytest.approx(-0.125, abs=1e-12)
    q = np.array([CIRCLE[0] - 0.2, CIRCLE[1]])
    phi, grad = env.signed_distance_gradient(q)
    assert phi == pytest.approx(0.2 - 0.125, abs=1e-9)
    np.testing.assert_allclose(grad, [-1.0, 0.0], atol=1e-9)
    batch = np.stack([CIRCLE, q])
    np.testing.assert_allclose(env.signed_distance(batch), [-0.125, 0.075], atol=1e-9)
    phis, grads = env.signed_distance_gradient(batch)
    assert phis.shape == (2,) and grads.shape == (2, 2)
    np.testing.assert_array_equal(env.is_free(batch), [False, True])
    assert env.is_free(q) is True


def test_the_collision_check_finds_the_first_segment_through_an_obstacle():
    env = xflowmp.Environment.point_mass()
    through = line([CIRCLE[0] - 0.3, CIRCLE[1]], [CIRCLE[0] + 0.3, CIRCLE[1]])
    hit = env.first_collision(through)
    assert isinstance(hit, int) and 0 < hit < len(through)
    assert env.is_collision_free(through) is False
    # Every waypoint before the hit is free.
    assert env.is_free(through[:hit]).all()
    # A motion (L, 3d) is read by its positions; a batch gives one answer each.
    motion = np.concatenate([through, np.zeros_like(through), np.zeros_like(through)], axis=1)
    assert env.first_collision(motion) == hit
    clear = line([-0.95, -0.95], [-0.95, -0.6])
    assert env.first_collision(clear) is None
    assert env.first_collision(np.stack([through, clear])) == [hit, None]
    np.testing.assert_array_equal(env.is_collision_free(np.stack([through, clear])), [False, True])


def test_the_cost_is_zero_when_clear_and_its_gradient_is_the_costs_derivative():
    env = xflowmp.Environment.point_mass()
    clear = line([-0.95, -0.95], [-0.95, -0.6])
    assert env.cost(clear) == 0.0
    near = line([CIRCLE[0] - 0.3, CIRCLE[1] + 0.1], [CIRCLE[0] + 0.3, CIRCLE[1] + 0.1], n=16)
    c, g = env.cost_gradient(near, clearance=0.03)
    assert c > 0 and g.shape == (16, 2)
    assert c == env.cost(near, clearance=0.03)
    h, numeric = 1e-6, np.zeros_like(near)
    for i in range(near.shape[0]):
        for j in range(2):
            up, down = near.copy(), near.copy()
            up[i, j] += h
            down[i, j] -= h
            numeric[i, j] = (env.cost(up, 0.03) - env.cost(down, 0.03)) / (2 * h)
    np.testing.assert_allclose(g, numeric, atol=1e-6)
    costs, grads = env.cost_gradient(np.stack([near, clear[:16]]), 0.03)
    assert costs.shape == (2,) and grads.shape == (2, 16, 2) and costs[1] == 0.0


def test_bad_shapes_and_values_name_the_argument():
    env = xflowmp.Environment.point_mass("EnvSimple2D")
    with pytest.raises(xflowmp.ShapeError, match=r"^q: expected shape \(2,\) or \(m, 2\), got \(3,\)"):
        env.signed_distance([0.0, 0.0, 0.0])
    with pytest.raises(xflowmp.ShapeError, match=r"^trajectory: expected shape \(L, 2\)"):
        env.first_collision(np.zeros((10, 5)))
    with pytest.raises(xflowmp.NonFiniteError, match="^trajectory: "):
        env.cost(np.full((4, 2), np.nan))
    with pytest.raises(xflowmp.ArgumentError, match="^clearance: "):
        env.cost(np.zeros((4, 2)), clearance=-1.0)
    with pytest.raises(xflowmp.ArgumentError, match="^name: "):
        xflowmp.Environment.point_mass("EnvMaze")
    with pytest.raises(xflowmp.ArgumentError, match=r"^upper: upper\[0\]"):
        xflowmp.Environment.bounds([0.0, 0.0], [0.0, 1.0])


def test_a_box_has_no_obstacles_and_the_arm_has_a_shelf():
    box = xflowmp.Environment.bounds([0.0, 0.0], [1.0, 2.0])
    assert box.signed_distance([0.5, 0.5]) == np.inf
    assert box.is_free([0.5, 1.5]) and not box.is_free([0.5, 2.5])
    assert box.cost(line([0.1, 0.1], [0.9, 1.9])) == 0.0
    arm = xflowmp.Environment.kinova()
    home = xflowmp.Gen3().home
    assert arm.dof == 7 and arm.is_free(home)
    phi, grad = arm.signed_distance_gradient(home)
    assert np.isfinite(phi) and phi > arm.margin and grad.shape == (7,)
