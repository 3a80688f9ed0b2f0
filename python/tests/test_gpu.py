"""The GPU path (lavapipe under CI): one device per process, created lazily,
never at import; GPU answers against the CPU's f64 answers."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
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
