"""Spherical weighted averages and spline curves on the sphere.

After S. R. Buss and J. P. Fillmore, *Spherical averages and applications to
spherical splines and interpolation* (ACM TOG 20(2), 2001). numpy arrays in
and out; points are rows of ``d + 1`` coordinates (points on ``S^d``),
normalised on input; quaternions are ``[x, y, z, w]`` as in scipy.

Everything numerical runs in the Rust library ``sphspline``: averages in
``f64`` to a few units of rounding (CPU), or large batches on the GPU
(``f32``, about ``1e-7`` rad) when one is asked for and present. Heavy calls
release the GIL. Bad input raises a ``ValueError`` subclass naming the item
and the reason, a failed computation a ``RuntimeError`` subclass; a request
too large to compute (more samples than ``MAX_SAMPLES``, or results beyond
the memory the process may allocate) a ``SizeLimitError``, which is also a
``MemoryError``, before anything is allocated. No result ever holds a NaN.

>>> import numpy as np, sphspline
>>> sphspline.average([[1, 0, 0], [0, 1, 0]]).round(6).tolist()
[0.707107, 0.707107, 0.0]
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from . import _sphspline as _native
from ._errors import (
    ComputeError,
    DomainError,
    GpuError,
    IllPosedError,
    InvalidInputError,
    NoAdapterError,
    NoConvergenceError,
    SizeLimitError,
    SphsplineError,
)
from ._sphspline import (
    AUTO_GPU_MIN_WORK,
    DEFAULT_MAX_ITERATIONS,
    DEFAULT_TOLERANCE,
    MAX_SAMPLES,
    SphereBSpline,
    __version__,
    _spline_from_state,
)

__all__ = [
    "average",
    "AverageInfo",
    "SphereBSpline",
    "interpolate",
    "evaluate",
    "RotationSpline",
    "view",
    "info",
    "validate",
    "SphsplineError",
    "InvalidInputError",
    "SizeLimitError",
    "IllPosedError",
    "DomainError",
    "ComputeError",
    "NoConvergenceError",
    "GpuError",
    "NoAdapterError",
    "DEFAULT_TOLERANCE",
    "DEFAULT_MAX_ITERATIONS",
    "AUTO_GPU_MIN_WORK",
    "MAX_SAMPLES",
    "__version__",
]


class AverageInfo(NamedTuple):
    """What :func:`average` reports with ``return_info=True``.

    ``iterations`` and ``residual`` (``|sum_i w_i log_q(p_i)|`` at the
    average, radians, computed in ``f64``) have the batch's leading shape (or
    are a plain int and float for one average); ``backend`` is ``"cpu"`` or
    ``"gpu"``, the engine that ran.
    """

    iterations: Any
    residual: Any
    backend: str


def _floats(x: Any, what: str) -> np.ndarray:
    """``x`` as a float64 array: the array itself when it is one. Complex
    numbers are refused (numpy would drop their imaginary parts)."""
    if np.iscomplexobj(x):
        raise InvalidInputError(f"{what}: complex numbers are not accepted (pass real coordinates)")
    try:
        return np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise InvalidInputError(f"{what}: cannot be read as an array of float64 numbers ({e})") from None


def _real(x: Any, what: str) -> float:
    """``x`` as a float, refusing what is not a real number (a string,
    ``True``, a complex number) with a message naming it."""
    if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)):
        raise InvalidInputError(f"{what}: expected a real number, got {x!r}")
    return float(x)


def _count(x: Any, what: str, least: int = 0, below: int | None = 2**63) -> int:
    """``x`` as an integer of at least ``least`` (and below ``below``;
    ``None`` for counts of samples, which the library checks against its
    own limit, ``MAX_SAMPLES``, raising :class:`SizeLimitError`)."""
    if isinstance(x, bool) or not isinstance(x, (int, np.integer)) or x < least or (below is not None and x >= below):
        bound = "" if below is None else " (below 2**63)"
        raise InvalidInputError(f"{what}: expected an integer >= {least}{bound}, got {x!r}")
    return int(x)


def average(
    points: Any,
    weights: Any = None,
    *,
    algorithm: str = "a2",
    tol: float = DEFAULT_TOLERANCE,
    max_iter: int = DEFAULT_MAX_ITERATIONS,
    backend: str = "cpu",
    precision: str = "f32",
    return_info: bool = False,
) -> Any:
    """The spherical weighted average: the point ``q`` minimising
    ``sum_i w_i theta(q, p_i)^2`` (``theta`` the angle).

    ``points`` of shape ``(n, d+1)`` gives shape ``(d+1,)``; ``(..., n, d+1)``
    gives ``(..., d+1)``, one average per leading index (a batch, computed in
    one call, in parallel). ``weights`` (shape ``points.shape[:-1]``,
    non-negative, normalised to sum 1 per average) default to equal weights.

    ``algorithm``: ``"a2"`` (Newton, default) or ``"a1"`` (fixed point);
    ``tol``: residual tolerance in radians; ``max_iter``: the iteration cap;
    ``backend``: ``"cpu"`` (``f64``, default), ``"gpu"`` (``f32``; points on
    ``S^2`` and ``S^3``) or ``"auto"`` (the GPU for batches of at least
    ``AUTO_GPU_MIN_WORK`` averages when there is one). ``precision``: the
    GPU's arithmetic, ``"f32"`` (default, about ``1e-7`` rad) or ``"f64"``
    (``f32`` iterations polished by ``f64`` Newton steps on the GPU, to
    within ``1e-15`` rad of the CPU; needs an adapter with ``SHADER_F64``,
    else ``"gpu"`` raises ``GpuError``-family errors and ``"auto"`` uses the
    CPU); the CPU always computes in ``f64``. ``return_info=True`` returns
    ``(average, AverageInfo)``.

    Raises ``IllPosedError`` when the points of non-zero weight lie in no
    open hemisphere (the average is undefined; the message names the
    average), ``InvalidInputError`` for other bad input,
    ``NoConvergenceError`` when ``max_iter`` is reached.

    >>> import sphspline
    >>> sphspline.average([[1, 0, 0], [0, 1, 0], [0, 0, 1]], [1, 2, 3]).round(4).tolist()
    [0.3119, 0.5577, 0.7692]
    """
    pts = _floats(points, "points")
    if pts.ndim < 2:
        raise InvalidInputError(f"points: expected shape (n, d+1) or (..., n, d+1), got {pts.shape}")
    lead, (n, dim) = pts.shape[:-2], pts.shape[-2:]
    m = math.prod(lead)
    w3 = None
    if weights is not None:
        w = _floats(weights, "weights")
        if w.shape != pts.shape[:-1]:
            raise InvalidInputError(f"weights: shape {w.shape} does not match the points' {pts.shape[:-1]}")
        w3 = w.reshape(m, n)
    max_iter = _count(max_iter, "max_iter", 1)
    avg, its, res, used = _native._average(
        pts.reshape(m, n, dim), w3, str(algorithm), _real(tol, "tol"), max_iter, str(backend), bool(return_info), bool(lead), str(precision)
    )
    avg = avg.reshape(lead + (dim,))
    if not return_info:
        return avg
    if lead:
        return avg, AverageInfo(its.reshape(lead), res.reshape(lead), used)
    return avg, AverageInfo(int(its[0]), float(res[0]), used)


def interpolate(points: Any, params: Any = None, degree: int = 3, refine: str = "auto") -> Any:
    """The B-spline curve on the sphere through ``points``.

    ``points`` of shape ``(n, d+1)`` gives one :class:`SphereBSpline`;
    ``(m, n, d+1)`` gives a list of ``m`` curves, solved in parallel.
    ``params``: ``None`` or ``"chordal"`` (cumulative angle, default),
    ``"uniform"``, ``"centripetal"``, or keyframe times (strictly
    increasing; shape ``(n,)``, or ``(m, n)`` for a batch), which become the
    curve's parameters: ``curve(params[i]) == points[i]`` to about
    ``1e-14`` rad. ``degree`` is lowered to ``n - 1`` for fewer points.
    The curve's ``params``, ``iterations``, ``residual`` (largest miss,
    radians) and ``construction`` say how it was found.

    ``refine``: ``"auto"`` (default) gives the classic interpolant (one
    control point per point) when it exists, else a refined one: points of
    an auxiliary smooth curve are inserted between far-apart neighbours
    (until they are at most 0.5 rad apart) and all are interpolated, so the
    curve has more control points than points (``construction ==
    "refined"``); ``"never"`` raises instead, ``"always"`` always refines.

    Consecutive equal points with chordal or centripetal parameters raise
    ``InvalidInputError`` (with times or ``"uniform"`` they are a hold), as
    do antipodal neighbours; a failure names the curve (``index``) and, for
    the solver, the point (``key``).

    >>> import numpy as np, sphspline
    >>> c = sphspline.interpolate([[1, 0, 0], [0.6, 0.8, 0], [0, 0.8, 0.6]], params=[0.0, 1.0, 3.0])
    >>> bool(np.allclose(c(1.0), [0.6, 0.8, 0.0], rtol=0, atol=1e-14)), c.domain
    (True, (0.0, 3.0))
    """
    pts = _floats(points, "points")
    if pts.ndim not in (2, 3):
        raise InvalidInputError(f"points: expected shape (n, d+1) or (m, n, d+1), got {pts.shape}")
    single = pts.ndim == 2
    p3 = pts[None] if single else pts
    m, n, _ = p3.shape
    degree = _count(degree, "degree", 1)
    times = None
    rule = ""
    if isinstance(params, str):
        rule = params
    elif params is not None:
        t = _floats(params, "params")
        if t.shape == (n,):
            t = np.broadcast_to(t, (m, n))
        elif t.shape != (m, n):
            raise InvalidInputError(f"params: expected shape ({n},) or ({m}, {n}), got {t.shape}")
        times = t
    curves = _native._interpolate(p3, times, rule, degree, not single, refine)
    return curves[0] if single else curves


def evaluate(
    control_points: Any,
    samples: Any,
    *,
    degree: int = 3,
    knots: Any = None,
    backend: str = "auto",
    algorithm: str = "a2",
    tol: float = DEFAULT_TOLERANCE,
    max_iter: int = DEFAULT_MAX_ITERATIONS,
    precision: str = "f32",
) -> np.ndarray:
    """Samples of a batch of curves, in one call (the batch engine).

    ``control_points`` of shape ``(m, n+1, d+1)`` (or ``(n+1, d+1)`` for one
    curve), all of ``degree`` with ``knots`` of shape ``(m, n+degree+2)`` or
    ``(n+degree+2,)`` for all (default clamped uniform on [0, 1]); or a
    :class:`SphereBSpline` or a list of them (any lengths, degrees and knots;
    one dimension). ``samples``: a count, evenly spaced over each domain with
    both ends included, or parameters ``t`` of shape ``(m, k)`` (or ``(k,)``
    for every curve). Returns shape ``(m, k, d+1)`` (``(k, d+1)`` for one
    curve).

    ``backend="auto"`` (default) uses the GPU (``f32``, about ``1e-7`` rad)
    for batches of at least ``AUTO_GPU_MIN_WORK`` samples when there is one,
    else the CPU (``f64``); ``"cpu"`` and ``"gpu"`` force one. The GPU holds
    curves on ``S^2`` and ``S^3``. ``precision="f64"`` has the GPU polish
    its ``f32`` answers with ``f64`` Newton steps (to within ``1e-15`` rad of
    the CPU; adapters with ``SHADER_F64`` only).

    >>> import numpy as np, sphspline
    >>> cp = np.array([[[1, 0, 0], [0, 1, 0], [0, 0, 1]]], dtype=float)
    >>> sphspline.evaluate(cp, 3, degree=2, backend="cpu")[0, 1].round(6).tolist()
    [0.445067, 0.777065, 0.445067]
    """
    count: int | None = None
    t = None
    if isinstance(samples, (int, np.integer)) and not isinstance(samples, bool):
        # Any size: the library checks it against its limit (SizeLimitError).
        count = _count(samples, "samples", below=None)
    else:
        t = _floats(samples, "samples")
    max_iter = _count(max_iter, "max_iter", 1)
    args = (str(algorithm), _real(tol, "tol"), max_iter, str(backend))

    if isinstance(control_points, SphereBSpline) or (
        isinstance(control_points, (list, tuple)) and control_points and isinstance(control_points[0], SphereBSpline)
    ):
        single = isinstance(control_points, SphereBSpline)
        curves = [control_points] if single else list(control_points)
        if not all(isinstance(c, SphereBSpline) for c in curves):
            raise InvalidInputError("control_points: a list must hold SphereBSpline objects only")
        t2 = _sample_rows(t, len(curves))
        out, _ = _native._evaluate_curves(curves, count, t2, *args, not single, str(precision))
        return out[0] if single else out

    cp = _floats(control_points, "control_points")
    if cp.ndim not in (2, 3):
        raise InvalidInputError(f"control_points: expected shape (n+1, d+1) or (m, n+1, d+1), got {cp.shape}")
    single = cp.ndim == 2
    c3 = cp[None] if single else cp
    m, n, _ = c3.shape
    degree = _count(degree, "degree", 1)
    k3 = None
    if knots is not None:
        k = _floats(knots, "knots")
        width = n + degree + 1
        if k.shape == (width,):
            k = np.broadcast_to(k, (m, width))
        elif k.shape != (m, width):
            raise InvalidInputError(
                f"knots: expected shape ({width},) or ({m}, {width}) for {n} control points of degree {degree}, got {k.shape}"
            )
        k3 = k
    out, _ = _native._evaluate_arrays(c3, degree, k3, count, _sample_rows(t, m), *args, not single, str(precision))
    return out[0] if single else out


def _sample_rows(t: np.ndarray | None, m: int) -> np.ndarray | None:
    if t is None:
        return None
    if t.ndim == 1:
        return np.broadcast_to(t, (m, t.shape[0]))
    if t.ndim != 2 or t.shape[0] != m:
        raise InvalidInputError(f"samples: expected a count, or parameters of shape (k,) or ({m}, k), got shape {t.shape}")
    return t


def _scipy_rotation() -> Any:
    try:
        from scipy.spatial.transform import Rotation
    except ImportError:
        return None
    return Rotation


class RotationSpline:
    """An orientation spline through key rotations at key times: a B-spline
    curve on ``S^3`` (unit quaternions, signs aligned between neighbours)
    through the keys, cubic, with the times as its parameters.

    ``rotations``: a scipy ``Rotation`` holding ``N >= 2`` rotations, or an
    ``(N, 4)`` array of quaternions ``[x, y, z, w]`` (scipy's order;
    ``scalar_first=True`` for ``[w, x, y, z]``); ``times`` strictly
    increasing, shape ``(N,)``. Any keys are taken (a hold: the same key
    twice; keys far apart, where the classic spline with one control point
    per key does not exist, give a refined one, see ``refine`` of
    :func:`interpolate` and ``construction``). ``extrapolate=True`` (the
    default, as scipy's ``RotationSpline``) continues the end pieces at
    times outside the keys (their weights sum to 1, some negative;
    ``DomainError`` far out, where they have no average); ``False`` refuses
    those times with ``DomainError``. Like scipy's ``RotationSpline``, the keys are
    reproduced exactly (to about ``1e-14`` rad) and a rotation at a constant
    rate about a fixed axis is reproduced at every time.

    ``spline(t)`` gives a scipy ``Rotation`` when scipy is installed (else
    quaternions, in the input's order), ``spline(t, 1)`` the angular rate in
    radians per unit time, in the body frame as scipy's ``RotationSpline``
    (``frame="world"`` for the space frame: ``R(t).apply(body_rate)``).

    >>> import numpy as np, sphspline
    >>> keys = np.array([[0, 0, np.sin(a / 2), np.cos(a / 2)] for a in (0.0, 0.5, 1.0, 1.5)])
    >>> s = sphspline.RotationSpline([0.0, 1.0, 2.0, 3.0], keys)
    >>> s([1.5], 1).round(12).tolist()
    [[0.0, 0.0, 0.5]]
    """

    def __init__(
        self, times: Any, rotations: Any, *, scalar_first: bool = False, refine: str = "auto", extrapolate: bool = True
    ) -> None:
        rot = _scipy_rotation()
        if rot is not None and isinstance(rotations, rot):
            if rotations.single:
                raise InvalidInputError("rotations: a sequence of rotations is needed, got a single one")
            quats = np.asarray(rotations.as_quat(), dtype=np.float64)
            scalar_first_in = False
        else:
            quats = _floats(rotations, "rotations")
            scalar_first_in = bool(scalar_first)
            if quats.ndim != 2 or quats.shape[1] != 4:
                raise InvalidInputError(f"rotations: expected shape (N, 4), got {quats.shape}")
            if scalar_first_in:
                quats = quats[:, [1, 2, 3, 0]]
        t = _floats(times, "times")
        if t.ndim != 1 or t.shape[0] != quats.shape[0]:
            raise InvalidInputError(f"times: expected shape ({quats.shape[0]},) to match the rotations, got {t.shape}")
        self._keys = np.ascontiguousarray(quats)
        self._scalar_first = bool(scalar_first)
        self._native = _native._RotationSpline(t, self._keys, refine, bool(extrapolate))
        self._refine = refine
        self._extrapolate = bool(extrapolate)

    @property
    def times(self) -> np.ndarray:
        """The key times."""
        return self._native.times

    @property
    def domain(self) -> tuple[float, float]:
        """The first and last key times."""
        t = self._native.times
        return float(t[0]), float(t[-1])

    @property
    def curve(self) -> SphereBSpline:
        """The underlying curve on ``S^3`` (quaternions ``[x, y, z, w]``)."""
        return self._native.curve

    @property
    def construction(self) -> str:
        """``"classic"`` (one control point per key) or ``"refined"`` (more
        control points than keys: keys far apart, see ``refine``);
        ``len(self.curve)`` is the number of control points."""
        return self._native.construction

    def __call__(self, times: Any, order: int = 0, *, frame: str = "body") -> Any:
        """Orientations (``order=0``), angular rates (``order=1``, rad per
        unit time) or angular accelerations (``order=2``, rad per unit time
        squared) at ``times`` (a number or a 1-d array; outside the domain
        with ``extrapolate``).
        ``frame="body"`` (default) is the frame scipy's ``RotationSpline``
        uses; ``"world"`` the fixed frame (body = R(t)^T world, for both
        orders)."""
        t = _floats(times, "times")
        if t.ndim > 1:
            raise InvalidInputError(f"times: expected a number or a 1-d array, got shape {t.shape}")
        single = t.ndim == 0
        t1 = np.ascontiguousarray(np.atleast_1d(t))
        if order == 0:
            q = self._native.quaternions(t1)
            rot = _scipy_rotation()
            if rot is not None:
                r = rot.from_quat(q)
                return r[0] if single else r
            if self._scalar_first:
                q = q[:, [3, 0, 1, 2]]
            return q[0] if single else q
        if order in (1, 2):
            if frame not in ("body", "world"):
                raise InvalidInputError(f'frame: expected "body" or "world", got {frame!r}')
            w = (self._native.rates if order == 1 else self._native.accelerations)(t1, frame == "body")
            return w[0] if single else w
        raise InvalidInputError(f"order must be 0, 1 or 2, got {order!r}")

    def plot(self, fig: Any = None, samples: int = 400, *, frame: str = "body", acceleration: bool = False) -> Any:
        """Draws the path with matplotlib (an optional dependency; a clear
        ``ImportError`` without it) into ``fig`` (a new figure when
        ``None``) and returns the figure: the tips of the rotated body axes
        (x, y, z in red, green, blue) on the sphere, far side dotted, key
        attitudes marked; beside it the angular speed and the angular
        velocity in ``frame`` ("body" or "world") against time, key times
        marked, and the angular acceleration when ``acceleration``. The
        picture of ``sphspline interpolate --plot P.svg`` on quaternions."""
        from ._plot import plot_rotation

        return plot_rotation(self, fig, samples, frame, acceleration)

    def __reduce__(self) -> Any:
        return (
            _rotation_spline_from_keys,
            (self.times, self._keys, self._scalar_first, self._refine, self._extrapolate),
        )

    def __repr__(self) -> str:
        lo, hi = self.domain
        return f"RotationSpline({len(self._keys)} keys, times [{lo}, {hi}])"


def view(curves: Any, path: Any, *, title: str = "sphspline", samples: int = 2000) -> str:
    """Writes the interactive viewer of ``curves`` (a ``SphereBSpline`` or
    ``RotationSpline``, or a list of them; on ``S^2`` or ``S^3``) to
    ``path``: one self-contained HTML file (no network) in which the mouse
    or a finger turns and zooms the sphere, with the curves, control points
    and interpolated keys, the parameter under the pointer and, for
    orientation paths, a time slider that shows and plays the body frame.
    Each curve is drawn at up to ``samples`` points (fewer with many
    curves, as the page says). The page is the library's
    (``sphspline interpolate --plot P.html`` writes the same). Returns the
    path written."""
    import os

    items = curves if isinstance(curves, (list, tuple)) else [curves]
    natives = []
    for i, c in enumerate(items):
        if isinstance(c, RotationSpline):
            c = c.curve
        if not isinstance(c, SphereBSpline):
            raise InvalidInputError(f"curves[{i}]: expected a SphereBSpline or RotationSpline, got {type(c).__name__}")
        natives.append(c)
    html = _native._viewer_html(natives, _count(samples, "samples", 2), str(title))
    target = os.fspath(path)
    with open(target, "w", encoding="utf-8") as f:
        f.write(html)
    return target


def _rotation_spline_from_keys(
    times: np.ndarray, keys: np.ndarray, scalar_first: bool, refine: str = "auto", extrapolate: bool = True
) -> RotationSpline:
    """Unpickles a RotationSpline: the same keys interpolated again (the
    solver is deterministic, so the curve is the same to the bit)."""
    s = RotationSpline(times, keys, refine=refine, extrapolate=extrapolate)
    s._scalar_first = scalar_first
    return s


def _random_paths(rng: np.random.Generator, m: int, n: int, dim: int, step: float) -> np.ndarray:
    """m seeded random paths of n unit vectors, steps of about `step` radians
    in a slowly turning direction (inputs for `validate` and the benchmarks)."""
    p = rng.normal(size=(m, dim))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    d = rng.normal(size=(m, dim))
    out = np.empty((m, n, dim))
    for i in range(n):
        out[:, i] = p
        d += 0.3 * rng.normal(size=(m, dim))
        d -= np.sum(d * p, axis=1, keepdims=True) * p
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        s = step * rng.uniform(0.5, 1.5, size=(m, 1))
        p, d = np.cos(s) * p + np.sin(s) * d, -np.sin(s) * p + np.cos(s) * d
    return out


def info() -> dict[str, Any]:
    """What this process would run on: version, CPU threads, GPU adapters,
    the backend ``auto`` picks for a large batch, ``SPHSPLINE_BACKEND``, and
    whether the GPU device has been created (it is created on the first
    batch that uses it, never at import).

    >>> import sphspline
    >>> sorted(sphspline.info())[:3]
    ['adapters', 'auto_gpu_min_work', 'backend_env']
    """
    return dict(_native._info())


def validate(
    curves: int = 200, samples: int = 256, max_error: float = 1e-6, *, precision: str = "f32"
) -> dict[str, Any]:
    """Evaluates a seeded batch of random cubic curves on ``S^3`` (12 control
    points each along a random path) on the GPU and
    on the CPU and compares them sample by sample. Returns the report with
    ``passed`` (max error at most ``max_error`` radians and no status
    mismatch). ``precision="f64"`` checks the GPU's ``f64`` polish (use
    ``max_error=1e-15``). Raises ``NoAdapterError`` without a GPU.

    >>> import sphspline
    >>> sphspline.validate(curves=4, samples=16)["passed"]  # doctest: +SKIP
    True
    """
    curves = _count(curves, "curves", 1)
    samples = _count(samples, "samples", 1, below=None)
    r = dict(_native._validate(_random_paths(np.random.default_rng(7), curves, 12, 4, 0.3), samples, str(precision)))
    r["passed"] = bool(r["max_error"] <= max_error and r["status_mismatches"] == 0)
    return r
