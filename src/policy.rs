//! Where work runs: the [`Policy`] an [`Engine`](crate::Engine) is made
//! with (the [`Backend`] requested and the automatic threshold), and the
//! [`UsedBackend`] that ran, which every output reports with the reason for
//! any hand-over to the CPU. The numerical knobs are not here: they go with
//! each call ([`Iteration`](crate::Iteration)).

use std::fmt;
use std::str::FromStr;

use crate::error::{Error, Result};

/// Name of the environment variable that overrides the backend requested in
/// code (`SPHSPLINE_BACKEND=auto|cpu|gpu`), so that a deployed program can be
/// switched without a rebuild.
pub const BACKEND_ENV: &str = "SPHSPLINE_BACKEND";

/// Name of the environment variable that picks a GPU adapter by a substring
/// of its name (`SPHSPLINE_ADAPTER=lavapipe`).
pub const ADAPTER_ENV: &str = "SPHSPLINE_ADAPTER";

/// With [`Backend::Auto`], batches of fewer samples (or averages) than this
/// run on the CPU: starting a GPU device (tens to hundreds of milliseconds)
/// outweighs its speed there, and the CPU computes in `f64`.
const AUTO_GPU_MIN_WORK: usize = 65_536;

/// Which engine a caller asks to evaluate a batch.
///
/// ```
/// use sphspline::{Backend, Engine, Iteration, UsedBackend};
/// // Names as the command line and SPHSPLINE_BACKEND take them.
/// assert_eq!(" GPU ".parse::<Backend>()?, Backend::Gpu);
/// let e = "fpga".parse::<Backend>().unwrap_err();
/// assert!(e.to_string().ends_with("expected auto, cpu or gpu"));
/// // The CPU backend opens no device and runs work of any size, in f64.
/// let engine = Engine::new(Backend::Cpu)?;
/// assert_eq!(engine.backend_for(1 << 30, &Iteration::default()), UsedBackend::Cpu);
/// # Ok::<(), sphspline::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub enum Backend {
    /// The GPU for batches of at least [`Policy::auto_gpu_min_work`] items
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

/// The engine that actually evaluated a batch (never "auto").
///
/// ```
/// use sphspline::{Backend, UsedBackend};
/// // The names written in reports read back as the backend to ask for.
/// for used in [UsedBackend::Cpu, UsedBackend::Gpu] {
///     let asked: Backend = used.to_string().parse()?;
///     assert_eq!(asked.name(), used.name());
/// }
/// # Ok::<(), sphspline::Error>(())
/// ```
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

/// What an [`Engine`](crate::Engine) is made with: the backend asked for
/// and, for [`Backend::Auto`], the work from which a call goes to the GPU.
///
/// ```
/// use sphspline::{Backend, Policy};
/// let p = Policy::from(Backend::Auto);
/// assert_eq!(p, Policy::default());
/// assert_eq!(p.for_work(10).backend, Backend::Cpu);
/// assert_eq!(p.for_work(1 << 20).auto_gpu_min_work, 0);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Policy {
    /// The engine requested (after the [`BACKEND_ENV`] override, applied
    /// when an [`Engine`](crate::Engine) is made).
    pub backend: Backend,
    /// [`Backend::Auto`] runs calls of fewer samples (or averages) than this
    /// on the CPU; by default 65,536, below which starting a device
    /// outweighs the GPU's speed.
    pub auto_gpu_min_work: usize,
}

impl Default for Policy {
    fn default() -> Self {
        Policy {
            backend: Backend::Auto,
            auto_gpu_min_work: AUTO_GPU_MIN_WORK,
        }
    }
}

impl From<Backend> for Policy {
    fn from(backend: Backend) -> Self {
        Policy {
            backend,
            ..Policy::default()
        }
    }
}

impl Policy {
    /// This policy with the [`Backend::Auto`] decision taken once for
    /// `work` samples (or averages) in all, for a front end that splits its
    /// work into several calls: below [`Policy::auto_gpu_min_work`] the
    /// backend becomes [`Backend::Cpu`]; at or above it every call may go to
    /// the GPU (threshold 0). Other backends are unchanged.
    pub fn for_work(&self, work: usize) -> Policy {
        let mut p = *self;
        if p.backend == Backend::Auto {
            if work < p.auto_gpu_min_work {
                p.backend = Backend::Cpu;
            } else {
                p.auto_gpu_min_work = 0;
            }
        }
        p
    }
}
