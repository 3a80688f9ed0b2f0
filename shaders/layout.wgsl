// layout.wgsl: the batch layout as the GPU kernels see it.
//
// src/gpu.rs concatenates this file, math.wgsl, sphere.wgsl and one kernel
// (curve.wgsl or average.wgsl) into one module. Every struct here has a Rust
// twin of the same size (tests/shaders.rs checks the sizes naga computes
// against `std::mem::size_of`), and the constants mirror Rust constants of the
// same name.

// Invocations per workgroup. Rust twin: `sphspline::gpu::WORKGROUP_SIZE`.
const WORKGROUP_SIZE: u32 = 64u;

// Evenly spaced samples per entry of the curve kernel's block table.
// Rust twin: `sphspline::gpu::EVEN_BLOCK`.
const EVEN_BLOCK: u32 = 64u;

// Highest curve degree the curve kernel supports; the host rejects batches
// with a higher degree. Rust twin: `sphspline::gpu::MAX_GPU_DEGREE`.
const MAX_GPU_DEGREE: u32 = 15u;

// Most points of one set the average kernel averages itself; larger sets are
// written UNDECIDED and the host averages them on the CPU. One invocation
// walks its set several times per iteration: f32 sums of many terms drift
// (a sorted set of 40,000 points was 0.36 rad off), and drivers bound the
// loop iterations of one invocation (Mesa's llvmpipe stops every loop after
// 65,535 iterations in all, silently; see `loops_cut` in sphere.wgsl).
// Rust twin: `sphspline::gpu::MAX_GPU_SET_POINTS`.
const MAX_GPU_SET_POINTS: u32 = 1024u;

// Sample status codes. Rust twin: `sphspline::batch::Status` (0, 1, 2); code
// 3 is GPU-only: the cheap hemisphere test failed and the host decides the
// sample exactly on the CPU, so no UNDECIDED code survives into the output.
const STATUS_CONVERGED: u32 = 0u;
const STATUS_NOT_CONVERGED: u32 = 1u;
const STATUS_ILL_POSED: u32 = 2u;
const STATUS_UNDECIDED: u32 = 3u;

// Bit 0 of `Params.flags`: run Newton (A2) steps instead of plain A1 steps.
// Rust twin: `sphspline::gpu::FLAG_NEWTON`.
const FLAG_NEWTON: u32 = 1u;

// One curve of a batch. Rust twin: `sphspline::batch::CurveDesc`.
struct CurveDesc {
    point_offset: u32,
    point_count: u32,
    knot_offset: u32,
    degree: u32,
    dim: u32,
    even_offset: u32,
    even_count: u32,
    // 0, or 1 + the index in `pairs` of the first of this curve's evenly
    // spaced parameters, uploaded by the host where the sample-index grid
    // would not reproduce the CPU's f64 parameters (a domain far from 0
    // against its spans; `sphspline::gpu::even_grid_holds`).
    even_table: u32,
}

// One point set of an average batch. Rust twin: `sphspline::batch::AverageDesc`.
struct AverageDesc {
    point_offset: u32,
    point_count: u32,
    dim: u32,
    _pad: u32,
}

// One explicit sample request (or one entry of a curve's parameter table).
// Rust twin: `sphspline::gpu::GpuSamplePair` (from `sphspline::batch::SamplePair`).
struct SamplePair {
    curve: u32,
    // t - lo = t_hi + t_lo, lo the curve's domain start, as the host split
    // it (like the knots' u_hi, u_lo).
    t_hi: f32,
    t_lo: f32,
}

// One knot, prepared by the host in f64 (see `GpuKnot` in src/gpu/layout.rs):
// - `u_hi + u_lo` is u - lo (lo the curve's domain start) as a pair of f32
//   (about 48 bits), so that t - u is accurate to f32 rounding of the
//   difference for explicit pairs whatever the knots' magnitude;
// - `x_hi + x_lo` is the knot in sample-index coordinates of the curve's
//   evenly spaced samples, x = (u - lo) / (hi - lo) * (even_count - 1), so that
//   sample j sits at x = j exactly and j - x is accurate likewise;
// - `first_even` is the first evenly spaced sample index j with u <= t_j
//   (even_count if none), computed with the CPU's own `even_param`, so that
//   the GPU's knot-span search agrees with the CPU's exactly.
// Rust twin: `sphspline::gpu::GpuKnot`.
struct Knot {
    u_hi: f32,
    u_lo: f32,
    x_hi: f32,
    x_lo: f32,
    first_even: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

// Bounds for the evenly spaced samples EVEN_BLOCK b .. EVEN_BLOCK (b + 1) - 1
// (the last block may be short), derived by the host from the batch (a
// GPU-only table, not part of the batch layout): the curves of the block's
// first and last samples, and when they are the same curve the knot spans of
// those two samples (0 otherwise). Rust twin: `sphspline::gpu::GpuEvenBlock`.
struct EvenBlock {
    curve_lo: u32,
    curve_hi: u32,
    span_lo: u32,
    span_hi: u32,
}

// One output sample. `point` is on S^2 (w = 0) or S^3; all zeros unless the
// status is CONVERGED or NOT_CONVERGED. Rust twin: `sphspline::gpu::GpuSample`.
struct OutSample {
    point: array<f32, 4>,
    status: u32,
    iterations: u32,
}

// Per-chunk parameters (a uniform buffer rewritten before each chunk).
// Rust twin: `sphspline::gpu::GpuChunkParams`.
struct Params {
    // Output index of the chunk's first sample.
    chunk_base: u32,
    // Number of samples in the chunk.
    chunk_count: u32,
    // Invocations per dispatch row (dispatch_x * WORKGROUP_SIZE): the local
    // index of invocation (x, y) is x + y * row_width.
    row_width: u32,
    // Curves: number of evenly spaced samples (the pairs follow them).
    // Averages: unused (0).
    even_total: u32,
    // Number of curves (or point sets).
    desc_count: u32,
    // Iteration cap per sample.
    max_iterations: u32,
    // Stop when |g| = |sum_i w_i log_q(p_i)| <= tolerance (radians).
    tolerance: f32,
    // FLAG_* bits.
    flags: u32,
}
