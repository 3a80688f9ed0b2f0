"""Pictures from Python: SphereBSpline.plot and RotationSpline.plot draw the
command's pictures with matplotlib (the expected artists, at the places an
independent computation puts them), a clear ImportError without matplotlib,
and sphspline.view writes the library's HTML viewer."""

from __future__ import annotations

import json
import re
import sys

import numpy as np
import pytest
from conftest import under_ci
from scipy.spatial.transform import Rotation

import sphspline

try:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
except ImportError:  # pragma: no cover - CI installs matplotlib
    plt = None


@pytest.fixture
def pyplot():
    if plt is None:
        if under_ci():
            pytest.fail("CI is set and matplotlib is not installed")
        pytest.skip("matplotlib is not installed")
    yield plt
    plt.close("all")


def keys():
    times = np.array([0.0, 1.0, 2.0, 3.5, 5.0])
    rot = Rotation.from_rotvec([[0.45 * i * v for v in (0.3 * i, 1.0, 0.5)] / np.linalg.norm([0.3 * i, 1.0, 0.5]) for i in range(5)])
    return times, rot


def test_sphere_plot_has_curve_controls_and_keys_on_the_disk(pyplot):
    pts = np.array([[1.0, 0.0, 0.0], [0.5, 0.85, 0.1], [-0.4, 0.9, 0.2], [-0.95, 0.2, 0.2], [-0.6, -0.8, 0.1]])
    c = sphspline.interpolate(pts)
    ax = c.plot()
    # The sphere as a circle patch of radius 1.
    circles = [p for p in ax.patches if isinstance(p, matplotlib.patches.Circle)]
    assert len(circles) == 1 and circles[0].radius == 1.0
    # The curve's colour on solid (near) and dotted (far) lines, inside the disk.
    curve_lines = [l for l in ax.lines if l.get_color() == "#1f5fa8"]
    assert any(l.get_linestyle() == "-" for l in curve_lines)
    assert any(l.get_linestyle() != "-" for l in curve_lines), "the curve reaches the far side"
    for l in curve_lines:
        x, y = l.get_data()
        assert np.all(np.hypot(x, y) <= 1 + 1e-12)
    # Markers: every control point and every key once (near or far).
    offsets = [col.get_offsets() for col in ax.collections]
    assert sum(len(o) for o in offsets) == len(c.control_points) + len(pts)
    # The keys are drawn where the documented view puts them: looking from
    # the mean direction of everything drawn, tilted 20 degrees toward +z
    # (written out here, not the library's View).
    _, samples = c.sample(400)
    unit = lambda a: a / np.linalg.norm(a, axis=-1, keepdims=True)
    d = unit(np.concatenate([unit(samples), unit(c.control_points), unit(pts)]).sum(axis=0))
    up0 = unit(np.array([0.0, 0.0, 1.0]) - d[2] * d)
    tilt = np.radians(20)
    view = unit(np.cos(tilt) * d + np.sin(tilt) * up0)
    up = unit(np.array([0.0, 0.0, 1.0]) - view[2] * view)
    right = np.cross(up, view)
    want = unit(pts) @ np.stack([right, up], axis=1)
    keyed = [o for col, o in zip(ax.collections, offsets) if np.allclose(col.get_edgecolors()[0][:3], 0)]
    drawn = np.concatenate(keyed)
    assert len(drawn) == len(pts)
    for w in want:
        assert np.min(np.linalg.norm(drawn - w, axis=1)) < 1e-9, (w, drawn)


def test_orientation_plot_axes_traces_rates_and_key_times(pyplot):
    times, rot = keys()
    s = sphspline.RotationSpline(times, rot)
    fig = s.plot(acceleration=True)
    sphere, vel, acc = fig.axes
    # Body x, y, z traced in red, green, blue.
    for colour in ("#d62728", "#2ca02c", "#1f6fd0"):
        assert any(l.get_color() == colour for l in sphere.lines)
    # Key attitudes: 5 keys x 3 axes.
    assert sum(len(c.get_offsets()) for c in sphere.collections) == 15
    # Key times as vertical lines in both charts.
    for chart in (vel, acc):
        vlines = [l for l in chart.lines if len(set(l.get_xdata())) == 1 and len(l.get_xdata()) == 2]
        assert sorted(float(l.get_xdata()[0]) for l in vlines) == times.tolist()
    assert "body frame" in vel.get_title(loc="left")
    # The velocity components are the body rates: against central finite
    # differences of scipy rotations of the spline's own orientations,
    # w_body = rotvec(R(t)^-1 R(t + h)) / h.
    series = [l for l in vel.lines if len(l.get_xdata()) > 2]
    assert [l.get_color() for l in series] == ["#222222", "#d62728", "#2ca02c", "#1f6fd0"]
    t = np.asarray(series[0].get_xdata())
    h = 1e-5
    inner = (t > 0.05) & (t < 4.95)
    ti = t[inner]
    fd = (s(ti - h).inv() * s(ti + h)).as_rotvec() / (2 * h)
    got = np.stack([np.asarray(l.get_ydata())[inner] for l in series[1:]], axis=1)
    assert np.abs(got - fd).max() < 1e-6
    speed = np.asarray(series[0].get_ydata())[inner]
    assert np.abs(speed - np.linalg.norm(fd, axis=1)).max() < 1e-6


def test_sphere_bspline_plot_draws_orientation_paths_and_refuses_higher_spheres(pyplot):
    times, rot = keys()
    c = sphspline.RotationSpline(times, rot).curve
    ax = c.plot()
    assert {l.get_color() for l in ax.lines} >= {"#d62728", "#2ca02c", "#1f6fd0"}
    high = sphspline.SphereBSpline(np.eye(5)[:3] + 0.1, degree=2)
    with pytest.raises(sphspline.InvalidInputError, match="S\\^4"):
        high.plot()


def test_missing_matplotlib_gives_a_clear_message(monkeypatch):
    # None in sys.modules makes the import fail as if matplotlib were absent.
    for name in [m for m in sys.modules if m == "matplotlib" or m.startswith("matplotlib.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    monkeypatch.setitem(sys.modules, "matplotlib.pyplot", None)
    c = sphspline.SphereBSpline([[1, 0, 0], [0, 1, 0], [0, 0, 1]], degree=2)
    with pytest.raises(ImportError, match="needs matplotlib.*pip install matplotlib"):
        c.plot()
    times, rot = keys()
    with pytest.raises(ImportError, match="needs matplotlib"):
        sphspline.RotationSpline(times, rot).plot()


def test_view_writes_the_librarys_viewer(tmp_path):
    times, rot = keys()
    s = sphspline.RotationSpline(times, rot)
    c = sphspline.interpolate([[1, 0, 0], [0.6, 0.8, 0], [0, 0.8, 0.6]])
    out = sphspline.view([c, s], tmp_path / "v.html", title="two <curves>")
    html = open(out, encoding="utf-8").read()
    assert "http://" not in html and "https://" not in html and "src=" not in html
    data = json.loads(re.search(r'<script type="application/json" id="data">(.*?)</script>', html, re.S).group(1))
    assert data["title"] == "two <curves>" and "two <curves>" not in html
    assert [x["dim"] for x in data["curves"]] == [3, 4]
    # The keys are the interpolated points, at their parameters.
    assert np.allclose(data["curves"][1]["kt"], times)
    k = np.array(data["curves"][1]["keys"])
    q = rot.as_quat()
    assert np.allclose(np.abs(np.sum(k * q, axis=1)), 1.0, atol=1e-4)
    with pytest.raises(sphspline.InvalidInputError, match="curves\\[1\\]"):
        sphspline.view([c, "not a curve"], tmp_path / "w.html")
    assert not (tmp_path / "w.html").exists()
