//! Lists and batches from flat arrays: what a front end holding NumPy arrays, NPY files
//! or a plain `Vec<f64>` calls.
//!
//! Every array is row-major `f64`: `m` items of `n` points of `dim`
//! coordinates are `m * n * dim` numbers, point `j` of item `i` at
//! `(i * n + j) * dim`. The constructors check and normalise as
//! [`AverageBatch::push`] and [`CurveBatch::push_curve`] do, without an
//! allocation per item, and name the item in every error
//! ([`Location::Average`], [`Location::Curve`]).

use crate::average_list::AverageRequest;
use crate::batch::{AverageBatch, CurveBatch};
use crate::curve::SphereBSpline;
use crate::error::{Error, Result};
use crate::location::Location;

/// The largest index any array of a batch may reach (kernels index with `u32`).
use crate::limits::MAX_SAMPLES as MAX_INDEX;

/// The samples wanted of each curve of [`CurveBatch::from_arrays`] (or of
/// one curve, [`CurveRequest`](crate::CurveRequest)).
///
/// ```
/// use sphspline::{Backend, CurveRequest, Engine, Iteration, Samples, SphereBSpline};
/// let c = SphereBSpline::new(&[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], 2, None)?;
/// let even = c.even_params(5);
/// let reqs = [
///     CurveRequest { curve: &c, samples: Samples::Even(5) },
///     CurveRequest { curve: &c, samples: Samples::At(&even) },
///     CurveRequest { curve: &c, samples: Samples::At(&[0.75, 0.25]) },
/// ];
/// let out = Engine::new(Backend::Cpu)?.evaluate_splines(&reqs, &Iteration::default())?;
/// let [e, a, r] = [0, 1, 2].map(|i| out.curves[i].as_ref().unwrap());
/// // Even(n) is At(the curve's even parameters); At keeps the caller's order.
/// assert_eq!(e.params, a.params);
/// assert!(e.points.iter().zip(&a.points).all(|(x, y)| (x - y).abs() < 1e-15));
/// assert_eq!(r.params, [0.75, 0.25]);
/// assert!(r.point(0).iter().zip(c.eval(0.75)?).all(|(x, y)| (x - y).abs() < 1e-15));
/// # Ok::<(), sphspline::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Samples<'a> {
    /// This many evenly spaced samples per curve, both ends of its domain
    /// included.
    Even(usize),
    /// Explicit parameters: for [`CurveBatch::from_arrays`], `m * k`
    /// numbers, row `i` the `k` parameters of curve `i` (each inside that
    /// curve's domain); for one curve of a list
    /// ([`CurveRequest`](crate::CurveRequest)), its own parameters.
    At(&'a [f64]),
}

/// `m * n * dim` without overflow, or an error naming `what`.
fn shape(what: &str, dims: &[usize]) -> Result<usize> {
    dims.iter()
        .try_fold(1usize, |a, &d| a.checked_mul(d))
        .filter(|&len| len <= isize::MAX as usize / 8)
        .ok_or_else(|| {
            Error::InvalidParameter(format!(
                "{what}: shape {dims:?} overflows the addressable size"
            ))
        })
}

fn check_len(what: &str, got: usize, want: usize, dims: &str) -> Result<()> {
    if got != want {
        return Err(Error::InvalidParameter(format!(
            "{what}: {got} numbers, expected {want} ({dims})"
        )));
    }
    Ok(())
}

/// Checks that `m` curves of `n` control points in `dim` coordinates and
/// degree `degree` match the lengths of `control_points` and `knots`;
/// returns the knots per curve, `n + degree + 1`.
fn curve_shape(
    control_points: &[f64],
    m: usize,
    n: usize,
    dim: usize,
    degree: usize,
    knots: Option<&[f64]>,
) -> Result<usize> {
    let len = shape("control points", &[m, n, dim])?;
    check_len("control points", control_points.len(), len, "m * n * dim")?;
    let per_curve = n
        .checked_add(degree)
        .and_then(|x| x.checked_add(1))
        .ok_or_else(|| {
            Error::InvalidParameter(format!(
                "knots: n + degree + 1 = {n} + {degree} + 1 overflows"
            ))
        })?;
    if let Some(k) = knots {
        let want = shape("knots", &[m, per_curve])?;
        check_len("knots", k.len(), want, "m * (n + degree + 1)")?;
    }
    Ok(per_curve)
}

fn check_dim(dim: usize) -> Result<()> {
    if dim != 3 && dim != 4 {
        return Err(Error::InvalidParameter(format!(
            "batches hold points on S^2 or S^3 (3 or 4 coordinates), got {dim}"
        )));
    }
    Ok(())
}

impl AverageBatch {
    /// `m` point sets of `n` points in `dim` coordinates (3 or 4) from one
    /// row-major array of `m * n * dim` numbers, with `m * n` weights
    /// (`None`: equal weights). Points are normalised, weights normalised to
    /// sum 1 within each set; errors name the set ([`Location::Average`])
    /// and, inside it, the point or weight.
    ///
    /// ```
    /// use sphspline::{Backend, Engine, Iteration};
    /// use sphspline::batch::AverageBatch;
    /// // Two sets of two points on S^2.
    /// let points = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 1.0];
    /// let batch = AverageBatch::from_arrays(&points, None, 2, 2, 3).unwrap();
    /// let engine = Engine::new(Backend::Auto).unwrap();
    /// let out = engine.evaluate_averages(&batch, &Iteration::default()).unwrap();
    /// out.check().unwrap();
    /// assert_eq!(out.point(1), &[0.0, 0.0, 1.0][..]);
    /// assert_eq!(out.coords().len(), 2 * 3);
    /// ```
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a length that does not match the shape
    /// or a `dim` other than 3 or 4; [`Error::Empty`] for `n = 0`; the errors
    /// of [`weighted_average`](crate::weighted_average) for bad points or
    /// weights, located at their set.
    pub fn from_arrays(
        points: &[f64],
        weights: Option<&[f64]>,
        m: usize,
        n: usize,
        dim: usize,
    ) -> Result<AverageBatch> {
        check_dim(dim)?;
        let len = shape("points", &[m, n, dim])?;
        check_len("points", points.len(), len, "m * n * dim")?;
        if let Some(w) = weights {
            check_len("weights", w.len(), len / dim, "m * n")?;
        }
        if n == 0 && m > 0 {
            return Err(Error::Empty.at(Location::Average { index: 0 }));
        }
        if m * n > MAX_INDEX {
            return Err(Error::InvalidParameter(format!(
                "batch too large: the point count exceeds {MAX_INDEX} entries"
            )));
        }
        // The requests of AverageRequest::from_arrays, made one by one: no
        // list of them is held.
        let set = |i: usize| AverageRequest {
            points: &points[i * n * dim..(i + 1) * n * dim],
            dim,
            weights: weights.map(|w| &w[i * n..(i + 1) * n]),
        };
        let taken = AverageBatch::from_sets(m, set)?;
        match taken.refused.into_iter().next() {
            Some((_, e)) => Err(e),
            None => Ok(taken.batch),
        }
    }
}

impl CurveBatch {
    /// `m` curves of `n` control points in `dim` coordinates (3 or 4) and
    /// degree `degree`, from one row-major array of `m * n * dim` numbers;
    /// `knots` has `m * (n + degree + 1)` numbers, one knot vector per row
    /// (`None`: clamped uniform). `samples` asks for evenly spaced samples
    /// or explicit parameters; the output holds curve 0's samples, then
    /// curve 1's, and so on.
    ///
    /// ```
    /// use sphspline::{Backend, Engine, Iteration, Samples};
    /// use sphspline::batch::CurveBatch;
    /// // One quadratic on S^2, sampled at t = 0, 0.5 and 1.
    /// let cps = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
    /// let batch = CurveBatch::from_arrays(&cps, 1, 3, 3, 2, None, Samples::At(&[0.0, 0.5, 1.0])).unwrap();
    /// let engine = Engine::new(Backend::Auto).unwrap();
    /// let out = engine.evaluate_curves(&batch, &Iteration::default()).unwrap();
    /// out.check().unwrap();
    /// assert_eq!(out.point(0), &[1.0, 0.0, 0.0][..]);
    /// assert_eq!(out.len(), 3);
    /// ```
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for lengths that do not match the shape
    /// (for [`Samples::At`], a length not a multiple of `m`); the errors of
    /// [`CurveBatch::push_curve`] and [`CurveBatch::push_sample`], located at
    /// their curve.
    pub fn from_arrays(
        control_points: &[f64],
        m: usize,
        n: usize,
        dim: usize,
        degree: usize,
        knots: Option<&[f64]>,
        samples: Samples,
    ) -> Result<CurveBatch> {
        check_dim(dim)?;
        let per_curve = curve_shape(control_points, m, n, dim, degree, knots)?;
        let (even, at) = match samples {
            Samples::Even(c) => (c, None),
            Samples::At(ts) => {
                if m == 0 {
                    check_len("samples", ts.len(), 0, "m * k")?;
                } else if ts.len() % m != 0 {
                    return Err(Error::InvalidParameter(format!(
                        "samples: {} numbers, not a multiple of the {m} curves (m * k)",
                        ts.len()
                    )));
                }
                (0, Some(ts))
            }
        };
        // With n = 0 the shape check holds for any m: fail before reserving
        // for m curves (the first one is empty, as push_curve would say).
        if n == 0 && m > 0 {
            return Err(Error::Empty.at(Location::Curve { index: 0 }));
        }
        let mut batch = CurveBatch::new();
        // With m = 0 the shape check holds for any n: reserve nothing for
        // curves that do not exist (n = 2^60 rows would abort).
        if m == 0 {
            return Ok(batch);
        }
        batch.curves.reserve(m);
        batch.points.reserve(m * n);
        // A degree of n or more fails in push_curve; reserve only for a valid one.
        if degree < n {
            batch.knots.reserve(m.saturating_mul(per_curve));
        }
        let mut rows: Vec<&[f64]> = Vec::with_capacity(n);
        for i in 0..m {
            rows.clear();
            rows.extend(control_points[i * n * dim..(i + 1) * n * dim].chunks_exact(dim));
            let kv = knots.map(|k| k[i * per_curve..(i + 1) * per_curve].to_vec());
            batch.push_curve(&rows, degree, kv, even)?;
        }
        if let Some(ts) = at {
            let k = ts.len().checked_div(m).unwrap_or(0);
            for i in 0..m {
                for &t in &ts[i * k..(i + 1) * k] {
                    batch
                        .push_sample(i as u32, t)
                        .map_err(|e| e.at(Location::Curve { index: i }))?;
                }
            }
        }
        Ok(batch)
    }

    /// Adds `curve` with `samples` evenly spaced samples; returns its index.
    ///
    /// ```
    /// use sphspline::{Backend, Engine, Iteration, SphereBSpline};
    /// use sphspline::batch::CurveBatch;
    /// let curve = SphereBSpline::new(&[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], 2, None).unwrap();
    /// let mut batch = CurveBatch::new();
    /// assert_eq!(batch.push_spline(&curve, 9).unwrap(), 0);
    /// let engine = Engine::new(Backend::Auto).unwrap();
    /// let out = engine.evaluate_curves(&batch, &Iteration::default()).unwrap();
    /// let direct = curve.eval(0.5).unwrap();
    /// assert!(out.point(4).iter().zip(&direct).all(|(a, b)| (a - b).abs() < 1e-14));
    /// ```
    ///
    /// # Errors
    /// As [`CurveBatch::push_curve`] (curves on `S^2` or `S^3` only).
    pub fn push_spline(&mut self, curve: &SphereBSpline, samples: usize) -> Result<u32> {
        let cps: Vec<&[f64]> = curve.control_points().collect();
        self.push_curve(
            &cps,
            curve.degree(),
            Some(curve.knots().knots().to_vec()),
            samples,
        )
    }
}

impl<'a> AverageRequest<'a> {
    /// The list of `m` point sets of `n` points in `dim` coordinates (any
    /// `dim >= 2`) held in one row-major array of `m * n * dim` numbers,
    /// with `m * n` weights (`None`: equal weights): each request borrows
    /// its rows of the arrays, nothing is copied. The sets are checked when
    /// they are averaged ([`Engine::evaluate_average_list`](crate::Engine::evaluate_average_list)),
    /// each with its own error; here only the shape.
    ///
    /// ```
    /// use sphspline::{AverageRequest, Backend, Engine, Iteration};
    /// // Two sets of two points on S^2.
    /// let points = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 1.0];
    /// let sets = AverageRequest::from_arrays(&points, None, 2, 2, 3).unwrap();
    /// assert_eq!(sets[1].points, &points[6..]);
    /// let out = Engine::new(Backend::Auto)
    ///     .unwrap()
    ///     .evaluate_average_list(&sets, &Iteration::default())
    ///     .unwrap();
    /// assert_eq!(out.averages[1].as_ref().unwrap().point[..], [0.0, 0.0, 1.0]);
    /// // A shape that does not match the numbers given is an error.
    /// assert!(AverageRequest::from_arrays(&points, None, 3, 2, 3).is_err());
    /// ```
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for lengths that do not match the shape,
    /// or a shape that overflows; [`Error::DimensionTooSmall`] for
    /// `dim < 2`; [`Error::Empty`] (at set 0) for `n = 0`.
    pub fn from_arrays(
        points: &'a [f64],
        weights: Option<&'a [f64]>,
        m: usize,
        n: usize,
        dim: usize,
    ) -> Result<Vec<AverageRequest<'a>>> {
        let len = shape("points", &[m, n, dim])?;
        check_len("points", points.len(), len, "m * n * dim")?;
        if let Some(w) = weights {
            check_len("weights", w.len(), shape("weights", &[m, n])?, "m * n")?;
        }
        if m == 0 {
            return Ok(Vec::new());
        }
        if dim < 2 {
            return Err(Error::DimensionTooSmall { found: dim });
        }
        if n == 0 {
            return Err(Error::Empty.at(Location::Average { index: 0 }));
        }
        Ok(points
            .chunks_exact(n * dim)
            .enumerate()
            .map(|(i, p)| AverageRequest {
                points: p,
                dim,
                weights: weights.map(|w| &w[i * n..(i + 1) * n]),
            })
            .collect())
    }
}

impl SphereBSpline {
    /// `m` curves of `n` control points in `dim` coordinates (any
    /// `dim >= 2`) and degree `degree`, from one row-major array of
    /// `m * n * dim` numbers; `knots` has `m * (n + degree + 1)` numbers,
    /// one knot vector per row (`None`: clamped uniform on `[0, 1]`). Each
    /// curve is built as [`SphereBSpline::new`] builds it.
    ///
    /// ```
    /// use sphspline::{Backend, CurveRequest, Engine, Iteration, Samples, SphereBSpline};
    /// // Two quadratics on S^2, three samples each.
    /// let cps = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0];
    /// let curves = SphereBSpline::from_arrays(&cps, 2, 3, 3, 2, None).unwrap();
    /// let requests: Vec<CurveRequest> =
    ///     curves.iter().map(|c| CurveRequest { curve: c, samples: Samples::Even(3) }).collect();
    /// let out = Engine::new(Backend::Auto)
    ///     .unwrap()
    ///     .evaluate_splines(&requests, &Iteration::default())
    ///     .unwrap();
    /// assert_eq!(out.curves[1].as_ref().unwrap().point(2), &[1.0, 0.0, 0.0][..]);
    /// ```
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for lengths that do not match the shape
    /// (or a shape that overflows); [`Error::DimensionTooSmall`] for
    /// `dim < 2`; the errors of [`SphereBSpline::new`], located at their
    /// curve ([`Location::Curve`]).
    pub fn from_arrays(
        control_points: &[f64],
        m: usize,
        n: usize,
        dim: usize,
        degree: usize,
        knots: Option<&[f64]>,
    ) -> Result<Vec<SphereBSpline>> {
        let per_curve = curve_shape(control_points, m, n, dim, degree, knots)?;
        if m == 0 {
            return Ok(Vec::new());
        }
        if dim < 2 {
            return Err(Error::DimensionTooSmall { found: dim });
        }
        let mut rows: Vec<&[f64]> = Vec::with_capacity(n);
        (0..m)
            .map(|i| {
                rows.clear();
                rows.extend(control_points[i * n * dim..(i + 1) * n * dim].chunks_exact(dim));
                let kv = knots.map(|k| k[i * per_curve..(i + 1) * per_curve].to_vec());
                SphereBSpline::new(&rows, degree, kv)
                    .map_err(|e| e.at(Location::Curve { index: i }))
            })
            .collect()
    }
}
