"""Every exception class, with the library's located message: bad input is a
ValueError subclass, failed computations a RuntimeError subclass; nothing
crashes and no result holds a NaN."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import near, unit

import sphspline
from sphspline import (
    ComputeError,
    DomainError,
    GpuError,
    IllPosedError,
    InvalidInputError,
    NoAdapterError,
    NoConvergenceError,
    SphsplineError,
)


def test_hierarchy():
    for cls in (InvalidInputError, IllPosedError, DomainError):
        assert issubclass(cls, ValueError) and issubclass(cls, SphsplineError)
    for cls in (ComputeError, NoConvergenceError, GpuError, NoAdapterError):
        assert issubclass(cls, RuntimeError) and issubclass(cls, SphsplineError)
    assert issubclass(IllPosedError, InvalidInputError)
    assert issubclass(NoAdapterError, GpuError)


def test_ill_posed_names_the_average(rng):
    pts = near(rng, unit(np.array([1.0, 1, 1])), (4, 3), 0.3)
    pts[2] = [[1, 0, 0], [-1, 0, 0], [0, 1, 0]]  # hull through the origin
    with pytest.raises(IllPosedError, match=r"^average 2: points do not lie in an open hemisphere") as e:
        sphspline.average(pts)
    assert e.value.index == 2
    with pytest.raises(IllPosedError) as e:
        sphspline.average(pts[2])
    assert e.value.index is None and not str(e.value).startswith("average")
    # Zero weight on the offending point: well posed again.
    w = np.ones((4, 3))
    w[2, 1] = 0
    assert np.isfinite(sphspline.average(pts, w)).all()


def test_bad_numbers_and_shapes(rng):
    pts = near(rng, unit(np.array([1.0, 1, 1])), (3, 4), 0.3)
    bad = pts.copy()
    bad[1, 2, 0] = np.nan
    with pytest.raises(InvalidInputError, match=r"average 1: point 2: not a finite number") as e:
        sphspline.average(bad)
    assert e.value.index == 1
    bad = pts.copy()
    bad[0, 3] = 0
    with pytest.raises(InvalidInputError, match="point 3: zero-length"):
        sphspline.average(bad)
    w = np.ones((3, 4))
    w[2, 1] = -1
    with pytest.raises(InvalidInputError, match="weight 1: negative"):
        sphspline.average(pts, w)
    with pytest.raises(InvalidInputError, match="weights: shape"):
        sphspline.average(pts, np.ones((3, 5)))
    with pytest.raises(InvalidInputError, match="points: expected shape"):
        sphspline.average(np.ones(3))
    with pytest.raises(InvalidInputError, match="cannot be read"):
        sphspline.average([["a", "b", "c"]])
    with pytest.raises(InvalidInputError, match="backend"):
        sphspline.average(pts, backend="tpu")
    with pytest.raises(InvalidInputError, match="algorithm"):
        sphspline.average(pts, algorithm="a3")
    with pytest.raises(InvalidInputError, match="tol"):
        sphspline.average(pts, tol=-1.0)
    with pytest.raises(InvalidInputError, match="max_iter"):
        sphspline.average(pts, max_iter=0)


def test_no_convergence(rng):
    pts = near(rng, unit(np.array([1.0, 2, 3])), (8,), 1.2)
    with pytest.raises(NoConvergenceError, match="no convergence after 1 iterations"):
        sphspline.average(pts, algorithm="a1", max_iter=1)


def test_curve_errors(rng):
    with pytest.raises(IllPosedError, match="span"):
        sphspline.SphereBSpline([[1, 0, 0], [-1, 0, 0], [0, 1, 0]], degree=1)
    c = sphspline.SphereBSpline(near(rng, unit(np.ones(3)), (5,), 0.3))
    with pytest.raises(DomainError, match="outside the curve's domain"):
        c([0.5, 1.5])
    with pytest.raises(InvalidInputError, match="knot"):
        sphspline.SphereBSpline(near(rng, unit(np.ones(3)), (5,), 0.3), 3, [0, 1, 2])
    with pytest.raises(InvalidInputError, match="coincide"):
        sphspline.interpolate([[1, 0, 0], [1, 0, 0], [0, 1, 0]])
    with pytest.raises(InvalidInputError, match="parameter 2"):
        sphspline.interpolate([[1, 0, 0], [0, 1, 0], [0, 0, 1]], params=[0, 1, 1])
    with pytest.raises(InvalidInputError, match="parametrization"):
        sphspline.interpolate([[1, 0, 0], [0, 1, 0]], params="arc")
    cp = near(rng, unit(np.ones(3)), (3, 4), 0.3)
    cp[1, 2] = np.inf
    with pytest.raises(InvalidInputError, match=r"^curve 1: point 2: not a finite number") as e:
        sphspline.evaluate(cp, 5, backend="cpu")
    assert e.value.index == 1
    with pytest.raises(DomainError, match="curve 0: sample 1"):
        sphspline.evaluate(cp[:1], [0.5, 2.0], backend="cpu")


def _run(code: str, **env: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", code],
        env={**os.environ, **env},
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_gpu_without_adapter_is_a_runtime_error():
    # No Vulkan driver at all: backend="gpu" raises NoAdapterError (a
    # RuntimeError), "auto" falls back to the CPU, nothing crashes.
    code = """
import numpy as np, sphspline
pts = np.array([[[1.0, 0, 0], [0, 1, 0]]] * 70000)
try:
    sphspline.average(pts[:1], backend="gpu")
except sphspline.NoAdapterError as e:
    assert isinstance(e, RuntimeError)
    print("raised:", e)
a, info = sphspline.average(pts, backend="auto", return_info=True)
print("auto:", info.backend, np.isfinite(a).all())
"""
    r = _run(code, VK_ICD_FILENAMES="/nonexistent", VK_DRIVER_FILES="/nonexistent")
    assert r.returncode == 0, r.stderr
    assert "raised: no GPU adapter available" in r.stdout
    assert "auto: cpu True" in r.stdout


def test_degenerate_shapes_raise_or_return_empty():
    # Empty batches give empty results; points without coordinates, sets
    # without points and one-point interpolations are located errors; none
    # of it panics.
    assert sphspline.average(np.zeros((0, 3, 3))).shape == (0, 3)
    assert sphspline.evaluate(np.zeros((0, 4, 3)), 5).shape == (0, 5, 3)
    assert sphspline.evaluate(np.eye(3)[None], 0, degree=2).shape == (1, 0, 3)
    for call in (
        lambda: sphspline.average(np.zeros((2, 3, 0))),
        lambda: sphspline.evaluate(np.zeros((2, 3, 0)), 4),
        lambda: sphspline.interpolate(np.zeros((2, 3, 0))),
        lambda: sphspline.SphereBSpline(np.zeros((3, 0))),
    ):
        with pytest.raises(InvalidInputError, match="0 coordinates"):
            call()
    with pytest.raises(InvalidInputError, match="no points"):
        sphspline.average(np.zeros((2, 0, 3)))
    with pytest.raises(InvalidInputError, match="at least 2 points"):
        sphspline.interpolate(np.eye(3)[:1])
    with pytest.raises(InvalidInputError, match="max_iter"):
        sphspline.average(np.eye(3), max_iter=2**70)
    with pytest.raises(InvalidInputError, match="degree 7 needs at least 8"):
        sphspline.evaluate(np.eye(3)[None], 5, degree=7)


def test_nu_out_of_range_is_a_value_error_naming_nu():
    c = sphspline.SphereBSpline(np.eye(3)[[0, 1, 2]], degree=2)
    for nu in (-1, 3, 10**30, 2.5, "x"):
        # Not pyo3's OverflowError (negative or huge) nor a TypeError.
        with pytest.raises(InvalidInputError, match="nu must be 0, 1 or 2") as e:
            c(0.5, nu=nu)
        assert isinstance(e.value, ValueError)


def test_tol_and_complex_input_are_refused_naming_them():
    """Issue 24 item 8: ``tol="x"`` was numpy's plain ValueError, and
    complex points lost their imaginary parts silently."""
    for tol in ("x", None, 1j, True):
        with pytest.raises(InvalidInputError, match="tol: expected a real number"):
            sphspline.average(np.eye(3), tol=tol)
        with pytest.raises(InvalidInputError, match="tol: expected a real number"):
            sphspline.evaluate(np.eye(3)[None], 5, degree=2, tol=tol)
    z = np.eye(3) + 1j * np.eye(3)[::-1]
    for call in (
        lambda: sphspline.average(z),
        lambda: sphspline.average(np.eye(3), weights=np.ones(3) + 0j),
        lambda: sphspline.interpolate(z),
        lambda: sphspline.evaluate(z[None], 5, degree=2),
    ):
        with pytest.raises(InvalidInputError, match="complex numbers are not accepted"):
            call()
    # Real input stays as it was: an int tol, a float32 array.
    assert sphspline.average(np.eye(3, dtype=np.float32), tol=1).shape == (3,)


def test_the_infeasibility_advice_does_not_name_a_python_fit():
    """Issue 24 item 8: the advice pointed Python users to `sphspline fit`
    as if the package had it."""
    # Ten points 100 degrees apart around a circle: no classic cubic.
    a = np.radians(100.0) * np.arange(10)
    pts = np.stack([np.cos(a), np.sin(a), np.full(10, 0.1)], 1)
    pts /= np.linalg.norm(pts, axis=1)[:, None]
    with pytest.raises(InvalidInputError, match="no interpolating curve") as e:
        sphspline.interpolate(pts, np.arange(10.0), refine="never")
    msg = str(e.value)
    assert "the command `sphspline fit`; this Python package does not fit curves" in msg, msg


def test_size_limit_error_is_both_a_value_error_and_a_memory_error():
    assert issubclass(sphspline.SizeLimitError, InvalidInputError)
    assert issubclass(sphspline.SizeLimitError, MemoryError)
    assert sphspline.MAX_SAMPLES == 2**32 - 2


def test_counts_beyond_the_library_limit_are_refused_naming_it():
    """Issue 24 item 1: counts past the library's limit are a SizeLimitError
    naming the limit, never pyo3's OverflowError; negative ones an
    InvalidInputError."""
    c = sphspline.SphereBSpline(np.eye(3), degree=2)
    limit = str(sphspline.MAX_SAMPLES)
    for count in (sphspline.MAX_SAMPLES + 1, 10**12, 2**64, 10**30, np.uint64(2**63)):
        with pytest.raises(sphspline.SizeLimitError, match=f"more than the limit of {limit} samples"):
            c.sample(count)
        with pytest.raises(sphspline.SizeLimitError, match=f"more than the limit of {limit} samples"):
            sphspline.evaluate(np.eye(3)[None], count, degree=2)
        with pytest.raises(sphspline.SizeLimitError, match=f"more than the limit of {limit} samples"):
            sphspline.evaluate(c, count)
    # m curves of k samples: m * k counts.
    with pytest.raises(sphspline.SizeLimitError, match=limit):
        sphspline.evaluate(np.stack([np.eye(3)] * 3), 2**31, degree=2)
    for count in (-1, 2.0, "5", True):
        with pytest.raises(InvalidInputError, match="count") as e:
            c.sample(count)
        assert not isinstance(e.value, MemoryError)
    # At the limit's scale nothing is refused that fits: small counts work.
    t, p = c.sample(5)
    assert t.shape == (5,) and p.shape == (5, 3)


# Each call under a 3 GiB address-space limit asks for more than fits (but
# fewer samples than MAX_SAMPLES): a SizeLimitError, where the interpreter
# used to end with "memory allocation of ... bytes failed" (an abort).
_UNDER_A_MEMORY_LIMIT = """
import resource, sys
import numpy as np, sphspline
resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))
c = sphspline.interpolate(np.array([[1.0, 0, 0], [0.6, 0.8, 0], [0, 0.6, 0.8], [0, 0, 1]]))
r = sphspline.RotationSpline([0.0, 1.0, 2.0], np.array([[0, 0, 0, 1.0], [0, 0, 0.6, 0.8], [0, 0.6, 0, 0.8]]))
t = np.full(2 * 10**8, 0.5)  # 1.6 GB: fits; its samples do not
calls = {
    "sample": lambda: c.sample(10**9),
    "evaluate": lambda: sphspline.evaluate(c, 10**9),
    "evaluate arrays": lambda: sphspline.evaluate(np.stack([np.eye(3)] * 2), 10**9, degree=2, backend="cpu"),
    "call": lambda: c(t),
    "call nu=1": lambda: c(t, nu=1),
    "rotation": lambda: r(t),
    "rotation rates": lambda: r(t, 1),
}
for name, call in calls.items():
    try:
        call()
        print(name, "returned")
    except sphspline.SizeLimitError as e:
        assert isinstance(e, MemoryError) and isinstance(e, ValueError)
        print(name, "refused:", e)
"""


def test_calls_larger_than_memory_are_a_size_limit_error_not_an_abort():
    r = _run(_UNDER_A_MEMORY_LIMIT, SPHSPLINE_BACKEND="cpu", RAYON_NUM_THREADS="2")
    assert r.returncode == 0, f"exit {r.returncode}: {r.stderr[-2000:]}"
    lines = r.stdout.splitlines()
    for name in ("sample", "evaluate", "evaluate arrays", "call", "call nu=1", "rotation", "rotation rates"):
        line = next((x for x in lines if x.startswith(name + " ")), None)
        assert line is not None and line.startswith(f"{name} refused:"), r.stdout
        assert "more than this process can allocate" in line, line
