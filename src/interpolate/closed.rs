//! Closed interpolation: periodic knots and the cyclic collocation
//! system, solved densely.

use std::ops::ControlFlow;

use crate::bspline::{basis_funs, find_span, KnotVector};
use crate::curve::{SampleKernel, SampleScratch, SphereBSpline};
use crate::dim::{dispatch_dim, Dim};
use crate::error::{Error, Result};
use crate::linalg::dense_solve;
use crate::location::Location;
use crate::sphere::{exp_step_all, log_derivative_add, log_map, norm, Angle};

use super::classic::{assemble, infeasible_or, settle, worse_than_accepted, MIN_STEP};
use super::options::{InterpolationParams, Solver};
use super::params::{check_times, parameters, TimeOrder};

/// The parameters `t_0..t_n` of a closed curve through `flat` (`n` unit
/// points) around the loop: the caller's `times` (`n + 1` of them, `t_n`
/// when the loop is back at the first point), or those of
/// `params.parametrization` on the points with the first appended.
pub(super) fn closed_times(
    flat: &[f64],
    dim: usize,
    times: Option<&[f64]>,
    params: &InterpolationParams,
) -> Result<Vec<f64>> {
    let count = flat.len() / dim;
    match times {
        Some(ts) => {
            check_times(ts, count, count + 1, TimeOrder::Increasing)?;
            Ok(ts.to_vec())
        }
        None => {
            let mut looped = flat.to_vec();
            looped.extend_from_within(..dim);
            parameters(&looped, dim, params.parametrization)
        }
    }
}

/// The classic closed curve through `flat` (`n` unit points) at the
/// parameters `t_0..t_n` of [`closed_times`]: periodic knots of one period
/// `T = t_n - t_0` at the parameters (odd degree) or half-way between them
/// (even degree, which keeps the cyclic collocation matrix non-singular),
/// and the cyclic system `s(t_i) = c_i` solved as in the open case, with
/// dense elimination (partial pivoting) in place of the banded one: `O(n^3)`
/// per step, meant for loops of up to a few hundred points. Returns the
/// curve, the solver's iterations and its largest miss.
pub(super) fn interpolate_closed(
    flat: &[f64],
    dim: usize,
    t: &[f64],
    params: &InterpolationParams,
) -> Result<(SphereBSpline, usize, f64)> {
    let count = flat.len() / dim;
    let degree = params.degree.min(count - 1).max(1);
    let period = t[count] - t[0];
    let breaks: Vec<f64> = if degree % 2 == 1 {
        t.to_vec()
    } else {
        let mut b: Vec<f64> = (0..count)
            .map(|i| {
                let prev = if i == 0 {
                    t[count - 1] - period
                } else {
                    t[i - 1]
                };
                0.5 * (prev + t[i])
            })
            .collect();
        b.push(b[0] + period);
        b
    };
    let knots = KnotVector::periodic(&breaks, degree)?;
    let shift = degree / 2;
    let mut ctrl = Vec::new();
    let stored = |ctrl: &[f64]| -> Vec<f64> {
        (0..count + degree)
            .flat_map(|j| {
                let c = (j + count - shift % count) % count;
                ctrl[c * dim..(c + 1) * dim].to_vec()
            })
            .collect()
    };
    let (iterations, residual) = dispatch_dim!(dim, |d| solve_closed(
        d,
        flat,
        &t[..count],
        &knots,
        shift,
        params,
        &mut ctrl
    ))
    .map_err(|e| infeasible_or(e, &stored(&ctrl), dim, &t[..count], &knots))?;
    let curve = assemble(dim, stored(&ctrl), knots, &t[..count])?.into_closed();
    Ok((curve, iterations, residual))
}

/// The cyclic solver of [`interpolate_closed`]: distinct control point `c`
/// is stored at B-spline indices `j` with `(j - shift) mod n = c`, so that
/// data point `i` is blended mostly from control point `i` (which starts at
/// `c_i`, or at the Euclidean interpolant). Newton's method with the same
/// Jacobian as [`newton_step`], assembled densely, the collocation step as
/// its fallback, and the same halving of steps that do not lower the miss.
fn solve_closed<D: Dim>(
    d: D,
    targets: &[f64],
    t: &[f64],
    knots: &KnotVector,
    shift: usize,
    params: &InterpolationParams,
    ctrl: &mut Vec<f64>,
) -> Result<(usize, f64)> {
    let n = d.n();
    let count = t.len();
    let k = knots.degree();
    let stored = count + k;
    let idx = |j: usize| (j + count - shift % count) % count;
    // Row i: (distinct control point, weight) of each blended point.
    let rows: Vec<Vec<(usize, f64)>> = t
        .iter()
        .map(|&ti| {
            let s = find_span(knots.knots(), k, stored, ti);
            let mut w = vec![0.0; k + 1];
            basis_funs(knots.knots(), k, s, ti, &mut w);
            let total: f64 = w.iter().sum();
            (0..=k).map(|c| (idx(s - k + c), w[c] / total)).collect()
        })
        .collect();
    let mut a = vec![0.0; count * count];
    for (i, row) in rows.iter().enumerate() {
        for &(c, w) in row {
            a[i * count + c] += w;
        }
    }
    let collocate = |b: &mut [f64]| -> bool { dense_solve(&mut a.clone(), count, b, n) };
    ctrl.clear();
    ctrl.extend_from_slice(targets);
    let mut fit = targets.to_vec();
    if collocate(&mut fit) {
        for (c, f) in ctrl.chunks_exact_mut(n).zip(fit.chunks_exact(n)) {
            let l = norm(f);
            if l > 1e-3 {
                c.iter_mut().zip(f).for_each(|(ck, fk)| *ck = fk / l);
            }
        }
    }
    let kernel = SampleKernel::new(d, &params.average);
    let mut scratch = SampleScratch::default();
    let mut on_curve = targets.to_vec();
    let mut resid = vec![0.0; count * n];
    let (mut base_ctrl, mut base_step, mut base_on) =
        (ctrl.clone(), resid.clone(), on_curve.clone());
    let (mut base_miss, mut alpha) = (f64::INFINITY, 0.0);
    let mut from_targets = false;
    let mut iteration = 0;
    loop {
        let evaluated = (|| -> Result<f64> {
            let mut miss = 0.0f64;
            for i in 0..count {
                let warm = on_curve[i * n..(i + 1) * n].to_vec();
                let sol = kernel
                    .eval(
                        &mut scratch,
                        knots.knots(),
                        k,
                        stored,
                        |j| &ctrl[idx(j) * n..(idx(j) + 1) * n],
                        t[i],
                        Some(&warm),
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
        let worse = worse_than_accepted(&evaluated, base_miss);
        if worse && iteration < params.max_iterations {
            if alpha > MIN_STEP {
                iteration += 1;
                alpha *= 0.5;
                ctrl.copy_from_slice(&base_ctrl);
                on_curve.copy_from_slice(&base_on);
                exp_step_all(d, ctrl, &base_step, alpha);
                continue;
            }
            if alpha == 0.0 && !from_targets {
                iteration += 1;
                from_targets = true;
                ctrl.copy_from_slice(targets);
                on_curve.copy_from_slice(targets);
                continue;
            }
        }
        let miss = match settle(evaluated, worse.then_some(base_miss), iteration, params)? {
            ControlFlow::Break(done) => return Ok(done),
            ControlFlow::Continue(miss) => miss,
        };
        iteration += 1;
        let newton = params.solver == Solver::Newton
            && closed_newton_step(d, &rows, ctrl, &on_curve, &mut resid);
        if !newton && params.solver != Solver::FixedPoint && !collocate(&mut resid) {
            return Err(Error::InvalidParams { index: 0 });
        }
        base_ctrl.copy_from_slice(ctrl);
        base_step.copy_from_slice(&resid);
        base_on.copy_from_slice(&on_curve);
        base_miss = miss;
        alpha = 1.0;
        exp_step_all(d, ctrl, &resid, 1.0);
    }
}

/// [`newton_step`] for the cyclic system, assembled and solved densely.
fn closed_newton_step<D: Dim>(
    d: D,
    rows: &[Vec<(usize, f64)>],
    ctrl: &[f64],
    on_curve: &[f64],
    resid: &mut [f64],
) -> bool {
    let n = d.n();
    let count = rows.len();
    let size = count * n;
    let mut m = vec![0.0; size * size];
    let mut rhs = vec![0.0; size];
    let mut dblock = vec![0.0; n * n];
    for (i, row) in rows.iter().enumerate() {
        let s_i = &on_curve[i * n..(i + 1) * n];
        let live: Vec<(usize, f64)> = row.iter().copied().filter(|&(_, w)| w != 0.0).collect();
        let pts: Vec<f64> = live
            .iter()
            .flat_map(|&(c, _)| ctrl[c * n..(c + 1) * n].to_vec())
            .collect();
        let ws: Vec<f64> = live.iter().map(|&(_, w)| w).collect();
        let mut angles = vec![Angle::default(); ws.len()];
        if !crate::average::hessian_apply(
            d,
            &pts,
            &ws,
            s_i,
            &resid[i * n..(i + 1) * n],
            &mut rhs[i * n..(i + 1) * n],
            &mut angles,
        ) {
            return false;
        }
        for (used, &(c, w)) in live.iter().enumerate() {
            dblock.fill(0.0);
            log_derivative_add(
                d,
                s_i,
                &ctrl[c * n..(c + 1) * n],
                &angles[used],
                1.0,
                &mut dblock,
            );
            for a in 0..n {
                for b in 0..n {
                    m[(i * n + a) * size + c * n + b] += w * dblock[a * n + b];
                }
            }
        }
        let p_i = &ctrl[i * n..(i + 1) * n];
        for a in 0..n {
            for b in 0..n {
                m[(i * n + a) * size + i * n + b] += s_i[a] * p_i[b];
            }
        }
    }
    if !dense_solve(&mut m, size, &mut rhs, 1) {
        return false;
    }
    resid.copy_from_slice(&rhs);
    true
}
