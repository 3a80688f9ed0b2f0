//! The engine as the command line sees it: the [`sphspline::Engine`] built
//! from the command's resolved [`sphspline::Policy`] and
//! [`sphspline::Iteration`] (`config.rs` maps the flags onto them), what was asked and what ran. Every
//! numerical decision (the `auto` threshold, the `f32` tolerance, routing
//! curves between the batch and the per-curve CPU path) is the library's.

use std::cell::RefCell;

use sphspline::batch::{AverageBatch, BatchOutput, CurveBatch};
use sphspline::{
    AverageList, AverageRequest, Backend, CurveRequest, CurveSample, Engine, Iteration, Policy,
    Ran, Result, UsedBackend, ValidationReport, BACKEND_ENV,
};

use super::error::{CliError, CliResult};

/// A ready engine with the command's iteration, the engine the command's
/// work is meant for (what was asked), and what ran it (what is reported).
/// The library routes each list of curves from what was asked
/// ([`Engine::evaluate_splines`]); a hand-over to the CPU changes only what
/// is reported.
pub struct Runner {
    engine: Engine,
    /// Each average's (or sample's) iteration.
    iteration: Iteration,
    /// The engine the run's work goes to, decided once for all of it.
    asked: UsedBackend,
    /// Why some call, meant for the GPU, ran on the CPU (the library handed
    /// it over, and says why in its output), so the run reports `"cpu"`.
    handoff: RefCell<Option<String>>,
}

impl std::fmt::Debug for Runner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.engine.fmt(f)
    }
}

impl Runner {
    /// The engine for `policy` (the command's [`Config`](super::config::Config);
    /// the backend after the environment override), for `work` samples (or
    /// averages) in all, each iterated as `iteration`: the library decides
    /// where that much work runs.
    ///
    /// # Errors
    /// A bad `SPHSPLINE_BACKEND` is a usage error (exit 2); `gpu` without an
    /// adapter, or a GPU that fails to start, a runtime failure (exit 1).
    pub fn new(policy: &Policy, iteration: &Iteration, work: usize) -> CliResult<Runner> {
        let engine = Engine::new(policy.for_work(work)).map_err(|e| CliError::from_lib("", &e))?;
        let asked = engine.backend_for(work, iteration);
        Ok(Runner {
            engine,
            iteration: *iteration,
            asked,
            handoff: RefCell::new(None),
        })
    }

    /// After a call meant for the GPU ran on the CPU because `--backend auto`
    /// handed it over (beyond the GPU's limits, or values `f32` cannot
    /// represent: `why`, which the commands print), the CPU is what ran.
    fn note_handoff(&self, used: UsedBackend, why: Option<&str>) {
        if self.engine.policy().backend == Backend::Auto && used == UsedBackend::Cpu {
            if let Some(why) = why {
                *self.handoff.borrow_mut() = Some(why.to_string());
            }
        }
    }

    /// `"gpu"` or `"cpu"`: what ran the batches so far (a writer that
    /// asks at its first sample gets the engine of that sample's batch).
    pub fn name(&self) -> &'static str {
        if self.handoff.borrow().is_some() {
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
    pub fn fallback_reason(&self) -> Option<String> {
        self.engine.fallback_reason()
    }

    /// Why `auto` handed a batch large enough for the GPU to the CPU (what
    /// the GPU's `f32` cannot represent, or `f64` precision without
    /// `SHADER_F64`), if it did.
    pub fn cpu_handoff_reason(&self) -> Option<String> {
        self.handoff.borrow().clone()
    }

    /// Whether `SPHSPLINE_BACKEND` chose the backend.
    pub fn env_override() -> Option<String> {
        std::env::var(BACKEND_ENV)
            .ok()
            .filter(|v| !v.trim().is_empty())
    }

    /// The algorithm each sample runs.
    pub fn algorithm(&self) -> sphspline::Algorithm {
        self.iteration.algorithm
    }

    /// Evaluates `batch` in pieces, in order (pieces of `piece` samples on
    /// the CPU; the GPU engine cuts its own chunks).
    pub fn evaluate_curves_streaming(
        &self,
        batch: &CurveBatch,
        piece: usize,
        sink: &mut dyn FnMut(usize, &BatchOutput) -> Result<()>,
    ) -> Result<UsedBackend> {
        let r = self.engine.evaluate_curves_streaming(
            batch,
            &self.iteration,
            piece,
            &mut |first, out| {
                // Before the sink: a writer names the backend at its first
                // sample.
                self.note_handoff(out.backend(), out.handoff());
                sink(first, out)
            },
        )?;
        self.note_handoff(r.backend, r.handoff.as_deref());
        Ok(r.backend)
    }

    /// Evaluates a list of curves in curve order, routed by the library
    /// ([`Engine::evaluate_splines_streaming`]).
    pub fn evaluate_splines_streaming(
        &self,
        curves: &[CurveRequest],
        sink: &mut dyn FnMut(&CurveSample) -> Result<()>,
    ) -> Result<Ran> {
        let mut noted = false;
        let r = self
            .engine
            .evaluate_splines_streaming(curves, &self.iteration, &mut |s| {
                // Before the sink: a writer names the backend at its first
                // sample.
                if !noted {
                    self.note_handoff(s.backend, s.handoff);
                    noted = true;
                }
                sink(s)
            });
        if let Ok(run) = &r {
            self.note_handoff(run.backend, run.handoff.as_deref());
        }
        r
    }

    /// Averages a list of point sets, routed by the library
    /// ([`Engine::evaluate_average_list`]).
    pub fn evaluate_average_list(&self, sets: &[AverageRequest]) -> Result<AverageList> {
        let r = self.engine.evaluate_average_list(sets, &self.iteration);
        if let Ok(out) = &r {
            self.note_handoff(out.backend, out.handoff.as_deref());
        }
        r
    }

    /// Averages a list of point sets up to the first without an average
    /// ([`Engine::evaluate_average_list_until_error`]).
    pub fn evaluate_average_list_until_error(
        &self,
        sets: &[AverageRequest],
    ) -> Result<AverageList> {
        let r = self
            .engine
            .evaluate_average_list_until_error(sets, &self.iteration);
        if let Ok(out) = &r {
            self.note_handoff(out.backend, out.handoff.as_deref());
        }
        r
    }

    /// Runs `batch` on the GPU and on the CPU and compares them; `None`
    /// without a GPU.
    pub fn validate_curves(&self, batch: &CurveBatch) -> Option<Result<ValidationReport>> {
        self.is_gpu()
            .then(|| self.engine.validate_curves(batch, &self.iteration))
    }

    /// Runs the averages of `batch` on both engines and compares them;
    /// `None` without a GPU.
    pub fn validate_averages(&self, batch: &AverageBatch) -> Option<Result<ValidationReport>> {
        self.is_gpu()
            .then(|| self.engine.validate_averages(batch, &self.iteration))
    }
}
