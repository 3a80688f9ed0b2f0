"""SphereBSpline, interpolate and evaluate against independent references:
on one great circle a curve on the sphere is the Euclidean B-spline of the
angles (scipy.interpolate.BSpline here), degree 1 between two points is
slerp, velocities against Richardson-extrapolated differences, batches
against loops, pickling round trips."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from conftest import angle, near, need_gpu, path, random_rotation, unit
from scipy.interpolate import BSpline

import sphspline


def circle(rng, dim, n, knots=None, degree=3):
    """Control points on one great circle at angles th (a span shorter than pi)."""
    e = np.linalg.qr(rng.normal(size=(dim, 2)))[0].T
    th = np.sort(rng.uniform(-1.2, 1.2, size=n))
    pts = np.cos(th)[:, None] * e[0] + np.sin(th)[:, None] * e[1]
    return e, th, pts


def clamped(n, k):
    return np.concatenate([np.zeros(k), np.linspace(0, 1, n - k + 1), np.ones(k)])


@pytest.mark.parametrize("dim,degree", [(3, 3), (4, 2), (5, 3), (3, 1)])
def test_great_circle_curve_is_bspline_of_angles(rng, dim, degree):
    n = 7
    e, th, pts = circle(rng, dim, n)
    knots = np.sort(np.concatenate([np.zeros(degree + 1), rng.uniform(0.1, 0.9, n - degree - 1), np.ones(degree + 1)]))
    c = sphspline.SphereBSpline(pts, degree, knots)
    ref = BSpline(knots, th, degree)
    t = np.linspace(0, 1, 101)
    phi = ref(t)
    want = np.cos(phi)[:, None] * e[0] + np.sin(phi)[:, None] * e[1]
    assert angle(c(t), want).max() < 4e-15
    # Velocity: phi'(t) along the circle's tangent.
    dphi = ref.derivative()(t[1:-1])
    tangent = -np.sin(phi[1:-1])[:, None] * e[0] + np.cos(phi[1:-1])[:, None] * e[1]
    np.testing.assert_allclose(c(t[1:-1], 1), dphi[:, None] * tangent, rtol=0, atol=1e-12 * max(1, abs(dphi).max()))


def test_degree_one_between_two_points_is_slerp(rng):
    a, b = unit(rng.normal(size=(2, 4)))
    c = sphspline.SphereBSpline(np.stack([a, b]), degree=1)
    th = np.arccos(a @ b)
    for s in np.linspace(0, 1, 11):
        want = (np.sin((1 - s) * th) * a + np.sin(s * th) * b) / np.sin(th)
        assert angle(c(s), want) < 2e-15


def test_velocity_against_richardson(rng):
    pts = near(rng, unit(np.array([1.0, 1, 0.3])), (8,), 0.5)
    c = sphspline.SphereBSpline(pts, 3)
    h = 1e-3
    for t in (0.13, 0.41, 0.77):
        d1 = (c(t + h) - c(t - h)) / (2 * h)
        d2 = (c(t + h / 2) - c(t - h / 2)) / h
        fd = (4 * d2 - d1) / 3
        np.testing.assert_allclose(c(t, 1), fd, rtol=0, atol=1e-9)


def test_rotation_invariance(rng):
    pts = near(rng, unit(np.array([0.0, 1, 2, 1])), (6,), 0.6)
    q = random_rotation(rng, 4)
    t = np.linspace(0, 1, 33)
    a = sphspline.SphereBSpline(pts, 3)(t)
    b = sphspline.SphereBSpline(pts @ q.T, 3)(t)
    assert angle(b, a @ q.T).max() < 4e-15


def test_properties_and_sample(rng):
    pts = near(rng, unit(np.array([1.0, 0, 0])), (5,), 0.5)
    knots = [0, 0, 0, 0.3, 0.5, 2, 2, 2]
    c = sphspline.SphereBSpline(pts, degree=2, knots=knots)
    assert c.degree == 2 and c.dim == 3 and len(c) == 5
    assert c.domain == (0.0, 2.0)
    np.testing.assert_array_equal(c.knots, knots)
    np.testing.assert_allclose(np.linalg.norm(c.control_points, axis=1), 1, atol=1e-15)
    t, p = c.sample(9)
    assert t[0] == 0 and t[-1] == 2 and p.shape == (9, 3)
    np.testing.assert_array_equal(p, c(t))
    assert c(1.0).shape == (3,) and c([1.0]).shape == (1, 3)
    assert c.params is None and c.residual is None


def test_nu2_is_not_yet_available(rng):
    c = sphspline.SphereBSpline(near(rng, unit(np.ones(3)), (4,), 0.3))
    with pytest.raises(ValueError, match="nu=2"):
        c(0.5, 2)


def test_pickle_round_trip(rng):
    c = sphspline.interpolate(path(rng, 3, (6,)))
    d = pickle.loads(pickle.dumps(c))
    assert d == c
    np.testing.assert_array_equal(d.control_points, c.control_points)
    np.testing.assert_array_equal(d.knots, c.knots)
    np.testing.assert_array_equal(d.params, c.params)
    assert (d.iterations, d.residual) == (c.iterations, c.residual)
    t = np.linspace(0, 1, 17)
    np.testing.assert_array_equal(d(t), c(t))


@pytest.mark.parametrize("params", [None, "uniform", "chordal", "centripetal"])
def test_interpolate_hits_the_points(rng, params):
    pts = path(rng, 3, (9,))
    c = sphspline.interpolate(pts, params=params)
    assert c.residual < 1e-14
    assert angle(c(c.params), pts).max() < 2e-14
    assert c.params[0] == 0 and c.params[-1] == 1


def test_interpolate_at_times_and_batch_equals_loop(rng):
    pts = path(rng, 4, (4, 8))
    times = np.cumsum(rng.uniform(0.2, 2.0, size=(4, 8)), axis=1)
    curves = sphspline.interpolate(pts, params=times, degree=3)
    assert len(curves) == 4
    for i, c in enumerate(curves):
        one = sphspline.interpolate(pts[i], params=times[i])
        assert one == c
        np.testing.assert_array_equal(c.params, times[i])
        assert c.domain == (times[i, 0], times[i, -1])
        assert angle(c(times[i]), pts[i]).max() < 2e-14


def test_evaluate_arrays_equals_loop(rng):
    cp = near(rng, unit(np.array([1.0, 0.5, 2])), (6, 7), 0.5)
    out = sphspline.evaluate(cp, 25, degree=3, backend="cpu")
    assert out.shape == (6, 25, 3)
    for i in range(6):
        c = sphspline.SphereBSpline(cp[i], 3)
        t, p = c.sample(25)
        assert angle(out[i], p).max() < 1e-15
    # Explicit parameters, shared by every curve or one row per curve.
    t = np.array([0.0, 0.25, 0.9])
    a = sphspline.evaluate(cp, t, backend="cpu")
    b = sphspline.evaluate(cp, np.tile(t, (6, 1)), backend="cpu")
    np.testing.assert_array_equal(a, b)
    for i in range(6):
        assert angle(a[i], sphspline.SphereBSpline(cp[i], 3)(t)).max() < 1e-15


def test_evaluate_knots_and_list_of_curves(rng):
    cp = near(rng, unit(np.array([0.2, 1, 1, 1])), (3, 6), 0.5)
    knots = np.array([[0, 0, 0, 0.2 * i + 0.1, 0.6, 0.8, 1, 1, 1] for i in range(3)])
    out = sphspline.evaluate(cp, 11, degree=2, knots=knots, backend="cpu")
    curves = [sphspline.SphereBSpline(cp[i], 2, knots[i]) for i in range(3)]
    # (The curves hold normalised control points; the arrays are normalised
    # on the way in: the same to rounding.)
    assert angle(sphspline.evaluate(curves, 11, backend="cpu"), out).max() < 1e-15
    assert angle(sphspline.evaluate(curves[1], 11, backend="cpu"), out[1]).max() < 1e-15
    # S^5 curves run curve by curve on the CPU.
    cp6 = near(rng, unit(np.ones(6)), (2, 5), 0.4)
    out6 = sphspline.evaluate(cp6, 7, backend="auto")
    for i in range(2):
        assert angle(out6[i], sphspline.SphereBSpline(cp6[i]).sample(7)[1]).max() < 1e-15


def test_evaluate_gpu_matches_cpu(rng):
    need_gpu()
    cp = near(rng, unit(np.array([1.0, 2, 0.5, -1])), (40, 12), 0.5)
    cpu = sphspline.evaluate(cp, 200, backend="cpu")
    gpu = sphspline.evaluate(cp, 200, backend="gpu")
    assert np.isfinite(gpu).all()
    assert angle(gpu, cpu).max() < 1e-6
