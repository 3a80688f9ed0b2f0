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
//! Two algorithms find it, starting from the normalised Euclidean mean (A1)
//! or from that mean corrected to third order in the spread (A2):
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

use std::any::TypeId;

use crate::dim::{dispatch_dim, Const, Dim, Dyn};
use crate::error::{Error, Result};
use crate::hemisphere::{find_hemisphere, Hemisphere, MIN_MARGIN};
use crate::iteration::{Algorithm, Iteration};
use crate::linalg::{cholesky, cholesky_solve};
use crate::sphere::{atan2_nonneg, dot, exp_map, norm, project_tangent, Angle};

/// When a step fails to lower the residual and the residual is already below
/// this multiple of the tolerance, the iteration has reached the rounding
/// floor: it stops and reports convergence with the residual it reached.
pub const NOISE_FLOOR_FACTOR: f64 = 16.0;

/// With [`Algorithm::A2`], the iteration stops only once the Newton step
/// `|H^-1 g|`, an estimate of the distance to the true average, is at most
/// this multiple of the tolerance. The residual alone is not enough: at
/// `|g| = tolerance` the point can still be `|g| / lambda_min(H)` away, more
/// than the tolerance, and one more (cheap, quadratically convergent) step
/// brings it to the rounding floor.
///
/// That last step is not followed by an evaluation where Newton's quadratic
/// convergence already bounds what it would find: after a step `delta`,
/// `|g| <= (M / 2) |delta|^2` (`M` bounding the third derivative of `f`,
/// from the widest angle at hand) and the distance left is at most that
/// over `sum_i w_i theta_i cot(theta_i) <= lambda_min(H)`; when the bound on
/// `|g|` is at most a quarter of the tolerance and the distance at most a
/// quarter of this factor times it, the step's end point is returned as it
/// is. This saves one evaluation of `g` and `H` (of typically three or
/// four) at no loss of accuracy, as the 192-bit reference tests check.
///
/// The GPU's `f32` kernels (`solve` in `shaders/sphere.wgsl`) stop on the
/// residual alone: a step of `0.25 * 1e-7` rad is below the `f32` resolution
/// of the iterate, so there the condition could not be met reliably.
pub const NEWTON_STEP_FACTOR: f64 = 0.25;

/// A computed spherical weighted average.
///
/// ```
/// use sphspline::{weighted_average, Iteration};
/// // Equal weights on the octant's corners: by symmetry, the centre (1, 1, 1) / sqrt 3.
/// let corners = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
/// let it = Iteration::default();
/// let avg = weighted_average(&corners, &[1.0, 1.0, 1.0], &it)?;
/// assert!(avg.point.iter().all(|x| (x - 3f64.sqrt().recip()).abs() < 1e-15));
/// // The residual is the gradient left at the answer: below the tolerance asked.
/// assert!(avg.residual <= it.tolerance && avg.iterations <= it.max_iterations);
/// # Ok::<(), sphspline::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Average {
    /// The average, a unit vector; held inline up to 4 coordinates (`S^1`
    /// to `S^3`: no allocation), on the heap beyond. It dereferences to a
    /// `[f64]`; `to_vec()` gives a `Vec`.
    pub point: smallvec::SmallVec<[f64; 4]>,
    /// Iterations taken (steps applied, including rejected Newton trials).
    pub iterations: usize,
    /// `|sum_i w_i l_q(p_i)|` at the returned point (radians). Where A2
    /// accepted its last Newton step on the quadratic-convergence bound
    /// without evaluating at its end (see `NEWTON_STEP_FACTOR` in this module), this is
    /// that bound plus one ulp, an upper estimate of the residual.
    pub residual: f64,
}

/// Checks one point and writes it, normalised, into `out` (`dim` entries);
/// `index` names it in errors.
#[inline]
pub(crate) fn normalize_point_into(
    p: &[f64],
    dim: usize,
    index: usize,
    out: &mut [f64],
) -> Result<()> {
    if p.len() != dim {
        return Err(Error::DimensionMismatch {
            index,
            expected: dim,
            found: p.len(),
        });
    }
    let mut big = 0.0f64;
    let mut sum = 0.0;
    for &x in p {
        if !x.is_finite() {
            return Err(Error::NonFinitePoint { index });
        }
        big = big.max(x.abs());
        sum += x * x;
    }
    if big == 0.0 {
        return Err(Error::ZeroVector { index });
    }
    if (1e-150..1e150).contains(&big) {
        // No overflow or underflow possible in the squares.
        let inv = 1.0 / sum.sqrt();
        out.iter_mut().zip(p).for_each(|(o, x)| *o = x * inv);
    } else {
        // Scale first so that huge or tiny (but non-zero) vectors normalise
        // without overflow or underflow.
        let len = p.iter().map(|x| (x / big) * (x / big)).sum::<f64>().sqrt();
        out.iter_mut()
            .zip(p)
            .for_each(|(o, x)| *o = (x / big) / len);
    }
    Ok(())
}

/// Checks one point and appends it, normalised, to `out`.
pub(crate) fn prepare_point(p: &[f64], dim: usize, index: usize, out: &mut Vec<f64>) -> Result<()> {
    let at = out.len();
    out.resize(at + dim, 0.0);
    normalize_point_into(p, dim, index, &mut out[at..]).inspect_err(|_| out.truncate(at))
}

/// Checks weights (finite, non-negative, positive sum) and writes them,
/// normalised to sum 1, into `out`.
#[inline]
pub(crate) fn normalize_weights_into(weights: &[f64], out: &mut [f64]) -> Result<()> {
    let mut total = 0.0;
    for (index, &w) in weights.iter().enumerate() {
        if !w.is_finite() {
            return Err(Error::NonFiniteWeight { index });
        }
        if w < 0.0 {
            return Err(Error::NegativeWeight { index, value: w });
        }
        total += w;
    }
    if !(total > 0.0) {
        return Err(Error::ZeroTotalWeight);
    }
    if !(total.is_finite() && total >= f64::MIN_POSITIVE) {
        // Finite weights whose sum overflows, or is subnormal (so that
        // `1 / total` overflows): scale by the largest before summing.
        let big = weights.iter().fold(0.0f64, |m, &w| m.max(w));
        let total: f64 = weights.iter().map(|w| w / big).sum();
        out.iter_mut()
            .zip(weights)
            .for_each(|(o, w)| *o = (w / big) / total);
        return Ok(());
    }
    let inv = 1.0 / total;
    out.iter_mut().zip(weights).for_each(|(o, w)| *o = w * inv);
    Ok(())
}

/// Checks weights and returns them normalised to sum 1.
pub(crate) fn prepare_weights(weights: &[f64]) -> Result<Vec<f64>> {
    let mut out = vec![0.0; weights.len()];
    normalize_weights_into(weights, &mut out)?;
    Ok(out)
}

/// Point sets up to this size, in up to 4 coordinates, are prepared on the
/// stack: no allocation but the result's.
const SMALL_POINTS: usize = 16;

/// Checks the shape of the input; returns the ambient dimension.
fn check_shape<P: AsRef<[f64]>>(points: &[P], weights: &[f64]) -> Result<usize> {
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
    Ok(dim)
}

/// Checks and normalises the input into `flat` and `w`, then averages.
fn average_in<D: Dim, P: AsRef<[f64]>>(
    d: D,
    points: &[P],
    weights: &[f64],
    flat: &mut [f64],
    w: &mut [f64],
    params: &Iteration,
    start: Option<&[f64]>,
) -> Result<Average> {
    let n = d.n();
    for (i, p) in points.iter().enumerate() {
        normalize_point_into(p.as_ref(), n, i, &mut flat[i * n..][..n])?;
    }
    normalize_weights_into(weights, w)?;
    average_prepared(d, flat, w, params, start)
}

/// Runs [`average_in`] with stack buffers when the input is small.
fn average_dispatch<D: Dim, P: AsRef<[f64]>>(
    d: D,
    points: &[P],
    weights: &[f64],
    params: &Iteration,
    start: Option<&[f64]>,
) -> Result<Average> {
    let (m, n) = (points.len(), d.n());
    if m <= SMALL_POINTS && n <= 4 {
        let mut flat = [0.0; 4 * SMALL_POINTS];
        let mut w = [0.0; SMALL_POINTS];
        average_in(
            d,
            points,
            weights,
            &mut flat[..m * n],
            &mut w[..m],
            params,
            start,
        )
    } else {
        let mut flat = vec![0.0; m * n];
        let mut w = vec![0.0; m];
        average_in(d, points, weights, &mut flat, &mut w, params, start)
    }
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
/// use sphspline::{weighted_average, Iteration};
/// let pts = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
/// let avg = weighted_average(&pts, &[1.0, 1.0], &Iteration::default()).unwrap();
/// let h = std::f64::consts::FRAC_1_SQRT_2;
/// assert!((avg.point[0] - h).abs() < 1e-15 && (avg.point[1] - h).abs() < 1e-15);
/// ```
pub fn weighted_average<P: AsRef<[f64]>>(
    points: &[P],
    weights: &[f64],
    params: &Iteration,
) -> Result<Average> {
    params.check()?;
    let dim = check_shape(points, weights)?;
    dispatch_dim!(dim, |d| average_dispatch(d, points, weights, params, None))
}

/// [`weighted_average`] started from `start` (normalised on use) instead of
/// the Euclidean mean. `f` has other critical points (on `S^1` a second
/// minimum the long way round, on `S^d` saddles), and an iteration started
/// far from the average can end on one: the answer is kept only if it lies
/// in the open hemisphere of the points, else the iteration is run again
/// from the usual start.
///
/// # Errors
/// As [`weighted_average`], and [`Error::InvalidParameter`] for a starting
/// point that is not a non-zero finite vector of the points' dimension.
pub fn weighted_average_from<P: AsRef<[f64]>>(
    points: &[P],
    weights: &[f64],
    start: &[f64],
    params: &Iteration,
) -> Result<Average> {
    params.check()?;
    let dim = check_shape(points, weights)?;
    dispatch_dim!(dim, |d| average_dispatch(
        d,
        points,
        weights,
        params,
        Some(start)
    ))
}

/// [`weighted_average`] forced through the general run-time-dimension code,
/// bypassing the `S^1`/`S^2`/`S^3` fast paths. For benchmarks and for tests that
/// the fast paths agree with it.
#[doc(hidden)]
pub fn weighted_average_general<P: AsRef<[f64]>>(
    points: &[P],
    weights: &[f64],
    params: &Iteration,
) -> Result<Average> {
    params.check()?;
    let dim = check_shape(points, weights)?;
    average_dispatch(Dyn(dim), points, weights, params, None)
}

fn average_prepared<D: Dim>(
    d: D,
    points: &[f64],
    w: &[f64],
    params: &Iteration,
    start: Option<&[f64]>,
) -> Result<Average> {
    let n = d.n();
    let mut centre = d.vector();
    for (i, &wi) in w.iter().enumerate() {
        let p = point_at(points, n, i);
        for (m, pk) in centre.as_mut().iter_mut().zip(p) {
            *m += wi * pk;
        }
    }
    // The quick test (every point of non-zero weight on the positive side of
    // the Euclidean mean) settles nearly every input without Wolfe's algorithm.
    // The rounding of `p . m` (a few ulps of the terms, `m` itself computed)
    // is allowed for, so that a pass is conclusive even when `|m|` is tiny.
    let margin = MIN_MARGIN * norm(centre.as_ref()) + (w.len() + n) as f64 * f64::EPSILON;
    let quick = w
        .iter()
        .enumerate()
        .all(|(i, &wi)| wi == 0.0 || dot(point_at(points, n, i), centre.as_ref()) > margin);
    if quick {
        let len = norm(centre.as_ref());
        centre.as_mut().iter_mut().for_each(|x| *x /= len);
    } else {
        match find_hemisphere(points, n, |i| w[i] > 0.0, None) {
            Hemisphere::Open { centre: c, .. } => centre.as_mut().copy_from_slice(&c),
            Hemisphere::None { margin } => return Err(Error::IllPosed { margin }),
        }
    }
    let run = |q: D::Vector| {
        solve(
            d,
            points,
            w,
            q,
            params.algorithm,
            params.tolerance,
            params.max_iterations,
            None,
        )
    };
    let Some(init) = start else {
        let start = if quick && params.algorithm == Algorithm::A2 {
            third_order_start(d, points, w, &centre)
        } else {
            centre.clone()
        };
        let out = run(start);
        return out.into_average();
    };
    let mut q = d.vector();
    normalize_point_into(init, n, 0, q.as_mut())
        .map_err(|e| Error::InvalidParameter(format!("initial guess: {e}")))?;
    let out = run(q);
    // f has other critical points (on S^1 a second minimum the long way
    // round, on S^d saddles), and an iteration started far from the average
    // can end on one. The average is the only critical point in the open
    // hemisphere around `centre`: keep the answer only if it lies there.
    if out.converged && dot(out.point.as_ref(), centre.as_ref()) <= 0.0 {
        let spent = out.iterations;
        let mut again = run(centre);
        again.iterations += spent;
        return again.into_average();
    }
    out.into_average()
}

/// A start better than the normalised Euclidean mean `m`, from the
/// expansion of the mean in tangent coordinates at the average `q`
/// (`p_i = exp_q(v_i)`, `sum w_i v_i = 0`):
/// `sum w_i p_i = (1 - |v|^2 / 2) q - (1/6) sum w_i |v_i|^2 v_i + O(|v|^4)`,
/// so `m ~ q - (1/6) sum w_i |v_i|^2 v_i`. With `v_i ~ r_i = p_i - (p_i.m) m`
/// this gives `q ~ m + (1/6) sum w_i |r_i|^2 r_i`, an error of fifth instead
/// of third order in the spread, at the price of one pass of dot products.
/// Newton's method then needs one iteration fewer on most inputs.
fn third_order_start<D: Dim>(d: D, points: &[f64], w: &[f64], m: &D::Vector) -> D::Vector {
    let n = d.n();
    let m = m.as_ref();
    let mut q = d.vector();
    q.as_mut().copy_from_slice(m);
    let mut r = d.vector();
    for (i, &wi) in w.iter().enumerate() {
        let p = point_at(points, n, i);
        let c = dot(p, m);
        let r = r.as_mut();
        for k in 0..n {
            r[k] = p[k] - c * m[k];
        }
        let f = wi * dot(r, r) / 6.0;
        for (qk, rk) in q.as_mut().iter_mut().zip(r.iter()) {
            *qk += f * rk;
        }
    }
    let len = norm(q.as_ref());
    q.as_mut().iter_mut().for_each(|x| *x /= len);
    q
}

/// Point `i` of flat `points` of `n` coordinates each: a slice whose length
/// the compiler knows where `n` is a constant, so that loops over it unroll
/// (`chunks_exact(n)` leaves the length to run time).
#[inline(always)]
fn point_at(points: &[f64], n: usize, i: usize) -> &[f64] {
    &points[i * n..][..n]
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
            point: smallvec::SmallVec::from_slice(self.point.as_ref()),
            iterations: self.iterations,
            residual: self.residual,
        })
    }
}

/// The iteration itself, on checked input: unit `points` (flat), weights
/// summing to 1, unit start `q`. Both the public API and the batch engine's
/// CPU path call this, so there is one implementation of A1 and A2.
#[allow(clippy::too_many_arguments)] // the kernel's inputs, kept flat for the hot path
pub(crate) fn solve<D: Dim>(
    d: D,
    points: &[f64],
    weights: &[f64],
    q: D::Vector,
    algorithm: Algorithm,
    tolerance: f64,
    max_iterations: usize,
    carry: Option<&mut AngleCarry>,
) -> Solved<D::Vector> {
    solve_with::<D, false>(
        d,
        points,
        weights,
        q,
        algorithm,
        tolerance,
        max_iterations,
        carry,
    )
}

/// [`solve`], and with `TRACKED` for a carry whose points move between
/// solves (the interpolation solver's, see [`AngleCarry`]): its drift is
/// allowed for, and the Hessian's factor kept where the carry asks for it.
/// A compile-time switch, so that the plain averages and curve sweeps run
/// the loop without that bookkeeping (as a run-time one it cost them 2 to
/// 4% of their instructions).
#[allow(clippy::too_many_arguments)]
pub(crate) fn solve_with<D: Dim, const TRACKED: bool>(
    d: D,
    points: &[f64],
    weights: &[f64],
    mut q: D::Vector,
    algorithm: Algorithm,
    tolerance: f64,
    max_iterations: usize,
    carry: Option<&mut AngleCarry>,
) -> Solved<D::Vector> {
    let n = d.n();
    let mut nonzero = weights.iter().enumerate().filter(|&(_, &w)| w != 0.0);
    if let (Some((only, _)), None) = (nonzero.next(), nonzero.next()) {
        // One point of non-zero weight (a clamped curve's end, a knot of
        // full multiplicity): the average is that point, exactly.
        q.as_mut()
            .copy_from_slice(&points[only * n..(only + 1) * n]);
        if let Some(c) = carry {
            c.invalidate();
        }
        return Solved {
            point: q,
            iterations: 0,
            residual: 0.0,
            converged: true,
        };
    }
    let newton = algorithm == Algorithm::A2;
    let mut g = d.vector();
    let mut h = d.matrix();
    let m = weights.len();
    // Scratch for the angles, sized to the input: zeroing the 16-point
    // buffers cost ~100 instructions per curve sample of 4 points.
    let mut tiny = [Angle::default(); 8];
    let mut stack: [Angle; 2 * SMALL_POINTS];
    let mut heap = Vec::new();
    let (mut angles, mut angles_new) = if m <= 4 {
        let (a, b) = tiny.split_at_mut(4);
        (&mut a[..m], &mut b[..m])
    } else if m <= SMALL_POINTS {
        stack = [Angle::default(); 2 * SMALL_POINTS];
        let (a, b) = stack.split_at_mut(SMALL_POINTS);
        (&mut a[..m], &mut b[..m])
    } else {
        heap.resize(2 * m, Angle::default());
        heap.split_at_mut(m)
    };
    // Angles carried over from the previous sample of a sweep, if they are
    // for these points and near enough to this start.
    let carried = carry.as_deref().filter(|c| {
        c.valid
            && c.hops < MAX_CARRY_HOPS
            && c.angles.len() == m
            && chord(&c.point, q.as_ref()) + if TRACKED { c.drift } else { 0.0 }
                <= 0.9 * INCREMENTAL_STEP
    });
    let hops = carried.map_or(0, |c| c.hops + 1);
    let mut ev = evaluate(
        d,
        points,
        weights,
        q.as_ref(),
        g.as_mut(),
        newton.then_some(&mut h),
        angles,
        carried.map(|c| &c.angles[..]),
    );
    let mut res = ev.residual;
    let mut q_new = d.vector();
    let mut g_new = d.vector();
    let mut h_new = d.matrix();
    let mut step = d.vector();
    let mut iterations = 0;
    let mut converged = true;
    // Set when the last Newton step was accepted on the quadratic bound
    // without evaluating at its end point (`q_new`); `q` stays the last
    // point evaluated, whose angles are carried.
    let mut accepted_on_bound = false;
    // Whether `h` holds the Cholesky factor of `H + q q^T` at `q` (the
    // last Newton step's), for a tracked carry that keeps it.
    let mut factored = false;
    loop {
        // With A2 the Newton step at q is the next step and also, as Newton
        // converges quadratically, an estimate of the distance from q to the
        // average: a residual just below the tolerance can still leave q
        // `kappa` times that far away (`kappa = 1 / lambda_min(H)`), and one
        // more step then lands on the rounding floor.
        let took_newton = newton && newton_step(d, &mut h, q.as_ref(), g.as_ref(), step.as_mut());
        if TRACKED {
            factored = took_newton;
        }
        if res <= tolerance
            && !(took_newton && norm(step.as_ref()) > NEWTON_STEP_FACTOR * tolerance)
        {
            break;
        }
        if iterations >= max_iterations {
            converged = res <= tolerance;
            break;
        }
        iterations += 1;
        if !took_newton {
            step.as_mut().copy_from_slice(g.as_ref());
        }
        exp_map(q.as_ref(), step.as_ref(), q_new.as_mut());
        let step_len = norm(step.as_ref());
        // A step this short ends within rounding of the average whenever
        // the quadratic bound says so; longer ones cannot pass it.
        if took_newton && step_len * step_len < tolerance {
            if let Some(bound) = ev.after_newton_step(step_len) {
                if bound <= tolerance / 4.0
                    && bound / ev.curvature_floor <= NEWTON_STEP_FACTOR * tolerance / 4.0
                {
                    accepted_on_bound = true;
                    res = bound + f64::EPSILON;
                    break;
                }
            }
        }
        let near = step_len <= INCREMENTAL_STEP;
        let mut ev_new = evaluate(
            d,
            points,
            weights,
            q_new.as_ref(),
            g_new.as_mut(),
            newton.then_some(&mut h_new),
            angles_new,
            near.then_some(&*angles),
        );
        let mut res_new = ev_new.residual;
        if took_newton && !(res_new < res) && res > NOISE_FLOOR_FACTOR * tolerance {
            // The Newton step overshot: take the A1 step from q instead. It
            // is a step of its own, so it counts against the cap.
            if iterations >= max_iterations {
                converged = false;
                break;
            }
            iterations += 1;
            exp_map(q.as_ref(), g.as_ref(), q_new.as_mut());
            let near = norm(g.as_ref()) <= INCREMENTAL_STEP;
            ev_new = evaluate(
                d,
                points,
                weights,
                q_new.as_ref(),
                g_new.as_mut(),
                newton.then_some(&mut h_new),
                angles_new,
                near.then_some(&*angles),
            );
            res_new = ev_new.residual;
        }
        if !(res_new < res) && res <= NOISE_FLOOR_FACTOR * tolerance {
            // Rounding floor: the residual can fall no further.
            break;
        }
        std::mem::swap(&mut q, &mut q_new);
        std::mem::swap(&mut g, &mut g_new);
        std::mem::swap(&mut h, &mut h_new);
        std::mem::swap(&mut angles, &mut angles_new);
        res = res_new;
        ev = ev_new;
    }
    if let Some(c) = carry {
        // Sized once per sweep; the copies then have known lengths.
        c.point.resize(n, 0.0);
        c.point.copy_from_slice(q.as_ref());
        c.angles.resize(m, Angle::default());
        c.angles.copy_from_slice(angles);
        c.valid = true;
        c.hops = hops;
        if TRACKED {
            c.drift = 0.0;
            c.factored = c.keep_factor && factored;
            if c.factored {
                let f = D::flat(&mut h);
                c.factor.resize(f.len(), 0.0);
                c.factor.copy_from_slice(f);
            }
        }
    }
    if accepted_on_bound {
        std::mem::swap(&mut q, &mut q_new);
    }
    Solved {
        point: q,
        iterations,
        residual: res,
        converged,
    }
}

/// The angles from the last point of one solve to its points, handed to the
/// next solve on the same points (the next sample of a curve in the same
/// knot span), whose first evaluation then needs no `atan2`.
///
/// The interpolation solver keeps one per interpolated point across its
/// iterations and solves with them through [`solve_with`]`::<_, true>`
/// (tracked): there the points move between solves (by at most
/// [`AngleCarry::points_moved`]'s total), and it also asks for the
/// Cholesky factor of the Hessian at the carried point
/// ([`AngleCarry::keeping_factor`]), which its Newton step reuses.
#[derive(Debug, Clone, Default)]
pub(crate) struct AngleCarry {
    point: Vec<f64>,
    angles: Vec<Angle>,
    valid: bool,
    /// Solves since the angles were last computed by `atan2`.
    hops: usize,
    /// How far (radians) each point may have moved since the angles were
    /// computed: `|theta_new - theta_old|` is at most the start's distance
    /// from `point` plus this, and must stay within [`INCREMENTAL_STEP`].
    drift: f64,
    /// Whether the solve should also keep its last Cholesky factor.
    keep_factor: bool,
    /// Whether `factor` holds the factor of `H + q q^T` at `point`
    /// (lower triangle, reciprocal diagonal: see `newton_step`).
    factored: bool,
    factor: Vec<f64>,
}

/// Each incremental update adds about an ulp of rounding to an angle, and
/// carried angles would pile these up sample after sample; so every few
/// solves the angles are computed afresh with `atan2`.
const MAX_CARRY_HOPS: usize = 3;

impl AngleCarry {
    /// A carry whose solves also keep the Cholesky factor of the Hessian at
    /// their last evaluated point (see [`AngleCarry::linearisation`]).
    pub(crate) fn keeping_factor() -> Self {
        AngleCarry {
            keep_factor: true,
            ..Self::default()
        }
    }

    /// Forgets the carried angles (the points changed).
    pub(crate) fn invalidate(&mut self) {
        self.valid = false;
        self.factored = false;
    }

    /// Records that each point moved by at most `by` radians (along a
    /// great circle) since the angles were computed.
    pub(crate) fn points_moved(&mut self, by: f64) {
        self.drift += by;
    }

    /// The last point `q` the solve evaluated (within its last step of the
    /// returned average, where Newton's method stopped on the quadratic
    /// bound; the average itself otherwise), the angles from `q` to the
    /// points (`theta` NaN where the weight was zero), and the Cholesky
    /// factor of `H + q q^T` at `q`. `None` unless the solve kept them.
    pub(crate) fn linearisation(&self) -> Option<(&[f64], &[Angle], &[f64])> {
        (self.valid && self.factored).then(|| (&self.point[..], &self.angles[..], &self.factor[..]))
    }
}

/// `out = H v` for a tangent vector `v` at `q`, with `H + q q^T = L L^T`
/// given by its Cholesky factor `factor` as `newton_step` leaves it (lower
/// triangle, the diagonal holding `1 / L_jj`); the `q q^T` part, zero on
/// tangent vectors up to rounding, is projected out. The same product as
/// [`hessian_apply`] up to the rounding of the factorisation, without
/// evaluating the Hessian again. Returns `false` if the result is not finite.
pub(crate) fn factor_apply<D: Dim>(
    d: D,
    factor: &[f64],
    q: &[f64],
    v: &[f64],
    out: &mut [f64],
) -> bool {
    let n = d.n();
    let l = &factor[..n * n];
    let (q, v, out) = (&q[..n], &v[..n], &mut out[..n]);
    // y = L^T v, then out = L y.
    let mut y = d.vector();
    let y = &mut y.as_mut()[..n];
    for k in 0..n {
        let mut acc = v[k] / l[k * n + k];
        for i in k + 1..n {
            acc += l[i * n + k] * v[i];
        }
        y[k] = acc;
    }
    for i in 0..n {
        let mut acc = y[i] / l[i * n + i];
        for k in 0..i {
            acc += l[i * n + k] * y[k];
        }
        out[i] = acc;
    }
    project_tangent(out, q);
    out.iter().all(|x| x.is_finite())
}

/// `|a - b|`, an upper bound for the angle between nearby unit vectors
/// (`theta = 2 asin(|a - b| / 2) <= |a - b| (1 + |a - b|^2 / 20)` for
/// `|a - b| <= 0.1`; callers leave that margin).
#[inline(always)]
fn chord(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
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
    let mut angles = vec![Angle::default(); weights.len()];
    let mut h = hessian_at(d, points, weights, q, &mut angles);
    newton_step(d, &mut h, q, rhs, out)
}

/// `H + q q^T` at `q` (lower triangle), for unit `points` and `weights`
/// summing to 1; the angles from `q` to the points go to `angles`.
fn hessian_at<D: Dim>(
    d: D,
    points: &[f64],
    weights: &[f64],
    q: &[f64],
    angles: &mut [Angle],
) -> D::Matrix {
    let mut g = d.vector();
    let mut h = d.matrix();
    evaluate(
        d,
        points,
        weights,
        q,
        g.as_mut(),
        Some(&mut h),
        angles,
        None,
    );
    h
}

/// `out = H v` for a tangent vector `v` at `q`, with `H` the Hessian of `f`
/// at `q` (unit `points`, `weights` summing to 1, none zero); the angles
/// from `q` to the points go to `angles`. Returns `false` if the result is
/// not finite.
pub(crate) fn hessian_apply<D: Dim>(
    d: D,
    points: &[f64],
    weights: &[f64],
    q: &[f64],
    v: &[f64],
    out: &mut [f64],
    angles: &mut [Angle],
) -> bool {
    let n = d.n();
    let mut h = hessian_at(d, points, weights, q, angles);
    // Only the lower triangle of H + q q^T is built; v is tangent, so the
    // q q^T part contributes q (q . v) = 0 up to rounding, removed below.
    let m = D::flat(&mut h);
    for i in 0..n {
        let mut acc = 0.0;
        for j in 0..n {
            let hij = if j <= i { m[i * n + j] } else { m[j * n + i] };
            acc += hij * v[j];
        }
        out[i] = acc;
    }
    project_tangent(out, q);
    out.iter().all(|x| x.is_finite())
}

/// Steps up to this length (radians) update the angles incrementally
/// instead of calling `atan2`: `|theta_new - theta_old| <= |step|` (triangle
/// inequality), so `|x| = |tan(delta)| <= tan(0.1) < 0.1004` in
/// [`angle_change`], whose series is then exact to `x^19 / 19 < 6e-21`, far
/// below rounding. From the normalised Euclidean mean, A2 usually needs
/// `atan2` at its first evaluation only.
pub(crate) const INCREMENTAL_STEP: f64 = 0.1;

/// `theta_new - theta_old` from the sines and cosines of both angles:
/// `delta = atan(sin(delta) / cos(delta))` with
/// `sin(delta) = s c_old - c s_old` and `cos(delta) = c c_old + s s_old`,
/// and `atan x = x - x^3/3 + x^5/5 - ... + x^17/17` for the small `x` at
/// hand. The rounding error is that of `atan2(s, c)` itself: a few ulps of
/// the inputs `s` and `c`.
#[inline(always)]
fn angle_change(old: &Angle, s: f64, c: f64) -> f64 {
    let x = (s * old.c - c * old.s) / (c * old.c + s * old.s);
    let x2 = x * x;
    if x2 < 1e-6 {
        // |x| < 1e-3: the series to x^5 / 5 leaves x^7 / 7 < 1.5e-22, far
        // below an ulp of any angle it is added to. Near convergence every
        // update is of this kind.
        return x * (1.0 - x2 * (1.0 / 3.0 - x2 * (1.0 / 5.0)));
    }
    let mut acc = 1.0 / 17.0;
    for k in [15.0, 13.0, 11.0, 9.0, 7.0, 5.0, 3.0, 1.0] {
        acc = 1.0 / k - x2 * acc;
    }
    x * acc
}

/// Computes `g = sum_i w_i l_q(p_i)` and returns `|g|`; with `hess`, also
/// `H + q q^T` (the Hessian of `f` on the tangent plane, made invertible on
/// the normal line), row-major.
///
/// Per point, with `c = p.q`, `r = p - c q`, `s = |r| = sin(theta)`:
/// `l_q(p) = (theta / s) r` and `theta cot(theta) = theta c / s`, so the
/// angle is the only transcendental quantity. It is `atan2(s, c)`, or, when
/// `prev` holds the angles at a point at most [`INCREMENTAL_STEP`] away,
/// the previous angle plus the change (see [`angle_change`]), which needs no
/// transcendental call at all. Each point's `(theta, s, c)` is stored in
/// `angles` for the next evaluation.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn evaluate<D: Dim>(
    d: D,
    points: &[f64],
    weights: &[f64],
    q: &[f64],
    g: &mut [f64],
    hess: Option<&mut D::Matrix>,
    angles: &mut [Angle],
    prev: Option<&[Angle]>,
) -> Evaluated {
    if let Some(h) = hess {
        // `S^1`, `S^2`, `S^3` with the Hessian (every A2 evaluation): the
        // fixed-size kernel, same arithmetic in the same order.
        macro_rules! fixed {
            ($n:literal) => {
                if TypeId::of::<D>() == TypeId::of::<Const<$n>>() {
                    let g: &mut [f64; $n] = g.try_into().expect("gradient of the dimension");
                    return evaluate_fixed::<$n>(points, weights, q, g, D::flat(h), angles, prev);
                }
            };
        }
        fixed!(2);
        fixed!(3);
        fixed!(4);
        return evaluate_general(d, points, weights, q, g, Some(h), angles, prev);
    }
    evaluate_general(d, points, weights, q, g, None, angles, prev)
}

/// [`evaluate`] for `S^(N-1)` with the Hessian, on fixed-size arrays: every
/// loop has a constant trip count and the sums stay in registers. The
/// arithmetic is that of [`evaluate_general`], operation for operation, so
/// both give the same bits (`tests/kernels.rs` compares the fast paths with
/// the general one).
#[inline(always)]
fn evaluate_fixed<const N: usize>(
    points: &[f64],
    weights: &[f64],
    q: &[f64],
    g_out: &mut [f64; N],
    h_out: &mut [f64],
    angles: &mut [Angle],
    prev: Option<&[Angle]>,
) -> Evaluated {
    let q: &[f64; N] = q.try_into().expect("iterate of the dimension");
    let h_out = &mut h_out[..N * N];
    let count = weights.len();
    let points = &points[..count * N];
    let angles = &mut angles[..count];
    let prev = prev.map(|p| &p[..count]);
    let mut g = [0.0; N];
    let mut h = [[0.0; N]; N];
    let mut sum_cot = 0.0;
    let mut widest = Angle::default();
    for i in 0..count {
        let w = weights[i];
        if w == 0.0 {
            angles[i].theta = f64::NAN;
            continue;
        }
        let p: &[f64; N] = points[i * N..i * N + N].try_into().expect("N coordinates");
        let c = dot(p, q);
        let mut r = [0.0; N];
        for k in 0..N {
            r[k] = p[k] - c * q[k];
        }
        let s2 = dot(&r, &r);
        let s = s2.sqrt();
        let theta = match prev {
            Some(prev) if !prev[i].theta.is_nan() => prev[i].theta + angle_change(&prev[i], s, c),
            _ => atan2_nonneg(s, c),
        };
        let angle = Angle { theta, s, c };
        angles[i] = angle;
        if theta > widest.theta {
            widest = angle;
        }
        let f = if s > 0.0 {
            theta / s
        } else if c > 0.0 {
            1.0
        } else {
            0.0
        };
        for k in 0..N {
            g[k] += w * f * r[k];
        }
        let tc = c * f;
        sum_cot += w * tc;
        if s2 > 0.0 {
            let a = w * (1.0 - tc) / s2;
            for a_i in 0..N {
                let ar = a * r[a_i];
                for j in 0..=a_i {
                    h[a_i][j] += ar * r[j];
                }
            }
        }
    }
    for i in 0..N {
        let bq = (1.0 - sum_cot) * q[i];
        for j in 0..=i {
            h[i][j] += bq * q[j];
        }
        h[i][i] += sum_cot;
    }
    // Only the lower triangle: the Cholesky factor and `hessian_apply` read
    // no more.
    for i in 0..N {
        h_out[i * N..i * N + i + 1].copy_from_slice(&h[i][..=i]);
    }
    *g_out = g;
    Evaluated {
        residual: norm(&g),
        curvature_floor: sum_cot,
        widest,
    }
}

/// [`evaluate`] for any dimension (and without the Hessian, for A1).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn evaluate_general<D: Dim>(
    d: D,
    points: &[f64],
    weights: &[f64],
    q: &[f64],
    g: &mut [f64],
    hess: Option<&mut D::Matrix>,
    angles: &mut [Angle],
    prev: Option<&[Angle]>,
) -> Evaluated {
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
    let mut widest = Angle::default();
    for (i, &w) in weights.iter().enumerate() {
        let p = point_at(points, n, i);
        if w == 0.0 {
            // Not needed now, but it may be carried to a solve where the
            // weight is not zero: mark it unknown.
            angles[i].theta = f64::NAN;
            continue;
        }
        let c = dot(p, q);
        for k in 0..n {
            r[k] = p[k] - c * q[k];
        }
        let s2 = dot(r, r);
        let s = s2.sqrt();
        let theta = match prev {
            Some(prev) if !prev[i].theta.is_nan() => prev[i].theta + angle_change(&prev[i], s, c),
            _ => atan2_nonneg(s, c),
        };
        angles[i] = Angle { theta, s, c };
        if theta > widest.theta {
            widest = angles[i];
        }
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
                // Only the lower triangle: the Cholesky factor reads no more.
                let a = w * (1.0 - tc) / s2;
                for i in 0..n {
                    let ar = a * r[i];
                    for j in 0..=i {
                        m[i * n + j] += ar * r[j];
                    }
                }
            }
        }
    }
    if let Some(m) = hess {
        // H + q q^T = sum_cot (I - q q^T) + sum a r r^T + q q^T (lower triangle).
        for i in 0..n {
            let bq = (1.0 - sum_cot) * q[i];
            for j in 0..=i {
                m[i * n + j] += bq * q[j];
            }
            m[i * n + i] += sum_cot;
        }
    }
    Evaluated {
        residual: norm(g),
        curvature_floor: sum_cot,
        widest,
    }
}

/// What [`evaluate`] found at `q` besides `g` and `H`.
#[derive(Debug, Clone, Copy)]
struct Evaluated {
    /// `|g(q)|`.
    residual: f64,
    /// `sum_i w_i theta_i cot(theta_i)`, a lower bound for the smallest
    /// eigenvalue of `H` on the tangent plane: `H = sum_cot P + sum_i w_i
    /// (1 - theta_i cot theta_i) u_i u_i^T` and `theta cot theta <= 1`.
    /// Zero when the Hessian was not asked for.
    curvature_floor: f64,
    /// The largest angle from `q` to a point of non-zero weight, with its
    /// sine and cosine.
    widest: Angle,
}

impl Evaluated {
    /// An upper estimate of `|g|` at the end of a Newton step of length
    /// `step` from this point, from the quadratic convergence of Newton's
    /// method: `|g(exp_q(delta))| <= (M / 2) |delta|^2`, with `M` a bound on
    /// the third derivative of `f` near `q`. Dividing by
    /// [`Evaluated::curvature_floor`] then bounds the distance left to the
    /// average. `None` where no such bound is at hand (no Hessian, a point
    /// near the antipode of `q`, an almost singular `H`).
    ///
    /// The third derivative of `theta^2 / 2` at distance `theta` has two
    /// parts: the change of the across-curvature along the geodesic,
    /// `beta = theta / sin^2 theta - cot theta` (about `2 theta / 3`), and the
    /// turning of the along/across frame as `q` moves across, at most
    /// `2 (1 - theta cot theta) / sin theta` (also about `2 theta / 3`); both
    /// grow with `theta`, so `mu(theta_max)` bounds every point's. `M = 3 mu
    /// + 1` leaves a factor of 3 and a unit for the exp map and the tangent
    /// projection, which enter at the same order times `|g|`.
    #[inline(always)]
    fn after_newton_step(&self, step: f64) -> Option<f64> {
        let Angle { theta: t, s, c } = self.widest;
        if !(self.curvature_floor > 0.05) || !(t < 3.0) {
            return None;
        }
        let mu = if t < 0.1 {
            // 4 theta / 3 + O(theta^3), below 1.4 theta on [0, 0.1].
            1.4 * t
        } else {
            let tcot = t * c / s;
            (t / (s * s) - c / s) + 2.0 * (1.0 - tcot) / s
        };
        Some(0.5 * (3.0 * mu + 1.0) * step * step)
    }
}

/// Solves `(H + q q^T) step = g` by Cholesky in place (`h` is overwritten;
/// only its lower triangle is read).
/// Returns `false`, leaving `step` unspecified, when the matrix is not
/// positive definite; the caller then takes an A1 step.
#[inline(always)]
fn newton_step<D: Dim>(d: D, h: &mut D::Matrix, q: &[f64], g: &[f64], step: &mut [f64]) -> bool {
    let n = d.n();
    let a = D::flat(h);
    // Lower-triangular factor L with L L^T = a, stored in the lower half
    // with 1 / L_jj on the diagonal (see `linalg::cholesky`). The GPU's f32
    // kernels refuse pivots up to 1e-6 (`MIN_PIVOT` in shaders/sphere.wgsl):
    // there the entries of H carry rounding of a few 1e-7, here of 1e-16.
    if !cholesky(a, n, 1e-12) {
        return false;
    }
    let step = &mut step[..n];
    step.copy_from_slice(&g[..n]);
    cholesky_solve(a, n, step);
    // The exact step is tangent; remove the rounding in the normal direction.
    project_tangent(step, &q[..n]);
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};

    /// `m` unit points within `spread` radians of a random centre of
    /// `S^(n-1)`, and positive weights summing to 1.
    fn cluster(seed: u64, n: usize, m: usize, spread: f64) -> (Vec<f64>, Vec<f64>) {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let mut c: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
        let l = norm(&c);
        c.iter_mut().for_each(|x| *x /= l);
        let mut pts = Vec::new();
        for _ in 0..m {
            let mut v: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
            let off = dot(&v, &c);
            v.iter_mut().zip(&c).for_each(|(x, ck)| *x -= off * ck);
            let a = spread * rng.random_range(0.0..1.0) / norm(&v);
            let mut p: Vec<f64> = c.iter().zip(&v).map(|(ck, vk)| ck + a * vk).collect();
            let l = norm(&p);
            p.iter_mut().for_each(|x| *x /= l);
            pts.extend(p);
        }
        let mut w: Vec<f64> = (0..m).map(|_| rng.random_range(0.05..1.0)).collect();
        let total: f64 = w.iter().sum();
        w.iter_mut().for_each(|x| *x /= total);
        (pts, w)
    }

    /// What a solve keeping its factor leaves in the carry, checked against
    /// a closed form: the angles against libm's `atan2` from the carried
    /// point `q`, and `factor_apply` against `H v = sum_i w_i [(u_i . v) u_i
    /// + theta_i cot(theta_i) (v - (u_i . v) u_i)]` (`u_i` the unit direction
    /// from `q` to `p_i`) for a random tangent `v`. Returns the largest
    /// angle error and the largest error of `H v` relative to `|v|`.
    fn kept_linearisation<D: Dim>(d: D, seed: u64, m: usize, spread: f64) -> (f64, f64) {
        let n = d.n();
        let (pts, w) = cluster(seed, n, m, spread);
        let mut start = d.vector();
        for (i, &wi) in w.iter().enumerate() {
            for k in 0..n {
                start.as_mut()[k] += wi * pts[i * n + k];
            }
        }
        let l = norm(start.as_ref());
        start.as_mut().iter_mut().for_each(|x| *x /= l);
        let mut carry = AngleCarry::keeping_factor();
        let out = solve_with::<D, true>(
            d,
            &pts,
            &w,
            start,
            Algorithm::A2,
            crate::DEFAULT_TOLERANCE,
            100,
            Some(&mut carry),
        );
        assert!(out.converged);
        let (q, angles, factor) = carry.linearisation().expect("the solve kept its factor");
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed ^ 0x5eed);
        let mut v: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
        let off = dot(&v, q);
        v.iter_mut().zip(q).for_each(|(x, qk)| *x -= off * qk);
        let mut want = vec![0.0; n];
        let mut worst_angle = 0.0f64;
        for (i, &wi) in w.iter().enumerate() {
            let p = &pts[i * n..(i + 1) * n];
            let c = dot(p, q);
            let r: Vec<f64> = p.iter().zip(q).map(|(pk, qk)| pk - c * qk).collect();
            let s = norm(&r);
            let theta = s.atan2(c);
            worst_angle = worst_angle.max((angles[i].theta - theta).abs());
            let u: Vec<f64> = r.iter().map(|x| x / s).collect();
            let uv = dot(&u, &v);
            let tcot = theta * c / s;
            for k in 0..n {
                want[k] += wi * (uv * u[k] + tcot * (v[k] - uv * u[k]));
            }
        }
        // The closed form's `u_i` carry the rounding of `r_i` (`eps / s_i`
        // in direction, off the tangent plane too); compare tangent parts.
        let off = dot(&want, q);
        want.iter_mut().zip(q).for_each(|(x, qk)| *x -= off * qk);
        let mut got = vec![0.0; n];
        assert!(factor_apply(d, factor, q, &v, &mut got));
        let err = got
            .iter()
            .zip(&want)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        (worst_angle, err / norm(&v))
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]
        #[test]
        fn kept_factor_and_angles_are_those_at_the_kept_point(
            seed in any::<u64>(),
            n in 2usize..=5,
            m in 2usize..=12,
            log_spread in -8.0f64..0.2,
        ) {
            let spread = 10f64.powf(log_spread);
            let (angle, hv) = dispatch_dim!(n, |d| kept_linearisation(d, seed, m, spread));
            // Angles: a few ulps of pi (atan2, then incremental updates);
            // H v: the rounding of H's entries and of the factorisation,
            // far below the O(step) a factor kept at another point would
            // leave (steps reach 1e-8 rad at the last iteration).
            prop_assert!(angle <= 8.0 * f64::EPSILON * std::f64::consts::PI, "angle {angle:e}");
            prop_assert!(hv <= 64.0 * f64::EPSILON, "H v {hv:e}");
        }
    }

    /// Regression (found by the property above): two points 5.6e-7 rad
    /// apart on `S^1`, where the closed form's unprojected `H v` was off
    /// the tangent plane by 9.5e-14.
    #[test]
    fn kept_factor_on_a_tight_pair_on_the_circle() {
        let (angle, hv) = kept_linearisation(
            Const::<2>,
            2982171918845429348,
            2,
            10f64.powf(-6.251424654379453),
        );
        assert!(
            angle <= 8.0 * f64::EPSILON * std::f64::consts::PI,
            "angle {angle:e}"
        );
        assert!(hv <= 64.0 * f64::EPSILON, "H v {hv:e}");
    }

    #[test]
    fn angle_change_matches_atan2_over_the_incremental_range() {
        // Old angles across [0, pi], steps up to INCREMENTAL_STEP either way:
        // the incremental angle agrees with atan2 of the new (s, c) to a
        // few ulps of the angle.
        let mut worst = 0.0f64;
        for i in 0..=200 {
            let t0 = std::f64::consts::PI * i as f64 / 200.0;
            for j in -40..=40 {
                // Steps up to INCREMENTAL_STEP, and (j odd) steps below 1e-3,
                // where the short series is used.
                let delta = if j % 2 == 0 {
                    INCREMENTAL_STEP * j as f64 / 40.0
                } else {
                    1e-3 * j as f64 / 41.0
                };
                let t1 = (t0 + delta).clamp(0.0, std::f64::consts::PI);
                let old = Angle {
                    theta: t0,
                    s: t0.sin(),
                    c: t0.cos(),
                };
                let (s, c) = (t1.sin(), t1.cos());
                let got = old.theta + angle_change(&old, s, c);
                let want = s.atan2(c);
                worst = worst.max((got - want).abs());
            }
        }
        assert!(
            worst <= 4.0 * f64::EPSILON * std::f64::consts::PI,
            "worst {worst:e}"
        );
    }

    #[test]
    fn third_order_start_error_is_fifth_order_in_the_spread() {
        // Points at angles h * r_i around the north pole of S^2: halving h
        // divides the start's error by about 2^5 = 32 (the plain mean's by
        // 2^3 = 8). The average itself is validated against a 192-bit
        // reference in tests/average.rs.
        let dirs = [(0.3, 1.0), (2.1, 0.6), (4.0, 0.9), (5.2, 0.4)];
        let w = [0.1, 0.4, 0.2, 0.3];
        let err = |h: f64| {
            let pts: Vec<f64> = dirs
                .iter()
                .flat_map(|&(az, r): &(f64, f64)| {
                    let a = h * r;
                    [a.sin() * az.cos(), a.sin() * az.sin(), a.cos()]
                })
                .collect();
            let pv: Vec<&[f64]> = pts.chunks(3).collect();
            let avg = weighted_average(&pv, &w, &Iteration::default()).unwrap();
            let mut m = [0.0; 3];
            for (p, wi) in pts.chunks(3).zip(w) {
                (0..3).for_each(|k| m[k] += wi * p[k]);
            }
            let l = norm(&m);
            m.iter_mut().for_each(|x| *x /= l);
            let start = third_order_start(Const::<3>, &pts, &w, &m);
            (
                crate::sphere::angle_between(&start, &avg.point),
                crate::sphere::angle_between(&m, &avg.point),
            )
        };
        let (s1, m1) = err(0.2);
        let (s2, m2) = err(0.1);
        let (s3, m3) = err(0.05);
        for (a, b) in [(s1, s2), (s2, s3)] {
            assert!((24.0..40.0).contains(&(a / b)), "start: ratio {}", a / b);
        }
        for (a, b) in [(m1, m2), (m2, m3)] {
            assert!((6.0..10.0).contains(&(a / b)), "mean: ratio {}", a / b);
        }
    }
}
