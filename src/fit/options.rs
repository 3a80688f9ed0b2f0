//! What a fit is asked for and what it returns.

use crate::curve::SphereBSpline;
use crate::interpolate::Parametrization;
use crate::iteration::Iteration;

/// The control points of the fitted curve: how many, or the knots.
///
/// ```
/// use sphspline::{fit, ControlPoints, FitParams, Smoothing};
/// let times: Vec<f64> = (0..30).map(|i| i as f64 / 29.0).collect();
/// let data: Vec<[f64; 3]> = times.iter().map(|&t| [t.cos(), t.sin(), 0.05 * (9.0 * t).sin()]).collect();
/// let with = |control_points| FitParams { control_points, smoothing: Smoothing::Fixed(0.0), ..FitParams::default() };
/// // Five cubic control points on the data's range [0, 1] are these clamped knots.
/// let by_count = fit(&data, Some(&times), None, &with(ControlPoints::Count(5)))?;
/// let knots = vec![0.0, 0.0, 0.0, 0.0, 0.5, 1.0, 1.0, 1.0, 1.0];
/// let by_knots = fit(&data, Some(&times), None, &with(ControlPoints::Knots(knots.clone())))?;
/// assert_eq!(by_count.curve.knots().knots(), &knots[..]);
/// assert_eq!(by_count.curve, by_knots.curve);
/// # Ok::<(), sphspline::Error>(())
/// ```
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
///
/// ```
/// use sphspline::{fit, ControlPoints, FitParams, Smoothing};
/// let times: Vec<f64> = (0..30).map(|i| i as f64 / 29.0).collect();
/// let data: Vec<[f64; 3]> = times.iter().map(|&t| [t.cos(), t.sin(), 0.05 * (9.0 * t).sin()]).collect();
/// let with = |smoothing| FitParams { control_points: ControlPoints::Count(8), smoothing, ..FitParams::default() };
/// let loose = fit(&data, Some(&times), None, &with(Smoothing::Fixed(1e-4)))?.report;
/// let stiff = fit(&data, Some(&times), None, &with(Smoothing::Fixed(1e-2)))?.report;
/// // More smoothing trades closeness to the data for a smoother curve.
/// assert!(stiff.rss > loose.rss && stiff.roughness < loose.roughness);
/// assert!(stiff.effective_dof < loose.effective_dof);
/// // GCV searches for its own lambda; a fixed one is used as given.
/// let gcv = fit(&data, Some(&times), None, &with(Smoothing::Gcv))?.report;
/// assert!(gcv.lambdas_tried > 0 && loose.lambdas_tried == 0 && loose.lambda == 1e-4);
/// # Ok::<(), sphspline::Error>(())
/// ```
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

/// Knobs of [`fit`](super::fit).
///
/// ```
/// use sphspline::{fit, ControlPoints, FitParams, Smoothing};
/// // A constant-speed great-circle motion has no roughness (it is the
/// // penalty's null space), so no smoothing weight moves the fit off it.
/// let times: Vec<f64> = (0..20).map(|i| i as f64 / 19.0).collect();
/// let data: Vec<[f64; 3]> = times.iter().map(|&t| [t.cos(), t.sin(), 0.0]).collect();
/// for smoothing in [Smoothing::Fixed(0.0), Smoothing::Fixed(1e6)] {
///     let params = FitParams {
///         control_points: ControlPoints::Count(5),
///         smoothing,
///         ..FitParams::default()
///     };
///     let f = fit(&data, Some(&times), None, &params)?;
///     assert!(f.report.max_residual < 1e-10);
/// }
/// # Ok::<(), sphspline::Error>(())
/// ```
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
    pub average: Iteration,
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
            average: Iteration::default(),
        }
    }
}

/// Diagnostics of a fit.
///
/// ```
/// use sphspline::{fit, FitParams};
/// let data: Vec<[f64; 3]> = (0..30)
///     .map(|i| { let a = 0.05 * i as f64; [a.cos(), a.sin(), 0.02 * (7.0 * a).sin()] })
///     .collect();
/// let f = fit(&data, None, None, &FitParams::default())?;
/// // Equal weights: the RSS and RMS are those of the residuals themselves.
/// let rss: f64 = f.residuals.iter().map(|r| r * r).sum();
/// assert!((f.report.rss - rss).abs() <= 1e-15 * rss);
/// assert!((f.report.rms_residual - (rss / 30.0).sqrt()).abs() < 1e-15);
/// assert!(f.report.iterations <= f.report.total_iterations);
/// # Ok::<(), sphspline::Error>(())
/// ```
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
///
/// ```
/// use sphspline::{fit, FitParams};
/// let data: Vec<[f64; 3]> = (0..30)
///     .map(|i| { let a = 0.05 * i as f64; [a.cos(), a.sin(), 0.02 * (7.0 * a).sin()] })
///     .collect();
/// let f = fit(&data, None, None, &FitParams::default())?; // chordal times, GCV
/// assert_eq!((f.times[0], f.times[29], f.residuals.len()), (0.0, 1.0, 30));
/// // A residual is the angle from the curve at the point's time to the point.
/// let (s, y) = (f.curve.eval(f.times[7])?, data[7]);
/// let dot: f64 = s.iter().zip(&y).map(|(a, b)| a * b).sum();
/// let norm = y.iter().map(|v| v * v).sum::<f64>().sqrt();
/// assert!(((dot / norm).min(1.0).acos() - f.residuals[7]).abs() < 1e-12);
/// let max = f.residuals.iter().copied().fold(0.0, f64::max);
/// assert_eq!(f.report.max_residual, max);
/// # Ok::<(), sphspline::Error>(())
/// ```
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
