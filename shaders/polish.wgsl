// polish.wgsl: Precision::F64, one invocation per output sample that the
// f32 kernel (curve.wgsl or average.wgsl) reported CONVERGED: a few Newton
// steps in f64 from the f32 answer, which is within about 2e-7 rad of the
// average, so that quadratic convergence takes it to the f64 rounding floor
// in one or two steps while the search itself stayed in f32.
//
// The stopping rule is the CPU's (`sphspline::average::solve` with A2):
// stop when |g| <= tolerance and the Newton step |H^-1 g| <=
// NEWTON_STEP_FACTOR * tolerance, or when a step fails to lower |g| once
// |g| <= NOISE_FLOOR_FACTOR * tolerance (the rounding floor; the previous
// iterate is kept); the pivot threshold is the CPU's 1e-12. What the CPU
// would rescue with A1 steps (a failed pivot, a step that does not lower |g|
// above the floor, a step longer than POLISH_MAX_STEP, more than
// POLISH_MAX_STEPS steps) is written UNDECIDED instead, and the host decides
// the sample on the CPU: the polish never reports an answer it has not
// brought to the CPU's stopping rule. One difference, on purpose: where the
// CPU returns a last Newton step's end point without evaluating it (its
// quadratic-convergence bound already proves the rule met, see
// `NEWTON_STEP_FACTOR`), the polish evaluates it and applies the rule: one
// more evaluation, the same answer to rounding, and no bound to mirror.
//
// The support of each sample (its points and f64 weights, the B-spline
// basis for curve samples, computed by the host exactly as the CPU engine
// computes it) is described by `items`. CPU twin:
// `sphspline::cpu::evaluate_sample` / `evaluate_average_set`.

// One sample's support: points64[point_offset..+point_count] with weights
// weights64[weight_offset..+point_count]. Rust twin:
// `sphspline::gpu::GpuPolishItem`.
struct PolishItem {
    point_offset: u32,
    point_count: u32,
    weight_offset: u32,
    dim: u32,
}

// Per-chunk parameters. Rust twin: `sphspline::gpu::GpuPolishParams`.
struct PolishParams {
    // Samples in the chunk.
    chunk_count: u32,
    // Invocations per dispatch row.
    row_width: u32,
    // The CPU's residual tolerance (radians).
    tolerance: f64,
}

@group(0) @binding(0) var<uniform> pparams: PolishParams;
@group(0) @binding(1) var<storage, read> items: array<PolishItem>;
@group(0) @binding(2) var<storage, read> points64: array<vec4<f64>>;
@group(0) @binding(3) var<storage, read> weights64: array<f64>;
@group(0) @binding(4) var<storage, read_write> samples: array<OutSample>;
@group(0) @binding(5) var<storage, read_write> out64: array<vec4<f64>>;

// At most this many f64 steps; more means the f32 answer was not where it
// should be, and the CPU decides. Rust twin: `sphspline::gpu::POLISH_MAX_STEPS`.
const POLISH_MAX_STEPS: u32 = 4u;
// Longest f64 step (radians) taken: the f32 answer is within about 1e-6 rad,
// and the exponential map's polynomials are used without reduction.
// Rust twin: `sphspline::gpu::POLISH_MAX_STEP`.
const POLISH_MAX_STEP: f64 = 1e-3lf;
// The CPU's constants (`newton_step` in src/average.rs, and
// `sphspline::average::{NEWTON_STEP_FACTOR, NOISE_FLOOR_FACTOR}`).
const MIN_PIVOT_64: f64 = 1e-12lf;
const NEWTON_STEP_FACTOR_64: f64 = 0.25lf;
const NOISE_FLOOR_FACTOR_64: f64 = 16.0lf;

// Set when a loop of this invocation ended before its condition said so
// (see `loops_cut` in sphere.wgsl): the sample is then UNDECIDED.
var<private> polish_cut: bool = false;

// g, |g| and the lower triangle of H + q^ q^T at q.
struct Eval64 {
    g: vec4<f64>,
    res: f64,
    h00: f64, h10: f64, h11: f64, h20: f64, h21: f64, h22: f64,
    h30: f64, h31: f64, h32: f64, h33: f64,
}

// As `accumulate` + `finish_eval` in sphere.wgsl, in f64.
fn eval64(it: PolishItem, q: vec4<f64>) -> Eval64 {
    let qq = dot(q, q);
    let inv_qq = 1.0lf / qq;
    let inv_len = 1.0lf / sqrt(qq);
    var ev: Eval64;
    var g = vec4<f64>(0.0lf);
    var sum_cot = 0.0lf;
    var m00 = 0.0lf; var m10 = 0.0lf; var m11 = 0.0lf; var m20 = 0.0lf; var m21 = 0.0lf;
    var m22 = 0.0lf; var m30 = 0.0lf; var m31 = 0.0lf; var m32 = 0.0lf; var m33 = 0.0lf;
    var a = 0u;
    while a < it.point_count {
        let w = weights64[it.weight_offset + a];
        if w != 0.0lf {
            let p = points64[it.point_offset + a];
            let e = p - q;
            let eq = dot(e, q);
            let r = e - (eq * inv_qq) * q;
            let c = (eq + qq) * inv_len;
            let s2 = dot(r, r);
            let s = sqrt(s2);
            let theta = atan2_64(s, c);
            let f = select(select(0.0lf, 1.0lf, c > 0.0lf), theta / s, s > 0.0lf);
            g += (w * f) * r;
            let tc = c * f;
            sum_cot += w * tc;
            let k = select(0.0lf, w * (1.0lf - tc) / s2, s2 > 0.0lf);
            m00 += k * r.x * r.x; m10 += k * r.y * r.x; m11 += k * r.y * r.y;
            m20 += k * r.z * r.x; m21 += k * r.z * r.y; m22 += k * r.z * r.z;
            m30 += k * r.w * r.x; m31 += k * r.w * r.y; m32 += k * r.w * r.z;
            m33 += k * r.w * r.w;
        }
        a++;
    }
    // A loop the driver cut short (see `loops_cut` in sphere.wgsl).
    polish_cut = polish_cut || a != it.point_count;
    ev.g = g;
    ev.res = sqrt(dot(g, g));
    let qh = q * inv_len;
    let b = (1.0lf - sum_cot) * qh;
    ev.h00 = m00 + b.x * qh.x + sum_cot;
    ev.h10 = m10 + b.y * qh.x;
    ev.h11 = m11 + b.y * qh.y + sum_cot;
    ev.h20 = m20 + b.z * qh.x;
    ev.h21 = m21 + b.z * qh.y;
    ev.h22 = m22 + b.z * qh.z + sum_cot;
    ev.h30 = m30 + b.w * qh.x;
    ev.h31 = m31 + b.w * qh.y;
    ev.h32 = m32 + b.w * qh.z;
    ev.h33 = select(m33 + b.w * qh.w + sum_cot, 1.0lf, it.dim == 3u);
    return ev;
}

struct Step64 {
    step: vec4<f64>,
    ok: bool,
}

// (H + q^ q^T) step = g by Cholesky, pivots above MIN_PIVOT_64 (the CPU's
// `newton_step`); the normal component of the rounding is removed.
fn newton64(ev: Eval64, q: vec4<f64>) -> Step64 {
    let d0 = ev.h00;
    let l00 = sqrt(max(d0, MIN_PIVOT_64));
    let l10 = ev.h10 / l00;
    let l20 = ev.h20 / l00;
    let l30 = ev.h30 / l00;
    let d1 = ev.h11 - l10 * l10;
    let l11 = sqrt(max(d1, MIN_PIVOT_64));
    let l21 = (ev.h21 - l20 * l10) / l11;
    let l31 = (ev.h31 - l30 * l10) / l11;
    let d2 = ev.h22 - l20 * l20 - l21 * l21;
    let l22 = sqrt(max(d2, MIN_PIVOT_64));
    let l32 = (ev.h32 - l30 * l20 - l31 * l21) / l22;
    let d3 = ev.h33 - l30 * l30 - l31 * l31 - l32 * l32;
    let l33 = sqrt(max(d3, MIN_PIVOT_64));
    let ok = d0 > MIN_PIVOT_64 && d1 > MIN_PIVOT_64 && d2 > MIN_PIVOT_64 && d3 > MIN_PIVOT_64;
    let g = ev.g;
    let y0 = g.x / l00;
    let y1 = (g.y - l10 * y0) / l11;
    let y2 = (g.z - l20 * y0 - l21 * y1) / l22;
    let y3 = (g.w - l30 * y0 - l31 * y1 - l32 * y2) / l33;
    let x3 = y3 / l33;
    let x2 = (y2 - l32 * x3) / l22;
    let x1 = (y1 - l21 * x2 - l31 * x3) / l11;
    let x0 = (y0 - l10 * x1 - l20 * x2 - l30 * x3) / l00;
    var x = vec4<f64>(x0, x1, x2, x3);
    x -= (dot(x, q) / dot(q, q)) * q;
    return Step64(x, ok);
}

// exp_q(v) for |v| <= POLISH_MAX_STEP, renormalised.
fn exp64(q: vec4<f64>, v: vec4<f64>) -> vec4<f64> {
    let n = sqrt(dot(v, v));
    let p = cos_kernel64(n) * (q / sqrt(dot(q, q))) + sinc_kernel64(n) * v;
    return p / sqrt(dot(p, p));
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn polish_main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let local = gid.x + gid.y * pparams.row_width;
    if local >= pparams.chunk_count {
        return;
    }
    if samples[local].status != STATUS_CONVERGED {
        return;
    }
    let it = items[local];
    let p32 = samples[local].point;
    var q = vec4<f64>(f64(p32[0]), f64(p32[1]), f64(p32[2]), f64(p32[3]));
    q = q / sqrt(dot(q, q));
    let tol = pparams.tolerance;
    var ev = eval64(it, q);
    var steps = 0u;
    var decided = false;
    loop {
        let ns = newton64(ev, q);
        let len = sqrt(dot(ns.step, ns.step));
        if !ns.ok || steps >= POLISH_MAX_STEPS || !(len <= POLISH_MAX_STEP) {
            break;
        }
        if ev.res <= tol && len <= NEWTON_STEP_FACTOR_64 * tol {
            decided = true;
            break;
        }
        steps += 1u;
        let q_new = exp64(q, ns.step);
        let ev_new = eval64(it, q_new);
        if !(ev_new.res < ev.res) {
            // The rounding floor (converged, keep q), or a step the CPU
            // would retry with A1 (undecided).
            decided = ev.res <= NOISE_FLOOR_FACTOR_64 * tol;
            break;
        }
        q = q_new;
        ev = ev_new;
    }
    if decided && !polish_cut {
        out64[local] = q;
        samples[local].iterations += steps;
    } else {
        samples[local].status = STATUS_UNDECIDED;
    }
}
