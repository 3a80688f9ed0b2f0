"""Shared helpers: seeded inputs, angles, and the GPU rule (a test needing an
adapter skips with a reason locally, and fails under CI, where CI is set and
non-empty)."""

from __future__ import annotations

import os

import numpy as np
import pytest

import sphspline


def under_ci() -> bool:
    return bool(os.environ.get("CI", "").strip())


def need_gpu() -> None:
    """Skips (locally) or fails (under CI) when no GPU adapter exists."""
    adapters = sphspline.info()["adapters"]
    if not adapters:
        msg = "no GPU adapter (install mesa-vulkan-drivers for lavapipe)"
        if under_ci():
            pytest.fail(f"CI is set and {msg}")
        pytest.skip(msg)


def angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between unit vectors along the last axis, accurate near 0 and pi."""
    a = np.asarray(a)
    b = np.asarray(b)
    return 2 * np.arctan2(np.linalg.norm(a - b, axis=-1), np.linalg.norm(a + b, axis=-1))


def unit(x: np.ndarray) -> np.ndarray:
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def near(rng: np.random.Generator, centre: np.ndarray, shape: tuple, spread: float) -> np.ndarray:
    """Random unit vectors at most `spread` radians from the unit vector `centre`."""
    v = rng.normal(size=shape + centre.shape)
    v = unit(v - (v @ centre)[..., None] * centre)
    a = rng.uniform(0, spread, size=shape + (1,))
    return np.cos(a) * centre + np.sin(a) * v


def path(rng: np.random.Generator, dim: int, shape: tuple, step: float = 0.3) -> np.ndarray:
    """Random paths of shape[-1] points: steps of about `step` radians in a
    slowly turning direction (the kind of points one interpolates)."""
    *lead, n = shape
    out = np.empty(tuple(lead) + (n, dim))
    for idx in np.ndindex(*lead):
        p = unit(rng.normal(size=dim))
        d = rng.normal(size=dim)
        for i in range(n):
            out[idx + (i,)] = p
            d = d + 0.3 * rng.normal(size=dim)
            d = unit(d - (d @ p) * p)
            s = step * rng.uniform(0.5, 1.5)
            p = np.cos(s) * p + np.sin(s) * d
            d = -np.sin(s) * out[idx + (i,)] + np.cos(s) * d
    return out


def random_rotation(rng: np.random.Generator, dim: int) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(dim, dim)))
    return q * np.sign(np.diag(r))


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261215)
