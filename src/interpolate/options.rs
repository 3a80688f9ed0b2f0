//! What an interpolation is asked for and what it returns: the solvers,
//! refinement, the parameters of a call and the interpolant.

use crate::curve::SphereBSpline;
use crate::iteration::Iteration;

use super::params::Parametrization;

/// The iteration that solves for the control points.
///
/// ```
/// use sphspline::{interpolate, InterpolationParams, Solver};
/// let h = 0.5f64.sqrt();
/// let keys = [[1.0, 0.0, 0.0], [h, h, 0.0], [0.0, h, h], [0.0, 0.0, 1.0], [h, 0.0, h]];
/// let by = |solver| interpolate(&keys, None, &InterpolationParams { solver, ..Default::default() });
/// let (slow, newton) = (by(Solver::FixedPoint)?, by(Solver::Newton)?);
/// // One interpolant, whichever iteration finds it; Newton in far fewer steps.
/// let (a, b) = (slow.curve.eval(0.4)?, newton.curve.eval(0.4)?);
/// assert!(a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-13));
/// assert!(newton.iterations < slow.iterations);
/// # Ok::<(), sphspline::Error>(())
/// ```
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
/// curve, see [`interpolate`](super::interpolate)), until consecutive points are at most
/// [`REFINE_STEP`] apart, and interpolates them all classically: still a
/// B-spline curve of spherical averages (`C^(k-1)`, simple knots), through
/// every given point to the tolerance, with more control points than points.
/// Closed curves are refined alike (the closing interval too, by the
/// closed solver).
///
/// ```
/// use sphspline::{interpolate, Construction, Error, InterpolationParams, Refine};
/// // A zigzag with steps of about 60 degrees: no classic cubic through it.
/// let keys: Vec<[f64; 3]> = (0..6)
///     .map(|i| [f64::from(i).cos(), f64::from(i).sin(), if i % 2 == 0 { 0.5 } else { -0.5 }])
///     .collect();
/// let never = InterpolationParams { refine: Refine::Never, ..Default::default() };
/// let e = interpolate(&keys, None, &never).unwrap_err();
/// assert!(matches!(e.root(), Error::Infeasible { .. }));
/// let auto = interpolate(&keys, None, &InterpolationParams::default())?;
/// assert!(auto.construction == Construction::Refined && auto.curve.len() > keys.len());
/// # Ok::<(), sphspline::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub enum Refine {
    /// The classic interpolant when it exists (and evaluates soundly, see
    /// [`interpolate`](super::interpolate)), else a refined one.
    #[default]
    Auto,
    /// Only the classic interpolant; [`Error::Infeasible`](crate::Error::Infeasible) when it does not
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

/// Consecutive points within this many radians of antipodal have no
/// shortest arc between them ([`Error::AntipodalPoints`](crate::Error::AntipodalPoints)).
pub const ANTIPODAL_ANGLE: f64 = 1e-9;

/// Default largest miss `max_i theta(s(t_i), c_i)`, in radians.
pub const DEFAULT_INTERPOLATION_TOLERANCE: f64 = 1e-14;

/// Knobs of the interpolation.
///
/// ```
/// use sphspline::{interpolate, InterpolationParams};
/// use std::f64::consts::FRAC_PI_4;
/// // Eight points around the equator, in a loop back to the first at t = 8.
/// let keys: Vec<[f64; 3]> = (0..8)
///     .map(|i| [(FRAC_PI_4 * i as f64).cos(), (FRAC_PI_4 * i as f64).sin(), 0.0])
///     .collect();
/// let times: Vec<f64> = (0..=8).map(f64::from).collect();
/// let params = InterpolationParams { closed: true, ..InterpolationParams::default() };
/// let lp = interpolate(&keys, Some(&times), &params)?;
/// assert!(lp.curve.is_closed());
/// // Evenly spaced on a great circle: the loop is the equator at constant speed.
/// for t in [0.5, 3.3, 7.9] {
///     let (p, a) = (lp.curve.eval(t)?, FRAC_PI_4 * t);
///     assert!((p[0] - a.cos()).abs() < 1e-13 && (p[1] - a.sin()).abs() < 1e-13);
/// }
/// # Ok::<(), sphspline::Error>(())
/// ```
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
    pub average: Iteration,
    /// A closed curve (a loop back to the first point): periodic knots, the
    /// collocation system cyclic (see [`interpolate`](super::interpolate)).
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
            average: Iteration::default(),
            closed: false,
            refine: Refine::Auto,
        }
    }
}

/// An interpolating curve and how it was found.
///
/// ```
/// use sphspline::{interpolate, Construction, InterpolationParams, Refine};
/// let h = 0.5f64.sqrt();
/// let keys = [[1.0, 0.0, 0.0], [h, h, 0.0], [0.0, h, h]];
/// let params = InterpolationParams::default(); // a cubic is asked for
/// let it = interpolate(&keys, None, &params)?;
/// // Three points carry at most a quadratic: the degree is lowered, and says so.
/// assert!(it.degree_lowered() && it.curve.degree() == 2);
/// assert!(it.residual <= params.tolerance);
/// assert_eq!((it.construction, it.curve.len()), (Construction::Classic, 3));
/// // Refined: points inserted between these 45-degree steps, more control
/// // points, and still through every key.
/// let fine = interpolate(&keys, None, &InterpolationParams { refine: Refine::Always, ..params })?;
/// assert!(fine.construction == Construction::Refined && fine.curve.len() > 3);
/// for (t, key) in fine.params.iter().zip(&keys) {
///     let p = fine.curve.eval(*t)?;
///     assert!(p.iter().zip(key).all(|(a, b)| (a - b).abs() < 1e-13));
/// }
/// # Ok::<(), sphspline::Error>(())
/// ```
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
