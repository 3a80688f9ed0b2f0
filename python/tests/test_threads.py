"""Heavy calls release the GIL: Python code in another thread keeps running
while a batch is computed, and concurrent calls give the same answers."""

from __future__ import annotations

import threading
import time

import numpy as np
from conftest import near, unit

import sphspline


def test_batch_releases_the_gil(rng):
    pts = near(rng, unit(np.array([1.0, 2, 3, 4])), (150000, 6), 0.5)
    inside = threading.Event()
    done = threading.Event()
    out = {}

    def work():
        inside.set()
        out["a"] = sphspline.average(pts, backend="cpu")
        done.set()

    t = threading.Thread(target=work)
    t0 = time.perf_counter()
    t.start()
    inside.wait()
    ticks = 0
    while not done.is_set():
        ticks += 1
        time.sleep(0.001)
    t.join()
    elapsed = time.perf_counter() - t0
    # With the GIL held for the whole call, this loop would tick only around
    # the call's start and end (switch interval 5 ms).
    assert elapsed > 0.05, elapsed  # the call was long enough to tell
    assert ticks > 0.2 * elapsed / 0.002, (ticks, elapsed)
    np.testing.assert_array_equal(out["a"], sphspline.average(pts, backend="cpu"))


def test_concurrent_calls_agree(rng):
    pts = near(rng, unit(np.array([1.0, 0, 1])), (8, 2000, 5), 0.5)
    want = [sphspline.average(p) for p in pts]
    got = [None] * 8

    def work(i):
        got[i] = sphspline.average(pts[i])

    threads = [threading.Thread(target=work, args=(i,)) for i in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for g, w in zip(got, want):
        np.testing.assert_array_equal(g, w)
