"""The GPU path (lavapipe under CI): one device per process, created lazily,
never at import; GPU answers against the CPU's f64 answers."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import angle, need_gpu, path

import sphspline


def test_device_is_created_lazily_once():
    need_gpu()
    code = """
import numpy as np, sphspline
print(sphspline.info()["gpu_device_created"])
sphspline.average(np.array([[1.0, 0, 0], [0, 1, 0]]), backend="cpu")
print(sphspline.info()["gpu_device_created"])
sphspline.average(np.array([[1.0, 0, 0], [0, 1, 0]]), backend="gpu")
print(sphspline.info()["gpu_device_created"])
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=os.environ)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["False", "False", "True"]


def test_auto_uses_gpu_for_large_batches_and_matches_cpu(rng):
    need_gpu()
    pts = path(rng, 4, (200, 12), 0.4)
    curves = sphspline.interpolate(pts)
    n = sphspline.AUTO_GPU_MIN_WORK // 200 + 1
    gpu = sphspline.evaluate(curves, n, backend="auto")
    cpu = sphspline.evaluate(curves, n, backend="cpu")
    assert np.isfinite(gpu).all()
    err = angle(gpu, cpu)
    assert err.max() < 1e-6
    assert err.max() > 0  # f32 on the GPU: not the CPU's bits, so the GPU ran


def test_validate():
    need_gpu()
    r = sphspline.validate(curves=50, samples=64)
    assert r["passed"], r
    assert r["samples"] == 50 * 64 and r["max_error"] < 1e-6


def test_f64_precision_matches_the_cpu_to_1e15(rng):
    """``precision="f64"``: the GPU's f32 answers polished by f64 Newton
    steps, against the CPU's f64 (an independent engine): within 1e-15 rad,
    where f32 alone is about 1e-7 rad off."""
    need_gpu()
    pts = path(rng, 4, (40, 12), 0.4)
    curves = sphspline.interpolate(pts)
    cpu = sphspline.evaluate(curves, 64, backend="cpu")
    f32 = sphspline.evaluate(curves, 64, backend="gpu")
    f64 = sphspline.evaluate(curves, 64, backend="gpu", precision="f64")
    assert np.isfinite(f64).all()
    assert angle(f32, cpu).max() > 1e-12  # f32 alone is not this close
    assert angle(f64, cpu).max() <= 1e-15
    sets = path(rng, 3, (500, 4), 0.5)
    a_cpu = sphspline.average(sets, backend="cpu")
    a_f64 = sphspline.average(sets, backend="gpu", precision="f64")
    assert angle(a_f64, a_cpu).max() <= 1e-15
    r = sphspline.validate(curves=20, samples=32, max_error=1e-15, precision="f64")
    assert r["passed"] and r["precision"] == "f64", r


def test_precision_is_checked():
    with pytest.raises(sphspline.InvalidInputError, match="precision"):
        sphspline.average(np.array([[1.0, 0, 0], [0, 1, 0]]), precision="f16")


def test_no_driver_noise_on_stderr():
    """Listing adapters and computing on the GPU print nothing on standard
    error (Mesa's WSI layer complains about XDG_RUNTIME_DIR when an instance
    enables window-system extensions; the package's instances do not)."""
    need_gpu()
    code = """
import numpy as np, sphspline
sphspline.info()
sphspline.average(np.array([[1.0, 0, 0], [0, 1, 0]]), backend="gpu")
"""
    env = {k: v for k, v in os.environ.items() if k != "XDG_RUNTIME_DIR"}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env)
    assert r.returncode == 0, r.stderr
    assert r.stderr == "", r.stderr


def test_offset_knots_and_large_sets_on_the_gpu_match_the_cpu(rng):
    """Issue 23: keyframes at Unix times in milliseconds, sampled evenly on
    ``auto`` (the GPU for this many samples), and one set of 10^5 points
    with ``backend="gpu"`` agree with the CPU to the f32 bound (before: 1.5e-4
    rad and 0.06 rad, with no error)."""
    need_gpu()
    keys = path(rng, 4, (20, 10), 0.4)
    times = 1.7e12 + np.arange(10.0)
    curves = sphspline.interpolate(keys, np.broadcast_to(times, (20, 10)))
    n = sphspline.AUTO_GPU_MIN_WORK // 20 + 1
    gpu = sphspline.evaluate(curves, n, backend="auto")
    cpu = sphspline.evaluate(curves, n, backend="cpu")
    err = angle(gpu, cpu)
    assert 0 < err.max() < 1e-6, err.max()
    pts = path(rng, 3, (1, 100_000), 1e-5)
    g = sphspline.average(pts, backend="gpu")
    c = sphspline.average(pts, backend="cpu")
    assert angle(g, c).max() < 1e-6
