"""MMD, TJ and EC on numpy arrays, and the normaliser between physical and normalised units."""

import numpy as np
import pytest

import xflowmp

L = 32


def lines(starts, goal, dof=2):
    """Straight constant-speed motions [n, L, 3d] in normalised time u in [0, 1]."""
    u = np.linspace(0.0, 1.0, L)[:, None]
    out = []
    for s in starts:
        s, g = np.asarray(s, float), np.asarray(goal, float)
        q = (1 - u) * s + u * g
        out.append(np.concatenate([q, np.tile(g - s, (L, 1)), np.zeros((L, dof))], axis=1))
    return np.asarray(out, dtype=np.float32)


def test_mmd_is_zero_for_a_set_against_itself_and_grows_with_a_shift():
    a = lines([[-1.0, y] for y in np.linspace(-0.5, 0.5, 5)], [1.0, 0.0])
    assert xflowmp.mmd(a, a) == pytest.approx(0.0, abs=1e-12)
    last = 0.0
    for shift in (0.01, 0.1, 0.5):
        b = a.copy()
        b[:, :, 1] += shift
        m = xflowmp.mmd(a, b)
        assert m > last
        last = m


def test_energy_and_jerkiness_of_a_straight_line():
    m = lines([[-1.0, 0.0]], [1.0, 0.5])
    # EC = |g - s|^2 for a constant velocity over u in [0, 1]; TJ = 0.
    assert xflowmp.energy(m[0]) == pytest.approx(4.25, rel=1e-5)
    assert xflowmp.jerkiness(m[0]) == pytest.approx(0.0, abs=1e-6)
    both = xflowmp.energy(np.concatenate([m, m]))
    assert both.shape == (2,)


def test_physical_motions_are_measured_through_their_normaliser():
    n = xflowmp.Normaliser([1.0, 2.0], [0.5, 4.0], 5.0)
    normalised = lines([[-1.0, 0.0], [0.0, -1.0]], [1.0, 0.5])
    physical = n.denormalise(normalised)
    assert physical.shape == normalised.shape and physical.dtype == np.float32
    np.testing.assert_allclose(physical[0, 0, :2], [0.5, 2.0], rtol=1e-6)
    np.testing.assert_allclose(n.normalise(physical), normalised, atol=1e-6)
    np.testing.assert_allclose(xflowmp.energy(physical, n), xflowmp.energy(normalised), rtol=1e-5)
    assert xflowmp.mmd(physical, physical[::-1], n) == pytest.approx(
        xflowmp.mmd(normalised, normalised[::-1]), abs=1e-9)


def test_metric_arguments_are_checked_by_name():
    a = lines([[-1.0, 0.0]], [1.0, 0.5])
    with pytest.raises(xflowmp.DtypeError, match="^generated: .*int64"):
        xflowmp.mmd(a.astype(np.int64), a)
    with pytest.raises(xflowmp.ShapeError, match="^experts: "):
        xflowmp.mmd(a, a[:, :, :5])
    with pytest.raises(xflowmp.ShapeError, match="^experts: horizon"):
        xflowmp.mmd(a, a[:, :10])
    bad = a.copy()
    bad[0, 3, 0] = np.nan
    with pytest.raises(xflowmp.NonFiniteError, match="^motions: NaN"):
        xflowmp.energy(bad)
    with pytest.raises(xflowmp.ShapeError, match="^motions: "):
        xflowmp.jerkiness(np.zeros(6, dtype=np.float32))
    with pytest.raises(xflowmp.ShapeError, match="^motions: "):
        xflowmp.Normaliser([0.0, 0.0, 0.0], [1.0, 1.0, 1.0], 1.0).normalise(a)
    with pytest.raises(xflowmp.ArgumentError, match="^duration: "):
        xflowmp.Normaliser([0.0], [1.0], 0.0)
    with pytest.raises(xflowmp.MotionError):
        xflowmp.Normaliser([0.0], [-1.0], 1.0)
