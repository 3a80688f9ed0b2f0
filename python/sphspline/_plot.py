"""matplotlib pictures of curves and orientation paths (an optional
dependency), the same pictures as ``sphspline ... --plot P.svg``: the sphere
in orthographic view, far side dotted, seen through the slightly opaque
sphere; an orientation path as the tips of its body axes (x, y, z in red,
green, blue) and its angular velocity (and acceleration) against time.

Only drawing happens here: the view, the projection, the cutting at the limb
and the orientation path's axes and rates are the library's
(``src/picture.rs``, through ``sphspline._sphspline``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import _sphspline as _native
from ._errors import InvalidInputError

PALETTE = ["#1f5fa8", "#c0392b", "#2a8f4a", "#7d3c98", "#d35400", "#6b4f2a", "#c2185b", "#138d90"]
AXIS_COLOURS = ["#d62728", "#2ca02c", "#1f6fd0"]
SPEED_COLOUR = "#222222"


def _pyplot() -> Any:
    try:
        import matplotlib.pyplot as plt
    except ImportError as e:
        raise ImportError(
            "sphspline's plot() needs matplotlib, an optional dependency that is not installed: "
            "pip install matplotlib (sphspline.view() writes an HTML viewer without it)"
        ) from e
    return plt


def _sphere(ax: Any, lines: list[dict[str, Any]]) -> Any:
    """Draws ``lines`` (each: ``points (n, 3)``, ``colour``, optional
    ``controls`` and ``keys`` (k, 3), ``label``) on the sphere in ``ax``."""
    plt = _pyplot()
    everything = [l["points"] for l in lines] + [l.get("controls", np.empty((0, 3))) for l in lines]
    everything += [l.get("keys", np.empty((0, 3))) for l in lines]
    right, up, direction = _native._auto_view(np.concatenate(everything))
    grid = _native._graticule()

    def project(p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        p = np.asarray(p, dtype=np.float64).reshape(-1, 3)
        p = p / np.linalg.norm(p, axis=1, keepdims=True)
        return p @ right, p @ up, p @ direction

    def runs(points: np.ndarray, near: bool, **style: Any) -> None:
        for r in _native._limb_runs(points, direction, up, near):
            ax.plot(r[:, 0], r[:, 1], **style)

    for near in (False, True):
        dotted: dict[str, Any] = {} if near else {"linestyle": (0, (1, 2)), "alpha": 0.8}
        for g in grid:
            runs(g, near, color="#b8bcc6", linewidth=0.5, **dotted)
        if near:
            ax.add_patch(plt.Circle((0, 0), 1.0, facecolor="#f4f6fa", alpha=0.55, edgecolor="#30343c", linewidth=1.2))
        for l in lines:
            runs(l["points"], near, color=l["colour"], linewidth=2 if near else 1.4, label=l.get("label") if near else None, **dotted)
            for kind in ("controls", "keys"):
                pts = l.get(kind)
                if pts is None or len(pts) == 0:
                    continue
                x, y, d = project(pts)
                m = (d >= 0) == near
                if kind == "controls":
                    ax.scatter(x[m], y[m], s=30, facecolors="white", edgecolors=l["colour"], alpha=1 if near else 0.4, zorder=3)
                else:
                    ax.scatter(x[m], y[m], s=24, c=l["colour"], edgecolors="black", linewidths=0.6, alpha=1 if near else 0.45, zorder=4)
    ax.set_xlim(-1.08, 1.08)
    ax.set_ylim(-1.08, 1.08)
    ax.set_aspect("equal")
    ax.axis("off")
    return ax


def _orientation_lines(curve: Any, samples: int) -> tuple[list[dict[str, Any]], np.ndarray, np.ndarray]:
    t, _ = curve.sample(samples)
    tr = _native._orientation_trace(curve, t, True, False)
    params = curve.params
    keys = curve(params) if params is not None else np.empty((0, 4))
    key_axes = (
        _native._orientation_trace(curve, params, True, False)["axes"] if params is not None else np.empty((3, 0, 3))
    )
    lines = [
        {"points": tr["axes"][a], "colour": AXIS_COLOURS[a], "keys": key_axes[a], "label": f"body {'xyz'[a]}"}
        for a in range(3)
    ]
    return lines, keys, params if params is not None else np.empty(0)


def plot_spline(curve: Any, ax: Any = None, samples: int = 400) -> Any:
    """``SphereBSpline.plot``: see its docstring."""
    if curve.dim not in (3, 4):
        raise InvalidInputError(
            f"plot: only curves on S^2 and orientation paths on S^3 are drawn; this curve is on S^{curve.dim - 1}"
        )
    plt = _pyplot()
    if ax is None:
        _, ax = plt.subplots(figsize=(5, 5))
    if curve.dim == 3:
        _, pts = curve.sample(samples)
        params = curve.params
        line = {"points": pts, "colour": PALETTE[0], "controls": curve.control_points}
        if params is not None:
            line["keys"] = curve(params)
        return _sphere(ax, [line])
    lines, _, _ = _orientation_lines(curve, samples)
    _sphere(ax, lines)
    ax.legend(loc="lower left", fontsize=8, frameon=False)
    return ax


def plot_rotation(spline: Any, fig: Any = None, samples: int = 400, frame: str = "body", acceleration: bool = False) -> Any:
    """``RotationSpline.plot``: see its docstring."""
    if frame not in ("body", "world"):
        raise InvalidInputError(f'frame: expected "body" or "world", got {frame!r}')
    plt = _pyplot()
    if fig is None:
        fig = plt.figure(figsize=(12, 5))
    curve = spline.curve
    rows = 2 if acceleration else 1
    grid = fig.add_gridspec(rows, 2, width_ratios=[1, 1.35])
    ax = fig.add_subplot(grid[:, 0])
    lines, _, key_times = _orientation_lines(curve, samples)
    _sphere(ax, lines)
    ax.set_title("body axes (tips of x, y, z in the world)", fontsize=10)
    ax.legend(loc="lower left", fontsize=8, frameon=False)
    t, _ = curve.sample(samples)
    tr = _native._orientation_trace(curve, t, frame == "body", acceleration)
    charts = [("angular velocity", "\\omega", tr["velocity"], tr["speed"], "rad per unit of t")]
    if acceleration:
        a = tr["acceleration"]
        charts.append(("angular acceleration", "\\alpha", a, np.linalg.norm(a, axis=1), "rad per unit of t$^2$"))
    for k, (name, sym, v, mag, unit) in enumerate(charts):
        c = fig.add_subplot(grid[k, 1])
        c.plot(t, mag, color=SPEED_COLOUR, linewidth=1.5, label=f"$|{sym}|$")
        for a in range(3):
            c.plot(t, v[:, a], color=AXIS_COLOURS[a], linewidth=1.5, label=f"${sym}_{'xyz'[a]}$")
        for kt in key_times:
            c.axvline(kt, color="#7a7f8a", linewidth=0.8, linestyle=(0, (3, 3)))
        c.axhline(0, color="#999999", linewidth=0.8)
        c.set_title(f"{name} ({frame} frame), {unit}", fontsize=10, loc="left")
        c.set_xlabel("t")
        c.legend(loc="upper right", fontsize=8, ncols=4, frameon=False)
    fig.tight_layout()
    return fig
