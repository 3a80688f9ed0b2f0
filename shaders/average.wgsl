// average.wgsl: one invocation per point set of an `AverageBatch`.
//
// Set i (i = chunk_base + x + y * row_width for invocation (x, y)) is the
// spherical weighted average of points[o..o + n] with weights[o..o + n]
// (normalised to sum 1 on the host, rounded to f32 on upload).
//
// CPU twin: `sphspline::cpu::evaluate_average_set` (f64), which the host also
// runs for every set this kernel leaves UNDECIDED: sets of more than
// MAX_GPU_SET_POINTS points, sets the cheap hemisphere test does not settle,
// and sets whose loops were cut (`loops_cut`).

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> sets: array<AverageDesc>;
@group(0) @binding(2) var<storage, read> points: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> weights: array<f32>;
@group(0) @binding(4) var<storage, read_write> samples: array<OutSample>;

// The current set: points[set_first..set_end].
var<private> set_first: u32;
var<private> set_end: u32;

fn gradient(q: vec4<f32>, dim: u32) -> Eval {
    let fr = make_frame(q);
    var acc = new_accum();
    var a = set_first;
    while a < set_end {
        let w = weights[a];
        if w != 0.0 {
            accumulate(&acc, fr, points[a], w);
        }
        a++;
    }
    loops_cut = loops_cut || a != set_end;
    return finish_eval(acc, fr, dim);
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn average_main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let local = gid.x + gid.y * params.row_width;
    if local >= params.chunk_count {
        return;
    }
    let i = params.chunk_base + local;
    let desc = sets[i];
    if desc.point_count > MAX_GPU_SET_POINTS {
        write_undecided(local);
        return;
    }
    set_first = desc.point_offset;
    set_end = desc.point_offset + desc.point_count;

    var m = vec4<f32>(0.0);
    var a = set_first;
    while a < set_end {
        m += weights[a] * points[a];
        a++;
    }
    let q0 = mean_start(m);
    var ok = a == set_end && dot(q0, q0) > 0.0;
    a = set_first;
    while a < set_end {
        if weights[a] != 0.0 && !mean_check(q0, points[a]) {
            ok = false;
        }
        a++;
    }
    // A check cut short proves nothing.
    if !ok || a != set_end {
        write_undecided(local);
        return;
    }
    write_sample(local, solve(q0, desc.dim));
}
