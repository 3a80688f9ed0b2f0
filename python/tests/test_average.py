"""sphspline.average against independent references: slerp in closed form,
the weighted mean of angles on one great circle, rotation invariance, the
batch against a loop."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import angle, near, need_gpu, random_rotation, unit

import sphspline


def slerp(a: np.ndarray, b: np.ndarray, s: float) -> np.ndarray:
    th = np.arccos(np.clip(a @ b, -1, 1))
    return (np.sin((1 - s) * th) * a + np.sin(s * th) * b) / np.sin(th)


@pytest.mark.parametrize("dim", [2, 3, 4, 6])
def test_two_points_is_slerp(rng, dim):
    for _ in range(20):
        a, b = unit(rng.normal(size=(2, dim)))
        if a @ b < -0.9:
            continue
        s = rng.uniform(0.05, 0.95)
        got = sphspline.average(np.stack([a, b]), [1 - s, s])
        assert angle(got, slerp(a, b, s)) < 2e-15


def test_great_circle_is_mean_of_angles(rng):
    # Points on the great circle spanned by two orthonormal vectors, within
    # an arc shorter than pi: the average sits at the weighted mean angle.
    for dim in (3, 4, 5):
        e = np.linalg.qr(rng.normal(size=(dim, 2)))[0].T
        th = rng.uniform(-1.4, 1.4, size=7)
        w = rng.uniform(0.1, 2.0, size=7)
        pts = np.cos(th)[:, None] * e[0] + np.sin(th)[:, None] * e[1]
        mean = (w @ th) / w.sum()
        want = np.cos(mean) * e[0] + np.sin(mean) * e[1]
        assert angle(sphspline.average(pts, w), want) < 4e-15


def test_rotation_invariance(rng):
    for dim in (3, 4, 7):
        c = unit(rng.normal(size=dim))
        pts = near(rng, c, (9,), 0.6)
        w = rng.uniform(0, 1, size=9)
        q = random_rotation(rng, dim)
        a = sphspline.average(pts, w)
        b = sphspline.average(pts @ q.T, w)
        assert angle(b, q @ a) < 4e-15


def test_batch_equals_loop(rng):
    pts = near(rng, unit(np.array([1.0, 2, 3, 4])), (5, 3, 6), 0.5)
    w = rng.uniform(0.1, 1, size=(5, 3, 6))
    batch, info = sphspline.average(pts, w, return_info=True)
    assert batch.shape == (5, 3, 4)
    assert info.iterations.shape == (5, 3) and info.residual.shape == (5, 3)
    assert info.backend == "cpu"
    for i in range(5):
        for j in range(3):
            one, one_info = sphspline.average(pts[i, j], w[i, j], return_info=True)
            np.testing.assert_array_equal(batch[i, j], one)
            assert one_info.iterations == info.iterations[i, j]
            assert one_info.residual < 1e-15


def test_other_spheres_batch(rng):
    # S^1 and S^5 go set by set through the general average; same answers.
    for dim in (2, 6):
        pts = near(rng, unit(np.ones(dim)), (4, 5), 0.4)
        batch = sphspline.average(pts)
        for i in range(4):
            np.testing.assert_array_equal(batch[i], sphspline.average(pts[i]))


def test_input_layouts_and_dtypes(rng):
    pts = near(rng, unit(np.array([1.0, 0, 1])), (3, 5), 0.5)
    want = sphspline.average(pts)
    # Fortran order, float32, lists, strided views: converted once, same answers.
    np.testing.assert_allclose(sphspline.average(np.asfortranarray(pts)), want, rtol=0, atol=0)
    np.testing.assert_allclose(sphspline.average(pts.tolist()), want, rtol=0, atol=0)
    wide = np.zeros((3, 5, 6))
    wide[..., ::2] = pts
    np.testing.assert_array_equal(sphspline.average(wide[..., ::2]), want)
    assert angle(sphspline.average(pts.astype(np.float32)), want).max() < 1e-6


def test_points_are_normalised_and_weights_scaled(rng):
    pts = near(rng, unit(np.array([0.0, 1, 1])), (6,), 0.5)
    w = rng.uniform(0.1, 1, size=6)
    a = sphspline.average(pts, w)
    b = sphspline.average(pts * rng.uniform(0.5, 3, size=(6, 1)), 7.5 * w)
    assert angle(a, b) < 2e-15


def test_a1_agrees_with_a2(rng):
    pts = near(rng, unit(np.array([1.0, -1, 2])), (50, 6), 0.7)
    a1 = sphspline.average(pts, algorithm="a1")
    a2 = sphspline.average(pts, algorithm="a2")
    assert angle(a1, a2).max() < 1e-13


def test_gpu_matches_cpu(rng):
    need_gpu()
    pts = near(rng, unit(np.array([1.0, 2, 0.5, -1])), (300, 5), 0.5)
    cpu = sphspline.average(pts, backend="cpu")
    gpu, info = sphspline.average(pts, backend="gpu", return_info=True)
    assert info.backend == "gpu"
    assert np.isfinite(gpu).all()
    assert angle(gpu, cpu).max() < 1e-6
    # The residual is computed in f64 at the GPU's point: about f32 rounding.
    assert info.residual.max() < 1e-6
