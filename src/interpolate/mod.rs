//! Interpolating B-spline curves on the sphere: control points chosen so that
//! the curve passes through given points `c_0..c_n` at parameters
//! `t_0 < ... < t_n`.
//!
//! - Parameters: uniform (`t_i = i / n`), chord length (cumulative geodesic
//!   distance, normalised to `[0, 1]`), centripetal (cumulative square root of
//!   the distance), or given by the caller (keyframe times).
//! - Knots by averaging (Piegl & Tiller eq. 9.8): clamped ends and
//!   `u_(j+k) = (t_j + ... + t_(j+k-1)) / k`, which keeps the collocation
//!   matrix `A_ij = N_j(t_i)` non-singular (Schoenberg-Whitney) for every
//!   parametrisation.
//! - Solve `s(t_i) = c_i`. Both iterations evaluate `s(t_i)` and the tangent
//!   residuals `e_i = l_(s(t_i))(c_i)`, then move the control points along
//!   their tangent planes:
//!   - [`Solver::FixedPoint`], the talk's linear-rate iteration,
//!     `p_i <- exp_(p_i)(e_i)`;
//!   - [`Solver::Collocation`], `p_j <- exp_(p_j)(x_j)` with `A x = e`
//!     solved by banded LU (`A_ij = N_j(t_i)`): exact in the flat limit, a
//!     linear rate set by the curvature elsewhere;
//!   - [`Solver::Newton`] (default), Newton's method with the exact Jacobian
//!     of the averages (see `newton_step`), block banded and solved by block
//!     LU on fixed-size `(d+1) x (d+1)` blocks: quadratic convergence, about
//!     3 iterations where the collocation step takes 13 to 22 and the fixed
//!     point about 130, and the fastest of the three (measured in
//!     `benches/interpolation.rs`; `BENCHMARKS.md`). Its first steps
//!     (`direct_newton`) solve the interpolation conditions themselves,
//!     `F_i = sum_j N_j(t_i) l_(c_i)(p_j) = 0` (each target a critical point
//!     of its averaged squared distance), with the same matrix evaluated at
//!     the targets: no average is solved until one round of them verifies
//!     the last step. Where that round finds a miss, the steps go on from
//!     the curve points it computed; when the last two misses multiply to
//!     far below the tolerance, the next step reuses the last factored
//!     Jacobian (a chord step, `chord_step`).
//!
//!   The collocation and Newton iterations start from the normalised
//!   Euclidean interpolant `A^(-1) c` (or from the points themselves where
//!   that start has a span with no open hemisphere). On wide curves a full
//!   step can overshoot, even cycle: a step that does not lower the largest
//!   miss is retried at half length (each try counts as an iteration).
//!
//! The residual reported is the largest miss `max_i theta(s(t_i), c_i)` in
//! radians.
//!
//! Every curve returned has been checked as a user evaluates it
//! (`classic::verify`): evaluated afresh at each `t_i`, within the
//! tolerance of `c_i`; and between the points, each knot span's `k + 1`
//! control points clear the edge of an open hemisphere by [`EDGE_MARGIN`]
//! (so every average of the span is defined and well conditioned), or by
//! a tenth of it and the span, evaluated alone at 8 interior parameters,
//! converges at each. A classic curve that fails the check counts as not
//! existing ([`Error::Infeasible`] at the point nearest the failure):
//! `refine = never` reports it, `auto` refines.
//!
//! # Files
//!
//! `options.rs` (what a call asks for and returns), `params.rs`
//! (parametrisations, the times check, averaged knots, the collocation
//! matrix), `classic.rs` (the open solver loop, verification, failures
//! named), `newton.rs` (the Newton and chord steps), `closed.rs` (closed
//! curves), `refine.rs` (refined interpolation).

mod classic;
mod closed;
mod newton;
mod options;
mod params;
mod refine;

// The paths the `test-support` feature opens (`sphspline::interpolate::..`),
// as before the split; the crate itself uses only some of them.
#[allow(unused_imports)]
pub use classic::EDGE_MARGIN;
pub use options::{
    Construction, Interpolant, InterpolationParams, Refine, Solver, ANTIPODAL_ANGLE,
    DEFAULT_INTERPOLATION_TOLERANCE, REFINE_STEP,
};
#[allow(unused_imports)]
pub use params::{averaged_knots, parameters, Parametrization, DUPLICATE_ANGLE};
pub(crate) use params::{check_times, parameters_with_repeats, TimeOrder};

use classic::{interpolate_open, refinable, refinement_advice, verify};
use closed::{closed_times, interpolate_closed};
use refine::interpolate_refined;

use crate::bspline::KnotVector;
use crate::curve::{prepare_points, SphereBSpline};
use crate::error::{Error, Result};
use crate::location::Location;

/// The curve through `points[i]` at parameters `t_i`: the given `times`
/// (finite, strictly increasing; keyframe times, say) or, without them,
/// parameters from `params.parametrization`. See the module docs. (The same
/// shape as [`fit`](crate::fit): points, optional times, options.)
///
/// With `params.closed` the curve is a loop through the points and back to
/// the first (a closed [`SphereBSpline`], see [`SphereBSpline::closed`]):
/// the parametrization includes the closing segment, and `times` has one
/// more entry than `points`, the time the loop is back at the first point
/// (the period is `times[n] - times[0]`). The knots are periodic (at the
/// parameters for odd degree, half-way between them for even degree, so
/// the domain then starts half a step before `t_0`), and the collocation
/// system is cyclic, solved densely (`O(n^3)` per step).
/// Refinement ([`Refine`]) works on loops as on open curves: points of the
/// auxiliary curve (continued around the loop) go into every wide
/// interval, the closing one included, and the closed solver interpolates
/// them all, so the refined loop is as smooth at the seam as elsewhere.
///
/// For many curves in parallel, each with its own `Result`, see
/// [`interpolate_each`](crate::interpolate_each).
///
/// ```
/// use sphspline::{interpolate, InterpolationParams};
/// let h = 0.5f64.sqrt();
/// let keys = [[1.0, 0.0, 0.0], [h, h, 0.0], [0.0, 1.0, 0.0], [0.0, h, h]];
/// // Chord-length parameters (the default rule), then keyframe times.
/// let by_rule = interpolate(&keys, None, &InterpolationParams::default()).unwrap();
/// let at_times = interpolate(&keys, Some(&[0.0, 1.0, 2.5, 3.0]), &InterpolationParams::default()).unwrap();
/// assert_eq!(at_times.params, [0.0, 1.0, 2.5, 3.0]);
/// for (c, t) in [(&by_rule, 0.0), (&at_times, 2.5)] {
///     let k = if t == 0.0 { 0 } else { 2 };
///     let p = c.curve.eval(t).unwrap();
///     let miss: f64 = p.iter().zip(&keys[k]).map(|(a, b)| (a - b).powi(2)).sum();
///     assert!(miss.sqrt() < 1e-13);
/// }
/// ```
pub fn interpolate<P: AsRef<[f64]>>(
    points: &[P],
    times: Option<&[f64]>,
    params: &InterpolationParams,
) -> Result<Interpolant> {
    check_params(params)?;
    let (dim, flat) = prepare_points(points)?;
    interpolate_prepared(dim, flat, times, params)
}

/// [`interpolate`] of points given as one row-major array of `dim`
/// coordinates each (normalised and checked here as there).
pub(crate) fn interpolate_flat(
    points: &[f64],
    dim: usize,
    times: Option<&[f64]>,
    params: &InterpolationParams,
) -> Result<Interpolant> {
    check_params(params)?;
    let (dim, flat) = crate::curve::prepare_flat_points(points, dim)?;
    interpolate_prepared(dim, flat, times, params)
}

/// The options' own checks, made before the points are read.
fn check_params(params: &InterpolationParams) -> Result<()> {
    params.average.check()?;
    if !(params.tolerance.is_finite() && params.tolerance > 0.0) || params.max_iterations == 0 {
        return Err(Error::InvalidParameter(format!(
            "interpolation tolerance must be positive and finite (got {}) and max_iterations at least 1",
            params.tolerance
        )));
    }
    if params.degree == 0 {
        // The averaged knots of degree 0 divide by the degree (0/0): refused
        // here with the reason, not as a knot that is not a number.
        return Err(Error::InvalidParameter(
            "interpolation needs degree 1 or more (a curve of degree 0 is a step function: it \
             jumps between its control points and passes through none of the points between)"
                .into(),
        ));
    }
    Ok(())
}

/// [`interpolate`] of points already normalised (`flat`, `dim` each).
fn interpolate_prepared(
    dim: usize,
    flat: Vec<f64>,
    times: Option<&[f64]>,
    params: &InterpolationParams,
) -> Result<Interpolant> {
    let count = flat.len() / dim;
    if count < 2 {
        return Err(Error::InvalidParameter(format!(
            "interpolation needs at least 2 points, got {count}"
        )));
    }
    let keys = || flat.chunks_exact(dim).map(|p| p.to_vec()).collect();
    let mut t = if params.closed {
        closed_times(&flat, dim, times, params)?
    } else {
        match times {
            Some(ts) => {
                check_times(ts, count, count, TimeOrder::Increasing)?;
                ts.to_vec()
            }
            None => parameters(&flat, dim, params.parametrization)?,
        }
    };
    if !params.closed && flat.chunks_exact(dim).all(|p| p == &flat[..dim]) {
        // One point throughout (a constant attitude): every control point is
        // that point, and the average of copies of one point is that point.
        let degree = params.degree.min(count - 1);
        let knots = KnotVector::new(averaged_knots(&t, degree), degree, count)?;
        let curve = SphereBSpline::from_parts(dim, flat.clone(), knots)
            .map_err(|e| e.at(Location::InterpolatingCurve))?;
        return Ok(Interpolant {
            curve,
            params: t,
            points: keys(),
            requested_degree: params.degree,
            iterations: 0,
            residual: 0.0,
            construction: Construction::Classic,
        });
    }
    let ((curve, iterations, residual), construction) = construct(
        params.refine,
        || {
            let built = if params.closed {
                interpolate_closed(&flat, dim, &t, params)?
            } else {
                interpolate_open(&flat, dim, &t, params)?
            };
            verify(&built.0, &flat, &t[..count], params)?;
            Ok(built)
        },
        || interpolate_refined(&flat, dim, &t, params.closed, params),
    )?;
    // A loop's last time (back at the first point) is not a point's.
    t.truncate(count);
    Ok(Interpolant {
        curve,
        params: t,
        points: keys(),
        requested_degree: params.degree,
        iterations,
        residual,
        construction,
    })
}

/// A curve, the solver's iterations and its largest miss.
type Built = (SphereBSpline, usize, f64);

/// The curve `refine` asks for, open or closed alike: `classic` (the
/// classic interpolant, verified), `refined` (the refined one), or with
/// [`Refine::Auto`] the classic one where it exists and the refined one
/// where its failure is one refinement mends ([`refinable`]).
fn construct(
    refine: Refine,
    classic: impl FnOnce() -> Result<Built>,
    refined: impl FnOnce() -> Result<Built>,
) -> Result<(Built, Construction)> {
    match refine {
        Refine::Never => Ok((
            classic().map_err(|e| refinement_advice(e, true))?,
            Construction::Classic,
        )),
        Refine::Always => Ok((refined()?, Construction::Refined)),
        Refine::Auto => match classic() {
            Ok(built) => Ok((built, Construction::Classic)),
            Err(e) if refinable(&e) => {
                let built = refined().map_err(|r| {
                    // The input's own fault (antipodal neighbours, the
                    // closing pair of a loop included, or parameters too
                    // uneven to subdivide) is the answer; otherwise the
                    // classic failure, which names a key (the refined
                    // one's points are not the caller's).
                    if matches!(r.root(), Error::AntipodalPoints { .. })
                        || matches!(r, Error::InvalidParameter(_))
                    {
                        r
                    } else {
                        refinement_advice(e, false)
                    }
                })?;
                Ok((built, Construction::Refined))
            }
            Err(e) => Err(e),
        },
    }
}
