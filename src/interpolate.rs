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
//!     of the averages (see `newton_step`): quadratic convergence, about 3
//!     iterations where the collocation step takes 13 to 22 and the fixed
//!     point about 130, and the fastest of the three (measured in
//!     `benches/interpolation.rs`; `BENCHMARKS.md`).
//!
//!   The collocation and Newton iterations start from the normalised
//!   Euclidean interpolant `A^(-1) c` (or from the points themselves where
//!   that start has a span with no open hemisphere). On wide curves a full
//!   step can overshoot, even cycle: a step that does not lower the largest
//!   miss is retried at half length (each try counts as an iteration).
//!
//! The residual reported is the largest miss `max_i theta(s(t_i), c_i)` in
//! radians.

use crate::average::{Angle, AverageParams};
use crate::bspline::{basis_funs, find_span, KnotVector};
use crate::curve::{prepare_points, SampleKernel, SampleScratch, SphereBSpline};
use crate::dim::{dispatch_dim, Dim};
use crate::location::Location;
use crate::error::{Error, Result};
use crate::sphere::{angle, cos_sinc, dot, log_map, norm};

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
}

impl Interpolant {
    /// Whether the degree was lowered because there were too few points.
    pub fn degree_lowered(&self) -> bool {
        self.curve.degree() < self.requested_degree
    }
}

/// Consecutive interpolation points closer than this many radians are the
/// same point ([`Error::DuplicatePoints`]): rounding alone (normalising,
/// then measuring the angle) leaves copies of one point a few `1e-16` apart.
pub const DUPLICATE_ANGLE: f64 = 8.0 * f64::EPSILON;

/// The parameters `t_0..t_n` of `points` (unit vectors, flat) under a
/// parametrisation. Consecutive equal points (less than
/// [`DUPLICATE_ANGLE`] apart) are an error.
pub fn parameters(points: &[f64], dim: usize, kind: Parametrization) -> Result<Vec<f64>> {
    let pts: Vec<&[f64]> = points.chunks_exact(dim).collect();
    let mut t = Vec::with_capacity(pts.len());
    t.push(0.0);
    for i in 1..pts.len() {
        let d = angle(pts[i - 1], pts[i]);
        if d < DUPLICATE_ANGLE {
            return Err(Error::DuplicatePoints { index: i - 1 });
        }
        let step = match kind {
            Parametrization::Uniform => 1.0,
            Parametrization::Chordal => d,
            Parametrization::Centripetal => d.sqrt(),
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
pub fn interpolate<P: AsRef<[f64]>>(
    points: &[P],
    params: &InterpolationParams,
) -> Result<Interpolant> {
    interpolate_impl(points, None, params)
}

/// The curve through `points[i]` at the given parameters `times[i]` (finite,
/// strictly increasing; for example keyframe times).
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
    let (dim, flat) = prepare_points(points)?;
    let count = flat.len() / dim;
    if count < 2 {
        return Err(Error::InvalidParameter(format!(
            "interpolation needs at least 2 points, got {count}"
        )));
    }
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
            if let Some(i) = ts.windows(2).position(|w| !(w[1] > w[0])) {
                return Err(Error::InvalidParams { index: i + 1 });
            }
            // Duplicates are still an error: the curve cannot be at one point
            // for two parameters without stopping there.
            parameters(&flat, dim, Parametrization::Uniform)?;
            ts.to_vec()
        }
        None => parameters(&flat, dim, params.parametrization)?,
    };
    let degree = params.degree.min(count - 1);
    let knots = KnotVector::new(averaged_knots(&t, degree), degree, count)?;
    let (ctrl, iterations, residual) =
        dispatch_dim!(dim, |d| solve_control_points(d, &flat, &t, &knots, params))?;
    // The solver only evaluates the curve at the t_i; a span in between can
    // still blend points with no open hemisphere (two antipodal points, for
    // example, interpolated at t = 0 and 1 by weights 1 and 0).
    let curve =
        SphereBSpline::from_parts(dim, ctrl, knots).map_err(|e| e.at(Location::InterpolatingCurve))?;
    Ok(Interpolant {
        curve,
        params: t,
        points: flat.chunks_exact(dim).map(|p| p.to_vec()).collect(),
        requested_degree: params.degree,
        iterations,
        residual,
    })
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
                return Err(Error::InvalidParams { index: r });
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
    fn solve(&self, b: &mut [f64], dim: usize) {
        let (n, k, w) = (self.n, self.k, 2 * self.k + 1);
        for i in 0..n {
            for r in i.saturating_sub(k)..i {
                let f = self.band[i * w + (r + k - i)];
                for c in 0..dim {
                    b[i * dim + c] -= f * b[r * dim + c];
                }
            }
        }
        for i in (0..n).rev() {
            for j in i + 1..n.min(i + k + 1) {
                let f = self.band[i * w + (j + k - i)];
                for c in 0..dim {
                    b[i * dim + c] -= f * b[j * dim + c];
                }
            }
            let d = self.band[i * w + k];
            for c in 0..dim {
                b[i * dim + c] /= d;
            }
        }
    }
}

/// The solver loop; returns the control points (flat), iterations and the
/// largest miss.
fn solve_control_points<D: Dim>(
    d: D,
    targets: &[f64],
    t: &[f64],
    knots: &KnotVector,
    params: &InterpolationParams,
) -> Result<(Vec<f64>, usize, f64)> {
    let n = d.n();
    let count = t.len();
    let lu = match params.solver {
        Solver::Collocation | Solver::Newton => Some(BandedLu::new(t, knots)?),
        Solver::FixedPoint => None,
    };
    let mut ctrl = targets.to_vec();
    if let Some(lu) = &lu {
        // Start from the Euclidean interpolant, pushed onto the sphere.
        let mut flat_fit = targets.to_vec();
        lu.solve(&mut flat_fit, n);
        for (c, f) in ctrl.chunks_exact_mut(n).zip(flat_fit.chunks_exact(n)) {
            if norm(f) > 1e-3 {
                let l = norm(f);
                c.iter_mut().zip(f).for_each(|(ck, fk)| *ck = fk / l);
            }
        }
    }
    let kernel = SampleKernel::new(d, &params.average);
    let mut scratch = SampleScratch::default();
    // s(t_i) of the last iteration: warm starts, beginning at the targets.
    let mut on_curve = targets.to_vec();
    let mut resid = vec![0.0; count * n];
    let degree = knots.degree();
    let mut warm = d.vector();
    // The collocation step is exact only in the flat limit; on wide curves
    // a full step can overshoot (and cycle, or reach control points with no
    // open hemisphere). So the last accepted state is kept, and a step that
    // fails to lower the miss is retried at half length from it.
    let mut base = lu.as_ref().map(|_| Base {
        ctrl: ctrl.clone(),
        step: vec![0.0; count * n],
        on_curve: on_curve.clone(),
        miss: f64::INFINITY,
        alpha: 0.0,
    });
    let mut from_targets = lu.is_none();
    let mut work = NewtonWork::default();
    let mut iteration = 0;
    // Whether ctrl is the result of a full (undamped) Newton step.
    let mut full_newton = false;
    loop {
        let evaluated = (|| -> Result<f64> {
            let mut miss = 0.0f64;
            for i in 0..count {
                // After a full Newton step the curve passes through the
                // targets up to the square of the last miss, so they are the
                // better start; otherwise the last curve points are.
                let from = if full_newton { targets } else { &on_curve[..] };
                warm.as_mut().copy_from_slice(&from[i * n..(i + 1) * n]);
                let sol = kernel
                    .eval(
                        &mut scratch,
                        knots.knots(),
                        degree,
                        count,
                        |j| &ctrl[j * n..(j + 1) * n],
                        t[i],
                        Some(warm.as_ref()),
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
                    ctrl.copy_from_slice(&b.ctrl);
                    on_curve.copy_from_slice(&b.on_curve);
                    apply_step(&mut ctrl, &b.step, b.alpha, n);
                    continue;
                }
                if b.alpha == 0.0 && !from_targets {
                    // The Euclidean start is unusable: start from the targets.
                    iteration += 1;
                    from_targets = true;
                    full_newton = false;
                    ctrl.copy_from_slice(targets);
                    on_curve.copy_from_slice(targets);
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
            return Ok((ctrl, iteration, miss));
        }
        if iteration == params.max_iterations {
            return Err(Error::NoConvergence {
                iterations: iteration,
                residual: miss,
            });
        }
        iteration += 1;
        full_newton = false;
        if let Some(lu) = &lu {
            let newton = params.solver == Solver::Newton
                && newton_step(d, lu, &ctrl, &on_curve, &mut resid, &mut work);
            if !newton {
                lu.solve(&mut resid, n);
            }
            full_newton = newton;
        }
        if let Some(b) = base.as_mut() {
            b.ctrl.copy_from_slice(&ctrl);
            b.step.copy_from_slice(&resid);
            b.on_curve.copy_from_slice(&on_curve);
            b.miss = miss;
            b.alpha = 1.0;
        }
        apply_step(&mut ctrl, &resid, 1.0, n);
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
fn newton_step<D: Dim>(
    d: D,
    lu: &BandedLu,
    ctrl: &[f64],
    on_curve: &[f64],
    resid: &mut [f64],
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
        row_last,
        col_last,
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

/// Buffers of [`newton_step`], kept across iterations.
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
struct Base {
    ctrl: Vec<f64>,
    step: Vec<f64>,
    on_curve: Vec<f64>,
    /// Its largest miss (infinite before the first evaluation).
    miss: f64,
    /// Fraction of `step` last tried (0 before the first step).
    alpha: f64,
}

/// The smallest fraction of a collocation step tried before the step is
/// taken even though it does not lower the miss.
const MIN_STEP: f64 = 1.0 / 1024.0;

/// Moves each control point `p_j` by `alpha` times its correction `step_j`,
/// carried to `p_j`'s tangent plane, along the great circle.
fn apply_step(ctrl: &mut [f64], step: &[f64], alpha: f64, n: usize) {
    let mut e = vec![0.0; n];
    for (p, x) in ctrl.chunks_exact_mut(n).zip(step.chunks_exact(n)) {
        let off = alpha * dot(x, p);
        e.iter_mut()
            .zip(x.iter().zip(p.iter()))
            .for_each(|(ek, (xk, pk))| *ek = alpha * xk - off * pk);
        let (c, s) = cos_sinc(norm(&e));
        p.iter_mut()
            .zip(e.iter())
            .for_each(|(pk, ek)| *pk = c * *pk + s * ek);
        let l = norm(p);
        p.iter_mut().for_each(|x| *x /= l);
    }
}
