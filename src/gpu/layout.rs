//! The `#[repr(C)]` + `Pod` structs the GPU kernels read and write, each
//! naming its WGSL twin in `shaders/layout.wgsl` (the twins of
//! [`crate::batch`]'s structs live there), and their sizes for the naga check
//! in `tests/shaders.rs`.

use super::*;

/// Every struct the kernels share with the host: `(WGSL name, size_of the
/// Rust twin)`. tests/shaders.rs checks these against naga's layouter.
pub fn shader_struct_sizes() -> [(&'static str, usize); 7] {
    use std::mem::size_of;
    [
        ("CurveDesc", size_of::<CurveDesc>()),
        ("AverageDesc", size_of::<AverageDesc>()),
        ("SamplePair", size_of::<GpuSamplePair>()),
        ("Knot", size_of::<GpuKnot>()),
        ("OutSample", size_of::<GpuSample>()),
        ("Params", size_of::<GpuChunkParams>()),
        ("EvenBlock", size_of::<GpuEvenBlock>()),
    ]
}

/// The structs of the `f64` polish module (`shaders/polish.wgsl`):
/// `(WGSL name, size_of the Rust twin)`.
pub fn polish_struct_sizes() -> [(&'static str, usize); 3] {
    use std::mem::size_of;
    [
        ("PolishItem", size_of::<GpuPolishItem>()),
        ("PolishParams", size_of::<GpuPolishParams>()),
        ("OutSample", size_of::<GpuSample>()),
    ]
}

/// One sample's support for the `f64` polish: its points (indices into the
/// batch's `f64` points) and weights (indices into the polish weights).
/// WGSL twin: `PolishItem` in `shaders/polish.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Pod, Zeroable)]
pub struct GpuPolishItem {
    /// First point.
    pub point_offset: u32,
    /// Number of points (and weights).
    pub point_count: u32,
    /// First weight.
    pub weight_offset: u32,
    /// 3 (`S^2`) or 4 (`S^3`).
    pub dim: u32,
}

/// Per-chunk parameters of the polish. WGSL twin: `PolishParams` in
/// `shaders/polish.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuPolishParams {
    /// Samples in the chunk.
    pub chunk_count: u32,
    /// Invocations per dispatch row.
    pub row_width: u32,
    /// The CPU's residual tolerance (radians).
    pub tolerance: f64,
}

/// An explicit sample as uploaded: [`crate::batch::SamplePair`] with
/// `t - lo` (`lo` the curve's domain start) as a pair of `f32` like the
/// knots (`t_hi + t_lo` carries about 48 bits), so that the differences
/// `t - u` of the basis are as accurate as for evenly spaced samples,
/// whatever the magnitude of `t`. Also the entries of the parameter tables
/// ([`PreparedCurves::pairs`](super::PreparedCurves)). WGSL twin:
/// `SamplePair` in `shaders/layout.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuSamplePair {
    /// Index of the curve.
    pub curve: u32,
    /// `t - lo`, rounded to `f32`...
    pub t_hi: f32,
    /// ...and the rest, `t - lo - t_hi` rounded to `f32`.
    pub t_lo: f32,
}

/// One knot as uploaded, prepared in `f64` so that the kernel can form the
/// differences `t - u` the basis needs to full `f32` relative accuracy
/// (rounding `t` and `u` to `f32` first would cost `|t| 2^-24`, which on a
/// knot vector of many short spans is a sizeable part of a span).
/// WGSL twin: `Knot` in `shaders/layout.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuKnot {
    /// The knot relative to the curve's domain start, `u - lo`, rounded to
    /// `f32`...
    pub u_hi: f32,
    /// ...and the rest, `u - lo - u_hi` rounded to `f32`.
    pub u_lo: f32,
    /// The knot in the curve's sample-index units,
    /// `x = (u - lo) / (hi - lo) * (even_count - 1)` (exactly `j` when the
    /// knot is the parameter of evenly spaced sample `j`), rounded to `f32`...
    pub x_hi: f32,
    /// ...and the rest.
    pub x_lo: f32,
    /// First evenly spaced sample `j` of the curve with `u <= t_j`, using
    /// [`even_param`] (`even_count` if none): the span search of evenly
    /// spaced samples compares integers and agrees with the CPU exactly.
    pub first_even: u32,
    /// Padding to 32 bytes; always 0.
    pub _pad: [u32; 3],
}

/// Search bounds for one block of [`EVEN_BLOCK`] evenly spaced samples
/// (output indices `EVEN_BLOCK b ..`, the last block possibly short), derived
/// on the host from the batch ([`even_blocks`]): a GPU-only table of 16 bytes
/// per 64 samples, not part of the batch layout. With it the kernel finds a
/// sample's curve and knot span in a step or none instead of two binary
/// searches. WGSL twin: `EvenBlock` in `shaders/layout.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Pod, Zeroable)]
pub struct GpuEvenBlock {
    /// Curve of the block's first sample (the last curve whose
    /// `even_offset` is at most the sample index, as [`CurveBatch::sample`]).
    pub curve_lo: u32,
    /// Curve of the block's last sample.
    pub curve_hi: u32,
    /// When `curve_lo == curve_hi`: the knot span of the first sample (as the
    /// kernel's and the CPU's `find_span` choose it); 0 otherwise.
    pub span_lo: u32,
    /// ...and of the last sample.
    pub span_hi: u32,
}

/// One output sample as the kernels write it. WGSL twin: `OutSample`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuSample {
    /// The point (`w = 0` on `S^2`); zeros unless decided on the GPU.
    pub point: [f32; 4],
    /// A [`Status`] code or [`STATUS_UNDECIDED`].
    pub status: u32,
    /// Iterations taken.
    pub iterations: u32,
}

/// Per-chunk uniform parameters. WGSL twin: `Params` in `shaders/layout.wgsl`
/// (whose comments describe each field).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuChunkParams {
    /// Output index of the chunk's first sample.
    pub chunk_base: u32,
    /// Samples in the chunk.
    pub chunk_count: u32,
    /// Invocations per dispatch row.
    pub row_width: u32,
    /// Curves: number of evenly spaced samples; averages: 0.
    pub even_total: u32,
    /// Number of curves or point sets.
    pub desc_count: u32,
    /// Iteration cap per sample.
    pub max_iterations: u32,
    /// Residual tolerance (radians).
    pub tolerance: f32,
    /// `FLAG_*` bits.
    pub flags: u32,
}
