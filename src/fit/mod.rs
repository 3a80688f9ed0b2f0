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
//! Where the data residuals and the penalty's residuals vanish (data on a
//! constant-speed geodesic, fitted exactly at every `lambda`), `A` is the
//! objective's Hessian and edf the exact trace of the derivative of the
//! fitted points with respect to the data; elsewhere that derivative also
//! has the residuals' second-order terms, which Gauss-Newton leaves out.
//! GCV (Craven and Wahba 1979) scores `V(lambda) = n RSS / (n - edf)^2` with
//! `n = d *` (number of points of positive weight) scalar observations and
//! `RSS = sum_k w_k theta_k^2`; [`Smoothing::Gcv`] evaluates it on a grid of
//! one value a decade and refines the best by golden-section search in
//! `log10 lambda` (see [`GCV_DECADES`]).
//!
//! # Not yet
//!
//! Closed curves (periodic knots) come with the closed curves of issue #11.
//!
//! # Files
//!
//! `options.rs` (what a call asks for and returns), `penalty.rs` (the
//! roughness penalty), `problem.rs` (the data and knots), `least_squares.rs`
//! (Levenberg-Marquardt at a fixed `lambda`), `smoothing.rs` (the limit of
//! large `lambda` and GCV).

mod least_squares;
mod options;
mod penalty;
mod problem;
mod smoothing;

pub use options::{
    ControlPoints, Fit, FitParams, FitReport, Smoothing, DEFAULT_CONTROL_POINTS,
    DEFAULT_OBJECTIVE_TOLERANCE, DEFAULT_STEP_TOLERANCE, GCV_DECADES, GCV_LOG_TOLERANCE,
    GCV_STEP_TOLERANCE, LIMIT_DECADES,
};
pub use penalty::roughness;

use least_squares::{euclidean_start, solve_lambda, start_state, Solved, Work};
use problem::Problem;
use smoothing::{gcv_score, in_limit, penalty_balance, solve_limit, GcvSearch};

use crate::average::weighted_average;
use crate::bspline::KnotVector;
use crate::curve::{prepare_points, SampleKernel, SphereBSpline};
use crate::dim::{dispatch_dim, Dim};
use crate::error::{Error, Result};
use crate::hemisphere::{find_hemisphere, Hemisphere};
use crate::interpolate::{check_times, parameters_with_repeats, TimeOrder};
use crate::location::Location;
use crate::sphere::angle;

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
            check_times(ts, count, count, TimeOrder::NonDecreasing)?;
            ts.to_vec()
        }
        None => parameters_with_repeats(&y, dim, params.parametrization),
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
