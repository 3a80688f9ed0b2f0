//! `sphspline._sphspline`: the native half of the Python package.
//!
//! It converts numpy arrays to flat `f64` slices (without a copy when the
//! array is C-contiguous `float64`), releases the GIL, calls [`api`] (the one
//! place that calls the library) and converts the results and the
//! library's located errors back. The pure-Python half (`sphspline/`)
//! checks shapes, handles scipy's `Rotation` and documents the API.

use numpy::ndarray::{ArrayD, IxDyn};
use numpy::{IntoPyArray, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};

use glam::{DQuat, DVec3};
use sphspline::{
    Algorithm, Backend, Construction, Error, Frame, InterpolationParams, Parametrization,
    Precision, Refine,
};

mod api;

use api::{Failure, Knobs, Want};

// ----------------------------------------------------------------------------
// Errors

/// The exception class (defined in `sphspline/_errors.py`) for an error.
fn class_name(e: &Error) -> &'static str {
    match e.root() {
        Error::IllPosed { .. } => "IllPosedError",
        Error::NoConvergence { .. } => "NoConvergenceError",
        Error::NoAdapter(_) => "NoAdapterError",
        Error::Gpu(_) | Error::BatchTooLarge(_) => "GpuError",
        Error::OutOfDomain { .. } | Error::NoExtrapolation { .. } => "DomainError",
        Error::TooLarge(_) => "SizeLimitError",
        _ => "InvalidInputError",
    }
}

/// A Python exception of the package's class for `name`, with `message`
/// and the batch index (or `None`) as the attribute `index`.
fn raise(py: Python<'_>, name: &str, message: String, index: Option<usize>) -> PyErr {
    let build = || -> PyResult<PyErr> {
        let cls = py.import("sphspline._errors")?.getattr(name)?;
        let exc = cls.call1((message.clone(),))?;
        exc.setattr("index", index)?;
        Ok(PyErr::from_value(exc))
    };
    build().unwrap_or_else(|e| e)
}

/// The exception for `f`, with the item as `index` and `curve` (its index
/// in a batch, else `None`) and, for interpolation, the point it failed at
/// as `key` (else `None`).
fn failure(py: Python<'_>, f: Failure) -> PyErr {
    let key = f
        .error
        .locations()
        .iter()
        .find_map(|l| match l {
            sphspline::Location::InterpolationPoint { index, .. } => Some(*index),
            _ => None,
        })
        .or(match f.error.root() {
            Error::Infeasible { point, .. } => Some(*point),
            Error::DuplicatePoints { index } | Error::AntipodalPoints { index } => Some(*index),
            _ => None,
        });
    // The library's advice names the command's `fit`, which this package
    // does not have: say where it is.
    let message = f.message().replace(
        "or a fitted curve (`sphspline fit`)",
        "or a fitted curve (the command `sphspline fit`; this Python package does not fit \
         curves)",
    );
    let e = raise(py, class_name(&f.error), message.clone(), f.index);
    let v = e.value(py);
    if v.setattr("key", key)
        .and(v.setattr("curve", f.index))
        .is_err()
    {
        return invalid(py, message);
    }
    e
}

fn lib_err(py: Python<'_>, e: Error) -> PyErr {
    failure(py, Failure::from(e))
}

fn invalid(py: Python<'_>, message: String) -> PyErr {
    raise(py, "InvalidInputError", message, None)
}

// ----------------------------------------------------------------------------
// Sizes: checked by the library before anything is allocated

/// Bytes one sample of `dim` coordinates holds at the peak of an
/// evaluation, over-counted: its parameter, the library's vector a sample
/// twice over (header, heap block and the allocator's rounding: the sweep's
/// results and the points they become) and the row of the output array.
/// (A batch holds less: a padded point, a status and a count a sample.)
fn sample_bytes(dim: usize) -> usize {
    8 + 2 * (24 + 16 + 8 * dim) + 8 * dim
}

/// `count` samples of `dim` coordinates asked for by `what`, checked by the
/// library ([`sphspline::check_samples`]): more than
/// [`sphspline::MAX_SAMPLES`], or more than this process can allocate, is a
/// `SizeLimitError` instead of an abort half way through.
fn check_samples(py: Python<'_>, what: &str, count: usize, bytes_each: usize) -> PyResult<()> {
    sphspline::check_samples(what, count, bytes_each).map_err(|e| lib_err(py, e))
}

/// `m` curves of `k` samples each: `m * k` samples, checked as
/// [`check_samples`] does (a product beyond `usize` is beyond the limit).
fn check_batch(py: Python<'_>, what: &str, m: usize, k: usize, dim: usize) -> PyResult<()> {
    let total = m.saturating_mul(k);
    check_samples(py, what, total, sample_bytes(dim))
}

/// A count of samples given by Python (any `int`): a negative or non-integer
/// one is an `InvalidInputError`, one beyond `usize` a `SizeLimitError`
/// naming the library's limit (not pyo3's `OverflowError`).
fn count_arg(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<usize> {
    let py = obj.py();
    if let Ok(n) = obj.extract::<usize>() {
        if !obj.is_instance_of::<pyo3::types::PyBool>() {
            return Ok(n);
        }
    }
    let shown = obj.repr().map(|r| r.to_string()).unwrap_or_default();
    let is_int = (obj.is_instance_of::<pyo3::types::PyInt>()
        && !obj.is_instance_of::<pyo3::types::PyBool>())
        || py
            .import("numpy")
            .and_then(|np| obj.is_instance(&np.getattr("integer")?))
            .unwrap_or(false);
    if is_int && obj.gt(0).unwrap_or(false) {
        return Err(lib_err(
            py,
            Error::TooLarge(format!(
                "{what}: {shown} samples is more than the limit of {} samples per call",
                sphspline::MAX_SAMPLES
            )),
        ));
    }
    Err(invalid(
        py,
        format!("{what}: expected a non-negative integer count, got {shown}"),
    ))
}

// ----------------------------------------------------------------------------
// Arrays

/// `obj` as an aligned C-contiguous `float64` array: the array itself when
/// it already is one (no copy), else converted once by numpy (other dtypes,
/// strided views, Fortran order, lists, and the unaligned buffers that
/// unpickled arrays can have).
fn array<'py>(obj: &Bound<'py, PyAny>, what: &str) -> PyResult<PyReadonlyArrayDyn<'py, f64>> {
    let py = obj.py();
    if let Ok(a) = obj.cast::<PyArrayDyn<f64>>() {
        let r = a.readonly();
        if a.is_c_contiguous() && r.as_slice().is_ok() {
            return Ok(r);
        }
    }
    let converted = py
        .import("numpy")?
        .call_method1("require", (obj, "float64", "CA"))
        .map_err(|e| {
            invalid(
                py,
                format!("{what}: cannot be read as an array of float64 numbers ({e})"),
            )
        })?;
    Ok(converted.cast_into::<PyArrayDyn<f64>>()?.readonly())
}

fn slice<'a>(
    py: Python<'_>,
    a: &'a PyReadonlyArrayDyn<'_, f64>,
    what: &str,
) -> PyResult<&'a [f64]> {
    a.as_slice()
        .map_err(|_| invalid(py, format!("{what}: not a contiguous array")))
}

/// A new numpy array of `shape` owning `data` (no copy).
fn out<'py>(
    py: Python<'py>,
    data: Vec<f64>,
    shape: &[usize],
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let a = ArrayD::from_shape_vec(IxDyn(shape), data)
        .map_err(|e| PyValueError::new_err(format!("internal shape error: {e}")))?;
    Ok(a.into_pyarray(py))
}

/// The control points of one curve, shape `(n+1, d+1)`, and `d+1`.
fn control_point_array<'py>(
    py: Python<'_>,
    control_points: &Bound<'py, PyAny>,
) -> PyResult<(PyReadonlyArrayDyn<'py, f64>, usize)> {
    let p = array(control_points, "control_points")?;
    let shape = shape_of(&p);
    let [_, dim] = shape[..] else {
        return Err(invalid(
            py,
            format!("control_points: expected shape (n+1, d+1), got {shape:?}"),
        ));
    };
    Ok((p, dim))
}

fn shape_of(a: &PyReadonlyArrayDyn<'_, f64>) -> Vec<usize> {
    a.shape().to_vec()
}

// ----------------------------------------------------------------------------
// Knobs

/// The three axes `(m, n, d+1)` of a batch array, or an error naming the
/// argument and the shape it should have.
fn shape3(
    py: Python<'_>,
    a: &PyReadonlyArrayDyn<'_, f64>,
    what: &str,
    expected: &str,
) -> PyResult<[usize; 3]> {
    let shape = shape_of(a);
    match shape[..] {
        [m, n, dim] => Ok([m, n, dim]),
        _ => Err(invalid(
            py,
            format!("{what}: expected shape {expected}, got {shape:?}"),
        )),
    }
}

/// `"f32"` or `"f64"`, as the library reads them.
fn parse_precision(py: Python<'_>, precision: &str) -> PyResult<Precision> {
    precision
        .parse()
        .map_err(|e: Error| invalid(py, format!("precision: {}", e.root())))
}

fn knobs(
    py: Python<'_>,
    backend: &str,
    algorithm: &str,
    tol: f64,
    max_iter: usize,
    precision: &str,
) -> PyResult<Knobs> {
    let precision = parse_precision(py, precision)?;
    let backend: Backend = backend
        .parse()
        .map_err(|e: Error| invalid(py, format!("backend: {}", e.root())))?;
    let algorithm = match algorithm.trim().to_ascii_lowercase().as_str() {
        "a1" => Algorithm::A1,
        "a2" => Algorithm::A2,
        other => {
            return Err(invalid(
                py,
                format!("algorithm: unknown algorithm {other:?}: expected \"a1\" or \"a2\""),
            ))
        }
    };
    Ok(Knobs {
        backend,
        iteration: sphspline::Iteration {
            algorithm,
            tolerance: tol,
            max_iterations: max_iter,
            precision,
        },
    })
}

fn rule(py: Python<'_>, name: &str) -> PyResult<Parametrization> {
    match name {
        "uniform" => Ok(Parametrization::Uniform),
        "chordal" => Ok(Parametrization::Chordal),
        "centripetal" => Ok(Parametrization::Centripetal),
        other => Err(invalid(
            py,
            format!(
                "params: unknown parametrization {other:?}: expected \"uniform\", \"chordal\", \
                 \"centripetal\" or an array of times"
            ),
        )),
    }
}

// ----------------------------------------------------------------------------
// Averages

/// `_average(points, weights, algorithm, tol, max_iter, backend, residuals,
/// batch)`: the averages of `points` of shape `(m, n, d+1)`.
#[pyfunction]
#[pyo3(signature = (points, weights, algorithm, tol, max_iter, backend, residuals, batch, precision="f32"))]
#[allow(clippy::too_many_arguments)]
fn _average<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    weights: Option<&Bound<'py, PyAny>>,
    algorithm: &str,
    tol: f64,
    max_iter: usize,
    backend: &str,
    residuals: bool,
    batch: bool,
    precision: &str,
) -> PyResult<Bound<'py, PyTuple>> {
    let knobs = knobs(py, backend, algorithm, tol, max_iter, precision)?;
    let p = array(points, "points")?;
    let [m, n, dim] = shape3(py, &p, "points", "(m, n, d+1)")?;
    let w = weights.map(|w| array(w, "weights")).transpose()?;
    if let Some(w) = &w {
        if w.shape() != [m, n] {
            return Err(invalid(
                py,
                format!(
                    "weights: shape {:?} does not match the points' {:?}",
                    w.shape(),
                    [m, n]
                ),
            ));
        }
    }
    let ps = slice(py, &p, "points")?;
    let ws = match &w {
        Some(w) => Some(slice(py, w, "weights")?),
        None => None,
    };
    let r = py
        .detach(|| api::averages(ps, ws, m, n, dim, &knobs, batch))
        .map_err(|f| failure(py, f))?;
    let iterations: Vec<i64> = r.iterations.iter().map(|&i| i64::from(i)).collect();
    let res = if residuals {
        out(py, r.residuals, &[m])?.into_any()
    } else {
        py.None().into_bound(py)
    };
    PyTuple::new(
        py,
        [
            out(py, r.points, &[m, dim])?.into_any(),
            iterations.into_pyarray(py).into_any(),
            res,
            r.backend.into_pyobject(py)?.into_any(),
        ],
    )
}

// ----------------------------------------------------------------------------
// Curves

/// How a curve was found, when it came from interpolation.
#[derive(Clone)]
struct Fit {
    params: Vec<f64>,
    iterations: usize,
    residual: f64,
    construction: Construction,
}

/// A B-spline curve on the sphere: `s(t)` is the spherical weighted average
/// of the control points, weighted by the B-spline basis functions.
///
/// SphereBSpline(control_points, degree=3, knots=None, *, extrapolate=False)
///
/// `control_points` of shape `(n+1, d+1)` (normalised on input), `knots` the
/// full knot vector of `n + degree + 2` non-decreasing numbers (default:
/// clamped uniform on [0, 1]). Every knot span's control points must lie in
/// an open hemisphere (else `IllPosedError`, naming the span).
/// `extrapolate=True` continues the end spans' basis polynomials outside
/// the domain (weights summing to 1, some negative; `DomainError` where
/// they no longer have an average); `False` (default) refuses `t` outside
/// it (`DomainError`), within a few units of rounding of an end excepted.
///
/// >>> import sphspline
/// >>> c = sphspline.SphereBSpline([[1, 0, 0], [0, 1, 0], [0, 0, 1]], degree=2)
/// >>> c(0.5).round(6).tolist()
/// [0.445067, 0.777065, 0.445067]
#[pyclass(module = "sphspline", name = "SphereBSpline", frozen)]
struct PySpline {
    curve: sphspline::SphereBSpline,
    fit: Option<Fit>,
}

impl PySpline {
    fn flat_points(&self) -> Vec<f64> {
        self.curve.control_points().flatten().copied().collect()
    }
}

#[pymethods]
impl PySpline {
    #[new]
    #[pyo3(signature = (control_points, degree=3, knots=None, *, extrapolate=false))]
    fn new(
        py: Python<'_>,
        control_points: &Bound<'_, PyAny>,
        degree: usize,
        knots: Option<&Bound<'_, PyAny>>,
        extrapolate: bool,
    ) -> PyResult<Self> {
        let (p, dim) = control_point_array(py, control_points)?;
        let k = knots.map(|k| array(k, "knots")).transpose()?;
        if let Some(k) = &k {
            if k.ndim() != 1 {
                return Err(invalid(
                    py,
                    format!("knots: expected a 1-d array, got shape {:?}", k.shape()),
                ));
            }
        }
        let ks = match &k {
            Some(k) => Some(slice(py, k, "knots")?),
            None => None,
        };
        let ps = slice(py, &p, "control_points")?;
        let curve = py
            .detach(|| api::spline(ps, dim, degree, ks))
            .map_err(|e| lib_err(py, e))?;
        Ok(PySpline {
            curve: curve.with_extrapolation(extrapolate),
            fit: None,
        })
    }

    /// Whether `t` outside the domain continues the end spans' polynomials.
    #[getter]
    fn extrapolate(&self) -> bool {
        self.curve.extrapolates()
    }

    /// The same curve, extrapolating outside its domain or not (for the
    /// curves `interpolate` and `fit` return).
    fn with_extrapolation(&self, extrapolate: bool) -> PySpline {
        PySpline {
            curve: self.curve.clone().with_extrapolation(extrapolate),
            fit: self.fit.clone(),
        }
    }

    /// `s(t)` (`nu=0`), the velocity `s'(t)` (`nu=1`, a tangent vector at
    /// `s(t)` in radians per unit of `t`) or the acceleration `s''(t)`
    /// (`nu=2`, in `R^(d+1)`: the second derivative of the curve as a path in
    /// space, its normal part included). `t` a number gives shape `(d+1,)`,
    /// an array of shape `(k,)` gives `(k, d+1)`.
    #[pyo3(signature = (t, nu=None))]
    fn __call__<'py>(
        &self,
        py: Python<'py>,
        t: &Bound<'py, PyAny>,
        nu: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        // Taken as any object (`None`: 0) so that a negative or huge `nu` is
        // the package's error naming it, not pyo3's OverflowError.
        let nu: i64 = match nu {
            None => 0,
            Some(nu) => nu.extract().map_err(|_| {
                let shown = nu.repr().map(|r| r.to_string()).unwrap_or_default();
                invalid(py, format!("nu must be 0, 1 or 2, got {shown}"))
            })?,
        };
        let ta = array(t, "t")?;
        let scalar = ta.ndim() == 0;
        if ta.ndim() > 1 {
            return Err(invalid(
                py,
                format!(
                    "t: expected a number or a 1-d array, got shape {:?}",
                    ta.shape()
                ),
            ));
        }
        let ts = slice(py, &ta, "t")?;
        let dim = self.curve.dim();
        if (0..=2).contains(&nu) {
            check_samples(py, "t", ts.len(), sample_bytes(dim))?;
        }
        let curve = &self.curve;
        let flat: Vec<f64> = match nu {
            0 => py
                .detach(|| curve.eval_many(ts, &sphspline::Iteration::default()))
                .map_err(|e| lib_err(py, e))?
                .concat(),
            1 => py
                .detach(|| {
                    use rayon::prelude::*;
                    ts.par_iter()
                        .enumerate()
                        .map(|(i, &t)| curve.velocity(t).map_err(|e| e.at(format!("sample {i}"))))
                        .collect::<sphspline::Result<Vec<_>>>()
                })
                .map_err(|e| lib_err(py, e))?
                .concat(),
            2 => py
                .detach(|| {
                    use rayon::prelude::*;
                    ts.par_iter()
                        .enumerate()
                        .map(|(i, &t)| {
                            curve
                                .acceleration(t)
                                .map_err(|e| e.at(format!("sample {i}")))
                        })
                        .collect::<sphspline::Result<Vec<_>>>()
                })
                .map_err(|e| lib_err(py, e))?
                .concat(),
            other => return Err(invalid(py, format!("nu must be 0, 1 or 2, got {other}"))),
        };
        let shape: Vec<usize> = if scalar {
            vec![dim]
        } else {
            vec![ts.len(), dim]
        };
        Ok(out(py, flat, &shape)?.into_any())
    }

    /// `count` samples evenly spaced over the domain, both ends included:
    /// returns `(t, points)` of shapes `(count,)` and `(count, d+1)`. More
    /// than `MAX_SAMPLES`, or more than fit in memory, is a `SizeLimitError`.
    fn sample<'py>(
        &self,
        py: Python<'py>,
        count: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let count = count_arg(count, "count")?;
        let curve = &self.curve;
        check_samples(py, "count", count, sample_bytes(curve.dim()))?;
        let ts = curve.even_params(count);
        let pts = py
            .detach(|| curve.eval_many(&ts, &sphspline::Iteration::default()))
            .map_err(|e| lib_err(py, e))?
            .concat();
        let n = ts.len();
        PyTuple::new(py, [out(py, ts, &[n])?, out(py, pts, &[n, curve.dim()])?])
    }

    /// Draws the curve with matplotlib (an optional dependency) on `ax`
    /// (a new figure's when `None`) and returns the axes: a curve on `S^2`
    /// as the command's `--plot` draws it (far side dotted), an orientation
    /// path on `S^3` as the tips of its body axes. Curves on `S^d`, `d > 3`,
    /// are not drawn (`InvalidInputError`).
    #[pyo3(signature = (ax=None, samples=400))]
    fn plot<'py>(
        slf: &Bound<'py, Self>,
        ax: Option<Bound<'py, PyAny>>,
        samples: usize,
    ) -> PyResult<Bound<'py, PyAny>> {
        slf.py()
            .import("sphspline._plot")?
            .call_method1("plot_spline", (slf, ax, samples))
    }

    /// The control points (unit vectors), shape `(n+1, d+1)`.
    #[getter]
    fn control_points<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        out(
            py,
            self.flat_points(),
            &[self.curve.len(), self.curve.dim()],
        )
    }

    /// The full knot vector, shape `(n + degree + 2,)`.
    #[getter]
    fn knots<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let k = self.curve.knots().knots().to_vec();
        let n = k.len();
        out(py, k, &[n])
    }

    /// The degree.
    #[getter]
    fn degree(&self) -> usize {
        self.curve.degree()
    }

    /// Coordinates per point, `d + 1`.
    #[getter]
    fn dim(&self) -> usize {
        self.curve.dim()
    }

    /// The parameter domain `(t_min, t_max)`.
    #[getter]
    fn domain(&self) -> (f64, f64) {
        self.curve.domain()
    }

    /// For a curve from `interpolate`: the parameter of each interpolated
    /// point, else `None`.
    #[getter]
    fn params<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArrayDyn<f64>>>> {
        self.fit
            .as_ref()
            .map(|f| out(py, f.params.clone(), &[f.params.len()]))
            .transpose()
    }

    /// For a curve from `interpolate`: the largest miss at the interpolated
    /// points (radians), else `None`.
    #[getter]
    fn residual(&self) -> Option<f64> {
        self.fit.as_ref().map(|f| f.residual)
    }

    /// For a curve from `interpolate`: the solver's iterations, else `None`.
    #[getter]
    fn iterations(&self) -> Option<usize> {
        self.fit.as_ref().map(|f| f.iterations)
    }

    /// For a curve from `interpolate`: `"classic"` (one control point per
    /// point) or `"refined"` (more control points than points), else `None`.
    #[getter]
    fn construction(&self) -> Option<&'static str> {
        self.fit.as_ref().map(|f| f.construction.name())
    }

    fn __len__(&self) -> usize {
        self.curve.len()
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other
            .cast::<PySpline>()
            .map(|o| o.get().curve == self.curve)
            .unwrap_or(false)
    }

    fn __repr__(&self) -> String {
        let (lo, hi) = self.curve.domain();
        format!(
            "SphereBSpline(degree={}, control_points={} on S^{}, domain=({lo}, {hi}))",
            self.curve.degree(),
            self.curve.len(),
            self.curve.dim() - 1
        )
    }

    /// Pickles as the control points, degree and knots (and how an
    /// interpolated curve was found).
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyTuple>> {
        let py = slf.py();
        let me = slf.get();
        let fit = me.fit.as_ref().map(|f| {
            (
                f.params.clone(),
                f.iterations,
                f.residual,
                f.construction.name(),
            )
        });
        let args = (
            me.control_points(py)?,
            me.curve.degree(),
            me.knots(py)?,
            fit,
            me.curve.extrapolates(),
        );
        let rebuild = py.import("sphspline")?.getattr("_spline_from_state")?;
        PyTuple::new(py, [rebuild, args.into_pyobject(py)?.into_any()])
    }
}

/// Rebuilds a pickled curve from its unit control points, degree and knots
/// (and how it was found); the pickling test checks it is the same curve.
#[pyfunction]
#[pyo3(signature = (control_points, degree, knots, fit=None, extrapolate=false))]
fn _spline_from_state(
    py: Python<'_>,
    control_points: &Bound<'_, PyAny>,
    degree: usize,
    knots: &Bound<'_, PyAny>,
    fit: Option<(Vec<f64>, usize, f64, String)>,
    extrapolate: bool,
) -> PyResult<PySpline> {
    let (p, dim) = control_point_array(py, control_points)?;
    let k = array(knots, "knots")?;
    let (ps, ks) = (slice(py, &p, "control_points")?, slice(py, &k, "knots")?);
    // Bit for bit: normalising the unit control points again could move
    // their last bits, and the unpickled curve would differ.
    let curve = api::spline_exact(ps, dim, degree, ks).map_err(|e| lib_err(py, e))?;
    let mut s = PySpline {
        curve: curve.with_extrapolation(extrapolate),
        fit: None,
    };
    s.fit = fit.map(|(params, iterations, residual, construction)| Fit {
        params,
        iterations,
        residual,
        construction: if construction == "refined" {
            Construction::Refined
        } else {
            Construction::Classic
        },
    });
    Ok(s)
}

fn from_interpolant(i: sphspline::Interpolant) -> PySpline {
    PySpline {
        fit: Some(Fit {
            params: i.params,
            iterations: i.iterations,
            residual: i.residual,
            construction: i.construction,
        }),
        curve: i.curve,
    }
}

/// `_interpolate(points (m, n, d+1), times (m, n) | None, rule, degree,
/// batch, refine)`: a list of `m` curves.
#[pyfunction]
#[pyo3(signature = (points, times, rule, degree, batch, refine="auto"))]
fn _interpolate<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    times: Option<&Bound<'py, PyAny>>,
    rule: &str,
    degree: usize,
    batch: bool,
    refine: &str,
) -> PyResult<Bound<'py, PyList>> {
    let mut opts = InterpolationParams {
        degree,
        refine: refine_setting(py, refine)?,
        ..InterpolationParams::default()
    };
    let p = array(points, "points")?;
    let [m, n, dim] = shape3(py, &p, "points", "(m, n, d+1)")?;
    let t = times.map(|t| array(t, "params")).transpose()?;
    let params = match &t {
        Some(t) => {
            if t.shape() != [m, n] {
                return Err(invalid(
                    py,
                    format!(
                        "params: {} times for {} points per curve (shape {:?})",
                        t.shape().last().unwrap_or(&0),
                        n,
                        t.shape()
                    ),
                ));
            }
            Some(slice(py, t, "params")?)
        }
        None => {
            opts.parametrization = rule_or_default(py, rule)?;
            None
        }
    };
    let ps = slice(py, &p, "points")?;
    let curves = py
        .detach(|| api::interpolate(ps, m, n, dim, params, &opts, batch))
        .map_err(|f| failure(py, f))?;
    PyList::new(py, curves.into_iter().map(from_interpolant))
}

/// The library's refine setting for `"auto"`, `"never"` or `"always"`.
fn refine_setting(py: Python<'_>, name: &str) -> PyResult<Refine> {
    [Refine::Auto, Refine::Never, Refine::Always]
        .into_iter()
        .find(|r| r.name() == name)
        .ok_or_else(|| {
            invalid(
                py,
                format!("refine: expected \"auto\", \"never\" or \"always\", got {name:?}"),
            )
        })
}

fn rule_or_default(py: Python<'_>, name: &str) -> PyResult<Parametrization> {
    if name.is_empty() {
        Ok(InterpolationParams::default().parametrization)
    } else {
        rule(py, name)
    }
}

/// The samples wanted: `samples` evenly spaced, or explicit `t` of shape
/// `(m, k)`.
fn samples<'a>(
    py: Python<'_>,
    count: Option<&Bound<'_, PyAny>>,
    t: Option<&'a PyReadonlyArrayDyn<'_, f64>>,
    m: usize,
) -> PyResult<Want<'a>> {
    match (count, t) {
        (Some(k), None) => Ok(Want::Even(count_arg(k, "samples")?)),
        (None, Some(t)) => {
            let shape = t.shape();
            if shape.len() != 2 || shape[0] != m {
                return Err(invalid(
                    py,
                    format!("t: expected shape ({m}, k), got {shape:?}"),
                ));
            }
            Ok(Want::At(slice(py, t, "t")?, shape[1]))
        }
        _ => Err(invalid(
            py,
            "give either a sample count or an array t of parameters".into(),
        )),
    }
}

fn sampled<'py>(
    py: Python<'py>,
    r: api::Sampled,
    m: usize,
    k: usize,
    dim: usize,
) -> PyResult<Bound<'py, PyTuple>> {
    PyTuple::new(
        py,
        [
            out(py, r.points, &[m, k, dim])?.into_any(),
            r.backend.into_pyobject(py)?.into_any(),
        ],
    )
}

/// `_evaluate_arrays(control_points (m, n, d+1), degree, knots (m, n+degree+1) | None,
/// samples | None, t (m, k) | None, algorithm, tol, max_iter, backend)`.
#[pyfunction]
#[pyo3(signature = (control_points, degree, knots, samples, t, algorithm, tol, max_iter, backend, batch, precision="f32"))]
#[allow(clippy::too_many_arguments)]
fn _evaluate_arrays<'py>(
    py: Python<'py>,
    control_points: &Bound<'py, PyAny>,
    degree: usize,
    knots: Option<&Bound<'py, PyAny>>,
    samples: Option<&Bound<'py, PyAny>>,
    t: Option<&Bound<'py, PyAny>>,
    algorithm: &str,
    tol: f64,
    max_iter: usize,
    backend: &str,
    batch: bool,
    precision: &str,
) -> PyResult<Bound<'py, PyTuple>> {
    let knobs = knobs(py, backend, algorithm, tol, max_iter, precision)?;
    let p = array(control_points, "control_points")?;
    let [m, n, dim] = shape3(py, &p, "control_points", "(m, n+1, d+1)")?;
    let k = knots.map(|k| array(k, "knots")).transpose()?;
    let ks = match &k {
        Some(k) => {
            if k.shape() != [m, n + degree + 1] {
                return Err(invalid(
                    py,
                    format!(
                        "knots: expected shape ({m}, {}) (n+1 control points + degree + 1 per curve), got {:?}",
                        n + degree + 1,
                        k.shape()
                    ),
                ));
            }
            Some(slice(py, k, "knots")?)
        }
        None => None,
    };
    let ps = slice(py, &p, "control_points")?;
    let ta = t.map(|t| array(t, "t")).transpose()?;
    let want = self::samples(py, samples, ta.as_ref(), m)?;
    let kk = want.per_curve();
    check_batch(py, "samples", m, kk, dim)?;
    let r = py
        .detach(|| api::evaluate_arrays(ps, m, n, dim, degree, ks, &want, &knobs, batch))
        .map_err(|f| failure(py, f))?;
    sampled(py, r, m, kk, dim)
}

/// `_evaluate_curves(curves: list[SphereBSpline], samples | None, t | None,
/// algorithm, tol, max_iter, backend)`.
#[pyfunction]
#[pyo3(signature = (curves, samples, t, algorithm, tol, max_iter, backend, batch, precision="f32"))]
#[allow(clippy::too_many_arguments)]
fn _evaluate_curves<'py>(
    py: Python<'py>,
    curves: Vec<Bound<'py, PySpline>>,
    samples: Option<&Bound<'py, PyAny>>,
    t: Option<&Bound<'py, PyAny>>,
    algorithm: &str,
    tol: f64,
    max_iter: usize,
    backend: &str,
    batch: bool,
    precision: &str,
) -> PyResult<Bound<'py, PyTuple>> {
    let knobs = knobs(py, backend, algorithm, tol, max_iter, precision)?;
    let m = curves.len();
    let dim = curves.first().map_or(3, |c| c.get().curve.dim());
    if let Some(i) = curves.iter().position(|c| c.get().curve.dim() != dim) {
        return Err(invalid(
            py,
            format!(
                "curve {i}: on S^{}, but curve 0 is on S^{}",
                curves[i].get().curve.dim() - 1,
                dim - 1
            ),
        ));
    }
    let refs: Vec<&sphspline::SphereBSpline> = curves.iter().map(|c| &c.get().curve).collect();
    let ta = t.map(|t| array(t, "t")).transpose()?;
    let want = self::samples(py, samples, ta.as_ref(), m)?;
    let kk = want.per_curve();
    check_batch(py, "samples", m, kk, dim)?;
    let r = py
        .detach(|| api::evaluate_splines(&refs, &want, &knobs, batch))
        .map_err(|f| failure(py, f))?;
    sampled(py, r, m, kk, dim)
}

// ----------------------------------------------------------------------------
// Rotations

/// The native orientation spline behind `sphspline.RotationSpline`: keys as
/// `[x, y, z, w]` quaternions.
#[pyclass(module = "sphspline._sphspline", name = "_RotationSpline", frozen)]
struct PyRotationSpline {
    spline: sphspline::RotationSpline,
    times: Vec<f64>,
}

impl PyRotationSpline {
    /// `f(spline, t, frame)` at each `t` (1-d), in parallel without the GIL,
    /// as a `(k, 3)` array; errors name the sample.
    fn per_time<'py>(
        &self,
        py: Python<'py>,
        t: &Bound<'py, PyAny>,
        body: bool,
        f: fn(&sphspline::RotationSpline, f64, Frame) -> sphspline::Result<DVec3>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let ta = array(t, "times")?;
        let ts = slice(py, &ta, "times")?;
        check_samples(py, "times", ts.len(), sample_bytes(3))?;
        let s = &self.spline;
        let frame = if body { Frame::Body } else { Frame::Space };
        let v = py
            .detach(|| {
                use rayon::prelude::*;
                ts.par_iter()
                    .enumerate()
                    .map(|(i, &t)| {
                        f(s, t, frame)
                            .map(|w| [w.x, w.y, w.z])
                            .map_err(|e| e.at(format!("sample {i}")))
                    })
                    .collect::<sphspline::Result<Vec<[f64; 3]>>>()
            })
            .map_err(|e| lib_err(py, e))?;
        out(py, v.concat(), &[ts.len(), 3])
    }
}

#[pymethods]
impl PyRotationSpline {
    #[new]
    #[pyo3(signature = (times, quats, refine="auto", extrapolate=true))]
    fn new(
        py: Python<'_>,
        times: &Bound<'_, PyAny>,
        quats: &Bound<'_, PyAny>,
        refine: &str,
        extrapolate: bool,
    ) -> PyResult<Self> {
        let refine = refine_setting(py, refine)?;
        let q = array(quats, "rotations")?;
        let t = array(times, "times")?;
        let qs = slice(py, &q, "rotations")?;
        if q.ndim() != 2 || q.shape()[1] != 4 {
            return Err(invalid(
                py,
                format!("rotations: expected shape (N, 4), got {:?}", q.shape()),
            ));
        }
        if t.ndim() != 1 || t.shape()[0] != q.shape()[0] {
            return Err(invalid(
                py,
                format!(
                    "times: expected shape ({},) to match the rotations, got {:?}",
                    q.shape()[0],
                    t.shape()
                ),
            ));
        }
        let ts = slice(py, &t, "times")?.to_vec();
        let keys: Vec<DQuat> = qs
            .chunks_exact(4)
            .map(|c| DQuat::from_xyzw(c[0], c[1], c[2], c[3]))
            .collect();
        let spline = py
            .detach(|| {
                sphspline::RotationSpline::interpolate(
                    &keys,
                    Some(&ts),
                    &InterpolationParams {
                        refine,
                        ..InterpolationParams::default()
                    },
                )
            })
            .map_err(|e| lib_err(py, e))?
            .with_extrapolation(extrapolate);
        Ok(PyRotationSpline { spline, times: ts })
    }

    /// `"classic"` (one control point per key) or `"refined"` (more).
    #[getter]
    fn construction(&self) -> &'static str {
        self.spline.interpolant().construction.name()
    }

    /// Orientations `[x, y, z, w]` at `t` (1-d), shape `(k, 4)`.
    fn quaternions<'py>(
        &self,
        py: Python<'py>,
        t: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let ta = array(t, "times")?;
        let ts = slice(py, &ta, "times")?;
        check_samples(py, "times", ts.len(), sample_bytes(4))?;
        let c = self.spline.curve();
        let pts = py
            .detach(|| c.eval_many(ts, &sphspline::Iteration::default()))
            .map_err(|e| lib_err(py, e))?;
        out(py, pts.concat(), &[ts.len(), 4])
    }

    /// Angular rates at `t` (1-d), shape `(k, 3)`, radians per unit time, in
    /// the body frame (`frame="body"`, scipy's) or the world frame.
    fn rates<'py>(
        &self,
        py: Python<'py>,
        t: &Bound<'py, PyAny>,
        body: bool,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        self.per_time(py, t, body, sphspline::RotationSpline::angular_velocity_in)
    }

    /// Angular accelerations at `t` (1-d), shape `(k, 3)`, radians per unit
    /// time squared, in the body frame (scipy's) or the world frame.
    fn accelerations<'py>(
        &self,
        py: Python<'py>,
        t: &Bound<'py, PyAny>,
        body: bool,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        self.per_time(
            py,
            t,
            body,
            sphspline::RotationSpline::angular_acceleration_in,
        )
    }

    /// The key times.
    #[getter]
    fn times<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        out(py, self.times.clone(), &[self.times.len()])
    }

    /// The curve on `S^3` (quaternions `[x, y, z, w]`, signs aligned).
    #[getter]
    fn curve(&self) -> PySpline {
        from_interpolant(self.spline.interpolant().clone())
    }
}

// ----------------------------------------------------------------------------
// Pictures: the library's geometry (src/picture.rs); sphspline/_plot.py draws

/// `_auto_view(points (n, 3))`: the view rows `(right, up, toward the
/// viewer)` as a `(3, 3)` array (the default view when the points balance
/// out).
#[pyfunction]
fn _auto_view<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let pts = points3(py, points, "points")?;
    let v = sphspline::picture::View::looking_at(&pts).unwrap_or_default();
    out(py, [v.right(), v.up(), v.direction()].concat(), &[3, 3])
}

/// The points of an `(n, 3)` array (any `n`, including 0).
fn points3(py: Python<'_>, points: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<[f64; 3]>> {
    let a = array(points, what)?;
    let shape = shape_of(&a);
    if shape.len() != 2 || shape[1] != 3 {
        return Err(invalid(
            py,
            format!("{what}: expected shape (n, 3), got {shape:?}"),
        ));
    }
    Ok(slice(py, &a, what)?
        .chunks_exact(3)
        .map(|p| [p[0], p[1], p[2]])
        .collect())
}

/// `_limb_runs(points (n, 3), direction (3,), up (3,), near)`: the runs of
/// the polyline on the near (or far) side of the view, each a `(k, 2)`
/// array of picture coordinates.
#[pyfunction]
fn _limb_runs<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    direction: [f64; 3],
    up: [f64; 3],
    near: bool,
) -> PyResult<Bound<'py, PyList>> {
    let pts = points3(py, points, "points")?;
    let view = sphspline::picture::View::new(direction, up);
    let runs = sphspline::picture::limb_runs(&view, &pts, near)
        .into_iter()
        .map(|r| {
            let n = r.len();
            out(
                py,
                r.into_iter().flat_map(|(x, y)| [x, y]).collect(),
                &[n, 2],
            )
        })
        .collect::<PyResult<Vec<_>>>()?;
    PyList::new(py, runs)
}

/// `_graticule()`: the graticule's polylines, each `(121, 3)`.
#[pyfunction]
fn _graticule(py: Python<'_>) -> PyResult<Bound<'_, PyList>> {
    let lines = sphspline::picture::graticule()
        .into_iter()
        .map(|l| {
            let n = l.len();
            out(py, l.concat(), &[n, 3])
        })
        .collect::<PyResult<Vec<_>>>()?;
    PyList::new(py, lines)
}

/// `_orientation_trace(curve, times, body, acceleration)`: a dict of
/// `quaternions (n, 4)`, `axes (3, n, 3)`, `velocity (n, 3)`, `speed (n,)`
/// and `acceleration (n, 3)` or `None`.
#[pyfunction]
fn _orientation_trace<'py>(
    py: Python<'py>,
    curve: &Bound<'py, PySpline>,
    times: &Bound<'py, PyAny>,
    body: bool,
    acceleration: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let ta = array(times, "times")?;
    let ts = slice(py, &ta, "times")?;
    // A quaternion, three axes, a velocity, a speed and an acceleration a
    // time, each twice (the trace and the arrays made of it).
    check_samples(py, "times", ts.len(), 2 * 8 * (4 + 9 + 3 + 1 + 3) + 8)?;
    let frame = if body { Frame::Body } else { Frame::Space };
    let c = &curve.get().curve;
    let tr = py
        .detach(|| sphspline::picture::orientation_trace(c, ts, frame, acceleration))
        .map_err(|e| lib_err(py, e))?;
    let n = tr.times.len();
    let d = PyDict::new(py);
    d.set_item("quaternions", out(py, tr.quaternions.concat(), &[n, 4])?)?;
    let axes: Vec<f64> = tr.axes.iter().flat_map(|a| a.concat()).collect();
    d.set_item("axes", out(py, axes, &[3, n, 3])?)?;
    d.set_item("velocity", out(py, tr.angular_velocity.concat(), &[n, 3])?)?;
    d.set_item("speed", out(py, tr.angular_speed, &[n])?)?;
    if acceleration {
        d.set_item(
            "acceleration",
            out(py, tr.angular_acceleration.concat(), &[n, 3])?,
        )?;
    } else {
        d.set_item("acceleration", py.None())?;
    }
    Ok(d)
}

/// `_viewer_html(curves: list[SphereBSpline], samples: int, title)`: the
/// viewer page; each interpolated curve's keys are its points at its
/// parameters.
#[pyfunction]
fn _viewer_html(
    py: Python<'_>,
    curves: Vec<Bound<'_, PySpline>>,
    samples: usize,
    title: &str,
) -> PyResult<String> {
    let mut items = Vec::with_capacity(curves.len());
    for (i, c) in curves.iter().enumerate() {
        let s = c.get();
        let key_params = s.fit.as_ref().map(|f| f.params.clone()).unwrap_or_default();
        let keys = key_params
            .iter()
            .map(|&t| s.curve.eval(t))
            .collect::<sphspline::Result<Vec<_>>>()
            .map_err(|e| lib_err(py, e.at(format!("curve {i}"))))?;
        items.push(sphspline::picture::ViewerCurve {
            curve: &s.curve,
            keys,
            key_params,
            samples,
            label: None,
        });
    }
    py.detach(|| sphspline::picture::viewer_html(&items, title))
        .map_err(|e| lib_err(py, e))
}

// ----------------------------------------------------------------------------
// Info, validation, benchmarks

/// Adapters, the backend `auto` would use for a large batch, and whether
/// this process has created its GPU device.
#[pyfunction]
fn _info<'py>(py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let adapters = py.detach(api::adapters);
    d.set_item("version", env!("CARGO_PKG_VERSION"))?;
    d.set_item("cpu_threads", rayon::current_num_threads())?;
    d.set_item("backend_env", std::env::var(sphspline::BACKEND_ENV).ok())?;
    d.set_item(
        "auto_gpu_min_work",
        sphspline::Policy::default().auto_gpu_min_work,
    )?;
    // What a large batch with backend="auto" runs on (SPHSPLINE_BACKEND wins).
    let would_use = match Backend::Auto.with_env_override() {
        Ok(Backend::Cpu) => "cpu".to_string(),
        Ok(Backend::Gpu) => "gpu".to_string(),
        Ok(Backend::Auto) if adapters.is_empty() => "cpu (no GPU adapter)".to_string(),
        Ok(Backend::Auto) => "gpu".to_string(),
        Err(e) => format!("error: {e}"),
    };
    d.set_item("would_use", would_use)?;
    d.set_item("adapters", adapters)?;
    d.set_item("gpu_device_created", api::gpu_created())?;
    Ok(d)
}

/// Runs the cubic curves `control_points` (m, n, 3 or 4) on the GPU and on
/// the CPU, `samples` samples each, and compares them.
#[pyfunction]
#[pyo3(signature = (control_points, samples, precision="f32"))]
fn _validate<'py>(
    py: Python<'py>,
    control_points: &Bound<'py, PyAny>,
    samples: &Bound<'py, PyAny>,
    precision: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let samples = count_arg(samples, "samples")?;
    let precision = parse_precision(py, precision)?;
    let p = array(control_points, "control_points")?;
    let [m, n, dim] = shape3(py, &p, "control_points", "(m, n, d+1)")?;
    // The GPU's samples and the CPU's.
    check_samples(
        py,
        "samples",
        m.saturating_mul(samples),
        2 * sample_bytes(dim),
    )?;
    let ps = slice(py, &p, "control_points")?;
    let r = py
        .detach(|| api::validate(ps, m, n, dim, samples, precision))
        .map_err(|f| failure(py, f))?;
    let d = PyDict::new(py);
    d.set_item("adapter", r.adapter)?;
    d.set_item("samples", r.samples)?;
    d.set_item("cpu_decided", r.cpu_decided)?;
    d.set_item("precision", precision.name())?;
    d.set_item("max_error", r.max_error)?;
    d.set_item("mean_error", r.mean_error)?;
    d.set_item("worst_sample", r.worst_sample)?;
    d.set_item("status_mismatches", r.status_mismatches)?;
    d.set_item("gpu_seconds", r.gpu_time.as_secs_f64())?;
    d.set_item("cpu_seconds", r.cpu_time.as_secs_f64())?;
    Ok(d)
}

/// Benchmarks only: `(build, evaluate)` median seconds of the Rust CPU
/// engine on the averages of `points` (m, n, d+1) with equal weights.
#[pyfunction]
fn _bench_engine_averages(
    py: Python<'_>,
    points: &Bound<'_, PyAny>,
    repeats: usize,
) -> PyResult<(f64, f64)> {
    let p = array(points, "points")?;
    let [m, n, dim] = shape3(py, &p, "points", "(m, n, d+1)")?;
    let ps = slice(py, &p, "points")?;
    py.detach(|| api::bench_engine_averages(ps, m, n, dim, repeats))
        .map_err(|f| failure(py, f))
}

#[pymodule]
fn _sphspline(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PySpline>()?;
    m.add_class::<PyRotationSpline>()?;
    m.add_function(wrap_pyfunction!(_average, m)?)?;
    m.add_function(wrap_pyfunction!(_interpolate, m)?)?;
    m.add_function(wrap_pyfunction!(_evaluate_arrays, m)?)?;
    m.add_function(wrap_pyfunction!(_evaluate_curves, m)?)?;
    m.add_function(wrap_pyfunction!(_spline_from_state, m)?)?;
    m.add_function(wrap_pyfunction!(_info, m)?)?;
    m.add_function(wrap_pyfunction!(_auto_view, m)?)?;
    m.add_function(wrap_pyfunction!(_limb_runs, m)?)?;
    m.add_function(wrap_pyfunction!(_graticule, m)?)?;
    m.add_function(wrap_pyfunction!(_orientation_trace, m)?)?;
    m.add_function(wrap_pyfunction!(_viewer_html, m)?)?;
    m.add_function(wrap_pyfunction!(_validate, m)?)?;
    m.add_function(wrap_pyfunction!(_bench_engine_averages, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("DEFAULT_TOLERANCE", sphspline::DEFAULT_TOLERANCE)?;
    m.add("DEFAULT_MAX_ITERATIONS", sphspline::DEFAULT_MAX_ITERATIONS)?;
    m.add("MAX_SAMPLES", sphspline::MAX_SAMPLES)?;
    m.add(
        "AUTO_GPU_MIN_WORK",
        sphspline::Policy::default().auto_gpu_min_work,
    )?;
    Ok(())
}
