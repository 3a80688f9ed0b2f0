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

use crate::average::{factor_apply, Angle, AngleCarry, AverageParams};
use crate::bspline::{basis_funs, find_span, KnotVector};
use crate::curve::{prepare_points, SampleKernel, SampleScratch, SphereBSpline};
use crate::dim::{dispatch_dim, Dim};
use crate::location::Location;
use crate::error::{Error, Result};
use crate::sphere::{angle, atan2_nonneg, cos_sinc, dot, log_map, norm, slerp};

/// How the parameters `t_i` of the interpolated points are chosen.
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

/// The iteration that solves for the control points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub enum Solver {
    /// Buss & Fillmore's iteration: each control point moves by its own
    /// point's residual. Linear rate, set by the diagonal dominance of `A`.
    FixedPoint,
    /// Residuals pulled back through the collocation matrix (banded LU):
    /// a quasi-Newton step exact in the flat limit.
    Collocation,
    /// Newton's method on `s(t_i) = c_i`, with the exact Jacobian of the
    /// averages (implicit function theorem) in block-banded form.
    #[default]
    Newton,
}

/// Whether an interpolation may use more control points than points.
///
/// The classic interpolant (one control point per point, knots by
/// averaging) does not exist for every point sequence: a cubic's four
/// control points of a span must lie in one open hemisphere, which
/// neighbours far apart (75 degrees on `S^3`, 150 degrees of rotation) rule
/// out. A refined interpolant inserts points between the given ones, taken
/// from an auxiliary smooth curve through them (a spherical Catmull-Rom
/// curve, see [`interpolate`]), until consecutive points are at most
/// [`REFINE_STEP`] apart, and interpolates them all classically: still a
/// B-spline curve of spherical averages (`C^(k-1)`, simple knots), through
/// every given point to the tolerance, with more control points than points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub enum Refine {
    /// The classic interpolant when it exists (and evaluates soundly, see
    /// [`interpolate`]), else a refined one.
    #[default]
    Auto,
    /// Only the classic interpolant; [`Error::Infeasible`] when it does not
    /// exist.
    Never,
    /// Always a refined interpolant.
    Always,
}

impl Refine {
    /// Lower-case name (`"auto"`, `"never"`, `"always"`).
    pub fn name(self) -> &'static str {
        match self {
            Refine::Auto => "auto",
            Refine::Never => "never",
            Refine::Always => "always",
        }
    }
}

/// The construction that built an [`Interpolant`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Construction {
    /// One control point per interpolated point (Buss & Fillmore's).
    Classic,
    /// More control points than points: extra points from an auxiliary
    /// curve between far-apart ones (see [`Refine`]).
    Refined,
}

impl Construction {
    /// Lower-case name (`"classic"`, `"refined"`).
    pub fn name(self) -> &'static str {
        match self {
            Construction::Classic => "classic",
            Construction::Refined => "refined",
        }
    }
}

/// Largest angle, in radians, between consecutive points that a refined
/// interpolation interpolates (the given points and those it inserts):
/// about 29 degrees, a spacing at which the classic interpolant of a
/// smooth curve's points exists comfortably (its failures start near 45
/// degrees on `S^3`).
pub const REFINE_STEP: f64 = 0.5;

/// Rounds of refinement tried, each halving the spacing of the last.
const REFINE_ROUNDS: usize = 3;

/// Consecutive points within this many radians of antipodal have no
/// shortest arc between them ([`Error::AntipodalPoints`]).
pub const ANTIPODAL_ANGLE: f64 = 1e-9;

/// Default largest miss `max_i theta(s(t_i), c_i)`, in radians.
pub const DEFAULT_INTERPOLATION_TOLERANCE: f64 = 1e-14;

/// Knobs of the interpolation.
#[derive(Debug, Clone, PartialEq)]
pub struct InterpolationParams {
    /// Degree wanted (lowered to `n` when there are only `n + 1` points).
    pub degree: usize,
    /// How parameters are chosen when none are given.
    pub parametrization: Parametrization,
    /// Stop when every point is missed by at most this many radians.
    pub tolerance: f64,
    /// Give up after this many solver iterations.
    pub max_iterations: usize,
    /// The iteration used.
    pub solver: Solver,
    /// Parameters of the averages evaluated inside (tolerance, algorithm).
    pub average: AverageParams,
    /// A closed curve (a loop back to the first point): periodic knots, the
    /// collocation system cyclic (see [`interpolate`]).
    pub closed: bool,
    /// Whether more control points than points may be used (see [`Refine`]).
    pub refine: Refine,
}

impl Default for InterpolationParams {
    fn default() -> Self {
        InterpolationParams {
            degree: 3,
            parametrization: Parametrization::Chordal,
            tolerance: DEFAULT_INTERPOLATION_TOLERANCE,
            max_iterations: 500,
            solver: Solver::Newton,
            average: AverageParams::default(),
            closed: false,
            refine: Refine::Auto,
        }
    }
}

/// An interpolating curve and how it was found.
#[derive(Debug, Clone, PartialEq)]
pub struct Interpolant {
    /// The curve; `curve.eval(params[i])` is `points[i]` to within `residual`.
    pub curve: SphereBSpline,
    /// The parameter `t_i` of each interpolated point.
    pub params: Vec<f64>,
    /// The interpolated points, normalised.
    pub points: Vec<Vec<f64>>,
    /// The degree asked for; `curve.degree()` is lower when there were too
    /// few points for it.
    pub requested_degree: usize,
    /// Solver iterations taken.
    pub iterations: usize,
    /// Largest miss `max_i theta(s(t_i), c_i)`, radians.
    pub residual: f64,
    /// Which construction built the curve (`curve.len()` control points:
    /// as many as points when [`Construction::Classic`], more when
    /// [`Construction::Refined`]).
    pub construction: Construction,
}

impl Interpolant {
    /// Whether the degree was lowered because there were too few points.
    pub fn degree_lowered(&self) -> bool {
        self.curve.degree() < self.requested_degree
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
    let pts: Vec<&[f64]> = points.chunks_exact(dim).collect();
    let mut t = Vec::with_capacity(pts.len());
    t.push(0.0);
    for i in 1..pts.len() {
        let step = match kind {
            Parametrization::Uniform => 1.0,
            Parametrization::Chordal | Parametrization::Centripetal => {
                let d = angle(pts[i - 1], pts[i]);
                if d < DUPLICATE_ANGLE {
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

/// The curve through `points` with parameters from `params.parametrization`.
/// See the module docs.
///
/// With `params.closed` the curve is a loop through the points and back to
/// the first (a closed [`SphereBSpline`], see [`SphereBSpline::closed`]):
/// the parametrization includes the closing segment, the knots are
/// periodic (at the parameters for odd degree, half-way between them for
/// even degree, so the domain then starts half a step before `t_0`), and
/// the collocation system is cyclic, solved densely (`O(n^3)` per step).
pub fn interpolate<P: AsRef<[f64]>>(
    points: &[P],
    params: &InterpolationParams,
) -> Result<Interpolant> {
    interpolate_impl(points, None, params)
}

/// The curve through `points[i]` at the given parameters `times[i]` (finite,
/// strictly increasing; for example keyframe times). With `params.closed`,
/// `times` has one more entry than `points`: the time the loop is back at
/// the first point (the period is `times[n] - times[0]`).
pub fn interpolate_at<P: AsRef<[f64]>>(
    points: &[P],
    times: &[f64],
    params: &InterpolationParams,
) -> Result<Interpolant> {
    interpolate_impl(points, Some(times), params)
}

fn interpolate_impl<P: AsRef<[f64]>>(
    points: &[P],
    times: Option<&[f64]>,
    params: &InterpolationParams,
) -> Result<Interpolant> {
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
    let (dim, flat) = prepare_points(points)?;
    let count = flat.len() / dim;
    if count < 2 {
        return Err(Error::InvalidParameter(format!(
            "interpolation needs at least 2 points, got {count}"
        )));
    }
    if params.closed {
        if params.refine == Refine::Always {
            return Err(Error::InvalidParameter(
                "refine = always is for open curves: a closed curve is interpolated classically \
                 (refine auto or never)"
                    .into(),
            ));
        }
        return interpolate_closed(flat, dim, times, params);
    }
    let t = match times {
        Some(ts) => {
            check_times(ts, count, count)?;
            ts.to_vec()
        }
        None => parameters(&flat, dim, params.parametrization)?,
    };
    let keys = || flat.chunks_exact(dim).map(|p| p.to_vec()).collect();
    if flat.chunks_exact(dim).all(|p| p == &flat[..dim]) {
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
    let classic = || -> Result<(SphereBSpline, usize, f64)> {
        let (curve, iterations, residual) = interpolate_open(&flat, dim, &t, params)?;
        verify_keys(&curve, &flat, &t, params)?;
        Ok((curve, iterations, residual))
    };
    let (curve, iterations, residual, construction) = match params.refine {
        Refine::Never => {
            let (c, i, r) = classic().map_err(|e| refinement_advice(e, true))?;
            (c, i, r, Construction::Classic)
        }
        Refine::Always => {
            let (c, i, r) = interpolate_refined(&flat, dim, &t, params)?;
            (c, i, r, Construction::Refined)
        }
        Refine::Auto => match classic() {
            Ok((c, i, r)) => (c, i, r, Construction::Classic),
            Err(e) if refinable(&e) => {
                let (c, i, r) = interpolate_refined(&flat, dim, &t, params).map_err(|r| {
                    // The input's own fault (antipodal neighbours) is the
                    // answer; otherwise the classic failure, which names a
                    // key (the refined one's points are not the caller's).
                    if matches!(r.root(), Error::AntipodalPoints { .. }) {
                        r
                    } else {
                        refinement_advice(e, false)
                    }
                })?;
                (c, i, r, Construction::Refined)
            }
            Err(e) => return Err(e),
        },
    };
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

/// The classic open interpolant through `flat` (unit points) at `t`: one
/// control point per point, knots by averaging. Returns the curve, the
/// solver's iterations and its largest miss.
fn interpolate_open(
    flat: &[f64],
    dim: usize,
    t: &[f64],
    params: &InterpolationParams,
) -> Result<(SphereBSpline, usize, f64)> {
    let count = t.len();
    let degree = params.degree.min(count - 1);
    let knots = KnotVector::new(averaged_knots(t, degree), degree, count)?;
    let mut ctrl = Vec::new();
    let (iterations, residual) =
        dispatch_dim!(dim, |d| solve_control_points(d, flat, t, &knots, params, &mut ctrl))
            .map_err(|e| infeasible_or(e, &ctrl, dim, t, &knots))
            .map_err(|e| locate_miss(e, flat, &ctrl, t, &knots))?;
    // The solver only evaluates the curve at the t_i; a span in between can
    // still blend points with no open hemisphere (two antipodal points, for
    // example, interpolated at t = 0 and 1 by weights 1 and 0).
    let curve =
        SphereBSpline::from_parts(dim, ctrl, knots).map_err(|e| e.at(Location::InterpolatingCurve))?;
    Ok((curve, iterations, residual))
}

/// A bare [`Error::NoConvergence`] of the solver (the iteration cap) located
/// at the point its last control points miss most (the first point whose
/// average fails, if one does), so that the error names its item; other
/// errors unchanged.
fn locate_miss(e: Error, flat: &[f64], ctrl: &[f64], t: &[f64], knots: &KnotVector) -> Error {
    let Error::NoConvergence { iterations, .. } = e else {
        return e;
    };
    let dim = flat.len() / t.len();
    let Ok(curve) = SphereBSpline::from_parts(dim, ctrl.to_vec(), knots.clone()) else {
        return e;
    };
    let mut worst = (0, -1.0);
    for (i, (&ti, key)) in t.iter().zip(flat.chunks_exact(dim)).enumerate() {
        let miss = curve.eval(ti).map_or(f64::INFINITY, |p| angle(&p, key));
        if miss > worst.1 {
            worst = (i, miss);
        }
        if miss.is_infinite() {
            break;
        }
    }
    e.at(Location::InterpolationPoint {
        index: worst.0,
        t: t[worst.0],
        iteration: iterations,
    })
}

/// Whether a failure of the classic interpolant is one that refinement
/// can mend: the curve does not exist, or the solver did not find it.
fn refinable(e: &Error) -> bool {
    matches!(
        e.root(),
        Error::Infeasible { .. }
            | Error::IllPosed { .. }
            | Error::NoConvergence { .. }
            | Error::SingularHessian
    )
}

/// `e` with [`Error::Infeasible`]'s advice to allow refinement set as
/// `refinable` says (the other errors unchanged).
fn refinement_advice(e: Error, refinable: bool) -> Error {
    match e {
        Error::At { location, source } => refinement_advice(*source, refinable).at(location),
        Error::Infeasible {
            degree,
            point,
            t,
            margin,
            left,
            ..
        } => Error::Infeasible {
            degree,
            point,
            t,
            margin,
            left,
            refine: refinable,
        },
        e => e,
    }
}

/// How far a fresh evaluation at `t_i` may miss beyond the solver's
/// tolerance: the rounding by which a cold-started average differs from the
/// solver's warm-started one (a few `1e-16`).
const VERIFY_ROUNDING: f64 = 8.0 * f64::EPSILON;

/// Checks that `curve`, evaluated afresh (cold, with the caller's average
/// parameters, as a user evaluates it) at each parameter `t_i`, is within
/// the tolerance of point `i` (plus [`VERIFY_ROUNDING`]): the solver's own evaluations start warm, and
/// a curve whose spans come close to the edge of a hemisphere can pass
/// there and yet fail (or miss) when evaluated alone. Such a curve counts
/// as not existing: [`Error::Infeasible`], at the point.
fn verify_keys(
    curve: &SphereBSpline,
    flat: &[f64],
    t: &[f64],
    params: &InterpolationParams,
) -> Result<()> {
    let dim = curve.dim();
    for (i, (&ti, key)) in t.iter().zip(flat.chunks_exact(dim)).enumerate() {
        let sound = curve
            .eval_with(ti, None, &params.average)
            .is_ok_and(|s| angle(&s.point, key) <= params.tolerance + VERIFY_ROUNDING);
        if !sound {
            let k = curve.degree();
            let span = curve.knots().span(ti)?;
            let pts: Vec<f64> = (span - k..=span)
                .flat_map(|j| curve.control_point(j).to_vec())
                .collect();
            let margin = match crate::hemisphere::find_hemisphere(&pts, dim, |_| true, None) {
                crate::hemisphere::Hemisphere::Open { margin, .. } => margin,
                crate::hemisphere::Hemisphere::None { .. } => 0.0,
            };
            return Err(Error::Infeasible {
                degree: k,
                point: i,
                t: ti,
                margin,
                left: false,
                refine: false,
            });
        }
    }
    Ok(())
}

/// The refined interpolant through `flat` at `t` (see [`Refine`]): interval
/// `i` is split into `m_i = ceil(theta(c_i, c_(i+1)) / REFINE_STEP)` equal
/// parts of time (at least 2 in every interval when no interval is wider),
/// the points at the new times taken from [`auxiliary_point`]'s curve, and
/// all of them interpolated classically; if that fails, each `m_i` is
/// doubled, up to [`REFINE_ROUNDS`] rounds. Consecutive points
/// (nearly) antipodal have no shortest arc: [`Error::AntipodalPoints`].
fn interpolate_refined(
    flat: &[f64],
    dim: usize,
    t: &[f64],
    params: &InterpolationParams,
) -> Result<(SphereBSpline, usize, f64)> {
    let keys: Vec<&[f64]> = flat.chunks_exact(dim).collect();
    let gaps: Vec<f64> = keys.windows(2).map(|w| angle(w[0], w[1])).collect();
    if let Some(i) = gaps
        .iter()
        .position(|&g| g >= std::f64::consts::PI - ANTIPODAL_ANGLE)
    {
        return Err(Error::AntipodalPoints { index: i });
    }
    let mut parts: Vec<usize> = gaps
        .iter()
        .map(|&g| ((g / REFINE_STEP).ceil() as usize).max(1))
        .collect();
    if parts.iter().all(|&m| m == 1) {
        parts.iter_mut().for_each(|m| *m = 2);
    }
    let mut failure = None;
    for _ in 0..REFINE_ROUNDS {
        let mut dense = Vec::new();
        let mut dense_t = Vec::new();
        let mut at_key = Vec::with_capacity(keys.len());
        let mut p = vec![0.0; dim];
        for (i, &m) in parts.iter().enumerate() {
            at_key.push(dense_t.len());
            dense.extend_from_slice(keys[i]);
            dense_t.push(t[i]);
            for j in 1..m {
                let s = t[i] + (t[i + 1] - t[i]) * (j as f64 / m as f64);
                auxiliary_point(&keys, t, i, s, &mut p);
                dense.extend_from_slice(&p);
                dense_t.push(s);
            }
        }
        at_key.push(dense_t.len());
        dense.extend_from_slice(keys[keys.len() - 1]);
        dense_t.push(t[t.len() - 1]);
        let built = interpolate_open(&dense, dim, &dense_t, params).and_then(|(c, it, _)| {
            verify_keys(&c, &dense, &dense_t, params)?;
            // The miss at the caller's points (the others are the curve's
            // own choice).
            let miss = at_key.iter().enumerate().try_fold(0.0f64, |m, (i, &j)| {
                let s = c.eval_with(dense_t[j], None, &params.average)?;
                Ok::<f64, Error>(m.max(angle(&s.point, keys[i])))
            })?;
            Ok((c, it, miss))
        });
        match built {
            Ok(b) => return Ok(b),
            Err(e) => failure = Some(e),
        }
        parts.iter_mut().for_each(|m| *m *= 2);
    }
    Err(failure.unwrap_or_else(|| Error::InvalidParameter("no refinement round ran".into())))
}

/// The point at time `s` of interval `i` (`t_i <= s <= t_(i+1)`) of the
/// auxiliary curve a refined interpolation takes its extra points from: a
/// spherical Catmull-Rom curve (Barry & Goldman's pyramid, with slerp for
/// the linear interpolations and extrapolations and the keys' own times),
/// through `c_(i-1)..c_(i+2)` where they exist (quadratic in the first and
/// last interval, the geodesic when there are two points). It passes
/// through `c_i` at `t_i` and `c_(i+1)` at `t_(i+1)`. Where a level of the
/// pyramid would slerp between near-antipodal points, or the point strays
/// further from the geodesic than the interval is long, the geodesic's
/// point is taken instead.
fn auxiliary_point(keys: &[&[f64]], t: &[f64], i: usize, s: f64, out: &mut [f64]) {
    let dim = out.len();
    // slerp at time s between a (at time ta) and b (at tb), extrapolating.
    let lerp = |a: &[f64], ta: f64, b: &[f64], tb: f64, o: &mut [f64]| -> bool {
        angle(a, b) < 2.5 && slerp(a, b, (s - ta) / (tb - ta), o) && {
            let l = norm(o);
            o.iter_mut().for_each(|x| *x /= l);
            true
        }
    };
    let mut geodesic = vec![0.0; dim];
    if !slerp(keys[i], keys[i + 1], (s - t[i]) / (t[i + 1] - t[i]), &mut geodesic) {
        // Unreachable: the caller refuses antipodal neighbours.
        geodesic.copy_from_slice(keys[i]);
    }
    let (t1, t2) = (t[i], t[i + 1]);
    let (p1, p2) = (keys[i], keys[i + 1]);
    let mut a1 = vec![0.0; dim];
    let mut a3 = vec![0.0; dim];
    let mut b1 = vec![0.0; dim];
    let mut b2 = vec![0.0; dim];
    // The pyramid's levels: a1, geodesic, a3 (the keys' own arcs), then b1
    // and b2 (over two intervals), then their blend over this one.
    let left = i > 0
        && lerp(keys[i - 1], t[i - 1], p1, t1, &mut a1)
        && lerp(&a1, t[i - 1], &geodesic, t2, &mut b1);
    let right = i + 2 < keys.len()
        && lerp(p2, t2, keys[i + 2], t[i + 2], &mut a3)
        && lerp(&geodesic, t1, &a3, t[i + 2], &mut b2);
    let ok = match (left, right) {
        (true, true) => lerp(&b1, t1, &b2, t2, out),
        (true, false) => {
            out.copy_from_slice(&b1);
            true
        }
        (false, true) => {
            out.copy_from_slice(&b2);
            true
        }
        (false, false) => false,
    };
    if !ok || angle(out, &geodesic) > angle(p1, p2) {
        out.copy_from_slice(&geodesic);
    }
}

/// Checks keyframe times: `want` of them, finite, strictly increasing.
fn check_times(ts: &[f64], points: usize, want: usize) -> Result<()> {
    if ts.len() != want {
        return Err(Error::TimesMismatch {
            points,
            times: ts.len(),
        });
    }
    if let Some(i) = ts.iter().position(|x| !x.is_finite()) {
        return Err(Error::InvalidParams { index: i });
    }
    if let Some(i) = ts.windows(2).position(|w| !(w[1] > w[0])) {
        return Err(Error::InvalidParams { index: i + 1 });
    }
    Ok(())
}

/// The closed curve through `flat` (`n` unit points): parameters
/// `t_0..t_n` around the loop (`t_n` when it is back at the first point;
/// keyframe times then number `n + 1`), periodic knots of one period
/// `T = t_n - t_0` at the parameters (odd degree) or half-way between them
/// (even degree, which keeps the cyclic collocation matrix non-singular),
/// and the cyclic system `s(t_i) = c_i` solved as in the open case, with
/// dense elimination (partial pivoting) in place of the banded one: `O(n^3)`
/// per step, meant for loops of up to a few hundred points.
fn interpolate_closed(
    flat: Vec<f64>,
    dim: usize,
    times: Option<&[f64]>,
    params: &InterpolationParams,
) -> Result<Interpolant> {
    let count = flat.len() / dim;
    let mut looped = flat.clone();
    looped.extend_from_within(..dim);
    let t = match times {
        Some(ts) => {
            check_times(ts, count, count + 1)?;
            ts.to_vec()
        }
        None => parameters(&looped, dim, params.parametrization)?,
    };
    let degree = params.degree.min(count - 1).max(1);
    let period = t[count] - t[0];
    let breaks: Vec<f64> = if degree % 2 == 1 {
        t.clone()
    } else {
        let mut b: Vec<f64> = (0..count)
            .map(|i| {
                let prev = if i == 0 { t[count - 1] - period } else { t[i - 1] };
                0.5 * (prev + t[i])
            })
            .collect();
        b.push(b[0] + period);
        b
    };
    let knots = KnotVector::periodic(&breaks, degree)?;
    let shift = degree / 2;
    let mut ctrl = Vec::new();
    let stored = |ctrl: &[f64]| -> Vec<f64> {
        (0..count + degree)
            .flat_map(|j| {
                let c = (j + count - shift % count) % count;
                ctrl[c * dim..(c + 1) * dim].to_vec()
            })
            .collect()
    };
    let (iterations, residual) = dispatch_dim!(dim, |d| solve_closed(
        d,
        &flat,
        &t[..count],
        &knots,
        shift,
        params,
        &mut ctrl
    ))
    .map_err(|e| infeasible_or(e, &stored(&ctrl), dim, &t[..count], &knots))?;
    let curve = SphereBSpline::from_parts(dim, stored(&ctrl), knots)
        .map_err(|e| e.at(Location::InterpolatingCurve))?
        .into_closed();
    Ok(Interpolant {
        curve,
        params: t[..count].to_vec(),
        points: flat.chunks_exact(dim).map(|p| p.to_vec()).collect(),
        requested_degree: params.degree,
        iterations,
        residual,
        construction: Construction::Classic,
    })
}

/// Solves `A x = b` in place by Gaussian elimination with partial pivoting
/// (`a` is `size x size`, row-major, overwritten; `b` has `cols` columns).
/// `false` when a pivot vanishes.
fn dense_solve(a: &mut [f64], size: usize, b: &mut [f64], cols: usize) -> bool {
    for r in 0..size {
        let p = (r..size)
            .max_by(|&i, &j| a[i * size + r].abs().total_cmp(&a[j * size + r].abs()))
            .unwrap_or(r);
        if !(a[p * size + r].abs() > 1e-13) {
            return false;
        }
        if p != r {
            for c in 0..size {
                a.swap(r * size + c, p * size + c);
            }
            for c in 0..cols {
                b.swap(r * cols + c, p * cols + c);
            }
        }
        let piv = a[r * size + r];
        for i in r + 1..size {
            let f = a[i * size + r] / piv;
            if f == 0.0 {
                continue;
            }
            for c in r..size {
                a[i * size + c] -= f * a[r * size + c];
            }
            for c in 0..cols {
                b[i * cols + c] -= f * b[r * cols + c];
            }
        }
    }
    for r in (0..size).rev() {
        for c in 0..cols {
            let mut v = b[r * cols + c];
            for j in r + 1..size {
                v -= a[r * size + j] * b[j * cols + c];
            }
            b[r * cols + c] = v / a[r * size + r];
        }
    }
    b.iter().all(|x| x.is_finite())
}

/// The cyclic solver of [`interpolate_closed`]: distinct control point `c`
/// is stored at B-spline indices `j` with `(j - shift) mod n = c`, so that
/// data point `i` is blended mostly from control point `i` (which starts at
/// `c_i`, or at the Euclidean interpolant). Newton's method with the same
/// Jacobian as [`newton_step`], assembled densely, the collocation step as
/// its fallback, and the same halving of steps that do not lower the miss.
fn solve_closed<D: Dim>(
    d: D,
    targets: &[f64],
    t: &[f64],
    knots: &KnotVector,
    shift: usize,
    params: &InterpolationParams,
    ctrl: &mut Vec<f64>,
) -> Result<(usize, f64)> {
    let n = d.n();
    let count = t.len();
    let k = knots.degree();
    let stored = count + k;
    let idx = |j: usize| (j + count - shift % count) % count;
    // Row i: (distinct control point, weight) of each blended point.
    let rows: Vec<Vec<(usize, f64)>> = t
        .iter()
        .map(|&ti| {
            let s = find_span(knots.knots(), k, stored, ti);
            let mut w = vec![0.0; k + 1];
            basis_funs(knots.knots(), k, s, ti, &mut w);
            let total: f64 = w.iter().sum();
            (0..=k).map(|c| (idx(s - k + c), w[c] / total)).collect()
        })
        .collect();
    let mut a = vec![0.0; count * count];
    for (i, row) in rows.iter().enumerate() {
        for &(c, w) in row {
            a[i * count + c] += w;
        }
    }
    let collocate = |b: &mut [f64]| -> bool { dense_solve(&mut a.clone(), count, b, n) };
    ctrl.clear();
    ctrl.extend_from_slice(targets);
    let mut fit = targets.to_vec();
    if collocate(&mut fit) {
        for (c, f) in ctrl.chunks_exact_mut(n).zip(fit.chunks_exact(n)) {
            let l = norm(f);
            if l > 1e-3 {
                c.iter_mut().zip(f).for_each(|(ck, fk)| *ck = fk / l);
            }
        }
    }
    let kernel = SampleKernel::new(d, &params.average);
    let mut scratch = SampleScratch::default();
    let mut on_curve = targets.to_vec();
    let mut resid = vec![0.0; count * n];
    let (mut base_ctrl, mut base_step, mut base_on) = (ctrl.clone(), resid.clone(), on_curve.clone());
    let (mut base_miss, mut alpha) = (f64::INFINITY, 0.0);
    let mut from_targets = false;
    let mut iteration = 0;
    loop {
        let evaluated = (|| -> Result<f64> {
            let mut miss = 0.0f64;
            for i in 0..count {
                let warm = on_curve[i * n..(i + 1) * n].to_vec();
                let sol = kernel
                    .eval(
                        &mut scratch,
                        knots.knots(),
                        k,
                        stored,
                        |j| &ctrl[idx(j) * n..(idx(j) + 1) * n],
                        t[i],
                        Some(&warm),
                        true,
                    )
                    .and_then(|s| s.into_average())
                    .map_err(|e| {
                        e.at(Location::InterpolationPoint {
                            index: i,
                            t: t[i],
                            iteration,
                        })
                    })?;
                on_curve[i * n..(i + 1) * n].copy_from_slice(&sol.point);
                let e = &mut resid[i * n..(i + 1) * n];
                log_map(&sol.point, &targets[i * n..(i + 1) * n], e);
                miss = miss.max(norm(e));
            }
            Ok(miss)
        })();
        let worse = match &evaluated {
            Ok(miss) => !(*miss < base_miss),
            Err(e) => matches!(
                e.root(),
                Error::IllPosed { .. } | Error::NoConvergence { .. }
            ),
        };
        if worse && iteration < params.max_iterations {
            if alpha > MIN_STEP {
                iteration += 1;
                alpha *= 0.5;
                ctrl.copy_from_slice(&base_ctrl);
                on_curve.copy_from_slice(&base_on);
                apply_step(d, ctrl, &base_step, alpha);
                continue;
            }
            if alpha == 0.0 && !from_targets {
                iteration += 1;
                from_targets = true;
                ctrl.copy_from_slice(targets);
                on_curve.copy_from_slice(targets);
                continue;
            }
        }
        if worse && iteration == params.max_iterations && base_miss.is_finite() {
            return Err(Error::NoConvergence {
                iterations: iteration,
                residual: base_miss,
            });
        }
        let miss = evaluated?;
        if miss <= params.tolerance {
            return Ok((iteration, miss));
        }
        if iteration == params.max_iterations {
            return Err(Error::NoConvergence {
                iterations: iteration,
                residual: miss,
            });
        }
        iteration += 1;
        let newton =
            params.solver == Solver::Newton && closed_newton_step(d, &rows, ctrl, &on_curve, &mut resid);
        if !newton && params.solver != Solver::FixedPoint && !collocate(&mut resid) {
            return Err(Error::InvalidParams { index: 0 });
        }
        base_ctrl.copy_from_slice(ctrl);
        base_step.copy_from_slice(&resid);
        base_on.copy_from_slice(&on_curve);
        base_miss = miss;
        alpha = 1.0;
        apply_step(d, ctrl, &resid, 1.0);
    }
}

/// [`newton_step`] for the cyclic system, assembled and solved densely.
fn closed_newton_step<D: Dim>(
    d: D,
    rows: &[Vec<(usize, f64)>],
    ctrl: &[f64],
    on_curve: &[f64],
    resid: &mut [f64],
) -> bool {
    let n = d.n();
    let count = rows.len();
    let size = count * n;
    let mut m = vec![0.0; size * size];
    let mut rhs = vec![0.0; size];
    let mut dblock = vec![0.0; n * n];
    for (i, row) in rows.iter().enumerate() {
        let s_i = &on_curve[i * n..(i + 1) * n];
        let live: Vec<(usize, f64)> = row.iter().copied().filter(|&(_, w)| w != 0.0).collect();
        let pts: Vec<f64> = live
            .iter()
            .flat_map(|&(c, _)| ctrl[c * n..(c + 1) * n].to_vec())
            .collect();
        let ws: Vec<f64> = live.iter().map(|&(_, w)| w).collect();
        let mut angles = vec![Angle::default(); ws.len()];
        if !crate::average::hessian_apply(
            d,
            &pts,
            &ws,
            s_i,
            &resid[i * n..(i + 1) * n],
            &mut rhs[i * n..(i + 1) * n],
            &mut angles,
        ) {
            return false;
        }
        for (used, &(c, w)) in live.iter().enumerate() {
            log_derivative(d, s_i, &ctrl[c * n..(c + 1) * n], &angles[used], &mut dblock);
            for a in 0..n {
                for b in 0..n {
                    m[(i * n + a) * size + c * n + b] += w * dblock[a * n + b];
                }
            }
        }
        let p_i = &ctrl[i * n..(i + 1) * n];
        for a in 0..n {
            for b in 0..n {
                m[(i * n + a) * size + i * n + b] += s_i[a] * p_i[b];
            }
        }
    }
    if !dense_solve(&mut m, size, &mut rhs, 1) {
        return false;
    }
    resid.copy_from_slice(&rhs);
    true
}

/// Control points whose blended sets come closer than this (the distance
/// from the origin to their convex hull, as a fraction of the unit sphere's
/// radius) to leaving every open hemisphere are "at the edge": averages
/// there are ill-conditioned (the Hessian's smallest eigenvalue is of the
/// order of the margin), and a solver stalled or stopped there has run into
/// the boundary of the region where the curve is defined.
pub const EDGE_MARGIN: f64 = 1e-2;

/// A solver failure, named [`Error::Infeasible`] when the iterates left the
/// region where averages are defined or stopped at its edge (some span's
/// control points within [`EDGE_MARGIN`] of leaving every open hemisphere);
/// for the solver's own iteration cap, within `EDGE_MARGIN / 100`);
/// otherwise `e` as it was (a genuine [`Error::NoConvergence`], say).
fn infeasible_or(e: Error, ctrl: &[f64], dim: usize, t: &[f64], knots: &KnotVector) -> Error {
    let left = match e.root() {
        Error::IllPosed { .. } => true,
        Error::NoConvergence { .. } | Error::SingularHessian => false,
        _ => return e,
    };
    // An average that fails inside the solver (located at an interpolation
    // point) fails because its control points are near-degenerate; the
    // solver itself running out of iterations is a stall only much closer
    // to the edge (converged curves come within a few 1e-4 of it).
    let inner = matches!(e, Error::At { .. });
    let edge = if inner { EDGE_MARGIN } else { EDGE_MARGIN / 100.0 };
    let k = knots.degree();
    let u = knots.knots();
    let mut worst: Option<(f64, usize)> = None;
    for s in knots.spans() {
        let pts = &ctrl[(s - k) * dim..(s + 1) * dim];
        let margin = match crate::hemisphere::find_hemisphere(pts, dim, |_| true, None) {
            crate::hemisphere::Hemisphere::Open { margin, .. } => margin,
            crate::hemisphere::Hemisphere::None { margin } => margin.min(0.0),
        };
        if worst.is_none_or(|(m, _)| margin < m) {
            worst = Some((margin, s));
        }
    }
    let Some((margin, s)) = worst else { return e };
    if !left && margin >= edge {
        return e;
    }
    // The interpolation point nearest the middle of that span.
    let mid = 0.5 * (u[s] + u[s + 1]);
    let point = (0..t.len())
        .min_by(|&a, &b| (t[a] - mid).abs().total_cmp(&(t[b] - mid).abs()))
        .unwrap_or(0);
    Error::Infeasible {
        degree: k,
        point,
        t: t[point],
        margin: margin.max(0.0),
        left,
        refine: false,
    }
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

/// The collocation matrix `A_ij = N_j(t_i)` in band storage, LU-factored
/// without pivoting (it is totally positive, so elimination without
/// pivoting is stable: de Boor, *A Practical Guide to Splines*, ch. XIII).
struct BandedLu {
    n: usize,
    k: usize,
    /// Row `i`, column `j` at `band[i * (2k + 1) + (j + k - i)]`.
    band: Vec<f64>,
    /// The matrix itself (before factoring), same layout.
    a: Vec<f64>,
}

impl BandedLu {
    fn new(t: &[f64], knots: &KnotVector) -> Result<Self> {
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
                // Averaged knots put t_i in the support of N_i, so |i - j| <= k.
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
        let a = band.clone();
        for r in 0..n {
            let piv = band[r * w + k];
            if !(piv.abs() > 1e-300) {
                return Err(singular_collocation(t, r));
            }
            for i in r + 1..n.min(r + k + 1) {
                let f = band[i * w + (r + k - i)] / piv;
                band[i * w + (r + k - i)] = f;
                for j in r + 1..n.min(r + k + 1) {
                    band[i * w + (j + k - i)] -= f * band[r * w + (j + k - r)];
                }
            }
        }
        Ok(BandedLu { n, k, band, a })
    }

    /// `A_ij = N_j(t_i)`, zero outside the band.
    fn entry(&self, i: usize, j: usize) -> f64 {
        if j + self.k < i || j > i + self.k {
            0.0
        } else {
            self.a[i * (2 * self.k + 1) + (j + self.k - i)]
        }
    }

    /// Solves `A x = b` in place for `b` with `dim` columns, row-major.
    /// Rows of known length (`D`'s) so that their loops unroll.
    fn solve<D: Dim>(&self, d: D, b: &mut [f64]) {
        let dim = d.n();
        let (n, k, w) = (self.n, self.k, 2 * self.k + 1);
        let b = &mut b[..n * dim];
        for i in 0..n {
            let (head, tail) = b.split_at_mut(i * dim);
            let bi = &mut tail[..dim];
            let row = &self.band[i * w..][..w];
            for r in i.saturating_sub(k)..i {
                let f = row[r + k - i];
                let br = &head[r * dim..][..dim];
                for c in 0..dim {
                    bi[c] -= f * br[c];
                }
            }
        }
        for i in (0..n).rev() {
            let (head, tail) = b.split_at_mut((i + 1) * dim);
            let bi = &mut head[i * dim..][..dim];
            let row = &self.band[i * w..][..w];
            for j in i + 1..n.min(i + k + 1) {
                let f = row[j + k - i];
                let bj = &tail[(j - i - 1) * dim..][..dim];
                for c in 0..dim {
                    bi[c] -= f * bj[c];
                }
            }
            let dd = row[k];
            bi.iter_mut().for_each(|x| *x /= dd);
        }
    }
}

/// The buffers of [`solve_control_points`], kept from one call to the next
/// on each thread (see [`SOLVER_WORK`]).
#[derive(Debug, Default)]
struct SolverWork {
    scratch: SampleScratch,
    rows: Vec<Row>,
    block: BlockWork,
    fit: Vec<f64>,
    on_curve: Vec<f64>,
    resid: Vec<f64>,
    base: Base,
}

/// A solve whose largest buffers (the Newton system's blocks, the state
/// vectors) hold up to this many `f64` in all leaves them to the thread's
/// next solve (1 MiB); larger ones are freed, so that one long curve does
/// not hold its memory for the thread's life.
const KEEP_WORK_FLOATS: usize = 1 << 17;

impl SolverWork {
    /// The `f64` capacity of the buffers that grow with the curve.
    fn floats(&self) -> usize {
        self.block.blocks.capacity()
            + self.block.rhs.capacity()
            + self.fit.capacity()
            + self.on_curve.capacity()
            + self.resid.capacity()
            + self.base.ctrl.capacity()
            + self.base.step.capacity()
            + self.base.on_curve.capacity()
            + 16 * self.rows.capacity()
    }
}

thread_local! {
    /// The buffers of this thread's last solve (taken out while a solve
    /// runs, so a nested solve simply starts with empty ones).
    static SOLVER_WORK: std::cell::RefCell<SolverWork> = std::cell::RefCell::default();
}

/// The solver loop; leaves the control points (flat) in `ctrl` (the last
/// iterate when it fails) and returns the iterations and the largest miss.
/// Its buffers (the sample solves' scratch and carries, the Newton system,
/// the damped step's saved state) come from the thread's last call, so
/// that interpolating many curves on one thread allocates once.
fn solve_control_points<D: Dim>(
    d: D,
    targets: &[f64],
    t: &[f64],
    knots: &KnotVector,
    params: &InterpolationParams,
    ctrl: &mut Vec<f64>,
) -> Result<(usize, f64)> {
    let mut w = SOLVER_WORK.try_with(|c| c.take()).unwrap_or_default();
    let out = solve_control_points_in(d, targets, t, knots, params, ctrl, &mut w);
    if w.floats() <= KEEP_WORK_FLOATS {
        // Fails only while the thread is being torn down: then the buffers
        // are simply dropped.
        let _ = SOLVER_WORK.try_with(|c| *c.borrow_mut() = w);
    }
    out
}

/// [`solve_control_points`] with its buffers in `w`.
fn solve_control_points_in<D: Dim>(
    d: D,
    targets: &[f64],
    t: &[f64],
    knots: &KnotVector,
    params: &InterpolationParams,
    ctrl: &mut Vec<f64>,
    w: &mut SolverWork,
) -> Result<(usize, f64)> {
    let n = d.n();
    let count = t.len();
    let SolverWork {
        scratch,
        rows,
        block: work,
        fit,
        on_curve,
        resid,
        base,
    } = w;
    let lu = match params.solver {
        Solver::Collocation | Solver::Newton => Some(BandedLu::new(t, knots)?),
        Solver::FixedPoint => None,
    };
    ctrl.clear();
    ctrl.extend_from_slice(targets);
    if let Some(lu) = &lu {
        // Start from the Euclidean interpolant, pushed onto the sphere.
        fit.clear();
        fit.extend_from_slice(targets);
        lu.solve(d, fit);
        for (c, f) in ctrl.chunks_exact_mut(n).zip(fit.chunks_exact(n)) {
            if norm(f) > 1e-3 {
                let l = norm(f);
                c.iter_mut().zip(f).for_each(|(ck, fk)| *ck = fk / l);
            }
        }
    }
    let kernel = SampleKernel::new(d, &params.average);
    // s(t_i) of the last iteration: warm starts, beginning at the targets.
    on_curve.clear();
    on_curve.extend_from_slice(targets);
    resid.clear();
    resid.resize(count * n, 0.0);
    let degree = knots.degree();
    let mut warm = d.vector();
    // The collocation step is exact only in the flat limit; on wide curves
    // a full step can overshoot (and cycle, or reach control points with no
    // open hemisphere). So the last accepted state is kept, and a step that
    // fails to lower the miss is retried at half length from it.
    // Newton's method on the interpolation conditions needs no sample
    // solves until its last step: then one round of them verifies it (and
    // the steps below, from the same state as before, mend what it left).
    let mut iteration = match &lu {
        Some(lu) if params.solver == Solver::Newton => direct_newton(
            d,
            lu,
            targets,
            ctrl,
            resid,
            fit,
            work,
            params.max_iterations,
        ),
        _ => 0,
    };
    let mut base = lu.as_ref().map(|_| {
        base.ctrl.clear();
        base.ctrl.extend_from_slice(ctrl);
        base.step.clear();
        base.step.resize(count * n, 0.0);
        base.on_curve.clear();
        base.on_curve.extend_from_slice(on_curve);
        base.miss = f64::INFINITY;
        base.alpha = 0.0;
        base
    });
    let mut from_targets = lu.is_none();
    // Per interpolated point, what its last sample solve found (the point
    // it last evaluated, the angles there and the Hessian's factor): handed
    // to the Newton step, and the next solve's starting angles (the kernel
    // is told the carry is tracked: the caller records how far the control
    // points moved, and forgets the angles where the state jumps back).
    rows.truncate(count);
    rows.iter_mut().for_each(|r| r.carry.invalidate());
    rows.resize_with(count, Row::default);
    scratch.tracked = true;
    // Whether ctrl is the result of a full (undamped) Newton step.
    let mut full_newton = iteration > 0;
    // Whether that step factored a new Jacobian (work holds it).
    let mut fresh_jacobian = false;
    loop {
        let evaluated = (|| -> Result<f64> {
            let mut miss = 0.0f64;
            for i in 0..count {
                // After a full Newton step the curve passes through the
                // targets up to the square of the last miss, so they are the
                // better start; otherwise the last curve points are.
                let from = if full_newton { targets } else { &on_curve[..] };
                warm.as_mut().copy_from_slice(&from[i * n..(i + 1) * n]);
                std::mem::swap(&mut scratch.carry, &mut rows[i].carry);
                let sol = kernel.eval(
                    scratch,
                    knots.knots(),
                    degree,
                    count,
                    |j| &ctrl[j * n..(j + 1) * n],
                    t[i],
                    Some(warm.as_ref()),
                    true,
                );
                std::mem::swap(&mut scratch.carry, &mut rows[i].carry);
                rows[i].first = scratch.first;
                let sol = sol
                    .and_then(|s| {
                        // into_average's check, without its copy of the point.
                        if s.converged {
                            Ok(s.point)
                        } else {
                            Err(Error::NoConvergence {
                                iterations: s.iterations,
                                residual: s.residual,
                            })
                        }
                    })
                    .map_err(|e| {
                        e.at(Location::InterpolationPoint {
                            index: i,
                            t: t[i],
                            iteration,
                        })
                    })?;
                let sol = sol.as_ref();
                on_curve[i * n..(i + 1) * n].copy_from_slice(sol);
                let e = &mut resid[i * n..(i + 1) * n];
                miss = miss.max(residual_log(d, sol, &targets[i * n..(i + 1) * n], e));
            }
            Ok(miss)
        })();
        if let Some(b) = base.as_mut() {
            let worse = match &evaluated {
                Ok(miss) => !(*miss < b.miss),
                Err(e) => matches!(
                    e.root(),
                    Error::IllPosed { .. } | Error::NoConvergence { .. }
                ),
            };
            if worse && iteration < params.max_iterations {
                if b.alpha > MIN_STEP {
                    // Back to the accepted state, half the step.
                    iteration += 1;
                    b.alpha *= 0.5;
                    full_newton = false;
                    fresh_jacobian = false;
                    ctrl.copy_from_slice(&b.ctrl);
                    on_curve.copy_from_slice(&b.on_curve);
                    apply_step(d, ctrl, &b.step, b.alpha);
                    rows.iter_mut().for_each(|r| r.carry.invalidate());
                    continue;
                }
                if b.alpha == 0.0 && !from_targets {
                    // The Euclidean start is unusable: start from the targets.
                    iteration += 1;
                    from_targets = true;
                    full_newton = false;
                    fresh_jacobian = false;
                    ctrl.copy_from_slice(targets);
                    on_curve.copy_from_slice(targets);
                    rows.iter_mut().for_each(|r| r.carry.invalidate());
                    continue;
                }
            }
            if worse && iteration == params.max_iterations && b.miss.is_finite() {
                return Err(Error::NoConvergence {
                    iterations: iteration,
                    residual: b.miss,
                });
            }
        }
        let miss = evaluated?;
        if miss <= params.tolerance {
            return Ok((iteration, miss));
        }
        if iteration == params.max_iterations {
            return Err(Error::NoConvergence {
                iterations: iteration,
                residual: miss,
            });
        }
        iteration += 1;
        // A chord step (the last Newton step's factored Jacobian, the
        // right-hand side at the current curve points) lands within about
        // (previous miss) x (this miss) x (a modest constant) of the
        // solution: when that product is far below the tolerance it does
        // the Newton step's work without rebuilding the Jacobian.
        let chord = fresh_jacobian
            && base
                .as_ref()
                .is_some_and(|b| b.alpha == 1.0 && miss * b.miss <= CHORD_PRODUCT);
        full_newton = false;
        fresh_jacobian = false;
        if let Some(lu) = &lu {
            let newton = params.solver == Solver::Newton
                && if chord {
                    chord_step(d, lu, ctrl, on_curve, resid, work, Linearise::Curve(Some(&rows[..])))
                } else {
                    fresh_jacobian =
                        newton_step(d, lu, ctrl, on_curve, resid, work, Linearise::Curve(Some(&rows[..])));
                    fresh_jacobian
                };
            if !newton {
                lu.solve(d, resid);
            }
            full_newton = newton;
        }
        if let Some(b) = base.as_mut() {
            b.ctrl.copy_from_slice(ctrl);
            b.step.copy_from_slice(resid);
            b.on_curve.copy_from_slice(on_curve);
            b.miss = miss;
            b.alpha = 1.0;
        }
        // The next sample solves start from angles carried from these
        // (each solve's last point, to control points that move by at most
        // `moved`), so that their first evaluation needs no `atan2`.
        let moved = apply_step(d, ctrl, resid, 1.0);
        rows.iter_mut().for_each(|r| r.carry.points_moved(moved));
    }
}

/// Replaces the residuals `e_i = l_(s_i)(c_i)` in `resid` by the Newton
/// step for the control points. Linearising `s_i = avg(p, N(t_i))` by the
/// implicit function theorem, `ds_i = H_i^(-1) sum_j N_j(t_i) D_ij dp_j`, where
/// `H_i` is the Hessian of the averaged squared distance at `s_i` and `D_ij`
/// the derivative of `l_(s_i)(p)` with respect to `p` at `p_j`: `1` along the
/// geodesic from `s_i` (carrying `p_j`'s outward direction to `s_i`'s) and
/// `theta / sin(theta)` across it. Near the solution `d l_s(c_i) / ds = -I`,
/// so the step solves
///
/// ```text
/// sum_j N_j(t_i) D_ij x_j + s_i (p_i . x_i) = H_i e_i      (i = 0..n)
/// ```
///
/// in ambient coordinates; the `s_i (p_i . x_i)` term, normal to the rest of
/// row `i`, makes `x_i` tangent at `p_i`. The matrix is block banded (blocks
/// of `d + 1`, block bandwidth `k`), stored block by block over its block
/// profile (block row `i` from its first non-zero block column to the last
/// column any earlier row reaches; LU without pivoting fills in only inside
/// it), and solved by block LU without pivoting: the same arithmetic as
/// scalar banded elimination (`newton_step_band`, kept as the tests'
/// reference), on fixed-size `n x n` blocks. For points at the knots of
/// uniform knots the profile is block tridiagonal in the interior.
/// Returns `false` (leaving `resid` as it was) when a pivot vanishes or
/// `H_i` is not positive definite; the caller then takes the collocation
/// step.
///
/// With `rows`, row `i` is linearised where the sample solve for `s_i` last
/// evaluated, `q_i` (its start, or its last iterate before the step it
/// returned: within that step of `s_i`), with the angles and the factored
/// Hessian the solve left there (see [`linearised_row`]): the Jacobian at
/// points `O(|q_i - s_i|)` from the exact ones, which keeps Newton's
/// quadratic rate (that distance is at most the last miss, and below `3e-8`
/// rad where the solve stopped on its quadratic bound). Rows without them
/// (a one-point average, a solve that did not factor its Hessian) evaluate
/// the Hessian at `s_i` as before.
fn newton_step<D: Dim>(
    d: D,
    lu: &BandedLu,
    ctrl: &[f64],
    on_curve: &[f64],
    resid: &mut [f64],
    work: &mut BlockWork,
    lin: Linearise,
) -> bool {
    let n = d.n();
    let nn = n * n;
    let count = lu.n;
    let k = lu.k;
    let BlockWork {
        blocks,
        rhs,
        pts,
        ws,
        angles,
        lo,
        first_row,
        hi,
        off,
        row_end,
        diag,
        lblk,
        largest_rhs,
    } = work;
    *largest_rhs = 0.0;
    // The profile. lo[i]: the first non-zero block column of row i (or i);
    // first_row[j]: the first row reaching column j (or j); hi[i]: the
    // last column whose first row is at or before i (at least i,
    // non-decreasing in i).
    lo.clear();
    first_row.clear();
    hi.clear();
    for i in 0..count {
        let first = (i.saturating_sub(k)..=i)
            .find(|&j| lu.entry(i, j) != 0.0)
            .unwrap_or(i);
        lo.push(first);
        let first = (i.saturating_sub(k)..=i)
            .find(|&r| lu.entry(r, i) != 0.0)
            .unwrap_or(i);
        first_row.push(first);
    }
    for i in 0..count {
        let last = (i..(i + k + 1).min(count))
            .rev()
            .find(|&j| first_row[j] <= i)
            .unwrap_or(i);
        hi.push(last.max(hi.last().copied().unwrap_or(0)));
    }
    off.clear();
    let mut total = 0;
    for i in 0..count {
        off.push(total);
        total += hi[i] + 1 - lo[i];
    }
    // row_end[r]: the last row whose profile starts at or before r.
    row_end.clear();
    row_end.resize(count, 0);
    for (i, &l) in lo.iter().enumerate() {
        for e in &mut row_end[l..=i] {
            *e = (*e).max(i);
        }
    }
    blocks.clear();
    blocks.resize(total * nn, 0.0);
    rhs.clear();
    rhs.resize(count * n, 0.0);
    diag.resize(nn, 0.0);
    lblk.resize(nn, 0.0);
    angles.resize(2 * k + 1, Angle::default());
    let at = |i: usize, j: usize| (off[i] + j - lo[i]) * nn;
    for i in 0..count {
        let s_i = &on_curve[i * n..(i + 1) * n];
        let (from, to) = (lo[i], (i + k).min(count - 1));
        gather_row(n, lu, ctrl, i, from, to, pts, ws);
        let angles = &mut angles[..ws.len()];
        let e_i = &resid[i * n..(i + 1) * n];
        let rhs_i = &mut rhs[i * n..(i + 1) * n];
        let kept = match lin {
            Linearise::Curve(Some(rows)) => {
                match linearised_row(d, lu, i, from, to, &rows[i], e_i, rhs_i, angles) {
                    Some((q, used)) if used == angles.len() => Some(q),
                    _ => None,
                }
            }
            _ => None,
        };
        let s_i = match kept {
            Some(q) => q,
            None if row_rhs(d, lin, pts, ws, s_i, e_i, rhs_i, angles, largest_rhs) => s_i,
            None => return false,
        };
        let mut used = 0;
        for j in from..=to {
            if lu.entry(i, j) == 0.0 {
                continue;
            }
            let b = at(i, j);
            log_derivative_add(
                d,
                s_i,
                &ctrl[j * n..(j + 1) * n],
                &angles[used],
                ws[used],
                &mut blocks[b..b + nn],
            );
            used += 1;
        }
        let p_i = &ctrl[i * n..(i + 1) * n];
        let b = at(i, i);
        let blk = &mut blocks[b..b + nn];
        for a in 0..n {
            for c in 0..n {
                blk[a * n + c] += s_i[a] * p_i[c];
            }
        }
    }
    let diag = &mut diag[..nn];
    let lblk = &mut lblk[..nn];
    for r in 0..count {
        // A_rr = L_rr U_rr (unit lower L), in place; its copy in diag.
        let b = at(r, r);
        {
            let u = &mut blocks[b..b + nn];
            for c in 0..n {
                let piv = u[c * n + c];
                if !(piv.abs() > 1e-12) {
                    return false;
                }
                for a in c + 1..n {
                    let f = u[a * n + c] / piv;
                    u[a * n + c] = f;
                    for e in c + 1..n {
                        u[a * n + e] -= f * u[c * n + e];
                    }
                }
            }
            diag.copy_from_slice(u);
        }
        // U_rj = L_rr^(-1) A_rj.
        for j in r + 1..=hi[r] {
            let b = at(r, j);
            let u = &mut blocks[b..b + nn];
            for c in 0..n {
                for a in c + 1..n {
                    let f = diag[a * n + c];
                    for e in 0..n {
                        u[a * n + e] -= f * u[c * n + e];
                    }
                }
            }
        }
        let row_r = off[r] * nn;
        for i in r + 1..=row_end[r] {
            if lo[i] > r {
                continue;
            }
            // L_ir = A_ir U_rr^(-1), in place of A_ir and in lblk.
            let b = at(i, r);
            lblk.copy_from_slice(&blocks[b..b + nn]);
            for a in 0..n {
                for c in 0..n {
                    let mut v = lblk[a * n + c];
                    for e in 0..c {
                        v -= lblk[a * n + e] * diag[e * n + c];
                    }
                    lblk[a * n + c] = v / diag[c * n + c];
                }
            }
            blocks[b..b + nn].copy_from_slice(lblk);
            // A_ij -= L_ir U_rj.
            let (head, tail) = blocks.split_at_mut(off[i] * nn);
            for j in r + 1..=hi[r] {
                let ur = row_r + (j - lo[r]) * nn;
                let ur = &head[ur..ur + nn];
                let t = (j - lo[i]) * nn;
                let aij = &mut tail[t..t + nn];
                for a in 0..n {
                    for c in 0..n {
                        let f = lblk[a * n + c];
                        for e in 0..n {
                            aij[a * n + e] -= f * ur[c * n + e];
                        }
                    }
                }
            }
        }
    }
    if !block_solve(d, work) {
        return false;
    }
    resid.copy_from_slice(&work.rhs);
    true
}

/// Solves with the factored blocks of [`newton_step`] in `work` for the
/// right-hand side in `work.rhs` (overwritten by the solution): forward
/// substitution with `L`, back substitution with `U`. `false` when the
/// solution is not finite.
fn block_solve<D: Dim>(d: D, work: &mut BlockWork) -> bool {
    let n = d.n();
    let nn = n * n;
    let BlockWork {
        blocks,
        rhs,
        lo,
        hi,
        off,
        row_end,
        ..
    } = work;
    let count = lo.len();
    let at = |i: usize, j: usize| (off[i] + j - lo[i]) * nn;
    for r in 0..count {
        let (head, tail) = rhs.split_at_mut((r + 1) * n);
        let y = &mut head[r * n..];
        // y_r = L_rr^(-1) b_r.
        let b = at(r, r);
        let l = &blocks[b..b + nn];
        for c in 0..n {
            for a in c + 1..n {
                y[a] -= l[a * n + c] * y[c];
            }
        }
        // b_i -= L_ir y_r.
        for i in r + 1..=row_end[r] {
            if lo[i] > r {
                continue;
            }
            let b = at(i, r);
            let l = &blocks[b..b + nn];
            let bi = &mut tail[(i - r - 1) * n..(i - r) * n];
            for a in 0..n {
                let mut v = bi[a];
                for c in 0..n {
                    v -= l[a * n + c] * y[c];
                }
                bi[a] = v;
            }
        }
    }
    // Back substitution: x_r = U_rr^(-1) (y_r - sum_j U_rj x_j).
    for r in (0..count).rev() {
        let (head, tail) = rhs.split_at_mut((r + 1) * n);
        let x = &mut head[r * n..];
        for j in r + 1..=hi[r] {
            let b = at(r, j);
            let u = &blocks[b..b + nn];
            let xj = &tail[(j - r - 1) * n..(j - r) * n];
            for a in 0..n {
                let mut v = x[a];
                for e in 0..n {
                    v -= u[a * n + e] * xj[e];
                }
                x[a] = v;
            }
        }
        let b = at(r, r);
        let u = &blocks[b..b + nn];
        for a in (0..n).rev() {
            let mut v = x[a];
            for e in a + 1..n {
                v -= u[a * n + e] * x[e];
            }
            x[a] = v / u[a * n + a];
        }
    }
    rhs.iter().all(|x| x.is_finite())
}

/// A chord step: [`newton_step`]'s system with the Jacobian factored by the
/// last call (at the previous control points) and the right-hand side of
/// `lin` at the current control points (`H_i e_i` at the curve points, or
/// `-F_i` at the targets). Replaces `resid` by the step and
/// returns `true`, or returns `false` (leaving `resid` alone) like
/// [`newton_step`].
fn chord_step<D: Dim>(
    d: D,
    lu: &BandedLu,
    ctrl: &[f64],
    on_curve: &[f64],
    resid: &mut [f64],
    work: &mut BlockWork,
    lin: Linearise,
) -> bool {
    let n = d.n();
    let count = lu.n;
    let k = lu.k;
    let BlockWork {
        rhs,
        pts,
        ws,
        angles,
        lo,
        largest_rhs,
        ..
    } = work;
    *largest_rhs = 0.0;
    for i in 0..count {
        let (from, to) = (lo[i], (i + k).min(count - 1));
        let e_i = &resid[i * n..(i + 1) * n];
        let rhs_i = &mut rhs[i * n..(i + 1) * n];
        if let Linearise::Curve(Some(rows)) = lin {
            if linearised_row(d, lu, i, from, to, &rows[i], e_i, rhs_i, angles).is_some() {
                continue;
            }
        }
        gather_row(n, lu, ctrl, i, from, to, pts, ws);
        let s_i = &on_curve[i * n..(i + 1) * n];
        let angles = &mut angles[..ws.len()];
        if !row_rhs(d, lin, pts, ws, s_i, e_i, rhs_i, angles, largest_rhs) {
            return false;
        }
    }
    if !block_solve(d, work) {
        return false;
    }
    resid.copy_from_slice(&work.rhs);
    true
}

/// The control points of non-zero weight in row `i` of `lu` (columns
/// `from..=to`) into `pts`, and their weights, normalised to sum 1, into
/// `ws`: the average whose point `s_i` is.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn gather_row(
    n: usize,
    lu: &BandedLu,
    ctrl: &[f64],
    i: usize,
    from: usize,
    to: usize,
    pts: &mut Vec<f64>,
    ws: &mut Vec<f64>,
) {
    pts.clear();
    ws.clear();
    for j in from..=to {
        let w = lu.entry(i, j);
        if w != 0.0 {
            pts.extend_from_slice(&ctrl[j * n..(j + 1) * n]);
            ws.push(w);
        }
    }
    let sum: f64 = ws.iter().sum();
    ws.iter_mut().for_each(|w| *w /= sum);
}

/// Row `i`'s right-hand side evaluated afresh at `s_i` (no kept row): with
/// [`Linearise::Target`] `-F_i` (its size raising `largest`), with
/// [`Linearise::Curve`] `H_i e_i`; the angles from `s_i` to `pts` go to
/// `angles`. `false` where it cannot be had (see [`conditions_at`] and
/// `hessian_apply`).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn row_rhs<D: Dim>(
    d: D,
    lin: Linearise,
    pts: &[f64],
    ws: &[f64],
    s_i: &[f64],
    e_i: &[f64],
    rhs_i: &mut [f64],
    angles: &mut [Angle],
    largest: &mut f64,
) -> bool {
    match lin {
        Linearise::Target => conditions_at(d, pts, ws, s_i, rhs_i, angles)
            .map(|f| *largest = largest.max(f))
            .is_some(),
        Linearise::Curve(_) => crate::average::hessian_apply(d, pts, ws, s_i, e_i, rhs_i, angles),
    }
}

/// Where [`newton_step`] linearises row `i` and takes its right-hand side
/// from.
#[derive(Debug, Clone, Copy)]
enum Linearise<'r> {
    /// At the curve point `s_i` (`on_curve`), the right-hand side `H_i e_i`
    /// for the miss `e_i` in `resid`; with rows, where and as their sample
    /// solves left them ([`linearised_row`]).
    Curve(Option<&'r [Row]>),
    /// At the target `c_i` (passed as `on_curve`), the right-hand side
    /// `-F_i = -sum_j N_j(t_i) l_(c_i)(p_j)` ([`conditions_at`]): Newton's
    /// method on the interpolation conditions themselves (`resid` is not
    /// read). The matrix is the same one, evaluated at `c_i`.
    Target,
}

/// `out = -sum_j w_j l_q(p_j)` (minus the gradient of the averaged squared
/// distance at `q`: zero exactly where `q` is the weighted average of the
/// unit `points`, given that one exists) and the angles from `q` to the
/// points in `angles`. Returns `|out|`, or `None` when a point is at least
/// a right angle from `q` (the interpolation conditions are then left to
/// the sample solves, which decide whether an average exists) or the result
/// is not finite.
fn conditions_at<D: Dim>(
    d: D,
    points: &[f64],
    weights: &[f64],
    q: &[f64],
    out: &mut [f64],
    angles: &mut [Angle],
) -> Option<f64> {
    let n = d.n();
    let (q, out) = (&q[..n], &mut out[..n]);
    out.fill(0.0);
    for ((p, &w), a) in points.chunks_exact(n).zip(weights).zip(angles.iter_mut()) {
        let p = &p[..n];
        let c = dot(p, q);
        if !(c > 0.0) {
            return None;
        }
        let mut r = d.vector();
        let r = &mut r.as_mut()[..n];
        for k in 0..n {
            r[k] = p[k] - c * q[k];
        }
        let sn = norm(r);
        let theta = atan2_nonneg(sn, c);
        *a = Angle { theta, s: sn, c };
        let f = if sn > 0.0 { w * theta / sn } else { w };
        for k in 0..n {
            out[k] -= f * r[k];
        }
    }
    let size = norm(out);
    size.is_finite().then_some(size)
}

/// A step of [`direct_newton`] that lands within this (radians, up to a
/// modest constant) is its last: a Newton step of at most `1e-9` rad (the
/// next miss is about its square), a chord step whose length times the
/// factor's distance is as small. The sample solves then confirm it.
const DIRECT_LANDING: f64 = 1e-18;

/// Once the control points are within this (radians) of where the matrix
/// was last factored, [`direct_newton`] takes chord steps with that factor:
/// each lowers `|F|` by a factor of about this distance times a modest
/// constant (the matrix's relative change), and costs the right-hand side
/// and the two triangular solves instead of the assembly and factoring.
const DIRECT_CHORD_MOVE: f64 = 1e-4;

/// Newton's method on the interpolation conditions `F_i(p) = sum_j
/// N_j(t_i) l_(c_i)(p_j) = 0` (the target `c_i` is then a critical point of
/// the averaged squared distance to the control points `p_j` weighted by
/// `N_j(t_i)`), from the control points in `ctrl`. No average is solved on
/// the way: a step costs the assembly and factoring of the Newton system at
/// the targets, or, once the control points are within
/// [`DIRECT_CHORD_MOVE`] of where it was last factored, only its right-hand
/// side and solves (a chord step).
///
/// Stops after a step that lands within [`DIRECT_LANDING`] or after `cap`
/// steps; where a step cannot be taken or the largest `|F_i|` fails to fall,
/// it stops with `ctrl` back at the iterate before the last step (the start,
/// or one of smaller `|F|`). Returns the steps taken. `ctrl` is left for
/// [`solve_control_points`]' sample solves to verify: a critical point that
/// is not the average, or a miss the steps did not remove, is theirs to
/// find and mend. `keep` and `step` are scratch.
#[allow(clippy::too_many_arguments)]
fn direct_newton<D: Dim>(
    d: D,
    lu: &BandedLu,
    targets: &[f64],
    ctrl: &mut [f64],
    step: &mut [f64],
    keep: &mut Vec<f64>,
    work: &mut BlockWork,
    cap: usize,
) -> usize {
    let mut largest = f64::INFINITY;
    let mut steps = 0;
    // How far the control points moved since the factored matrix's point.
    let mut since_factored = f64::INFINITY;
    keep.clear();
    keep.extend_from_slice(ctrl);
    while steps < cap {
        let chord = since_factored <= DIRECT_CHORD_MOVE;
        let ok = if chord {
            chord_step(d, lu, ctrl, targets, step, work, Linearise::Target)
        } else {
            newton_step(d, lu, ctrl, targets, step, work, Linearise::Target)
        };
        // A step that cannot be taken (a control point a right angle or
        // more from a target, a vanishing pivot) or that does not lower the
        // largest |F_i| follows one that went too far: back to where that
        // one started, the best iterate known.
        if !ok || !(work.largest_rhs < largest) {
            ctrl.copy_from_slice(keep);
            break;
        }
        if !chord {
            since_factored = 0.0;
        }
        largest = work.largest_rhs;
        keep.copy_from_slice(ctrl);
        steps += 1;
        let moved = apply_step(d, ctrl, step, 1.0);
        // Where this step lands, from its rate: quadratic for a Newton
        // step, linear with the factor's distance for a chord step (up to
        // modest constants).
        let landing = moved * if chord { since_factored } else { moved };
        since_factored += moved;
        if landing <= DIRECT_LANDING {
            break;
        }
    }
    steps
}

/// What the last sample solve for one interpolated point left: its carry
/// (the point last evaluated, the angles there, the Hessian's factor) and
/// the index of its first blended control point.
#[derive(Debug)]
struct Row {
    carry: AngleCarry,
    first: usize,
}

impl Default for Row {
    fn default() -> Self {
        Row {
            carry: AngleCarry::keeping_factor(),
            first: 0,
        }
    }
}

/// Row `i` of the Newton system from what its sample solve left in `row`:
/// `rhs_i = H(q_i) e_i` by the kept factor, and in `angles` the angles from
/// `q_i` to the control points `from..=to` of non-zero weight in `lu`'s
/// row, in order. Returns `q_i` and the number of angles written, or `None`
/// (with `rhs_i` and `angles` unspecified) when the solve kept no factor or
/// an angle is missing; the caller then evaluates the Hessian at `s_i`
/// instead.
#[allow(clippy::too_many_arguments)]
#[inline]
fn linearised_row<'r, D: Dim>(
    d: D,
    lu: &BandedLu,
    i: usize,
    from: usize,
    to: usize,
    row: &'r Row,
    e_i: &[f64],
    rhs_i: &mut [f64],
    angles: &mut [Angle],
) -> Option<(&'r [f64], usize)> {
    let (q, kept, factor) = row.carry.linearisation()?;
    let mut used = 0;
    for j in from..=to {
        if lu.entry(i, j) == 0.0 {
            continue;
        }
        let a = kept.get(j.checked_sub(row.first)?)?;
        if a.theta.is_nan() || used == angles.len() {
            return None;
        }
        angles[used] = *a;
        used += 1;
    }
    factor_apply(d, factor, q, e_i, rhs_i).then_some((q, used))
}

/// A chord step is taken when the previous miss times the current one is at
/// most this (radians squared): it then lands within a small multiple of
/// that product of the solution, far below the default tolerance.
const CHORD_PRODUCT: f64 = 1e-17;

/// Buffers of [`newton_step`], kept across iterations.
#[derive(Debug, Default)]
struct BlockWork {
    /// With [`Linearise::Target`], the largest `|F_i|` of the last step
    /// (radians).
    largest_rhs: f64,
    /// The profile's `n x n` blocks, row by row.
    blocks: Vec<f64>,
    rhs: Vec<f64>,
    pts: Vec<f64>,
    ws: Vec<f64>,
    angles: Vec<Angle>,
    /// First and last stored block column of each block row.
    lo: Vec<usize>,
    hi: Vec<usize>,
    /// First block row reaching each block column.
    first_row: Vec<usize>,
    /// Index of each block row's first block.
    off: Vec<usize>,
    /// The last block row that column `r`'s elimination reaches.
    row_end: Vec<usize>,
    /// The factored diagonal block and one block of `L`.
    diag: Vec<f64>,
    lblk: Vec<f64>,
}

/// `out += w D`, with `D` the derivative of `l_s(p)` (see
/// [`log_derivative`]), written for fixed-size blocks.
#[inline(always)]
fn log_derivative_add<D: Dim>(d: D, s: &[f64], p: &[f64], angle: &Angle, w: f64, out: &mut [f64]) {
    let n = d.n();
    let out = &mut out[..n * n];
    let (s, p) = (&s[..n], &p[..n]);
    let (theta, sn, c) = (angle.theta, angle.s, angle.c);
    let gain = if sn > 0.0 { theta / sn } else { 1.0 };
    let wg = w * gain;
    for a in 0..n {
        for b in 0..n {
            out[a * n + b] += wg * ((a == b) as u8 as f64 - p[a] * p[b]);
        }
    }
    if sn > 1e-300 {
        let mut u = d.vector();
        let u = &mut u.as_mut()[..n];
        let mut up = d.vector();
        let up = &mut up.as_mut()[..n];
        let inv = 1.0 / sn;
        for a in 0..n {
            u[a] = (p[a] - c * s[a]) * inv;
            up[a] = c * u[a] - sn * s[a];
        }
        for a in 0..n {
            let (wu, wgu) = (w * u[a], wg * up[a]);
            for b in 0..n {
                out[a * n + b] += wu * up[b] - wgu * up[b];
            }
        }
    }
}

/// Replaces the residuals `e_i = l_(s_i)(c_i)` in `resid` by the Newton
/// step for the control points. Linearising `s_i = avg(p, N(t_i))` by the
/// implicit function theorem, `ds_i = H_i^(-1) sum_j N_j(t_i) D_ij dp_j`, where
/// `H_i` is the Hessian of the averaged squared distance at `s_i` and `D_ij`
/// the derivative of `l_(s_i)(p)` with respect to `p` at `p_j`: `1` along the
/// geodesic from `s_i` (carrying `p_j`'s outward direction to `s_i`'s) and
/// `theta / sin(theta)` across it. Near the solution `d l_s(c_i) / ds = -I`,
/// so the step solves
///
/// ```text
/// sum_j N_j(t_i) D_ij x_j + s_i (p_i . x_i) = H_i e_i      (i = 0..n)
/// ```
///
/// in ambient coordinates; the `s_i (p_i . x_i)` term, normal to the rest of
/// row `i`, makes `x_i` tangent at `p_i`. The matrix is block banded (blocks
/// of `d + 1`, block bandwidth `k`) and is solved by banded elimination
/// without pivoting. Returns `false` (leaving `resid` as it was) when a pivot
/// vanishes or `H_i` is not positive definite; the caller then takes the
/// collocation step.
#[cfg(test)]
fn newton_step_band<D: Dim>(
    d: D,
    lu: &BandedLu,
    ctrl: &[f64],
    on_curve: &[f64],
    resid: &mut [f64],
    work: &mut NewtonWork,
) -> bool {
    if !assemble_band(d, lu, ctrl, on_curve, resid, work) {
        return false;
    }
    let n = d.n();
    let size = lu.n * n;
    let bw = (lu.k + 1) * n - 1;
    let width = 2 * bw + 1;
    let NewtonWork {
        m,
        rhs,
        first_col,
        first_row,
        row_last,
        col_last,
        ..
    } = work;
    let at = |r: usize, c: usize| r * width + (c + bw - r);
    // Elimination of column r touches rows r+1..=row_last[r] (those whose
    // profile starts at or before r) and columns r+1..=col_last[r]; both are
    // non-decreasing in r and within the band.
    row_last.clear();
    row_last.resize(size, 0);
    col_last.clear();
    col_last.resize(size, 0);
    {
        let mut i = 0;
        let mut c = 0;
        for r in 0..size {
            while i + 1 < size && first_col[(i + 1) / n] * n <= r {
                i += 1;
            }
            while c + 1 < size && first_row[(c + 1) / n] * n <= r {
                c += 1;
            }
            row_last[r] = i.max(r).min(r + bw);
            col_last[r] = c.max(r).min(r + bw);
        }
    }
    // Banded Gaussian elimination without pivoting. Row i's entries in
    // columns r+1..=last are contiguous in band storage, as are row r's.
    for r in 0..size {
        let piv = m[at(r, r)];
        if !(piv.abs() > 1e-12) {
            return false;
        }
        let len = col_last[r] - r;
        for i in r + 1..=row_last[r] {
            let f = m[at(i, r)] / piv;
            if f == 0.0 {
                continue;
            }
            let (head, tail) = m.split_at_mut(i * width);
            let from = at(r, r + 1);
            let row_r = &head[from..from + len];
            let to = r + 1 + bw - i;
            tail[to..to + len]
                .iter_mut()
                .zip(row_r)
                .for_each(|(a, b)| *a -= f * b);
            rhs[i] -= f * rhs[r];
        }
    }
    for r in (0..size).rev() {
        let mut v = rhs[r];
        for c in r + 1..=col_last[r] {
            v -= m[at(r, c)] * rhs[c];
        }
        rhs[r] = v / m[at(r, r)];
    }
    if rhs.iter().any(|x| !x.is_finite()) {
        return false;
    }
    resid.copy_from_slice(rhs);
    true
}

/// The Newton system of [`newton_step_band`] in band storage (`work.m`,
/// row `r` at `r * width`, column `c` at offset `c + bw - r`, with
/// `bw = (k + 1)(d + 1) - 1` and `width = 2 bw + 1`) and its right-hand side
/// `H_i e_i` (`work.rhs`), before elimination; also the block profile
/// (`work.first_col`, `work.first_row`). `false` when `H_i` is not positive
/// definite.
#[cfg(test)]
fn assemble_band<D: Dim>(
    d: D,
    lu: &BandedLu,
    ctrl: &[f64],
    on_curve: &[f64],
    resid: &[f64],
    work: &mut NewtonWork,
) -> bool {
    let n = d.n();
    let count = lu.n;
    let k = lu.k;
    let size = count * n;
    let bw = (k + 1) * n - 1;
    let width = 2 * bw + 1;
    let NewtonWork {
        m,
        rhs,
        dblock,
        pts,
        ws,
        angles,
        first_col,
        first_row,
        ..
    } = work;
    // The block profile: block row i is non-zero from block column
    // first_col[i] on (the first basis function non-zero at t_i, or i), and
    // block column j from block row first_row[j] on. Elimination without
    // pivoting fills in only inside this envelope, so its loops run over
    // it instead of the full band: for points at the knots of uniform
    // knots (three basis functions per row) that is about half the band.
    first_col.clear();
    first_col.resize(count, usize::MAX);
    first_row.clear();
    first_row.resize(count, usize::MAX);
    m.clear();
    m.resize(size * width, 0.0);
    rhs.clear();
    rhs.resize(size, 0.0);
    dblock.resize(n * n, 0.0);
    angles.resize(2 * k + 1, Angle::default());
    let at = |r: usize, c: usize| r * width + (c + bw - r);
    for i in 0..count {
        let s_i = &on_curve[i * n..(i + 1) * n];
        let (lo, hi) = (i.saturating_sub(k), (i + k).min(count - 1));
        pts.clear();
        ws.clear();
        for j in lo..=hi {
            let w = lu.entry(i, j);
            if w != 0.0 {
                pts.extend_from_slice(&ctrl[j * n..(j + 1) * n]);
                ws.push(w);
            }
        }
        let total: f64 = ws.iter().sum();
        ws.iter_mut().for_each(|w| *w /= total);
        let angles = &mut angles[..ws.len()];
        if !crate::average::hessian_apply(
            d,
            pts,
            ws,
            s_i,
            &resid[i * n..(i + 1) * n],
            &mut rhs[i * n..(i + 1) * n],
            angles,
        ) {
            return false;
        }
        let mut used = 0;
        first_col[i] = first_col[i].min(i);
        first_row[i] = first_row[i].min(i);
        for j in lo..=hi {
            let w = lu.entry(i, j) / total;
            if w == 0.0 {
                continue;
            }
            first_col[i] = first_col[i].min(j);
            first_row[j] = first_row[j].min(i);
            log_derivative(d, s_i, &ctrl[j * n..(j + 1) * n], &angles[used], dblock);
            used += 1;
            for a in 0..n {
                for b in 0..n {
                    m[at(i * n + a, j * n + b)] += w * dblock[a * n + b];
                }
            }
        }
        let p_i = &ctrl[i * n..(i + 1) * n];
        for a in 0..n {
            for b in 0..n {
                m[at(i * n + a, i * n + b)] += s_i[a] * p_i[b];
            }
        }
    }
    true
}

/// Buffers of [`newton_step_band`], kept across iterations.
#[cfg(test)]
#[derive(Debug, Default)]
struct NewtonWork {
    m: Vec<f64>,
    rhs: Vec<f64>,
    dblock: Vec<f64>,
    pts: Vec<f64>,
    ws: Vec<f64>,
    angles: Vec<Angle>,
    first_col: Vec<usize>,
    first_row: Vec<usize>,
    row_last: Vec<usize>,
    col_last: Vec<usize>,
}

/// The derivative of `l_s(p)` with respect to `p` (unit vectors), as an
/// ambient `n x n` matrix (row-major) acting on tangent vectors at `p`:
/// `D = u u_p^T + theta / sin(theta) (I - u_p u_p^T - p p^T)`, with `u` the
/// unit direction from `s` towards `p` at `s` and `u_p = cos(theta) u -
/// sin(theta) s` the same geodesic's direction at `p`. `angle` is the angle
/// from `s` to `p` with its sine and cosine, already at hand.
fn log_derivative<D: Dim>(d: D, s: &[f64], p: &[f64], angle: &Angle, out: &mut [f64]) {
    let n = d.n();
    let (theta, sn, c) = (angle.theta, angle.s, angle.c);
    let gain = if sn > 0.0 { theta / sn } else { 1.0 };
    for a in 0..n {
        for b in 0..n {
            out[a * n + b] = gain * ((a == b) as u8 as f64 - p[a] * p[b]);
        }
    }
    if sn > 1e-300 {
        let mut u = d.vector();
        let u = u.as_mut();
        u.iter_mut()
            .zip(p.iter().zip(s))
            .for_each(|(uk, (pk, sk))| *uk = (pk - c * sk) / sn);
        let mut up = d.vector();
        let up = up.as_mut();
        up.iter_mut()
            .zip(u.iter().zip(s))
            .for_each(|(o, (uk, sk))| *o = c * uk - sn * sk);
        for a in 0..n {
            for b in 0..n {
                out[a * n + b] += u[a] * up[b] - gain * up[a] * up[b];
            }
        }
    }
}

/// The state a damped collocation step returns to.
#[derive(Debug, Default)]
struct Base {
    ctrl: Vec<f64>,
    step: Vec<f64>,
    on_curve: Vec<f64>,
    /// Its largest miss (infinite before the first evaluation).
    miss: f64,
    /// Fraction of `step` last tried (0 before the first step).
    alpha: f64,
}

/// `out = l_s(c)` (as [`log_map`]) for `D`'s length, with the crate's
/// `atan2_nonneg` (within 1 ulp of the library's `atan2`); returns `|out|`.
#[inline(always)]
fn residual_log<D: Dim>(d: D, s: &[f64], c: &[f64], out: &mut [f64]) -> f64 {
    let n = d.n();
    let (s, c, out) = (&s[..n], &c[..n], &mut out[..n]);
    let cs = dot(c, s);
    for k in 0..n {
        out[k] = c[k] - cs * s[k];
    }
    let sn = norm(out);
    // theta / sin(theta), as `theta_over_sin` in sphere.rs.
    let f = if sn > 0.0 {
        atan2_nonneg(sn, cs) / sn * (sn * sn + cs * cs).sqrt()
    } else if cs > 0.0 {
        1.0
    } else {
        0.0
    };
    out.iter_mut().for_each(|o| *o *= f);
    norm(out)
}

/// The smallest fraction of a collocation step tried before the step is
/// taken even though it does not lower the miss.
const MIN_STEP: f64 = 1.0 / 1024.0;

/// Moves each control point `p_j` by `alpha` times its correction `step_j`,
/// carried to `p_j`'s tangent plane, along the great circle. Returns the
/// longest move (radians).
fn apply_step<D: Dim>(d: D, ctrl: &mut [f64], step: &[f64], alpha: f64) -> f64 {
    let n = d.n();
    let mut e = d.vector();
    let e = &mut e.as_mut()[..n];
    let mut longest = 0.0f64;
    for (p, x) in ctrl.chunks_exact_mut(n).zip(step.chunks_exact(n)) {
        let (p, x) = (&mut p[..n], &x[..n]);
        let off = alpha * dot(x, p);
        e.iter_mut()
            .zip(x.iter().zip(p.iter()))
            .for_each(|(ek, (xk, pk))| *ek = alpha * xk - off * pk);
        let a = norm(e);
        longest = longest.max(a);
        let (c, s) = cos_sinc(a);
        p.iter_mut()
            .zip(e.iter())
            .for_each(|(pk, ek)| *pk = c * *pk + s * ek);
        let l = norm(p);
        p.iter_mut().for_each(|x| *x /= l);
    }
    longest
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};

    /// `count` unit points in order along a wavy path of `spread` radians
    /// around a random centre in `R^dim`.
    fn path(seed: u64, dim: usize, count: usize, spread: f64) -> Vec<f64> {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let gauss = |rng: &mut rand::rngs::StdRng| -> Vec<f64> {
            (0..dim).map(|_| rng.random_range(-1.0..1.0)).collect()
        };
        let c = gauss(&mut rng);
        let (u, v) = (gauss(&mut rng), gauss(&mut rng));
        (0..count)
            .flat_map(|i| {
                let f = (i as f64 + rng.random_range(-0.3..0.3)) / (count - 1) as f64 - 0.5;
                let side = rng.random_range(-0.3..0.3);
                let mut p: Vec<f64> = (0..dim)
                    .map(|k| c[k] / norm(&c) + spread * (f * u[k] + side * f * v[k]))
                    .collect();
                let l = norm(&p);
                p.iter_mut().for_each(|x| *x /= l);
                p
            })
            .collect()
    }

    /// `F_i = sum_j N_j(t_i) l_(c_i)(p_j)` (targets `c_i`, control points
    /// `p_j`) for every row, flat, from the crate's log map (not
    /// `conditions_at`).
    fn own_conditions(n: usize, lu: &BandedLu, targets: &[f64], ctrl: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; lu.n * n];
        let mut l = vec![0.0; n];
        for (i, f) in out.chunks_exact_mut(n).enumerate() {
            let p = &targets[i * n..(i + 1) * n];
            let sum: f64 = (0..lu.n).map(|j| lu.entry(i, j)).sum();
            for j in 0..lu.n {
                let w = lu.entry(i, j) / sum;
                if w != 0.0 {
                    log_map(p, &ctrl[j * n..(j + 1) * n], &mut l);
                    f.iter_mut().zip(&l).for_each(|(fk, lk)| *fk += w * lk);
                }
            }
        }
        out
    }

    fn largest_row(n: usize, v: &[f64]) -> f64 {
        v.chunks_exact(n).map(norm).fold(0.0, f64::max)
    }

    /// A random path (see [`path`]) and the solver's Euclidean start for it.
    fn random_start(
        seed: u64,
        n: usize,
        count: usize,
        degree: usize,
        spread: f64,
        uniform: bool,
    ) -> Option<(Vec<f64>, BandedLu, Vec<f64>)> {
        let targets = path(seed, n, count, spread);
        let kind = if uniform { Parametrization::Uniform } else { Parametrization::Chordal };
        let (lu, ctrl) = euclidean_start(n, &targets, degree, kind)?;
        Some((targets, lu, ctrl))
    }

    /// The Euclidean start of the solver for `targets`: its collocation
    /// matrix and the control points.
    fn euclidean_start(
        n: usize,
        targets: &[f64],
        degree: usize,
        kind: Parametrization,
    ) -> Option<(BandedLu, Vec<f64>)> {
        let t = parameters(targets, n, kind).ok()?;
        let count = t.len();
        let degree = degree.min(count - 1);
        let knots = KnotVector::new(averaged_knots(&t, degree), degree, count).ok()?;
        let lu = BandedLu::new(&t, &knots).ok()?;
        let mut ctrl = targets.to_vec();
        dispatch_dim!(n, |d| lu.solve(d, &mut ctrl));
        for p in ctrl.chunks_exact_mut(n) {
            let l = norm(p);
            p.iter_mut().for_each(|x| *x /= l);
        }
        Some((lu, ctrl))
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]

        /// `conditions_at` is minus the weighted sum of log maps (the
        /// crate's `log_map`, written apart from it), and vanishes at the
        /// weighted average.
        #[test]
        fn conditions_are_the_averaging_gradient(
            seed in any::<u64>(),
            n in 2usize..=5,
            m in 2usize..=8,
            spread in 1e-6f64..1.4,
        ) {
            let pts = path(seed, n, m, spread);
            let mut rng = rand::rngs::StdRng::seed_from_u64(seed ^ 1);
            let mut ws: Vec<f64> = (0..m).map(|_| rng.random_range(0.05..1.0)).collect();
            let sum: f64 = ws.iter().sum();
            ws.iter_mut().for_each(|w| *w /= sum);
            let rows: Vec<&[f64]> = pts.chunks_exact(n).collect();
            let avg = crate::weighted_average(&rows, &ws, &AverageParams::default()).unwrap();
            let q = &pts[..n];
            let mut own = vec![0.0; n];
            let mut l = vec![0.0; n];
            for (p, w) in rows.iter().zip(&ws) {
                log_map(q, p, &mut l);
                own.iter_mut().zip(&l).for_each(|(o, lk)| *o -= w * lk);
            }
            let mut out = vec![0.0; n];
            let mut angles = vec![Angle::default(); m];
            let size = dispatch_dim!(n, |d| conditions_at(d, &pts, &ws, q, &mut out, &mut angles));
            if let Some(size) = size {
                let gap = own.iter().zip(&out).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
                prop_assert!(gap <= 8.0 * f64::EPSILON * spread.max(1e-300) + 1e-300, "gap {gap:e}");
                prop_assert!((size - norm(&own)).abs() <= 8.0 * f64::EPSILON * spread + 1e-300);
                for (a, p) in angles.iter().zip(&rows) {
                    prop_assert!((a.theta - angle(q, p)).abs() <= 4.0 * f64::EPSILON * (1.0 + a.theta));
                }
            } else {
                // Refused only where a point is a right angle or more away.
                prop_assert!(rows.iter().any(|p| dot(p, q) <= 0.0));
            }
            let at = dispatch_dim!(n, |d| conditions_at(d, &pts, &ws, &avg.point, &mut out, &mut angles));
            match at {
                Some(f) => prop_assert!(f <= 1e-14, "|F| at the average {f:e}"),
                None => prop_assert!(rows.iter().any(|p| dot(p, &avg.point) <= 0.0)),
            }
        }

        /// The step of `newton_step` at the targets is Newton's step for
        /// the interpolation conditions: the derivative of `F` along it,
        /// by central differences of `F` computed with the crate's log map,
        /// is `-F` (`J x = -F`), to the differences' own error. A matrix
        /// off by a relative `1e-3` fails it.
        #[test]
        fn target_step_is_newtons_step_for_the_conditions(
            seed in any::<u64>(),
            n in 2usize..=5,
            count in 3usize..=16,
            degree in 1usize..=5,
            spread in 0.05f64..1.2,
            uniform in any::<bool>(),
        ) {
            let Some((targets, lu, ctrl)) = random_start(seed, n, count, degree, spread, uniform) else {
                return Ok(());
            };
            let f0 = own_conditions(n, &lu, &targets, &ctrl);
            let size = largest_row(n, &f0);
            if size < 1e-8 {
                // Linear curves, and others the Euclidean start already
                // interpolates: nothing to differentiate against.
                return Ok(());
            }
            let mut work = BlockWork::default();
            let mut step = vec![0.0; targets.len()];
            let ok = dispatch_dim!(n, |d| newton_step(d, &lu, &ctrl, &targets, &mut step, &mut work, Linearise::Target));
            prop_assume!(ok);
            // F is a sum of log maps up to about `spread` long that cancel
            // down to `size`: the two computations agree to their rounding.
            let agree = 64.0 * f64::EPSILON * (1.0 + spread);
            prop_assert!((work.largest_rhs - size).abs() <= agree, "{:e} {size:e}", work.largest_rhs);
            let h = 1e-4 / largest_row(n, &step);
            let moved = |alpha: f64| {
                let mut c = ctrl.clone();
                dispatch_dim!(n, |d| apply_step(d, &mut c, &step, alpha));
                own_conditions(n, &lu, &targets, &c)
            };
            let (plus, minus) = (moved(h), moved(-h));
            let gap = (0..f0.len())
                .map(|k| ((plus[k] - minus[k]) / (2.0 * h) + f0[k]).abs())
                .fold(0.0, f64::max);
            prop_assert!(gap <= 1e-5 * size, "|J x + F| {gap:e}, |F| {size:e}");
        }

        /// The direct iteration (full steps, then chord steps) either ends
        /// on the interpolation conditions (`|F_i|` from the crate's log map
        /// at the rounding floor) or hands back control points no worse
        /// than its start.
        #[test]
        fn direct_newton_lands_on_the_conditions(
            seed in any::<u64>(),
            n in 2usize..=5,
            count in 3usize..=16,
            degree in 1usize..=5,
            spread in 0.05f64..1.2,
            uniform in any::<bool>(),
        ) {
            let Some((targets, lu, mut ctrl)) = random_start(seed, n, count, degree, spread, uniform) else {
                return Ok(());
            };
            let (mut step, mut keep) = (vec![0.0; targets.len()], Vec::new());
            let mut work = BlockWork::default();
            let start = largest_row(n, &own_conditions(n, &lu, &targets, &ctrl));
            let steps = dispatch_dim!(n, |d| direct_newton(d, &lu, &targets, &mut ctrl, &mut step, &mut keep, &mut work, 50));
            let left = largest_row(n, &own_conditions(n, &lu, &targets, &ctrl));
            prop_assert!(left <= 1e-15 || left <= start, "{steps} steps: |F| {start:e} -> {left:e}");
        }
    }

    /// Both Newton steps (whether each was taken, and the step) and the
    /// condition number of the system they solve.
    struct Steps {
        ok_block: bool,
        block: Vec<f64>,
        ok_band: bool,
        band: Vec<f64>,
        kappa: f64,
    }

    /// Both Newton steps from the same state: the Euclidean start, the
    /// curve points there (averages of the blended control points) and the
    /// residuals to the targets. `None` when that state has no average.
    fn both_steps<D: Dim>(
        d: D,
        targets: &[f64],
        degree: usize,
        kind: Parametrization,
    ) -> Option<Steps> {
        let n = d.n();
        let (lu, ctrl) = euclidean_start(n, targets, degree, kind)?;
        let count = lu.n;
        let mut on_curve = vec![0.0; count * n];
        let mut resid = vec![0.0; count * n];
        for i in 0..count {
            let (pts, ws): (Vec<&[f64]>, Vec<f64>) = (0..count)
                .filter(|&j| lu.entry(i, j) != 0.0)
                .map(|j| (&ctrl[j * n..(j + 1) * n], lu.entry(i, j)))
                .unzip();
            let avg = crate::weighted_average(&pts, &ws, &AverageParams::default()).ok()?;
            on_curve[i * n..(i + 1) * n].copy_from_slice(&avg.point);
            log_map(
                &avg.point,
                &targets[i * n..(i + 1) * n],
                &mut resid[i * n..(i + 1) * n],
            );
        }
        let kappa = condition_number(d, &lu, &ctrl, &on_curve, &resid)?;
        let (mut block, mut band) = (resid.clone(), resid.clone());
        let ok_block = newton_step(
            d,
            &lu,
            &ctrl,
            &on_curve,
            &mut block,
            &mut BlockWork::default(),
            Linearise::Curve(None),
        );
        let ok_band = newton_step_band(
            d,
            &lu,
            &ctrl,
            &on_curve,
            &mut band,
            &mut NewtonWork::default(),
        );
        Some(Steps {
            ok_block,
            block,
            ok_band,
            band,
            kappa,
        })
    }

    /// The infinity-norm condition number `||J|| ||J^(-1)||` of the Newton
    /// system that both steps solve, from its dense copy (the band
    /// assembly) inverted by partial pivoting (`dense_solve`, another
    /// elimination than either step's). `None` when `H_i` is not positive
    /// definite or the matrix is singular.
    fn condition_number<D: Dim>(
        d: D,
        lu: &BandedLu,
        ctrl: &[f64],
        on_curve: &[f64],
        resid: &[f64],
    ) -> Option<f64> {
        let n = d.n();
        let size = lu.n * n;
        let bw = (lu.k + 1) * n - 1;
        let width = 2 * bw + 1;
        let mut work = NewtonWork::default();
        if !assemble_band(d, lu, ctrl, on_curve, resid, &mut work) {
            return None;
        }
        let mut dense = vec![0.0; size * size];
        for r in 0..size {
            for c in r.saturating_sub(bw)..(r + bw + 1).min(size) {
                dense[r * size + c] = work.m[r * width + (c + bw - r)];
            }
        }
        let row_sum = |m: &[f64]| {
            m.chunks_exact(size)
                .map(|row| row.iter().map(|x| x.abs()).sum::<f64>())
                .fold(0.0f64, f64::max)
        };
        let norm_j = row_sum(&dense);
        let mut inv = vec![0.0; size * size];
        (0..size).for_each(|i| inv[i * size + i] = 1.0);
        if !dense_solve(&mut dense, size, &mut inv, size) {
            return None;
        }
        Some(norm_j * row_sum(&inv))
    }

    /// Whether both steps were taken (and agree; a disagreement panics).
    fn compare(targets: &[f64], dim: usize, degree: usize, kind: Parametrization) -> bool {
        let got = dispatch_dim!(dim, |d| both_steps(d, targets, degree, kind));
        let Some(Steps {
            ok_block,
            block,
            ok_band,
            band,
            kappa,
        }) = got
        else {
            return false;
        };
        assert_eq!(ok_block, ok_band, "one solver failed, the other did not");
        if !ok_block {
            return false;
        }
        let scale = band.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let diff = block
            .iter()
            .zip(&band)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        // The same elimination without pivoting in another order: rounding
        // differences only. Each solution's forward error is bounded by
        // about size * eps * kappa relative to the solution (a backward
        // stable solve of a system of condition kappa), so their difference
        // by twice that.
        let size = block.len() as f64;
        let bound = 2.0 * size * f64::EPSILON * kappa;
        if std::env::var_os("SPHSPLINE_PRINT_STEP_RATIO").is_some() {
            eprintln!("ratio {:e} kappa {kappa:e}", diff / (bound * scale.max(1e-300)));
        }
        assert!(
            diff <= bound * scale.max(1e-300),
            "block and band Newton steps differ by {diff:e} (scale {scale:e}, \
             condition number {kappa:e}, bound {bound:e} relative)"
        );
        true
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]
        #[test]
        fn block_newton_step_equals_the_band_step(
            seed in any::<u64>(),
            dim in 2usize..=5,
            count in 2usize..=16,
            degree in 1usize..=5,
            spread in 0.01f64..1.6,
            kind in 0usize..3,
        ) {
            let kind = [
                Parametrization::Uniform,
                Parametrization::Chordal,
                Parametrization::Centripetal,
            ][kind];
            compare(&path(seed, dim, count, spread), dim, degree, kind);
        }
    }

    /// Regression (found by `block_newton_step_equals_the_band_step` on
    /// 2026-12-17): a degree-5 chordal curve through 8 points on `S^1`,
    /// where the steps differ by 1.2e-10 relative: its Newton system's
    /// condition number is large, and the old fixed tolerance (1e-12
    /// relative) did not allow for it.
    #[test]
    fn block_newton_step_equals_the_band_step_on_an_ill_conditioned_system() {
        let p = path(1764351490437709116, 2, 8, 1.2559006068065186);
        assert!(compare(&p, 2, 5, Parametrization::Chordal));
    }

    #[test]
    fn block_newton_step_equals_the_band_step_on_the_authors_workload() {
        // Uniform cubic, 12 points (block tridiagonal inside the profile),
        // every degree on 12 chordal points, and a Dyn dimension (6): every
        // case must reach the comparison.
        for seed in 0..20 {
            for dim in [3, 4] {
                let p = path(seed, dim, 12, 0.9);
                assert!(compare(&p, dim, 3, Parametrization::Uniform));
                for degree in 1..=5 {
                    assert!(compare(&p, dim, degree, Parametrization::Chordal));
                }
            }
            assert!(compare(&path(seed, 6, 9, 0.8), 6, 3, Parametrization::Chordal));
        }
    }
}
