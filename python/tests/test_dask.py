"""Dask: a chunked (m, n, d+1) array averaged with map_blocks, and a batch of
curves evaluated, on a distributed.LocalCluster with worker processes (so
that everything shipped is pickled), giving the same numbers as one
in-process call."""

from __future__ import annotations

import importlib
import os

import numpy as np
import pytest
from conftest import angle, near, path, unit

import sphspline


def _require(name: str):
    """The module, or a skip where it is missing; under any non-empty CI a
    missing module fails instead (.ci/run installs Dask), so that these tests
    cannot pass there by not running."""
    if os.environ.get("CI"):
        return importlib.import_module(name)
    return pytest.importorskip(name)


da = _require("dask.array")
distributed = _require("distributed")


@pytest.fixture(scope="module")
def client():
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=40
    ) as cluster, distributed.Client(cluster) as c:
        yield c


def test_average_chunked_array_with_map_blocks(client):
    rng = np.random.default_rng(9)
    pts = near(rng, unit(np.array([1.0, 2, -1, 0.5])), (4000, 6), 0.6)
    w = rng.uniform(0.1, 1, size=(4000, 6))
    x = da.from_array(pts, chunks=(500, 6, 4))
    # The weights get a trailing axis of length 1 so that their blocks line
    # up with the points' blocks (map_blocks aligns axes by position).
    wx = da.from_array(w[..., None], chunks=(500, 6, 1))
    avg = da.map_blocks(
        lambda p, w: sphspline.average(p, w[..., 0]), x, wx, drop_axis=1, chunks=(500, 4), dtype=np.float64
    )
    got = client.compute(avg).result()
    assert len(client.scheduler_info()["workers"]) == 2
    np.testing.assert_array_equal(got, sphspline.average(pts, w))


def test_evaluate_batch_of_curves_on_workers(client):
    rng = np.random.default_rng(10)
    keys = path(rng, 4, (64, 12), 0.35)
    curves = sphspline.interpolate(keys)
    # SphereBSpline objects travel to the worker processes by pickling.
    parts = [curves[i : i + 16] for i in range(0, 64, 16)]
    futures = client.map(lambda cs: sphspline.evaluate(cs, 100, backend="cpu"), parts)
    got = np.concatenate(client.gather(futures))
    # The CPU engine warm-starts each sample from the ones before it within
    # a work item (2048 samples), so another split of the batch can change
    # the last bit: the same numbers to rounding.
    assert angle(got, sphspline.evaluate(curves, 100, backend="cpu")).max() < 1e-15
    # The same with control points as a chunked Dask array.
    cp = np.stack([c.control_points for c in curves])
    knots = np.stack([c.knots for c in curves])
    x = da.from_array(cp, chunks=(16, 12, 4))
    k = da.from_array(knots[:, None, :], chunks=(16, 1, 16))  # blocks aligned by axis
    out = da.map_blocks(
        lambda c, k: sphspline.evaluate(c, 100, knots=k[:, 0, :], backend="cpu"),
        x,
        k,
        chunks=(16, 100, 4),
        dtype=np.float64,
    )
    want = sphspline.evaluate(cp, 100, knots=knots, backend="cpu")
    assert angle(client.compute(out).result(), want).max() < 1e-15
