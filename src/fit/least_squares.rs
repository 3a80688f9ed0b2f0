//! Levenberg-Marquardt at a fixed `lambda`: the curve at the data times,
//! the Gauss-Newton normal equations with the exact Jacobians, the
//! retraction and its second-order correction, and the Euclidean start.

use crate::curve::{SampleKernel, SampleScratch};
use crate::dim::Dim;
use crate::error::{Error, Result};
use crate::linalg::{cholesky, cholesky_solve, SymBand};
use crate::sphere::{
    angle, direction, dot, exp_map, exp_map_in_place, log_base_derivative_apply,
    log_derivative_apply, log_map, norm, tangent_basis,
};

use super::options::{FitParams, LIMIT_DECADES};
use super::penalty::roughness_with_noise;
use super::problem::Problem;

/// Mutable state of the iteration: control points, their tangent bases,
/// the curve at the data times.
#[derive(Debug, Clone)]
pub(super) struct State {
    pub(super) ctrl: Vec<f64>,
    pub(super) on_curve: Vec<f64>,
    pub(super) rss: f64,
    pub(super) rough: f64,
    /// Rounding error bound of `rough`.
    pub(super) rough_noise: f64,
}

/// Buffers of [`assemble`].
pub(super) struct Work {
    pub(super) bases: Vec<f64>,
    pub(super) h: Vec<f64>,
    pub(super) x: Vec<f64>,
    pub(super) kx: Vec<f64>,
    pub(super) u: Vec<f64>,
    pub(super) ur: Vec<f64>,
    pub(super) r: Vec<f64>,
    pub(super) blocks: Vec<f64>,
    /// Per penalty term: its Jacobian `B_j^T [d rho / d x_(j-1), x_j, x_(j+1)]`
    /// (`d x 3d`, row-major) and its residual in `B_j` coordinates, kept for
    /// the second-order correction.
    pub(super) pen_jac: Vec<f64>,
    pub(super) pen_c: Vec<f64>,
    /// Tangent bases at the trial point, carried from `bases`.
    pub(super) trial_bases: Vec<f64>,
    pub(super) soc: Vec<f64>,
    /// `sqrt(lambda h_j)` of each penalty term.
    pub(super) sigma: Vec<f64>,
    pub(super) data: SymBand,
    pub(super) pen: SymBand,
    pub(super) total: SymBand,
    pub(super) rhs: Vec<f64>,
    pub(super) step: Vec<f64>,
    pub(super) scratch: SampleScratch,
}

impl Work {
    pub(super) fn new(problem: &Problem) -> Self {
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
            data: SymBand::new(size, bw),
            pen: SymBand::new(size, bw),
            total: SymBand::new(size, bw),
            rhs: vec![0.0; size],
            step: vec![0.0; size],
            scratch: SampleScratch::default(),
        }
    }
}

/// Evaluates the curve at the data times (warm-started from
/// `state.on_curve`), the residual sum of squares and the roughness.
pub(super) fn evaluate<D: Dim>(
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
            let to_p = direction(s, p, u);
            let (cc, _) = to_p.gains();
            let wc = wv[c];
            for a in 0..n {
                for b in 0..n {
                    let id = if a == b { 1.0 } else { 0.0 };
                    h[a * n + b] += wc * (u[a] * u[b] + cc * (id - s[a] * s[b] - u[a] * u[b]));
                }
            }
            log_derivative_apply(
                s,
                u,
                &to_p,
                &bases[j * n * dt..(j + 1) * n * dt],
                wc,
                &mut x[c * dt * n..(c + 1) * dt * n],
            );
        }
        if !cholesky(h, n, 0.0) {
            return false;
        }
        for col in x.chunks_exact_mut(n) {
            cholesky_solve(h, n, col);
        }
        let to_y = direction(s, y, ur);
        let (cc, _) = to_y.gains();
        r.iter_mut()
            .zip(ur.iter())
            .for_each(|(o, v)| *o = to_y.theta * v);
        kx.copy_from_slice(x);
        log_base_derivative_apply(ur, cc, kx);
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
            let next = direction(p0, &ctrl[(j + 1) * n..(j + 2) * n], u);
            let (ccp, _) = next.gains();
            u.iter()
                .zip(lp.iter_mut())
                .for_each(|(v, o)| *o = next.theta * v);
            log_derivative_apply(
                p0,
                u,
                &next,
                &bases[(j + 1) * n * dt..(j + 2) * n * dt],
                sigma * pt.alpha,
                bp,
            );
            b_0.copy_from_slice(b0);
            log_base_derivative_apply(u, ccp, b_0);
            b_0.iter_mut().for_each(|v| *v *= -sigma * pt.alpha);
            let prev = direction(p0, &ctrl[(j - 1) * n..j * n], ur);
            let (ccm, _) = prev.gains();
            ur.iter()
                .zip(lm.iter_mut())
                .for_each(|(v, o)| *o = prev.theta * v);
            log_derivative_apply(
                p0,
                ur,
                &prev,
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
        exp_map_in_place(p, &v, a);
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

/// The Euclidean start: the same problem for tangent coordinates at the
/// data's spherical mean (`centre`, with tangent basis `e`), solved
/// exactly, its control points mapped back by the exp map.
pub(super) fn euclidean_start(problem: &Problem, centre: &[f64], lambda: f64) -> Result<Vec<f64>> {
    let n = problem.dim;
    let dt = n - 1;
    let k = problem.knots.degree();
    let m = problem.control_points();
    let mut e = vec![0.0; n * dt];
    tangent_basis(centre, &mut e);
    let mut gram = SymBand::new(m, problem.block_bandwidth());
    let mut pen = SymBand::new(m, problem.block_bandwidth());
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
        exp_map(centre, &v, p);
    }
    Ok(ctrl)
}

pub(super) fn singular(lambda: f64, m: usize) -> Error {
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
pub(super) struct Solved {
    pub(super) state: State,
    pub(super) iterations: usize,
    pub(super) edf: f64,
}

/// Levenberg-Marquardt at a fixed `lambda` from `state` (already evaluated).
#[allow(clippy::too_many_arguments)] // the solve's inputs, one call site each
pub(super) fn solve_lambda<D: Dim>(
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
pub(super) fn start_state<D: Dim>(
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
