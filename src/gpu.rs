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
//! - `average.wgsl`: per point set, the average.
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
//! pairs carry `t` as `f32`: the GPU answers for `t` rounded to `f32`.
//! Measured on lavapipe (tests/gpu.rs): at most `1.9e-7` rad from the CPU
//! on 10^5 samples of random curves on `S^2` and `S^3` (degrees 1 to 5, 2 to
//! 16 control points up to 90 degrees apart, random clamped and unclamped
//! knots), and with control points up to 160 degrees apart `2.3e-7` rad with
//! A2 (`5.9e-7` with A1, whose error is about `tolerance / lambda_min(H)`);
//! the floor is the rounding of the inputs to `f32`.

use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};

use bytemuck::{Pod, Zeroable};
use rayon::prelude::*;

use crate::average::Algorithm;
use crate::batch::{
    even_param, AverageBatch, AverageDesc, BatchOutput, CurveBatch, CurveDesc, Status,
};
use crate::chunking::{check_input, plan_chunks, Chunk, ChunkLimits};
use crate::cpu::{self, CpuParams};
use crate::error::{Error, Result};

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

/// Default iteration cap of the GPU kernels.
pub const DEFAULT_GPU_MAX_ITERATIONS: u32 = 256;

/// Default bound on one wait for the device (a compute pass or a read-back).
pub const DEFAULT_TIMEOUT: Duration = Duration::from_secs(120);

/// Environment variable choosing an adapter: a case-insensitive substring of
/// the adapter's name (as listed by [`enumerate_adapters`]).
pub const ADAPTER_ENV: &str = "SPHSPLINE_ADAPTER";

/// The curve kernel, as compiled: `layout.wgsl`, `math.wgsl`, `sphere.wgsl`
/// and `curve.wgsl`, in that order. Entry point `curve_main`.
pub const CURVE_SHADER: &str = concat!(
    include_str!("../shaders/layout.wgsl"),
    include_str!("../shaders/math.wgsl"),
    include_str!("../shaders/sphere.wgsl"),
    include_str!("../shaders/curve.wgsl"),
);

/// The averages kernel, as compiled. Entry point `average_main`.
pub const AVERAGE_SHADER: &str = concat!(
    include_str!("../shaders/layout.wgsl"),
    include_str!("../shaders/math.wgsl"),
    include_str!("../shaders/sphere.wgsl"),
    include_str!("../shaders/average.wgsl"),
);

/// `layout.wgsl` and `math.wgsl` alone, for tests that call the polynomial
/// functions from their own entry point.
pub const MATH_SHADER: &str = concat!(
    include_str!("../shaders/layout.wgsl"),
    include_str!("../shaders/math.wgsl"),
);

/// The complete shader modules: `(name, WGSL source, entry point)`.
pub fn shader_sources() -> [(&'static str, &'static str, &'static str); 2] {
    [
        ("curve", CURVE_SHADER, "curve_main"),
        ("average", AVERAGE_SHADER, "average_main"),
    ]
}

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

/// An explicit sample as uploaded: [`crate::batch::SamplePair`] with `t`
/// rounded to `f32`. WGSL twin: `SamplePair` in `shaders/layout.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuSamplePair {
    /// Index of the curve.
    pub curve: u32,
    /// Parameter, rounded to `f32`.
    pub t: f32,
}

/// One knot as uploaded, prepared in `f64` so that the kernel can form the
/// differences `t - u` the basis needs to full `f32` relative accuracy
/// (rounding `t` and `u` to `f32` first would cost `|t| 2^-24`, which on a
/// knot vector of many short spans is a sizeable part of a span).
/// WGSL twin: `Knot` in `shaders/layout.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuKnot {
    /// The knot `u` rounded to `f32`...
    pub u_hi: f32,
    /// ...and the rest, `u - u_hi` rounded to `f32`.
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

/// Knobs of the GPU kernels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpuParams {
    /// Iteration cap per sample (at least 1); a sample that reaches it is
    /// [`Status::NotConverged`] with its last iterate.
    pub max_iterations: u32,
    /// Stop when `|sum_i w_i log_q(p_i)| <= tolerance` (radians, positive).
    pub tolerance: f32,
}

impl Default for GpuParams {
    fn default() -> Self {
        GpuParams {
            max_iterations: DEFAULT_GPU_MAX_ITERATIONS,
            tolerance: DEFAULT_GPU_TOLERANCE,
        }
    }
}

impl GpuParams {
    fn check(&self) -> Result<()> {
        if !(self.tolerance.is_finite() && self.tolerance > 0.0) {
            return Err(Error::InvalidParameter(format!(
                "GPU tolerance must be a positive finite number, got {}",
                self.tolerance
            )));
        }
        if self.max_iterations == 0 {
            return Err(Error::InvalidParameter(
                "GPU max_iterations must be at least 1".into(),
            ));
        }
        Ok(())
    }

    /// The parameters for samples the host decides on the CPU: `f64`
    /// tolerance and A2, under the same iteration cap.
    fn cpu(&self) -> CpuParams {
        CpuParams {
            max_iterations: self.max_iterations as usize,
            ..CpuParams::default()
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
    chunk_limits: ChunkLimits,
    algorithm: Algorithm,
    poison: bool,
    timeout: Duration,
    health: Arc<Health>,
}

/// Information on every adapter wgpu can see, for an `info` command.
pub fn enumerate_adapters() -> Vec<wgpu::AdapterInfo> {
    let instance =
        wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()))
        .iter()
        .map(|a| a.get_info())
        .collect()
}

/// The first adapter whose name contains `want` (case-insensitive), or an
/// [`Error::NoAdapter`] listing the adapters there are.
fn adapter_named(instance: &wgpu::Instance, want: &str) -> Result<wgpu::Adapter> {
    let adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()));
    let needle = want.trim().to_lowercase();
    let names: Vec<String> = adapters.iter().map(|a| a.get_info().name).collect();
    adapters
        .into_iter()
        .find(|a| a.get_info().name.to_lowercase().contains(&needle))
        .ok_or_else(|| {
            Error::NoAdapter(format!(
                "no adapter name contains {want:?}; adapters found: {names:?}"
            ))
        })
}

fn pick_adapter(instance: &wgpu::Instance) -> Result<wgpu::Adapter> {
    if let Some(want) = std::env::var(ADAPTER_ENV)
        .ok()
        .filter(|s| !s.trim().is_empty())
    {
        return adapter_named(instance, &want).map_err(|e| match e {
            Error::NoAdapter(why) => Error::NoAdapter(format!("{ADAPTER_ENV}: {why}")),
            e => e,
        });
    }
    let mut options = wgpu::RequestAdapterOptions {
        power_preference: wgpu::PowerPreference::HighPerformance,
        force_fallback_adapter: false,
        ..Default::default()
    };
    match pollster::block_on(instance.request_adapter(&options)) {
        Ok(a) => Ok(a),
        Err(first) => {
            // wgpu already ranks software adapters last; ask for one
            // explicitly in case the request above filtered them out.
            options.force_fallback_adapter = true;
            pollster::block_on(instance.request_adapter(&options)).map_err(|fallback| {
                Error::NoAdapter(format!("{first}; software fallback: {fallback}"))
            })
        }
    }
}

fn storage_entry(binding: u32, read_only: bool) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

fn uniform_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: wgpu::BufferSize::new(std::mem::size_of::<GpuChunkParams>() as u64),
        },
        count: None,
    }
}

/// Error scopes around a group of device calls: validation, out-of-memory and
/// internal errors become [`Error::Gpu`] values instead of panics in the
/// uncaptured-error handler.
struct Scopes {
    // Popped in reverse order of pushing.
    internal: wgpu::ErrorScopeGuard,
    memory: wgpu::ErrorScopeGuard,
    validation: wgpu::ErrorScopeGuard,
}

impl Scopes {
    fn push(device: &wgpu::Device) -> Scopes {
        let validation = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let memory = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let internal = device.push_error_scope(wgpu::ErrorFilter::Internal);
        Scopes {
            internal,
            memory,
            validation,
        }
    }

    fn pop(self, what: &str) -> Result<()> {
        let internal = pollster::block_on(self.internal.pop());
        let memory = pollster::block_on(self.memory.pop());
        let validation = pollster::block_on(self.validation.pop());
        match validation.or(memory).or(internal) {
            None => Ok(()),
            Some(e) => Err(Error::Gpu(format!("{what}: {e}"))),
        }
    }
}

impl GpuEngine {
    /// Creates the engine on the best adapter: a high-performance GPU if
    /// there is one, else any adapter, software ones (lavapipe, WARP)
    /// included. [`ADAPTER_ENV`] (`SPHSPLINE_ADAPTER`) picks an adapter by a
    /// substring of its name instead.
    ///
    /// # Errors
    /// [`Error::NoAdapter`] when no adapter is found (never a panic);
    /// [`Error::Gpu`] when the device or the pipelines cannot be created.
    pub fn new() -> Result<GpuEngine> {
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let adapter = pick_adapter(&instance)?;
        Self::with_adapter(instance, adapter)
    }

    /// Creates the engine on the first adapter whose name contains `name`
    /// (case-insensitive; see [`enumerate_adapters`]), ignoring
    /// [`ADAPTER_ENV`].
    ///
    /// # Errors
    /// [`Error::NoAdapter`] listing the adapters found when none matches;
    /// [`Error::Gpu`] as for [`GpuEngine::new`].
    pub fn with_adapter_name(name: &str) -> Result<GpuEngine> {
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let adapter = adapter_named(&instance, name)?;
        Self::with_adapter(instance, adapter)
    }

    fn with_adapter(instance: wgpu::Instance, adapter: wgpu::Adapter) -> Result<GpuEngine> {
        let info = adapter.get_info();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("sphspline device"),
            required_features: wgpu::Features::empty(),
            // Ask for everything the adapter offers: bigger bindings mean
            // bigger batches and fewer chunks.
            required_limits: adapter.limits(),
            memory_hints: wgpu::MemoryHints::Performance,
            ..Default::default()
        }))
        .map_err(|e| Error::Gpu(format!("cannot open a device on {}: {e}", info.name)))?;
        let health = Arc::new(Health::default());
        let h = Arc::clone(&health);
        device.set_device_lost_callback(move |reason, message| {
            if let Ok(mut lost) = h.lost.lock() {
                *lost = Some(format!("{reason:?}: {message}"));
            }
        });
        let h = Arc::clone(&health);
        // Errors outside our scopes are recorded, not panicked on (wgpu's
        // default handler panics).
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            if let Ok(mut list) = h.uncaptured.lock() {
                list.push(e.to_string());
            }
        }));
        Self::build(Some((instance, adapter)), info, device, queue, health)
    }

    /// Creates the engine on a device the application already has (the
    /// shaders and pipelines are built on it; nothing else is changed): a
    /// renderer or game engine shares its device instead of opening a second
    /// one. The device's lost and uncaptured-error callbacks stay the
    /// application's; this engine sees errors through its own error scopes.
    ///
    /// # Errors
    /// [`Error::Gpu`] when the pipelines cannot be created on `device`.
    pub fn from_device(device: wgpu::Device, queue: wgpu::Queue) -> Result<GpuEngine> {
        let info = device.adapter_info();
        Self::build(None, info, device, queue, Arc::new(Health::default()))
    }

    fn build(
        owned: Option<(wgpu::Instance, wgpu::Adapter)>,
        info: wgpu::AdapterInfo,
        device: wgpu::Device,
        queue: wgpu::Queue,
        health: Arc<Health>,
    ) -> Result<GpuEngine> {

        let scopes = Scopes::push(&device);
        let curve = Self::kernel(
            &device,
            "curve",
            CURVE_SHADER,
            "curve_main",
            &[
                uniform_entry(0),
                storage_entry(1, true),
                storage_entry(2, true),
                storage_entry(3, true),
                storage_entry(4, true),
                storage_entry(5, true),
                storage_entry(6, false),
            ],
        );
        let average = Self::kernel(
            &device,
            "average",
            AVERAGE_SHADER,
            "average_main",
            &[
                uniform_entry(0),
                storage_entry(1, true),
                storage_entry(2, true),
                storage_entry(3, true),
                storage_entry(4, false),
            ],
        );
        scopes.pop("creating the compute pipelines")?;

        let limits = device.limits();
        let chunk_limits = ChunkLimits::from_device(
            limits.max_storage_buffer_binding_size,
            limits.max_buffer_size,
            limits.max_compute_workgroups_per_dimension,
            WORKGROUP_SIZE,
            std::mem::size_of::<GpuSample>() as u64,
        );
        let engine = GpuEngine {
            _owned: owned,
            info,
            device,
            queue,
            curve,
            average,
            chunk_limits,
            algorithm: Algorithm::A2,
            poison: false,
            timeout: DEFAULT_TIMEOUT,
            health,
        };
        // Compile the default pipelines now, so that a broken shader or
        // device shows up when the engine is made.
        engine.pipeline(&engine.curve, engine.variant(0))?;
        engine.pipeline(&engine.average, engine.variant(0))?;
        engine.health_check()?;
        Ok(engine)
    }

    fn kernel(
        device: &wgpu::Device,
        name: &'static str,
        source: &str,
        entry: &'static str,
        entries: &[wgpu::BindGroupLayoutEntry],
    ) -> Kernel {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(&format!("sphspline {name} shader")),
            source: wgpu::ShaderSource::Wgsl(source.into()),
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some(&format!("sphspline {name} bind group layout")),
            entries,
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some(&format!("sphspline {name} pipeline layout")),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        Kernel {
            name,
            entry,
            module,
            layout,
            pipeline_layout,
            pipelines: Mutex::new(Vec::new()),
        }
    }

    /// The pipeline of `kernel` for `variant`, compiled on first use.
    fn pipeline(&self, kernel: &Kernel, variant: Variant) -> Result<wgpu::ComputePipeline> {
        let mut cache = kernel
            .pipelines
            .lock()
            .map_err(|_| Error::Gpu("the pipeline cache is poisoned".into()))?;
        if let Some((_, p)) = cache.iter().find(|(v, _)| *v == variant) {
            return Ok(p.clone());
        }
        let scopes = Scopes::push(&self.device);
        let mut constants = vec![("NEWTON", if variant.newton { 1.0 } else { 0.0 })];
        if kernel.name == "curve" {
            constants.push(("DEGREE", variant.degree as f64));
        }
        let pipeline = self
            .device
            .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(&format!("sphspline {} pipeline", kernel.name)),
                layout: Some(&kernel.pipeline_layout),
                module: &kernel.module,
                entry_point: Some(kernel.entry),
                compilation_options: wgpu::PipelineCompilationOptions {
                    constants: &constants,
                    ..Default::default()
                },
                cache: None,
            });
        scopes.pop(&format!("creating the {} pipeline", kernel.name))?;
        self.health_check()?;
        cache.push((variant, pipeline.clone()));
        Ok(pipeline)
    }

    /// The adapter in use.
    pub fn adapter_info(&self) -> &wgpu::AdapterInfo {
        &self.info
    }

    /// The device's limits (as granted: everything the adapter offers).
    pub fn limits(&self) -> wgpu::Limits {
        self.device.limits()
    }

    /// The device's features.
    pub fn features(&self) -> wgpu::Features {
        self.device.features()
    }

    /// The limits chunk plans follow (by default derived from the device).
    pub fn chunk_limits(&self) -> ChunkLimits {
        self.chunk_limits
    }

    /// Replaces the chunk limits, for example to test chunking with small
    /// batches. Limits above the device's own are clamped to them, and the
    /// workgroup size stays [`WORKGROUP_SIZE`] (it is compiled into the
    /// kernels).
    pub fn set_chunk_limits(&mut self, limits: ChunkLimits) {
        let device = self.device.limits();
        let max_bytes = device
            .max_storage_buffer_binding_size
            .min(device.max_buffer_size);
        let sample = std::mem::size_of::<GpuSample>() as u64;
        self.chunk_limits = ChunkLimits {
            max_chunk_samples: limits.max_chunk_samples.min(max_bytes / sample),
            max_workgroups_per_dimension: limits
                .max_workgroups_per_dimension
                .min(device.max_compute_workgroups_per_dimension),
            workgroup_size: WORKGROUP_SIZE,
            max_input_bytes: limits.max_input_bytes.min(max_bytes),
        };
    }

    /// The iteration the kernels run: [`Algorithm::A2`] (default: Newton,
    /// safeguarded by A1; about 1 to 1.3 iterations per sample from the
    /// Euclidean mean; on lavapipe about as fast as A1 end to end, see
    /// `gpu_throughput_probe_issue_batches` in tests/gpu.rs) or [`Algorithm::A1`] (the
    /// tangent-plane fixed point: cheaper iterations, about 3.4 per sample,
    /// and a little less accurate where the points are widely spread, since
    /// its error is about `tolerance / lambda_min(H)`).
    pub fn algorithm(&self) -> Algorithm {
        self.algorithm
    }

    /// Chooses the kernels' iteration. See [`GpuEngine::algorithm`].
    pub fn set_algorithm(&mut self, algorithm: Algorithm) {
        self.algorithm = algorithm;
    }

    /// Debugging aid: with `true`, every chunk's output buffer is filled with
    /// `0xFF` bytes before the dispatch, so that an element the kernel failed
    /// to write shows up as an invalid status code (an [`Error::Gpu`]) instead
    /// of stale data.
    pub fn set_poison_output(&mut self, poison: bool) {
        self.poison = poison;
    }

    /// Bounds each wait for the device (default [`DEFAULT_TIMEOUT`]); a wait
    /// that runs out is an [`Error::Gpu`].
    pub fn set_timeout(&mut self, timeout: Duration) {
        self.timeout = timeout;
    }

    /// The device, for tests that run their own kernels (for example on
    /// [`MATH_SHADER`]).
    #[doc(hidden)]
    pub fn device(&self) -> &wgpu::Device {
        &self.device
    }

    /// The queue of [`GpuEngine::device`].
    #[doc(hidden)]
    pub fn queue(&self) -> &wgpu::Queue {
        &self.queue
    }

    fn health_check(&self) -> Result<()> {
        if let Some(reason) = self.health.lost.lock().ok().and_then(|l| l.clone()) {
            return Err(Error::Gpu(format!("device lost ({reason})")));
        }
        if let Ok(mut list) = self.health.uncaptured.lock() {
            if !list.is_empty() {
                let all = std::mem::take(&mut *list).join("; ");
                return Err(Error::Gpu(all));
            }
        }
        Ok(())
    }

    fn wait(&self, index: wgpu::SubmissionIndex, what: &str) -> Result<()> {
        let r = self.device.poll(wgpu::PollType::Wait {
            submission_index: Some(index),
            timeout: Some(self.timeout),
        });
        self.health_check()?;
        match r {
            Ok(_) => Ok(()),
            Err(wgpu::PollError::Timeout) => Err(Error::Gpu(format!(
                "{what}: the device did not finish within {:?}",
                self.timeout
            ))),
            Err(e) => Err(Error::Gpu(format!("{what}: {e}"))),
        }
    }

    /// A storage buffer holding `data`, after checking it fits one binding.
    /// An empty array gets one zeroed element of the largest input struct
    /// (32 bytes): a binding must hold at least one element.
    fn input(&self, name: &str, data: &[u8]) -> Result<wgpu::Buffer> {
        check_input(name, data.len() as u64, &self.chunk_limits)?;
        let padded;
        let contents = if data.is_empty() {
            padded = [0u8; 32];
            &padded[..]
        } else {
            data
        };
        // create_buffer + write_buffer rather than create_buffer_init, which
        // panics when the device is lost; this way a lost device surfaces as
        // an error from the enclosing error scope.
        let buffer = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(&format!("sphspline {name}")),
            size: contents.len() as u64,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        self.queue.write_buffer(&buffer, 0, contents);
        Ok(buffer)
    }

    fn io(&self, max_count: usize) -> Io {
        let bytes = (max_count * std::mem::size_of::<GpuSample>()) as u64;
        Io {
            output: self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("sphspline output"),
                size: bytes,
                usage: wgpu::BufferUsages::STORAGE
                    | wgpu::BufferUsages::COPY_SRC
                    | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }),
            staging: self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("sphspline staging"),
                size: bytes,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }),
            params: self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("sphspline chunk params"),
                size: std::mem::size_of::<GpuChunkParams>() as u64,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }),
        }
    }

    fn bind_group(
        &self,
        kernel: &Kernel,
        name: &str,
        io: &Io,
        inputs: &[&wgpu::Buffer],
    ) -> wgpu::BindGroup {
        let mut entries = vec![wgpu::BindGroupEntry {
            binding: 0,
            resource: io.params.as_entire_binding(),
        }];
        for (b, buf) in inputs.iter().enumerate() {
            entries.push(wgpu::BindGroupEntry {
                binding: b as u32 + 1,
                resource: buf.as_entire_binding(),
            });
        }
        entries.push(wgpu::BindGroupEntry {
            binding: inputs.len() as u32 + 1,
            resource: io.output.as_entire_binding(),
        });
        self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(&format!("sphspline {name} bind group")),
            layout: &kernel.layout,
            entries: &entries,
        })
    }

    /// Uploads with `upload` (buffers, bind group), waits until the device
    /// holds everything, and times it.
    fn upload<T>(&self, what: &str, upload: impl FnOnce() -> Result<T>) -> Result<(T, Duration)> {
        let start = Instant::now();
        self.health_check()?;
        let scopes = Scopes::push(&self.device);
        let made = upload();
        scopes.pop(what)?;
        let made = made?;
        let index = self.queue.submit(std::iter::empty());
        self.wait(index, what)?;
        Ok((made, start.elapsed()))
    }

    /// Runs one chunk, maps its output and hands the raw samples to `finish`
    /// (read in place from the mapped staging buffer; the time `finish` takes
    /// counts as read-back).
    #[allow(clippy::too_many_arguments)]
    fn run_chunk<T>(
        &self,
        pipeline: &wgpu::ComputePipeline,
        bind_group: &wgpu::BindGroup,
        io: &Io,
        chunk: &Chunk,
        params: GpuChunkParams,
        timings: &mut GpuTimings,
        finish: impl FnOnce(&[GpuSample]) -> Result<T>,
    ) -> Result<T> {
        let bytes = (chunk.count * std::mem::size_of::<GpuSample>()) as u64;
        let scopes = Scopes::push(&self.device);
        self.queue
            .write_buffer(&io.params, 0, bytemuck::bytes_of(&params));
        if self.poison {
            self.queue
                .write_buffer(&io.output, 0, &vec![0xff; bytes as usize]);
        }
        let start = Instant::now();
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("sphspline compute encoder"),
            });
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("sphspline compute pass"),
                timestamp_writes: None,
            });
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, bind_group, &[]);
            pass.dispatch_workgroups(chunk.dispatch_x, chunk.dispatch_y, 1);
        }
        let index = self.queue.submit([encoder.finish()]);
        scopes.pop("dispatching a chunk")?;
        self.wait(index, "compute pass")?;
        timings.compute += start.elapsed();

        let start = Instant::now();
        let scopes = Scopes::push(&self.device);
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("sphspline readback encoder"),
            });
        encoder.copy_buffer_to_buffer(&io.output, 0, &io.staging, 0, bytes);
        let index = self.queue.submit([encoder.finish()]);
        let slice = io.staging.slice(0..bytes);
        let (tx, rx) = mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        scopes.pop("reading a chunk back")?;
        self.wait(index, "read-back")?;
        match rx.try_recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => {
                return Err(Error::Gpu(format!(
                    "mapping the staging buffer failed: {e}"
                )))
            }
            Err(_) => {
                return Err(Error::Gpu(
                    "mapping the staging buffer did not complete".into(),
                ))
            }
        }
        let done = {
            let view = slice
                .get_mapped_range()
                .map_err(|e| Error::Gpu(format!("reading the staging buffer: {e}")))?;
            match bytemuck::try_cast_slice::<u8, GpuSample>(&view) {
                Ok(raw) => finish(raw),
                // A mapping not aligned for GpuSample: copy first.
                Err(_) => finish(&bytemuck::pod_collect_to_vec::<u8, GpuSample>(&view)),
            }
        };
        io.staging.unmap();
        timings.readback += start.elapsed();
        done
    }

    /// Widens a chunk's raw output to a [`BatchOutput`], re-evaluating on
    /// the CPU (`decide(index)`) every sample the kernel left undecided, and
    /// any with a non-finite point (a safety net; none is expected).
    fn finish_chunk(
        raw: &[GpuSample],
        first: usize,
        decide: impl Fn(usize) -> ([f64; 4], Status, u32) + Sync,
    ) -> Result<BatchOutput> {
        // Widened in parts on all cores; each part lists its samples to
        // redo, and the first bad status code in order is the error.
        const PART: usize = 1 << 14;
        let mut out = BatchOutput::with_len(raw.len());
        let parts: Vec<Result<Vec<usize>>> = out
            .points
            .par_chunks_mut(PART)
            .zip(out.status.par_chunks_mut(PART))
            .zip(out.iterations.par_chunks_mut(PART))
            .zip(raw.par_chunks(PART))
            .enumerate()
            .map(|(part, (((points, status), iterations), raw))| {
                let mut redo = Vec::new();
                for (l, s) in raw.iter().enumerate() {
                    let j = part * PART + l;
                    let finite = s.point.iter().all(|x| x.is_finite());
                    match s.status {
                        0 | 1 if finite => {
                            points[l] = s.point.map(f64::from);
                            status[l] = if s.status == 0 {
                                Status::Converged
                            } else {
                                Status::NotConverged
                            };
                            iterations[l] = s.iterations;
                        }
                        0 | 1 | STATUS_UNDECIDED => redo.push(j),
                        code => {
                            return Err(Error::Gpu(format!(
                                "sample {}: the kernel left status code {code:#x}, which no \
                                 kernel writes (the output element was not written)",
                                first + j
                            )))
                        }
                    }
                }
                Ok(redo)
            })
            .collect();
        let mut redo = Vec::new();
        for part in parts {
            redo.extend(part?);
        }
        let decided: Vec<_> = redo.par_iter().map(|&j| decide(first + j)).collect();
        for (&j, (p, s, n)) in redo.iter().zip(decided) {
            out.points[j] = p;
            out.status[j] = s;
            out.iterations[j] = n;
        }
        Ok(out)
    }

    fn variant(&self, degree: u32) -> Variant {
        Variant {
            newton: self.algorithm == Algorithm::A2,
            degree,
        }
    }

    fn flags(&self) -> u32 {
        match self.algorithm {
            Algorithm::A1 => 0,
            Algorithm::A2 => FLAG_NEWTON,
        }
    }

    /// Evaluates every sample of `batch` on the GPU. See
    /// [`GpuEngine::evaluate_curves_streaming`], on which it is built.
    pub fn evaluate_curves(&self, batch: &CurveBatch, params: &GpuParams) -> Result<BatchOutput> {
        let mut out = BatchOutput::default();
        self.stream_curves(batch, params, &mut |_, chunk| {
            if out.is_empty() {
                // The first (often the only) chunk is kept as it is.
                out = chunk;
                out.points.reserve(batch.len() - out.len());
                out.status.reserve(batch.len() - out.len());
                out.iterations.reserve(batch.len() - out.len());
            } else {
                out.points.extend_from_slice(&chunk.points);
                out.status.extend_from_slice(&chunk.status);
                out.iterations.extend_from_slice(&chunk.iterations);
            }
            Ok(())
        })?;
        Ok(out)
    }

    /// Evaluates `batch` chunk by chunk, calling `sink(first, chunk)` for
    /// each chunk in order (`first` the output index of its first sample),
    /// so that a huge batch can go to a file with bounded memory. Returns
    /// where the time went.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for bad parameters or a curve of degree
    /// above [`MAX_GPU_DEGREE`]; [`Error::BatchTooLarge`] when an input array
    /// does not fit one storage binding; [`Error::Gpu`] for device failures
    /// (validation, out of memory, device lost, a wait past the timeout);
    /// any error of `sink`, which stops the evaluation.
    pub fn evaluate_curves_streaming(
        &self,
        batch: &CurveBatch,
        params: &GpuParams,
        sink: &mut dyn FnMut(usize, &BatchOutput) -> Result<()>,
    ) -> Result<GpuTimings> {
        self.stream_curves(batch, params, &mut |first, chunk| sink(first, &chunk))
    }

    /// [`GpuEngine::evaluate_curves_streaming`], handing each chunk over.
    fn stream_curves(
        &self,
        batch: &CurveBatch,
        params: &GpuParams,
        sink: &mut dyn FnMut(usize, BatchOutput) -> Result<()>,
    ) -> Result<GpuTimings> {
        params.check()?;
        let mut timings = GpuTimings::default();
        let (curves, knots) = prepare_curves(batch)?;
        if batch.is_empty() {
            return Ok(timings);
        }
        let chunks = plan_chunks(batch.len(), &self.chunk_limits)?;
        let max_count = chunks.iter().map(|c| c.count).max().unwrap_or(0);
        let ((io, bind_group), upload) = self.upload("uploading a curve batch", || {
            let points: Vec<[f32; 4]> = batch.points.iter().map(|p| p.map(|x| x as f32)).collect();
            let pairs: Vec<GpuSamplePair> = batch
                .pairs
                .iter()
                .map(|p| GpuSamplePair {
                    curve: p.curve,
                    t: p.t as f32,
                })
                .collect();
            let blocks = even_blocks(&curves, &knots, batch.even_len());
            let inputs = [
                self.input("curves", bytemuck::cast_slice(&curves))?,
                self.input("control points", bytemuck::cast_slice(&points))?,
                self.input("knots", bytemuck::cast_slice(&knots))?,
                self.input("pairs", bytemuck::cast_slice(&pairs))?,
                self.input("even blocks", bytemuck::cast_slice(&blocks))?,
            ];
            let io = self.io(max_count);
            let bind_group = self.bind_group(&self.curve, "curve", &io, &inputs.each_ref());
            Ok((io, bind_group))
        })?;
        // Every curve of one degree (the common case): the pipeline with that
        // degree compiled in.
        let degree = match batch.curves.first() {
            Some(c)
                if c.degree <= MAX_SPECIALISED_DEGREE
                    && batch.curves.iter().all(|d| d.degree == c.degree) =>
            {
                c.degree
            }
            _ => 0,
        };
        let pipeline = self.pipeline(&self.curve, self.variant(degree))?;
        timings.upload = upload;
        timings.chunks = chunks.len();
        let cpu_params = params.cpu();
        for chunk in &chunks {
            let uniform = GpuChunkParams {
                chunk_base: chunk.first as u32,
                chunk_count: chunk.count as u32,
                row_width: chunk.row_width(WORKGROUP_SIZE),
                even_total: batch.even_len() as u32,
                desc_count: batch.curves.len() as u32,
                max_iterations: params.max_iterations,
                tolerance: params.tolerance,
                flags: self.flags(),
            };
            let out = self.run_chunk(
                &pipeline,
                &bind_group,
                &io,
                chunk,
                uniform,
                &mut timings,
                |raw| {
                    Self::finish_chunk(raw, chunk.first, |i| {
                        cpu::evaluate_sample(batch, i, None, &cpu_params)
                    })
                },
            )?;
            sink(chunk.first, out)?;
        }
        Ok(timings)
    }

    /// Evaluates every average of `batch` on the GPU, one output per point
    /// set. Errors as for [`GpuEngine::evaluate_curves_streaming`].
    pub fn evaluate_averages(
        &self,
        batch: &AverageBatch,
        params: &GpuParams,
    ) -> Result<BatchOutput> {
        params.check()?;
        check_average_batch(batch)?;
        let mut out = BatchOutput::default();
        if batch.is_empty() {
            return Ok(out);
        }
        let chunks = plan_chunks(batch.len(), &self.chunk_limits)?;
        let max_count = chunks.iter().map(|c| c.count).max().unwrap_or(0);
        let ((io, bind_group), _) = self.upload("uploading an average batch", || {
            let points: Vec<[f32; 4]> = batch.points.iter().map(|p| p.map(|x| x as f32)).collect();
            let weights: Vec<f32> = batch.weights.iter().map(|&w| w as f32).collect();
            let inputs = [
                self.input("point sets", bytemuck::cast_slice(&batch.sets))?,
                self.input("points", bytemuck::cast_slice(&points))?,
                self.input("weights", bytemuck::cast_slice(&weights))?,
            ];
            let io = self.io(max_count);
            let bind_group = self.bind_group(&self.average, "average", &io, &inputs.each_ref());
            Ok((io, bind_group))
        })?;
        let cpu_params = params.cpu();
        let mut timings = GpuTimings::default();
        let pipeline = self.pipeline(&self.average, self.variant(0))?;
        for chunk in &chunks {
            let uniform = GpuChunkParams {
                chunk_base: chunk.first as u32,
                chunk_count: chunk.count as u32,
                row_width: chunk.row_width(WORKGROUP_SIZE),
                even_total: 0,
                desc_count: batch.sets.len() as u32,
                max_iterations: params.max_iterations,
                tolerance: params.tolerance,
                flags: self.flags(),
            };
            let part = self.run_chunk(
                &pipeline,
                &bind_group,
                &io,
                chunk,
                uniform,
                &mut timings,
                |raw| {
                    Self::finish_chunk(raw, chunk.first, |i| {
                        cpu::evaluate_average_set(batch, i, &cpu_params)
                    })
                },
            )?;
            out.points.extend_from_slice(&part.points);
            out.status.extend_from_slice(&part.status);
            out.iterations.extend_from_slice(&part.iterations);
        }
        Ok(out)
    }
}

/// Checks a curve batch for the kernel and prepares what it reads: the curve
/// descriptors (with knot offsets into the prepared knot table) and the
/// [`GpuKnot`] table, one run of knots per curve.
///
/// # Errors
/// [`Error::InvalidParameter`] naming the curve for a degree above
/// [`MAX_GPU_DEGREE`] or a descriptor inconsistent with the batch arrays,
/// and naming the pair for a pair on a missing curve.
pub fn prepare_curves(batch: &CurveBatch) -> Result<(Vec<CurveDesc>, Vec<GpuKnot>)> {
    let mut curves = Vec::with_capacity(batch.curves.len());
    let mut knots = Vec::with_capacity(batch.knots.len());
    let mut even_next = 0u64;
    for (c, desc) in batch.curves.iter().enumerate() {
        let bad = |why: String| Error::InvalidParameter(format!("curve {c}: {why}"));
        if desc.degree > MAX_GPU_DEGREE {
            return Err(bad(format!(
                "degree {} is above the GPU engine's maximum of {MAX_GPU_DEGREE}; use the CPU engine",
                desc.degree
            )));
        }
        let n_knots = desc.point_count as u64 + desc.degree as u64 + 1;
        if desc.dim != 3 && desc.dim != 4 {
            return Err(bad(format!("dimension {} (must be 3 or 4)", desc.dim)));
        }
        if desc.point_count <= desc.degree
            || desc.point_offset as u64 + desc.point_count as u64 > batch.points.len() as u64
            || desc.knot_offset as u64 + n_knots > batch.knots.len() as u64
            || desc.even_offset as u64 != even_next
        {
            return Err(bad("descriptor does not match the batch arrays".into()));
        }
        even_next += desc.even_count as u64;
        let mut gpu_desc = *desc;
        gpu_desc.knot_offset = knots.len() as u32;
        curves.push(gpu_desc);
        let (lo, hi) = batch.domain(desc);
        for &u in batch.curve_knots(desc) {
            knots.push(gpu_knot(u, lo, hi, desc.even_count));
        }
    }
    if even_next != batch.even_len() as u64 {
        return Err(Error::InvalidParameter(
            "the curves' evenly spaced sample counts do not add up to the batch's".into(),
        ));
    }
    if let Some(i) = batch
        .pairs
        .iter()
        .position(|p| p.curve as usize >= batch.curves.len())
    {
        return Err(Error::InvalidParameter(format!(
            "sample pair {i}: curve {} does not exist",
            batch.pairs[i].curve
        )));
    }
    Ok((curves, knots))
}

/// The kernel's knot span for evenly spaced sample `j` of curve `desc` (a
/// prepared descriptor: `knot_offset` into the prepared `knots`), the rule of
/// `find_span` in `shaders/curve.wgsl` and of the CPU: the largest `s` in
/// `k..=n` with `u_s <= t_j` (compared through `first_even`, exactly as the
/// CPU compares), and at the end of the domain the last non-empty span.
fn even_span(desc: &CurveDesc, knots: &[GpuKnot], j: u32) -> u32 {
    let (k, n) = (desc.degree as usize, desc.point_count as usize - 1);
    let u = &knots[desc.knot_offset as usize..][..n + 2];
    let pair = |s: usize| (u[s].u_hi, u[s].u_lo);
    let s = if u[n + 1].first_even <= j {
        (k + 1..=n)
            .rev()
            .find(|&s| pair(s) != pair(n + 1))
            .unwrap_or(k)
    } else {
        let below = u.partition_point(|x| x.first_even <= j);
        below.saturating_sub(1).clamp(k, n)
    };
    s as u32
}

/// The kernel's block table for a batch with `even_total` evenly spaced
/// samples, from the prepared descriptors and knots ([`prepare_curves`]):
/// one [`GpuEvenBlock`] per [`EVEN_BLOCK`] samples.
pub fn even_blocks(
    curves: &[CurveDesc],
    knots: &[GpuKnot],
    even_total: usize,
) -> Vec<GpuEvenBlock> {
    let curve_of = |i: u32| curves.partition_point(|c| c.even_offset <= i) - 1;
    let block = EVEN_BLOCK as usize;
    (0..even_total.div_ceil(block))
        .into_par_iter()
        .map(|b| {
            let first = (b * block) as u32;
            let last = ((b + 1) * block).min(even_total) as u32 - 1;
            let (lo, hi) = (curve_of(first), curve_of(last));
            let (span_lo, span_hi) = if lo == hi {
                let d = &curves[lo];
                (
                    even_span(d, knots, first - d.even_offset),
                    even_span(d, knots, last - d.even_offset),
                )
            } else {
                (0, 0)
            };
            GpuEvenBlock {
                curve_lo: lo as u32,
                curve_hi: hi as u32,
                span_lo,
                span_hi,
            }
        })
        .collect()
}

/// `(hi, lo)` with `hi = x` rounded to `f32` and `lo` the rest rounded:
/// `hi + lo` carries about 48 bits of `x`.
fn split(x: f64) -> (f32, f32) {
    let hi = x as f32;
    (hi, (x - hi as f64) as f32)
}

/// The [`GpuKnot`] for knot `u` of a curve with domain `[lo, hi]` and
/// `count` evenly spaced samples.
fn gpu_knot(u: f64, lo: f64, hi: f64, count: u32) -> GpuKnot {
    // First sample j in 0..=count with u <= t_j: t_j is non-decreasing in j,
    // so a binary search with the CPU's own even_param finds it.
    let (mut a, mut b) = (0u32, count);
    while a < b {
        let mid = a + (b - a) / 2;
        if u <= even_param((lo, hi), mid as usize, count) {
            b = mid;
        } else {
            a = mid + 1;
        }
    }
    let first = a;
    let scale = count.max(2) as f64 - 1.0;
    let x = if first < count && even_param((lo, hi), first as usize, count) == u {
        // The knot is sample `first`'s parameter: make the difference 0 exactly.
        first as f64
    } else {
        (u - lo) / (hi - lo) * scale
    };
    let (u_hi, u_lo) = split(u);
    let (x_hi, x_lo) = split(x);
    GpuKnot {
        u_hi,
        u_lo,
        x_hi,
        x_lo,
        first_even: first,
        _pad: [0; 3],
    }
}

fn check_average_batch(batch: &AverageBatch) -> Result<()> {
    if batch.weights.len() != batch.points.len() {
        return Err(Error::InvalidParameter(format!(
            "average batch has {} points but {} weights",
            batch.points.len(),
            batch.weights.len()
        )));
    }
    for (s, d) in batch.sets.iter().enumerate() {
        if (d.dim != 3 && d.dim != 4)
            || d.point_offset as u64 + d.point_count as u64 > batch.points.len() as u64
        {
            return Err(Error::InvalidParameter(format!(
                "average {s}: descriptor does not match the batch arrays"
            )));
        }
    }
    Ok(())
}

/// The engine for a GPU test, or `None` (after printing why) when the machine
/// has no adapter. With the environment variable `CI=true`, a missing adapter
/// fails the test instead: CI installs lavapipe, so a skip there would hide a
/// broken setup. Any other error creating the engine fails the test.
#[doc(hidden)]
pub fn engine_for_tests() -> Option<GpuEngine> {
    match GpuEngine::new() {
        Ok(engine) => Some(engine),
        Err(Error::NoAdapter(why)) => {
            if std::env::var("CI").is_ok_and(|v| v == "true") {
                panic!("CI=true but no GPU adapter is available ({why}); install mesa-vulkan-drivers (lavapipe)");
            }
            eprintln!(
                "skipping GPU test: no GPU adapter ({why}); set CI=true to make this a failure"
            );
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

    #[test]
    fn gpu_params_check() {
        assert!(GpuParams::default().check().is_ok());
        for p in [
            GpuParams {
                max_iterations: 0,
                tolerance: 1e-7,
            },
            GpuParams {
                max_iterations: 5,
                tolerance: 0.0,
            },
            GpuParams {
                max_iterations: 5,
                tolerance: f32::NAN,
            },
        ] {
            assert!(matches!(p.check(), Err(Error::InvalidParameter(_))));
        }
    }
}
