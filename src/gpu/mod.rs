//! The GPU engine: evaluates a [`CurveBatch`] or an [`AverageBatch`] with
//! WGSL compute kernels (wgpu), in `f32`, to within `1e-6` rad of the CPU
//! engine's `f64` answers.
//!
//! # Pipeline
//! A [`GpuEngine`] is created once (instance, adapter, device, queue, both
//! compute pipelines) and reused for every batch. Per batch, the inputs are
//! uploaded once (control points as `vec4<f32>`, knots in the [`GpuKnot`]
//! form, pairs with `t` as `f32`); the output is produced chunk by chunk
//! ([`crate::chunking`]): write the chunk's [`GpuChunkParams`], dispatch,
//! wait, copy to a staging buffer, map, read, then hand the chunk to the
//! caller ([`GpuEngine::evaluate_curves_streaming`]).
//!
//! # Files
//! - `device.rs`: adapter choice, opening the device (or taking the
//!   caller's, [`GpuEngine::from_device`]), error scopes and health;
//! - `kernels.rs`: the WGSL assembled from `shaders/`, bind group layouts,
//!   the pipelines per variant;
//! - `layout.rs`: the `Pod` twins of the WGSL structs;
//! - `prepare.rs`: knots and even-sample blocks for the kernels, checks;
//! - `dispatch.rs`: buffers, one dispatch per chunk, read-back, widening,
//!   undecided samples decided on the CPU.
//!
//! # Kernels (`shaders/`)
//! - `layout.wgsl`: the WGSL twins of the structs here and in
//!   [`crate::batch`], and the `STATUS_*` codes;
//! - `math.wgsl`: `atan2`, `sin`, `cos`, `sin(x)/x` as range reduction plus
//!   fdlibm's minimax polynomials (the built-ins are not accurate enough on
//!   every adapter);
//! - `sphere.wgsl`: the log map, the exponential map, the A1 and Newton (A2)
//!   iterations and their stopping rule, mirroring [`crate::average`](mod@crate::average);
//! - `curve.wgsl`: per sample, the curve and the knot span (evenly spaced
//!   samples: within the bounds of a small host-derived table, one
//!   [`GpuEvenBlock`] per [`EVEN_BLOCK`] samples, so a step or none; explicit
//!   pairs: binary search), the parameter (from the sample index, never
//!   uploaded), the `degree + 1` Cox-de Boor weights, then the average;
//! - `average.wgsl`: per point set, the average;
//! - `math64.wgsl`, `polish.wgsl` ([`Precision::F64`]): the crate's own
//!   `f64` `atan2`, `sin`, `cos`, and a second pass in the same submission
//!   that takes each converged `f32` answer through `f64` Newton steps over
//!   the sample's support (basis weights computed on the host with the CPU's
//!   `find_span`/`basis_funs`), to the CPU's stopping rule; what it cannot
//!   finish goes to the CPU. Needs `SHADER_F64`.
//!
//! # Pipelines
//! Each kernel is compiled per pipeline-overridable constants: `NEWTON`
//! (A1 or A2) and, for curves, `DEGREE` (the one degree of every curve of
//! the batch, up to 7, or 0 for any). On lavapipe (Mesa 22) every `if` runs
//! both sides under a lane mask, so a runtime A1/A2 flag made A1 pay for the
//! Hessian, and a runtime degree kept the basis in memory; with both
//! compiled in, loops unroll and the support lives in registers. Pipelines
//! are compiled on first use and cached (tens of milliseconds each).
//!
//! # Deciding hard samples on the CPU
//! A kernel decides a sample itself only when the normalised Euclidean mean
//! `q0` of its points has `q0 . p > 1e-3` for every point of non-zero
//! weight, which proves an open hemisphere exists. Otherwise it writes the
//! GPU-only status [`STATUS_UNDECIDED`], and the host re-evaluates the sample
//! with [`crate::cpu::evaluate_sample`] (Wolfe's algorithm decides the
//! hemisphere exactly, A2 in `f64` gives the point). Output holds only
//! [`Status`] values.
//!
//! # Precision
//! Control points and weights are rounded to `f32` (`6e-8` relative). The
//! parameter is never formed in `f32`: the kernels compute the differences
//! `t - u_i` that the basis needs from `f32` pairs prepared in `f64` (see
//! [`GpuKnot`]), accurate to the rounding of the difference itself, so the
//! weights are accurate to a few ulp even on long knot vectors. Explicit
//! pairs carry `t` as an `f32` pair too (`t_hi + t_lo`, about 48 bits, see
//! [`GpuSamplePair`]), so the GPU answers for `t` itself, not for `t`
//! rounded to `f32` (on a domain near `t = 1000` that rounding alone would
//! move samples by up to `1.5e-2` rad; tests/gpu.rs). Knots and parameters
//! are uploaded relative to their curve's domain start, so the magnitude of
//! the knots does not matter (keyframes at Unix times in milliseconds are
//! as accurate as at 0). Evenly spaced samples are computed from their
//! index, except on curves where the `f64` parameters `t_j` the CPU
//! evaluates (and the output reports) are not the exact grid points to
//! `f32` accuracy ([`even_grid_holds`]): their parameters are uploaded.
//! Measured on lavapipe (tests/gpu.rs): at most `1.9e-7` rad from the CPU
//! on 10^5 samples of random curves on `S^2` and `S^3` (degrees 1 to 5, 2 to
//! 16 control points up to 90 degrees apart, random clamped and unclamped
//! knots), and with control points up to 160 degrees apart `2.3e-7` rad with
//! A2 (`5.9e-7` with A1, whose error is about `tolerance / lambda_min(H)`);
//! the floor is the rounding of the inputs to `f32`. With
//! [`Precision::F64`], at most `5.0e-16` rad from the CPU on curves and
//! averages with spreads to 90 degrees and clusters down to `1e-8` rad
//! (tests/gpu.rs, `gpu_f64_precision_matches_cpu_to_1e_15`).
//!
//! Inputs the `f32` kernels cannot represent (knots beyond the `f32` range
//! or not resolved by their `(hi, lo)` pairs, explicit parameters likewise
//! against their span) are refused
//! ([`check_representable`]); [`Backend::Auto`](crate::Backend::Auto) hands
//! such batches to the CPU.

use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};

use bytemuck::{Pod, Zeroable};
use rayon::prelude::*;

use crate::batch::{
    even_param, AverageBatch, AverageDesc, BatchOutput, CurveBatch, CurveDesc, Status,
};
use crate::chunking::{check_input, plan_chunks, Chunk, ChunkLimits};
use crate::cpu;
use crate::error::{Error, Result};
use crate::iteration::{check_tolerance, Algorithm, Iteration, Precision};

mod device;
mod dispatch;
mod kernels;
mod layout;
mod prepare;

// Used by the tests and benches; unused in the library itself.
#[allow(unused_imports)]
use device::*;
#[allow(unused_imports)]
pub use device::{compute_instance, enumerate_adapters};
#[allow(unused_imports)]
use kernels::*;
#[allow(unused_imports)]
pub use kernels::{
    f64_shader_sources, kernel_bindings, shader_sources, BindingKind, AVERAGE_SHADER, CURVE_SHADER,
    MATH64_SHADER, MATH_SHADER, POLISH_SHADER,
};
pub use layout::*;
#[allow(unused_imports)]
use prepare::*;
#[allow(unused_imports)]
pub use prepare::{
    check_representable, even_blocks, even_grid_holds, prepare_curves, PreparedCurves,
    KNOT_RESOLUTION,
};

/// Invocations per workgroup. WGSL twin: `WORKGROUP_SIZE` in `shaders/layout.wgsl`.
pub const WORKGROUP_SIZE: u32 = 64;

/// Evenly spaced samples per entry of the curve kernel's block table
/// ([`GpuEvenBlock`]). WGSL twin: `EVEN_BLOCK` in `shaders/layout.wgsl`.
pub const EVEN_BLOCK: u32 = 64;

/// Highest curve degree the GPU kernel supports (it keeps the `degree + 1`
/// weights and `2 degree` knot differences in fixed-size arrays). WGSL twin:
/// `MAX_GPU_DEGREE` in `shaders/layout.wgsl`.
pub const MAX_GPU_DEGREE: u32 = 15;

/// GPU-only status code: the cheap hemisphere test failed and the host
/// decides the sample on the CPU. WGSL twin: `STATUS_UNDECIDED`.
pub const STATUS_UNDECIDED: u32 = 3;

/// Bit of [`GpuChunkParams::flags`] selecting Newton (A2) steps. WGSL twin:
/// `FLAG_NEWTON`.
pub const FLAG_NEWTON: u32 = 1;

/// Default residual tolerance of the `f32` kernels (radians): `|g|` at most
/// `1e-7`, which leaves the answer within about `2e-7` rad of the exact
/// average (the error is about `|g| / lambda_min(H)`, plus the rounding of the
/// inputs to `f32`).
///
/// In `f32`, `|g|` is itself blurred by rounding (a few `1e-8` to a few
/// `1e-7`, growing with the spread of the points), so the kernels also stop,
/// as converged, when a step fails to lower `|g|` once it is below
/// `max(NOISE_FLOOR_FACTOR * tolerance, 1e-6)` (the CPU's rule,
/// `average::NOISE_FLOOR_FACTOR`, with an `f32` floor:
/// `F32_RESIDUAL_FLOOR` in `shaders/sphere.wgsl`). Tighter tolerances than
/// `3e-8` buy nothing measurable.
pub const DEFAULT_GPU_TOLERANCE: f32 = 1e-7;

/// Smallest Cholesky pivot the `f32` kernels accept before falling back to
/// an A1 step (the CPU's `f64` solver uses `1e-12`; see `MIN_PIVOT` in
/// `shaders/sphere.wgsl` for why they differ). WGSL twin: `MIN_PIVOT`.
pub const MIN_PIVOT_F32: f32 = 1e-6;

/// Most points of one set that the average kernel averages itself: larger
/// sets come back undecided and are averaged on the CPU in `f64` (counted
/// in [`BatchOutput::cpu_decided`]). One invocation walks its set a few
/// times per iteration, so both the drift of `f32` sums over many terms and
/// the drivers' bounds on the loop iterations of one invocation (Mesa's
/// llvmpipe stops every loop after 65,535 iterations in all, silently) grow
/// with the set. WGSL twin: `MAX_GPU_SET_POINTS` in `shaders/layout.wgsl`.
pub const MAX_GPU_SET_POINTS: u32 = 1024;

/// Cheap hemisphere test margin of the kernels (`q0 . p > margin` for every
/// point of non-zero weight decides the sample on the GPU). WGSL twin:
/// `HEMISPHERE_MARGIN` in `shaders/sphere.wgsl`.
pub const HEMISPHERE_MARGIN: f32 = 1e-3;

/// The `f32` rounding floor of the residual below which a stalled step
/// counts as converged. WGSL twin: `F32_RESIDUAL_FLOOR`.
pub const F32_RESIDUAL_FLOOR: f32 = 1e-6;

/// Most `f64` Newton steps the polish takes (Precision::F64) before
/// handing the sample to the CPU. WGSL twin: `POLISH_MAX_STEPS` in
/// `shaders/polish.wgsl`.
pub const POLISH_MAX_STEPS: u32 = 4;

/// Longest `f64` polish step (radians); a longer one hands the sample to the
/// CPU. WGSL twin: `POLISH_MAX_STEP`.
pub const POLISH_MAX_STEP: f64 = 1e-3;

/// Default iteration cap of the GPU kernels.
pub const DEFAULT_GPU_MAX_ITERATIONS: u32 = 256;

/// Default bound on one wait for the device (a compute pass or a read-back).
pub const DEFAULT_TIMEOUT: Duration = Duration::from_secs(120);

/// Environment variable choosing an adapter: a case-insensitive substring of
/// the adapter's name (as listed by [`enumerate_adapters`]).
pub use crate::policy::ADAPTER_ENV;

/// Knobs of the GPU kernels: an [`Iteration`] in the kernels' terms
/// ([`GpuParams::from`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpuParams {
    /// The iteration the kernels run: [`Algorithm::A2`] (Newton, safeguarded
    /// by A1; about 1 to 1.3 iterations per sample from the Euclidean mean)
    /// or [`Algorithm::A1`] (cheaper iterations, about 3.4 per sample, and a
    /// little less accurate where the points are widely spread, since its
    /// error is about `tolerance / lambda_min(H)`).
    pub algorithm: Algorithm,
    /// Iteration cap per sample (at least 1); a sample that reaches it is
    /// [`Status::NotConverged`] with its last iterate.
    pub max_iterations: u32,
    /// Stop when `|sum_i w_i log_q(p_i)| <= tolerance` (radians, positive).
    pub tolerance: f32,
    /// [`Precision::F64`]: polish every converged answer in `f64`
    /// (`shaders/polish.wgsl`; needs `SHADER_F64`).
    pub precision: Precision,
    /// The polish's tolerance (the CPU's, radians, positive).
    pub tolerance_f64: f64,
}

impl Default for GpuParams {
    fn default() -> Self {
        GpuParams {
            algorithm: Algorithm::A2,
            max_iterations: DEFAULT_GPU_MAX_ITERATIONS,
            tolerance: DEFAULT_GPU_TOLERANCE,
            precision: Precision::F32,
            tolerance_f64: crate::iteration::DEFAULT_TOLERANCE,
        }
    }
}

impl From<&Iteration> for GpuParams {
    /// The kernels' parameters for `it`: the tolerance in `f32`, no tighter
    /// than [`DEFAULT_GPU_TOLERANCE`] (the GPU is asked no more than `f32`
    /// gives), the cap saturated to `u32`, the polish at `it`'s tolerance.
    fn from(it: &Iteration) -> Self {
        GpuParams {
            algorithm: it.algorithm,
            max_iterations: u32::try_from(it.max_iterations).unwrap_or(u32::MAX),
            tolerance: (it.tolerance as f32).max(DEFAULT_GPU_TOLERANCE),
            precision: it.precision,
            tolerance_f64: it.tolerance,
        }
    }
}

impl GpuParams {
    /// Checks parameters made by hand (those [`From`] an [`Iteration`] are
    /// checked with it).
    fn check(&self) -> Result<()> {
        check_tolerance("GPU tolerance", f64::from(self.tolerance))?;
        if self.max_iterations == 0 {
            return Err(Error::InvalidParameter(
                "GPU max_iterations must be at least 1".into(),
            ));
        }
        check_tolerance("GPU f64 tolerance", self.tolerance_f64)
    }

    /// The iteration of samples the host decides on the CPU: `f64`
    /// tolerance and A2, under the same iteration cap.
    fn cpu(&self) -> Iteration {
        Iteration {
            max_iterations: self.max_iterations as usize,
            tolerance: self.tolerance_f64,
            ..Iteration::default()
        }
    }
}

/// Where the time of one streamed batch went.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct GpuTimings {
    /// Preparing and uploading the inputs, allocating the output and staging
    /// buffers, until the device holds them.
    pub upload: Duration,
    /// The compute passes alone (submit to completion), summed over chunks.
    pub compute: Duration,
    /// Copying, mapping and reading the outputs, widening them to `f64` and
    /// deciding undecided samples on the CPU, summed over chunks (the
    /// caller's sink is not included).
    pub readback: Duration,
    /// Number of chunks.
    pub chunks: usize,
    /// The compute passes as the device's own clock measured them
    /// (timestamp queries around each pass, the f64 polish included),
    /// summed over chunks: compute alone, without submission, waiting or
    /// transfers. `None` where the adapter lacks `TIMESTAMP_QUERY`.
    pub device_compute: Option<Duration>,
}

/// What the device's callbacks have reported (they may run on any thread).
#[derive(Debug, Default)]
struct Health {
    lost: Mutex<Option<String>>,
    uncaptured: Mutex<Vec<String>>,
}

/// Which pipeline of a kernel: the values of its pipeline-overridable
/// constants (`NEWTON` in `shaders/sphere.wgsl`, `DEGREE` in
/// `shaders/curve.wgsl`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Variant {
    /// Newton (A2) steps rather than A1 steps.
    newton: bool,
    /// Curves: the degree every curve of the batch has, compiled in (fixed
    /// trip counts, basis and control points in registers), or 0 for any
    /// degree (read per curve). Averages: 0.
    degree: u32,
}

/// A shader module, its bind group layout, and the pipelines built on them,
/// one per [`Variant`] asked for so far (compiled on first use: tens of
/// milliseconds each on lavapipe).
#[derive(Debug)]
struct Kernel {
    name: &'static str,
    entry: &'static str,
    module: wgpu::ShaderModule,
    layout: wgpu::BindGroupLayout,
    pipeline_layout: wgpu::PipelineLayout,
    pipelines: Mutex<Vec<(Variant, wgpu::ComputePipeline)>>,
}

/// Highest degree that gets a pipeline of its own (`DEGREE` compiled in);
/// batches with higher or mixed degrees run the any-degree pipeline.
const MAX_SPECIALISED_DEGREE: u32 = 7;

/// The buffers one batch writes and reads back: output, staging, uniform.
struct Io {
    output: wgpu::Buffer,
    staging: wgpu::Buffer,
    params: wgpu::Buffer,
    /// Where the device has `TIMESTAMP_QUERY`: four timestamps (begin and
    /// end of the f32 pass and of the polish pass), their resolve buffer and
    /// its staging buffer.
    timestamps: Option<(wgpu::QuerySet, wgpu::Buffer, wgpu::Buffer)>,
}

/// The GPU batch engine. See the module docs.
#[derive(Debug)]
pub struct GpuEngine {
    /// The instance and adapter, when the engine opened the device itself
    /// (kept alive with it); `None` for a caller's device.
    _owned: Option<(wgpu::Instance, wgpu::Adapter)>,
    info: wgpu::AdapterInfo,
    device: wgpu::Device,
    queue: wgpu::Queue,
    curve: Kernel,
    average: Kernel,
    /// The `f64` polish, when the device has `SHADER_F64`.
    polish: Option<Kernel>,
    chunk_limits: ChunkLimits,
    poison: bool,
    timeout: Duration,
    health: Arc<Health>,
}

/// Whether a GPU test must fail rather than skip without an adapter: the
/// environment variable `CI` is set to anything non-empty (CI systems set
/// `CI=true`, `CI=1`, `CI=yes`...; CI installs lavapipe, so a skip there
/// would hide a broken setup).
#[doc(hidden)]
pub fn gpu_required_for_tests() -> bool {
    std::env::var_os("CI").is_some_and(|v| !v.is_empty())
}

/// Reports that the running test skips for lack of a GPU adapter (`why`),
/// or fails it when [`gpu_required_for_tests`]. The note goes straight to
/// the process's standard error, past the test harness's capture, so that
/// it shows in the output of a passing run, with the test's name.
#[doc(hidden)]
pub fn skip_gpu_test(why: &str) {
    let test = std::thread::current()
        .name()
        .unwrap_or("a GPU test")
        .to_string();
    if gpu_required_for_tests() {
        panic!(
            "{test}: CI is set but no GPU adapter is available ({why}); install \
             mesa-vulkan-drivers (lavapipe)"
        );
    }
    use std::io::Write;
    let _ = writeln!(
        std::io::stderr().lock(),
        "SKIPPED {test}: no GPU adapter ({why}); set CI to make this a failure"
    );
}

/// The engine for a GPU test, or `None` (after [`skip_gpu_test`] said so)
/// when the machine has no adapter; under CI a missing adapter fails the
/// test instead. Any other error creating the engine fails the test.
#[doc(hidden)]
pub fn engine_for_tests() -> Option<GpuEngine> {
    match GpuEngine::new() {
        Ok(engine) => Some(engine),
        Err(Error::NoAdapter(why)) => {
            skip_gpu_test(&why);
            None
        }
        Err(e) => panic!("creating the GPU engine failed: {e}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gpu_knot_thresholds_match_even_param() {
        // Knots at, between and outside the sample parameters.
        let (lo, hi) = (0.1, 0.7);
        for count in [0u32, 1, 2, 5, 7, 1000] {
            for u in [-0.5, 0.1, 0.25, 0.1 + 0.6 / 3.0, 0.4, 0.7, 0.9] {
                let k = gpu_knot(u, lo, hi, count);
                for j in 0..count {
                    let t = even_param((lo, hi), j as usize, count);
                    assert_eq!(j >= k.first_even, u <= t, "u={u} count={count} j={j}");
                }
                assert!(k.first_even <= count);
            }
        }
    }

    #[test]
    fn gpu_knot_sample_coordinates_are_exact_at_samples() {
        let (lo, hi) = (0.0, 3.0);
        let count = 7; // t_j = j / 2
        for j in 0..count {
            let u = even_param((lo, hi), j as usize, count);
            let k = gpu_knot(u, lo, hi, count);
            assert_eq!((k.x_hi, k.x_lo), (j as f32, 0.0));
        }
        let k = gpu_knot(1.0 / 3.0, lo, hi, count);
        let x = k.x_hi as f64 + k.x_lo as f64;
        assert!((x - 2.0 / 9.0 * 3.0).abs() < 1e-14, "{x}");
        let (h, l) = split(0.1);
        assert!((h as f64 + l as f64 - 0.1).abs() < 1e-16);
    }

    #[test]
    fn prepare_curves_rejects_high_degree_and_bad_pairs() {
        let pts: Vec<[f64; 3]> = (0..20).map(|i| [1.0, i as f64 * 0.01, 0.0]).collect();
        let mut b = CurveBatch::new();
        b.push_curve(&pts, 15, None, 3).unwrap();
        assert!(prepare_curves(&b).is_ok());
        b.push_curve(&pts, 16, None, 3).unwrap();
        let e = prepare_curves(&b).unwrap_err();
        assert!(
            matches!(&e, Error::InvalidParameter(m) if m.contains("curve 1") && m.contains("16")),
            "{e}"
        );
        let mut b = CurveBatch::new();
        b.push_curve(&pts[..4], 3, None, 3).unwrap();
        b.pairs.push(crate::batch::SamplePair { curve: 3, t: 0.5 });
        assert!(matches!(
            prepare_curves(&b),
            Err(Error::InvalidParameter(_))
        ));
    }

    /// Issue 14 item 6, issue 23 item 1: what the f32 kernels cannot
    /// represent is refused with the curve, the knot (or pair) and the
    /// reason; the knots' magnitude alone is not a reason.
    #[test]
    fn check_representable_refuses_what_f32_cannot_hold() {
        let pts: Vec<[f64; 3]> = (0..4).map(|i| [1.0, i as f64 * 0.3, 0.1]).collect();
        let batch = |knots: &[f64], pairs: &[f64]| {
            let mut b = CurveBatch::new();
            b.push_curve(&pts, 2, Some(knots.to_vec()), 9).unwrap();
            for &t in pairs {
                b.push_sample(0, t).unwrap();
            }
            b
        };
        // Ordinary knots, also scaled: fine.
        for s in [1.0, 1e-20, 1e6, 1e30] {
            let k: Vec<f64> = [0.0, 0.0, 0.0, 0.5, 1.0, 1.0, 1.0]
                .iter()
                .map(|u| u * s)
                .collect();
            assert!(
                check_representable(&batch(&k, &[0.3 * s])).is_ok(),
                "scale {s}"
            );
        }
        // Beyond the f32 range (the 1e39: samples 0.14 rad off):
        // knot 3 is 5e38 past the domain start.
        let k = [1e39, 1e39, 1e39, 1.5e39, 2e39, 2e39, 2e39];
        let e = check_representable(&batch(&k, &[]))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("curve 0, knot 3") && e.contains("f32 range"),
            "{e}"
        );
        // A curve 1e17 times longer than its shortest interval: the (hi, lo)
        // pair carries about 48 bits, not resolved.
        let k = [0.0, 0.0, 0.0, 1e-9, 1e8 + 0.3, 1e8 + 0.3, 1e8 + 0.3];
        let e = check_representable(&batch(&k, &[]))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("curve 0, knot 4") && e.contains("not resolved in f32 against"),
            "{e}"
        );
        // Spans of 0.1 and pairs at 1e12 (issue 23: Unix times in
        // milliseconds): resolved, since knots and parameters go up relative
        // to the domain start; the evenly spaced parameters (rounded to
        // ulp(1e12) = 1.2e-4 in f64) go up as a table.
        let k = [
            1e12,
            1e12,
            1e12,
            1e12 + 0.1,
            1e12 + 0.2,
            1e12 + 0.2,
            1e12 + 0.2,
        ];
        let b = batch(&k, &[1e12 + 0.15, 1e12 + 0.05]);
        assert!(check_representable(&b).is_ok());
        assert!(!even_grid_holds((1e12, 1e12 + 0.2), 0.1));
        let p = prepare_curves(&b).unwrap();
        assert_eq!(p.curves[0].even_table, 3, "after the 2 explicit pairs");
        assert_eq!(p.pairs.len(), 2 + 9);
        for (j, q) in p.pairs[2..].iter().enumerate() {
            let t = even_param((1e12, 1e12 + 0.2), j, 9);
            assert_eq!(q.t_hi as f64 + q.t_lo as f64, t - 1e12, "sample {j}");
        }
        // The pair carries t - lo exactly (t itself is 1e12 + 0.15 rounded).
        let q = p.pairs[0];
        assert_eq!(q.t_hi as f64 + q.t_lo as f64, (1e12 + 0.15) - 1e12);
        // Near 0 the grid holds and nothing is tabled.
        let k = [0.0, 0.0, 0.0, 0.1, 0.2, 0.2, 0.2];
        let p = prepare_curves(&batch(&k, &[])).unwrap();
        assert!(p.curves[0].even_table == 0 && p.pairs.is_empty());
        // prepare_curves, which every GPU evaluation runs, refuses alike.
        let k = [1e39, 1e39, 1e39, 1.5e39, 2e39, 2e39, 2e39];
        assert!(prepare_curves(&batch(&k, &[])).is_err());
    }

    #[test]
    fn gpu_params_check() {
        assert!(GpuParams::default().check().is_ok());
        let d = GpuParams::default();
        for p in [
            GpuParams {
                max_iterations: 0,
                ..d
            },
            GpuParams {
                tolerance: 0.0,
                ..d
            },
            GpuParams {
                tolerance: f32::NAN,
                ..d
            },
            GpuParams {
                tolerance_f64: -1.0,
                ..d
            },
        ] {
            assert!(matches!(p.check(), Err(Error::InvalidParameter(_))));
        }
    }
}
