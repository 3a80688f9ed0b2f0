//! The classic open interpolant: one control point per point, knots by
//! averaging, the solver loop (fixed point, collocation or Newton steps,
//! damped), each curve verified afresh at its points, and the failures
//! named (infeasible, located misses).

use std::ops::ControlFlow;

use crate::bspline::KnotVector;
use crate::curve::{SampleKernel, SampleScratch, SphereBSpline};
use crate::dim::{dispatch_dim, Dim};
use crate::error::{Error, Result};
use crate::location::Location;
use crate::sphere::{angle, dot, exp_step_all, log_map_fast, norm};

use super::newton::{
    chord_step, direct_newton, newton_step, BlockWork, Linearise, Row, CHORD_PRODUCT,
};
use super::options::{InterpolationParams, Solver};
use super::params::{averaged_knots, collocation};

/// The classic open interpolant through `flat` (unit points) at `t`: one
/// control point per point, knots by averaging. Returns the curve, the
/// solver's iterations and its largest miss.
pub(super) fn interpolate_open(
    flat: &[f64],
    dim: usize,
    t: &[f64],
    params: &InterpolationParams,
) -> Result<(SphereBSpline, usize, f64)> {
    let count = t.len();
    let degree = params.degree.min(count - 1);
    let knots = KnotVector::new(averaged_knots(t, degree), degree, count)?;
    let mut ctrl = Vec::new();
    let (iterations, residual) = dispatch_dim!(dim, |d| solve_control_points(
        d, flat, t, &knots, params, &mut ctrl
    ))
    .map_err(|e| infeasible_or(e, &ctrl, dim, t, &knots))
    .map_err(|e| locate_miss(e, flat, &ctrl, t, &knots))?;
    let curve = assemble(dim, ctrl, knots, t)?;
    Ok((curve, iterations, residual))
}

/// The curve of the solver's control points `ctrl` (flat) on `knots`,
/// through the points at `t`. The solver only evaluates the curve at the
/// `t_i`; a span in between can still blend points with no open
/// hemisphere (two antipodal points, for example, interpolated at `t = 0`
/// and `1` by weights 1 and 0), and then the curve has no average there:
/// such a curve does not exist, [`Error::Infeasible`] (`left`) at the point
/// nearest the span's middle. Other errors are located at the curve.
pub(super) fn assemble(
    dim: usize,
    ctrl: Vec<f64>,
    knots: KnotVector,
    t: &[f64],
) -> Result<SphereBSpline> {
    let degree = knots.degree();
    SphereBSpline::from_parts(dim, ctrl, knots).map_err(|e| match &e {
        Error::At {
            location: Location::Span { lo, hi, .. },
            source,
        } if matches!(**source, Error::IllPosed { .. }) => {
            let point = nearest(t, 0.5 * (lo + hi));
            Error::Infeasible {
                degree,
                point,
                t: t[point],
                margin: 0.0,
                left: true,
                refine: false,
            }
        }
        _ => e.at(Location::InterpolatingCurve),
    })
}

/// The index of the parameter of `t` nearest `x` (the first of two as near).
fn nearest(t: &[f64], x: f64) -> usize {
    (0..t.len())
        .min_by(|&a, &b| (t[a] - x).abs().total_cmp(&(t[b] - x).abs()))
        .unwrap_or(0)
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
pub(super) fn refinable(e: &Error) -> bool {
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
pub(super) fn refinement_advice(e: Error, refinable: bool) -> Error {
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

/// Checks that `curve` evaluates soundly wherever a user may evaluate it:
/// at each parameter `t_i`, evaluated afresh (cold, with the caller's
/// average parameters), within the tolerance of point `i` (plus
/// [`VERIFY_ROUNDING`]), and between the points, every average of its
/// domain defined and found ([`verify_spans`]). The solver's own
/// evaluations start warm and see only the `t_i`: a curve whose spans come
/// close to the edge of a hemisphere can pass there and yet fail (or miss)
/// when evaluated alone, at a point or between points. Such a curve counts
/// as not existing: [`Error::Infeasible`], at the point (the one nearest
/// the failing parameter).
pub(super) fn verify(
    curve: &SphereBSpline,
    flat: &[f64],
    t: &[f64],
    params: &InterpolationParams,
) -> Result<()> {
    verify_keys(curve, flat, t, params)?;
    verify_spans(curve, t, params)
}

/// The key check of [`verify`].
fn verify_keys(
    curve: &SphereBSpline,
    flat: &[f64],
    t: &[f64],
    params: &InterpolationParams,
) -> Result<()> {
    let dim = curve.dim();
    let Some(i) = dispatch_dim!(dim, |d| first_unsound_key(d, curve, flat, t, params)) else {
        return Ok(());
    };
    let k = curve.degree();
    let span = curve.knots().span(t[i])?;
    let mut pts = Vec::with_capacity((k + 1) * dim);
    span_points(curve, span, &mut pts);
    let margin = open_margin(&pts, dim);
    Err(Error::Infeasible {
        degree: k,
        point: i,
        t: t[i],
        margin,
        left: false,
        refine: false,
    })
}

/// The first point `i` at which `curve`, evaluated afresh at `t_i`, fails
/// or misses point `i` by more than the tolerance plus [`VERIFY_ROUNDING`]:
/// each evaluation is that of `curve.eval_with(t_i, None, &params.average)`
/// (a cold start from the normalised mean, no angles carried from the
/// previous key), through the sample kernel with one scratch for all the
/// keys instead of a sweep's buffers and a result `Vec` for each.
fn first_unsound_key<D: Dim>(
    d: D,
    curve: &SphereBSpline,
    flat: &[f64],
    t: &[f64],
    params: &InterpolationParams,
) -> Option<usize> {
    let n = d.n();
    let kernel = SampleKernel::new(d, &params.average);
    let mut scratch = SampleScratch::default();
    let knots = curve.knots().knots();
    let (degree, count) = (curve.degree(), curve.len());
    (0..t.len()).find(|&i| {
        // Cold: as a sweep of one sample, nothing carried in.
        scratch.carry.invalidate();
        let sound = kernel
            .eval(
                &mut scratch,
                knots,
                degree,
                count,
                |j| curve.control_point(j),
                t[i],
                None,
                false,
            )
            .is_ok_and(|s| {
                s.converged
                    && angle(s.point.as_ref(), &flat[i * n..(i + 1) * n])
                        <= params.tolerance + VERIFY_ROUNDING
            });
        !sound
    })
}

/// The control points `p_(s-k)..p_s` that knot span `s` blends, written
/// (flat) into `out`.
fn span_points(curve: &SphereBSpline, s: usize, out: &mut Vec<f64>) {
    out.clear();
    for j in s - curve.degree()..=s {
        out.extend_from_slice(curve.control_point(j));
    }
}

/// How far the points (flat, `dim` each) clear the edge of their best open
/// hemisphere (the distance from the origin to their convex hull), or 0
/// when no open hemisphere holds them.
fn open_margin(pts: &[f64], dim: usize) -> f64 {
    match crate::hemisphere::find_hemisphere(pts, dim, |_| true, None) {
        crate::hemisphere::Hemisphere::Open { margin, .. } => margin,
        crate::hemisphere::Hemisphere::None { .. } => 0.0,
    }
}

/// Control points of a knot span that clear every open hemisphere's edge
/// by less than this (the distance from the origin to their convex hull)
/// make the curve unsound there, whether or not an evaluation happens to
/// fail: the averages of such a span are conditioned by about the inverse
/// of the margin, and the average solver fails to converge on parts of
/// such spans (of 28 spans of accepted classic curves of random rotation
/// paths and rough loops below this margin, 3 failed at some of 255
/// evenly spaced parameters, where none of 287 spans between this and
/// [`EDGE_MARGIN`] did; the failing parts were 2% to 5% of the span, too
/// narrow for a few probes to find).
const SOUND_MARGIN: f64 = EDGE_MARGIN / 10.0;

/// Evenly spaced interior parameters of a span at which [`verify_spans`]
/// evaluates a span whose control points clear every open hemisphere's
/// edge by more than [`SOUND_MARGIN`] but less than [`EDGE_MARGIN`].
const SPAN_PROBES: usize = 8;

/// The check between the points of [`verify`]. Inside knot span
/// `[u_s, u_(s+1))` the curve blends control points `p_(s-k)..p_s` with
/// positive weights (non-negative at the ends), so its averages there are
/// all defined (unique, Buss & Fillmore) when those points lie in an open
/// hemisphere, and well conditioned when they clear its boundary plane by
/// a margin (the Hessian's smallest eigenvalue is of its order). So, with
/// the margin first tried on the hemisphere centred on the points' mean
/// (a lower bound), then computed exactly (the distance from the origin to
/// their convex hull):
/// - a span whose margin is [`EDGE_MARGIN`] or more is sound;
/// - a span whose points lie in no open hemisphere (it fails at every
///   interior parameter), or whose margin is below [`SOUND_MARGIN`], is
///   [`Error::Infeasible`], at the point nearest the span's middle;
/// - a span in between is evaluated afresh at [`SPAN_PROBES`] evenly
///   spaced interior parameters; an average there that fails (no
///   convergence) is [`Error::Infeasible`] at the point nearest it.
///
/// Most spans of most curves pass the first test: the check then costs a
/// few dot products a span.
fn verify_spans(curve: &SphereBSpline, t: &[f64], params: &InterpolationParams) -> Result<()> {
    let (dim, k) = (curve.dim(), curve.degree());
    let knots = curve.knots();
    let u = knots.knots();
    let mut pts = Vec::with_capacity((k + 1) * dim);
    let mut mean = vec![0.0; dim];
    for s in knots.spans() {
        span_points(curve, s, &mut pts);
        mean.fill(0.0);
        for p in pts.chunks_exact(dim) {
            mean.iter_mut().zip(p).for_each(|(m, x)| *m += x);
        }
        let len = norm(&mean);
        if len > 0.0
            && pts
                .chunks_exact(dim)
                .all(|p| dot(p, &mean) >= EDGE_MARGIN * len)
        {
            continue;
        }
        let margin = open_margin(&pts, dim);
        if margin >= EDGE_MARGIN {
            continue;
        }
        let (lo, hi) = (u[s], u[s + 1]);
        let failed = if margin < SOUND_MARGIN {
            Some(0.5 * (lo + hi))
        } else {
            (1..=SPAN_PROBES)
                .map(|j| lo + (hi - lo) * (j as f64 / (SPAN_PROBES + 1) as f64))
                .find(|&x| curve.eval_with(x, None, &params.average).is_err())
        };
        if let Some(x) = failed {
            let point = nearest(t, x);
            return Err(Error::Infeasible {
                degree: k,
                point,
                t: t[point],
                margin,
                left: margin == 0.0,
                refine: false,
            });
        }
    }
    Ok(())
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
pub(super) fn infeasible_or(
    e: Error,
    ctrl: &[f64],
    dim: usize,
    t: &[f64],
    knots: &KnotVector,
) -> Error {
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
    let edge = if inner {
        EDGE_MARGIN
    } else {
        EDGE_MARGIN / 100.0
    };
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
    let point = nearest(t, mid);
    Error::Infeasible {
        degree: k,
        point,
        t: t[point],
        margin: margin.max(0.0),
        left,
        refine: false,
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
        self.block.system.blocks.capacity()
            + self.block.system.rhs.capacity()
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
pub(super) fn solve_control_points<D: Dim>(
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
        Solver::Collocation | Solver::Newton => Some(collocation(t, knots)?),
        Solver::FixedPoint => None,
    };
    work.new_matrix();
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
                miss = miss.max(log_map_fast(d, sol, &targets[i * n..(i + 1) * n], e));
            }
            Ok(miss)
        })();
        let mut worse_than = None;
        if let Some(b) = base.as_mut() {
            let worse = worse_than_accepted(&evaluated, b.miss);
            if worse {
                worse_than = Some(b.miss);
            }
            if worse && iteration < params.max_iterations {
                if b.alpha > MIN_STEP {
                    // Back to the accepted state, half the step.
                    iteration += 1;
                    b.alpha *= 0.5;
                    full_newton = false;
                    fresh_jacobian = false;
                    ctrl.copy_from_slice(&b.ctrl);
                    on_curve.copy_from_slice(&b.on_curve);
                    exp_step_all(d, ctrl, &b.step, b.alpha);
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
        }
        let miss = match settle(evaluated, worse_than, iteration, params)? {
            ControlFlow::Break(done) => return Ok(done),
            ControlFlow::Continue(miss) => miss,
        };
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
                    chord_step(
                        d,
                        lu,
                        ctrl,
                        on_curve,
                        resid,
                        work,
                        Linearise::Curve(Some(&rows[..])),
                    )
                } else {
                    fresh_jacobian = newton_step(
                        d,
                        lu,
                        ctrl,
                        on_curve,
                        resid,
                        work,
                        Linearise::Curve(Some(&rows[..])),
                    );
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
        let moved = exp_step_all(d, ctrl, resid, 1.0);
        rows.iter_mut().for_each(|r| r.carry.points_moved(moved));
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

/// Whether an evaluation of the curve is worse than the accepted state
/// (whose largest miss is `accepted`): a miss no smaller, or an average
/// that failed for want of an open hemisphere or of convergence (a step
/// gone too far). The solver loops then retry a shorter step.
pub(super) fn worse_than_accepted(evaluated: &Result<f64>, accepted: f64) -> bool {
    match evaluated {
        Ok(miss) => !(*miss < accepted),
        Err(e) => matches!(
            e.root(),
            Error::IllPosed { .. } | Error::NoConvergence { .. }
        ),
    }
}

/// The solver loops' stopping rule after an evaluation they do not retry
/// (`worse_than`: the accepted state's miss, where the evaluation was worse
/// than it): [`Error::NoConvergence`] with that miss when the cap is
/// reached, the evaluation's error, `Break` with the iterations and the
/// miss where it is within the tolerance, [`Error::NoConvergence`] at the
/// cap, or `Continue` with the miss for another step.
pub(super) fn settle(
    evaluated: Result<f64>,
    worse_than: Option<f64>,
    iteration: usize,
    params: &InterpolationParams,
) -> Result<ControlFlow<(usize, f64), f64>> {
    if let Some(accepted) = worse_than {
        if iteration == params.max_iterations && accepted.is_finite() {
            return Err(Error::NoConvergence {
                iterations: iteration,
                residual: accepted,
            });
        }
    }
    let miss = evaluated?;
    if miss <= params.tolerance {
        return Ok(ControlFlow::Break((iteration, miss)));
    }
    if iteration == params.max_iterations {
        return Err(Error::NoConvergence {
            iterations: iteration,
            residual: miss,
        });
    }
    Ok(ControlFlow::Continue(miss))
}

/// The smallest fraction of a collocation step tried before the step is
/// taken even though it does not lower the miss.
pub(super) const MIN_STEP: f64 = 1.0 / 1024.0;
