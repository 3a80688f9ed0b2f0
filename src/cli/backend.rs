//! The engine as the command line sees it: the [`sphspline::Engine`] built
//! from the command's resolved [`sphspline::Settings`] (`config.rs` maps the
//! flags onto them), what was asked and what ran. Every
//! numerical decision (the `auto` threshold, the `f32` tolerance, routing
//! curves between the batch and the per-curve CPU path) is the library's.

use sphspline::{
    Algorithm, AverageBatch, AverageList, AverageRequest, Backend, BatchOutput, CurveBatch,
    CurveRequest, CurveSample, Engine, Result, Settings, SplineRun, UsedBackend, ValidationReport,
    BACKEND_ENV,
};

use super::error::{CliError, CliResult};

/// A ready engine, the engine the command's work is meant for (what was
/// asked), and what ran it (what is reported). The library routes each
/// list of curves from what was asked ([`Engine::evaluate_splines`]); a
/// hand-over to the CPU changes only what is reported.
pub struct Runner {
    engine: Engine,
    /// The engine the run's work goes to, decided once for all of it.
    asked: UsedBackend,
    /// Some batch ran on the CPU although `asked` is the GPU (the library
    /// handed it over), so the run reports `"cpu"`.
    ran_cpu: std::cell::Cell<bool>,
    /// `--backend auto` (after the environment override): the library
    /// computes a batch beyond the GPU's limits on the CPU instead of
    /// failing, and the command says why.
    auto: bool,
}

impl std::fmt::Debug for Runner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.engine.fmt(f)
    }
}

impl Runner {
    /// The engine for `settings` (the command's [`Config`](super::config::Config);
    /// the backend after the environment override), for `work` samples (or
    /// averages) in all: the library decides where that much work runs.
    ///
    /// # Errors
    /// A bad `SPHSPLINE_BACKEND` is a usage error (exit 2); `gpu` without an
    /// adapter, or a GPU that fails to start, a runtime failure (exit 1).
    pub fn new(settings: &Settings, work: usize) -> CliResult<Runner> {
        let engine =
            Engine::new(settings.for_work(work)).map_err(|e| CliError::from_lib("", &e))?;
        let asked = engine.backend_for(work);
        Ok(Runner {
            auto: engine.settings().backend == Backend::Auto,
            engine,
            asked,
            ran_cpu: std::cell::Cell::new(false),
        })
    }

    /// After a batch meant for the GPU ran on the CPU (`used`) because
    /// `--backend auto` handed it over (beyond the GPU's limits, or values
    /// `f32` cannot represent: [`Runner::cpu_handoff_reason`], which the
    /// commands print), the CPU is what ran.
    fn note_handoff(&self, used: UsedBackend) {
        if self.auto && used == UsedBackend::Cpu && self.engine.cpu_handoff_reason().is_some() {
            self.ran_cpu.set(true);
        }
    }

    /// `"gpu"` or `"cpu"`: what ran the batches so far (a writer that
    /// asks at its first sample gets the engine of that sample's batch).
    pub fn name(&self) -> &'static str {
        if self.ran_cpu.get() {
            UsedBackend::Cpu.name()
        } else {
            self.asked.name()
        }
    }

    /// Whether the run's work is meant for the GPU (what was asked; a batch
    /// the library hands to the CPU does not change it).
    pub fn is_gpu(&self) -> bool {
        self.asked == UsedBackend::Gpu
    }

    /// What runs the batches, in one line.
    pub fn adapter(&self) -> String {
        self.engine.adapter()
    }

    /// Why `auto` fell back to the CPU, if it did.
    pub fn fallback_reason(&self) -> Option<&str> {
        self.engine.fallback_reason()
    }

    /// Why `auto` handed a batch large enough for the GPU to the CPU (what
    /// the GPU's `f32` cannot represent, or `f64` precision without
    /// `SHADER_F64`), if it did.
    pub fn cpu_handoff_reason(&self) -> Option<String> {
        self.engine.cpu_handoff_reason()
    }

    /// Whether `SPHSPLINE_BACKEND` chose the backend.
    pub fn env_override() -> Option<String> {
        std::env::var(BACKEND_ENV)
            .ok()
            .filter(|v| !v.trim().is_empty())
    }

    /// The algorithm each sample runs.
    pub fn algorithm(&self) -> Algorithm {
        self.engine.settings().algorithm
    }

    /// Evaluates `batch` in pieces, in order (pieces of `piece` samples on
    /// the CPU; the GPU engine cuts its own chunks).
    pub fn evaluate_curves_streaming(
        &self,
        batch: &CurveBatch,
        piece: usize,
        sink: &mut dyn FnMut(usize, &BatchOutput) -> Result<()>,
    ) -> Result<UsedBackend> {
        let r = self
            .engine
            .evaluate_curves_streaming(batch, piece, &mut |first, out| {
                // Before the sink: a writer names the backend at its first
                // sample.
                self.note_handoff(out.backend());
                sink(first, out)
            });
        if let Ok(used) = &r {
            self.note_handoff(*used);
        }
        r
    }

    /// Evaluates a list of curves in curve order, routed by the library
    /// ([`Engine::evaluate_splines_streaming`]).
    pub fn evaluate_splines_streaming(
        &self,
        curves: &[CurveRequest],
        sink: &mut dyn FnMut(&CurveSample) -> Result<()>,
    ) -> Result<SplineRun> {
        let mut noted = false;
        let r = self.engine.evaluate_splines_streaming(curves, &mut |s| {
            // Before the sink: a writer names the backend at its first
            // sample.
            if !noted {
                self.note_handoff(s.backend);
                noted = true;
            }
            sink(s)
        });
        if let Ok(run) = &r {
            self.note_handoff(run.backend);
        }
        r
    }

    /// Evaluates every average of `batch`.
    pub fn evaluate_averages(&self, batch: &AverageBatch) -> Result<BatchOutput> {
        let r = self.engine.evaluate_averages(batch);
        if let Ok(out) = &r {
            self.note_handoff(out.backend());
        }
        r
    }

    /// Averages a list of point sets, routed by the library
    /// ([`Engine::evaluate_average_list`]).
    pub fn evaluate_average_list(&self, sets: &[AverageRequest]) -> Result<AverageList> {
        let r = self.engine.evaluate_average_list(sets);
        if let Ok(out) = &r {
            self.note_handoff(out.backend);
        }
        r
    }

    /// Averages a list of point sets up to the first without an average
    /// ([`Engine::evaluate_average_list_until_error`]).
    pub fn evaluate_average_list_until_error(
        &self,
        sets: &[AverageRequest],
    ) -> Result<AverageList> {
        let r = self.engine.evaluate_average_list_until_error(sets);
        if let Ok(out) = &r {
            self.note_handoff(out.backend);
        }
        r
    }

    /// Why average `k` of `out` has no result ([`Engine::average_error`]).
    pub fn average_error(
        &self,
        batch: &AverageBatch,
        out: &BatchOutput,
        k: usize,
    ) -> Option<sphspline::Error> {
        self.engine.average_error(batch, out, k)
    }

    /// Runs `batch` on the GPU and on the CPU and compares them; `None`
    /// without a GPU.
    pub fn validate_curves(&self, batch: &CurveBatch) -> Option<Result<ValidationReport>> {
        self.is_gpu().then(|| self.engine.validate_curves(batch))
    }

    /// Runs the averages of `batch` on both engines and compares them;
    /// `None` without a GPU.
    pub fn validate_averages(&self, batch: &AverageBatch) -> Option<Result<ValidationReport>> {
        self.is_gpu().then(|| self.engine.validate_averages(batch))
    }
}
