//! What a caller asks of the engines: one [`Settings`] for both, the
//! [`Backend`] requested and the [`UsedBackend`] that ran.
//!
//! The CPU engine computes in `f64`, the GPU engine in `f32` (or `f32`
//! polished in `f64`, [`Precision::F64`]); one set of
//! knobs serves both, translated here ([`Settings::cpu_params`],
//! [`Settings::gpu_params`]) so that no front end repeats the translation.

use std::fmt;
use std::str::FromStr;

use crate::average::{Algorithm, DEFAULT_MAX_ITERATIONS, DEFAULT_TOLERANCE};
use crate::cpu::CpuParams;
use crate::error::{Error, Result};
use crate::gpu::{GpuParams, DEFAULT_GPU_TOLERANCE};

/// Name of the environment variable that overrides the backend requested in
/// code (`SPHSPLINE_BACKEND=auto|cpu|gpu`), so that a deployed program can be
/// switched without a rebuild.
pub const BACKEND_ENV: &str = "SPHSPLINE_BACKEND";

/// Name of the environment variable that picks a GPU adapter by a substring
/// of its name (`SPHSPLINE_ADAPTER=lavapipe`).
pub const ADAPTER_ENV: &str = crate::gpu::ADAPTER_ENV;

/// With [`Backend::Auto`], batches of fewer samples (or averages) than this
/// run on the CPU: starting a GPU device (tens to hundreds of milliseconds)
/// outweighs its speed there, and the CPU computes in `f64`.
pub const AUTO_GPU_MIN_WORK: usize = 65_536;

/// Which engine a caller asks to evaluate a batch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub enum Backend {
    /// The GPU for batches of at least [`Settings::auto_gpu_min_work`] items
    /// if an adapter exists, else the CPU.
    #[default]
    Auto,
    /// The CPU engine (`f64`).
    Cpu,
    /// The GPU engine (`f32`); an error if there is no adapter.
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
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a value other than `auto`, `cpu` or
    /// `gpu`.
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

/// The arithmetic of the GPU engine's answers.
///
/// The CPU engine always computes in `f64`. On the GPU, [`Precision::F32`]
/// (default) answers to about `2e-7` rad; [`Precision::F64`] converges in
/// `f32` as before and then polishes every answer with one or two `f64`
/// Newton steps (`shaders/polish.wgsl`, with the crate's own `f64` `atan2`,
/// `sin` and `cos`), to within `1e-15` rad of the CPU engine. `F64` needs an
/// adapter with `SHADER_F64`: without it [`Backend::Gpu`] is an error that
/// says so and [`Backend::Auto`] uses the CPU.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub enum Precision {
    /// `f32` kernels alone.
    #[default]
    F32,
    /// `f32` kernels, then an `f64` polish to the CPU's stopping rule.
    F64,
}

impl Precision {
    /// Lower-case name (`"f32"`, `"f64"`).
    pub fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::F64 => "f64",
        }
    }
}

impl FromStr for Precision {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "f32" => Ok(Precision::F32),
            "f64" => Ok(Precision::F64),
            other => Err(Error::InvalidParameter(format!(
                "unknown precision {other:?}: expected f32 or f64"
            ))),
        }
    }
}

impl fmt::Display for Precision {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The engine that actually evaluated a batch (never "auto").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub enum UsedBackend {
    /// The CPU engine, in `f64`.
    #[default]
    Cpu,
    /// The GPU engine, in `f32`.
    Gpu,
}

impl UsedBackend {
    /// Lower-case name (`"cpu"`, `"gpu"`), as written in reports and files.
    pub fn name(self) -> &'static str {
        match self {
            UsedBackend::Cpu => "cpu",
            UsedBackend::Gpu => "gpu",
        }
    }
}

impl fmt::Display for UsedBackend {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Knobs of both engines.
///
/// ```
/// use sphspline::{Algorithm, Backend, Settings};
/// let s = Settings { backend: Backend::Cpu, algorithm: Algorithm::A1, ..Settings::default() };
/// assert_eq!(s.tolerance, 1e-15);
/// assert!(s.check().is_ok());
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// The engine requested (after the [`BACKEND_ENV`] override, applied
    /// when an [`Engine`](crate::Engine) is made).
    pub backend: Backend,
    /// The iteration run per sample or average.
    pub algorithm: Algorithm,
    /// Residual tolerance `|sum_i w_i log_q(p_i)|` in radians, for the CPU
    /// (`f64`). The GPU computes in `f32` and stops at
    /// `max(tolerance as f32, DEFAULT_GPU_TOLERANCE)` (`1e-7`): it is asked
    /// no more than `f32` gives.
    pub tolerance: f64,
    /// Iteration cap per sample or average (at least 1); an item that reaches
    /// it is reported as [`Status::NotConverged`](crate::Status::NotConverged).
    pub max_iterations: usize,
    /// [`Backend::Auto`] runs batches of fewer samples (or averages) than
    /// this on the CPU; default [`AUTO_GPU_MIN_WORK`].
    pub auto_gpu_min_work: usize,
    /// The GPU's arithmetic (default [`Precision::F32`]); the CPU always
    /// computes in `f64`.
    pub precision: Precision,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            backend: Backend::Auto,
            algorithm: Algorithm::A2,
            tolerance: DEFAULT_TOLERANCE,
            max_iterations: DEFAULT_MAX_ITERATIONS,
            auto_gpu_min_work: AUTO_GPU_MIN_WORK,
            precision: Precision::F32,
        }
    }
}

impl Settings {
    /// Default settings on `backend`.
    pub fn with_backend(backend: Backend) -> Settings {
        Settings {
            backend,
            ..Settings::default()
        }
    }

    /// These settings with the [`Backend::Auto`] decision taken once for
    /// `work` samples (or averages) in all, for a front end that splits its
    /// work into several batches: below [`Settings::auto_gpu_min_work`] the
    /// backend becomes [`Backend::Cpu`]; at or above it every batch may go to
    /// the GPU (threshold 0). Other backends are unchanged.
    ///
    /// ```
    /// use sphspline::{Backend, Settings};
    /// assert_eq!(Settings::default().for_work(10).backend, Backend::Cpu);
    /// assert_eq!(Settings::default().for_work(1 << 20).auto_gpu_min_work, 0);
    /// ```
    pub fn for_work(&self, work: usize) -> Settings {
        let mut s = self.clone();
        if s.backend == Backend::Auto {
            if work < s.auto_gpu_min_work {
                s.backend = Backend::Cpu;
            } else {
                s.auto_gpu_min_work = 0;
            }
        }
        s
    }

    /// Checks the knobs.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a tolerance that is not a positive
    /// finite number, or an iteration cap of 0.
    pub fn check(&self) -> Result<()> {
        if !(self.tolerance.is_finite() && self.tolerance > 0.0) {
            return Err(Error::InvalidParameter(format!(
                "tolerance must be a positive finite number, got {}",
                self.tolerance
            )));
        }
        if self.max_iterations == 0 {
            return Err(Error::InvalidParameter(
                "max_iterations must be at least 1".into(),
            ));
        }
        Ok(())
    }

    /// The CPU engine's parameters.
    pub(crate) fn cpu_params(&self) -> CpuParams {
        CpuParams {
            algorithm: self.algorithm,
            tolerance: self.tolerance,
            max_iterations: self.max_iterations,
        }
    }

    /// The GPU engine's parameters: the tolerance in `f32`, no tighter than
    /// the GPU's default, the cap saturated to `u32`.
    pub(crate) fn gpu_params(&self) -> GpuParams {
        GpuParams {
            max_iterations: u32::try_from(self.max_iterations).unwrap_or(u32::MAX),
            tolerance: (self.tolerance as f32).max(DEFAULT_GPU_TOLERANCE),
            precision: self.precision,
            tolerance_f64: self.tolerance,
        }
    }

    /// The parameters of one CPU average under these settings.
    pub fn average_params(&self) -> crate::AverageParams {
        crate::AverageParams {
            algorithm: self.algorithm,
            tolerance: self.tolerance,
            max_iterations: self.max_iterations,
            initial: None,
        }
    }
}
