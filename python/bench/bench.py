"""Speed of the Python package against the Rust engine and against scipy,
measured in one process, one run; medians of several repeats.

1. average of a (200000, 4, 4) array (sphspline.average, backend="cpu")
   against the Rust CPU engine on the same batch (the batch built once
   beforehand, then only the engine timed; also the engine with the batch
   built from the arrays each time).
2. 1000 interpolations through 12 keys (times uneven), 1000 samples each:
   sphspline.interpolate (batch) + sphspline.evaluate, on the CPU and with
   backend="auto" (the GPU when there is one), against scipy's
   RotationSpline (build and evaluate) in a loop.

The contenders run interleaved (one of each per round) so that the load of a
shared machine falls on all of them alike; the load average is recorded.

Run: python python/bench/bench.py [--quick] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time

import numpy as np
from scipy.spatial.transform import Rotation, RotationSpline

import sphspline
from sphspline import _sphspline as native


def median_time(f, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def random_paths(rng, m, n, step):
    """m random quaternion paths of n keys, steps of about `step` rad on S^3."""
    return sphspline._random_paths(rng, m, n, 4, step)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="smaller sizes, for a smoke test")
    ap.add_argument("--json", help="also write the figures here")
    a = ap.parse_args()
    rng = np.random.default_rng(2026)
    res = {
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, {platform.python_implementation()} {platform.python_version()}",
        "numpy": np.__version__,
        "sphspline": sphspline.__version__,
        "adapters": sphspline.info()["adapters"],
        "load_average_before": os.getloadavg()[0],
    }

    # 1. Averages.
    m = 20000 if a.quick else 200000
    c = rng.normal(size=(m, 1, 4))
    pts = c + 0.3 * rng.normal(size=(m, 4, 4))
    pts /= np.linalg.norm(pts, axis=2, keepdims=True)
    # Interleaved, one of each per round, so that the load of this shared
    # machine falls on both alike.
    py_t, build_t, engine_t = [], [], []
    for _ in range(7):
        py_t.append(median_time(lambda: sphspline.average(pts, backend="cpu"), 1))
        b, e = native._bench_engine_averages(pts, 1)
        build_t.append(b)
        engine_t.append(e)
    py_avg = statistics.median(py_t)
    build = statistics.median(build_t)
    engine = statistics.median(engine_t)
    res["average"] = {
        "shape": list(pts.shape),
        "python_s": py_avg,
        "rust_engine_s": engine,
        "rust_batch_build_s": build,
        "ratio_vs_engine": py_avg / engine,
        "ratio_vs_build_plus_engine": py_avg / (build + engine),
    }

    # 2. Orientation paths.
    m2 = 100 if a.quick else 1000
    keys = random_paths(rng, m2, 12, 0.4)
    times = np.cumsum(rng.uniform(0.5, 1.5, size=(m2, 12)), axis=1)
    t_eval = [np.linspace(times[i, 0], times[i, -1], 1000) for i in range(m2)]
    rots = [Rotation.from_quat(keys[i]) for i in range(m2)]

    def scipy_run():
        for i in range(m2):
            RotationSpline(times[i], rots[i])(t_eval[i])

    def ours(backend):
        def run():
            curves = sphspline.interpolate(keys, params=times)
            return sphspline.evaluate(curves, 1000, backend=backend)

        return run

    sc, cpu, auto = [], [], []
    for _ in range(3):
        sc.append(median_time(scipy_run, 1))
        cpu.append(median_time(ours("cpu"), 1))
        auto.append(median_time(ours("auto"), 1))
    t_scipy, t_cpu, t_auto = (statistics.median(x) for x in (sc, cpu, auto))
    # The same numbers? (keys reproduced by both, curves close to each other)
    ours_q = ours("cpu")()
    i = 0
    theirs = RotationSpline(times[i], rots[i])(t_eval[i])
    diff = (Rotation.from_quat(ours_q[i]).inv() * theirs).magnitude().max()
    res["rotation_paths"] = {
        "curves": m2,
        "keys": 12,
        "samples_per_curve": 1000,
        "scipy_s": t_scipy,
        "sphspline_cpu_s": t_cpu,
        "sphspline_auto_s": t_auto,
        "speedup_cpu": t_scipy / t_cpu,
        "speedup_auto": t_scipy / t_auto,
        "max_angle_vs_scipy_curve0_rad": float(diff),
    }
    res["load_average_after"] = os.getloadavg()[0]
    print(json.dumps(res, indent=2))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(res, f, indent=2)


if __name__ == "__main__":
    sys.exit(main())
