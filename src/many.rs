//! Many interpolations in parallel: from one flat array
//! ([`interpolate_many`]), or curve by curve with their own options
//! ([`interpolate_each`]).

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::interpolate::{
    interpolate, interpolate_at, Interpolant, InterpolationParams, Parametrization,
};
use crate::location::Location;

/// How [`interpolate_many`] chooses the parameters of the points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ParamSpec<'a> {
    /// One rule for every curve (uniform, chordal, centripetal).
    Rule(Parametrization),
    /// Keyframe times: `m * n` numbers, row `i` the times of curve `i`'s
    /// points (finite, strictly increasing); `m * (n + 1)` for closed curves
    /// (each row ending with the time the loop is back at its first point).
    Times(&'a [f64]),
}

/// Interpolates `m` curves through `n` points each, from one row-major array
/// of `m * n * dim` numbers, in parallel (rayon). Each curve has its own
/// `Result`, so one bad curve does not lose the others; its errors are
/// located at [`Location::Curve`]. `opts` applies to every curve
/// (`opts.parametrization` is replaced by [`ParamSpec::Rule`]).
///
/// ```
/// use sphspline::{interpolate, interpolate_many, InterpolationParams, ParamSpec, Parametrization};
/// let h = 0.5f64.sqrt();
/// // Two curves of three points on S^2; the second has a repeated point.
/// let pts = [1.0, 0.0, 0.0, h, h, 0.0, 0.0, 1.0, 0.0,
///            1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0];
/// let opts = InterpolationParams { degree: 2, ..Default::default() };
/// let all = interpolate_many(&pts, 2, 3, 3, ParamSpec::Rule(Parametrization::Chordal), &opts);
/// assert_eq!(all.len(), 2);
/// let one = interpolate(&[[1.0, 0.0, 0.0], [h, h, 0.0], [0.0, 1.0, 0.0]], &opts).unwrap();
/// assert_eq!(all[0].as_ref().unwrap().curve, one.curve);
/// assert!(all[1].is_err());
/// ```
///
/// A length that does not match the shape is an error for every curve.
pub fn interpolate_many(
    points: &[f64],
    m: usize,
    n: usize,
    dim: usize,
    params: ParamSpec,
    opts: &InterpolationParams,
) -> Vec<Result<Interpolant>> {
    let shape_error = |what: &str, got: usize, want: Option<usize>| -> Option<Error> {
        match want {
            Some(w) if w == got => None,
            Some(w) => Some(Error::InvalidParameter(format!(
                "{what}: {got} numbers, expected {w}"
            ))),
            None => Some(Error::InvalidParameter(format!(
                "{what}: shape [{m}, {n}, {dim}] overflows the addressable size"
            ))),
        }
    };
    let want = m.checked_mul(n).and_then(|mn| mn.checked_mul(dim));
    let mut bad = shape_error("points (m * n * dim)", points.len(), want);
    // A closed curve's times include the return to its first point.
    let per_curve = n + usize::from(opts.closed);
    if let (None, ParamSpec::Times(ts)) = (&bad, params) {
        let what = if opts.closed {
            "times (m * (n + 1), closed)"
        } else {
            "times (m * n)"
        };
        bad = shape_error(what, ts.len(), m.checked_mul(per_curve));
    }
    if dim == 0 && bad.is_none() {
        bad = Some(Error::DimensionTooSmall { found: 0 });
    }
    if let Some(e) = bad {
        return (0..m)
            .map(|i| Err(e.clone().at(Location::Curve { index: i })))
            .collect();
    }
    let opts = match params {
        ParamSpec::Rule(p) => InterpolationParams {
            parametrization: p,
            ..opts.clone()
        },
        ParamSpec::Times(_) => opts.clone(),
    };
    (0..m)
        .into_par_iter()
        .map(|i| {
            let rows: Vec<&[f64]> = points[i * n * dim..(i + 1) * n * dim]
                .chunks_exact(dim)
                .collect();
            match params {
                ParamSpec::Rule(_) => interpolate(&rows, &opts),
                ParamSpec::Times(ts) => {
                    interpolate_at(&rows, &ts[i * per_curve..(i + 1) * per_curve], &opts)
                }
            }
            .map_err(|e| e.at(Location::Curve { index: i }))
        })
        .collect()
}

/// One curve for [`interpolate_each`]: the points it passes through, their
/// parameters (keyframe times as for [`interpolate_at`], or `None` for
/// `params.parametrization`), and its own options (degree, parametrization,
/// closed, tolerances).
#[derive(Debug, Clone, PartialEq)]
pub struct InterpolationSpec<'a, P> {
    /// The points, each a vector of the curve's dimension (normalised by the
    /// solver).
    pub points: &'a [P],
    /// Their parameters (finite, strictly increasing; for a closed curve
    /// one more, the time the loop is back at its first point), or `None`.
    pub times: Option<&'a [f64]>,
    /// This curve's options.
    pub params: InterpolationParams,
}

/// Interpolates curves that each have their own length, dimension, degree,
/// parameter rule or times (one [`InterpolationSpec`] each), in parallel
/// (rayon): the result of curve `i` is that of
/// [`interpolate_at`]`(points, times, params)` (or [`interpolate`] without
/// times), its errors located at [`Location::Curve`] `i`, so one bad curve
/// loses nothing of the others. For `m` curves of one shape in one flat
/// array, see [`interpolate_many`].
///
/// ```
/// use sphspline::{interpolate, interpolate_at, interpolate_each, InterpolationParams,
///     InterpolationSpec, Location, Parametrization};
/// let h = 0.5f64.sqrt();
/// let arc = [[1.0, 0.0, 0.0], [h, h, 0.0], [0.0, 1.0, 0.0], [0.0, h, h]];
/// let keyframes = [[1.0, 0.0, 0.0, 0.0], [0.8, 0.6, 0.0, 0.0], [0.6, 0.6, 0.53, 0.0]];
/// let twice = [[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]];
/// let quadratic = InterpolationParams { degree: 2, ..Default::default() };
/// let uniform = InterpolationParams { parametrization: Parametrization::Uniform, ..Default::default() };
/// let times = [0.0, 0.3, 2.0];
/// let specs = [
///     InterpolationSpec { points: &arc[..], times: None, params: uniform.clone() },
///     InterpolationSpec { points: &twice[..], times: None, params: InterpolationParams::default() },
/// ];
/// let all = interpolate_each(&specs);
/// assert_eq!(all[0], interpolate(&arc, &uniform).map_err(|e| e.at(Location::Curve { index: 0 })));
/// // A repeated point: curve 1 fails, located there; curve 0 is kept.
/// assert_eq!(all[1].as_ref().unwrap_err().locations()[0], &Location::Curve { index: 1 });
/// // Curves of different dimensions, with keyframe times.
/// let on_s3 = [InterpolationSpec { points: &keyframes[..], times: Some(&times[..]), params: quadratic.clone() }];
/// let one = interpolate_each(&on_s3).remove(0).unwrap();
/// assert_eq!(one, interpolate_at(&keyframes, &times, &quadratic).unwrap());
/// ```
pub fn interpolate_each<P: AsRef<[f64]> + Sync>(
    specs: &[InterpolationSpec<P>],
) -> Vec<Result<Interpolant>> {
    specs
        .par_iter()
        .enumerate()
        .map(|(i, s)| {
            match s.times {
                Some(ts) => interpolate_at(s.points, ts, &s.params),
                None => interpolate(s.points, &s.params),
            }
            .map_err(|e| e.at(Location::Curve { index: i }))
        })
        .collect()
}
