//! The engine: a GPU device (or none) and the [`Policy`] that says where
//! work runs; the numerical knobs ([`Iteration`]) go with each call, so one
//! engine (and one device per process) serves any mix of them. Here also
//! the GPU-against-CPU validation.
//!
//! [`Backend::Cpu`] never touches the GPU. [`Backend::Gpu`] opens the
//! process's device when the [`Engine`] is made (an error without an
//! adapter). [`Backend::Auto`] runs calls smaller than
//! [`Policy::auto_gpu_min_work`] on the CPU and opens the device the first
//! time a call is big enough; without an adapter it uses the CPU
//! ([`Engine::fallback_reason`] says why). The device is opened once per
//! process and shared by every engine made with [`Engine::new`]
//! ([`Engine::from_device`] uses a caller's). The environment variable
//! [`BACKEND_ENV`](crate::BACKEND_ENV) (`SPHSPLINE_BACKEND`) overrides the
//! backend requested in code. Every output says which engine ran it
//! ([`BatchOutput::backend`]) and why work meant for the GPU ran on the CPU
//! ([`BatchOutput::handoff`]), and keeps the first failed item as a located
//! error ([`BatchOutput::check`]).

use std::fmt;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use crate::batch::{AverageBatch, BatchOutput, CurveBatch, SampleCursor, Status};
use crate::bspline::{basis_funs, find_span};
use crate::cpu;
use crate::error::{Error, Result};
use crate::gpu::{GpuEngine, GpuParams, MAX_GPU_DEGREE};
use crate::iteration::{Iteration, Precision};
use crate::location::Location;
use crate::policy::{Backend, Policy, UsedBackend};
use crate::sphere::{angle_between, log_map, norm};

/// The process's GPU engine (device and pipelines), or why none opened:
/// opened on the first call that wants it and kept, so that every
/// [`Engine::new`] shares one device whatever its policy or the calls'
/// iterations.
static PROCESS_GPU: OnceLock<Result<GpuEngine>> = OnceLock::new();

/// How a call ran: the engine that ran its batch, and why work meant for the
/// GPU ran on the CPU, if it did (what `f32` cannot represent, a batch
/// beyond the GPU's limits, `f64` precision without `SHADER_F64`).
///
/// ```
/// use sphspline::{Backend, CurveRequest, Engine, Iteration, Ran, Samples, SphereBSpline, UsedBackend};
/// let c = SphereBSpline::new(&[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], 1, None)?;
/// let req = CurveRequest { curve: &c, samples: Samples::Even(10) };
/// // Ten samples are too few for a device to pay: Auto keeps them on the CPU,
/// // which is the policy's choice, not a hand-over.
/// let engine = Engine::new(Backend::Auto)?;
/// let ran = engine.evaluate_splines_streaming(&[req], &Iteration::default(), &mut |_| Ok(()))?;
/// assert_eq!(ran, Ran { backend: UsedBackend::Cpu, handoff: None });
/// # Ok::<(), sphspline::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Ran {
    /// The engine that ran the batch.
    pub backend: UsedBackend,
    /// Why [`Backend::Auto`] handed the call's GPU work to the CPU.
    pub handoff: Option<String>,
}

/// A ready engine: the [`Policy`], and the GPU engine once one is needed.
///
/// ```
/// use sphspline::{AverageRequest, Backend, Engine, Iteration, UsedBackend};
/// // Constructing an engine for CPU work opens no device.
/// let engine = Engine::new(Backend::Cpu).unwrap();
/// let points = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0];
/// let sets = AverageRequest::from_arrays(&points, None, 1, 2, 3).unwrap();
/// let out = engine.evaluate_average_list(&sets, &Iteration::default()).unwrap();
/// let h = 0.5f64.sqrt();
/// let p = &out.averages[0].as_ref().unwrap().point;
/// assert!((p[0] - h).abs() < 1e-15 && (p[1] - h).abs() < 1e-15);
/// assert_eq!(out.backend, UsedBackend::Cpu);
/// ```
pub struct Engine {
    policy: Policy,
    /// A caller's device ([`Engine::from_device`]); `None`: the process's.
    own: Option<GpuEngine>,
}

impl fmt::Debug for Engine {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Engine")
            .field("policy", &self.policy)
            .field("adapter", &self.adapter())
            .field("fallback", &self.fallback_reason())
            .finish()
    }
}

impl Engine {
    /// An engine with `policy` (after the [`BACKEND_ENV`](crate::BACKEND_ENV)
    /// override; a [`Backend`] converts). Only [`Backend::Gpu`] opens the
    /// device here; [`Backend::Auto`] opens it on the first call worth it.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for an invalid
    /// [`BACKEND_ENV`](crate::BACKEND_ENV) value; [`Error::NoAdapter`] or
    /// [`Error::Gpu`] for [`Backend::Gpu`] without a working adapter.
    pub fn new(policy: impl Into<Policy>) -> Result<Engine> {
        let policy = policy.into();
        let engine = Engine {
            policy: Policy {
                backend: policy.backend.with_env_override()?,
                ..policy
            },
            own: None,
        };
        if engine.policy.backend == Backend::Gpu {
            if let Err(e) = PROCESS_GPU.get_or_init(GpuEngine::new) {
                return Err(e.clone());
            }
        }
        Ok(engine)
    }

    /// An engine on a device the application already has (a renderer's,
    /// say): the GPU engine builds its pipelines on it, and calls that go
    /// to the GPU run there. `policy` still decides what runs where
    /// ([`Backend::Cpu`] uses the CPU alone).
    ///
    /// # Errors
    /// As [`Engine::new`]; [`Error::Gpu`] when the pipelines cannot be built.
    pub fn from_device(
        device: wgpu::Device,
        queue: wgpu::Queue,
        policy: impl Into<Policy>,
    ) -> Result<Engine> {
        let policy = policy.into();
        Ok(Engine {
            own: Some(GpuEngine::from_device(device, queue)?),
            policy: Policy {
                backend: policy.backend.with_env_override()?,
                ..policy
            },
        })
    }

    /// The GPU engine, opening the process's on first call (for
    /// [`Backend::Auto`] and [`Backend::Gpu`]); `None` for [`Backend::Cpu`]
    /// or when no adapter works.
    pub(crate) fn gpu(&self) -> Option<&GpuEngine> {
        if self.policy.backend == Backend::Cpu {
            return None;
        }
        match &self.own {
            Some(g) => Some(g),
            None => PROCESS_GPU.get_or_init(GpuEngine::new).as_ref().ok(),
        }
    }

    /// The GPU adapter calls go to, opening the device if none is open yet
    /// (for [`Backend::Auto`] and [`Backend::Gpu`]); `None` for
    /// [`Backend::Cpu`] or when no adapter works (see
    /// [`Engine::fallback_reason`]).
    pub fn gpu_adapter_info(&self) -> Option<wgpu::AdapterInfo> {
        self.gpu().map(|g| g.adapter_info().clone())
    }

    /// The GPU engine when `used` is [`UsedBackend::Gpu`]; nothing is opened
    /// otherwise.
    fn gpu_if(&self, used: UsedBackend) -> Option<&GpuEngine> {
        match used {
            UsedBackend::Gpu => self.gpu(),
            UsedBackend::Cpu => None,
        }
    }

    /// The policy in force (the backend after the environment override).
    pub fn policy(&self) -> &Policy {
        &self.policy
    }

    /// Why [`Backend::Auto`] uses the CPU for lack of a GPU, once it tried
    /// one; `None` otherwise.
    pub fn fallback_reason(&self) -> Option<String> {
        if self.own.is_some() || self.policy.backend == Backend::Cpu {
            return None;
        }
        match PROCESS_GPU.get() {
            Some(Err(e)) => Some(e.to_string()),
            _ => None,
        }
    }

    /// The engine that a call of `work` samples (or averages) iterated as
    /// `it` goes to: [`Backend::Auto`] sends work below
    /// [`Policy::auto_gpu_min_work`] to the CPU, and larger work to the GPU
    /// if one opens (opened here on first need).
    ///
    /// With [`Precision::F64`] on an adapter without `SHADER_F64`,
    /// [`Backend::Auto`] uses the CPU (the outputs say why);
    /// [`Backend::Gpu`] goes to the GPU, which refuses the batch with that
    /// reason.
    pub fn backend_for(&self, work: usize, it: &Iteration) -> UsedBackend {
        self.decide(work, it).backend
    }

    /// [`Engine::backend_for`], with the reason for a hand-over.
    fn decide(&self, work: usize, it: &Iteration) -> Ran {
        let cpu = |handoff| Ran {
            backend: UsedBackend::Cpu,
            handoff,
        };
        match self.policy.backend {
            Backend::Cpu => cpu(None),
            Backend::Auto if work < self.policy.auto_gpu_min_work => cpu(None),
            _ => match self.gpu() {
                Some(g)
                    if self.policy.backend == Backend::Auto
                        && it.precision == Precision::F64
                        && !g.supports_f64() =>
                {
                    cpu(Some(format!(
                        "precision f64 needs SHADER_F64, which the adapter {} lacks",
                        g.adapter_info().name
                    )))
                }
                Some(_) => Ran {
                    backend: UsedBackend::Gpu,
                    handoff: None,
                },
                None => cpu(None),
            },
        }
    }

    /// Why [`Backend::Auto`] computes on the CPU a batch the GPU refused
    /// with `e`: one beyond the GPU's limits ([`Error::BatchTooLarge`], an
    /// input array larger than one storage binding); `None` when `e` is the
    /// call's failure (only [`Backend::Gpu`] fails for the GPU's limits).
    fn hands_over(&self, e: &Error) -> Option<String> {
        (self.policy.backend == Backend::Auto && matches!(e.root(), Error::BatchTooLarge(_)))
            .then(|| e.to_string())
    }

    /// The GPU's result, or, when there was none (`gpu` is `None`: the CPU
    /// was chosen) or the GPU refused work [`Engine::hands_over`] moves to
    /// the CPU, `cpu()`, with `ran` saying so; any other GPU error is the
    /// call's.
    fn or_on_the_cpu<T>(
        &self,
        gpu: Option<Result<T>>,
        ran: &mut Ran,
        cpu: impl FnOnce() -> T,
    ) -> Result<T> {
        match gpu {
            Some(Ok(out)) => Ok(out),
            Some(Err(e)) => {
                let why = self.hands_over(&e).ok_or(e)?;
                *ran = Ran {
                    backend: UsedBackend::Cpu,
                    handoff: Some(why),
                };
                Ok(cpu())
            }
            None => Ok(cpu()),
        }
    }

    /// The engine for `batch`: as [`Engine::backend_for`], except that
    /// [`Backend::Auto`] keeps curves of degree above the GPU's maximum on
    /// the CPU, and batches whose knots or parameters the GPU's `f32`
    /// cannot represent ([`crate::gpu::check_representable`], saying why);
    /// [`Backend::Gpu`] then fails with that reason instead.
    fn curve_backend(&self, batch: &CurveBatch, it: &Iteration) -> Ran {
        let too_high = batch.curves.iter().any(|c| c.degree > MAX_GPU_DEGREE);
        let auto = self.policy.backend == Backend::Auto;
        let ran = self.decide(batch.len(), it);
        match ran.backend {
            UsedBackend::Gpu if too_high && auto => Ran::default(),
            UsedBackend::Gpu if auto => match crate::gpu::check_representable(batch) {
                Ok(()) => ran,
                Err(e) => Ran {
                    backend: UsedBackend::Cpu,
                    handoff: Some(e.to_string()),
                },
            },
            _ => ran,
        }
    }

    /// A one-line description of what runs large batches: the GPU adapter's
    /// name and driver once one is open, else the CPU with its thread count.
    pub fn adapter(&self) -> String {
        let open = match &self.own {
            Some(g) => Some(g),
            None => PROCESS_GPU.get().and_then(|g| g.as_ref().ok()),
        };
        match open.filter(|_| self.policy.backend != Backend::Cpu) {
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

    #[doc(hidden)]
    /// Evaluates every sample of `batch`, each iterated as `it`.
    ///
    /// ```
    /// use sphspline::{Backend, Engine, Iteration, Samples};
    /// use sphspline::batch::CurveBatch;
    /// let cps = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
    /// let batch = CurveBatch::from_arrays(&cps, 1, 3, 3, 2, None, Samples::Even(5)).unwrap();
    /// let engine = Engine::new(Backend::Cpu).unwrap();
    /// let out = engine.evaluate_curves(&batch, &Iteration::default()).unwrap();
    /// out.check().unwrap();
    /// assert_eq!(out.coords().len(), 5 * 3);
    /// assert_eq!(out.point(4), &[0.0, 0.0, 1.0][..]);
    /// ```
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a bad `it`; GPU failures
    /// ([`Error::Gpu`]; [`Error::BatchTooLarge`] with [`Backend::Gpu`],
    /// where [`Backend::Auto`] computes such a batch on the CPU and says why
    /// in [`BatchOutput::handoff`]) and, on the GPU, curves above its maximum
    /// degree. Items that do not converge are not errors here: see
    /// [`BatchOutput::check`].
    pub fn evaluate_curves(&self, batch: &CurveBatch, it: &Iteration) -> Result<BatchOutput> {
        it.check()?;
        let mut ran = self.curve_backend(batch, it);
        // `ran.backend` is Gpu only when the GPU engine opened.
        let gpu = self
            .gpu_if(ran.backend)
            .map(|g| g.evaluate_curves(batch, &GpuParams::from(it)));
        let mut out = self.or_on_the_cpu(gpu, &mut ran, || cpu::evaluate_curves(batch, it))?;
        finish_curves(batch, 0, &mut out, &ran);
        Ok(out)
    }

    #[doc(hidden)]
    /// Evaluates `batch` in pieces, calling `sink(first_sample, piece)` in
    /// order, so that a batch far larger than memory can be streamed to a
    /// file (pieces of `piece` samples on the CPU; the GPU engine cuts its
    /// own chunks). Returns how the call ran.
    ///
    /// # Errors
    /// As [`Engine::evaluate_curves`], and the first error of `sink`.
    pub fn evaluate_curves_streaming(
        &self,
        batch: &CurveBatch,
        it: &Iteration,
        piece: usize,
        sink: &mut dyn FnMut(usize, &BatchOutput) -> Result<()>,
    ) -> Result<Ran> {
        it.check()?;
        let mut ran = self.curve_backend(batch, it);
        let gpu = self.gpu_if(ran.backend).map(|g| {
            let mut started = false;
            let r = g.evaluate_curves_streaming(batch, &GpuParams::from(it), &mut |first, out| {
                started = true;
                let mut out = out.clone();
                finish_curves(batch, first, &mut out, &ran);
                sink(first, &out)
            });
            (r, started)
        });
        match gpu {
            // Nothing was handed to the sink yet: the CPU can still take it all.
            Some((Err(e), false)) => self.or_on_the_cpu(Some(Err(e)), &mut ran, || ())?,
            Some((r, _)) => {
                r?;
                return Ok(ran);
            }
            None => {}
        }
        let piece = piece.max(1);
        let mut start = 0;
        while start < batch.len() {
            let end = (start + piece).min(batch.len());
            let mut out = cpu::evaluate_curve_range(batch, start..end, it);
            finish_curves(batch, start, &mut out, &ran);
            sink(start, &out)?;
            start = end;
        }
        Ok(ran)
    }

    #[doc(hidden)]
    /// Evaluates every average of `batch`, iterated as `it`, with the
    /// residual of each in `f64`.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a bad `it`; GPU failures. Averages
    /// that do not converge or do not exist are not errors here: see
    /// [`BatchOutput::check`].
    pub fn evaluate_averages(&self, batch: &AverageBatch, it: &Iteration) -> Result<BatchOutput> {
        it.check()?;
        let mut ran = self.decide(batch.len(), it);
        let gpu = self
            .gpu_if(ran.backend)
            .map(|g| g.evaluate_averages(batch, &GpuParams::from(it)));
        let mut out = self.or_on_the_cpu(gpu, &mut ran, || cpu::evaluate_averages(batch, it))?;
        out.backend = ran.backend;
        out.handoff = ran.handoff;
        out.dims = batch.sets.iter().map(|d| d.dim as u8).collect();
        out.residuals = average_residuals(batch, &out);
        out.failure = out
            .status
            .iter()
            .position(|&s| s != Status::Converged)
            .and_then(|i| batch.error(&out, i, it));
        Ok(out)
    }

    #[doc(hidden)]
    /// Runs `batch` on the GPU engine and on the CPU engine, both iterated
    /// as `it`, and compares them.
    ///
    /// # Errors
    /// [`Error::NoAdapter`] without a GPU (or with [`Backend::Cpu`]); GPU
    /// failures.
    pub fn validate_curves(&self, batch: &CurveBatch, it: &Iteration) -> Result<ValidationReport> {
        it.check()?;
        validate_curves(self.require_gpu()?, batch, &GpuParams::from(it), it)
    }

    #[doc(hidden)]
    /// Runs the averages of `batch` on both engines and compares them.
    ///
    /// # Errors
    /// As [`Engine::validate_curves`].
    pub fn validate_averages(
        &self,
        batch: &AverageBatch,
        it: &Iteration,
    ) -> Result<ValidationReport> {
        it.check()?;
        validate_averages(self.require_gpu()?, batch, &GpuParams::from(it), it)
    }

    fn require_gpu(&self) -> Result<&GpuEngine> {
        self.gpu().ok_or_else(|| {
            Error::NoAdapter(
                self.fallback_reason()
                    .unwrap_or_else(|| "the CPU backend was asked for".to_string()),
            )
        })
    }
}

/// Fills the dims, backend, hand-over and first failure of a piece of curve
/// output starting at sample `first`.
fn finish_curves(batch: &CurveBatch, first: usize, out: &mut BatchOutput, ran: &Ran) {
    out.backend = ran.backend;
    out.handoff.clone_from(&ran.handoff);
    let mut cursor = SampleCursor::default();
    out.dims = (first..first + out.len())
        .map(|i| batch.curves[cursor.sample(batch, i).0 as usize].dim as u8)
        .collect();
    out.failure = out
        .status
        .iter()
        .position(|&s| s != Status::Converged)
        .map(|k| curve_failure(batch, first + k, out, k));
}

/// Sample `i` of `batch` (at `out[k]`) as a located error: its curve, its
/// index within the curve and its parameter.
fn curve_failure(batch: &CurveBatch, i: usize, out: &BatchOutput, k: usize) -> Error {
    let (c, t) = batch.sample(i);
    let desc = &batch.curves[c as usize];
    let within = if i < batch.even_len() {
        i - desc.even_offset as usize
    } else {
        batch.pairs[..i - batch.even_len()]
            .iter()
            .filter(|p| p.curve == c)
            .count()
    };
    sample_error(batch, c as usize, t, out, k)
        .at(Location::Sample {
            index: within,
            t: Some(t),
        })
        .at(Location::Curve { index: c as usize })
}

/// Why the sample of curve `c` at `t` (at `out[k]`, not converged) failed,
/// unlocated: [`Error::NoConvergence`] with its residual, or
/// [`Error::IllPosed`] with the margin of the control points blended there.
pub(crate) fn sample_error(
    batch: &CurveBatch,
    c: usize,
    t: f64,
    out: &BatchOutput,
    k: usize,
) -> Error {
    match out.status[k] {
        Status::NotConverged => Error::NoConvergence {
            iterations: out.iterations[k] as usize,
            residual: curve_residual(batch, c, t, &out.points[k]),
        },
        // The blended control points of the span hold the origin in their
        // hull: the CPU's own check gives the margin.
        _ => Error::IllPosed {
            margin: span_margin(batch, c, t),
        },
    }
}

/// The basis weights of curve `c` at `t` and the first control point they
/// apply to.
fn blend(batch: &CurveBatch, c: usize, t: f64) -> (usize, Vec<f64>) {
    let desc = &batch.curves[c];
    let knots = batch.curve_knots(desc);
    let (k, n) = (desc.degree as usize, desc.point_count as usize);
    let span = find_span(knots, k, n, t);
    let mut w = vec![0.0; k + 1];
    basis_funs(knots, k, span, t, &mut w);
    (desc.point_offset as usize + span - k, w)
}

/// `|sum_j N_j(t) log_q(p_j)|` at `q` on curve `c`.
fn curve_residual(batch: &CurveBatch, c: usize, t: f64, q: &[f64; 4]) -> f64 {
    let dim = batch.curves[c].dim as usize;
    let (first, w) = blend(batch, c, t);
    let pts = batch.points[first..first + w.len()]
        .iter()
        .map(|p| &p[..dim]);
    residual(pts, &w, &q[..dim])
}

/// Distance from the origin to the hull of the control points blended at
/// `t` (0 up to rounding when no average exists there).
fn span_margin(batch: &CurveBatch, c: usize, t: f64) -> f64 {
    let dim = batch.curves[c].dim as usize;
    let (first, w) = blend(batch, c, t);
    let flat: Vec<f64> = batch.points[first..first + w.len()]
        .iter()
        .flat_map(|p| p[..dim].iter().copied())
        .collect();
    match crate::hemisphere::find_hemisphere(&flat, dim, |i| w[i] > 0.0, None) {
        crate::hemisphere::Hemisphere::None { margin } => margin,
        _ => 0.0,
    }
}

/// `|sum_i w_i log_q(p_i)|` (points unit, weights summing to 1).
fn residual<'a>(points: impl Iterator<Item = &'a [f64]>, weights: &[f64], q: &[f64]) -> f64 {
    let mut g = [0.0; 4];
    let mut l = [0.0; 4];
    let n = q.len();
    for (p, &w) in points.zip(weights) {
        if w == 0.0 {
            continue;
        }
        log_map(q, p, &mut l[..n]);
        g.iter_mut().zip(&l[..n]).for_each(|(gk, lk)| *gk += w * lk);
    }
    norm(&g[..n])
}

/// The residual of every average of `batch` at the points of `out` (0 for
/// ill-posed sets, which have no point).
fn average_residuals(batch: &AverageBatch, out: &BatchOutput) -> Vec<f64> {
    use rayon::prelude::*;
    batch
        .sets
        .par_iter()
        .zip(out.points.par_iter().zip(out.status.par_iter()))
        .with_min_len(1024)
        .map(|(desc, (q, s))| {
            if *s == Status::IllPosed {
                return 0.0;
            }
            let dim = desc.dim as usize;
            let range = desc.point_offset as usize..(desc.point_offset + desc.point_count) as usize;
            residual(
                batch.points[range.clone()].iter().map(|p| &p[..dim]),
                &batch.weights[range],
                &q[..dim],
            )
        })
        .collect()
}

/// GPU-against-CPU comparison of one batch.
///
/// ```
/// use sphspline::{Backend, CurveRequest, Engine, Error, Iteration, Samples, SphereBSpline};
/// let c = SphereBSpline::new(&[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], 1, None)?;
/// let req = CurveRequest { curve: &c, samples: Samples::Even(100) };
/// // The comparison needs a GPU: an engine kept on the CPU says so.
/// let e = Engine::new(Backend::Cpu)?.validate_splines(&[req], &Iteration::default()).unwrap_err();
/// assert!(matches!(e.root(), Error::NoAdapter(_)));
/// # Ok::<(), sphspline::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct ValidationReport {
    /// The GPU adapter used.
    pub adapter: String,
    /// Samples in the batch.
    pub samples: usize,
    /// Samples of the GPU run that the GPU left to the CPU
    /// ([`BatchOutput::cpu_decided`]); they are left out of the errors
    /// below, which compare what the GPU itself computed.
    pub cpu_decided: usize,
    /// Samples whose points were compared: converged on both engines and
    /// computed by the GPU itself. The errors below are over these.
    pub compared: usize,
    /// Largest angular difference (radians) over samples both engines
    /// report as converged, the GPU's own answer (not decided on the CPU).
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

/// The sample-by-sample comparison of two outputs of one batch
/// ([`compare`]): what [`ValidationReport`] summarises and what the GPU
/// tests assert on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Comparison {
    /// Largest angular difference (radians) over samples both outputs
    /// report as converged.
    pub max_error: f64,
    /// Mean angular difference over the same samples.
    pub mean_error: f64,
    /// Index of the sample with the largest difference.
    pub worst: Option<usize>,
    /// Samples whose status differs, plus the difference in length.
    pub status_mismatches: usize,
    /// The first sample whose status differs.
    pub first_mismatch: Option<usize>,
    /// Samples of `a` that the GPU left to the CPU
    /// ([`BatchOutput::cpu_decided`]): statuses compared, points not (they
    /// would compare the CPU with itself).
    pub cpu_decided: usize,
    /// Samples whose points were compared (the errors above are over
    /// these): converged in both outputs and not in `a.cpu_decided`.
    pub compared: usize,
    /// Samples that are ill-posed in both outputs but whose points differ
    /// (ill-posed samples carry the zero point by contract).
    pub ill_posed_point_mismatches: usize,
}

/// Compares output `a` with output `b` of the same batch sample by sample:
/// statuses, and the angle between the points of samples both report as
/// converged ([`Status::NotConverged`] samples are compared for status
/// only, since their points are whatever the last iterate was), leaving out
/// the points of samples `a` handed to the CPU (`a.cpu_decided`).
pub fn compare(a: &BatchOutput, b: &BatchOutput) -> Comparison {
    let mut c = Comparison {
        max_error: 0.0,
        mean_error: 0.0,
        worst: None,
        status_mismatches: 0,
        first_mismatch: None,
        cpu_decided: a.cpu_decided.len(),
        compared: 0,
        ill_posed_point_mismatches: 0,
    };
    let mut by_cpu = a.cpu_decided.iter().copied().peekable();
    let (mut sum, mut count) = (0.0, 0usize);
    for i in 0..a.len().min(b.len()) {
        if a.status[i] != b.status[i] {
            c.status_mismatches += 1;
            c.first_mismatch.get_or_insert(i);
            continue;
        }
        while by_cpu.next_if(|&j| j < i).is_some() {}
        let decided_by_cpu = by_cpu.next_if_eq(&i).is_some();
        match a.status[i] {
            Status::Converged if decided_by_cpu => {}
            Status::Converged => {
                let e = angle_between(&a.points[i], &b.points[i]);
                sum += e;
                count += 1;
                if e > c.max_error || c.worst.is_none() {
                    c.max_error = e.max(c.max_error);
                    c.worst = Some(i);
                }
            }
            Status::IllPosed if a.points[i] != b.points[i] => c.ill_posed_point_mismatches += 1,
            _ => {}
        }
    }
    c.status_mismatches += a.len().abs_diff(b.len());
    c.compared = count;
    if count > 0 {
        c.mean_error = sum / count as f64;
    }
    c
}

fn report(
    gpu_engine: &GpuEngine,
    gpu: BatchOutput,
    cpu: BatchOutput,
    gpu_time: Duration,
    cpu_time: Duration,
) -> ValidationReport {
    let c = compare(&gpu, &cpu);
    let info = gpu_engine.adapter_info();
    ValidationReport {
        adapter: format!("{} ({:?})", info.name, info.backend),
        samples: cpu.len(),
        cpu_decided: c.cpu_decided,
        compared: c.compared,
        max_error: c.max_error,
        mean_error: c.mean_error,
        worst_sample: c.worst,
        status_mismatches: c.status_mismatches,
        gpu_time,
        cpu_time,
    }
}

/// Runs `batch` on the GPU engine and on the CPU engine and compares them.
pub(crate) fn validate_curves(
    gpu: &GpuEngine,
    batch: &CurveBatch,
    gpu_params: &GpuParams,
    cpu_params: &Iteration,
) -> Result<ValidationReport> {
    let t0 = Instant::now();
    let g = gpu.evaluate_curves(batch, gpu_params)?;
    let t1 = Instant::now();
    let c = cpu::evaluate_curves(batch, cpu_params);
    let t2 = Instant::now();
    Ok(report(gpu, g, c, t1 - t0, t2 - t1))
}

/// Runs the averages of `batch` on both engines and compares them.
pub(crate) fn validate_averages(
    gpu: &GpuEngine,
    batch: &AverageBatch,
    gpu_params: &GpuParams,
    cpu_params: &Iteration,
) -> Result<ValidationReport> {
    let t0 = Instant::now();
    let g = gpu.evaluate_averages(batch, gpu_params)?;
    let t1 = Instant::now();
    let c = cpu::evaluate_averages(batch, cpu_params);
    let t2 = Instant::now();
    Ok(report(gpu, g, c, t1 - t0, t2 - t1))
}
