"""Records scipy's RotationSpline values into scipy_rotation_reference.json.

Run from the repository root (scipy >= 1.4):  python3 tests/data/scipy_rotation_reference.py

tests/rotation_scipy.rs reads the fixture. It holds
- "constant_rate": keys q(t_i) = q0 * exp(t_i w / 2) of a rotation at a
  constant body rate w, at uneven times; scipy's rotation, angular rate and
  angular acceleration at sample times (scipy reproduces this motion exactly,
  as does an interpolating spline on S^3);
- "general": random keys; scipy's rate at t and t +- h and its acceleration
  at t, to show which frame scipy uses (the body frame: rate = vec of
  2 conj(q) q') and that its acceleration is the derivative of its rate.
Quaternions are [x, y, z, w] (scalar last), as in scipy and sphspline.
"""

import json
import os

import numpy as np
import scipy
from scipy.spatial.transform import Rotation, RotationSpline

out = {"scipy_version": scipy.__version__}

q0 = Rotation.from_rotvec([0.3, -0.8, 0.5])
w = np.array([0.9, 0.4, -1.3])
times = np.array([0.0, 0.4, 1.1, 1.5, 2.6, 3.0, 3.9])
keys = q0 * Rotation.from_rotvec(times[:, None] * w[None, :])
spline = RotationSpline(times, keys)
ts = np.array([0.1, 0.4, 0.77, 1.3, 2.0, 2.6, 3.45, 3.9])
out["constant_rate"] = {
    "times": times.tolist(),
    "keys": keys.as_quat().tolist(),
    "body_rate": w.tolist(),
    "t": ts.tolist(),
    "rotation": spline(ts).as_quat().tolist(),
    "rate": spline(ts, 1).tolist(),
    "acceleration": spline(ts, 2).tolist(),
}

rng = np.random.default_rng(11)
times = np.array([0.0, 0.7, 1.5, 2.0, 3.1, 4.0])
keys = Rotation.from_rotvec(rng.normal(size=(6, 3)) * 0.6)
spline = RotationSpline(times, keys)
ts = np.array([0.3, 1.2, 1.8, 2.5, 3.6])
h = 1e-4
out["general"] = {
    "times": times.tolist(),
    "keys": keys.as_quat().tolist(),
    "t": ts.tolist(),
    "h": h,
    "rotation": spline(ts).as_quat().tolist(),
    "rate": spline(ts, 1).tolist(),
    "rate_minus": spline(ts - h, 1).tolist(),
    "rate_plus": spline(ts + h, 1).tolist(),
    "rotation_minus": spline(ts - h).as_quat().tolist(),
    "rotation_plus": spline(ts + h).as_quat().tolist(),
    "acceleration": spline(ts, 2).tolist(),
}

path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "scipy_rotation_reference.json")
with open(path, "w") as f:
    json.dump(out, f, indent=1)
    f.write("\n")
print("wrote", path)
