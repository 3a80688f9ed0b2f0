//! Many interpolations from one flat array, in parallel.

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
