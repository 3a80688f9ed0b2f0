// sphere.wgsl: the spherical weighted average in f32, shared by both kernels.
//
// The average of points p_i with weights w_i minimises
// f(q) = 1/2 sum_i w_i theta(q, p_i)^2; at the minimum the weighted log maps
// cancel, g(q) = sum_i w_i log_q(p_i) = 0 (Buss & Fillmore 2001). The CPU
// twin of this file is `sphspline::average::solve`/`evaluate` (same stopping
// rule, same safeguard), which runs in f64.
//
// Each kernel defines `fn gradient(q: vec4<f32>, dim: u32) -> Eval`
// over its own point source (the k + 1 control points of a curve sample, or
// a point set in storage) by calling `accumulate` per point and
// `finish_eval` at the end; `solve` below runs the iteration on it. Points
// are 4-vectors throughout: on S^2 the w coordinate is 0 and stays 0, since
// every update is a linear combination of q and the p_i.
//
// Cost model (llvmpipe, Mesa 22): invocations run 8 to a SIMD vector and
// every `if` is executed on both sides under a lane mask; only a loop's
// back edge is a real branch (taken while any lane is active). So rarely
// needed work costs as much as common work unless it sits in loop
// iterations that no lane needs, the choice between A1 and A2 is a
// pipeline constant (NEWTON) rather than a runtime flag, and `solve` runs
// one gradient evaluation per loop iteration with its exit test at the
// bottom of the loop.

// Newton (A2) steps safeguarded by A1 when true, plain A1 steps when false.
// A pipeline-overridable constant (the host compiles one pipeline per
// algorithm), so that A1 does not pay for the Hessian. Host twin:
// `Algorithm` in `sphspline::average`; `Params.flags` carries FLAG_NEWTON
// alike, for information.
override NEWTON: bool = true;

// Cheap hemisphere test margin: a sample is decided on the GPU when every
// point of non-zero weight has q0 . p > HEMISPHERE_MARGIN, q0 the normalised
// Euclidean mean. The margin is far above the f32 rounding of the dot product
// (a few 1e-7), so a pass proves an open hemisphere exists; samples that fail
// (ill-posed, or nearly so, where f32 would be inaccurate anyway) go to the
// host's exact f64 decision.
const HEMISPHERE_MARGIN: f32 = 1e-3;

// When a step fails to lower |g| and |g| is already below this multiple of
// the tolerance, the iteration has reached the f32 rounding floor: it stops
// and reports convergence. Rust twin: `sphspline::average::NOISE_FLOOR_FACTOR`.
const NOISE_FLOOR_FACTOR: f32 = 16.0;

// In f32, |g| itself is only known to a few 1e-7 when the points are spread
// (each term w_i log_q(p_i), up to pi/2 long, carries a relative rounding of
// a few ulp), so a stall below this level is the floor whatever the
// tolerance asked for. Stopping there (converged) keeps a tolerance below the
// f32 floor from turning accurate samples into NOT_CONVERGED ones; with the
// default tolerance NOISE_FLOOR_FACTOR * tolerance is larger anyway. A stall
// for any other reason is not expected this close to the answer: A1 is a
// contraction there and Newton converges quadratically.
const F32_RESIDUAL_FLOOR: f32 = 1e-6;

// Smallest pivot accepted in the Cholesky factorisation of H + q q^T (whose
// eigenvalues are 1 in the normal direction and about theta cot theta in the
// tangent plane); below it the Newton step is skipped for an A1 step.
// Deliberately not the CPU's 1e-12 (`newton_step` in src/average.rs): the
// entries of H carry f32 rounding of a few 1e-7, so a pivot below 1e-6 is
// rounding noise in f32 and its step meaningless, while in f64 the same
// noise is 1e-16. Rust twin: `sphspline::gpu::MIN_PIVOT_F32`.
const MIN_PIVOT: f32 = 1e-6;

// Set when a loop of this invocation ended before its condition said so.
// Drivers may bound the iterations a shader runs (Mesa's llvmpipe stops
// every loop once an invocation has run 65,535 loop iterations in all,
// without an error), which would leave a gradient summed over part of the
// points or an iteration stopped early, reported as converged. Loops that
// depend on the data check their exit and set this flag; the kernels then
// write UNDECIDED, and the host decides the sample on the CPU (counted in
// `cpu_decided`).
var<private> loops_cut: bool = false;

// The current iterate q with the quantities every point term needs.
// `q` itself need not be exactly unit (f32 normalisation leaves an error of an
// ulp or so); the terms below are computed for the direction q / |q|, so that
// no normal component leaks into g.
struct Frame {
    q: vec4<f32>,
    // |q|^2 and 1 / |q|^2, 1 / |q|.
    qq: f32,
    inv_qq: f32,
    inv_len: f32,
}

fn make_frame(q: vec4<f32>) -> Frame {
    let qq = dot(q, q);
    return Frame(q, qq, 1.0 / qq, 1.0 / sqrt(qq));
}

// Running sums over the points.
struct Accum {
    // g = sum_i w_i log_q(p_i).
    g: vec4<f32>,
    // sum_i w_i (1 - theta_i cot theta_i) / sin^2 theta_i  r_i r_i^T (Newton only).
    m: mat4x4<f32>,
    // sum_i w_i theta_i cot theta_i (Newton only).
    sum_cot: f32,
}

fn new_accum() -> Accum {
    return Accum(vec4<f32>(0.0), mat4x4<f32>(vec4<f32>(0.0), vec4<f32>(0.0), vec4<f32>(0.0), vec4<f32>(0.0)), 0.0);
}

// Adds w log_q(p) (and, with `newton`, the Hessian terms) for one point.
//
// With e = p - q, the tangent part r = p - (p.q^) q^ equals
// e - (e.q / q.q) q: computed from e, it is accurate relative to |r| even
// when p is close to q, where p - (p.q) q would lose the digits of r to the
// cancellation. theta = atan2(|r|, p.q^) (never acos), and
// log_q(p) = theta / |r| r; both are invariant under scaling p, so an f32
// point a rounding away from unit length costs nothing.
fn accumulate(acc: ptr<function, Accum>, fr: Frame, p: vec4<f32>, w: f32) {
    let e = p - fr.q;
    let eq = dot(e, fr.q);
    let r = e - (eq * fr.inv_qq) * fr.q;
    // p.q^ = (e.q + q.q) / |q|.
    let c = (eq + fr.qq) * fr.inv_len;
    let s2 = dot(r, r);
    let s = sqrt(s2);
    let theta = atan2_poly(s, c);
    // theta / sin(theta); at s = 0 the point is q (factor 1) or -q (no
    // direction: the CPU uses 0, and such samples are never hemisphere-valid).
    let f = select(select(0.0, 1.0, c > 0.0), theta / s, s > 0.0);
    (*acc).g += (w * f) * r;
    if NEWTON {
        // theta cot theta = c theta / s = c f.
        let tc = c * f;
        (*acc).sum_cot += w * tc;
        // At s = 0 the term is 0 (r = 0); the quotient is discarded there.
        let a = select(0.0, w * (1.0 - tc) / s2, s2 > 0.0);
        let ar = a * r;
        (*acc).m += mat4x4<f32>(ar * r.x, ar * r.y, ar * r.z, ar * r.w);
    }
}

// The sums at q, ready for a step.
struct Eval {
    // g = sum_i w_i log_q(p_i), tangent at q.
    g: vec4<f32>,
    // |g|: the residual the tolerance applies to (radians).
    res: f32,
    // H + q^ q^T (Newton only): the Hessian of f on the tangent plane, made
    // invertible on the normal line; on S^2 the unused w row is the identity.
    hess: mat4x4<f32>,
}

fn finish_eval(acc: Accum, fr: Frame, dim: u32) -> Eval {
    var ev: Eval;
    ev.g = acc.g;
    ev.res = sqrt(dot(acc.g, acc.g));
    if NEWTON {
        // H + q^ q^T = sum_cot (I - q^ q^T) + sum a r r^T + q^ q^T.
        let qh = fr.q * fr.inv_len;
        let b = (1.0 - acc.sum_cot) * qh;
        var h = acc.m + mat4x4<f32>(b * qh.x, b * qh.y, b * qh.z, b * qh.w);
        h[0][0] += acc.sum_cot;
        h[1][1] += acc.sum_cot;
        h[2][2] += acc.sum_cot;
        h[3][3] = select(h[3][3] + acc.sum_cot, 1.0, dim == 3u);
        ev.hess = h;
    }
    return ev;
}

// exp_q(v) = cos|v| q + (sin|v| / |v|) v, renormalised (v tangent at q).
fn exp_map(q: vec4<f32>, v: vec4<f32>) -> vec4<f32> {
    let cs = cos_sinc(sqrt(dot(v, v)));
    let p = cs.x * (q * inverse_len(q)) + cs.y * v;
    return p * inverse_len(p);
}

fn inverse_len(v: vec4<f32>) -> f32 {
    return 1.0 / sqrt(dot(v, v));
}

struct NewtonStep {
    step: vec4<f32>,
    ok: bool,
}

// Solves (H + q^ q^T) step = g by Cholesky (unrolled 4 x 4); `ok` is false
// when a pivot falls below MIN_PIVOT (H not safely positive definite, as
// happens far from the answer when some theta_i > pi/2), and the caller then
// takes the A1 step. The exact step is tangent; its rounding in the normal
// direction is removed. Branch-free: a failed pivot is clamped to MIN_PIVOT
// so that the (discarded) rest stays finite.
fn newton_step(ev: Eval, fr: Frame) -> NewtonStep {
    let a = ev.hess;
    let d0 = a[0][0];
    let l00 = sqrt(max(d0, MIN_PIVOT));
    let l10 = a[0][1] / l00;
    let l20 = a[0][2] / l00;
    let l30 = a[0][3] / l00;
    let d1 = a[1][1] - l10 * l10;
    let l11 = sqrt(max(d1, MIN_PIVOT));
    let l21 = (a[1][2] - l20 * l10) / l11;
    let l31 = (a[1][3] - l30 * l10) / l11;
    let d2 = a[2][2] - l20 * l20 - l21 * l21;
    let l22 = sqrt(max(d2, MIN_PIVOT));
    let l32 = (a[2][3] - l30 * l20 - l31 * l21) / l22;
    let d3 = a[3][3] - l30 * l30 - l31 * l31 - l32 * l32;
    let l33 = sqrt(max(d3, MIN_PIVOT));
    let ok = d0 > MIN_PIVOT && d1 > MIN_PIVOT && d2 > MIN_PIVOT && d3 > MIN_PIVOT;
    // L y = g.
    let g = ev.g;
    let y0 = g.x / l00;
    let y1 = (g.y - l10 * y0) / l11;
    let y2 = (g.z - l20 * y0 - l21 * y1) / l22;
    let y3 = (g.w - l30 * y0 - l31 * y1 - l32 * y2) / l33;
    // L^T x = y.
    let x3 = y3 / l33;
    let x2 = (y2 - l32 * x3) / l22;
    let x1 = (y1 - l21 * x2 - l31 * x3) / l11;
    let x0 = (y0 - l10 * x1 - l20 * x2 - l30 * x3) / l00;
    var x = vec4<f32>(x0, x1, x2, x3);
    x -= (dot(x, fr.q) * fr.inv_qq) * fr.q;
    return NewtonStep(x, ok);
}

struct Solved {
    q: vec4<f32>,
    status: u32,
    iterations: u32,
}

// The iteration from q0 (unit), mirroring `sphspline::average::solve`:
// A1 steps q <- exp_q(g(q)), or with NEWTON Newton steps
// q <- exp_q((H + q q^T)^-1 g) safeguarded by A1 (a step that does not lower
// |g| is retried as an A1 step). Stops with CONVERGED when |g| <= tolerance,
// or when a step fails to lower |g| below max(NOISE_FLOOR_FACTOR * tolerance,
// F32_RESIDUAL_FLOOR) (the rounding floor; the previous iterate is kept); with
// NOT_CONVERGED after max_iterations steps; UNDECIDED if a loop of the
// invocation was cut short (`loops_cut`). Retries count as the CPU counts
// them: the A1 retry is a step of its own (+1), and a retry due when the cap
// is reached ends the iteration NOT_CONVERGED at q.
//
// One difference from the CPU, on purpose: with A2 the CPU also requires the
// Newton step to be below NEWTON_STEP_FACTOR * tolerance (0.25, see
// `sphspline::average::NEWTON_STEP_FACTOR`) before it stops, i.e. one more
// quadratically convergent step to the f64 rounding floor. In f32 that step
// (2.5e-8 rad at the default 1e-7) is below the resolution of q itself
// (2^-24 = 6e-8 per coordinate), so the condition could not be met reliably
// and would only add a step; the f32 kernels stop on the residual alone.
// (The CPU twin documents this at `NEWTON_STEP_FACTOR`.)
//
// One candidate point, one gradient evaluation, per loop iteration (an A1
// retry is the next iteration, with `retry` set), and the exit test at the
// bottom: a SIMD vector whose lanes all converge after one Newton step runs
// the body once, with no masked extra pass.
fn solve(q0: vec4<f32>, dim: u32) -> Solved {
    let tol = params.tolerance;
    let noise_floor = max(NOISE_FLOOR_FACTOR * tol, F32_RESIDUAL_FLOOR);
    var q = q0;
    var ev = gradient(q, dim);
    var iterations = 0u;
    var status = STATUS_CONVERGED;
    if ev.res > tol {
        if params.max_iterations == 0u {
            status = STATUS_NOT_CONVERGED;
        } else {
            var retry = false;
            // Only the break below ends this loop: anything else is a cut.
            var finished = false;
            loop {
                iterations += 1u;
                var step = ev.g;
                var took_newton = false;
                if NEWTON {
                    let ns = newton_step(ev, make_frame(q));
                    took_newton = ns.ok && !retry;
                    step = select(ev.g, ns.step, took_newton);
                }
                let q_new = exp_map(q, step);
                let ev_new = gradient(q_new, dim);
                let better = ev_new.res < ev.res;
                // The Newton step overshot: take the A1 step from q next,
                // unless the cap is reached (the CPU's rule).
                retry = took_newton && !better && ev.res > noise_floor;
                var done = false;
                if retry && iterations >= params.max_iterations {
                    status = STATUS_NOT_CONVERGED;
                    done = true;
                }
                if !retry {
                    if !better && ev.res <= noise_floor {
                        // Rounding floor: |g| can fall no further; keep q.
                        done = true;
                    } else {
                        q = q_new;
                        ev = ev_new;
                        if ev.res <= tol {
                            done = true;
                        } else if iterations >= params.max_iterations {
                            status = STATUS_NOT_CONVERGED;
                            done = true;
                        }
                    }
                }
                if done {
                    finished = true;
                    break;
                }
            }
            loops_cut = loops_cut || !finished;
        }
    }
    if loops_cut {
        status = STATUS_UNDECIDED;
    }
    return Solved(q, status, iterations);
}

// The start of the iteration and the cheap hemisphere test, from the
// unnormalised weighted mean m = sum_i w_i p_i: q0 = m / |m|, valid when
// every point of non-zero weight has q0 . p > HEMISPHERE_MARGIN. Kernels call
// `mean_accumulate` per point, then `mean_start`, then `mean_check` per point.
fn mean_start(m: vec4<f32>) -> vec4<f32> {
    let mm = dot(m, m);
    // A tiny |m| means the points nearly cancel: not for the GPU to decide.
    if !(mm > 1e-12) {
        return vec4<f32>(0.0);
    }
    return m * (1.0 / sqrt(mm));
}

fn mean_check(q0: vec4<f32>, p: vec4<f32>) -> bool {
    return dot(q0, p) > HEMISPHERE_MARGIN;
}

// Writes output element `local` (the chunk's output buffer holds the chunk
// alone: element 0 is sample chunk_base).
fn write_sample(local: u32, s: Solved) {
    samples[local].point = array<f32, 4>(s.q.x, s.q.y, s.q.z, s.q.w);
    samples[local].status = s.status;
    samples[local].iterations = s.iterations;
}

fn write_undecided(local: u32) {
    write_sample(local, Solved(vec4<f32>(0.0), STATUS_UNDECIDED, 0u));
}
