//! Spherical weighted averages on `S^d` (Buss & Fillmore, ACM TOG 20(2), 2001).
//!
//! The spherical weighted average of unit vectors `p_i` with weights `w_i`
//! is the point `q` of `S^d` minimising
//!
//! ```text
//! f(q) = 1/2 sum_i w_i theta(q, p_i)^2
//! ```
//!
//! (`theta` the geodesic distance). At the minimiser the weighted log maps
//! cancel, `g(q) = sum_i w_i l_q(p_i) = 0`: seen from `q`, `q` is the Euclidean
//! mean of the points. It exists and is unique when the points of non-zero
//! weight lie in an open hemisphere; otherwise [`Error::IllPosed`] is returned.
//!
//! Two algorithms find it, both starting from the normalised Euclidean mean:
//! - [`Algorithm::A1`], the fixed point `q <- exp_q(g(q))` (linear rate);
//! - [`Algorithm::A2`] (default), Newton's method with the Hessian
//!   `H = sum_i w_i [u_i u_i^T + theta_i cot(theta_i) (P - u_i u_i^T)]`
//!   (`u_i` the unit direction of `l_q(p_i)`, `P` the tangent projector),
//!   safeguarded: where `H` is not positive definite, or a Newton step fails
//!   to decrease the residual `|g|`, an A1 step is taken instead.
//!
//! Input handling: points are normalised on input (any non-zero length is
//! accepted); weights must be non-negative with a positive sum and are
//! normalised to sum 1 internally, so `[1, 3]` and `[0.25, 0.75]` give the
//! same average.

use crate::dim::{dispatch_dim, Dim, Dyn};
use crate::error::{Error, Result};
use crate::hemisphere::{find_hemisphere, Hemisphere};
use crate::sphere::{cos_sinc, dot, norm};

/// The iteration used to find the average.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub enum Algorithm {
    /// Tangent-plane fixed point `q <- exp_q(sum w_i l_q(p_i))`: cheap
    /// iterations, linear convergence that slows as the points spread out.
    A1,
    /// Newton's method on `g(q) = 0`, safeguarded by A1 steps: quadratic
    /// convergence, a few iterations to full `f64` accuracy.
    #[default]
    A2,
}

impl Algorithm {
    /// Lower-case name, as used by the command line and in JSON (`"a1"`, `"a2"`).
    pub fn name(self) -> &'static str {
        match self {
            Algorithm::A1 => "a1",
            Algorithm::A2 => "a2",
        }
    }
}

/// Default tolerance on the residual `|sum_i w_i l_q(p_i)|` (radians).
///
/// Rounding alone makes the residual of the exact answer, computed in `f64`,
/// a few times `1e-16`; at `1e-15` A2 stops within a few ulps of the true
/// average.
pub const DEFAULT_TOLERANCE: f64 = 1e-15;

/// Default cap on iterations. A2 needs 3 to 5; A1 needs tens to hundreds for
/// widely spread points.
pub const DEFAULT_MAX_ITERATIONS: usize = 1000;

/// Knobs of the average computation.
#[derive(Debug, Clone, PartialEq)]
pub struct AverageParams {
    /// Which iteration to run.
    pub algorithm: Algorithm,
    /// Stop when the residual `|sum_i w_i l_q(p_i)|` is at most this (radians);
    /// with [`Algorithm::A2`], the Newton step `|H^-1 g|` (the estimated
    /// distance to the average) must be at most this too, unless the cap is
    /// reached with the residual below it.
    /// Because the exact residual is blurred by rounding, the iteration also
    /// stops when the residual stops falling at a level below
    /// `NOISE_FLOOR_FACTOR` times this tolerance (it then counts as converged).
    pub tolerance: f64,
    /// Give up with [`Error::NoConvergence`] after this many iterations.
    pub max_iterations: usize,
    /// Starting point (normalised on use); the normalised Euclidean mean if `None`.
    pub initial: Option<Vec<f64>>,
}

impl Default for AverageParams {
    fn default() -> Self {
        AverageParams {
            algorithm: Algorithm::A2,
            tolerance: DEFAULT_TOLERANCE,
            max_iterations: DEFAULT_MAX_ITERATIONS,
            initial: None,
        }
    }
}

impl AverageParams {
    /// Default parameters with the given algorithm.
    pub fn with_algorithm(algorithm: Algorithm) -> Self {
        AverageParams {
            algorithm,
            ..Self::default()
        }
    }

    pub(crate) fn check(&self) -> Result<()> {
        if !(self.tolerance.is_finite() && self.tolerance > 0.0) {
            return Err(Error::InvalidParameter(format!(
                "tolerance must be a positive finite number, got {}",
                self.tolerance
            )));
        }
        if self.max_iterations == 0 {
            return Err(Error::InvalidParameter(
                "max_iterations must be at least 1".into(),
            ));
        }
        Ok(())
    }
}

/// When a step fails to lower the residual and the residual is already below
/// this multiple of the tolerance, the iteration has reached the rounding
/// floor: it stops and reports convergence with the residual it reached.
pub const NOISE_FLOOR_FACTOR: f64 = 16.0;

/// A computed spherical weighted average.
#[derive(Debug, Clone, PartialEq)]
pub struct Average {
    /// The average, a unit vector.
    pub point: Vec<f64>,
    /// Iterations taken (steps applied, including rejected Newton trials).
    pub iterations: usize,
    /// `|sum_i w_i l_q(p_i)|` at the returned point (radians).
    pub residual: f64,
}

/// Checked, normalised input: flat unit points and weights summing to 1.
#[derive(Debug, Clone)]
pub(crate) struct Prepared {
    pub dim: usize,
    pub points: Vec<f64>,
    pub weights: Vec<f64>,
}

/// Checks one point and returns it normalised, flat; `index` names it in errors.
pub(crate) fn prepare_point(p: &[f64], dim: usize, index: usize, out: &mut Vec<f64>) -> Result<()> {
    if p.len() != dim {
        return Err(Error::DimensionMismatch {
            index,
            expected: dim,
            found: p.len(),
        });
    }
    if p.iter().any(|x| !x.is_finite()) {
        return Err(Error::NonFinitePoint { index });
    }
    // Scale first so that huge or tiny (but non-zero) vectors normalise
    // without overflow or underflow.
    let big = p.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    if big == 0.0 {
        return Err(Error::ZeroVector { index });
    }
    let len = p.iter().map(|x| (x / big) * (x / big)).sum::<f64>().sqrt() * big;
    if !(len > f64::MIN_POSITIVE) {
        return Err(Error::ZeroVector { index });
    }
    out.extend(p.iter().map(|x| (x / big) / (len / big)));
    Ok(())
}

/// Checks weights (finite, non-negative, positive sum) and normalises them.
pub(crate) fn prepare_weights(weights: &[f64]) -> Result<Vec<f64>> {
    for (index, &w) in weights.iter().enumerate() {
        if !w.is_finite() {
            return Err(Error::NonFiniteWeight { index });
        }
        if w < 0.0 {
            return Err(Error::NegativeWeight { index, value: w });
        }
    }
    let total: f64 = weights.iter().sum();
    if !(total > 0.0) {
        return Err(Error::ZeroTotalWeight);
    }
    if !total.is_finite() {
        // Finite weights whose sum overflows: rescale before summing.
        let big = weights.iter().fold(0.0f64, |m, &w| m.max(w));
        let total: f64 = weights.iter().map(|w| w / big).sum();
        return Ok(weights.iter().map(|w| (w / big) / total).collect());
    }
    Ok(weights.iter().map(|w| w / total).collect())
}

pub(crate) fn prepare<P: AsRef<[f64]>>(points: &[P], weights: &[f64]) -> Result<Prepared> {
    if points.is_empty() {
        return Err(Error::Empty);
    }
    if points.len() != weights.len() {
        return Err(Error::LengthMismatch {
            points: points.len(),
            weights: weights.len(),
        });
    }
    let dim = points[0].as_ref().len();
    if dim < 2 {
        return Err(Error::DimensionTooSmall { found: dim });
    }
    let mut flat = Vec::with_capacity(points.len() * dim);
    for (i, p) in points.iter().enumerate() {
        prepare_point(p.as_ref(), dim, i, &mut flat)?;
    }
    Ok(Prepared {
        dim,
        points: flat,
        weights: prepare_weights(weights)?,
    })
}

/// The spherical weighted average of `points` with `weights`.
///
/// `points` are vectors of `d + 1` coordinates (any non-zero length; they are
/// normalised), `weights` non-negative with a positive sum (normalised to sum
/// 1). Returns the average with the iterations taken and the final residual.
///
/// # Errors
/// Every bad input is an [`Error`] naming the index: empty input, length or
/// dimension mismatch, non-finite numbers, zero vectors, negative or all-zero
/// weights; [`Error::IllPosed`] when the points of non-zero weight do not lie
/// in an open hemisphere; [`Error::NoConvergence`] when the cap is reached.
///
/// ```
/// use sphspline::{weighted_average, AverageParams};
/// let pts = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
/// let avg = weighted_average(&pts, &[1.0, 1.0], &AverageParams::default()).unwrap();
/// let h = std::f64::consts::FRAC_1_SQRT_2;
/// assert!((avg.point[0] - h).abs() < 1e-15 && (avg.point[1] - h).abs() < 1e-15);
/// ```
pub fn weighted_average<P: AsRef<[f64]>>(
    points: &[P],
    weights: &[f64],
    params: &AverageParams,
) -> Result<Average> {
    params.check()?;
    let prep = prepare(points, weights)?;
    dispatch_dim!(prep.dim, |d| average_prepared(d, &prep, params))
}

/// The spherical average with equal weights. See [`weighted_average`].
pub fn average<P: AsRef<[f64]>>(points: &[P], params: &AverageParams) -> Result<Average> {
    weighted_average(points, &vec![1.0; points.len()], params)
}

/// [`weighted_average`] forced through the general run-time-dimension code,
/// bypassing the `S^1`/`S^2`/`S^3` fast paths. For benchmarks and for tests that
/// the fast paths agree with it.
#[doc(hidden)]
pub fn weighted_average_general<P: AsRef<[f64]>>(
    points: &[P],
    weights: &[f64],
    params: &AverageParams,
) -> Result<Average> {
    params.check()?;
    let prep = prepare(points, weights)?;
    average_prepared(Dyn(prep.dim), &prep, params)
}

fn average_prepared<D: Dim>(d: D, prep: &Prepared, params: &AverageParams) -> Result<Average> {
    let n = d.n();
    let mut mean = d.vector();
    for (p, &w) in prep.points.chunks_exact(n).zip(&prep.weights) {
        for (m, pk) in mean.as_mut().iter_mut().zip(p) {
            *m += w * pk;
        }
    }
    let w = &prep.weights;
    let hemi = find_hemisphere(&prep.points, n, |i| w[i] > 0.0, Some(mean.as_ref()));
    let centre = match hemi {
        Hemisphere::Open { centre, .. } => centre,
        Hemisphere::None { margin } => return Err(Error::IllPosed { margin }),
    };
    let mut q = d.vector();
    match &params.initial {
        Some(init) => {
            let mut v = Vec::with_capacity(n);
            prepare_point(init, n, 0, &mut v)
                .map_err(|e| Error::InvalidParameter(format!("initial guess: {e}")))?;
            q.as_mut().copy_from_slice(&v);
        }
        None => q.as_mut().copy_from_slice(&centre),
    }
    let out = solve(
        d,
        &prep.points,
        w,
        q,
        params.algorithm,
        params.tolerance,
        params.max_iterations,
    );
    out.into_average()
}

/// Result of the kernel, in the kernel's own vector type.
#[derive(Debug, Clone)]
pub(crate) struct Solved<V> {
    pub point: V,
    pub iterations: usize,
    pub residual: f64,
    /// Whether the tolerance (or the rounding floor below it) was reached;
    /// if not, `point` is the last iterate.
    pub converged: bool,
}

impl<V: AsRef<[f64]>> Solved<V> {
    /// The public result, or [`Error::NoConvergence`].
    pub(crate) fn into_average(self) -> Result<Average> {
        if !self.converged {
            return Err(Error::NoConvergence {
                iterations: self.iterations,
                residual: self.residual,
            });
        }
        Ok(Average {
            point: self.point.as_ref().to_vec(),
            iterations: self.iterations,
            residual: self.residual,
        })
    }
}

/// The iteration itself, on checked input: unit `points` (flat), weights
/// summing to 1, unit start `q`. Both the public API and the batch engine's
/// CPU path call this, so there is one implementation of A1 and A2.
pub(crate) fn solve<D: Dim>(
    d: D,
    points: &[f64],
    weights: &[f64],
    mut q: D::Vector,
    algorithm: Algorithm,
    tolerance: f64,
    max_iterations: usize,
) -> Solved<D::Vector> {
    let newton = algorithm == Algorithm::A2;
    let mut g = d.vector();
    let mut h = d.matrix();
    let mut res = evaluate(
        d,
        points,
        weights,
        q.as_ref(),
        g.as_mut(),
        newton.then_some(&mut h),
    );
    let mut q_new = d.vector();
    let mut g_new = d.vector();
    let mut h_new = d.matrix();
    let mut step = d.vector();
    let mut iterations = 0;
    loop {
        // With A2 the Newton step at q is the next step and also, as Newton
        // converges quadratically, an estimate of the distance from q to the
        // average: a residual just below the tolerance can still leave q
        // `kappa` times that far away (`kappa = 1 / lambda_min(H)`), and one
        // more step then lands on the rounding floor.
        let took_newton = newton && newton_step(d, &mut h, q.as_ref(), g.as_ref(), step.as_mut());
        if res <= tolerance && !(took_newton && norm(step.as_ref()) > tolerance) {
            break;
        }
        if iterations >= max_iterations {
            return Solved {
                point: q,
                iterations,
                residual: res,
                converged: res <= tolerance,
            };
        }
        iterations += 1;
        if !took_newton {
            step.as_mut().copy_from_slice(g.as_ref());
        }
        exp_step(q.as_ref(), step.as_ref(), q_new.as_mut());
        let mut res_new = evaluate(
            d,
            points,
            weights,
            q_new.as_ref(),
            g_new.as_mut(),
            newton.then_some(&mut h_new),
        );
        if took_newton && !(res_new < res) && res > NOISE_FLOOR_FACTOR * tolerance {
            // The Newton step overshot: take the A1 step from q instead. It
            // is a step of its own, so it counts against the cap.
            if iterations >= max_iterations {
                return Solved {
                    point: q,
                    iterations,
                    residual: res,
                    converged: false,
                };
            }
            iterations += 1;
            exp_step(q.as_ref(), g.as_ref(), q_new.as_mut());
            res_new = evaluate(
                d,
                points,
                weights,
                q_new.as_ref(),
                g_new.as_mut(),
                newton.then_some(&mut h_new),
            );
        }
        if !(res_new < res) && res <= NOISE_FLOOR_FACTOR * tolerance {
            // Rounding floor: the residual can fall no further.
            break;
        }
        std::mem::swap(&mut q, &mut q_new);
        std::mem::swap(&mut g, &mut g_new);
        std::mem::swap(&mut h, &mut h_new);
        res = res_new;
    }
    Solved {
        point: q,
        iterations,
        residual: res,
        converged: true,
    }
}

/// Solves `H x = rhs` on the tangent plane at `q` (the Hessian of `f` at
/// `q`, for unit `points` and `weights` summing to 1), writing `x` into `out`.
/// Returns `false` when `H` is not positive definite there.
///
/// At the average this gives the derivative of the average with respect to
/// the weights: `q' = H^(-1) sum_i w_i' l_q(p_i)` (implicit function theorem).
pub(crate) fn hessian_solve<D: Dim>(
    d: D,
    points: &[f64],
    weights: &[f64],
    q: &[f64],
    rhs: &[f64],
    out: &mut [f64],
) -> bool {
    let mut g = d.vector();
    let mut h = d.matrix();
    evaluate(d, points, weights, q, g.as_mut(), Some(&mut h));
    newton_step(d, &mut h, q, rhs, out)
}

/// `out = exp_q(v)`, renormalised.
#[inline(always)]
fn exp_step(q: &[f64], v: &[f64], out: &mut [f64]) {
    let (c, s) = cos_sinc(norm(v));
    for ((o, qk), vk) in out.iter_mut().zip(q).zip(v) {
        *o = c * qk + s * vk;
    }
    let inv = 1.0 / norm(out);
    out.iter_mut().for_each(|o| *o *= inv);
}

/// Computes `g = sum_i w_i l_q(p_i)` and returns `|g|`; with `hess`, also
/// `H + q q^T` (the Hessian of `f` on the tangent plane, made invertible on
/// the normal line), row-major.
///
/// Per point, with `c = p.q`, `r = p - c q`, `s = |r| = sin(theta)`:
/// `l_q(p) = (theta / s) r` and `theta cot(theta) = theta c / s`, so one
/// `atan2` per point is the only transcendental call.
#[inline(always)]
fn evaluate<D: Dim>(
    d: D,
    points: &[f64],
    weights: &[f64],
    q: &[f64],
    g: &mut [f64],
    hess: Option<&mut D::Matrix>,
) -> f64 {
    let n = d.n();
    g.iter_mut().for_each(|x| *x = 0.0);
    let mut r = d.vector();
    let r = r.as_mut();
    let mut hess = hess.map(|m| {
        let f = D::flat(m);
        f.iter_mut().for_each(|x| *x = 0.0);
        f
    });
    let mut sum_cot = 0.0;
    for (p, &w) in points.chunks_exact(n).zip(weights) {
        if w == 0.0 {
            continue;
        }
        let c = dot(p, q);
        for k in 0..n {
            r[k] = p[k] - c * q[k];
        }
        let s2 = dot(r, r);
        let s = s2.sqrt();
        let theta = s.atan2(c);
        let f = if s > 0.0 {
            theta / s
        } else if c > 0.0 {
            1.0
        } else {
            0.0
        };
        for k in 0..n {
            g[k] += w * f * r[k];
        }
        if let Some(m) = hess.as_deref_mut() {
            // theta cot theta = c * theta / s = c f.
            let tc = c * f;
            sum_cot += w * tc;
            if s2 > 0.0 {
                let a = w * (1.0 - tc) / s2;
                for i in 0..n {
                    for j in 0..n {
                        m[i * n + j] += a * r[i] * r[j];
                    }
                }
            }
        }
    }
    if let Some(m) = hess {
        // H + q q^T = sum_cot (I - q q^T) + sum a r r^T + q q^T.
        for i in 0..n {
            for j in 0..n {
                m[i * n + j] += (1.0 - sum_cot) * q[i] * q[j];
            }
            m[i * n + i] += sum_cot;
        }
    }
    norm(g)
}

/// Solves `(H + q q^T) step = g` by Cholesky in place (`h` is overwritten).
/// Returns `false`, leaving `step` unspecified, when the matrix is not
/// positive definite; the caller then takes an A1 step.
#[inline(always)]
fn newton_step<D: Dim>(d: D, h: &mut D::Matrix, q: &[f64], g: &[f64], step: &mut [f64]) -> bool {
    let n = d.n();
    let a = D::flat(h);
    // Lower-triangular factor L with L L^T = a, stored in the lower half.
    for j in 0..n {
        let mut diag = a[j * n + j];
        for k in 0..j {
            diag -= a[j * n + k] * a[j * n + k];
        }
        if !(diag > 1e-12) {
            return false;
        }
        let l = diag.sqrt();
        a[j * n + j] = l;
        for i in j + 1..n {
            let mut v = a[i * n + j];
            for k in 0..j {
                v -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = v / l;
        }
    }
    for i in 0..n {
        let mut v = g[i];
        for k in 0..i {
            v -= a[i * n + k] * step[k];
        }
        step[i] = v / a[i * n + i];
    }
    for i in (0..n).rev() {
        let mut v = step[i];
        for k in i + 1..n {
            v -= a[k * n + i] * step[k];
        }
        step[i] = v / a[i * n + i];
    }
    // The exact step is tangent; remove the rounding in the normal direction.
    let off = dot(step, q);
    for k in 0..n {
        step[k] -= off * q[k];
    }
    true
}
