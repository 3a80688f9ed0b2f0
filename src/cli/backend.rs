//! The engine as the command line sees it: [`sphspline::Engine`] built from
//! `--backend` (and `SPHSPLINE_BACKEND`, which overrides it), with the
//! iteration knobs applied to both the CPU and the GPU parameters.

use sphspline::engine::{validate_averages, validate_curves, BACKEND_ENV};
use sphspline::gpu::DEFAULT_GPU_TOLERANCE;
use sphspline::{
    Algorithm, AverageBatch, Backend, BatchOutput, CurveBatch, Engine, Result, ValidationReport,
};

use super::args::{AlgorithmArg, BackendArg};
use super::error::{CliError, CliResult};

/// With `--backend auto`, batches of fewer samples (or averages) than this
/// run on the CPU: the GPU's start-up (tens to hundreds of milliseconds)
/// outweighs its speed there, and the CPU computes in `f64`.
pub const AUTO_GPU_MIN_WORK: usize = 65_536;

/// Knobs given on the command line.
#[derive(Debug, Clone, Default)]
pub struct EngineKnobs {
    /// `--algorithm`.
    pub algorithm: Option<Algorithm>,
    /// `--tolerance`, for per-sample averages.
    pub tolerance: Option<f64>,
    /// `--max-iterations`, for per-sample averages.
    pub max_iterations: Option<u64>,
}

impl EngineKnobs {
    /// Knobs from the flags.
    pub fn new(
        algorithm: Option<AlgorithmArg>,
        tolerance: Option<f64>,
        max_iterations: Option<u64>,
    ) -> Self {
        EngineKnobs {
            algorithm: algorithm.map(|a| match a {
                AlgorithmArg::A1 => Algorithm::A1,
                AlgorithmArg::A2 => Algorithm::A2,
            }),
            tolerance,
            max_iterations,
        }
    }
}

/// A ready engine.
pub struct Runner {
    engine: Engine,
}

impl std::fmt::Debug for Runner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.engine.fmt(f)
    }
}

/// The library's backend for a `--backend` value.
pub fn backend(choice: BackendArg) -> Backend {
    match choice {
        BackendArg::Auto => Backend::Auto,
        BackendArg::Cpu => Backend::Cpu,
        BackendArg::Gpu => Backend::Gpu,
    }
}

impl Runner {
    /// The engine for `--backend` (after the environment override).
    ///
    /// # Errors
    /// A bad `SPHSPLINE_BACKEND` is a usage error (exit 2); `gpu` without an
    /// adapter, or a GPU that fails to start, a runtime failure (exit 1).
    ///
    /// `work` is the number of samples (or averages) to compute: with
    /// `--backend auto`, work below [`AUTO_GPU_MIN_WORK`] runs on the CPU
    /// (in `f64`), where starting a GPU device would cost more than it saves.
    pub fn new(choice: BackendArg, knobs: &EngineKnobs, work: usize) -> CliResult<Runner> {
        let wanted = match choice {
            BackendArg::Auto if work < AUTO_GPU_MIN_WORK => Backend::Cpu,
            c => backend(c),
        };
        let mut engine = Engine::new(wanted).map_err(|e| CliError::from_lib("", &e))?;
        if let Some(a) = knobs.algorithm {
            engine.cpu_params.algorithm = a;
            if let Some(g) = engine.gpu_mut() {
                g.set_algorithm(a);
            }
        }
        if let Some(t) = knobs.tolerance {
            engine.cpu_params.tolerance = t;
            // The GPU computes in f32: ask no more of it than its default.
            engine.gpu_params.tolerance = (t as f32).max(DEFAULT_GPU_TOLERANCE);
        }
        if let Some(m) = knobs.max_iterations {
            engine.cpu_params.max_iterations = usize::try_from(m).unwrap_or(usize::MAX);
            engine.gpu_params.max_iterations = u32::try_from(m).unwrap_or(u32::MAX);
        }
        Ok(Runner { engine })
    }

    /// `"gpu"` or `"cpu"`.
    pub fn name(&self) -> &'static str {
        self.engine.backend().name()
    }

    /// Whether the GPU runs the batches.
    pub fn is_gpu(&self) -> bool {
        self.engine.backend() == Backend::Gpu
    }

    /// What runs the batches, in one line.
    pub fn adapter(&self) -> String {
        self.engine.adapter()
    }

    /// Why `auto` fell back to the CPU, if it did.
    pub fn fallback_reason(&self) -> Option<&str> {
        self.engine.fallback_reason()
    }

    /// Whether `SPHSPLINE_BACKEND` chose the backend.
    pub fn env_override() -> Option<String> {
        std::env::var(BACKEND_ENV)
            .ok()
            .filter(|v| !v.trim().is_empty())
    }

    /// The algorithm each sample runs.
    pub fn algorithm(&self) -> Algorithm {
        match self.engine.gpu() {
            Some(g) => g.algorithm(),
            None => self.engine.cpu_params.algorithm,
        }
    }

    /// Evaluates `batch` in pieces, in order (pieces of `piece` samples on
    /// the CPU; the GPU engine cuts its own chunks).
    pub fn evaluate_curves_streaming(
        &self,
        batch: &CurveBatch,
        piece: usize,
        sink: &mut dyn FnMut(usize, &BatchOutput) -> Result<()>,
    ) -> Result<()> {
        self.engine.evaluate_curves_streaming(batch, piece, sink)
    }

    /// Evaluates every average of `batch`.
    pub fn evaluate_averages(&self, batch: &AverageBatch) -> Result<BatchOutput> {
        self.engine.evaluate_averages(batch)
    }

    /// Runs `batch` on the GPU and on the CPU and compares them; `None`
    /// without a GPU.
    pub fn validate_curves(&self, batch: &CurveBatch) -> Option<Result<ValidationReport>> {
        let g = self.engine.gpu()?;
        Some(validate_curves(
            g,
            batch,
            &self.engine.gpu_params,
            &self.engine.cpu_params,
        ))
    }

    /// Runs the averages of `batch` on both engines and compares them;
    /// `None` without a GPU.
    pub fn validate_averages(&self, batch: &AverageBatch) -> Option<Result<ValidationReport>> {
        let g = self.engine.gpu()?;
        Some(validate_averages(
            g,
            batch,
            &self.engine.gpu_params,
            &self.engine.cpu_params,
        ))
    }
}
