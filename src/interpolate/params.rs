//! Parameters of the points along a curve and what is built on them: the
//! parametrisations, the one check of times given by the caller, knots by
//! averaging and the collocation matrix `A_ij = N_j(t_i)`.

use crate::bspline::{basis_funs, find_span, KnotVector};
use crate::error::{Error, Result};
use crate::linalg::BandedLu;
use crate::sphere::angle;

/// How the parameters `t_i` of the interpolated points are chosen.
///
/// ```
/// use sphspline::{interpolate, InterpolationParams, Parametrization};
/// // Points at 0, 30 and 90 degrees along the equator: steps of 30 and 60 degrees.
/// let deg = |a: f64| [a.to_radians().cos(), a.to_radians().sin(), 0.0];
/// let keys = [deg(0.0), deg(30.0), deg(90.0)];
/// let t = |parametrization| {
///     let p = InterpolationParams { parametrization, ..Default::default() };
///     interpolate(&keys, None, &p).map(|i| i.params[1])
/// };
/// assert_eq!(t(Parametrization::Uniform)?, 0.5);
/// assert!((t(Parametrization::Chordal)? - 1.0 / 3.0).abs() < 1e-15); // 30 / 90
/// assert!((t(Parametrization::Centripetal)? - 1.0 / (1.0 + 2f64.sqrt())).abs() < 1e-15);
/// # Ok::<(), sphspline::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub enum Parametrization {
    /// `t_i = i / n`.
    Uniform,
    /// Cumulative geodesic (chord) length, normalised to `[0, 1]`.
    #[default]
    Chordal,
    /// Cumulative square root of the geodesic length, normalised to `[0, 1]`.
    Centripetal,
}

impl Parametrization {
    /// Lower-case name (`"uniform"`, `"chordal"`, `"centripetal"`).
    pub fn name(self) -> &'static str {
        match self {
            Parametrization::Uniform => "uniform",
            Parametrization::Chordal => "chordal",
            Parametrization::Centripetal => "centripetal",
        }
    }
}

/// Consecutive interpolation points closer than this many radians are the
/// same point: rounding alone (normalising, then measuring the angle)
/// leaves copies of one point a few `1e-16` apart. Chord-length and
/// centripetal parameters refuse them ([`Error::DuplicatePoints`]); uniform
/// parameters and keyframe times take them as a hold.
pub const DUPLICATE_ANGLE: f64 = 8.0 * f64::EPSILON;

/// The parameters `t_0..t_n` of `points` (unit vectors, flat) under a
/// parametrisation. Consecutive equal points (less than
/// [`DUPLICATE_ANGLE`] apart) are an error for chord-length and
/// centripetal parameters (they would share one parameter); uniform
/// parameters take them (the curve passes through the point twice).
pub fn parameters(points: &[f64], dim: usize, kind: Parametrization) -> Result<Vec<f64>> {
    parameters_of(points, dim, kind, true)
}

/// [`parameters`] that give consecutive equal points equal parameters
/// instead of refusing them (a fit's data may repeat a point).
pub(crate) fn parameters_with_repeats(
    points: &[f64],
    dim: usize,
    kind: Parametrization,
) -> Vec<f64> {
    parameters_of(points, dim, kind, false).unwrap_or_default()
}

/// The parameters of [`parameters`], cumulative steps normalised to
/// `[0, 1]`; with `refuse_repeats`, consecutive points less than
/// [`DUPLICATE_ANGLE`] apart are [`Error::DuplicatePoints`] for chord-length
/// and centripetal parameters (the only error).
fn parameters_of(
    points: &[f64],
    dim: usize,
    kind: Parametrization,
    refuse_repeats: bool,
) -> Result<Vec<f64>> {
    let pts: Vec<&[f64]> = points.chunks_exact(dim).collect();
    let mut t = Vec::with_capacity(pts.len());
    t.push(0.0);
    for i in 1..pts.len() {
        let step = match kind {
            Parametrization::Uniform => 1.0,
            Parametrization::Chordal | Parametrization::Centripetal => {
                let d = angle(pts[i - 1], pts[i]);
                if refuse_repeats && d < DUPLICATE_ANGLE {
                    return Err(Error::DuplicatePoints { index: i - 1 });
                }
                match kind {
                    Parametrization::Chordal => d,
                    _ => d.sqrt(),
                }
            }
        };
        t.push(t[i - 1] + step);
    }
    let total = *t.last().unwrap_or(&0.0);
    if total > 0.0 {
        t.iter_mut().for_each(|x| *x /= total);
        if let Some(last) = t.last_mut() {
            *last = 1.0;
        }
    }
    Ok(t)
}

/// Knots by averaging (Piegl & Tiller eq. 9.8) for parameters `t` and degree `k`.
pub fn averaged_knots(t: &[f64], k: usize) -> Vec<f64> {
    let n = t.len() - 1;
    let mut u = vec![t[0]; k + 1];
    for j in 1..=n.saturating_sub(k) {
        u.push(t[j..j + k].iter().sum::<f64>() / k as f64);
    }
    u.extend(std::iter::repeat_n(t[n], k + 1));
    u
}

/// How given times must grow (see [`check_times`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum TimeOrder {
    /// Strictly increasing: an interpolation's keyframe times (two keys at
    /// one time would be two points at one parameter).
    Increasing,
    /// Non-decreasing: a fit's data times (repeated measurements at one
    /// time are data like any other).
    NonDecreasing,
}

/// The one check of times given by the caller for `points` points:
/// `want` of them ([`Error::TimesMismatch`] otherwise), finite
/// ([`Error::InvalidParams`] at the first that is not), and growing as
/// `order` says: [`Error::InvalidParams`] at the first that does not
/// increase, or [`Error::DecreasingTime`] (with both values) at the first
/// that decreases.
pub(crate) fn check_times(ts: &[f64], points: usize, want: usize, order: TimeOrder) -> Result<()> {
    if ts.len() != want {
        return Err(Error::TimesMismatch {
            points,
            times: ts.len(),
            closed: want != points,
        });
    }
    if let Some(i) = ts.iter().position(|x| !x.is_finite()) {
        return Err(Error::InvalidParams { index: i });
    }
    match order {
        TimeOrder::Increasing => {
            if let Some(i) = ts.windows(2).position(|w| !(w[1] > w[0])) {
                return Err(Error::InvalidParams { index: i + 1 });
            }
        }
        TimeOrder::NonDecreasing => {
            if let Some(i) = ts.windows(2).position(|w| w[1] < w[0]) {
                return Err(Error::DecreasingTime {
                    index: i + 1,
                    value: ts[i + 1],
                    previous: ts[i],
                });
            }
        }
    }
    Ok(())
}

/// Why the collocation matrix is singular at row `r`: the parameters are
/// finite and increasing (checked before), but some neighbours lie closer
/// than `f64` resolves against the whole span (`[0, 1, 1e300]`: 0 and 1
/// are one point at that scale), so two rows of the matrix coincide.
fn singular_collocation(t: &[f64], r: usize) -> Error {
    let span = t.last().copied().unwrap_or(0.0) - t.first().copied().unwrap_or(0.0);
    let (gap, i) = t
        .windows(2)
        .enumerate()
        .map(|(i, w)| (w[1] - w[0], i))
        .fold((f64::INFINITY, r), |a, b| if b.0 < a.0 { b } else { a });
    Error::InvalidParameter(format!(
        "the parameters are too unevenly spaced to interpolate (the collocation matrix is \
         singular at row {r}): they span {span:e}, but parameters {i} and {} are only {gap:e} \
         apart, a ratio of {:.1e}, below what f64 resolves; rescale or respace the parameters",
        i + 1,
        gap / span
    ))
}

/// The collocation matrix `A_ij = N_j(t_i)` at the parameters `t`,
/// LU-factored without pivoting ([`BandedLu`]; it is totally positive).
/// Averaged knots put `t_i` in the support of `N_i`, so the bandwidth is
/// the degree.
pub(super) fn collocation(t: &[f64], knots: &KnotVector) -> Result<BandedLu> {
    let n = t.len();
    let k = knots.degree();
    let w = 2 * k + 1;
    let mut band = vec![0.0; n * w];
    let mut vals = vec![0.0; k + 1];
    for (i, &ti) in t.iter().enumerate() {
        let s = find_span(knots.knots(), k, n, ti);
        basis_funs(knots.knots(), k, s, ti, &mut vals);
        for (c, &v) in vals.iter().enumerate() {
            let j = s - k + c;
            if j + k < i || j > i + k {
                if v != 0.0 {
                    return Err(Error::InvalidKnots(format!(
                        "parameter {i} lies outside the support of basis function {i}"
                    )));
                }
                continue;
            }
            band[i * w + (j + k - i)] = v;
        }
    }
    BandedLu::factor(n, k, band).map_err(|r| singular_collocation(t, r))
}
