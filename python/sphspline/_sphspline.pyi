"""Type stubs of the native module (called by sphspline/__init__.py)."""

from typing import Any

import numpy as np
import numpy.typing as npt

from . import SphereBSpline as SphereBSpline

Array = npt.NDArray[np.float64]

__version__: str
DEFAULT_TOLERANCE: float
DEFAULT_MAX_ITERATIONS: int
AUTO_GPU_MIN_WORK: int

def _average(
    points: Any, weights: Any, algorithm: str, tol: float, max_iter: int, backend: str, residuals: bool, batch: bool,
    precision: str = "f32",
) -> tuple[Array, npt.NDArray[np.int64], Array | None, str]: ...
def _interpolate(points: Any, times: Any, rule: str, degree: int, batch: bool) -> list[SphereBSpline]: ...
def _evaluate_arrays(
    control_points: Any,
    degree: int,
    knots: Any,
    samples: int | None,
    t: Any,
    algorithm: str,
    tol: float,
    max_iter: int,
    backend: str,
    batch: bool,
    precision: str = "f32",
) -> tuple[Array, str]: ...
def _evaluate_curves(
    curves: list[SphereBSpline],
    samples: int | None,
    t: Any,
    algorithm: str,
    tol: float,
    max_iter: int,
    backend: str,
    batch: bool,
    precision: str = "f32",
) -> tuple[Array, str]: ...
def _spline_from_state(control_points: Any, degree: int, knots: Any, fit: Any = None, extrapolate: bool = False) -> SphereBSpline: ...
def _info() -> dict[str, Any]: ...
def _validate(control_points: Any, samples: int, precision: str = "f32") -> dict[str, Any]: ...
def _bench_engine_averages(points: Any, repeats: int) -> tuple[float, float]: ...
def _auto_view(points: Any) -> Array: ...
def _limb_runs(points: Any, direction: Any, up: Any, near: bool) -> list[Array]: ...
def _graticule() -> list[Array]: ...
def _orientation_trace(curve: SphereBSpline, times: Any, body: bool, acceleration: bool) -> dict[str, Any]: ...
def _viewer_html(curves: list[SphereBSpline], samples: int, title: str) -> str: ...

class _RotationSpline:
    def __init__(self, times: Any, quats: Any, refine: str = "auto", extrapolate: bool = True) -> None: ...
    def quaternions(self, t: Any) -> Array: ...
    def rates(self, t: Any, body: bool) -> Array: ...
    def accelerations(self, t: Any, body: bool) -> Array: ...
    @property
    def times(self) -> Array: ...
    @property
    def curve(self) -> SphereBSpline: ...
