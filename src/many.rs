//! Many interpolations in parallel: a list of [`InterpolationSpec`]s, one
//! per curve with its own points, times and options (built one by one, or
//! from one flat array by [`InterpolationSpec::from_arrays`]), and
//! [`interpolate_each`], a `Result` per curve.

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::interpolate::{interpolate_flat, Interpolant, InterpolationParams};
use crate::location::Location;

/// One curve for [`interpolate_each`]: what [`interpolate`](crate::interpolate)
/// takes, with the points as one row-major array.
#[derive(Debug, Clone, PartialEq)]
pub struct InterpolationSpec<'a> {
    /// The points, `dim` coordinates each, row-major (normalised by the
    /// solver). From rows of fixed size, `rows.as_flattened()`.
    pub points: &'a [f64],
    /// Coordinates a point (at least 2).
    pub dim: usize,
    /// Their parameters (finite, strictly increasing; for a closed curve
    /// one more, the time the loop is back at its first point), or `None`
    /// for `params.parametrization`.
    pub times: Option<&'a [f64]>,
    /// This curve's options.
    pub params: InterpolationParams,
}

impl<'a> InterpolationSpec<'a> {
    /// The specs of `m` curves through `n` points each, from one row-major
    /// array of `m * n * dim` numbers; `times`, if given, `m * n` numbers
    /// (row `i` the times of curve `i`), or `m * (n + 1)` for closed curves
    /// (each row ending with the time the loop is back at its first point).
    /// Every curve takes `params`. A length that does not match the shape
    /// (or a shape that overflows) is an error naming the array.
    pub fn from_arrays(
        points: &'a [f64],
        m: usize,
        n: usize,
        dim: usize,
        times: Option<&'a [f64]>,
        params: &InterpolationParams,
    ) -> Result<Vec<Self>> {
        let check = |what: &str, got: usize, want: Option<usize>| -> Result<()> {
            match want {
                Some(w) if w == got => Ok(()),
                Some(w) => Err(Error::InvalidParameter(format!(
                    "{what}: {got} numbers, expected {w}"
                ))),
                None => Err(Error::InvalidParameter(format!(
                    "{what}: shape [{m}, {n}, {dim}] overflows the addressable size"
                ))),
            }
        };
        let want = m.checked_mul(n).and_then(|mn| mn.checked_mul(dim));
        check("points (m * n * dim)", points.len(), want)?;
        // A closed curve's times include the return to its first point.
        let per_curve = n + usize::from(params.closed);
        if let Some(ts) = times {
            let what = if params.closed {
                "times (m * (n + 1), closed)"
            } else {
                "times (m * n)"
            };
            check(what, ts.len(), m.checked_mul(per_curve))?;
        }
        if dim == 0 && m > 0 {
            return Err(Error::DimensionTooSmall { found: 0 });
        }
        Ok((0..m)
            .map(|i| InterpolationSpec {
                points: &points[i * n * dim..(i + 1) * n * dim],
                dim,
                times: times.map(|ts| &ts[i * per_curve..(i + 1) * per_curve]),
                params: params.clone(),
            })
            .collect())
    }
}

/// Interpolates curves that each have their own length, dimension, degree,
/// parameter rule or times (one [`InterpolationSpec`] each), in parallel
/// (rayon): the result of curve `i` is that of
/// [`interpolate`](crate::interpolate)`(points, times, params)`, its errors
/// located at [`Location::Curve`] `i`, so one bad curve loses nothing of the
/// others.
///
/// ```
/// use sphspline::{interpolate, interpolate_each, InterpolationParams,
///     InterpolationSpec, Location, Parametrization};
/// let h = 0.5f64.sqrt();
/// let arc = [[1.0, 0.0, 0.0], [h, h, 0.0], [0.0, 1.0, 0.0], [0.0, h, h]];
/// let keyframes = [[1.0, 0.0, 0.0, 0.0], [0.8, 0.6, 0.0, 0.0], [0.6, 0.6, 0.53, 0.0]];
/// let twice = [[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]];
/// let quadratic = InterpolationParams { degree: 2, ..Default::default() };
/// let uniform = InterpolationParams { parametrization: Parametrization::Uniform, ..Default::default() };
/// let times = [0.0, 0.3, 2.0];
/// let specs = [
///     InterpolationSpec { points: arc.as_flattened(), dim: 3, times: None, params: uniform.clone() },
///     // A repeated point without times: chord lengths cannot part them.
///     InterpolationSpec { points: twice.as_flattened(), dim: 3, times: None, params: InterpolationParams::default() },
///     // Another dimension, with keyframe times.
///     InterpolationSpec { points: keyframes.as_flattened(), dim: 4, times: Some(&times), params: quadratic.clone() },
/// ];
/// let all = interpolate_each(&specs);
/// assert_eq!(all[0], interpolate(&arc, None, &uniform).map_err(|e| e.at(Location::Curve { index: 0 })));
/// // Curve 1 fails, located there; the others are kept.
/// assert_eq!(all[1].as_ref().unwrap_err().locations()[0], &Location::Curve { index: 1 });
/// assert_eq!(all[2].as_ref().unwrap(), &interpolate(&keyframes, Some(&times), &quadratic).unwrap());
///
/// // Two curves of three points in one flat array.
/// let flat = [1.0, 0.0, 0.0, h, h, 0.0, 0.0, 1.0, 0.0,
///             1.0, 0.0, 0.0, 0.0, h, h, 0.0, 0.0, 1.0];
/// let specs = InterpolationSpec::from_arrays(&flat, 2, 3, 3, None, &quadratic).unwrap();
/// assert_eq!(interpolate_each(&specs).len(), 2);
/// ```
pub fn interpolate_each(specs: &[InterpolationSpec]) -> Vec<Result<Interpolant>> {
    specs
        .par_iter()
        .enumerate()
        .map(|(i, s)| {
            interpolate_flat(s.points, s.dim, s.times, &s.params)
                .map_err(|e| e.at(Location::Curve { index: i }))
        })
        .collect()
}
