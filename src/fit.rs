//! Fitting spline curves on the sphere to noisy data: least squares and
//! smoothing splines.
//!
//! Given data points `y_k` on `S^d` with times `t_k` and weights `w_k >= 0`,
//! [`fit`] finds the control points `p_0..p_(m-1)` of a B-spline curve on the
//! sphere `s(t)` (knots fixed: clamped uniform on the data's time range, or
//! the caller's) that minimise
//!
//! ```text
//! F(p) = sum_k w_k theta(s(t_k), y_k)^2  +  lambda * R(p)
//! ```
//!
//! with `theta` the geodesic distance (radians) and `R` the roughness penalty
//! below. The weights are normalised to mean 1 over the points of positive
//! weight (as the averages normalise theirs to sum 1), so that the fit, its
//! `lambda` and its report depend only on their ratios: weights `c w` give
//! the fit of `w` for any `c > 0`. `lambda = 0` is the least-squares spline (scipy's
//! `make_lsq_spline` on the sphere); `lambda > 0` a smoothing spline
//! (P-splines, Eilers and Marx 1996), with `lambda` chosen by generalised
//! cross-validation on request ([`Smoothing::Gcv`]).
//!
//! # The roughness penalty
//!
//! `R` is the P-spline penalty on second divided differences of the control
//! points in tangent coordinates, over the Greville abscissae
//! `xi_j = (u_(j+1) + ... + u_(j+k)) / k` of the knots `u` (degree `k`):
//!
//! ```text
//! R = sum_(j=1..m-2) h_j |D_j|^2,    h_j = (xi_(j+1) - xi_(j-1)) / 2,
//! D_j = [ l_(p_j)(p_(j+1)) / (xi_(j+1) - xi_j) + l_(p_j)(p_(j-1)) / (xi_j - xi_(j-1)) ] / h_j
//! ```
//!
//! where `l_p(q)` is the log map at `p` (the tangent vector at `p` pointing
//! to `q`, of length `theta(p, q)`); terms with a zero gap between Greville
//! abscissae (a knot of multiplicity `k + 1`, where the curve may jump) are
//! left out. `D_j` is the discrete second derivative of the control polygon
//! at `p_j`, so `R` is a Riemann sum for the integral of the squared
//! acceleration of the control polygon, in rad^2 per unit of `t` cubed; in
//! the flat limit with uniform knots of spacing `delta` it is Eilers and
//! Marx's `sum |c_(j+1) - 2 c_j + c_(j-1)|^2 / delta^3`. `R` is invariant
//! under rotations and vanishes exactly when the control points lie on one
//! great circle with angles along it affine in `xi_j`, which is exactly when
//! the curve is a geodesic traversed at constant speed (on a great circle
//! the spherical average of points is the weighted mean of their angles, and
//! `sum_j xi_j N_j(t) = t`). That null space is the one of the integral of
//! the squared (covariant) acceleration of the curve itself, the penalty
//! preferred in issue #12, which needs the curve's second derivative; it is
//! left for when curves have one. So with `lambda -> infinity` the fit tends
//! to the weighted least-squares constant-speed geodesic, and data sampled
//! from such a geodesic is fitted exactly at every `lambda`.
//!
//! # The solver
//!
//! Levenberg-Marquardt (Gauss-Newton with Marquardt's diagonal damping,
//! started undamped) on the control points in tangent coordinates: each step
//! moves `p_j` to `exp_(p_j)(B_j x_j)`, with `B_j` an orthonormal basis of
//! the tangent plane at `p_j`. The residuals are `r_k = l_(s_k)(y_k)` (so
//! `|r_k| = theta(s_k, y_k)`) and `sqrt(lambda h_j) D_j`. Their Jacobians
//! are exact:
//!
//! - the curve point `s_k = s(t_k)` moves by the implicit function theorem
//!   applied to its optimality condition `sum_j N_j(t_k) l_s(p_j) = 0`:
//!   `ds_k = H_k^(-1) sum_j N_j(t_k) D_kj dp_j`, with `H_k` the Hessian of
//!   the averaged squared distance at `s_k` and `D_kj` the derivative of
//!   `l_s(p)` with respect to `p` at `p_j` (the blocks of the interpolation
//!   Newton solver, [`crate::interpolate`]);
//! - `l_s(y)` moves with `s` by `-K ds`, `K = u u^T + theta cot(theta)
//!   (I - s s^T - u u^T)` (`u` the unit direction from `s` to `y`), and with
//!   `p` by `D dp`.
//!
//! The normal matrix is block banded (blocks of `d`, `max(k, 2)` blocks off
//! the diagonal) and solved by banded Cholesky. The start is the Euclidean
//! version of the same problem in the tangent plane at the data's spherical
//! mean (data mapped there by the log map, control points mapped back by the
//! exp map). Each trial step gets a second-order correction (see
//! `second_order_correction`), which keeps steps along the curved set of
//! near-geodesic control polygons long when `lambda` is large; a step is
//! accepted when it does not raise `F` beyond `F`'s rounding error.
//! Iteration stops when the largest control-point step is at most
//! [`FitParams::step_tolerance`] radians, or when an accepted step lowers
//! `F` by at most [`FitParams::objective_tolerance`] times `F` while the
//! steps have stopped shrinking (the rounding floor). From `10^10` times the
//! balance of [`GCV_DECADES`] on ([`LIMIT_DECADES`]), where the normal
//! equations head for singularity in double precision, `lambda` is solved as
//! its limit instead, the best constant-speed geodesic, directly in the null
//! space of the penalty (`solve_limit`): any `lambda` up to `f64::MAX` gives
//! the geodesic fit. Normal equations that are singular all the same (data
//! that leave control points undetermined, weights of very different sizes)
//! are an error that says so; [`Smoothing::Gcv`] skips the values of
//! `lambda` that fail so and reports an error only when all fail.
//!
//! # Effective degrees of freedom and GCV
//!
//! At the solution, with `A = J^T W J + P` the Gauss-Newton normal matrix
//! (`P` the penalty's part), the effective degrees of freedom are the trace
//! of the linearised hat matrix, `edf = tr(A^(-1) J^T W J) = m d -
//! tr(A^(-1) P)` (the entries of `A^(-1)` needed are computed within the band,
//! Takahashi's recurrence). It counts scalar degrees of freedom: `m d` for
//! `lambda = 0`, 4 for a geodesic on `S^2` (its 2 end points' 2 coordinates each).
//! GCV (Craven and Wahba 1979) scores `V(lambda) = n RSS / (n - edf)^2` with
//! `n = d *` (number of points of positive weight) scalar observations and
//! `RSS = sum_k w_k theta_k^2`; [`Smoothing::Gcv`] evaluates it on a grid of
//! one value a decade and refines the best by golden-section search in
//! `log10 lambda` (see [`GCV_DECADES`]).
//!
//! # Not yet
//!
//! Closed curves (periodic knots) come with the closed curves of issue #11.

use crate::average::{weighted_average, AverageParams};
use crate::bspline::{basis_funs, find_span, KnotVector};
use crate::curve::{prepare_points, SampleKernel, SampleScratch, SphereBSpline};
use crate::dim::{dispatch_dim, Dim};
use crate::error::{Error, Result};
use crate::hemisphere::{find_hemisphere, Hemisphere};
use crate::interpolate::Parametrization;
use crate::location::Location;
use crate::sphere::{angle, cos_sinc, dot, log_map, norm};

/// The control points of the fitted curve: how many, or the knots.
#[derive(Debug, Clone, PartialEq)]
pub enum ControlPoints {
    /// This many control points, on clamped knots evenly spaced over the
    /// data's time range `[t_first, t_last]`.
    Count(usize),
    /// These knots (`m + k + 1` of them for `m` control points of degree
    /// `k`); every data time must lie in their domain `[u_k, u_m]`.
    Knots(Vec<f64>),
}

/// How much to smooth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Smoothing {
    /// This `lambda >= 0` (0: least squares).
    Fixed(f64),
    /// The `lambda` minimising generalised cross-validation.
    Gcv,
}

/// Default number of control points.
pub const DEFAULT_CONTROL_POINTS: usize = 10;

/// Default step tolerance: stop when no control point moves more than this
/// many radians.
pub const DEFAULT_STEP_TOLERANCE: f64 = 1e-12;

/// Default objective tolerance: stop when an accepted step lowers the
/// objective by at most this fraction of it and the steps no longer shrink
/// (the rounding floor).
pub const DEFAULT_OBJECTIVE_TOLERANCE: f64 = 1e-14;

/// GCV evaluates `lambda = scale * 10^e` for each integer `e` in this range,
/// where `scale = tr(B^T W B) / tr(Q)` balances the data and penalty terms of
/// the Euclidean start (`B` the collocation matrix, `Q` the penalty at
/// `lambda = 1`), then refines around the best by golden section to
/// [`GCV_LOG_TOLERANCE`] decades.
pub const GCV_DECADES: std::ops::RangeInclusive<i32> = -10..=3;

/// A smoothing `lambda` of at least `scale * 10^LIMIT_DECADES` (`scale` as
/// for [`GCV_DECADES`]) is solved as its limit `lambda -> infinity`, the
/// best constant-speed geodesic, directly (in the null space of the
/// penalty), for any `lambda` up to `f64::MAX`. The fit at `lambda` differs
/// from that limit by `O(scale / lambda)` relative, here `1e-10`, while
/// solving it as it stands would need normal equations of condition about
/// `lambda / scale`, singular in double precision from about `10^13`.
pub const LIMIT_DECADES: i32 = 10;

/// Step tolerance (radians) of the solves inside the GCV search; the chosen
/// `lambda` is then solved to [`FitParams::step_tolerance`].
pub const GCV_STEP_TOLERANCE: f64 = 1e-7;

/// Width, in decades of `lambda`, at which the GCV search stops.
pub const GCV_LOG_TOLERANCE: f64 = 0.05;

/// Knobs of [`fit`].
#[derive(Debug, Clone, PartialEq)]
pub struct FitParams {
    /// How many control points, or the knots.
    pub control_points: ControlPoints,
    /// Degree `k` (at least 1).
    pub degree: usize,
    /// The smoothing weight `lambda`, or GCV.
    pub smoothing: Smoothing,
    /// How times are chosen when none are given.
    pub parametrization: Parametrization,
    /// See [`DEFAULT_STEP_TOLERANCE`].
    pub step_tolerance: f64,
    /// See [`DEFAULT_OBJECTIVE_TOLERANCE`].
    pub objective_tolerance: f64,
    /// Give up after this many Levenberg-Marquardt trials (each evaluation of
    /// a step counts, accepted or not), per value of `lambda`.
    pub max_iterations: usize,
    /// Parameters of the averages evaluated inside.
    pub average: AverageParams,
}

impl Default for FitParams {
    fn default() -> Self {
        FitParams {
            control_points: ControlPoints::Count(DEFAULT_CONTROL_POINTS),
            degree: 3,
            smoothing: Smoothing::Gcv,
            parametrization: Parametrization::Chordal,
            step_tolerance: DEFAULT_STEP_TOLERANCE,
            objective_tolerance: DEFAULT_OBJECTIVE_TOLERANCE,
            max_iterations: 200,
            average: AverageParams::default(),
        }
    }
}

/// Diagnostics of a fit.
#[derive(Debug, Clone, PartialEq)]
pub struct FitReport {
    /// Levenberg-Marquardt trials for the final `lambda` (accepted and rejected).
    pub iterations: usize,
    /// Trials over all values of `lambda` tried (GCV), including the final ones.
    pub total_iterations: usize,
    /// The `lambda` used (chosen by GCV or given).
    pub lambda: f64,
    /// Weighted RMS angular residual `sqrt(sum w_k theta_k^2 / sum w_k)`, radians.
    pub rms_residual: f64,
    /// Largest angular residual over the points of positive weight, radians.
    pub max_residual: f64,
    /// `sum_k w_k theta_k^2` with the weights normalised to mean 1 (module
    /// docs), rad^2.
    pub rss: f64,
    /// The roughness `R` of the fitted curve (see the module docs); 0 for
    /// the large-smoothing limit ([`LIMIT_DECADES`]), whose control points
    /// lie in the penalty's null space (the formula gives rounding there).
    pub roughness: f64,
    /// The objective `rss + lambda * roughness`.
    pub objective: f64,
    /// Effective degrees of freedom (see the module docs).
    pub effective_dof: f64,
    /// The GCV score at `lambda`; infinite when `edf` reaches the number of
    /// scalar observations.
    pub gcv: f64,
    /// Values of `lambda` tried by the GCV search (empty for a fixed `lambda`).
    pub lambdas_tried: usize,
}

/// A fitted curve and how it was found.
#[derive(Debug, Clone, PartialEq)]
pub struct Fit {
    /// The curve.
    pub curve: SphereBSpline,
    /// The time of each data point (given, or from the parametrisation).
    pub times: Vec<f64>,
    /// The angular residual `theta(s(t_k), y_k)` of every data point
    /// (including those of zero weight), radians.
    pub residuals: Vec<f64>,
    /// Diagnostics.
    pub report: FitReport,
}

/// Fits a B-spline curve on the sphere to `points` (`d + 1` coordinates
/// each, normalised on input) at `times` (finite, non-decreasing; `None`:
/// from [`FitParams::parametrization`] on `[0, 1]`, zero-weight points
/// included) with `weights` (finite, `>= 0`, not all zero; `None`: all 1).
/// See the module docs for the objective and the method.
///
/// Errors: [`Error::Empty`], the point errors of the averages (with the
/// point's index), [`Error::LengthMismatch`] (weights),
/// [`Error::TimesMismatch`] (times), [`Error::InvalidParameter`] (bad knobs,
/// or normal equations singular in double precision),
/// [`Error::InvalidParams`] (a non-finite time), [`Error::DecreasingTime`],
/// [`Error::NonFiniteWeight`], [`Error::NegativeWeight`],
/// [`Error::ZeroTotalWeight`], [`Error::TooFewPoints`] (less data than the
/// curve needs; located at the first control point without data of its own
/// when `lambda = 0`), [`Error::IllPosed`] (the points of positive weight do
/// not lie in an open hemisphere), [`Error::OutOfDomain`] (a time outside
/// the given knots' domain, located at the data point), [`Error::InvalidKnots`],
/// [`Error::SingularHessian`], and [`Error::NoConvergence`].
///
/// ```
/// use sphspline::{fit, ControlPoints, FitParams, Smoothing};
///
/// // Noisy samples of a quarter of the equator; a least-squares cubic.
/// let times: Vec<f64> = (0..40).map(|i| i as f64 / 39.0).collect();
/// let data: Vec<[f64; 3]> = times
///     .iter()
///     .enumerate()
///     .map(|(i, &t)| {
///         let a = 1.5 * t;
///         [a.cos(), a.sin(), 0.01 * if i % 2 == 0 { 1.0 } else { -1.0 }]
///     })
///     .collect();
/// let params = FitParams {
///     control_points: ControlPoints::Count(6),
///     smoothing: Smoothing::Fixed(0.0),
///     ..FitParams::default()
/// };
/// let f = fit(&data, Some(&times), None, &params)?;
/// assert!(f.report.rms_residual < 0.011);
/// assert_eq!(f.report.effective_dof, 12.0); // 6 control points, 2 each
/// # Ok::<(), sphspline::Error>(())
/// ```
pub fn fit<P: AsRef<[f64]>>(
    points: &[P],
    times: Option<&[f64]>,
    weights: Option<&[f64]>,
    params: &FitParams,
) -> Result<Fit> {
    check_params(params)?;
    let (dim, y) = prepare_points(points)?;
    let count = y.len() / dim;
    let w = match weights {
        Some(w) => {
            if w.len() != count {
                return Err(Error::LengthMismatch {
                    points: count,
                    weights: w.len(),
                });
            }
            for (index, &x) in w.iter().enumerate() {
                if !x.is_finite() {
                    return Err(Error::NonFiniteWeight { index });
                }
                if x < 0.0 {
                    return Err(Error::NegativeWeight { index, value: x });
                }
            }
            normalised_weights(w).ok_or(Error::ZeroTotalWeight)?
        }
        None => vec![1.0; count],
    };
    let t = match times {
        Some(ts) => {
            if ts.len() != count {
                return Err(Error::TimesMismatch {
                    points: count,
                    times: ts.len(),
                });
            }
            if let Some(i) = ts.iter().position(|x| !x.is_finite()) {
                return Err(Error::InvalidParams { index: i });
            }
            if let Some(i) = ts.windows(2).position(|p| p[1] < p[0]) {
                return Err(Error::DecreasingTime {
                    index: i + 1,
                    value: ts[i + 1],
                    previous: ts[i],
                });
            }
            ts.to_vec()
        }
        None => data_times(&y, dim, params.parametrization),
    };
    let active: Vec<usize> = (0..count).filter(|&i| w[i] > 0.0).collect();
    let distinct = 1 + active.windows(2).filter(|p| t[p[1]] > t[p[0]]).count();
    if distinct < 2 {
        return Err(Error::TooFewPoints {
            needed: 2,
            found: distinct,
        });
    }
    if let (Smoothing::Fixed(l), ControlPoints::Count(m)) =
        (params.smoothing, &params.control_points)
    {
        if l == 0.0 && distinct < *m {
            return Err(Error::TooFewPoints {
                needed: *m,
                found: distinct,
            });
        }
    }
    if let Hemisphere::None { margin } = find_hemisphere(&y, dim, |i| w[i] > 0.0, None) {
        return Err(Error::IllPosed { margin }.at("the data points of positive weight"));
    }
    let degree = params.degree;
    let knots = match &params.control_points {
        ControlPoints::Count(m) => {
            let kv = KnotVector::clamped_uniform(*m, degree)?;
            let (lo, hi) = (t[0], t[count - 1]);
            let u = kv.knots().iter().map(|u| lo + (hi - lo) * u).collect();
            KnotVector::new(u, degree, *m)?
        }
        ControlPoints::Knots(u) => {
            let m = u
                .len()
                .checked_sub(degree + 1)
                .filter(|&m| m > degree)
                .ok_or_else(|| {
                    Error::InvalidKnots(format!(
                        "{} knots given; degree {degree} needs at least {}",
                        u.len(),
                        2 * degree + 2
                    ))
                })?;
            let kv = KnotVector::new(u.clone(), degree, m)?;
            let (lo, hi) = kv.domain();
            for (i, &ti) in t.iter().enumerate() {
                if !(ti >= lo && ti <= hi) {
                    return Err(Error::OutOfDomain { t: ti, lo, hi }
                        .at(Location::DataPoint { index: i, t: ti }));
                }
            }
            kv
        }
    };
    let problem = Problem::new(dim, &y, &t, &w, &active, knots);
    dispatch_dim!(dim, |d| run(d, &problem, params, &y, &t, &w))
}

fn check_params(params: &FitParams) -> Result<()> {
    params.average.check()?;
    if params.degree == 0 {
        return Err(Error::InvalidParameter(
            "fitting needs degree 1 or more (the penalty differentiates the control polygon)"
                .into(),
        ));
    }
    if let Smoothing::Fixed(l) = params.smoothing {
        if !(l >= 0.0 && l.is_finite()) {
            return Err(Error::InvalidParameter(format!(
                "smoothing lambda must be finite and >= 0, got {l}"
            )));
        }
    }
    let step_ok = params.step_tolerance > 0.0 && params.step_tolerance.is_finite();
    let objective_ok = params.objective_tolerance >= 0.0 && params.objective_tolerance.is_finite();
    if !step_ok || !objective_ok || params.max_iterations == 0 {
        return Err(Error::InvalidParameter(format!(
            "fit tolerances must be finite, the step tolerance positive (got {}, {}), \
             and max_iterations at least 1",
            params.step_tolerance, params.objective_tolerance
        )));
    }
    Ok(())
}

/// The weights divided by their mean over the points of positive weight
/// (`None` when none is positive), so that the fit depends only on their
/// ratios: `c w` fits as `w` for any `c > 0`. Divided by the largest first,
/// so that no sum overflows (weights up to `f64::MAX`) and weights of 1 stay
/// exactly 1.
fn normalised_weights(w: &[f64]) -> Option<Vec<f64>> {
    let top = w.iter().copied().fold(0.0f64, f64::max);
    if !(top > 0.0) {
        return None;
    }
    let active = w.iter().filter(|&&x| x > 0.0).count() as f64;
    let mean = w.iter().map(|x| x / top).sum::<f64>() / active;
    Some(w.iter().map(|x| x / top / mean).collect())
}

/// Times on `[0, 1]` from a parametrisation; repeated points get equal times.
fn data_times(y: &[f64], dim: usize, kind: Parametrization) -> Vec<f64> {
    let pts: Vec<&[f64]> = y.chunks_exact(dim).collect();
    let mut t = vec![0.0; pts.len()];
    for i in 1..pts.len() {
        let d = angle(pts[i - 1], pts[i]);
        t[i] = t[i - 1]
            + match kind {
                Parametrization::Uniform => 1.0,
                Parametrization::Chordal => d,
                Parametrization::Centripetal => d.sqrt(),
            };
    }
    let total = *t.last().unwrap_or(&0.0);
    if total > 0.0 {
        t.iter_mut().for_each(|x| *x /= total);
        if let Some(last) = t.last_mut() {
            *last = 1.0;
        }
    }
    t
}

/// One term `sqrt(lambda h) D_j` of the penalty: `D_j = alpha l(p_(j+1)) +
/// beta l(p_(j-1))` at `p_j`.
#[derive(Debug, Clone, Copy)]
struct PenaltyTerm {
    j: usize,
    h: f64,
    alpha: f64,
    beta: f64,
}

/// The Greville abscissae `xi_j = (u_(j+1) + ... + u_(j+k)) / k` (degree `k >= 1`).
fn greville(knots: &KnotVector) -> Vec<f64> {
    let k = knots.degree();
    let u = knots.knots();
    (0..knots.control_points())
        .map(|j| u[j + 1..=j + k].iter().sum::<f64>() / k as f64)
        .collect()
}

impl PenaltyTerm {
    /// The weights of `p_(j-1), p_j, p_(j+1)` in `D_j` in the flat limit.
    fn coefficients(&self) -> [f64; 3] {
        [self.beta, -(self.alpha + self.beta), self.alpha]
    }
}

fn penalty_terms(knots: &KnotVector) -> Vec<PenaltyTerm> {
    let m = knots.control_points();
    let xi = greville(knots);
    (1..m.saturating_sub(1))
        .filter_map(|j| {
            let (gl, gr) = (xi[j] - xi[j - 1], xi[j + 1] - xi[j]);
            (gl > 0.0 && gr > 0.0).then(|| {
                let h = 0.5 * (gl + gr);
                PenaltyTerm {
                    j,
                    h,
                    alpha: 1.0 / (h * gr),
                    beta: 1.0 / (h * gl),
                }
            })
        })
        .collect()
}

/// The roughness `R` of a curve: the penalty of the module docs, in rad^2
/// per unit of `t` cubed. Zero for a geodesic at constant speed. Curves of
/// degree 0 have no roughness (0 is returned).
pub fn roughness(curve: &SphereBSpline) -> f64 {
    if curve.degree() == 0 {
        return 0.0;
    }
    let n = curve.dim();
    let pts: Vec<f64> = curve.control_points().flatten().copied().collect();
    roughness_of(&pts, n, &penalty_terms(curve.knots()))
}

fn roughness_of(ctrl: &[f64], n: usize, terms: &[PenaltyTerm]) -> f64 {
    roughness_with_noise(ctrl, n, terms).0
}

/// The roughness and a bound on its rounding error: each `D_j` is a
/// difference of terms of size `S_j = alpha |l(p_(j+1))| + beta |l(p_(j-1))|`
/// and carries an error up to about `4 eps S_j`, so `|D_j|^2` one of
/// `2 |D_j| 4 eps S_j + (4 eps S_j)^2`. Near a geodesic `R` itself is down
/// at this level, where comparing objectives decides nothing.
fn roughness_with_noise(ctrl: &[f64], n: usize, terms: &[PenaltyTerm]) -> (f64, f64) {
    let (mut lp, mut lm) = (vec![0.0; n], vec![0.0; n]);
    let (mut r, mut noise) = (0.0, 0.0);
    for pt in terms {
        let p = &ctrl[pt.j * n..(pt.j + 1) * n];
        log_map(p, &ctrl[(pt.j + 1) * n..(pt.j + 2) * n], &mut lp);
        log_map(p, &ctrl[(pt.j - 1) * n..pt.j * n], &mut lm);
        let s: f64 = lp
            .iter()
            .zip(&lm)
            .map(|(a, b)| {
                let x = pt.alpha * a + pt.beta * b;
                x * x
            })
            .sum();
        let e = 4.0 * f64::EPSILON * (pt.alpha * norm(&lp) + pt.beta * norm(&lm));
        r += pt.h * s;
        noise += pt.h * (2.0 * s.sqrt() * e + e * e);
    }
    (r, noise)
}

/// The data of positive weight, the knots and everything about them that
/// stays fixed while the control points move.
struct Problem {
    dim: usize,
    knots: KnotVector,
    /// Active (positive-weight) points, flat; their weights and times.
    y: Vec<f64>,
    w: Vec<f64>,
    t: Vec<f64>,
    /// Knot span of each active point and its `k + 1` basis values (summing to 1).
    span: Vec<usize>,
    basis: Vec<f64>,
    terms: Vec<PenaltyTerm>,
}

impl Problem {
    fn new(
        dim: usize,
        y: &[f64],
        t: &[f64],
        w: &[f64],
        active: &[usize],
        knots: KnotVector,
    ) -> Self {
        let k = knots.degree();
        let m = knots.control_points();
        let mut span = Vec::with_capacity(active.len());
        let mut basis = vec![0.0; active.len() * (k + 1)];
        for (a, &i) in active.iter().enumerate() {
            let s = find_span(knots.knots(), k, m, t[i]);
            let b = &mut basis[a * (k + 1)..(a + 1) * (k + 1)];
            basis_funs(knots.knots(), k, s, t[i], b);
            let total: f64 = b.iter().sum();
            b.iter_mut().for_each(|x| *x = x.max(0.0) / total);
            span.push(s);
        }
        Problem {
            dim,
            y: active
                .iter()
                .flat_map(|&i| y[i * dim..(i + 1) * dim].iter().copied())
                .collect(),
            w: active.iter().map(|&i| w[i]).collect(),
            t: active.iter().map(|&i| t[i]).collect(),
            span,
            basis,
            terms: penalty_terms(&knots),
            knots,
        }
    }

    fn len(&self) -> usize {
        self.w.len()
    }

    fn control_points(&self) -> usize {
        self.knots.control_points()
    }

    /// Half bandwidth (in control points) of the normal matrix.
    fn block_bandwidth(&self) -> usize {
        self.knots.degree().max(2)
    }

    /// With `lambda = 0`, the least-squares problem is regular only if the
    /// control points can be matched to data at distinct, increasing times
    /// within their supports (Schoenberg-Whitney). Greedy matching finds such
    /// a matching if there is one (the supports are intervals moving right).
    fn check_schoenberg_whitney(&self) -> Result<()> {
        let k = self.knots.degree();
        let m = self.control_points();
        let u = self.knots.knots();
        let mut next = 0;
        let mut last_t = f64::NEG_INFINITY;
        for j in 0..m {
            let mut found = false;
            while next < self.len() {
                let (s, t) = (self.span[next], self.t[next]);
                if s > j + k {
                    break;
                }
                next += 1;
                let v = if s >= j && s - j <= k {
                    self.basis[(next - 1) * (k + 1) + (j + k - s)]
                } else {
                    0.0
                };
                if t > last_t && v > 0.0 {
                    last_t = t;
                    found = true;
                    break;
                }
            }
            if !found {
                return Err(Error::TooFewPoints {
                    needed: m,
                    found: j,
                }
                .at(format!(
                    "control point {j} (support t in ({}, {})): no data point of positive weight \
                     at a time of its own; with smoothing 0 the fit is not determined \
                     (smooth, or use fewer control points)",
                    u[j],
                    u[j + k + 1]
                )));
            }
        }
        Ok(())
    }
}

/// A symmetric banded matrix, lower band stored: row `i`, column `j`
/// (`i - bw <= j <= i`) at `v[i * (bw + 1) + j + bw - i]`.
#[derive(Debug, Clone)]
struct Band {
    n: usize,
    bw: usize,
    v: Vec<f64>,
}

impl Band {
    fn new(n: usize, bw: usize) -> Self {
        Band {
            n,
            bw,
            v: vec![0.0; n * (bw + 1)],
        }
    }

    fn clear(&mut self) {
        self.v.iter_mut().for_each(|x| *x = 0.0);
    }

    #[inline(always)]
    fn idx(&self, i: usize, j: usize) -> usize {
        i * (self.bw + 1) + j + self.bw - i
    }

    /// Adds `x` at `(i, j)` with `j <= i`.
    #[inline(always)]
    fn add(&mut self, i: usize, j: usize, x: f64) {
        let at = self.idx(i, j);
        self.v[at] += x;
    }

    /// `self = a + b + mu * diag(a + b)`.
    fn combine(&mut self, a: &Band, b: &Band, mu: f64) {
        for (o, (x, y)) in self.v.iter_mut().zip(a.v.iter().zip(&b.v)) {
            *o = x + y;
        }
        if mu > 0.0 {
            for i in 0..self.n {
                let at = self.idx(i, i);
                self.v[at] *= 1.0 + mu;
            }
        }
    }

    /// In-place Cholesky factor `L` (`self = L L^T`). Fails (`false`) when a
    /// pivot is not positive or falls below `1e-13` of its diagonal entry:
    /// the matrix is singular to working precision.
    fn cholesky(&mut self) -> bool {
        let (n, bw) = (self.n, self.bw);
        for i in 0..n {
            let lo = i.saturating_sub(bw);
            for j in lo..=i {
                let mut s = self.v[self.idx(i, j)];
                for k in lo.max(j.saturating_sub(bw))..j {
                    s -= self.v[self.idx(i, k)] * self.v[self.idx(j, k)];
                }
                if i == j {
                    let orig = self.v[self.idx(i, i)];
                    if !(s > 1e-13 * orig) || !(orig > 0.0) {
                        return false;
                    }
                    let at = self.idx(i, i);
                    self.v[at] = s.sqrt();
                } else {
                    let at = self.idx(i, j);
                    self.v[at] = s / self.v[self.idx(j, j)];
                }
            }
        }
        true
    }

    /// Solves `L L^T x = b` in place (after [`Band::cholesky`]), for `cols`
    /// right-hand sides stored row-major (`b[i * cols + c]`).
    fn solve(&self, b: &mut [f64], cols: usize) {
        let (n, bw) = (self.n, self.bw);
        for i in 0..n {
            for k in i.saturating_sub(bw)..i {
                let l = self.v[self.idx(i, k)];
                for c in 0..cols {
                    b[i * cols + c] -= l * b[k * cols + c];
                }
            }
            let d = self.v[self.idx(i, i)];
            for c in 0..cols {
                b[i * cols + c] /= d;
            }
        }
        for i in (0..n).rev() {
            let d = self.v[self.idx(i, i)];
            for c in 0..cols {
                b[i * cols + c] /= d;
            }
            for k in i.saturating_sub(bw)..i {
                let l = self.v[self.idx(i, k)];
                for c in 0..cols {
                    b[k * cols + c] -= l * b[i * cols + c];
                }
            }
        }
    }

    /// `tr(A^(-1) q)` for the factored `A = L L^T` (this) and a symmetric `q`
    /// of the same band: the entries of `Z = A^(-1)` within the band by
    /// Takahashi's recurrence `Z_ij = (delta_ij / L_ii - sum_(k>i) L_ki Z_kj) / L_ii`
    /// (`j >= i`, from the last row up), `O(n bw^2)`.
    fn trace_inverse_times(&self, q: &Band) -> f64 {
        let (n, bw) = (self.n, self.bw);
        let mut z = Band::new(n, bw);
        let zget = |z: &Band, a: usize, b: usize| {
            let (a, b) = if a >= b { (a, b) } else { (b, a) };
            z.v[z.idx(a, b)]
        };
        let mut trace = 0.0;
        for i in (0..n).rev() {
            let top = (i + bw).min(n - 1);
            let lii = self.v[self.idx(i, i)];
            for j in (i..=top).rev() {
                let mut s = if i == j { 1.0 / lii } else { 0.0 };
                for k in i + 1..=top {
                    s -= self.v[self.idx(k, i)] * zget(&z, k, j);
                }
                let at = z.idx(j, i);
                z.v[at] = s / lii;
            }
            for j in i..=top {
                let f = if j == i { 1.0 } else { 2.0 };
                trace += f * z.v[z.idx(j, i)] * q.v[q.idx(j, i)];
            }
        }
        trace
    }
}

/// An orthonormal basis of the tangent plane at the unit vector `p`, written
/// as `n - 1` columns of `n` entries into `out` (`out[c * n + a]`): the
/// columns of the Householder reflection taking `p` to a coordinate axis,
/// less that axis.
fn tangent_basis(p: &[f64], out: &mut [f64]) {
    let n = p.len();
    let i = (0..n)
        .max_by(|&a, &b| p[a].abs().total_cmp(&p[b].abs()))
        .unwrap_or(0);
    let sign = if p[i] >= 0.0 { 1.0 } else { -1.0 };
    let mut v = p.to_vec();
    v[i] += sign;
    let vv = 2.0 * (1.0 + p[i].abs());
    for (c, l) in (0..n).filter(|&l| l != i).enumerate() {
        for a in 0..n {
            let e = if a == l { 1.0 } else { 0.0 };
            out[c * n + a] = e - 2.0 * v[a] * v[l] / vv;
        }
    }
}

/// The angle from `p` to `q` (unit vectors) with the unit direction `u` at
/// `p` towards `q` (zero when `q = p`): returns `(theta, sin, cos)`.
#[inline(always)]
fn direction(p: &[f64], q: &[f64], u: &mut [f64]) -> (f64, f64, f64) {
    let c = dot(p, q);
    u.iter_mut()
        .zip(q.iter().zip(p))
        .for_each(|(o, (qk, pk))| *o = qk - c * pk);
    let s = norm(u);
    if s > 0.0 {
        u.iter_mut().for_each(|x| *x /= s);
    }
    (s.atan2(c), s, c)
}

/// `theta cot(theta)` and `theta / sin(theta)` from `(theta, sin, cos)`.
#[inline(always)]
fn gains(theta: f64, s: f64, c: f64) -> (f64, f64) {
    if s > 0.0 {
        (theta * c / s, theta / s)
    } else {
        (1.0, 1.0)
    }
}

/// `out = D B`: the derivative of `l_p(q)` with respect to `q`, applied to
/// the tangent basis `b` at `q` (`n - 1` columns). With `u` the direction at
/// `p` to `q` and `u_q = cos(theta) u - sin(theta) p` the geodesic's
/// direction at `q`, `D = u u_q^T + theta / sin(theta) (I - u_q u_q^T - q q^T)`
/// on tangent vectors at `q`; `b` is tangent, so `D b = u a^T + gain (b -
/// u_q a^T)` with `a = b^T u_q`.
#[inline(always)]
fn log_jacobian_target(
    p: &[f64],
    u: &[f64],
    (s, c, gain): (f64, f64, f64),
    b: &[f64],
    scale: f64,
    out: &mut [f64],
) {
    let n = p.len();
    for col in 0..n - 1 {
        let bc = &b[col * n..(col + 1) * n];
        let mut a = 0.0;
        for x in 0..n {
            a += bc[x] * (c * u[x] - s * p[x]);
        }
        for x in 0..n {
            let uq = c * u[x] - s * p[x];
            out[col * n + x] = scale * (u[x] * a + gain * (bc[x] - uq * a));
        }
    }
}

/// `out = K v` in place for tangent columns `v` at the base point, `K = u u^T
/// + cc (I - u u^T)` on the tangent plane (`cc = theta cot(theta)`): minus
/// the covariant derivative of `l_p(q)` with respect to `p`.
#[inline(always)]
fn apply_k(u: &[f64], cc: f64, v: &mut [f64]) {
    let n = u.len();
    for col in v.chunks_exact_mut(n) {
        let a = dot(u, col);
        col.iter_mut()
            .zip(u)
            .for_each(|(x, uk)| *x = cc * *x + (1.0 - cc) * uk * a);
    }
}

/// Cholesky of a small dense SPD matrix (row-major, lower triangle used) in
/// place; `false` if not positive definite.
#[inline(always)]
fn small_cholesky(h: &mut [f64], n: usize) -> bool {
    for i in 0..n {
        for j in 0..=i {
            let mut s = h[i * n + j];
            for k in 0..j {
                s -= h[i * n + k] * h[j * n + k];
            }
            if i == j {
                if !(s > 0.0) {
                    return false;
                }
                h[i * n + i] = s.sqrt();
            } else {
                h[i * n + j] = s / h[j * n + j];
            }
        }
    }
    true
}

#[inline(always)]
fn small_solve(l: &[f64], n: usize, x: &mut [f64]) {
    for i in 0..n {
        let mut s = x[i];
        for k in 0..i {
            s -= l[i * n + k] * x[k];
        }
        x[i] = s / l[i * n + i];
    }
    for i in (0..n).rev() {
        let mut s = x[i];
        for k in i + 1..n {
            s -= l[k * n + i] * x[k];
        }
        x[i] = s / l[i * n + i];
    }
}

/// Mutable state of the iteration: control points, their tangent bases,
/// the curve at the data times.
#[derive(Debug, Clone)]
struct State {
    ctrl: Vec<f64>,
    on_curve: Vec<f64>,
    rss: f64,
    rough: f64,
    /// Rounding error bound of `rough`.
    rough_noise: f64,
}

/// Buffers of [`assemble`].
struct Work {
    bases: Vec<f64>,
    h: Vec<f64>,
    x: Vec<f64>,
    kx: Vec<f64>,
    u: Vec<f64>,
    ur: Vec<f64>,
    r: Vec<f64>,
    blocks: Vec<f64>,
    /// Per penalty term: its Jacobian `B_j^T [d rho / d x_(j-1), x_j, x_(j+1)]`
    /// (`d x 3d`, row-major) and its residual in `B_j` coordinates, kept for
    /// the second-order correction.
    pen_jac: Vec<f64>,
    pen_c: Vec<f64>,
    /// Tangent bases at the trial point, carried from `bases`.
    trial_bases: Vec<f64>,
    soc: Vec<f64>,
    /// `sqrt(lambda h_j)` of each penalty term.
    sigma: Vec<f64>,
    data: Band,
    pen: Band,
    total: Band,
    rhs: Vec<f64>,
    step: Vec<f64>,
    scratch: SampleScratch,
}

impl Work {
    fn new(problem: &Problem) -> Self {
        let n = problem.dim;
        let d = n - 1;
        let k1 = problem.knots.degree() + 1;
        let size = problem.control_points() * d;
        let bw = (problem.block_bandwidth() + 1) * d - 1;
        Work {
            bases: vec![0.0; problem.control_points() * n * d],
            h: vec![0.0; n * n],
            x: vec![0.0; k1 * d * n],
            kx: vec![0.0; k1 * d * n],
            u: vec![0.0; n],
            ur: vec![0.0; n],
            r: vec![0.0; n],
            blocks: vec![0.0; 3 * d * n],
            pen_jac: vec![0.0; problem.terms.len() * 3 * d * d],
            pen_c: vec![0.0; problem.terms.len() * d],
            trial_bases: vec![0.0; problem.control_points() * n * d],
            soc: vec![0.0; size],
            sigma: vec![0.0; problem.terms.len()],
            data: Band::new(size, bw),
            pen: Band::new(size, bw),
            total: Band::new(size, bw),
            rhs: vec![0.0; size],
            step: vec![0.0; size],
            scratch: SampleScratch::default(),
        }
    }
}

/// Evaluates the curve at the data times (warm-started from
/// `state.on_curve`), the residual sum of squares and the roughness.
fn evaluate<D: Dim>(
    kernel: &SampleKernel<D>,
    problem: &Problem,
    state: &mut State,
    scratch: &mut SampleScratch,
) -> Result<()> {
    let n = problem.dim;
    let k = problem.knots.degree();
    let m = problem.control_points();
    let mut rss = 0.0;
    let ctrl = &state.ctrl;
    for i in 0..problem.len() {
        let warm = &state.on_curve[i * n..(i + 1) * n];
        let solved = kernel
            .eval(
                scratch,
                problem.knots.knots(),
                k,
                m,
                |j| &ctrl[j * n..(j + 1) * n],
                problem.t[i],
                Some(warm),
                true,
            )
            .and_then(|s| {
                if s.converged {
                    Ok(s)
                } else {
                    Err(Error::NoConvergence {
                        iterations: s.iterations,
                        residual: s.residual,
                    })
                }
            })
            .map_err(|e| e.at(format!("fitted curve at t = {}", problem.t[i])))?;
        let s = solved.point.as_ref();
        let th = angle(s, &problem.y[i * n..(i + 1) * n]);
        rss += problem.w[i] * th * th;
        state.on_curve[i * n..(i + 1) * n].copy_from_slice(s);
    }
    state.rss = rss;
    (state.rough, state.rough_noise) = roughness_with_noise(&state.ctrl, n, &problem.terms);
    Ok(())
}

/// Builds the Gauss-Newton normal matrix (data part in `work.data`, penalty
/// part in `work.pen`) and right-hand side `-J^T r` at `state`. Returns
/// `false` where a Hessian of an average is not positive definite.
fn assemble<D: Dim>(d: D, problem: &Problem, lambda: f64, state: &State, work: &mut Work) -> bool {
    let n = d.n();
    let dt = n - 1;
    let k = problem.knots.degree();
    let k1 = k + 1;
    let ctrl = &state.ctrl;
    for (j, p) in ctrl.chunks_exact(n).enumerate() {
        tangent_basis(p, &mut work.bases[j * n * dt..(j + 1) * n * dt]);
    }
    work.data.clear();
    work.pen.clear();
    work.rhs.iter_mut().for_each(|x| *x = 0.0);
    let Work {
        bases,
        h,
        x,
        kx,
        u,
        ur,
        r,
        blocks,
        pen_jac,
        pen_c,
        sigma: sigmas,
        data,
        pen,
        rhs,
        ..
    } = work;
    for i in 0..problem.len() {
        let s = &state.on_curve[i * n..(i + 1) * n];
        let y = &problem.y[i * n..(i + 1) * n];
        let wk = problem.w[i];
        let sp = problem.span[i];
        let wv = &problem.basis[i * k1..(i + 1) * k1];
        for a in 0..n {
            for b in 0..n {
                h[a * n + b] = s[a] * s[b];
            }
        }
        for c in 0..k1 {
            let j = sp - k + c;
            let p = &ctrl[j * n..(j + 1) * n];
            let (th, sn, cs) = direction(s, p, u);
            let (cc, gain) = gains(th, sn, cs);
            let wc = wv[c];
            for a in 0..n {
                for b in 0..n {
                    let id = if a == b { 1.0 } else { 0.0 };
                    h[a * n + b] += wc * (u[a] * u[b] + cc * (id - s[a] * s[b] - u[a] * u[b]));
                }
            }
            log_jacobian_target(
                s,
                u,
                (sn, cs, gain),
                &bases[j * n * dt..(j + 1) * n * dt],
                wc,
                &mut x[c * dt * n..(c + 1) * dt * n],
            );
        }
        if !small_cholesky(h, n) {
            return false;
        }
        for col in x.chunks_exact_mut(n) {
            small_solve(h, n, col);
        }
        let (th, sn, cs) = direction(s, y, ur);
        let (cc, _) = gains(th, sn, cs);
        r.iter_mut().zip(ur.iter()).for_each(|(o, v)| *o = th * v);
        kx.copy_from_slice(x);
        apply_k(ur, cc, kx);
        let base = (sp - k) * dt;
        for gi in 0..k1 * dt {
            rhs[base + gi] += wk * dot(&x[gi * n..(gi + 1) * n], r);
            let ki = &kx[gi * n..(gi + 1) * n];
            for gj in 0..=gi {
                data.add(
                    base + gi,
                    base + gj,
                    wk * dot(ki, &kx[gj * n..(gj + 1) * n]),
                );
            }
        }
    }
    if lambda > 0.0 {
        let (lp, lm) = (&mut x[..n], &mut kx[..n]);
        for (ti, pt) in problem.terms.iter().enumerate() {
            let j = pt.j;
            let sigma = (lambda * pt.h).sqrt();
            sigmas[ti] = sigma;
            let p0 = &ctrl[j * n..(j + 1) * n];
            let b0 = &bases[j * n * dt..(j + 1) * n * dt];
            // blocks[0..]: ambient columns for p_(j-1), p_j, p_(j+1).
            let (bm, rest) = blocks.split_at_mut(dt * n);
            let (b_0, bp) = rest.split_at_mut(dt * n);
            let (thp, snp, csp) = direction(p0, &ctrl[(j + 1) * n..(j + 2) * n], u);
            let (ccp, gp) = gains(thp, snp, csp);
            u.iter().zip(lp.iter_mut()).for_each(|(v, o)| *o = thp * v);
            log_jacobian_target(
                p0,
                u,
                (snp, csp, gp),
                &bases[(j + 1) * n * dt..(j + 2) * n * dt],
                sigma * pt.alpha,
                bp,
            );
            b_0.copy_from_slice(b0);
            apply_k(u, ccp, b_0);
            b_0.iter_mut().for_each(|v| *v *= -sigma * pt.alpha);
            let (thm, snm, csm) = direction(p0, &ctrl[(j - 1) * n..j * n], ur);
            let (ccm, gm) = gains(thm, snm, csm);
            ur.iter().zip(lm.iter_mut()).for_each(|(v, o)| *o = thm * v);
            log_jacobian_target(
                p0,
                ur,
                (snm, csm, gm),
                &bases[(j - 1) * n * dt..j * n * dt],
                sigma * pt.beta,
                bm,
            );
            // The p_j column gets -sigma beta K(p_j; p_(j-1)) B_j as well.
            for (col, bcol) in b_0.chunks_exact_mut(n).zip(b0.chunks_exact(n)) {
                let a = dot(ur, bcol);
                for q in 0..n {
                    col[q] -= sigma * pt.beta * (ccm * bcol[q] + (1.0 - ccm) * ur[q] * a);
                }
            }
            // rho = sigma (alpha l_p + beta l_m); in B_j coordinates c = B_j^T rho,
            // and each Jacobian block is B_j^T (ambient column).
            for q in 0..n {
                r[q] = sigma * (pt.alpha * lp[q] + pt.beta * lm[q]);
            }
            let base = (j - 1) * dt;
            let cols = 3 * dt;
            let jac = &mut pen_jac[ti * dt * cols..(ti + 1) * dt * cols];
            let c = &mut pen_c[ti * dt..(ti + 1) * dt];
            // Every ambient column projected on B_j once: J = B_j^T [columns].
            for (cidx, col) in blocks.chunks_exact(n).enumerate() {
                for row in 0..dt {
                    jac[row * cols + cidx] = dot(&b0[row * n..(row + 1) * n], col);
                }
            }
            for (row, cr) in c.iter_mut().enumerate() {
                *cr = dot(&b0[row * n..(row + 1) * n], r);
            }
            for gi in 0..cols {
                let mut g = 0.0;
                for row in 0..dt {
                    g += jac[row * cols + gi] * c[row];
                }
                rhs[base + gi] -= g;
                for gj in 0..=gi {
                    let mut v = 0.0;
                    for row in 0..dt {
                        v += jac[row * cols + gi] * jac[row * cols + gj];
                    }
                    pen.add(base + gi, base + gj, v);
                }
            }
        }
    }
    true
}

/// Moves each control point `p_j` to `exp_(p_j)(B_j x_j)`; with
/// `transported`, also writes there the bases `B_j` carried to the new
/// points by parallel transport along the step's geodesic (`e -> e + (e.v)
/// ((cos a - 1) v - sin a p)` for the unit direction `v` and length `a`).
fn retract(
    ctrl: &mut [f64],
    bases: &[f64],
    step: &[f64],
    n: usize,
    mut transported: Option<&mut [f64]>,
) {
    let dt = n - 1;
    let mut v = vec![0.0; n];
    for (j, p) in ctrl.chunks_exact_mut(n).enumerate() {
        v.iter_mut().for_each(|x| *x = 0.0);
        for c in 0..dt {
            let b = &bases[(j * dt + c) * n..(j * dt + c + 1) * n];
            v.iter_mut()
                .zip(b)
                .for_each(|(o, bk)| *o += step[j * dt + c] * bk);
        }
        let a = norm(&v);
        if let Some(out) = transported.as_deref_mut() {
            let (sa, ca) = a.sin_cos();
            for c in 0..dt {
                let b = &bases[(j * dt + c) * n..(j * dt + c + 1) * n];
                let o = &mut out[(j * dt + c) * n..(j * dt + c + 1) * n];
                let ev = if a > 0.0 { dot(b, &v) / a } else { 0.0 };
                for q in 0..n {
                    let vq = if a > 0.0 { v[q] / a } else { 0.0 };
                    o[q] = b[q] + ev * ((ca - 1.0) * vq - sa * p[q]);
                }
            }
        }
        let (cs, sc) = cos_sinc(a);
        p.iter_mut()
            .zip(&v)
            .for_each(|(pk, vk)| *pk = cs * *pk + sc * vk);
        let l = norm(p);
        p.iter_mut().for_each(|x| *x /= l);
    }
}

/// The second-order correction of a trial step `step` (Nocedal and Wright,
/// section 15.6, in Gauss-Newton form): the penalty residuals at the trial
/// point, in the transported bases, differ from their linear prediction
/// `c_j + J_j step` by a second-order `e_j`; solving `A x = -J^T e` with the
/// factored normal matrix `A` and moving the trial point by `x` removes that
/// discrepancy to first order. Near a geodesic with large `lambda` this is
/// what lets a step slide along the curved set of geodesics at all.
fn second_order_correction(problem: &Problem, trial: &mut [f64], work: &mut Work) {
    let n = problem.dim;
    let dt = n - 1;
    let cols = 3 * dt;
    let (mut lp, mut lm, mut rho) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    work.soc.iter_mut().for_each(|x| *x = 0.0);
    for (ti, pt) in problem.terms.iter().enumerate() {
        let j = pt.j;
        let p = &trial[j * n..(j + 1) * n];
        log_map(p, &trial[(j + 1) * n..(j + 2) * n], &mut lp);
        log_map(p, &trial[(j - 1) * n..j * n], &mut lm);
        let jac = &work.pen_jac[ti * dt * cols..(ti + 1) * dt * cols];
        let c = &work.pen_c[ti * dt..(ti + 1) * dt];
        for q in 0..n {
            rho[q] = pt.alpha * lp[q] + pt.beta * lm[q];
        }
        let base = (j - 1) * dt;
        for row in 0..dt {
            let b = &work.trial_bases[(j * dt + row) * n..(j * dt + row + 1) * n];
            let mut pred = c[row];
            for col in 0..cols {
                pred += jac[row * cols + col] * work.step[base + col];
            }
            let e = work.sigma[ti] * dot(b, &rho) - pred;
            for col in 0..cols {
                work.soc[base + col] -= jac[row * cols + col] * e;
            }
        }
    }
    work.total.solve(&mut work.soc, 1);
    retract(trial, &work.trial_bases, &work.soc, n, None);
}

/// The balance `tr(B^T W B) / tr(Q)` of the data and penalty terms of the
/// Euclidean problem (`B` the collocation matrix, `W` the normalised
/// weights, `Q` the penalty at `lambda = 1`; 1 without penalty terms): the
/// unit of `lambda` for the GCV grid and for [`LIMIT_DECADES`].
fn penalty_balance(problem: &Problem) -> f64 {
    let k = problem.knots.degree();
    let m = problem.control_points();
    // The diagonals, summed per control point and then over them (the order
    // of the sums is part of the result: it scales every lambda GCV tries).
    let (mut gram, mut pen) = (vec![0.0; m], vec![0.0; m]);
    for i in 0..problem.len() {
        let b = &problem.basis[i * (k + 1)..(i + 1) * (k + 1)];
        for (a, x) in b.iter().enumerate() {
            gram[problem.span[i] - k + a] += problem.w[i] * x * x;
        }
    }
    for pt in &problem.terms {
        for (a, c) in pt.coefficients().iter().enumerate() {
            pen[pt.j - 1 + a] += pt.h * c * c;
        }
    }
    let (data, pen) = (gram.iter().sum::<f64>(), pen.iter().sum::<f64>());
    if pen > 0.0 {
        data / pen
    } else {
        1.0
    }
}

/// The Euclidean start: the same problem for tangent coordinates at the
/// data's spherical mean (`centre`, with tangent basis `e`), solved
/// exactly, its control points mapped back by the exp map.
fn euclidean_start(problem: &Problem, centre: &[f64], lambda: f64) -> Result<Vec<f64>> {
    let n = problem.dim;
    let dt = n - 1;
    let k = problem.knots.degree();
    let m = problem.control_points();
    let mut e = vec![0.0; n * dt];
    tangent_basis(centre, &mut e);
    let mut gram = Band::new(m, problem.block_bandwidth());
    let mut pen = Band::new(m, problem.block_bandwidth());
    let mut rhs = vec![0.0; m * dt];
    let mut v = vec![0.0; n];
    for i in 0..problem.len() {
        log_map(centre, &problem.y[i * n..(i + 1) * n], &mut v);
        let wv = &problem.basis[i * (k + 1)..(i + 1) * (k + 1)];
        let base = problem.span[i] - k;
        for a in 0..=k {
            for c in 0..dt {
                rhs[(base + a) * dt + c] += problem.w[i] * wv[a] * dot(&e[c * n..(c + 1) * n], &v);
            }
            for b in 0..=a {
                gram.add(base + a, base + b, problem.w[i] * wv[a] * wv[b]);
            }
        }
    }
    for pt in &problem.terms {
        let coef = pt.coefficients();
        for a in 0..3 {
            for b in 0..=a {
                pen.add(pt.j - 1 + a, pt.j - 1 + b, pt.h * coef[a] * coef[b]);
            }
        }
    }
    let mut a = gram;
    for (o, p) in a.v.iter_mut().zip(&pen.v) {
        *o += lambda * p;
    }
    if !a.cholesky() {
        return Err(singular(lambda, m));
    }
    a.solve(&mut rhs, dt);
    let mut ctrl = vec![0.0; m * n];
    for (j, p) in ctrl.chunks_exact_mut(n).enumerate() {
        v.iter_mut().for_each(|x| *x = 0.0);
        for c in 0..dt {
            for q in 0..n {
                v[q] += rhs[j * dt + c] * e[c * n + q];
            }
        }
        // Beyond pi the exp map wraps round; keep the start within reach.
        let len = norm(&v);
        if len > 0.9 * std::f64::consts::PI {
            let f = 0.9 * std::f64::consts::PI / len;
            v.iter_mut().for_each(|x| *x *= f);
        }
        crate::sphere::exp_map(centre, &v, p);
    }
    Ok(ctrl)
}

fn singular(lambda: f64, m: usize) -> Error {
    Error::InvalidParameter(format!(
        "the normal equations of the fit with {m} control points and smoothing {lambda:e} are \
         singular to working precision: either the data leave control points undetermined \
         (with little smoothing), or the penalty swamps the data of some control points \
         beyond double precision (weights of very different sizes, or much smoothing: from \
         1e{LIMIT_DECADES} times the balance of data and penalty on, the fit is solved as \
         its limit, the best geodesic)"
    ))
}

/// Outcome of one solve at a fixed `lambda`.
struct Solved {
    state: State,
    iterations: usize,
    edf: f64,
}

/// Levenberg-Marquardt at a fixed `lambda` from `state` (already evaluated).
#[allow(clippy::too_many_arguments)] // the solve's inputs, one call site each
fn solve_lambda<D: Dim>(
    d: D,
    kernel: &SampleKernel<D>,
    problem: &Problem,
    params: &FitParams,
    lambda: f64,
    mut state: State,
    work: &mut Work,
    step_tolerance: f64,
) -> Result<Solved> {
    let n = d.n();
    let mut mu = 0.0f64;
    let mut iterations = 0;
    let objective = |s: &State| s.rss + lambda * s.rough;
    let mut trial = state.clone();
    let mut last_big = f64::INFINITY;
    loop {
        if !assemble(d, problem, lambda, &state, work) {
            return Err(Error::SingularHessian.at("fit: the Hessian of an average on the curve"));
        }
        let accepted = loop {
            if iterations >= params.max_iterations {
                return Err(Error::NoConvergence {
                    iterations,
                    residual: objective(&state),
                }
                .at(format!("fit at smoothing {lambda:e}")));
            }
            work.total.combine(&work.data, &work.pen, mu);
            if !work.total.cholesky() {
                if mu == 0.0 && lambda == 0.0 {
                    return Err(singular(lambda, problem.control_points()));
                }
                mu = if mu == 0.0 { 1e-6 } else { mu * 10.0 };
                iterations += 1;
                continue;
            }
            work.step.copy_from_slice(&work.rhs);
            work.total.solve(&mut work.step, 1);
            let big = work
                .step
                .chunks_exact(n - 1)
                .map(norm)
                .fold(0.0f64, f64::max);
            if !big.is_finite() {
                mu = if mu == 0.0 { 1e-6 } else { mu * 10.0 };
                iterations += 1;
                continue;
            }
            if big <= step_tolerance {
                break None;
            }
            iterations += 1;
            trial.ctrl.copy_from_slice(&state.ctrl);
            trial.on_curve.copy_from_slice(&state.on_curve);
            retract(
                &mut trial.ctrl,
                &work.bases,
                &work.step,
                n,
                Some(&mut work.trial_bases),
            );
            if lambda > 0.0 && !problem.terms.is_empty() {
                second_order_correction(problem, &mut trial.ctrl, work);
            }
            let ok = evaluate(kernel, problem, &mut trial, &mut work.scratch).is_ok();
            let (f0, f1) = (objective(&state), objective(&trial));
            // Accept what does not raise the objective beyond its rounding.
            let noise = 4.0 * f64::EPSILON * f0 + lambda * (state.rough_noise + trial.rough_noise);
            if ok && f1 <= f0 + noise {
                mu = if mu < 1e-9 { 0.0 } else { mu / 10.0 };
                // Stalled: no measurable decrease and steps no longer
                // shrinking (the rounding floor, before the step tolerance).
                let stalled = f0 - f1 <= params.objective_tolerance * f0 && big > 0.5 * last_big;
                last_big = big;
                break Some(stalled);
            }
            if mu > 1e12 {
                return Err(Error::NoConvergence {
                    iterations,
                    residual: f0,
                }
                .at(format!(
                    "fit at smoothing {lambda:e}: no step lowers the objective"
                )));
            }
            mu = if mu == 0.0 { 1e-6 } else { mu * 10.0 };
        };
        match accepted {
            // The normal equations at hand are those of `state`.
            None => break,
            Some(done) => {
                std::mem::swap(&mut state, &mut trial);
                if done {
                    if !assemble(d, problem, lambda, &state, work) {
                        return Err(Error::SingularHessian
                            .at("fit: the Hessian of an average on the curve"));
                    }
                    break;
                }
            }
        }
    }
    // Effective degrees of freedom at the solution, undamped.
    work.total.combine(&work.data, &work.pen, 0.0);
    let size = work.total.n as f64;
    // tr(A^-1 J^T W J) directly, not m d - tr(A^-1 P): for large lambda
    // that difference cancels (A is then nearly P).
    let edf = if lambda == 0.0 {
        size
    } else if work.total.cholesky() {
        work.total.trace_inverse_times(&work.data)
    } else {
        f64::NAN
    };
    Ok(Solved {
        state,
        iterations,
        edf,
    })
}

/// The state at control points `ctrl`, evaluated (warm-started from the data).
fn start_state<D: Dim>(
    kernel: &SampleKernel<D>,
    problem: &Problem,
    ctrl: Vec<f64>,
    work: &mut Work,
) -> Result<State> {
    let mut s = State {
        ctrl,
        on_curve: problem.y.clone(),
        rss: 0.0,
        rough: 0.0,
        rough_noise: 0.0,
    };
    evaluate(kernel, problem, &mut s, &mut work.scratch)?;
    Ok(s)
}

/// Whether `lambda` is solved as the large-smoothing limit: at least
/// `10^LIMIT_DECADES` times the balance of data and penalty, and a penalty
/// whose null space is one constant-speed geodesic (every Greville gap
/// positive, so no term is left out).
fn in_limit(problem: &Problem, lambda: f64, scale: f64) -> bool {
    let m = problem.control_points();
    lambda > 0.0
        && m >= 3
        && problem.terms.len() == m - 2
        && lambda >= scale * 10f64.powi(LIMIT_DECADES)
}

/// The large-smoothing limit, solved directly in the null space of the
/// penalty: the control points on one great circle at angles affine in the
/// Greville abscissae `xi_j`, which makes the curve the constant-speed
/// geodesic `s(t) = slerp(a, b, (t - xi_0) / (xi_(m-1) - xi_0))` (module
/// docs). That curve is itself the spline of degree 1 with the two control
/// points `a, b` on the knots `[xi_0, xi_0, xi_(m-1), xi_(m-1)]` (the
/// spherical average of two points is their slerp), so the limit is the
/// least-squares fit of that spline, its control points then spread to
/// `p_j = exp_a((xi_j - xi_0) / (xi_(m-1) - xi_0) l_a(b))`. Its effective
/// degrees of freedom are those of the reduced fit, `2 d`; its roughness is
/// 0 (what the formula gives on the spread points is rounding).
fn solve_limit<D: Dim>(
    d: D,
    kernel: &SampleKernel<D>,
    problem: &Problem,
    params: &FitParams,
    centre: &[f64],
    step_tolerance: f64,
) -> Result<Solved> {
    let n = d.n();
    let xi = greville(&problem.knots);
    let (first, last) = (xi[0], xi[xi.len() - 1]);
    let ends = KnotVector::new(vec![first, first, last, last], 1, 2)?;
    let all: Vec<usize> = (0..problem.len()).collect();
    let reduced = Problem::new(n, &problem.y, &problem.t, &problem.w, &all, ends);
    let mut work = Work::new(&reduced);
    let ctrl = euclidean_start(&reduced, centre, 0.0)?;
    let s0 = start_state(kernel, &reduced, ctrl, &mut work)?;
    let ends = solve_lambda(
        d,
        kernel,
        &reduced,
        params,
        0.0,
        s0,
        &mut work,
        step_tolerance,
    )
    .map_err(|e| e.at("fit: the large-smoothing limit (the best constant-speed geodesic)"))?;
    let (a, b) = ends.state.ctrl.split_at(n);
    let mut v = vec![0.0; n];
    log_map(a, b, &mut v);
    let mut ctrl = vec![0.0; xi.len() * n];
    let mut step = vec![0.0; n];
    for (j, p) in ctrl.chunks_exact_mut(n).enumerate() {
        let f = (xi[j] - first) / (last - first);
        step.iter_mut().zip(&v).for_each(|(o, x)| *o = f * x);
        crate::sphere::exp_map(a, &step, p);
    }
    let mut state = State {
        ctrl,
        on_curve: ends.state.on_curve,
        rss: 0.0,
        rough: 0.0,
        rough_noise: 0.0,
    };
    evaluate(kernel, problem, &mut state, &mut work.scratch)?;
    (state.rough, state.rough_noise) = (0.0, 0.0);
    Ok(Solved {
        state,
        iterations: ends.iterations,
        edf: (2 * (n - 1)) as f64,
    })
}

fn gcv_score(problem: &Problem, solved: &Solved) -> f64 {
    let obs = (problem.len() * (problem.dim - 1)) as f64;
    let free = obs - solved.edf;
    if free > 0.0 && solved.edf.is_finite() {
        obs * solved.state.rss / (free * free)
    } else {
        f64::INFINITY
    }
}

/// The GCV search: a grid of one `lambda` a decade, from smooth to rough
/// (each solve starting from the last), then golden-section search in
/// `log10 lambda` around the best. The search solves to a looser step than
/// the final fit (GCV is flat near its minimum); the caller then solves the
/// chosen `lambda` to full accuracy.
struct GcvSearch<'a, D: Dim> {
    d: D,
    kernel: &'a SampleKernel<D>,
    problem: &'a Problem,
    params: &'a FitParams,
    scale: f64,
}

/// A solved point of the GCV search: `log10(lambda / scale)`, score, state.
type GcvPoint = (f64, f64, State);

impl<D: Dim> GcvSearch<'_, D> {
    /// The GCV score at `scale * 10^e` from `from`, with the iterations spent.
    fn score(&self, e: f64, from: State, work: &mut Work) -> Result<(f64, State, usize)> {
        let lambda = self.scale * 10f64.powf(e);
        // The score needs far less than full accuracy: rss is stationary
        // (an error e in the control points changes it by O(e^2)) and edf
        // moves by O(e) relative.
        let tol = self.params.step_tolerance.max(GCV_STEP_TOLERANCE);
        let solved = solve_lambda(
            self.d,
            self.kernel,
            self.problem,
            self.params,
            lambda,
            from,
            work,
            tol,
        )?;
        Ok((
            gcv_score(self.problem, &solved),
            solved.state,
            solved.iterations,
        ))
    }

    /// Returns the best `e`, its state, the number of values tried and the
    /// iterations spent.
    fn run(&self, start: State, work: &mut Work) -> Result<(f64, State, usize, usize)> {
        let mut tried = 0;
        let mut spent = 0;
        let mut best: Option<GcvPoint> = None;
        let mut from = start;
        // A value whose solve fails (normal equations singular, no
        // convergence) is skipped; the last such error is reported only
        // when no value of the grid could be solved.
        let failed: std::cell::RefCell<Option<(f64, Error)>> = Default::default();
        let mut consider = |e: f64, from: State, work: &mut Work, best: &mut Option<GcvPoint>| {
            tried += 1;
            let (score, state, its) = match self.score(e, from, work) {
                Ok(r) => r,
                Err(err) => {
                    *failed.borrow_mut() = Some((self.scale * 10f64.powf(e), err));
                    return None;
                }
            };
            spent += its;
            if best.as_ref().is_none_or(|b| score < b.1) {
                *best = Some((e, score, state.clone()));
            }
            Some((score, state))
        };
        for e in GCV_DECADES.rev() {
            if let Some((_, state)) = consider(e as f64, from.clone(), work, &mut best) {
                from = state;
            }
        }
        let Some((e_best, _, _)) = best else {
            let last = failed.take().map_or(String::new(), |(lambda, err)| {
                format!(" (the last, smoothing {lambda:e}: {err})")
            });
            return Err(Error::NoConvergence {
                iterations: spent,
                residual: f64::INFINITY,
            }
            .at(format!(
                "fit: no smoothing weight on the GCV grid could be solved{last}"
            )));
        };
        let (lo, hi) = (*GCV_DECADES.start() as f64, *GCV_DECADES.end() as f64);
        let (mut a, mut b) = ((e_best - 1.0).max(lo), (e_best + 1.0).min(hi));
        let g = (5f64.sqrt() - 1.0) / 2.0;
        let mut at = |e: f64, work: &mut Work, best: &mut Option<GcvPoint>| {
            let from = best
                .as_ref()
                .map(|b| b.2.clone())
                .unwrap_or_else(|| from.clone());
            consider(e, from, work, best).map_or(f64::INFINITY, |r| r.0)
        };
        let (mut x1, mut x2) = (b - g * (b - a), a + g * (b - a));
        let mut f1 = at(x1, work, &mut best);
        let mut f2 = at(x2, work, &mut best);
        while b - a > GCV_LOG_TOLERANCE {
            if f1 < f2 {
                (b, x2, f2) = (x2, x1, f1);
                x1 = b - g * (b - a);
                f1 = at(x1, work, &mut best);
            } else {
                (a, x1, f1) = (x1, x2, f2);
                x2 = a + g * (b - a);
                f2 = at(x2, work, &mut best);
            }
        }
        let (e, _, state) = best.expect("the grid solved at least one value");
        Ok((e, state, tried, spent))
    }
}

fn run<D: Dim>(
    d: D,
    problem: &Problem,
    params: &FitParams,
    y: &[f64],
    t: &[f64],
    w: &[f64],
) -> Result<Fit> {
    let n = d.n();
    let kernel = SampleKernel::new(d, &params.average);
    let centre = weighted_average(
        &problem.y.chunks_exact(n).collect::<Vec<_>>(),
        &problem.w,
        &params.average,
    )
    .map_err(|e| e.at("spherical mean of the data"))?
    .point;
    let mut work = Work::new(problem);
    let scale = penalty_balance(problem);
    let mut total_iterations = 0;
    let (lambda, solved, lambdas_tried) = match params.smoothing {
        Smoothing::Fixed(lambda) if in_limit(problem, lambda, scale) => {
            let solved = solve_limit(d, &kernel, problem, params, &centre, params.step_tolerance)?;
            (lambda, solved, 0)
        }
        Smoothing::Fixed(lambda) => {
            if lambda == 0.0 {
                problem.check_schoenberg_whitney()?;
            }
            let ctrl = euclidean_start(problem, &centre, lambda)?;
            let s0 = start_state(&kernel, problem, ctrl, &mut work)?;
            let solved = solve_lambda(
                d,
                &kernel,
                problem,
                params,
                lambda,
                s0,
                &mut work,
                params.step_tolerance,
            )?;
            (lambda, solved, 0)
        }
        Smoothing::Gcv => {
            let smoothest = scale * 10f64.powi(*GCV_DECADES.end());
            // Where the Euclidean problem at the smoothest grid value is
            // singular (weights so uneven that the penalty swamps most of
            // the data), start from its limit, the best geodesic.
            let s0 = match euclidean_start(problem, &centre, smoothest) {
                Ok(ctrl) => start_state(&kernel, problem, ctrl, &mut work)?,
                Err(singular) => {
                    let limit =
                        solve_limit(d, &kernel, problem, params, &centre, GCV_STEP_TOLERANCE)
                            .map_err(|_| singular)?;
                    total_iterations += limit.iterations;
                    limit.state
                }
            };
            let search = GcvSearch {
                d,
                kernel: &kernel,
                problem,
                params,
                scale,
            };
            let (e, state, tried, spent) = search.run(s0, &mut work)?;
            total_iterations += spent;
            let lambda = scale * 10f64.powf(e);
            let solved = solve_lambda(
                d,
                &kernel,
                problem,
                params,
                lambda,
                state,
                &mut work,
                params.step_tolerance,
            )?;
            (lambda, solved, tried)
        }
    };
    total_iterations += solved.iterations;
    let gcv = gcv_score(problem, &solved);
    let Solved {
        state,
        iterations,
        edf,
    } = solved;
    let curve = SphereBSpline::from_parts(n, state.ctrl.clone(), problem.knots.clone())
        .map_err(|e| e.at("fitted curve"))?;
    // Residuals of every point: the active ones are at hand.
    let mut residuals = vec![0.0; w.len()];
    let mut a = 0;
    let mut max_residual = 0.0f64;
    for i in 0..w.len() {
        let yi = &y[i * n..(i + 1) * n];
        if w[i] > 0.0 {
            residuals[i] = angle(&state.on_curve[a * n..(a + 1) * n], yi);
            max_residual = max_residual.max(residuals[i]);
            a += 1;
        } else {
            let s = curve
                .eval_with(t[i], None, &params.average)
                .map_err(|e| e.at(Location::DataPoint { index: i, t: t[i] }))?;
            residuals[i] = angle(&s.point, yi);
        }
    }
    let wsum: f64 = problem.w.iter().sum();
    Ok(Fit {
        curve,
        times: t.to_vec(),
        residuals,
        report: FitReport {
            iterations,
            total_iterations,
            lambda,
            rms_residual: (state.rss / wsum).sqrt(),
            max_residual,
            rss: state.rss,
            roughness: state.rough,
            objective: state.rss + lambda * state.rough,
            effective_dof: edf,
            gcv,
            lambdas_tried,
        },
    })
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)] // dense reference matrices, indexed as in the maths
mod tests {
    use super::*;

    fn band_from_dense(a: &[Vec<f64>], bw: usize) -> Band {
        let mut b = Band::new(a.len(), bw);
        for i in 0..a.len() {
            for j in i.saturating_sub(bw)..=i {
                b.add(i, j, a[i][j]);
            }
        }
        b
    }

    /// A banded SPD matrix: a random band plus a dominant diagonal.
    fn spd(n: usize, bw: usize, seed: u64) -> Vec<Vec<f64>> {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let mut a = vec![vec![0.0; n]; n];
        for i in 0..n {
            for j in i.saturating_sub(bw)..i {
                let v: f64 = rng.random_range(-1.0..1.0);
                a[i][j] = v;
                a[j][i] = v;
            }
            a[i][i] = 2.0 * bw as f64 + 1.0;
        }
        a
    }

    #[test]
    fn band_cholesky_solves_and_traces_like_dense_inverse() {
        let (n, bw) = (13, 3);
        let a = spd(n, bw, 1);
        let q = spd(n, bw, 2);
        let mut f = band_from_dense(&a, bw);
        let qb = band_from_dense(&q, bw);
        assert!(f.cholesky());
        // Dense inverse by Gauss-Jordan, independent of the band code.
        let mut m: Vec<Vec<f64>> = a
            .iter()
            .enumerate()
            .map(|(i, r)| {
                let mut r = r.clone();
                r.extend((0..n).map(|j| if i == j { 1.0 } else { 0.0 }));
                r
            })
            .collect();
        for c in 0..n {
            let p = m[c][c];
            let row = m[c].clone();
            for (r, rowr) in m.iter_mut().enumerate() {
                let fct = if r == c { 1.0 - 1.0 / p } else { rowr[c] / p };
                for k in 0..2 * n {
                    rowr[k] -= fct * row[k];
                }
            }
        }
        let inv: Vec<Vec<f64>> = m.iter().map(|r| r[n..].to_vec()).collect();
        let mut want = 0.0;
        for i in 0..n {
            for j in 0..n {
                want += inv[i][j] * q[j][i];
            }
        }
        let got = f.trace_inverse_times(&qb);
        assert!((got - want).abs() < 1e-12 * want.abs(), "{got} vs {want}");
        let mut b: Vec<f64> = (0..n).map(|i| i as f64 - 3.0).collect();
        let x: Vec<f64> = (0..n)
            .map(|i| (0..n).map(|j| inv[i][j] * b[j]).sum())
            .collect();
        f.solve(&mut b, 1);
        for i in 0..n {
            assert!((b[i] - x[i]).abs() < 1e-13, "{i}: {} vs {}", b[i], x[i]);
        }
    }

    #[test]
    fn tangent_basis_is_orthonormal_and_tangent() {
        for p in [[0.0, 0.0, 1.0], [0.6, -0.8, 0.0], [-0.48, 0.6, -0.64]] {
            let mut b = [0.0; 6];
            tangent_basis(&p, &mut b);
            for c in 0..2 {
                let bc = &b[c * 3..c * 3 + 3];
                assert!(dot(bc, &p).abs() < 1e-15);
                assert!((norm(bc) - 1.0).abs() < 1e-15);
            }
            assert!(dot(&b[0..3], &b[3..6]).abs() < 1e-15);
        }
    }
}
