//! Choosing and reaching `lambda`: the balance of data and penalty, the
//! limit `lambda -> infinity` (the best constant-speed geodesic), and
//! generalised cross-validation.

use crate::bspline::KnotVector;
use crate::curve::SampleKernel;
use crate::dim::Dim;
use crate::error::{Error, Result};
use crate::sphere::log_map;

use super::least_squares::{
    euclidean_start, evaluate, solve_lambda, start_state, Solved, State, Work,
};
use super::options::{
    FitParams, GCV_DECADES, GCV_LOG_TOLERANCE, GCV_STEP_TOLERANCE, LIMIT_DECADES,
};
use super::penalty::greville;
use super::problem::Problem;

/// The balance `tr(B^T W B) / tr(Q)` of the data and penalty terms of the
/// Euclidean problem (`B` the collocation matrix, `W` the normalised
/// weights, `Q` the penalty at `lambda = 1`; 1 without penalty terms): the
/// unit of `lambda` for the GCV grid and for [`LIMIT_DECADES`].
pub(super) fn penalty_balance(problem: &Problem) -> f64 {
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

/// Whether `lambda` is solved as the large-smoothing limit: at least
/// `10^LIMIT_DECADES` times the balance of data and penalty, and a penalty
/// whose null space is one constant-speed geodesic (every Greville gap
/// positive, so no term is left out).
pub(super) fn in_limit(problem: &Problem, lambda: f64, scale: f64) -> bool {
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
pub(super) fn solve_limit<D: Dim>(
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

pub(super) fn gcv_score(problem: &Problem, solved: &Solved) -> f64 {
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
pub(super) struct GcvSearch<'a, D: Dim> {
    pub(super) d: D,
    pub(super) kernel: &'a SampleKernel<D>,
    pub(super) problem: &'a Problem,
    pub(super) params: &'a FitParams,
    pub(super) scale: f64,
}

/// A solved point of the GCV search: `log10(lambda / scale)`, score, state.
type GcvPoint = (f64, f64, State);

impl<D: Dim> GcvSearch<'_, D> {
    /// The GCV score at `scale * 10^e` from `from`, with the iterations spent.
    pub(super) fn score(
        &self,
        e: f64,
        from: State,
        work: &mut Work,
    ) -> Result<(f64, State, usize)> {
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
    pub(super) fn run(&self, start: State, work: &mut Work) -> Result<(f64, State, usize, usize)> {
        let mut tried = 0;
        let mut spent = 0;
        let mut best: Option<GcvPoint> = None;
        let mut from = start;
        // A value whose solve fails (normal equations singular, no
        // convergence) is skipped; the last such error is reported only
        // when no value of the grid could be solved.
        let failed: std::cell::RefCell<Option<Error>> = Default::default();
        let mut consider = |e: f64, from: State, work: &mut Work, best: &mut Option<GcvPoint>| {
            tried += 1;
            let (score, state, its) = match self.score(e, from, work) {
                Ok(r) => r,
                Err(err) => {
                    *failed.borrow_mut() = Some(err);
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
            // The last failure itself is the cause (its iterations and
            // residual are the truth): a NoConvergence made up here said
            // "after 0 iterations (residual inf)".
            let err = failed.take().unwrap_or(Error::NoConvergence {
                iterations: spent,
                residual: f64::INFINITY,
            });
            return Err(
                err.at("fit: no smoothing weight on the GCV grid could be solved; the last tried")
            );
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
