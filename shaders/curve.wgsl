// curve.wgsl: one invocation per output sample of a `CurveBatch`.
//
// Sample i (i = chunk_base + x + y * row_width for invocation (x, y)) is
// either evenly spaced (i < even_total: the curve is the last one whose
// even_offset <= i, the parameter t_j = lo + (hi - lo) j / (count - 1), never
// uploaded) or explicit (a (curve, t) pair). The sample is the spherical
// average of the degree + 1 control points p_(s-k)..p_s of the knot span s
// holding t, with the B-spline basis values as weights.
//
// CPU twin: `sphspline::cpu::evaluate_sample` (f64), which the host also
// runs for every sample this kernel leaves UNDECIDED.

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> curves: array<CurveDesc>;
@group(0) @binding(2) var<storage, read> points: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> knots: array<Knot>;
@group(0) @binding(4) var<storage, read> pairs: array<SamplePair>;
@group(0) @binding(5) var<storage, read_write> samples: array<OutSample>;

// The degree + 1 control points of the current sample,
// points[support_first..support_first + support_len], and their weights.
// The points are read from storage at each use rather than copied into a
// private array: measured 5-10% faster on lavapipe, and on GPUs the repeated
// reads hit the cache.
var<private> support_first: u32;
var<private> support_len: u32;
var<private> support_weights: array<f32, 16>;

// Where the sample sits: for an evenly spaced sample its index j on the
// curve, for an explicit one its parameter t (rounded to f32).
struct Where {
    even: bool,
    j: u32,
    t: f32,
}

fn gradient(q: vec4<f32>, newton: bool, dim: u32) -> Eval {
    let fr = make_frame(q);
    var acc = new_accum();
    for (var a = 0u; a < support_len; a++) {
        let w = support_weights[a];
        if w != 0.0 {
            accumulate(&acc, fr, points[support_first + a], w, newton);
        }
    }
    return finish_eval(acc, fr, newton, dim);
}

// Last curve c with curves[c].even_offset <= i: exactly the rule of
// `CurveBatch::sample` (curves without evenly spaced samples share their
// offset with the next curve and are skipped by taking the last match).
fn find_curve(i: u32) -> u32 {
    var lo = 0u;
    var hi = params.desc_count;
    while lo < hi {
        let mid = lo + (hi - lo) / 2u;
        if curves[mid].even_offset <= i {
            lo = mid + 1u;
        } else {
            hi = mid;
        }
    }
    return lo - 1u;
}

// Whether knot u (at absolute index `at`) satisfies u <= t.
fn knot_le(at: u32, w: Where) -> bool {
    let kn = knots[at];
    if w.even {
        // Threshold computed by the host with the CPU's own parameters.
        return kn.first_even <= w.j;
    }
    // Sign of t - u, exact: t - u_hi is exact when t and u_hi are within a
    // factor 2 (Sterbenz), and otherwise |t - u_hi| dwarfs u_lo.
    return (w.t - kn.u_hi) - kn.u_lo >= 0.0;
}

// t - u for knot `at`, accurate to f32 rounding of the difference itself:
// the basis weights depend only on ratios of such differences, so evenly
// spaced samples use sample-index units (x = j exactly at sample j) and
// explicit ones parameter units.
fn knot_diff(at: u32, w: Where) -> f32 {
    let kn = knots[at];
    if w.even {
        if w.j < 16777216u {
            return (f32(w.j) - kn.x_hi) - kn.x_lo;
        }
        // j has more than 24 bits: split it into an exact high part (a
        // multiple of 256) and a small low part.
        let jh = f32(w.j & 0xffffff00u);
        let jl = f32(w.j & 0xffu);
        return ((jh - kn.x_hi) + jl) - kn.x_lo;
    }
    return (w.t - kn.u_hi) - kn.u_lo;
}

fn knots_equal(a: u32, b: u32) -> bool {
    return knots[a].u_hi == knots[b].u_hi && knots[a].u_lo == knots[b].u_lo;
}

// The knot span s (k <= s <= n, u_s <= t < u_(s+1)), or at the end of the
// domain the last non-empty span: `sphspline::bspline::find_span`, with a
// binary search over u_0..u_(n+1).
fn find_span(desc: CurveDesc, w: Where) -> u32 {
    let base = desc.knot_offset;
    let k = desc.degree;
    let n = desc.point_count - 1u;
    if knot_le(base + n + 1u, w) {
        var s = n;
        while s > k && knots_equal(base + s, base + s + 1u) {
            s -= 1u;
        }
        return s;
    }
    // Largest s with u_s <= t: the partition point of knot_le, less one.
    var lo = 0u;
    var hi = n + 2u;
    while lo < hi {
        let mid = lo + (hi - lo) / 2u;
        if knot_le(base + mid, w) {
            lo = mid + 1u;
        } else {
            hi = mid;
        }
    }
    return clamp(max(lo, 1u) - 1u, k, n);
}

// Sets the support to the k + 1 control points p_(s-k)..p_s of span s and
// their basis values N_(s-k)..N_s, by Cox-de Boor (Piegl & Tiller A2.2, as
// `sphspline::bspline::basis_funs`). With d_m = t - u_(s-k+1+m), step j,
// term r uses left = t - u_(s+r+1-j) = d_(k+r-j) and
// right = u_(s+r+1) - t = -d_(k+r); their sum, a knot interval holding the
// span, is positive.
fn basis(desc: CurveDesc, s: u32, w: Where) {
    let k = desc.degree;
    var d: array<f32, 30>;
    let first = desc.knot_offset + s + 1u - k;
    for (var m = 0u; m < 2u * k; m++) {
        d[m] = knot_diff(first + m, w);
    }
    support_weights[0] = 1.0;
    for (var j = 1u; j <= k; j++) {
        var saved = 0.0;
        for (var r = 0u; r < j; r++) {
            let right = -d[k + r];
            let left = d[k + r - j];
            let temp = support_weights[r] / (right + left);
            support_weights[r] = saved + right * temp;
            saved = left * temp;
        }
        support_weights[j] = saved;
    }
    support_first = desc.point_offset + s - k;
    support_len = k + 1u;
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn curve_main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let local = gid.x + gid.y * params.row_width;
    if local >= params.chunk_count {
        return;
    }
    let i = params.chunk_base + local;
    var w: Where;
    var c: u32;
    if i < params.even_total {
        c = find_curve(i);
        w = Where(true, i - curves[c].even_offset, 0.0);
    } else {
        let pair = pairs[i - params.even_total];
        c = pair.curve;
        w = Where(false, 0u, pair.t);
    }
    let desc = curves[c];
    let s = find_span(desc, w);
    basis(desc, s, w);

    var m = vec4<f32>(0.0);
    for (var a = 0u; a < support_len; a++) {
        m += support_weights[a] * points[support_first + a];
    }
    let q0 = mean_start(m);
    var ok = dot(q0, q0) > 0.0;
    for (var a = 0u; a < support_len; a++) {
        if support_weights[a] != 0.0 && !mean_check(q0, points[support_first + a]) {
            ok = false;
        }
    }
    if !ok {
        write_undecided(local);
        return;
    }
    write_sample(local, solve(q0, desc.dim));
}
