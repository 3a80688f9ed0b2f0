"""Type stubs of sphspline: spherical weighted averages and spline curves on
the sphere, numpy arrays in and out."""

from typing import Any, Literal, NamedTuple, Sequence, overload

import numpy as np
import numpy.typing as npt

from ._errors import (
    ComputeError as ComputeError,
    DomainError as DomainError,
    GpuError as GpuError,
    IllPosedError as IllPosedError,
    InvalidInputError as InvalidInputError,
    NoAdapterError as NoAdapterError,
    NoConvergenceError as NoConvergenceError,
    SphsplineError as SphsplineError,
)

__version__: str
DEFAULT_TOLERANCE: float
DEFAULT_MAX_ITERATIONS: int
AUTO_GPU_MIN_WORK: int

ArrayLike = npt.ArrayLike
Array = npt.NDArray[np.float64]
Backend = Literal["cpu", "gpu", "auto"]
Algorithm = Literal["a1", "a2"]
Precision = Literal["f32", "f64"]

class AverageInfo(NamedTuple):
    iterations: Any
    residual: Any
    backend: str

@overload
def average(
    points: ArrayLike,
    weights: ArrayLike | None = None,
    *,
    algorithm: Algorithm = "a2",
    tol: float = ...,
    max_iter: int = ...,
    backend: Backend = "cpu",
    precision: Precision = "f32",
    return_info: Literal[False] = False,
) -> Array: ...
@overload
def average(
    points: ArrayLike,
    weights: ArrayLike | None = None,
    *,
    algorithm: Algorithm = "a2",
    tol: float = ...,
    max_iter: int = ...,
    backend: Backend = "cpu",
    precision: Precision = "f32",
    return_info: Literal[True],
) -> tuple[Array, AverageInfo]: ...

class SphereBSpline:
    """A B-spline curve on the sphere (see the runtime docstring)."""

    def __init__(self, control_points: ArrayLike, degree: int = 3, knots: ArrayLike | None = None, *, extrapolate: bool = False) -> None: ...
    @property
    def extrapolate(self) -> bool: ...
    def with_extrapolation(self, extrapolate: bool) -> SphereBSpline: ...
    def __call__(self, t: ArrayLike, nu: Literal[0, 1, 2] = 0) -> Array: ...
    def sample(self, count: int) -> tuple[Array, Array]: ...
    def plot(self, ax: Any = None, samples: int = 400) -> Any: ...
    @property
    def control_points(self) -> Array: ...
    @property
    def knots(self) -> Array: ...
    @property
    def degree(self) -> int: ...
    @property
    def dim(self) -> int: ...
    @property
    def domain(self) -> tuple[float, float]: ...
    @property
    def params(self) -> Array | None: ...
    @property
    def residual(self) -> float | None: ...
    @property
    def iterations(self) -> int | None: ...
    def __len__(self) -> int: ...

Params = None | Literal["uniform", "chordal", "centripetal"] | ArrayLike

def interpolate(points: ArrayLike, params: Params = None, degree: int = 3) -> SphereBSpline | list[SphereBSpline]:
    """One curve for points of shape (n, d+1), a list for (m, n, d+1)."""
def evaluate(
    control_points: ArrayLike | SphereBSpline | Sequence[SphereBSpline],
    samples: int | ArrayLike,
    *,
    degree: int = 3,
    knots: ArrayLike | None = None,
    backend: Backend = "auto",
    algorithm: Algorithm = "a2",
    tol: float = ...,
    max_iter: int = ...,
    precision: Precision = "f32",
) -> Array: ...

class RotationSpline:
    """An orientation spline through key rotations (see the runtime docstring)."""

    def __init__(self, times: ArrayLike, rotations: Any, *, scalar_first: bool = False, refine: str = "auto", extrapolate: bool = True) -> None: ...
    def __call__(self, times: ArrayLike, order: Literal[0, 1, 2] = 0, *, frame: Literal["body", "world"] = "body") -> Any: ...
    @property
    def times(self) -> Array: ...
    @property
    def domain(self) -> tuple[float, float]: ...
    @property
    def curve(self) -> SphereBSpline: ...
    def plot(self, fig: Any = None, samples: int = 400, *, frame: Literal["body", "world"] = "body", acceleration: bool = False) -> Any: ...

def view(curves: SphereBSpline | RotationSpline | Sequence[SphereBSpline | RotationSpline], path: Any, *, title: str = "sphspline", samples: int = 2000) -> str: ...
def info() -> dict[str, Any]: ...
def validate(
    curves: int = 200, samples: int = 256, max_error: float = 1e-6, *, precision: Precision = "f32"
) -> dict[str, Any]: ...
