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


def test_angular_acceleration(rng):
    """order=2: zero for a constant-rate rotation (as scipy's), and on
    general keys equal to Richardson differences of order=1 in both frames
    (body = R^T world for the acceleration: the cross term w x w vanishes)."""
    r0, w, times, exact = constant_rate(rng)
    ours = sphspline.RotationSpline(times, exact(times))
    t = np.linspace(times[0], times[-1], 101)
    np.testing.assert_allclose(ours(t, 2), 0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ScipySpline(times, exact(times))(t, 2), 0, rtol=0, atol=1e-9)
    keys = Rotation.from_quat(path(rng, 4, (7,)))
    times = np.cumsum(rng.uniform(0.3, 1.0, size=7))
    s = sphspline.RotationSpline(times, keys)
    h = 1e-4
    ts = np.linspace(times[0] + 0.05, times[-1] - 0.05, 13)
    ts = ts[[np.abs(times - x).min() > 3 * h for x in ts]]
    for frame in ("body", "world"):
        d1 = (s(ts + h, 1, frame=frame) - s(ts - h, 1, frame=frame)) / (2 * h)
        d2 = (s(ts + h / 2, 1, frame=frame) - s(ts - h / 2, 1, frame=frame)) / h
        ref = (4 * d2 - d1) / 3
        np.testing.assert_allclose(s(ts, 2, frame=frame), ref, rtol=0, atol=1e-6 * np.abs(ref).max())
    np.testing.assert_allclose(s(ts, 2), s(ts).inv().apply(s(ts, 2, frame="world")), rtol=0, atol=1e-12)


def test_order_three_and_bad_input(rng):
    s = sphspline.RotationSpline([0, 1, 2], Rotation.random(3, random_state=1))
    with pytest.raises(ValueError, match="order must be"):
        s(0.5, 3)
    # Outside the keys: continued by default (as scipy's), refused on request.
    assert np.isfinite(s(2.5).as_quat()).all()
    strict = sphspline.RotationSpline([0, 1, 2], Rotation.random(3, random_state=1), extrapolate=False)
    with pytest.raises(sphspline.DomainError):
        strict(2.5)
    with pytest.raises(sphspline.InvalidInputError, match="times"):
        sphspline.RotationSpline([0, 1], Rotation.random(3, random_state=1))
    with pytest.raises(sphspline.InvalidInputError):
        sphspline.RotationSpline([0, 2, 1], Rotation.random(3, random_state=1))


def _paths(step_deg, count, seed):
    """Issue 21's key sets: 10 keys a path, uniformly random rotations
    (``step_deg=None``) or ``step_deg`` degrees of rotation per step about
    random axes."""
    rng = np.random.default_rng(seed)
    for i in range(count):
        if step_deg is None:
            yield Rotation.random(10, random_state=seed + i)
            continue
        axes = rng.normal(size=(9, 3))
        axes /= np.linalg.norm(axes, axis=1, keepdims=True)
        steps = Rotation.from_rotvec(axes * np.radians(step_deg))
        r = [Rotation.random(random_state=seed + i)]
        for s in steps:
            r.append(s * r[-1])
        yield Rotation.concatenate(r)


def test_every_rotation_path_interpolates_and_stays_near_scipy():
    """Issue 21: every path gives a spline (the classic one failed for 33%,
    0.5%, 21%, 59% and 88% of these), through every key to 1e-14 rad on
    S^3; the largest angle from scipy's RotationSpline on the same keys is
    reported, not required."""
    times = np.arange(10.0)
    t = np.linspace(0, 9, 451)
    worst = {}
    for step in (None, 90, 120, 150, 170):
        far = 0.0
        for keys in _paths(step, 40, 1000):
            s = sphspline.RotationSpline(times, keys)
            assert s.construction in ("classic", "refined")
            # The S^3 angle is half the rotation's.
            assert 0.5 * (s(times).inv() * keys).magnitude().max() <= 1.1e-14
            far = max(far, (s(t).inv() * ScipySpline(times, keys)(t)).magnitude().max())
        worst[step] = far
    print("largest angle from scipy's RotationSpline (rad):", worst)


def test_the_1026_keys_give_a_sound_spline():
    """Issue 21: the classic spline through Rotation.random(10,
    random_state=1026) is too close to a hemisphere's edge (key 2 missed,
    NoConvergenceError evaluated alone at t = 2): refused with refine
    "never", refined by default, and key 2 is hit when evaluated alone."""
    keys = Rotation.random(10, random_state=1026)
    times = np.arange(10.0)
    with pytest.raises(sphspline.InvalidInputError, match="allow refinement") as e:
        sphspline.RotationSpline(times, keys, refine="never")
    assert e.value.key is not None
    s = sphspline.RotationSpline(times, keys)
    assert s.construction == "refined" and len(s.curve) > 10
    assert 0.5 * (s(2.0).inv() * keys[2]).magnitude() <= 1.1e-14
    assert sphspline.RotationSpline(times, keys, refine="always").construction == "refined"
    with pytest.raises(sphspline.InvalidInputError, match="refine"):
        sphspline.RotationSpline(times, keys, refine="sometimes")


def test_holds_constant_attitude_q_then_minus_q_two_keys_one_key():
    hold = Rotation.from_rotvec([[0, 0, 0.3], [0, 0, 0.3], [0, 0.5, 0.3]])
    s = sphspline.RotationSpline([0, 1, 2], hold)
    assert (s([0.0, 1.0, 2.0]).inv() * hold).magnitude().max() < 1e-14
    still = Rotation.from_rotvec(np.tile([0.2, -0.1, 0.4], (10, 1)))
    s = sphspline.RotationSpline(np.arange(10.0), still)
    q = s(np.linspace(0, 9, 101)).as_quat()
    assert np.array_equal(q, np.tile(still[0].as_quat(), (101, 1))) or np.array_equal(
        q, np.tile(-still[0].as_quat(), (101, 1))
    )
    # q then -q: the same rotation, a hold.
    qa = Rotation.from_rotvec([0.3, 0.2, 0.1]).as_quat()
    s = sphspline.RotationSpline([0.0, 1.0], np.stack([qa, -qa]))
    assert s(0.5).magnitude() == pytest.approx(Rotation.from_quat(qa).magnitude(), abs=1e-15)
    two = Rotation.from_rotvec([[0, 0, 0], [0, 0, 2.0]])
    s = sphspline.RotationSpline([0.0, 2.0], two)
    np.testing.assert_allclose(s(1.0).as_rotvec(), [0, 0, 1.0], atol=1e-15)
    with pytest.raises(sphspline.InvalidInputError):
        sphspline.RotationSpline([0.0], Rotation.from_rotvec([[0, 0, 1.0]]))


def test_interpolate_takes_refine_and_says_how():
    pts = [[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]]
    with pytest.raises(sphspline.NoConvergenceError) as e:
        sphspline.interpolate(pts, params=[0.0, 1.0, 3.0], refine="never")
    assert e.value.key is not None and "interpolation point" in str(e.value)
    c = sphspline.interpolate(pts, params=[0.0, 1.0, 3.0])
    assert c.construction == "refined" and len(c) > 3
    np.testing.assert_allclose(c(np.array([0.0, 1.0, 3.0])), pts, atol=1e-14)
    batch = sphspline.interpolate([pts, pts], params=[0.0, 1.0, 3.0], refine="always")
    assert [b.construction for b in batch] == ["refined", "refined"]
    assert batch[0] == c
    classic = sphspline.interpolate([[1, 0, 0], [0.6, 0.8, 0], [0, 0.8, 0.6]])
    assert classic.construction == "classic"
    assert pickle.loads(pickle.dumps(c)).construction == "refined"


def test_extrapolates_by_default_as_scipy(rng):
    """Times outside the keys (scipy's own test times: ``t0 - 1e-8``, and
    ``-1`` and ``t_end + 2``) continue the end pieces by default, as
    scipy's RotationSpline: a constant rate about a fixed axis stays exact
    outside (the closed form), and random keys stay near scipy's (the
    curves differ; the largest angle is printed, not required)."""
    for _ in range(3):
        r0, w, times, exact = constant_rate(rng)
        s = sphspline.RotationSpline(times, exact(times))
        outside = np.array([times[0] - 1e-8, times[0] - 1.0, times[-1] + 2.0])
        err = (s(outside) * exact(outside).inv()).magnitude()
        assert err.max() < 1e-12, err
        rate = s(outside, 1)
        assert np.abs(rate - w).max() < 1e-9
        with pytest.raises(sphspline.DomainError):
            sphspline.RotationSpline(times, exact(times), extrapolate=False)(outside[1])
        again = pickle.loads(pickle.dumps(sphspline.RotationSpline(times, exact(times), extrapolate=False)))
        with pytest.raises(sphspline.DomainError):
            again(outside[1])
    worst = 0.0
    for i in range(20):
        keys = Rotation.from_rotvec(np.cumsum(rng.normal(scale=0.3, size=(11, 3)), axis=0))
        t = np.linspace(0.0, 10.0, 11)
        ours = sphspline.RotationSpline(t, keys)
        theirs = ScipySpline(t, keys)
        probe = np.array([-1e-8, -1.0, 12.0])
        try:
            got = ours(probe)
        except sphspline.DomainError:
            continue
        worst = max(worst, float((got * theirs(probe).inv()).magnitude().max()))
        assert ours(-1e-8).approx_equal(ours(0.0), atol=1e-7)
    print(f"largest angle to scipy's RotationSpline at -1e-8, -1, 12: {worst:.3g} rad")


def test_curves_take_extrapolate(rng):
    """``SphereBSpline(..., extrapolate=True)`` continues the curve; the
    default refuses outside the domain; the flag survives pickling and
    ``with_extrapolation``."""
    pts = [[1, 0, 0], [0.9, 0.4, 0.1], [0.7, 0.7, 0.2], [0.3, 0.9, 0.3]]
    c = sphspline.SphereBSpline(pts)
    assert not c.extrapolate
    with pytest.raises(sphspline.DomainError):
        c(1.5)
    e = sphspline.SphereBSpline(pts, extrapolate=True)
    assert e.extrapolate and c.with_extrapolation(True) == e
    # Continuity at the end: value and velocity from inside and outside.
    assert np.abs(e(1.0 + 1e-10) - e(1.0)).max() < 1e-9
    assert np.abs(e(1.0 + 1e-10, 1) - e(1.0, 1)).max() < 1e-8
    assert pickle.loads(pickle.dumps(e)).extrapolate
    with pytest.raises(sphspline.DomainError, match="too far outside"):
        e(40.0)
