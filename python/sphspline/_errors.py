"""The exceptions of sphspline.

Bad input raises a ``ValueError`` subclass, a computation that fails raises a
``RuntimeError`` subclass; all of them derive from :class:`SphsplineError`.
A request too large to compute (more samples than the library's limit
``MAX_SAMPLES``, or results that do not fit in the memory the process may
allocate) raises :class:`SizeLimitError`, both an ``InvalidInputError`` and
a ``MemoryError``, before anything is allocated.
Each message is the library's, naming the item (``average 12``, ``curve 3,
sample 7``) and the reason; ``index`` (and ``curve``, for curves) is the
item's index in a batch call (``None`` otherwise), and ``key`` the point an
interpolation failed at (``None`` otherwise).
"""

from __future__ import annotations


class SphsplineError(Exception):
    """Base class of every sphspline exception."""

    index: int | None = None
    curve: int | None = None
    key: int | None = None


class InvalidInputError(SphsplineError, ValueError):
    """Bad input: wrong shape, non-finite number, zero vector, negative weight,
    bad knots or parameters. The message names the item and the reason."""


class SizeLimitError(InvalidInputError, MemoryError):
    """A request too large to compute, refused before anything is allocated:
    more samples than ``sphspline.MAX_SAMPLES`` (the library's limit per
    call), a count beyond any integer the library reads, or results larger
    than the memory this process can allocate (under ``ulimit -v``, say).
    The message names the argument, the figure and the limit. Being a
    ``MemoryError`` too, it is caught where running out of memory is."""


class IllPosedError(InvalidInputError):
    """The points (or the control points blended at some ``t``) do not lie in
    an open hemisphere, so their spherical average is not defined."""


class DomainError(InvalidInputError):
    """A curve parameter ``t`` lies outside the curve's domain."""


class ComputeError(SphsplineError, RuntimeError):
    """A computation on valid input failed."""


class NoConvergenceError(ComputeError):
    """An iteration reached its cap (``max_iter``) before the tolerance."""


class GpuError(ComputeError):
    """The GPU failed: device lost, out of memory, a validation error, a batch
    beyond the device's limits."""


class NoAdapterError(GpuError):
    """``backend="gpu"`` was asked for and no GPU adapter exists."""


__all__ = [
    "SphsplineError",
    "InvalidInputError",
    "SizeLimitError",
    "IllPosedError",
    "DomainError",
    "ComputeError",
    "NoConvergenceError",
    "GpuError",
    "NoAdapterError",
]
