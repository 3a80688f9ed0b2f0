"""RotationSpline against closed forms and scipy: keyframes of a rotation at a
constant rate about a fixed axis (any axis, uneven times) are reproduced at
every time, the angular rate is that constant rate (in scipy's body frame,
or the world frame on request), as scipy's RotationSpline does."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from conftest import path
from scipy.spatial.transform import Rotation, RotationSpline as ScipySpline

import sphspline


def constant_rate(rng):
    """R(t) = R0 exp(t [w]) : body rate w, world rate R0 w, both constant."""
    r0 = Rotation.from_rotvec(rng.normal(size=3))
    axis = rng.normal(size=3)
    w = axis / np.linalg.norm(axis) * rng.uniform(0.3, 1.2)
    times = np.cumsum(np.concatenate([[rng.uniform(-1, 1)], rng.uniform(0.2, 1.5, size=8)]))
    return r0, w, times, lambda t: r0 * Rotation.from_rotvec(np.multiply.outer(t, w))


def test_constant_rate_reproduced_and_rate_is_constant(rng):
    for _ in range(5):
        r0, w, times, exact = constant_rate(rng)
        s = sphspline.RotationSpline(times, exact(times))
        t = np.linspace(times[0], times[-1], 997)
        got = s(t)
        assert isinstance(got, Rotation)
        assert (got.inv() * exact(t)).magnitude().max() < 1e-14
        np.testing.assert_allclose(s(t, 1), np.tile(w, (len(t), 1)), rtol=0, atol=1e-13)
        np.testing.assert_allclose(s(t, 1, frame="world"), np.tile(r0.apply(w), (len(t), 1)), rtol=0, atol=1e-13)


def test_agrees_with_scipy_on_constant_rate(rng):
    r0, w, times, exact = constant_rate(rng)
    ours = sphspline.RotationSpline(times, exact(times))
    theirs = ScipySpline(times, exact(times))
    t = np.linspace(times[0], times[-1], 301)
    assert (ours(t).inv() * theirs(t)).magnitude().max() < 1e-14
    np.testing.assert_allclose(ours(t, 1), theirs(t, 1), rtol=0, atol=1e-13)
    # One time gives one Rotation and a (3,) rate, as in scipy.
    assert ours(float(times[2])).single and ours(float(times[2]), 1).shape == (3,)


def test_keys_hit_and_rate_matches_finite_differences(rng):
    keys = Rotation.from_quat(path(rng, 4, (7,)))
    times = np.cumsum(rng.uniform(0.3, 1.0, size=7))
    s = sphspline.RotationSpline(times, keys)
    # Keys are reproduced (up to the quaternion sign, which is irrelevant).
    assert (s(times).inv() * keys).magnitude().max() < 1e-13
    h = 1e-4
    for t in np.linspace(times[0] + 0.01, times[-1] - 0.01, 9):
        # Body rate: R(t)^-1 R(t+h) ~ exp(h w_body); Richardson on h.
        d1 = (s(t - h).inv() * s(t + h)).as_rotvec() / (2 * h)
        d2 = (s(t - h / 2).inv() * s(t + h / 2)).as_rotvec() / h
        np.testing.assert_allclose(s(t, 1), (4 * d2 - d1) / 3, rtol=0, atol=1e-8)


def test_arrays_scalar_first_and_signs(rng):
    keys = Rotation.from_quat(path(rng, 4, (5,)))
    times = np.arange(5.0)
    q = keys.as_quat()
    q[1::2] *= -1  # the same rotations with flipped signs
    a = sphspline.RotationSpline(times, keys)
    b = sphspline.RotationSpline(times, q)
    c = sphspline.RotationSpline(times, q[:, [3, 0, 1, 2]], scalar_first=True)
    t = np.linspace(0, 4, 41)
    assert (a(t).inv() * b(t)).magnitude().max() < 1e-15
    assert (a(t).inv() * c(t)).magnitude().max() < 1e-15
    assert a.domain == (0.0, 4.0)
    np.testing.assert_array_equal(a.times, times)
    assert a.curve.dim == 4


def test_pickle_round_trip(rng):
    keys = Rotation.from_quat(path(rng, 4, (6,)))
    s = sphspline.RotationSpline(np.cumsum(rng.uniform(0.2, 1, 6)), keys)
    u = pickle.loads(pickle.dumps(s))
    t = np.linspace(*s.domain, 23)
    np.testing.assert_array_equal(u(t).as_quat(), s(t).as_quat())
    np.testing.assert_array_equal(u(t, 1), s(t, 1))


def test_order_two_and_bad_input(rng):
    s = sphspline.RotationSpline([0, 1, 2], Rotation.random(3, random_state=1))
    with pytest.raises(ValueError, match="order=2"):
        s(0.5, 2)
    with pytest.raises(sphspline.DomainError):
        s(2.5)
    with pytest.raises(sphspline.InvalidInputError, match="times"):
        sphspline.RotationSpline([0, 1], Rotation.random(3, random_state=1))
    with pytest.raises(sphspline.InvalidInputError):
        sphspline.RotationSpline([0, 2, 1], Rotation.random(3, random_state=1))
