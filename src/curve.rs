//! B-spline curves on the sphere: `s(t)` is the spherical weighted average of
//! the control points `p_j`, weighted by the B-spline basis functions
//! `N_j(t)` (Buss & Fillmore, section 5).
//!
//! At any `t` only the `k + 1` control points of the knot span holding `t`
//! have non-zero weight, so a sample costs one average of `k + 1` points.
//! The curve is as smooth as its basis (`C^(k-1)` across simple knots), stays
//! in the spherical convex hull of the control points, is invariant under
//! rotations, and reduces to the Euclidean B-spline in the flat limit. With
//! clamped knots it starts at `p_0` and ends at `p_n`; with the Bezier knot
//! vector ([`SphereBSpline::bezier`]) its weights are the Bernstein
//! polynomials.

use crate::average::{solve, solve_with, AngleCarry, Average, Solved};
use crate::bspline::{basis_funs, clamp_to_domain, even_param, find_span, KnotVector};
use crate::dim::{dispatch_dim, Dim};
use crate::error::{Error, Result};
use crate::hemisphere::{find_hemisphere, Hemisphere};
use crate::iteration::{Algorithm, Iteration};
use crate::location::Location;
use crate::sphere::{dot, project_tangent};

/// A B-spline curve on `S^d`: control points (unit vectors, `d + 1`
/// coordinates each) and a knot vector.
///
/// Construction checks every non-empty knot span: the `k + 1` control
/// points that blend there must lie in an open hemisphere, so that the curve
/// is defined on its whole domain.
///
/// ```
/// use sphspline::SphereBSpline;
/// let h = 0.5f64.sqrt();
/// let pts = [[1.0, 0.0, 0.0], [h, h, 0.0], [0.0, h, h], [0.0, 0.0, 1.0]];
/// let c = SphereBSpline::new(&pts, 3, None)?; // clamped uniform knots on [0, 1]
/// let near = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-15);
/// // Clamped knots: the curve starts at p_0 and ends at p_n.
/// assert!(near(&c.eval(0.0)?, &pts[0]) && near(&c.eval(1.0)?, &pts[3]));
/// // Averages commute with rotations: rotating the control points
/// // (x -> y -> z -> x) rotates the curve.
/// let turned: Vec<[f64; 3]> = pts.iter().map(|p| [p[2], p[0], p[1]]).collect();
/// let (p, q) = (c.eval(0.37)?, SphereBSpline::new(&turned, 3, None)?.eval(0.37)?);
/// assert!(near(&q, &[p[2], p[0], p[1]]));
/// # Ok::<(), sphspline::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct SphereBSpline {
    dim: usize,
    points: Vec<f64>,
    knots: KnotVector,
    closed: bool,
    /// Whether parameters outside the domain continue the end spans'
    /// polynomials ([`SphereBSpline::with_extrapolation`]).
    extrapolate: bool,
}

impl SphereBSpline {
    /// A curve of degree `degree` through the control points (normalised on
    /// input), with `knots` or, if `None`, clamped uniform knots on `[0, 1]`.
    pub fn new<P: AsRef<[f64]>>(
        control_points: &[P],
        degree: usize,
        knots: Option<Vec<f64>>,
    ) -> Result<Self> {
        let kv = match knots {
            Some(k) => KnotVector::new(k, degree, control_points.len())?,
            None => KnotVector::clamped_uniform(control_points.len(), degree)?,
        };
        Self::with_knots(control_points, kv)
    }

    /// A closed curve (a periodic B-spline) of degree `degree` through the
    /// `n` control points (normalised on input), in a loop: `knots` are the
    /// `n + 1` knots of one period (non-decreasing, [`KnotVector::periodic`])
    /// or, if `None`, uniform on `[0, 1]`. The curve is `C^(k-1)` everywhere
    /// across simple knots, the seam `t = tau_0 = tau_n` included, and
    /// `s(tau_0) = s(tau_n)`.
    ///
    /// It is stored as an ordinary B-spline with the first `k` control
    /// points repeated at the end and the periodic knots, so the batch
    /// layout and both engines take it unchanged. [`SphereBSpline::len`]
    /// counts the stored `n + k`; [`SphereBSpline::is_closed`] tells.
    pub fn closed<P: AsRef<[f64]>>(
        control_points: &[P],
        degree: usize,
        knots: Option<Vec<f64>>,
    ) -> Result<Self> {
        let n = control_points.len();
        let kv = match knots {
            Some(k) if k.len() != n + 1 => {
                return Err(Error::InvalidKnots(format!(
                    "{} knots given; a closed curve with {n} control points needs the {} knots of one period",
                    k.len(),
                    n + 1
                )))
            }
            Some(k) => KnotVector::periodic(&k, degree)?,
            None => KnotVector::periodic_uniform(n, degree)?,
        };
        let (dim, mut points) = prepare_points(control_points)?;
        points.extend_from_within(..degree * dim);
        Ok(Self::from_parts(dim, points, kv)?.into_closed())
    }

    /// Whether the curve is closed (built by [`SphereBSpline::closed`]):
    /// its last `k` stored control points repeat its first `k`.
    pub fn is_closed(&self) -> bool {
        self.closed
    }

    /// A curve with a validated knot vector (which fixes the degree and the
    /// number of control points).
    pub fn with_knots<P: AsRef<[f64]>>(control_points: &[P], knots: KnotVector) -> Result<Self> {
        let (dim, points) = prepare_points(control_points)?;
        if points.len() / dim != knots.control_points() {
            return Err(Error::InvalidKnots(format!(
                "the knot vector is for {} control points, {} given",
                knots.control_points(),
                points.len() / dim
            )));
        }
        let curve = SphereBSpline {
            dim,
            points,
            knots,
            closed: false,
            extrapolate: false,
        };
        curve.check_spans()?;
        Ok(curve)
    }

    /// The Bezier curve of degree `n` on `n + 1` control points: the special
    /// case of clamped knots with no interior knot, whose basis functions
    /// are the Bernstein polynomials `C(n, j) t^j (1 - t)^(n - j)` on `[0, 1]`.
    pub fn bezier<P: AsRef<[f64]>>(control_points: &[P]) -> Result<Self> {
        Self::with_knots(control_points, KnotVector::bezier(control_points.len())?)
    }

    /// A curve on control points that are unit vectors already, kept bit for
    /// bit (no normalisation), with a validated knot vector: for rebuilding a
    /// curve exactly from its parts (a pickled or saved curve), since
    /// normalising a unit vector again may move its last bits.
    ///
    /// ```
    /// use sphspline::{KnotVector, SphereBSpline};
    /// let h = 0.5f64.sqrt();
    /// let c = SphereBSpline::new(&[[1.0, 0.0, 0.0], [h, h, 0.0], [0.0, 1.0, 0.0]], 2, None).unwrap();
    /// let pts: Vec<&[f64]> = c.control_points().collect();
    /// let again = SphereBSpline::from_unit_points(&pts, c.knots().clone()).unwrap();
    /// assert_eq!(again, c);
    /// ```
    ///
    /// # Errors
    /// As [`SphereBSpline::with_knots`], and [`Error::InvalidParameter`] for
    /// a control point whose squared norm is more than `16 eps` from 1.
    pub fn from_unit_points<P: AsRef<[f64]>>(
        control_points: &[P],
        knots: KnotVector,
    ) -> Result<Self> {
        let mut curve = Self::with_knots(control_points, knots)?;
        for (i, p) in control_points.iter().enumerate() {
            let p = p.as_ref();
            let s: f64 = p.iter().map(|x| x * x).sum();
            if (s - 1.0).abs() > 16.0 * f64::EPSILON {
                return Err(Error::InvalidParameter(format!(
                    "control point {i}: squared norm {s} is not 1 (a unit vector was expected)"
                )));
            }
        }
        curve.points = control_points
            .iter()
            .flat_map(|p| p.as_ref().iter().copied())
            .collect();
        // The spans again: the points moved by rounding.
        curve.check_spans()?;
        Ok(curve)
    }

    /// A curve from checked unit control points (flat) and knots for them;
    /// the spans are still checked for open hemispheres, as in
    /// [`SphereBSpline::with_knots`].
    pub(crate) fn from_parts(dim: usize, points: Vec<f64>, knots: KnotVector) -> Result<Self> {
        let curve = SphereBSpline {
            dim,
            points,
            knots,
            closed: false,
            extrapolate: false,
        };
        curve.check_spans()?;
        Ok(curve)
    }

    /// The same curve marked closed (its stored points already wrap).
    pub(crate) fn into_closed(mut self) -> Self {
        self.closed = true;
        self
    }

    fn check_spans(&self) -> Result<()> {
        let k = self.degree();
        let n = self.dim;
        let mut mean = vec![0.0; n];
        for s in self.knots.spans() {
            let pts = &self.points[(s - k) * n..(s + 1) * n];
            mean.iter_mut().for_each(|m| *m = 0.0);
            for p in pts.chunks_exact(n) {
                mean.iter_mut().zip(p).for_each(|(m, x)| *m += x);
            }
            // `find_hemisphere`'s own quick test with the mean as the hint
            // (conclusive when it passes), without its allocations: nearly
            // every span passes it.
            let len = dot(&mean, &mean).sqrt();
            if len > 0.0
                && pts
                    .chunks_exact(n)
                    .all(|p| dot(p, &mean) / len > crate::hemisphere::MIN_MARGIN)
            {
                continue;
            }
            if let Hemisphere::None { margin } = find_hemisphere(pts, n, |_| true, Some(&mean)) {
                let u = self.knots.knots();
                return Err(Error::IllPosed { margin }.at(Location::Span {
                    index: s,
                    lo: u[s],
                    hi: u[s + 1],
                    first_control_point: s - k,
                }));
            }
        }
        Ok(())
    }

    /// Ambient dimension `d + 1`.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Degree `k`.
    pub fn degree(&self) -> usize {
        self.knots.degree()
    }

    /// The knot vector.
    pub fn knots(&self) -> &KnotVector {
        &self.knots
    }

    /// Number of control points `n + 1`.
    pub fn len(&self) -> usize {
        self.points.len() / self.dim
    }

    /// Always `false`: a curve has at least one control point.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Control point `j` (a unit vector).
    pub fn control_point(&self, j: usize) -> &[f64] {
        &self.points[j * self.dim..(j + 1) * self.dim]
    }

    /// All control points, in order.
    pub fn control_points(&self) -> impl ExactSizeIterator<Item = &[f64]> {
        self.points.chunks_exact(self.dim)
    }

    /// The parameter domain `[u_k, u_(n+1)]`.
    pub fn domain(&self) -> (f64, f64) {
        self.knots.domain()
    }

    /// The same curve, continued outside its domain when `on` (as scipy's
    /// `BSpline(..., extrapolate=True)`); off, as built, a parameter
    /// outside the domain (further than its rounding slack, see
    /// [`KnotVector::span`]) is [`Error::OutOfDomain`].
    ///
    /// Extrapolated, `s(t)` for `t` below (above) the domain is the average
    /// of the first (last) non-empty span's `k + 1` control points with
    /// that span's basis polynomials continued to `t`
    /// ([`KnotVector::span_extended`]): the weights still sum to 1, but
    /// some are negative (for a cubic with clamped knots, one below the
    /// domain at `N_(k+1)` for `t` just outside, more further out), so the
    /// "average" is no longer a minimum over the sphere. It is the critical
    /// point `q` of `f(q) = sum_i w_i(t) theta_i(q)^2 / 2` followed from the
    /// end of the domain: Newton's method (the call's [`Iteration`]) along
    /// parameters from the end to `t`, a quarter of the end span's width
    /// apart (at most [`MAX_EXTRAPOLATION_STEPS`] of them), each step
    /// started from the last. Each point of the path must converge, with
    /// the residual `|sum_i w_i l_q(p_i)|` recomputed at most `16` times the
    /// tolerance (the tolerance times `sum_i |w_i|`, the size of the
    /// weights, which is 1 in the domain and sets the residual's rounding)
    /// and the Hessian of `f` at `q` positive definite (a strict
    /// local minimum of `f`, so `q` is unique near the path and varies
    /// smoothly with `t`); the curve is then `C^(k-1)` (with the end span's
    /// polynomials, `C^infinity`) across the end, and its velocity and
    /// acceleration ([`SphereBSpline::derivatives`]) are those of the same
    /// implicit function. Where the path fails (the critical point meets
    /// another and vanishes, the Hessian turns singular: far enough out,
    /// the negative weights win), or `t` is more than
    /// [`MAX_EXTRAPOLATION_STEPS`] quarter widths out, the sample is
    /// [`Error::NoExtrapolation`], never a NaN.
    ///
    /// A closed curve's period has no end to continue: its parameters
    /// outside the period stay [`Error::OutOfDomain`]. The GPU batch never
    /// extrapolates: [`crate::Engine::evaluate_splines`] hands a curve with
    /// samples outside its domain to this per-curve path.
    ///
    /// ```
    /// use sphspline::SphereBSpline;
    /// let h = 0.5f64.sqrt();
    /// let c = SphereBSpline::new(&[[1.0, 0.0, 0.0], [h, h, 0.0], [0.0, 1.0, 0.0]], 2, None).unwrap();
    /// assert!(c.eval(1.1).is_err());
    /// let c = c.with_extrapolation(true);
    /// // This curve is the great-circle arc at constant speed, continued.
    /// let p = c.eval(1.1).unwrap();
    /// let a = 1.1 * std::f64::consts::FRAC_PI_2;
    /// assert!((p[0] - a.cos()).abs() < 1e-14 && (p[1] - a.sin()).abs() < 1e-14);
    /// ```
    pub fn with_extrapolation(mut self, on: bool) -> Self {
        self.set_extrapolation(on);
        self
    }

    /// [`SphereBSpline::with_extrapolation`] in place.
    pub fn set_extrapolation(&mut self, on: bool) {
        self.extrapolate = on;
    }

    /// Whether the curve is continued outside its domain
    /// ([`SphereBSpline::with_extrapolation`]).
    pub fn extrapolates(&self) -> bool {
        self.extrapolate
    }

    /// The knot span whose basis gives the weights at `t`: in the domain
    /// (or its rounding slack) the span holding `t`; outside, the end span
    /// when the curve extrapolates, else [`Error::OutOfDomain`].
    fn span_at(&self, t: f64) -> Result<usize> {
        if self.extrapolate && !self.closed {
            self.knots.span_extended(t)
        } else {
            self.knots.span(t)
        }
    }

    /// Whether `t` is a sample to extrapolate: outside the domain's
    /// rounding slack of a curve that extrapolates.
    fn extrapolated_at(&self, t: f64) -> bool {
        let (lo, hi) = self.domain();
        self.extrapolate && !self.closed && clamp_to_domain(t, lo, hi).is_err()
    }

    /// `s(t)` at `t` outside the domain (finite), by the continuation of
    /// [`SphereBSpline::with_extrapolation`]: the end's average, then
    /// Newton along the end span's continued weights to `t`.
    fn extrapolated<D: Dim>(
        &self,
        d: D,
        kernel: &SampleKernel<D>,
        t: f64,
        params: &Iteration,
    ) -> Result<Average> {
        let (lo, hi) = self.domain();
        let end = if t < lo { lo } else { hi };
        let no = |near: f64| Error::NoExtrapolation { t, end, near };
        let span = self.knots.span_extended(t)?;
        let k = self.degree();
        let n = self.dim;
        let u = self.knots.knots();
        let width = u[span + 1] - u[span];
        let steps = ((t - end).abs() / (0.25 * width)).ceil().max(1.0);
        if !(steps <= MAX_EXTRAPOLATION_STEPS as f64) {
            return Err(no(end + (t - end) * MAX_EXTRAPOLATION_STEPS as f64 / steps));
        }
        let steps = steps as usize;
        let start = kernel
            .eval(
                &mut SampleScratch::default(),
                u,
                k,
                self.len(),
                |j| self.control_point(j),
                end,
                None,
                false,
            )?
            .into_average()?;
        let pts = &self.points[(span - k) * n..(span + 1) * n];
        let mut q = d.vector();
        q.as_mut().copy_from_slice(&start.point);
        let mut w = vec![0.0; k + 1];
        let mut g = vec![0.0; n];
        let mut l = vec![0.0; n];
        let mut out = vec![0.0; n];
        let mut iterations = start.iterations;
        let mut residual = start.residual;
        for j in 1..=steps {
            let tj = if j == steps {
                t
            } else {
                end + (t - end) * (j as f64 / steps as f64)
            };
            self.knots.basis(span, tj, &mut w);
            let total: f64 = w.iter().sum();
            w.iter_mut().for_each(|x| *x /= total);
            // The residual's rounding grows with the weights' size
            // `sum |w_i|` (1 in the domain), and so does its tolerance.
            let tolerance = params.tolerance * w.iter().map(|x| x.abs()).sum::<f64>();
            let solved = solve(
                d,
                pts,
                &w,
                q,
                params.algorithm,
                tolerance,
                params.max_iterations,
                None,
            );
            iterations += solved.iterations;
            q = solved.point;
            // The solver's bounds assume non-negative weights: check the
            // answer on its own terms, the residual and the Hessian.
            g.iter_mut().for_each(|x| *x = 0.0);
            for (p, wi) in pts.chunks_exact(n).zip(&w) {
                crate::sphere::log_map(q.as_ref(), p, &mut l);
                g.iter_mut().zip(&l).for_each(|(gk, lk)| *gk += wi * lk);
            }
            residual = dot(&g, &g).sqrt();
            let minimum = dispatch_dim!(n, |e| crate::average::hessian_solve(
                e,
                pts,
                &w,
                q.as_ref(),
                &g,
                &mut out
            ));
            if !(solved.converged && residual <= 16.0 * tolerance && minimum) {
                return Err(no(tj));
            }
        }
        Ok(Average {
            point: smallvec::SmallVec::from_slice(q.as_ref()),
            iterations,
            residual,
        })
    }

    /// `s(t)`, with default parameters (A2 to full `f64` accuracy).
    pub fn eval(&self, t: f64) -> Result<Vec<f64>> {
        Ok(self
            .eval_with(t, None, &Iteration::default())?
            .point
            .into_vec())
    }

    /// `s(t)` with explicit parameters and an optional warm start (for
    /// example the previous sample of a sweep), reporting iterations and
    /// residual.
    pub fn eval_with(&self, t: f64, warm: Option<&[f64]>, params: &Iteration) -> Result<Average> {
        params.check()?;
        self.span_at(t)?;
        if let Some(w) = warm {
            if w.len() != self.dim || w.iter().any(|x| !x.is_finite()) || dot(w, w) == 0.0 {
                return Err(Error::InvalidParameter(format!(
                    "warm start must be a finite non-zero vector of {} coordinates",
                    self.dim
                )));
            }
        }
        match self.eval_sweep(&[t], Some(warm), params) {
            (mut out, None) => Ok(out.remove(0)),
            (_, Some((_, e))) => Err(e.at(Location::Param { t })),
        }
    }

    /// `s(t)` at every `t` of `ts`, each average warm-started from the
    /// previous sample (so sweeps in increasing `t` take few iterations).
    pub fn eval_many(&self, ts: &[f64], params: &Iteration) -> Result<Vec<Vec<f64>>> {
        params.check()?;
        for &t in ts {
            self.span_at(t)?;
        }
        match self.eval_sweep(ts, None, params) {
            (out, None) => Ok(out.into_iter().map(|a| a.point.into_vec()).collect()),
            (_, Some((i, e))) => Err(e.at(Location::Sample {
                index: i,
                t: Some(ts[i]),
            })),
        }
    }

    /// `s(t)` at every `t` of `ts` as [`SphereBSpline::eval_many`] computes
    /// them, up to the first sample that fails: the points before it, and
    /// its error located at the sample ([`Location::Sample`]). A parameter
    /// outside the domain fails at its index, after the samples before it.
    /// For a caller that reports each curve's samples up to its first
    /// failure (the per-curve path of [`crate::Engine::evaluate_splines`]).
    pub(crate) fn eval_prefix(
        &self,
        ts: &[f64],
        params: &Iteration,
    ) -> (Vec<Vec<f64>>, Option<Error>) {
        if let Err(e) = params.check() {
            return (Vec::new(), Some(e));
        }
        let at = |i: usize, e: Error| {
            e.at(Location::Sample {
                index: i,
                t: Some(ts[i]),
            })
        };
        let (valid, bad) = match ts.iter().position(|&t| self.span_at(t).is_err()) {
            Some(b) => (b, self.span_at(ts[b]).err().map(|e| at(b, e))),
            None => (ts.len(), None),
        };
        let (out, failed) = self.eval_sweep(&ts[..valid], None, params);
        let points = out.into_iter().map(|a| a.point.into_vec()).collect();
        (points, failed.map(|(i, e)| at(i, e)).or(bad))
    }

    /// The averages at every `t` of `ts` (checked to lie in the domain), the
    /// first from `first_warm` or the mean, each later one warm-started from
    /// its predecessor, up to the first that fails: those before it, and its
    /// error with the index of its sample.
    fn eval_sweep(
        &self,
        ts: &[f64],
        first_warm: Option<Option<&[f64]>>,
        params: &Iteration,
    ) -> (Vec<Average>, Option<(usize, Error)>) {
        let mut scratch = SampleScratch::default();
        dispatch_dim!(self.dim, |d| {
            let kernel = SampleKernel::new(d, params);
            let mut out: Vec<Average> = Vec::with_capacity(ts.len());
            let mut predicted = vec![0.0; self.dim];
            for (i, &t) in ts.iter().enumerate() {
                let warm = match (i, first_warm) {
                    (0, Some(w)) => w,
                    _ if i >= 4 && evenly_spaced(&ts[i - 4..=i]) => {
                        // Cubic extrapolation, as in the CPU engine (see
                        // `cpu::History`): close enough that one Newton
                        // step is accepted on the quadratic bound.
                        let [a, b, c, e] = [
                            &out[i - 1].point,
                            &out[i - 2].point,
                            &out[i - 3].point,
                            &out[i - 4].point,
                        ];
                        for k in 0..self.dim {
                            predicted[k] = 4.0 * (a[k] + c[k]) - 6.0 * b[k] - e[k];
                        }
                        Some(predicted.as_slice())
                    }
                    _ => out.last().map(|a| a.point.as_slice()),
                };
                if self.extrapolated_at(t) {
                    match self.extrapolated(d, &kernel, t, params) {
                        Ok(s) => out.push(s),
                        Err(e) => return (out, Some((i, e))),
                    }
                    continue;
                }
                let s = kernel
                    .eval(
                        &mut scratch,
                        self.knots.knots(),
                        self.degree(),
                        self.len(),
                        |j| self.control_point(j),
                        t,
                        warm,
                        false,
                    )
                    .and_then(|s| s.into_average());
                match s {
                    Ok(s) => out.push(s),
                    Err(e) => return (out, Some((i, e))),
                }
            }
            (out, None)
        })
    }

    /// The velocity `s'(t)`: a tangent vector at `s(t)`, in radians per unit
    /// of `t`, from the implicit function theorem,
    /// `s'(t) = H^(-1) sum_j N_j'(t) l_s(p_j)` with `H` the Hessian of the
    /// averaged squared distance at `s(t)` (Buss & Fillmore, section 3).
    ///
    /// At a knot of multiplicity `k` (where the curve may have a corner) the
    /// one-sided velocity from the right is returned (from the left at the end
    /// of the domain).
    pub fn velocity(&self, t: f64) -> Result<Vec<f64>> {
        let q = self.eval(t)?;
        let span = self.span_at(t)?;
        let k = self.degree();
        let ders = self.knots.basis_derivatives(span, t, 1);
        let n = self.dim;
        let mut weights = vec![0.0; k + 1];
        self.knots.basis(span, t, &mut weights);
        let total: f64 = weights.iter().sum();
        weights.iter_mut().for_each(|w| *w /= total);
        let pts = &self.points[(span - k) * n..(span + 1) * n];
        let mut rhs = vec![0.0; n];
        let mut l = vec![0.0; n];
        for (p, dw) in pts.chunks_exact(n).zip(&ders[1]) {
            crate::sphere::log_map(&q, p, &mut l);
            rhs.iter_mut().zip(&l).for_each(|(r, lk)| *r += dw * lk);
        }
        let mut out = vec![0.0; n];
        let ok = dispatch_dim!(n, |d| crate::average::hessian_solve(
            d, pts, &weights, &q, &rhs, &mut out
        ));
        if !ok {
            return Err(Error::SingularHessian.at(Location::Velocity { t }));
        }
        Ok(out)
    }

    /// The acceleration `s''(t)` in `R^(d+1)`, radians per unit of `t`
    /// squared: the tangential part [`CurveDerivatives::tangential_acceleration`]
    /// plus the normal part `-|s'(t)|^2 s(t)` that keeps the curve on the
    /// sphere. See [`SphereBSpline::derivatives`] for the maths.
    pub fn acceleration(&self, t: f64) -> Result<Vec<f64>> {
        Ok(self.derivatives(t)?.acceleration)
    }

    /// `s(t)`, `s'(t)` and `s''(t)` at once (one average, one Hessian).
    ///
    /// The average `s(t)` is the zero of `F(q, t) = sum_j N_j(t) l_q(p_j)`.
    /// Along the curve `F(s(t), t) = 0` for every `t`; differentiating once
    /// gives the velocity, `H s' = P sum_j N_j' l_s(p_j)` (`H` the Hessian of
    /// the averaged squared distance, `P` the projection onto the tangent
    /// plane at `s`). Differentiating twice (the implicit function theorem
    /// again) gives the covariant acceleration `a = P s''`:
    ///
    /// ```text
    /// H a = P sum_j ( N_j'' g_j + 2 N_j' g_j' + N_j g_j''|_(a = 0) ),
    /// ```
    ///
    /// with `g_j = phi(c_j) (p_j - c_j s)`, `c_j = s . p_j`,
    /// `phi(c) = theta / sin(theta)` (`theta = acos c`), `g_j'` its
    /// derivative along `s'` and `g_j''|_(a = 0)` its second derivative with
    /// `s'' = -|s'|^2 s` (the rest of `g_j''`, linear in `a`, is `-H a` after
    /// projection). Then `s'' = a - |s'|^2 s`. Near `theta = 0` the
    /// derivatives of `phi` come from its series in `1 - c`.
    ///
    /// At a knot of multiplicity `k - 1` or more (where `s''` may jump) the
    /// one-sided values from the right are returned (from the left at the
    /// end of the domain), as for [`SphereBSpline::velocity`].
    pub fn derivatives(&self, t: f64) -> Result<CurveDerivatives> {
        let q = self.eval(t)?;
        let span = self.span_at(t)?;
        let k = self.degree();
        let ders = self.knots.basis_derivatives(span, t, 2);
        let n = self.dim;
        let total: f64 = ders[0].iter().sum();
        let weights: Vec<f64> = ders[0].iter().map(|w| w / total).collect();
        let pts = &self.points[(span - k) * n..(span + 1) * n];
        let solve = |rhs: &mut Vec<f64>, at: Location| -> Result<Vec<f64>> {
            project_tangent(rhs, &q);
            let mut out = vec![0.0; n];
            let ok = dispatch_dim!(n, |d| crate::average::hessian_solve(
                d, pts, &weights, &q, rhs, &mut out
            ));
            if !ok || out.iter().any(|x| !x.is_finite()) {
                return Err(Error::SingularHessian.at(at));
            }
            project_tangent(&mut out, &q);
            Ok(out)
        };
        // Per control point: c, phi, phi', phi'' and g = phi (p - c q).
        let terms: Vec<(f64, [f64; 3], Vec<f64>)> = pts
            .chunks_exact(n)
            .map(|p| {
                let c = dot(&q, p);
                let u: Vec<f64> = p.iter().zip(&q).map(|(pk, qk)| pk - c * qk).collect();
                let s = dot(&u, &u).sqrt();
                let phis = phi_derivatives(s.atan2(c), s, c);
                let g = u.iter().map(|x| phis[0] * x).collect();
                (c, phis, g)
            })
            .collect();
        let mut rhs = vec![0.0; n];
        for ((_, _, g), dw) in terms.iter().zip(&ders[1]) {
            rhs.iter_mut().zip(g).for_each(|(r, gk)| *r += dw * gk);
        }
        let v = solve(&mut rhs, Location::Velocity { t })?;
        let v2 = dot(&v, &v);
        let mut rhs = vec![0.0; n];
        for (j, (p, (c, [phi, dphi, ddphi], g))) in pts.chunks_exact(n).zip(&terms).enumerate() {
            let (w, dw, ddw) = (weights[j], ders[1][j], ders[2][j]);
            let dc = dot(&v, p);
            // c'' with s'' = -|v|^2 s.
            let ddc = -v2 * c;
            for i in 0..n {
                let u = p[i] - c * q[i];
                let dg = dphi * dc * u - phi * (dc * q[i] + c * v[i]);
                let ddg = ddphi * dc * dc * u + dphi * ddc * u
                    - 2.0 * dphi * dc * (dc * q[i] + c * v[i])
                    - phi * (ddc * q[i] + 2.0 * dc * v[i] - c * v2 * q[i]);
                rhs[i] += ddw * g[i] + 2.0 * dw * dg + w * ddg;
            }
        }
        let a = solve(&mut rhs, Location::Acceleration { t })?;
        let acceleration = a.iter().zip(&q).map(|(ak, qk)| ak - v2 * qk).collect();
        Ok(CurveDerivatives {
            point: q,
            velocity: v,
            acceleration,
            tangential_acceleration: a,
        })
    }

    /// `count` samples evenly spaced over the domain, both ends included:
    /// `(t_j, s(t_j))`.
    pub fn sample(&self, count: usize, params: &Iteration) -> Result<Vec<(f64, Vec<f64>)>> {
        let ts = self.even_params(count);
        let pts = self.eval_many(&ts, params)?;
        Ok(ts.into_iter().zip(pts).collect())
    }

    /// `count` parameters evenly spaced over the domain, both ends included
    /// (the same rule as the batch engine, `bspline::even_param`).
    pub fn even_params(&self, count: usize) -> Vec<f64> {
        let count32 = u32::try_from(count).unwrap_or(u32::MAX);
        (0..count)
            .map(|j| even_param(self.domain(), j, count32))
            .collect()
    }
}

/// The most continuation steps (each a quarter of the end span's width)
/// an extrapolated sample may take ([`SphereBSpline::with_extrapolation`]):
/// 256 end-span widths out, far past where the negative weights of a
/// cubic's continued basis leave any average.
pub const MAX_EXTRAPOLATION_STEPS: usize = 1024;

/// A curve's point and derivatives at one parameter, from
/// [`SphereBSpline::derivatives`]. Units: radians per unit of `t` (and per
/// unit of `t` squared).
///
/// ```
/// use sphspline::SphereBSpline;
/// use std::f64::consts::FRAC_PI_2;
/// // Degree 1 between two points 90 degrees apart: a great circle at the
/// // constant speed pi/2, so s' = (pi/2) (-sin a, cos a, 0) at the angle a
/// // and s'' = -(pi/2)^2 s, with no tangential part.
/// let c = SphereBSpline::new(&[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], 1, None)?;
/// let d = c.derivatives(0.3)?;
/// let a = 0.3 * FRAC_PI_2;
/// let v = [-FRAC_PI_2 * a.sin(), FRAC_PI_2 * a.cos(), 0.0];
/// assert!(d.velocity.iter().zip(v).all(|(x, y)| (x - y).abs() < 1e-14));
/// let w2 = FRAC_PI_2 * FRAC_PI_2;
/// assert!(d.acceleration.iter().zip(&d.point).all(|(x, s)| (x + w2 * s).abs() < 1e-14));
/// assert!(d.tangential_acceleration.iter().all(|x| x.abs() < 1e-14));
/// # Ok::<(), sphspline::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct CurveDerivatives {
    /// `s(t)`, a unit vector.
    pub point: Vec<f64>,
    /// `s'(t)`, tangent at `s(t)`.
    pub velocity: Vec<f64>,
    /// `s''(t)` in `R^(d+1)`: `tangential_acceleration - |s'|^2 s`.
    pub acceleration: Vec<f64>,
    /// The tangential part `P s''(t)` (the covariant acceleration), tangent
    /// at `s(t)`; zero exactly when the curve runs along a great circle at
    /// constant speed.
    pub tangential_acceleration: Vec<f64>,
}

/// `phi(c) = theta / sin(theta)` and its first two derivatives in
/// `c = cos(theta)`, given `theta`, `s = sin(theta)` and `c`. The closed
/// forms `phi' = (theta c - s) / s^3` and `phi'' = (phi + 3 c phi') / s^2`
/// cancel near `theta = 0`; there (`x = 1 - c < 0.05`) the series
/// `phi = sum_m a_m x^m` is used, its truncation error below `1e-15`.
fn phi_derivatives(theta: f64, s: f64, c: f64) -> [f64; 3] {
    // a_m of acos(1 - x) / sqrt(x (2 - x)).
    const A: [f64; 13] = [
        1.0,
        1.0 / 3.0,
        2.0 / 15.0,
        2.0 / 35.0,
        8.0 / 315.0,
        8.0 / 693.0,
        16.0 / 3003.0,
        16.0 / 6435.0,
        128.0 / 109395.0,
        128.0 / 230945.0,
        256.0 / 969969.0,
        256.0 / 2028117.0,
        1024.0 / 16900975.0,
    ];
    let half = (0.5 * theta).sin();
    let x = 2.0 * half * half;
    if x < 0.05 {
        let (mut f, mut df, mut ddf) = (0.0, 0.0, 0.0);
        for m in (0..A.len()).rev() {
            f = f * x + A[m];
            if m >= 1 {
                df = df * x + m as f64 * A[m];
            }
            if m >= 2 {
                ddf = ddf * x + (m * (m - 1)) as f64 * A[m];
            }
        }
        // d/dc = -d/dx.
        return [f, -df, ddf];
    }
    let f = theta / s;
    let df = (theta * c - s) / (s * s * s);
    [f, df, (f + 3.0 * c * df) / (s * s)]
}

/// Whether consecutive parameters step by the same amount (to rounding), so
/// that their samples can be extrapolated from one another.
fn evenly_spaced(ts: &[f64]) -> bool {
    let h = ts[1] - ts[0];
    h != 0.0
        && ts
            .windows(2)
            .all(|w| ((w[1] - w[0]) - h).abs() <= 1e-9 * h.abs())
}

/// Checks a list of points (same dimension, at least 2 coordinates, finite,
/// non-zero) and returns them flat and normalised.
pub(crate) fn prepare_points<P: AsRef<[f64]>>(points: &[P]) -> Result<(usize, Vec<f64>)> {
    let first = points.first().ok_or(Error::Empty)?;
    let dim = first.as_ref().len();
    if dim < 2 {
        return Err(Error::DimensionTooSmall { found: dim });
    }
    let mut flat = Vec::with_capacity(points.len() * dim);
    for (i, p) in points.iter().enumerate() {
        crate::average::prepare_point(p.as_ref(), dim, i, &mut flat)?;
    }
    Ok((dim, flat))
}

/// [`prepare_points`] of one row-major array of `dim` coordinates a point.
pub(crate) fn prepare_flat_points(points: &[f64], dim: usize) -> Result<(usize, Vec<f64>)> {
    if dim < 2 {
        return Err(Error::DimensionTooSmall { found: dim });
    }
    if points.is_empty() {
        return Err(Error::Empty);
    }
    if !points.len().is_multiple_of(dim) {
        return Err(Error::InvalidParameter(format!(
            "points: {} numbers is not a whole number of points of {dim} coordinates",
            points.len()
        )));
    }
    let mut flat = Vec::with_capacity(points.len());
    for (i, p) in points.chunks_exact(dim).enumerate() {
        crate::average::prepare_point(p, dim, i, &mut flat)?;
    }
    Ok((dim, flat))
}

/// [`solve`], or [`solve_with`] for a tracked carry.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn solve_as<D: Dim>(
    tracked: bool,
    d: D,
    points: &[f64],
    weights: &[f64],
    q: D::Vector,
    algorithm: Algorithm,
    tolerance: f64,
    max_iterations: usize,
    carry: Option<&mut AngleCarry>,
) -> Solved<D::Vector> {
    if tracked {
        solve_with::<D, true>(
            d,
            points,
            weights,
            q,
            algorithm,
            tolerance,
            max_iterations,
            carry,
        )
    } else {
        solve(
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
}

/// Reusable buffers for [`SampleKernel::eval`], so that sweeps do not allocate.
#[derive(Debug, Default, Clone)]
pub(crate) struct SampleScratch {
    weights: Vec<f64>,
    points: Vec<f64>,
    /// The angles carried from the last solve. A caller that keeps one
    /// carry per sample and swaps it in (the interpolation solver) sets
    /// `tracked`, vouching that the carry was computed for the same
    /// blended points, moved by at most the distance recorded in it
    /// ([`AngleCarry::points_moved`]); otherwise the carry is kept only
    /// while the blended points stay the same.
    pub(crate) carry: AngleCarry,
    pub(crate) tracked: bool,
    /// The index of the first blended control point of the last sample
    /// (`span - degree`).
    pub(crate) first: usize,
}

/// One curve sample, the computation shared by [`SphereBSpline`], the
/// interpolation solver and the CPU batch engine.
#[derive(Debug, Clone, Copy)]
pub(crate) struct SampleKernel<D: Dim> {
    d: D,
    algorithm: Algorithm,
    tolerance: f64,
    max_iterations: usize,
}

impl<D: Dim> SampleKernel<D> {
    pub(crate) fn new(d: D, params: &Iteration) -> Self {
        SampleKernel {
            d,
            algorithm: params.algorithm,
            tolerance: params.tolerance,
            max_iterations: params.max_iterations,
        }
    }

    /// `s(t)` for a curve given by raw parts: `knots` (validated), `degree`,
    /// `count` control points reached through `point(j)` (unit, `D::n()`
    /// coordinates). `t` must be in the domain. With `check_hemisphere` the
    /// blended points are tested for an open hemisphere first (the quick
    /// mean test, then Wolfe's algorithm); without it the caller vouches
    /// for it (a warm start runs the test anyway, to find a hemisphere
    /// centre). The start is `warm` if given, else the normalised mean (or
    /// the hemisphere centre where the mean fails the quick test); an
    /// answer reached from `warm` that lies outside the open hemisphere
    /// around that start is another critical point, and the solve is
    /// redone from the start (iterations of both solves counted).
    ///
    /// Returns the kernel's result even when it did not converge (see
    /// [`Solved::converged`]), and [`Error::IllPosed`] when no average exists.
    #[allow(clippy::too_many_arguments)]
    #[inline]
    pub(crate) fn eval<'a>(
        &self,
        scratch: &mut SampleScratch,
        knots: &[f64],
        degree: usize,
        count: usize,
        point: impl Fn(usize) -> &'a [f64],
        t: f64,
        warm: Option<&[f64]>,
        check_hemisphere: bool,
    ) -> Result<Solved<D::Vector>> {
        let n = self.d.n();
        let span = find_span(knots, degree, count, t);
        scratch.weights.resize(degree + 1, 0.0);
        if degree == 3 {
            // Cubic (the common case): the same algorithm with its loops
            // unrolled at compile time.
            basis_funs(knots, 3, span, t, &mut scratch.weights[..4]);
        } else {
            basis_funs(knots, degree, span, t, &mut scratch.weights);
        }
        // The basis sums to 1 up to rounding; make it exact so that the
        // average sees weights of the documented kind.
        let total: f64 = scratch.weights.iter().sum();
        scratch
            .weights
            .iter_mut()
            .for_each(|w| *w = w.max(0.0) / total);
        // Gather the blended points, noting whether they are those of the
        // previous sample: the angles carried from it are valid only for the
        // same points (the same knot span of the same curve). One pass, no
        // second copy to compare against.
        let m = degree + 1;
        let mut same = scratch.points.len() == m * n;
        // Whether every blended point is the first (a constant stretch, a
        // hold): their average is that point, exactly.
        let mut alike = true;
        let first = &point(span - degree)[..n];
        scratch.points.resize(m * n, 0.0);
        for (j, dst) in (span - degree..=span).zip(scratch.points.chunks_exact_mut(n)) {
            let src = &point(j)[..n];
            for k in 0..n {
                same &= dst[k] == src[k];
                alike &= first[k] == src[k];
                dst[k] = src[k];
            }
        }
        if !same && !scratch.tracked {
            scratch.carry.invalidate();
        }
        scratch.first = span - degree;
        let mut q = self.d.vector();
        if alike {
            q.as_mut().copy_from_slice(first);
            return Ok(Solved {
                point: q,
                iterations: 0,
                residual: 0.0,
                converged: true,
            });
        }
        let pts = &scratch.points[..m * n];
        let ws = &scratch.weights[..m];
        let qm = q.as_mut();
        for (i, &w) in ws.iter().enumerate() {
            let p = &pts[i * n..][..n];
            for k in 0..n {
                qm[k] += w * p[k];
            }
        }
        // A warm start needs the centre of an open hemisphere holding the
        // blended points, to vet the answer it leads to (see below).
        if check_hemisphere || warm.is_some() {
            let quick = ws.iter().enumerate().all(|(i, &w)| {
                w == 0.0 || dot(&pts[i * n..][..n], qm) > crate::hemisphere::MIN_MARGIN
            });
            if !quick {
                match find_hemisphere(pts, n, |i| ws[i] > 0.0, None) {
                    Hemisphere::None { margin } => return Err(Error::IllPosed { margin }),
                    Hemisphere::Open { centre, .. } => qm.copy_from_slice(&centre),
                }
            }
        }
        let len = dot(qm, qm).sqrt();
        qm.iter_mut().for_each(|x| *x /= len);
        let mut spent = 0;
        if let Some(w) = warm {
            // f has other critical points (on S^1 a second local minimum the
            // long way round, on S^d saddles), and Newton's method or A1
            // started far away can converge to one of them. The average lies
            // in the spherical convex hull of the points, so in every open
            // hemisphere holding them, here the one centred on `q`; those
            // other critical points lie outside it (the tests check this on
            // random wide sets). Keep the warm-started answer only if it
            // lies there, else start again from `q`.
            let mut start = self.d.vector();
            start.as_mut().copy_from_slice(w);
            let len = dot(w, w).sqrt();
            start.as_mut().iter_mut().for_each(|x| *x /= len);
            let solved = solve_as(
                scratch.tracked,
                self.d,
                &scratch.points,
                &scratch.weights,
                start,
                self.algorithm,
                self.tolerance,
                self.max_iterations,
                Some(&mut scratch.carry),
            );
            if dot(solved.point.as_ref(), q.as_ref()) > 0.0 {
                return Ok(solved);
            }
            spent = solved.iterations;
        }
        let mut solved = solve_as(
            scratch.tracked,
            self.d,
            &scratch.points,
            &scratch.weights,
            q,
            self.algorithm,
            self.tolerance,
            self.max_iterations,
            Some(&mut scratch.carry),
        );
        solved.iterations += spent;
        Ok(solved)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clamped_curve_ends_are_its_end_control_points_exactly() {
        let pts = [
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.6, 0.8],
            [0.0, 0.0, 1.0],
        ];
        let c = SphereBSpline::new(&pts, 2, None).unwrap();
        assert_eq!(c.eval(0.0).unwrap(), pts[0].to_vec());
        assert_eq!(c.eval(1.0).unwrap(), pts[3].to_vec());
        let s = c.sample(5, &Iteration::default()).unwrap();
        assert_eq!(s[4].1, pts[3].to_vec());
    }
}
