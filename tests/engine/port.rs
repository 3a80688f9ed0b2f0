//! Kernel-shaped CPU ports of the f32 WGSL kernels (vello's `cpu/` style):
//! `shaders/math.wgsl`, `sphere.wgsl`, `average.wgsl` and `curve.wgsl`
//! written again in Rust `f32`, function by function, with the shaders'
//! names, constants, data layout (the prepared `GpuKnot` and `GpuEvenBlock`
//! tables) and stopping rule. Used by tests/engine/gpu_port.rs only: when the GPU
//! and this port agree to a few f32 ulps and both are within the f32 bound
//! of the f64 oracle, a GPU mismatch is a driver or port bug, not precision.
//!
//! Differences from the shaders a reader should know: none in the
//! arithmetic order; a driver may contract `a * b + c` into an fma, which
//! this port does not, hence "a few ulps" rather than bit equality.

#![allow(dead_code)]
// The constants are the WGSL's digits, copied verbatim (and checked against
// the parsed WGSL by `port_constants_are_the_shaders`).
#![allow(clippy::excessive_precision, clippy::approx_constant)]

use sphspline::batch::CurveDesc;
use sphspline::batch::{AverageBatch, CurveBatch};
use sphspline::gpu::{
    GpuEvenBlock, GpuKnot, GpuSamplePair, PreparedCurves, EVEN_BLOCK, F32_RESIDUAL_FLOOR,
    HEMISPHERE_MARGIN, MAX_GPU_SET_POINTS, MIN_PIVOT_F32, STATUS_UNDECIDED,
};

type V4 = [f32; 4];

const NOISE_FLOOR_FACTOR: f32 = sphspline::average::NOISE_FLOOR_FACTOR as f32;
const STATUS_CONVERGED: u32 = 0;
const STATUS_NOT_CONVERGED: u32 = 1;

fn dot(a: V4, b: V4) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]
}
fn add(a: V4, b: V4) -> V4 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2], a[3] + b[3]]
}
fn sub(a: V4, b: V4) -> V4 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2], a[3] - b[3]]
}
fn scale(s: f32, a: V4) -> V4 {
    a.map(|x| s * x)
}

// ---------------------------------------------------------------- math.wgsl

const PI_HI: f32 = 3.1415925026e+00;
const PI_LO: f32 = 1.5099578832e-07;
const PIO2_HI: f32 = 1.5707962513e+00;
const PIO2_LO: f32 = 7.5497894159e-08;
const ATAN_HALF_HI: f32 = 4.6364760399e-01;
const ATAN_HALF_LO: f32 = 5.0121582440e-09;
const ATAN_ONE_HI: f32 = 7.8539812565e-01;
const ATAN_ONE_LO: f32 = 3.7748947079e-08;
const AT0: f32 = 3.3333328366e-01;
const AT1: f32 = -1.9999158382e-01;
const AT2: f32 = 1.4253635705e-01;
const AT3: f32 = -1.0648017377e-01;
const AT4: f32 = 6.1687607318e-02;
const S1: f32 = -0.166666666416265235595;
const S2: f32 = 0.0083333293858894631756;
const S3: f32 = -0.000198393348360966317347;
const S4: f32 = 0.0000027183114939898219064;
const C0: f32 = -0.499999997251031003120;
const C1: f32 = 0.0416666233237390631894;
const C2: f32 = -0.00138867637746099294692;
const C3: f32 = 0.0000243904487962774090654;
const PIO2_A: f32 = 1.5703125;
const PIO2_B: f32 = 4.8382679233e-04;
const TWO_OVER_PI: f32 = 0.63661977236758134;

/// Every constant of math.wgsl the port copies, by its WGSL name.
pub const MATH_CONSTANTS: [(&str, f32); 27] = [
    ("PI_HI", PI_HI),
    ("PI_LO", PI_LO),
    ("PIO2_HI", PIO2_HI),
    ("PIO2_LO", PIO2_LO),
    ("ATAN_HALF_HI", ATAN_HALF_HI),
    ("ATAN_HALF_LO", ATAN_HALF_LO),
    ("ATAN_ONE_HI", ATAN_ONE_HI),
    ("ATAN_ONE_LO", ATAN_ONE_LO),
    ("AT0", AT0),
    ("AT1", AT1),
    ("AT2", AT2),
    ("AT3", AT3),
    ("AT4", AT4),
    ("S1", S1),
    ("S2", S2),
    ("S3", S3),
    ("S4", S4),
    ("C0", C0),
    ("C1", C1),
    ("C2", C2),
    ("C3", C3),
    ("PIO2_A", PIO2_A),
    ("PIO2_B", PIO2_B),
    ("TWO_OVER_PI", TWO_OVER_PI),
    ("MIN_PIVOT", MIN_PIVOT_F32),
    ("HEMISPHERE_MARGIN", HEMISPHERE_MARGIN),
    ("F32_RESIDUAL_FLOOR", F32_RESIDUAL_FLOOR),
];

pub fn atan_unit(x: f32) -> f32 {
    let ax = x.abs();
    let mid = ax >= 0.4375;
    let high = ax >= 0.6875;
    let num = if mid {
        if high {
            ax - 1.0
        } else {
            2.0 * ax - 1.0
        }
    } else {
        ax
    };
    let den = if mid {
        if high {
            ax + 1.0
        } else {
            2.0 + ax
        }
    } else {
        1.0
    };
    let y = num / den;
    let z = y * y;
    let w = z * z;
    let s1 = z * (AT0 + w * (AT2 + w * AT4));
    let s2 = w * (AT1 + w * AT3);
    let hi = if high { ATAN_ONE_HI } else { ATAN_HALF_HI };
    let lo = if high { ATAN_ONE_LO } else { ATAN_HALF_LO };
    let reduced = hi - ((y * (s1 + s2) - lo) - y);
    let direct = y - y * (s1 + s2);
    let a = if mid { reduced } else { direct };
    if x < 0.0 {
        -a
    } else {
        a
    }
}

pub fn atan2_poly(y: f32, x: f32) -> f32 {
    let (ay, ax) = (y.abs(), x.abs());
    let steep = ay > ax;
    let neg = x < 0.0;
    let a = atan_unit(if steep { ax } else { ay } / (if steep { ay } else { ax }).max(1e-38));
    let base_hi = if steep {
        PIO2_HI
    } else if neg {
        PI_HI
    } else {
        0.0
    };
    let base_lo = if steep {
        PIO2_LO
    } else if neg {
        PI_LO
    } else {
        0.0
    };
    let r = (base_hi + if steep != neg { -a } else { a }) + base_lo;
    if y < 0.0 {
        -r
    } else {
        r
    }
}

fn sin_kernel(x: f32) -> f32 {
    let z = x * x;
    let w = z * z;
    let s = z * x;
    (x + s * (S1 + z * S2)) + s * w * (S3 + z * S4)
}

fn cos_kernel(x: f32) -> f32 {
    let z = x * x;
    let w = z * z;
    ((1.0 + z * C0) + w * C1) + (w * z) * (C2 + z * C3)
}

fn sinc_kernel(x: f32) -> f32 {
    let z = x * x;
    let w = z * z;
    (1.0 + z * (S1 + z * S2)) + z * w * (S3 + z * S4)
}

struct Reduced {
    k: u32,
    r: f32,
}

fn reduce_pio2(x: f32) -> Reduced {
    let k = (x * TWO_OVER_PI + 0.5) as u32;
    let kf = k as f32;
    let r = (x - kf * PIO2_A) - kf * PIO2_B;
    Reduced { k: k & 3, r }
}

fn quadrant(red: Reduced) -> [f32; 2] {
    let s = sin_kernel(red.r);
    let c = cos_kernel(red.r);
    let odd = red.k & 1 != 0;
    let sn = if odd { c } else { s };
    let cs = if odd { s } else { c };
    [
        if red.k >= 2 { -sn } else { sn },
        if red.k == 1 || red.k == 2 { -cs } else { cs },
    ]
}

pub fn cos_sinc(x: f32) -> [f32; 2] {
    let small = x <= 0.78539816;
    let mut red = reduce_pio2(x);
    if small {
        red.k = 0;
        red.r = x;
    }
    let sc = quadrant(red);
    [sc[1], if small { sinc_kernel(x) } else { sc[0] / x }]
}

// -------------------------------------------------------------- sphere.wgsl

#[derive(Clone, Copy)]
struct Frame {
    q: V4,
    qq: f32,
    inv_qq: f32,
    inv_len: f32,
}

fn make_frame(q: V4) -> Frame {
    let qq = dot(q, q);
    Frame {
        q,
        qq,
        inv_qq: 1.0 / qq,
        inv_len: 1.0 / qq.sqrt(),
    }
}

#[derive(Clone, Copy, Default)]
struct Accum {
    g: V4,
    /// Column-major as WGSL's mat4x4: m[col][row].
    m: [V4; 4],
    sum_cot: f32,
}

fn accumulate(acc: &mut Accum, fr: Frame, p: V4, w: f32, newton: bool) {
    let e = sub(p, fr.q);
    let eq = dot(e, fr.q);
    let r = sub(e, scale(eq * fr.inv_qq, fr.q));
    let c = (eq + fr.qq) * fr.inv_len;
    let s2 = dot(r, r);
    let s = s2.sqrt();
    let theta = atan2_poly(s, c);
    let f = if s > 0.0 {
        theta / s
    } else if c > 0.0 {
        1.0
    } else {
        0.0
    };
    acc.g = add(acc.g, scale(w * f, r));
    if newton {
        let tc = c * f;
        acc.sum_cot += w * tc;
        let a = if s2 > 0.0 { w * (1.0 - tc) / s2 } else { 0.0 };
        let ar = scale(a, r);
        for (col, m) in acc.m.iter_mut().enumerate() {
            *m = add(*m, scale(r[col], ar));
        }
    }
}

#[derive(Clone, Copy)]
struct Eval {
    g: V4,
    res: f32,
    hess: [V4; 4],
}

fn finish_eval(acc: Accum, fr: Frame, dim: u32, newton: bool) -> Eval {
    let mut ev = Eval {
        g: acc.g,
        res: dot(acc.g, acc.g).sqrt(),
        hess: [[0.0; 4]; 4],
    };
    if newton {
        let qh = scale(fr.inv_len, fr.q);
        let b = scale(1.0 - acc.sum_cot, qh);
        let mut h = acc.m;
        for (col, hc) in h.iter_mut().enumerate() {
            *hc = add(*hc, scale(qh[col], b));
        }
        h[0][0] += acc.sum_cot;
        h[1][1] += acc.sum_cot;
        h[2][2] += acc.sum_cot;
        h[3][3] = if dim == 3 { 1.0 } else { h[3][3] + acc.sum_cot };
        ev.hess = h;
    }
    ev
}

fn inverse_len(v: V4) -> f32 {
    1.0 / dot(v, v).sqrt()
}

fn exp_map(q: V4, v: V4) -> V4 {
    let cs = cos_sinc(dot(v, v).sqrt());
    let p = add(scale(cs[0], scale(inverse_len(q), q)), scale(cs[1], v));
    scale(inverse_len(p), p)
}

fn newton_step(ev: &Eval, fr: Frame) -> (V4, bool) {
    let a = ev.hess;
    let mp = MIN_PIVOT_F32;
    let d0 = a[0][0];
    let l00 = d0.max(mp).sqrt();
    let l10 = a[0][1] / l00;
    let l20 = a[0][2] / l00;
    let l30 = a[0][3] / l00;
    let d1 = a[1][1] - l10 * l10;
    let l11 = d1.max(mp).sqrt();
    let l21 = (a[1][2] - l20 * l10) / l11;
    let l31 = (a[1][3] - l30 * l10) / l11;
    let d2 = a[2][2] - l20 * l20 - l21 * l21;
    let l22 = d2.max(mp).sqrt();
    let l32 = (a[2][3] - l30 * l20 - l31 * l21) / l22;
    let d3 = a[3][3] - l30 * l30 - l31 * l31 - l32 * l32;
    let l33 = d3.max(mp).sqrt();
    let ok = d0 > mp && d1 > mp && d2 > mp && d3 > mp;
    let g = ev.g;
    let y0 = g[0] / l00;
    let y1 = (g[1] - l10 * y0) / l11;
    let y2 = (g[2] - l20 * y0 - l21 * y1) / l22;
    let y3 = (g[3] - l30 * y0 - l31 * y1 - l32 * y2) / l33;
    let x3 = y3 / l33;
    let x2 = (y2 - l32 * x3) / l22;
    let x1 = (y1 - l21 * x2 - l31 * x3) / l11;
    let x0 = (y0 - l10 * x1 - l20 * x2 - l30 * x3) / l00;
    let x = [x0, x1, x2, x3];
    (sub(x, scale(dot(x, fr.q) * fr.inv_qq, fr.q)), ok)
}

/// What `solve` returns: the point, a status code, the iterations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Solved {
    pub q: V4,
    pub status: u32,
    pub iterations: u32,
}

/// The kernels' knobs, as `Params` carries them.
#[derive(Debug, Clone, Copy)]
pub struct PortParams {
    pub newton: bool,
    pub tolerance: f32,
    pub max_iterations: u32,
}

/// `solve` of sphere.wgsl over the points and weights of one sample.
fn solve(q0: V4, dim: u32, pts: &[V4], ws: &[f32], p: &PortParams) -> Solved {
    let gradient = |q: V4| {
        let fr = make_frame(q);
        let mut acc = Accum::default();
        for (&pt, &w) in pts.iter().zip(ws) {
            accumulate(&mut acc, fr, pt, w, p.newton);
        }
        finish_eval(acc, fr, dim, p.newton)
    };
    let tol = p.tolerance;
    let noise_floor = (NOISE_FLOOR_FACTOR * tol).max(F32_RESIDUAL_FLOOR);
    let mut q = q0;
    let mut ev = gradient(q);
    let mut iterations = 0;
    let mut status = STATUS_CONVERGED;
    if ev.res > tol {
        if p.max_iterations == 0 {
            status = STATUS_NOT_CONVERGED;
        } else {
            let mut retry = false;
            loop {
                iterations += 1;
                let mut step = ev.g;
                let mut took_newton = false;
                if p.newton {
                    let (ns, ok) = newton_step(&ev, make_frame(q));
                    took_newton = ok && !retry;
                    if took_newton {
                        step = ns;
                    }
                }
                let q_new = exp_map(q, step);
                let ev_new = gradient(q_new);
                let better = ev_new.res < ev.res;
                retry = took_newton && !better && ev.res > noise_floor;
                let mut done = false;
                if retry && iterations >= p.max_iterations {
                    status = STATUS_NOT_CONVERGED;
                    done = true;
                }
                if !retry {
                    if !better && ev.res <= noise_floor {
                        done = true;
                    } else {
                        q = q_new;
                        ev = ev_new;
                        if ev.res <= tol {
                            done = true;
                        } else if iterations >= p.max_iterations {
                            status = STATUS_NOT_CONVERGED;
                            done = true;
                        }
                    }
                }
                if done {
                    break;
                }
            }
        }
    }
    Solved {
        q,
        status,
        iterations,
    }
}

fn mean_start(m: V4) -> V4 {
    let mm = dot(m, m);
    if !(mm > 1e-12) {
        return [0.0; 4];
    }
    scale(1.0 / mm.sqrt(), m)
}

fn mean_check(q0: V4, p: V4) -> bool {
    dot(q0, p) > HEMISPHERE_MARGIN
}

const UNDECIDED: Solved = Solved {
    q: [0.0; 4],
    status: STATUS_UNDECIDED,
    iterations: 0,
};

/// The start, the cheap hemisphere test and the solve, as both kernels
/// run them.
fn decide_and_solve(pts: &[V4], ws: &[f32], dim: u32, p: &PortParams, skip_zero: bool) -> Solved {
    let mut m = [0.0; 4];
    for (&pt, &w) in pts.iter().zip(ws) {
        m = add(m, scale(w, pt));
    }
    let q0 = mean_start(m);
    let mut ok = dot(q0, q0) > 0.0;
    for (&pt, &w) in pts.iter().zip(ws) {
        if !(w == 0.0 || mean_check(q0, pt)) {
            ok = false;
        }
    }
    if !ok {
        return UNDECIDED;
    }
    // average.wgsl skips zero weights in `gradient`; curve.wgsl with a fixed
    // degree adds their exact zeros. Both give the same sums.
    let (pts, ws): (Vec<V4>, Vec<f32>) = pts
        .iter()
        .zip(ws)
        .filter(|&(_, &w)| !skip_zero || w != 0.0)
        .map(|(&p, &w)| (p, w))
        .unzip();
    solve(q0, dim, &pts, &ws, p)
}

// ------------------------------------------------------------- average.wgsl

/// `average_main` for every set of `batch`.
pub fn average_kernel(batch: &AverageBatch, p: &PortParams) -> Vec<Solved> {
    batch
        .sets
        .iter()
        .map(|d| {
            if d.point_count > MAX_GPU_SET_POINTS {
                return Solved {
                    q: [0.0; 4],
                    status: STATUS_UNDECIDED,
                    iterations: 0,
                };
            }
            let r = d.point_offset as usize..(d.point_offset + d.point_count) as usize;
            let pts: Vec<V4> = batch.points[r.clone()]
                .iter()
                .map(|x| x.map(|c| c as f32))
                .collect();
            let ws: Vec<f32> = batch.weights[r].iter().map(|&w| w as f32).collect();
            decide_and_solve(&pts, &ws, d.dim, p, true)
        })
        .collect()
}

// --------------------------------------------------------------- curve.wgsl

/// Where the sample sits (`Where` in curve.wgsl).
#[derive(Clone, Copy)]
struct Where {
    even: bool,
    j: u32,
    t: f32,
    t_lo: f32,
}

fn find_curve(curves: &[CurveDesc], i: u32, c_lo: u32, c_hi: u32) -> u32 {
    let (mut lo, mut hi) = (c_lo + 1, c_hi + 1);
    while lo < hi {
        let mid = lo + (hi - lo) / 2;
        if curves[mid as usize].even_offset <= i {
            lo = mid + 1;
        } else {
            hi = mid;
        }
    }
    lo - 1
}

fn knot_u(knots: &[GpuKnot], at: u32) -> [f32; 2] {
    let k = knots[at as usize];
    [k.u_hi, k.u_lo]
}

fn knot_le(knots: &[GpuKnot], at: u32, w: Where) -> bool {
    let k = knots[at as usize];
    if w.even {
        k.first_even <= w.j
    } else {
        (w.t - k.u_hi) + (w.t_lo - k.u_lo) >= 0.0
    }
}

/// `knot_diff`: t - u from the GpuKnot hi/lo pairs.
fn knot_diff(knots: &[GpuKnot], at: u32, w: Where) -> f32 {
    let k = knots[at as usize];
    if w.even {
        let (xh, xl) = (k.x_hi, k.x_lo);
        if w.j < 16_777_216 {
            (w.j as f32 - xh) - xl
        } else {
            let jh = (w.j & 0xffff_ff00) as f32;
            let jl = (w.j & 0xff) as f32;
            ((jh - xh) + jl) - xl
        }
    } else {
        (w.t - k.u_hi) + (w.t_lo - k.u_lo)
    }
}

fn find_span(
    knots: &[GpuKnot],
    desc: &CurveDesc,
    w: Where,
    bounded: bool,
    s_lo: u32,
    s_hi: u32,
) -> u32 {
    let base = desc.knot_offset;
    let k = desc.degree;
    let n = desc.point_count - 1;
    let end = !bounded && knot_le(knots, base + n + 1, w);
    let u_end = knot_u(knots, base + n + 1);
    let mut lo = if bounded { s_lo } else { k } + 1;
    let mut hi = if bounded { s_hi } else { n } + 1;
    while lo < hi {
        let mid = lo + (hi - lo) / 2;
        let pred = if end {
            knot_u(knots, base + mid) != u_end
        } else {
            knot_le(knots, base + mid, w)
        };
        if pred {
            lo = mid + 1;
        } else {
            hi = mid;
        }
    }
    lo - 1
}

/// `basis_any`: the weights N_(s-k)..N_s by Cox-de Boor on knot differences.
fn basis(knots: &[GpuKnot], desc: &CurveDesc, s: u32, w: Where) -> Vec<f32> {
    let k = desc.degree as usize;
    let first = desc.knot_offset + s + 1 - k as u32;
    let d: Vec<f32> = (0..2 * k as u32)
        .map(|m| knot_diff(knots, first + m, w))
        .collect();
    let mut n = vec![0.0f32; k + 1];
    n[0] = 1.0;
    for j in 1..=k {
        let mut saved = 0.0;
        for r in 0..j {
            let right = -d[k + r];
            let left = d[k + r - j];
            let temp = n[r] / (right + left);
            n[r] = saved + right * temp;
            saved = left * temp;
        }
        n[j] = saved;
    }
    n
}

/// `curve_main` for every sample of `batch`, on the prepared descriptors,
/// knots, pairs and blocks (`sphspline::gpu::prepare_curves`, `even_blocks`).
pub fn curve_kernel(
    batch: &CurveBatch,
    prepared: &PreparedCurves,
    blocks: &[GpuEvenBlock],
    p: &PortParams,
) -> Vec<Solved> {
    let (curves, knots) = (&prepared.curves[..], &prepared.knots[..]);
    let points: Vec<V4> = batch.points.iter().map(|x| x.map(|c| c as f32)).collect();
    let even_total = batch.even_len() as u32;
    let explicit = |pair: GpuSamplePair| Where {
        even: false,
        j: 0,
        t: pair.t_hi,
        t_lo: pair.t_lo,
    };
    (0..batch.len() as u32)
        .map(|i| {
            let (w, c, blk) = if i < even_total {
                let blk = blocks[(i / EVEN_BLOCK) as usize];
                let c = find_curve(curves, i, blk.curve_lo, blk.curve_hi);
                let j = i - curves[c as usize].even_offset;
                let w = match curves[c as usize].even_table {
                    0 => Where {
                        even: true,
                        j,
                        t: 0.0,
                        t_lo: 0.0,
                    },
                    table => explicit(prepared.pairs[(table - 1 + j) as usize]),
                };
                (w, c, blk)
            } else {
                let pair = prepared.pairs[(i - even_total) as usize];
                (explicit(pair), pair.curve, bytemuck::Zeroable::zeroed())
            };
            let desc = &curves[c as usize];
            let bounded = w.even && blk.curve_lo == blk.curve_hi;
            let s = find_span(knots, desc, w, bounded, blk.span_lo, blk.span_hi);
            let ws = basis(knots, desc, s, w);
            let first = (desc.point_offset + s - desc.degree) as usize;
            let pts = &points[first..first + ws.len()];
            decide_and_solve(pts, &ws, desc.dim, p, true)
        })
        .collect()
}
