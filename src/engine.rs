//! Backends: one entry point that evaluates a batch on the GPU when one is
//! there and on the CPU otherwise, and the GPU-against-CPU validation.
//!
//! [`Backend::Auto`] asks wgpu for an adapter (a real GPU first; a software
//! one such as Mesa lavapipe when nothing else exists) and falls back to the
//! CPU engine when there is none, recording why. The environment variable
//! [`BACKEND_ENV`] (`SPHSPLINE_BACKEND=auto|cpu|gpu`) overrides the choice made
//! in code, so a deployed program can be switched without a rebuild.

use std::fmt;
use std::str::FromStr;
use std::time::{Duration, Instant};

use crate::batch::{AverageBatch, BatchOutput, CurveBatch, Status};
use crate::cpu::{self, CpuParams};
use crate::error::{Error, Result};
use crate::gpu::{GpuEngine, GpuParams};
use crate::sphere::angle_between;

/// Name of the environment variable that overrides the backend choice.
pub const BACKEND_ENV: &str = "SPHSPLINE_BACKEND";

/// Which engine evaluates a batch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub enum Backend {
    /// The GPU if an adapter exists, else the CPU.
    #[default]
    Auto,
    /// The CPU engine (`f64`, A2).
    Cpu,
    /// The GPU engine (`f32`, A1); an error if there is no adapter.
    Gpu,
}

impl Backend {
    /// Lower-case name (`"auto"`, `"cpu"`, `"gpu"`).
    pub fn name(self) -> &'static str {
        match self {
            Backend::Auto => "auto",
            Backend::Cpu => "cpu",
            Backend::Gpu => "gpu",
        }
    }

    /// `self`, unless [`BACKEND_ENV`] is set, in which case its value.
    pub fn with_env_override(self) -> Result<Backend> {
        match std::env::var(BACKEND_ENV) {
            Ok(v) if !v.trim().is_empty() => v
                .parse()
                .map_err(|e: Error| Error::InvalidParameter(format!("{BACKEND_ENV}: {e}"))),
            _ => Ok(self),
        }
    }
}

impl FromStr for Backend {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "auto" => Ok(Backend::Auto),
            "cpu" => Ok(Backend::Cpu),
            "gpu" => Ok(Backend::Gpu),
            other => Err(Error::InvalidParameter(format!(
                "unknown backend {other:?}: expected auto, cpu or gpu"
            ))),
        }
    }
}

impl fmt::Display for Backend {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A ready engine: the GPU engine (device and pipelines built once) or the
/// CPU engine, with the knobs of both.
pub struct Engine {
    gpu: Option<GpuEngine>,
    /// Parameters of the CPU engine (also used for GPU fallbacks).
    pub cpu_params: CpuParams,
    /// Parameters of the GPU engine.
    pub gpu_params: GpuParams,
    fallback: Option<String>,
}

impl fmt::Debug for Engine {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Engine")
            .field("backend", &self.backend())
            .field("adapter", &self.adapter())
            .field("fallback", &self.fallback)
            .finish()
    }
}

impl Engine {
    /// An engine for `backend` (after the [`BACKEND_ENV`] override).
    ///
    /// # Errors
    /// [`Error::NoAdapter`] for [`Backend::Gpu`] without an adapter; an
    /// invalid [`BACKEND_ENV`] value.
    pub fn new(backend: Backend) -> Result<Engine> {
        let backend = backend.with_env_override()?;
        let (gpu, fallback) = match backend {
            Backend::Cpu => (None, None),
            Backend::Gpu => (Some(GpuEngine::new()?), None),
            Backend::Auto => match GpuEngine::new() {
                Ok(g) => (Some(g), None),
                Err(e) => (None, Some(e.to_string())),
            },
        };
        Ok(Engine {
            gpu,
            cpu_params: CpuParams::default(),
            gpu_params: GpuParams::default(),
            fallback,
        })
    }

    /// The CPU engine alone.
    pub fn cpu() -> Engine {
        Engine {
            gpu: None,
            cpu_params: CpuParams::default(),
            gpu_params: GpuParams::default(),
            fallback: None,
        }
    }

    /// The backend in use: [`Backend::Gpu`] or [`Backend::Cpu`].
    pub fn backend(&self) -> Backend {
        if self.gpu.is_some() {
            Backend::Gpu
        } else {
            Backend::Cpu
        }
    }

    /// The GPU engine, if one is in use.
    pub fn gpu(&self) -> Option<&GpuEngine> {
        self.gpu.as_ref()
    }

    /// The GPU engine, if one is in use, to change its settings (for
    /// example [`GpuEngine::set_algorithm`]).
    pub fn gpu_mut(&mut self) -> Option<&mut GpuEngine> {
        self.gpu.as_mut()
    }

    /// Why `Auto` fell back to the CPU, if it did.
    pub fn fallback_reason(&self) -> Option<&str> {
        self.fallback.as_deref()
    }

    /// A one-line description of what runs the batches: the adapter's name
    /// and driver, or the CPU with its thread count.
    pub fn adapter(&self) -> String {
        match &self.gpu {
            Some(g) => {
                let i = g.adapter_info();
                format!(
                    "{} ({:?}, {:?}, {})",
                    i.name, i.backend, i.device_type, i.driver
                )
            }
            None => format!("CPU, {} threads", rayon::current_num_threads()),
        }
    }

    /// Evaluates every sample of `batch`.
    pub fn evaluate_curves(&self, batch: &CurveBatch) -> Result<BatchOutput> {
        match &self.gpu {
            Some(g) => g.evaluate_curves(batch, &self.gpu_params),
            None => Ok(cpu::evaluate_curves(batch, &self.cpu_params)),
        }
    }

    /// Evaluates `batch` in pieces, calling `sink(first_sample, piece)` in
    /// order, so that a batch far larger than memory can be streamed to a file.
    pub fn evaluate_curves_streaming(
        &self,
        batch: &CurveBatch,
        piece: usize,
        sink: &mut dyn FnMut(usize, &BatchOutput) -> Result<()>,
    ) -> Result<()> {
        match &self.gpu {
            Some(g) => g
                .evaluate_curves_streaming(batch, &self.gpu_params, sink)
                .map(|_| ()),
            None => {
                let piece = piece.max(1);
                let mut start = 0;
                while start < batch.len() {
                    let end = (start + piece).min(batch.len());
                    let out = cpu::evaluate_curve_range(batch, start..end, &self.cpu_params);
                    sink(start, &out)?;
                    start = end;
                }
                Ok(())
            }
        }
    }

    /// Evaluates every average of `batch`.
    pub fn evaluate_averages(&self, batch: &AverageBatch) -> Result<BatchOutput> {
        match &self.gpu {
            Some(g) => g.evaluate_averages(batch, &self.gpu_params),
            None => Ok(cpu::evaluate_averages(batch, &self.cpu_params)),
        }
    }
}

/// Evaluates the samples of `batch` on `backend` with default parameters;
/// returns the output and the backend that ran it.
///
/// ```
/// use sphspline::{evaluate_curves, Backend, CurveBatch};
/// let mut batch = CurveBatch::new();
/// batch.push_curve(&[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], 2, None, 5).unwrap();
/// let (out, used) = evaluate_curves(&batch, Backend::Cpu).unwrap();
/// assert_eq!(out.len(), 5);
/// assert_eq!(used, Backend::Cpu);
/// ```
pub fn evaluate_curves(batch: &CurveBatch, backend: Backend) -> Result<(BatchOutput, Backend)> {
    let engine = Engine::new(backend)?;
    Ok((engine.evaluate_curves(batch)?, engine.backend()))
}

/// Evaluates the averages of `batch` on `backend` with default parameters.
pub fn evaluate_averages(batch: &AverageBatch, backend: Backend) -> Result<(BatchOutput, Backend)> {
    let engine = Engine::new(backend)?;
    Ok((engine.evaluate_averages(batch)?, engine.backend()))
}

/// GPU-against-CPU comparison of one batch.
#[derive(Debug, Clone, PartialEq)]
pub struct ValidationReport {
    /// The GPU adapter used.
    pub adapter: String,
    /// Samples compared.
    pub samples: usize,
    /// Largest angular difference (radians) over samples both engines
    /// report as converged.
    pub max_error: f64,
    /// Mean angular difference (radians) over the same samples.
    pub mean_error: f64,
    /// Index of the sample with the largest difference.
    pub worst_sample: Option<usize>,
    /// Samples whose status differs between the engines.
    pub status_mismatches: usize,
    /// Wall time of the GPU evaluation (upload, compute and read-back).
    pub gpu_time: Duration,
    /// Wall time of the CPU evaluation.
    pub cpu_time: Duration,
}

/// Compares two outputs of the same batch sample by sample.
pub fn compare(gpu: &BatchOutput, cpu: &BatchOutput) -> (f64, f64, Option<usize>, usize) {
    let (mut max, mut sum, mut count, mut worst, mut mismatches) = (0.0f64, 0.0, 0usize, None, 0);
    for i in 0..gpu.len().min(cpu.len()) {
        if gpu.status[i] != cpu.status[i] {
            mismatches += 1;
            continue;
        }
        if gpu.status[i] != Status::Converged {
            continue;
        }
        let e = angle_between(&gpu.points[i], &cpu.points[i]);
        sum += e;
        count += 1;
        if e > max || worst.is_none() {
            max = e.max(max);
            worst = Some(i);
        }
    }
    mismatches += gpu.len().abs_diff(cpu.len());
    (
        max,
        if count > 0 { sum / count as f64 } else { 0.0 },
        worst,
        mismatches,
    )
}

fn report(
    gpu_engine: &GpuEngine,
    gpu: BatchOutput,
    cpu: BatchOutput,
    gpu_time: Duration,
    cpu_time: Duration,
) -> ValidationReport {
    let (max_error, mean_error, worst_sample, status_mismatches) = compare(&gpu, &cpu);
    let info = gpu_engine.adapter_info();
    ValidationReport {
        adapter: format!("{} ({:?})", info.name, info.backend),
        samples: cpu.len(),
        max_error,
        mean_error,
        worst_sample,
        status_mismatches,
        gpu_time,
        cpu_time,
    }
}

/// Runs `batch` on the GPU engine and on the CPU engine and compares them.
pub fn validate_curves(
    gpu: &GpuEngine,
    batch: &CurveBatch,
    gpu_params: &GpuParams,
    cpu_params: &CpuParams,
) -> Result<ValidationReport> {
    let t0 = Instant::now();
    let g = gpu.evaluate_curves(batch, gpu_params)?;
    let t1 = Instant::now();
    let c = cpu::evaluate_curves(batch, cpu_params);
    let t2 = Instant::now();
    Ok(report(gpu, g, c, t1 - t0, t2 - t1))
}

/// Runs the averages of `batch` on both engines and compares them.
pub fn validate_averages(
    gpu: &GpuEngine,
    batch: &AverageBatch,
    gpu_params: &GpuParams,
    cpu_params: &CpuParams,
) -> Result<ValidationReport> {
    let t0 = Instant::now();
    let g = gpu.evaluate_averages(batch, gpu_params)?;
    let t1 = Instant::now();
    let c = cpu::evaluate_averages(batch, cpu_params);
    let t2 = Instant::now();
    Ok(report(gpu, g, c, t1 - t0, t2 - t1))
}
