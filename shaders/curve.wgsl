// curve.wgsl: one invocation per output sample of a `CurveBatch`.
//
// Sample i (i = chunk_base + x + y * row_width for invocation (x, y)) is
// either evenly spaced (i < even_total: the curve is the last one whose
// even_offset <= i, the parameter t_j = lo + (hi - lo) j / (count - 1),
// uploaded only for curves whose even_table says so) or explicit (a
// (curve, t) pair). Parameters and knots arrive relative to their curve's
// domain start, so the basis is computed in coordinates local to the curve
// whatever the knots' magnitude. The sample is the spherical
// average of the degree + 1 control points p_(s-k)..p_s of the knot span s
// holding t, with the B-spline basis values as weights.
//
// CPU twin: `sphspline::cpu::evaluate_sample` (f64), which the host also
// runs for every sample this kernel leaves UNDECIDED.
//
// Evenly spaced samples find their curve and knot span within bounds the
// host derives per block of EVEN_BLOCK samples (`blocks`, see `EvenBlock`
// in layout.wgsl): one block nearly always lies on one curve and one or two
// spans, so both searches take a step or none. Explicit pairs search the
// whole curve list and knot vector.

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> curves: array<CurveDesc>;
@group(0) @binding(2) var<storage, read> points: array<vec4<f32>>;
// The `Knot` array, read as pairs of words: knot `at` is elements
// 4 at .. 4 at + 3, (u_hi, u_lo), (x_hi, x_lo), (first_even, _), (_, _), so
// that each use reads the one pair it needs.
@group(0) @binding(3) var<storage, read> knots: array<vec2<u32>>;
@group(0) @binding(4) var<storage, read> pairs: array<SamplePair>;
@group(0) @binding(5) var<storage, read> blocks: array<EvenBlock>;
@group(0) @binding(6) var<storage, read_write> samples: array<OutSample>;

// The degree every curve of the batch has, compiled in by the host when the
// batch allows it (1..=7, see `MAX_SPECIALISED_DEGREE` in src/gpu.rs), or 0:
// any degree up to MAX_GPU_DEGREE, read per curve. With a fixed degree every
// loop over the support or the knots has a fixed trip count, so the compiler
// unrolls it and keeps the basis weights, the knot differences and the
// control points in registers (on llvmpipe a private array indexed by a
// per-lane value lives in memory, each access a gather or scatter).
override DEGREE: u32 = 0u;

// The degree + 1 control points of the current sample,
// points[support_first..support_first + support_len], and their weights.
// With DEGREE = 0 the points are read from storage at each use (a private
// array indexed per lane costs more than the reads); with a fixed DEGREE
// they are read once into `support_points` (registers after unrolling).
var<private> support_first: u32;
var<private> support_len: u32;
var<private> support_weights: array<f32, 16>;
var<private> support_points: array<vec4<f32>, 16>;

fn support_count() -> u32 {
    if DEGREE > 0u {
        return DEGREE + 1u;
    }
    return support_len;
}

fn support_point(a: u32) -> vec4<f32> {
    if DEGREE > 0u {
        return support_points[a];
    }
    return points[support_first + a];
}

// Where the sample sits: for an evenly spaced sample its index j on the
// curve, for an explicit one (or a tabled even one) its parameter relative
// to the curve's domain start, t + t_lo (split by the host).
struct Where {
    even: bool,
    j: u32,
    t: f32,
    t_lo: f32,
}

fn gradient(q: vec4<f32>, dim: u32) -> Eval {
    let fr = make_frame(q);
    var acc = new_accum();
    var a = 0u;
    while a < support_count() {
        let w = support_weights[a];
        // A zero weight adds exact zeros: with a fixed degree no test.
        if DEGREE > 0u || w != 0.0 {
            accumulate(&acc, fr, support_point(a), w);
        }
        a++;
    }
    loops_cut = loops_cut || a != support_count();
    return finish_eval(acc, fr, dim);
}

// Last curve c in [c_lo, c_hi] with curves[c].even_offset <= i, given that
// curves[c_lo].even_offset <= i: exactly the rule of `CurveBatch::sample`
// (curves without evenly spaced samples share their offset with the next
// curve and are skipped by taking the last match).
fn find_curve(i: u32, c_lo: u32, c_hi: u32) -> u32 {
    var lo = c_lo + 1u;
    var hi = c_hi + 1u;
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

fn knot_u(at: u32) -> vec2<f32> {
    return bitcast<vec2<f32>>(knots[4u * at]);
}

// Whether knot u (at absolute index `at`) satisfies u <= t.
fn knot_le(at: u32, w: Where) -> bool {
    // Evenly spaced: the threshold computed by the host with the CPU's own
    // parameters. Explicit: the sign of t - u, exact: t_hi - u_hi is exact
    // when t_hi and u_hi are within a factor 2 (Sterbenz), and otherwise
    // |t_hi - u_hi| dwarfs the low parts.
    let v = knots[4u * at + select(0u, 2u, w.even)];
    let u = bitcast<vec2<f32>>(v);
    return select((w.t - u.x) + (w.t_lo - u.y) >= 0.0, v.x <= w.j, w.even);
}

// t - u for knot `at`, accurate to f32 rounding of the difference itself:
// the basis weights depend only on ratios of such differences, so evenly
// spaced samples use sample-index units (x = j exactly at sample j) and
// explicit ones parameter units.
fn knot_diff(at: u32, w: Where) -> f32 {
    let kn = bitcast<vec2<f32>>(knots[4u * at + select(0u, 1u, w.even)]);
    // For j of more than 24 bits: an exact high part (a multiple of 256)
    // and a small low part.
    let jh = f32(w.j & 0xffffff00u);
    let jl = f32(w.j & 0xffu);
    let even = select(((jh - kn.x) + jl) - kn.y, (f32(w.j) - kn.x) - kn.y, w.j < 16777216u);
    return select((w.t - kn.x) + (w.t_lo - kn.y), even, w.even);
}

// The knot span s (k <= s <= n, u_s <= t < u_(s+1)), or at the end of the
// domain the last non-empty span: `sphspline::bspline::find_span`.
//
// With `bounded`, the host has bounded the span to [s_lo, s_hi] (the spans
// of both ends of the sample's block; spans do not decrease along a curve):
// the answer is the largest s there with u_s <= t. Otherwise the bounds are
// [k, n], and at the end of the domain (t >= u_(n+1)) the answer is the
// largest s with u_s < u_(n+1) (a non-empty span), at least k. One binary
// search serves all three.
fn find_span(desc: CurveDesc, w: Where, bounded: bool, s_lo: u32, s_hi: u32) -> u32 {
    let base = desc.knot_offset;
    let k = select(desc.degree, DEGREE, DEGREE > 0u);
    let n = desc.point_count - 1u;
    let end = !bounded && knot_le(base + n + 1u, w);
    let u_end = knot_u(base + n + 1u);
    // Largest s in [lo - 1, hi - 1] with pred(s); pred(lo - 1) is known.
    var lo = select(k, s_lo, bounded) + 1u;
    var hi = select(n, s_hi, bounded) + 1u;
    while lo < hi {
        let mid = lo + (hi - lo) / 2u;
        let pred = select(knot_le(base + mid, w), any(knot_u(base + mid) != u_end), end);
        if pred {
            lo = mid + 1u;
        } else {
            hi = mid;
        }
    }
    return lo - 1u;
}

// Sets the support to the k + 1 control points p_(s-k)..p_s of span s and
// their basis values N_(s-k)..N_s, by Cox-de Boor (Piegl & Tiller A2.2, as
// `sphspline::bspline::basis_funs`). With d_m = t - u_(s-k+1+m), step j,
// term r uses left = t - u_(s+r+1-j) = d_(k+r-j) and
// right = u_(s+r+1) - t = -d_(k+r); their sum, a knot interval holding the
// span, is positive.
fn basis(desc: CurveDesc, s: u32, w: Where) {
    if DEGREE > 0u {
        basis_fixed(desc, s, w);
    } else {
        basis_any(desc, s, w);
    }
}

// Any degree k = desc.degree <= MAX_GPU_DEGREE.
fn basis_any(desc: CurveDesc, s: u32, w: Where) {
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

// Degree DEGREE, compiled in: the same recurrence with fixed trip counts
// (the inner loop runs to DEGREE, guarded by r < j, so that both loops
// unroll), and the control points read once.
fn basis_fixed(desc: CurveDesc, s: u32, w: Where) {
    var d: array<f32, 30>;
    let first = desc.knot_offset + s + 1u - DEGREE;
    for (var m = 0u; m < 2u * DEGREE; m++) {
        d[m] = knot_diff(first + m, w);
    }
    var n: array<f32, 16>;
    n[0] = 1.0;
    for (var j = 1u; j <= DEGREE; j++) {
        var saved = 0.0;
        for (var r = 0u; r < DEGREE; r++) {
            if r < j {
                let right = -d[DEGREE + r];
                let left = d[DEGREE + r - j];
                let temp = n[r] / (right + left);
                n[r] = saved + right * temp;
                saved = left * temp;
            }
        }
        n[j] = saved;
    }
    support_first = desc.point_offset + s - DEGREE;
    support_len = DEGREE + 1u;
    for (var a = 0u; a <= DEGREE; a++) {
        support_weights[a] = n[a];
        support_points[a] = points[support_first + a];
    }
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
    var blk: EvenBlock;
    if i < params.even_total {
        blk = blocks[i / EVEN_BLOCK];
        c = find_curve(i, blk.curve_lo, blk.curve_hi);
        let j = i - curves[c].even_offset;
        let table = curves[c].even_table;
        if table == 0u {
            w = Where(true, j, 0.0, 0.0);
        } else {
            // The host uploaded this curve's parameters: search and weigh
            // as for an explicit pair.
            let pair = pairs[table - 1u + j];
            w = Where(false, 0u, pair.t_hi, pair.t_lo);
        }
    } else {
        let pair = pairs[i - params.even_total];
        c = pair.curve;
        w = Where(false, 0u, pair.t_hi, pair.t_lo);
    }
    let desc = curves[c];
    // The span bounds hold when the block lies on one curve.
    let bounded = w.even && blk.curve_lo == blk.curve_hi;
    let s = find_span(desc, w, bounded, blk.span_lo, blk.span_hi);
    basis(desc, s, w);

    var m = vec4<f32>(0.0);
    for (var a = 0u; a < support_count(); a++) {
        m += support_weights[a] * support_point(a);
    }
    let q0 = mean_start(m);
    var ok = dot(q0, q0) > 0.0;
    for (var a = 0u; a < support_count(); a++) {
        ok = ok && (support_weights[a] == 0.0 || mean_check(q0, support_point(a)));
    }
    if !ok {
        write_undecided(local);
        return;
    }
    write_sample(local, solve(q0, desc.dim));
}
