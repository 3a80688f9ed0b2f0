//! Lists of curves of any dimension and degree, each with its own samples,
//! evaluated in curve order ([`Engine::evaluate_splines`]): the curves the
//! engine's batch path takes go through one [`CurveBatch`], the others
//! through the per-curve CPU path ([`SphereBSpline::eval_many`], `f64`).
//!
//! The routing rule: a curve goes through the batch when it lies on `S^2`
//! or `S^3` (the batch layout's 3 or 4 coordinates), its parameters lie in
//! its domain, and, when the engine sends the batch to the GPU, its degree
//! is one the GPU kernels support (up to [`MAX_GPU_DEGREE`]). The
//! decision follows the backend asked for (and the work of the call), not
//! what ran an earlier batch: a curve of a degree the GPU lacks never goes
//! into a GPU batch, and one unsupported curve does not send the others to
//! the CPU.

use rayon::prelude::*;

use crate::arrays::Samples;
use crate::batch::{BatchOutput, CurveBatch, SampleCursor, Status};
use crate::curve::SphereBSpline;
use crate::engine::{sample_error, Engine, Ran};
use crate::error::{Error, Result};
use crate::gpu::MAX_GPU_DEGREE;
use crate::iteration::Iteration;
use crate::location::Location;
use crate::policy::UsedBackend;

/// Samples per piece when the CPU engine streams the batch.
const PIECE: usize = 1 << 16;

/// One curve of a list for [`Engine::evaluate_splines`] and the samples
/// wanted of it: [`Samples::Even`] (this many, evenly spaced over its
/// domain, both ends included) or [`Samples::At`] (at these parameters, in
/// this order).
///
/// ```
/// use sphspline::{Backend, CurveRequest, Engine, Iteration, Samples, SphereBSpline};
/// // A closed quadratic through the octant's corners, in a loop.
/// let c = SphereBSpline::closed(&[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], 2, None)?;
/// let engine = Engine::new(Backend::Cpu)?;
/// let req = CurveRequest { curve: &c, samples: Samples::Even(7) };
/// let out = engine.evaluate_splines(&[req], &Iteration::default())?;
/// let s = out.curves[0].as_ref().unwrap();
/// assert_eq!(s.params, c.even_params(7)); // both ends of the domain included
/// let near = |a: &[f64], b: [f64; 3]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-15);
/// // The loop closes, and turning the corners (x -> y -> z -> x) moves it
/// // on by a third of its period (two of the six steps).
/// let a = s.point(0);
/// assert!(near(s.point(6), [a[0], a[1], a[2]]) && near(s.point(2), [a[2], a[0], a[1]]));
/// # Ok::<(), sphspline::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurveRequest<'a> {
    /// The curve (any dimension, any degree, open or closed).
    pub curve: &'a SphereBSpline,
    /// Its samples.
    pub samples: Samples<'a>,
}

/// One sample handed over by [`Engine::evaluate_splines_streaming`].
///
/// ```
/// use sphspline::{Backend, CurveRequest, CurveSample, Engine, Iteration, Samples, SphereBSpline, UsedBackend};
/// let c = SphereBSpline::new(&[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], 2, None)?;
/// let reqs = [
///     CurveRequest { curve: &c, samples: Samples::Even(3) },
///     CurveRequest { curve: &c, samples: Samples::At(&[0.5, 7.0, 0.25]) }, // 7 is past [0, 1]
/// ];
/// let mut seen = Vec::new();
/// let engine = Engine::new(Backend::Cpu)?;
/// let ran = engine.evaluate_splines_streaming(&reqs, &Iteration::default(), &mut |s: &CurveSample| {
///     seen.push((s.curve, s.index, s.t, s.point.map(<[f64]>::to_vec).map_err(Clone::clone)));
///     Ok(())
/// })?;
/// // Curve order, then sample order, each curve up to its first failure.
/// let order: Vec<(usize, usize)> = seen.iter().map(|s| (s.0, s.1)).collect();
/// assert_eq!(order, [(0, 0), (0, 1), (0, 2), (1, 0), (1, 1)]);
/// for (_, _, t, p) in &seen[..4] {
///     assert!(p.as_ref().unwrap().iter().zip(c.eval(*t)?).all(|(a, b)| (a - b).abs() < 1e-15));
/// }
/// assert!(seen[4].3.is_err() && ran.backend == UsedBackend::Cpu);
/// # Ok::<(), sphspline::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurveSample<'a> {
    /// The curve's index in the list.
    pub curve: usize,
    /// The sample's index within its curve.
    pub index: usize,
    /// Its parameter.
    pub t: f64,
    /// The point (the curve's own number of coordinates), or why the
    /// sample failed: [`Error::NoConvergence`], [`Error::IllPosed`] or
    /// [`Error::OutOfDomain`], located at [`Location::Curve`] then
    /// [`Location::Sample`].
    pub point: std::result::Result<&'a [f64], &'a Error>,
    /// Whether the curve went through the batch (else the per-curve CPU
    /// path, in `f64`).
    pub batched: bool,
    /// The engine that ran the batch of this call ([`UsedBackend::Cpu`]
    /// when no curve went through it): the same for every sample.
    pub backend: UsedBackend,
    /// Why the batch, large enough for the GPU, ran on the CPU, if it did:
    /// the same for every sample.
    pub handoff: Option<&'a str>,
}

/// The samples of one curve from [`Engine::evaluate_splines`].
///
/// ```
/// use sphspline::{Backend, CurveRequest, Engine, Iteration, Samples, SphereBSpline};
/// // Degree 1 on S^3: the slerp from the first axis to the fourth.
/// let c = SphereBSpline::new(&[[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]], 1, None)?;
/// let req = CurveRequest { curve: &c, samples: Samples::At(&[0.0, 1.0 / 3.0, 1.0]) };
/// let out = Engine::new(Backend::Cpu)?.evaluate_splines(&[req], &Iteration::default())?;
/// let s = out.curves[0].as_ref().unwrap();
/// // Rows of `dim` coordinates, one a sample.
/// assert_eq!((s.len(), s.dim, s.points.len()), (3, 4, 12));
/// assert_eq!(s.point(1), &s.points[4..8]);
/// // A third of the way along a quarter circle: 30 degrees.
/// let p = s.point(1);
/// assert!((p[0] - 30f64.to_radians().cos()).abs() < 1e-15 && (p[3] - 0.5).abs() < 1e-15);
/// # Ok::<(), sphspline::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct SampledCurve {
    /// The parameter of each sample.
    pub params: Vec<f64>,
    /// The points, row after row of [`SampledCurve::dim`] coordinates.
    pub points: Vec<f64>,
    /// Coordinates per point (the curve's dimension).
    pub dim: usize,
}

impl SampledCurve {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.params.len()
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.params.is_empty()
    }

    /// Sample `k`'s point.
    ///
    /// # Panics
    /// If `k >= self.len()`.
    pub fn point(&self, k: usize) -> &[f64] {
        &self.points[k * self.dim..(k + 1) * self.dim]
    }
}

/// What [`Engine::evaluate_splines`] returns: every curve's samples or its
/// first failure, in the order the curves were given.
///
/// ```
/// use sphspline::{Backend, CurveRequest, Engine, Error, Iteration, Location, Samples, SphereBSpline};
/// use std::f64::consts::FRAC_PI_8;
/// let c = SphereBSpline::new(&[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], 1, None)?;
/// let engine = Engine::new(Backend::Cpu)?;
/// let out = engine.evaluate_splines(&[
///     CurveRequest { curve: &c, samples: Samples::At(&[0.25]) },
///     CurveRequest { curve: &c, samples: Samples::At(&[0.5, 2.0]) }, // 2 is past [0, 1]
/// ], &Iteration::default())?;
/// // Degree 1 is the slerp between the control points: a quarter of the way
/// // along a quarter circle.
/// let p = out.curves[0].as_ref().unwrap().point(0);
/// assert!((p[0] - FRAC_PI_8.cos()).abs() < 1e-15 && (p[1] - FRAC_PI_8.sin()).abs() < 1e-15);
/// // The second curve's first failure, located at the curve, then the sample.
/// let e = out.curves[1].as_ref().unwrap_err();
/// assert!(matches!(e.locations()[..], [Location::Curve { index: 1 }, Location::Sample { index: 1, .. }]));
/// assert!(matches!(e.root(), Error::OutOfDomain { t: 2.0, .. }));
/// # Ok::<(), sphspline::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct SplineOutput {
    /// Per curve: its samples, or the first of them that failed (located at
    /// [`Location::Curve`], then [`Location::Sample`]). One bad curve loses
    /// nothing of the others.
    pub curves: Vec<Result<SampledCurve>>,
    /// Whether each curve went through the batch.
    pub batched: Vec<bool>,
    /// The engine that ran the batch ([`UsedBackend::Cpu`] when no curve
    /// went through it); the curves outside it ran on the CPU.
    pub backend: UsedBackend,
    /// Why the batch, large enough for the GPU, ran on the CPU, if it did
    /// ([`BatchOutput::handoff`]).
    pub handoff: Option<String>,
}

/// A curve evaluated on the per-curve CPU path: its index in the list, its
/// parameters, its points up to its first failure, and that failure.
struct CpuCurve {
    curve: usize,
    params: Vec<f64>,
    points: Vec<Vec<f64>>,
    failure: Option<Error>,
}

/// Hands `sink` the per-curve results of `cpu[*next..]` for curves before
/// `before`, in order.
fn emit_cpu(
    cpu: &[CpuCurve],
    next: &mut usize,
    before: usize,
    (backend, handoff): (UsedBackend, Option<&str>),
    sink: &mut dyn FnMut(&CurveSample) -> Result<()>,
) -> Result<()> {
    while let Some(c) = cpu.get(*next).filter(|c| c.curve < before) {
        *next += 1;
        for (k, p) in c.points.iter().enumerate() {
            sink(&CurveSample {
                curve: c.curve,
                index: k,
                t: c.params[k],
                point: Ok(p),
                batched: false,
                backend,
                handoff,
            })?;
        }
        if let Some(e) = &c.failure {
            let k = c.points.len();
            sink(&CurveSample {
                curve: c.curve,
                index: k,
                t: c.params[k],
                point: Err(e),
                batched: false,
                backend,
                handoff,
            })?;
        }
    }
    Ok(())
}

fn sample_count(s: &Samples) -> usize {
    match s {
        Samples::Even(n) => *n,
        Samples::At(ts) => ts.len(),
    }
}

impl Engine {
    /// Evaluates a list of curves of any dimension and degree, each with
    /// its own samples: the curves the batch path takes (on `S^2` or `S^3`,
    /// and, when the batch goes to the GPU, of a degree the GPU supports) go
    /// through one [`CurveBatch`] on this engine, the others through the
    /// per-curve CPU path in `f64` (in parallel), and the results come back
    /// in curve order, each curve with its own `Result`. See
    /// [`Engine::evaluate_splines_streaming`] for the rules.
    ///
    /// ```
    /// use sphspline::{Backend, CurveRequest, Engine, Iteration, Samples, SphereBSpline, UsedBackend};
    /// let s2 = SphereBSpline::new(&[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], 2, None).unwrap();
    /// // A curve on S^4: no batch holds it, the CPU evaluates it on its own.
    /// let s4 = SphereBSpline::new(&[[1.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, 1.0]], 1, None).unwrap();
    /// let engine = Engine::new(Backend::Cpu).unwrap();
    /// let out = engine
    ///     .evaluate_splines(&[
    ///         CurveRequest { curve: &s2, samples: Samples::Even(5) },
    ///         CurveRequest { curve: &s4, samples: Samples::At(&[0.5]) },
    ///     ], &Iteration::default())
    ///     .unwrap();
    /// assert_eq!(out.batched, [true, false]);
    /// assert_eq!(out.backend, UsedBackend::Cpu);
    /// let first = out.curves[0].as_ref().unwrap();
    /// assert_eq!(first.len(), 5);
    /// assert_eq!(first.point(4), &[0.0, 0.0, 1.0][..]);
    /// let mid = out.curves[1].as_ref().unwrap().point(0).to_vec();
    /// let h = 0.5f64.sqrt();
    /// assert!((mid[0] - h).abs() < 1e-15 && (mid[4] - h).abs() < 1e-15);
    /// ```
    ///
    /// # Errors
    /// As [`Engine::evaluate_curves`] (the GPU failing, a batch too large);
    /// a sample that fails is its curve's error, not the call's.
    pub fn evaluate_splines(
        &self,
        curves: &[CurveRequest],
        it: &Iteration,
    ) -> Result<SplineOutput> {
        let mut out: Vec<Result<SampledCurve>> = curves
            .iter()
            .map(|r| {
                Ok(SampledCurve {
                    params: Vec::new(),
                    points: Vec::new(),
                    dim: r.curve.dim(),
                })
            })
            .collect();
        let (run, batched) = self.route_splines(curves, it, &mut |s| {
            let slot = &mut out[s.curve];
            match s.point {
                Ok(p) => {
                    if let Ok(c) = slot {
                        c.params.push(s.t);
                        c.points.extend_from_slice(p);
                    }
                }
                Err(e) => *slot = Err(e.clone()),
            }
            Ok(())
        })?;
        Ok(SplineOutput {
            curves: out,
            batched,
            backend: run.backend,
            handoff: run.handoff,
        })
    }

    /// Evaluates the curves on the GPU engine and on the CPU engine, both
    /// iterated as `it`, and compares them sample by sample: the check that
    /// the GPU's answers are the CPU's to the precision asked for. The
    /// curves must lie on `S^2` or `S^3` (the GPU's batch layout).
    ///
    /// # Errors
    /// [`Error::NoAdapter`] without a GPU (or with [`Backend::Cpu`](crate::Backend::Cpu));
    /// a curve the batch does not take (another dimension, a parameter
    /// outside its domain), located at its index; GPU failures.
    pub fn validate_splines(
        &self,
        curves: &[CurveRequest],
        it: &Iteration,
    ) -> Result<crate::engine::ValidationReport> {
        it.check()?;
        self.validate_curves(&CurveBatch::from_requests(curves)?, it)
    }

    /// Evaluates a list of curves as [`Engine::evaluate_splines`] does,
    /// handing every sample to `sink` in curve order, sample order, and
    /// returns how the call ran ([`Ran`]: the engine that ran the batch,
    /// and why work meant for the GPU ran on the CPU, if it did; whether a
    /// curve went through the batch is each sample's
    /// [`CurveSample::batched`]).
    ///
    /// - Routing: a curve goes through the batch when it has 3 or 4
    ///   coordinates, every parameter it asks for lies in its domain, and,
    ///   if this engine sends the call's work to the GPU
    ///   ([`Engine::backend_for`] of the samples of the curves on `S^2` and
    ///   `S^3` whose parameters lie in their domains), the
    ///   GPU supports its degree. The batch holds evenly spaced samples when
    ///   every curve in it asks for those, else explicit parameters.
    /// - Each curve's samples come in order up to its first failure, which
    ///   comes with its error in place of the point; nothing of that curve
    ///   follows. A parameter outside the domain is such a failure (at its
    ///   index, after the samples before it).
    /// - The batch is streamed (pieces of 65,536 samples on the CPU; the
    ///   GPU engine cuts its own); the per-curve results are computed first
    ///   and held until their turn. No sample is handed over before the
    ///   engine that runs the batch is known ([`CurveSample::backend`]).
    /// - An error `sink` returns stops the evaluation and is returned.
    ///
    /// # Errors
    /// As [`Engine::evaluate_splines`], and the first error of `sink`.
    pub fn evaluate_splines_streaming(
        &self,
        curves: &[CurveRequest],
        it: &Iteration,
        sink: &mut dyn FnMut(&CurveSample) -> Result<()>,
    ) -> Result<Ran> {
        self.route_splines(curves, it, sink).map(|(ran, _)| ran)
    }

    /// [`Engine::evaluate_splines_streaming`], with whether each curve went
    /// through the batch.
    fn route_splines(
        &self,
        curves: &[CurveRequest],
        it: &Iteration,
        sink: &mut dyn FnMut(&CurveSample) -> Result<()>,
    ) -> Result<(Ran, Vec<bool>)> {
        it.check()?;
        let on_s2_s3 = |r: &CurveRequest| matches!(r.curve.dim(), 3 | 4);
        let in_domain = |r: &CurveRequest| match r.samples {
            Samples::Even(_) => true,
            Samples::At(ts) => {
                let (lo, hi) = r.curve.domain();
                ts.iter().all(|&t| t >= lo && t <= hi)
            }
        };
        // The backend follows the curves the batch can take: a curve that
        // fails (parameters outside its domain) does not move the others.
        let work = curves
            .iter()
            .filter(|r| on_s2_s3(r) && in_domain(r))
            .fold(0usize, |w, r| w.saturating_add(sample_count(&r.samples)));
        let gpu = curves.iter().any(on_s2_s3) && self.backend_for(work, it) == UsedBackend::Gpu;
        let batched: Vec<bool> = curves
            .iter()
            .map(|r| {
                on_s2_s3(r) && in_domain(r) && (!gpu || r.curve.degree() <= MAX_GPU_DEGREE as usize)
            })
            .collect();
        let cpu: Vec<CpuCurve> = curves
            .par_iter()
            .enumerate()
            .filter(|(c, _)| !batched[*c])
            .map(|(c, r)| {
                let ts = match r.samples {
                    Samples::Even(n) => r.curve.even_params(n),
                    Samples::At(ts) => ts.to_vec(),
                };
                let (points, failure) = r.curve.eval_prefix(&ts, it);
                CpuCurve {
                    curve: c,
                    params: ts,
                    points,
                    failure: failure.map(|e| e.at(Location::Curve { index: c })),
                }
            })
            .collect();
        let in_batch: Vec<usize> = (0..curves.len()).filter(|&c| batched[c]).collect();
        let mut next = 0;
        if in_batch.is_empty() {
            emit_cpu(&cpu, &mut next, usize::MAX, (UsedBackend::Cpu, None), sink)?;
            return Ok((
                Ran {
                    backend: UsedBackend::Cpu,
                    handoff: None,
                },
                batched,
            ));
        }
        let batch = batch_of(curves, &in_batch)?;
        // Samples arrive in curve order: the count so far is a sample's
        // index within its curve.
        let mut seen = vec![0usize; in_batch.len()];
        let mut failed = vec![false; in_batch.len()];
        let mut cursor = SampleCursor::default();
        let ran =
            self.evaluate_curves_streaming(&batch, it, PIECE, &mut |first, out: &BatchOutput| {
                let ran = (out.backend(), out.handoff());
                for k in 0..out.len() {
                    let (b, t) = cursor.sample(&batch, first + k);
                    let b = b as usize;
                    let c = in_batch[b];
                    // Per-curve results due before this curve (checked here, not
                    // in a call per sample).
                    if cpu.get(next).is_some_and(|p| p.curve < c) {
                        emit_cpu(&cpu, &mut next, c, ran, sink)?;
                    }
                    if failed[b] {
                        continue;
                    }
                    let index = seen[b];
                    seen[b] += 1;
                    let error;
                    let point = if out.status[k] == Status::Converged {
                        Ok(out.point(k))
                    } else {
                        failed[b] = true;
                        error = sample_error(&batch, b, t, out, k)
                            .at(Location::Sample { index, t: Some(t) })
                            .at(Location::Curve { index: c });
                        Err(&error)
                    };
                    sink(&CurveSample {
                        curve: c,
                        index,
                        t,
                        point,
                        batched: true,
                        backend: ran.0,
                        handoff: ran.1,
                    })?;
                }
                Ok(())
            })?;
        emit_cpu(
            &cpu,
            &mut next,
            usize::MAX,
            (ran.backend, ran.handoff.as_deref()),
            sink,
        )?;
        Ok((ran, batched))
    }
}

impl CurveBatch {
    /// The batch of a list of curves on `S^2` or `S^3`, their samples in
    /// curve order: evenly spaced when every curve asks for those
    /// ([`Samples::Even`]), else explicit parameters for all (the evenly
    /// spaced ones computed as [`SphereBSpline::even_params`] does). This is
    /// the batch [`Engine::evaluate_splines`] builds of the curves it routes
    /// to the engine.
    ///
    /// ```
    /// use sphspline::{CurveRequest, Samples, SphereBSpline};
    /// use sphspline::batch::CurveBatch;
    /// let c = SphereBSpline::new(&[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], 2, None).unwrap();
    /// let b = CurveBatch::from_requests(&[
    ///     CurveRequest { curve: &c, samples: Samples::Even(5) },
    ///     CurveRequest { curve: &c, samples: Samples::At(&[0.25]) },
    /// ])
    /// .unwrap();
    /// assert_eq!(b.len(), 6);
    /// ```
    ///
    /// # Errors
    /// As [`CurveBatch::push_spline`] and [`CurveBatch::push_sample`]
    /// (located at the curve's index in the list): a curve in another
    /// dimension, a parameter outside its domain, a batch too large.
    pub fn from_requests(curves: &[CurveRequest]) -> Result<CurveBatch> {
        batch_of(curves, &(0..curves.len()).collect::<Vec<_>>())
    }
}

/// The batch of the curves `in_batch` of `curves`, their samples in curve
/// order: evenly spaced when every one of them asks for those, else
/// explicit parameters (the evenly spaced ones computed as
/// [`SphereBSpline::even_params`] does).
fn batch_of(curves: &[CurveRequest], in_batch: &[usize]) -> Result<CurveBatch> {
    let all_even = in_batch
        .iter()
        .all(|&c| matches!(curves[c].samples, Samples::Even(_)));
    let mut batch = CurveBatch::new();
    for &c in in_batch {
        let even = match curves[c].samples {
            Samples::Even(n) if all_even => n,
            _ => 0,
        };
        batch
            .push_spline(curves[c].curve, even)
            .map_err(|e| relocate(e, c))?;
    }
    if !all_even {
        for (b, &c) in in_batch.iter().enumerate() {
            let r = &curves[c];
            let owned;
            let ts = match r.samples {
                Samples::Even(n) => {
                    owned = r.curve.even_params(n);
                    &owned[..]
                }
                Samples::At(ts) => ts,
            };
            for &t in ts {
                batch
                    .push_sample(b as u32, t)
                    .map_err(|e| e.at(Location::Curve { index: c }))?;
            }
        }
    }
    Ok(batch)
}

/// An error of [`CurveBatch::push_curve`] (located at the batch's curve)
/// located at the list's curve `c` instead.
fn relocate(e: Error, c: usize) -> Error {
    match e {
        Error::At {
            location: Location::Curve { .. },
            source,
        } => (*source).at(Location::Curve { index: c }),
        e => e,
    }
}
