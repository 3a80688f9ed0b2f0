//! Every call into the `sphspline` library, in one place.
//!
//! The Python module only converts arrays and exceptions; what is computed,
//! and on which engine, is decided here by the library's own types. Inputs
//! are flat row-major `f64` slices (`m` items of `n` points of `dim`
//! coordinates), outputs flat vectors, so that the module never loops over
//! items in Python.
//!
//! This layer is written against today's library API (`AverageBatch::push`,
//! `CurveBatch::push_curve`, per-curve `interpolate`); when the library's
//! flat-array front door lands it shrinks to calls of that.

use std::sync::Mutex;

use rayon::prelude::*;

use sphspline::cpu::{self, CpuParams};
use sphspline::gpu::{GpuEngine, GpuParams, DEFAULT_GPU_TOLERANCE};
use sphspline::sphere::{log_map, norm};
use sphspline::{
    interpolate, interpolate_at, weighted_average, Algorithm, AverageBatch, AverageParams, Backend,
    BatchOutput, CurveBatch, Error, Interpolant, InterpolationParams, Parametrization,
    SphereBSpline, Status,
};

/// With `backend="auto"`, batches of fewer samples (or averages) than this
/// run on the CPU, where starting a GPU device costs more than it saves
/// (the command line's rule).
pub const AUTO_GPU_MIN_WORK: usize = 65_536;

/// An error and, for batch calls, the index of the item it belongs to.
#[derive(Debug)]
pub struct Failure {
    /// The library's error, located within its item.
    pub error: Error,
    /// The item of the batch (an average or a curve), when the call had many.
    pub index: Option<usize>,
}

impl From<Error> for Failure {
    fn from(error: Error) -> Self {
        Failure { error, index: None }
    }
}

impl Failure {
    fn item(what: &str, index: usize, batch: bool, error: Error) -> Failure {
        if batch {
            Failure {
                error: error.at(format!("{what} {index}")),
                index: Some(index),
            }
        } else {
            Failure { error, index: None }
        }
    }

    /// The message Python shows: the located error.
    pub fn message(&self) -> String {
        self.error.to_string()
    }
}

/// Result of this layer.
pub type Outcome<T> = std::result::Result<T, Failure>;

/// The knobs of one call.
#[derive(Debug, Clone)]
pub struct Knobs {
    /// `cpu`, `gpu` or `auto` (after the `SPHSPLINE_BACKEND` override).
    pub backend: Backend,
    /// A1 or A2.
    pub algorithm: Algorithm,
    /// Residual tolerance of each average (radians); the GPU, in `f32`, is
    /// asked for no less than its own default.
    pub tolerance: f64,
    /// Iteration cap of each average.
    pub max_iterations: usize,
}

impl Knobs {
    fn cpu(&self) -> CpuParams {
        CpuParams {
            algorithm: self.algorithm,
            tolerance: self.tolerance,
            max_iterations: self.max_iterations,
        }
    }

    fn gpu(&self) -> GpuParams {
        GpuParams {
            max_iterations: u32::try_from(self.max_iterations).unwrap_or(u32::MAX),
            tolerance: (self.tolerance as f32).max(DEFAULT_GPU_TOLERANCE),
        }
    }

    fn average(&self) -> AverageParams {
        AverageParams {
            algorithm: self.algorithm,
            tolerance: self.tolerance,
            max_iterations: self.max_iterations,
            initial: None,
        }
    }

    fn check(&self) -> Outcome<()> {
        if !(self.tolerance.is_finite() && self.tolerance > 0.0) {
            return Err(Error::InvalidParameter(format!(
                "tol must be a positive finite number, got {}",
                self.tolerance
            ))
            .into());
        }
        if self.max_iterations == 0 {
            return Err(Error::InvalidParameter("max_iter must be at least 1".into()).into());
        }
        Ok(())
    }
}

/// The process's one GPU engine: created on the first batch that wants the
/// GPU, never at import; `Err` remembers why there is none.
static GPU: Mutex<Option<std::result::Result<GpuEngine, Error>>> = Mutex::new(None);

/// Whether the GPU device of this process has been created.
pub fn gpu_created() -> bool {
    matches!(*GPU.lock().unwrap_or_else(|e| e.into_inner()), Some(Ok(_)))
}

/// Which engine runs a batch of `work` items.
enum Route {
    Cpu,
    Gpu,
}

fn route(knobs: &Knobs, work: usize) -> Outcome<Route> {
    let backend = knobs.backend.with_env_override()?;
    Ok(match backend {
        Backend::Cpu => Route::Cpu,
        Backend::Auto if work < AUTO_GPU_MIN_WORK => Route::Cpu,
        Backend::Auto => {
            if with_gpu(|g| Ok(g.is_ok()))? {
                Route::Gpu
            } else {
                Route::Cpu
            }
        }
        Backend::Gpu => {
            with_gpu(|g| g.map(|_| ()).map_err(|e| e.clone()))?;
            Route::Gpu
        }
    })
}

/// Runs `f` on the GPU engine (created now if this is the first use).
fn with_gpu<T>(
    f: impl FnOnce(std::result::Result<&mut GpuEngine, &Error>) -> std::result::Result<T, Error>,
) -> std::result::Result<T, Error> {
    let mut slot = GPU.lock().unwrap_or_else(|e| e.into_inner());
    let engine = slot.get_or_insert_with(GpuEngine::new);
    f(engine.as_mut().map_err(|e| &*e))
}

fn run_gpu<T>(
    algorithm: Algorithm,
    f: impl FnOnce(&GpuEngine) -> sphspline::Result<T>,
) -> Outcome<T> {
    Ok(with_gpu(|g| {
        let g = g.map_err(|e| e.clone())?;
        g.set_algorithm(algorithm);
        f(g)
    })?)
}

/// One line on what would run a large batch, without creating a device
/// unless the GPU was already used.
pub fn adapters() -> Vec<String> {
    sphspline::gpu::enumerate_adapters()
        .into_iter()
        .map(|i| {
            format!(
                "{} ({:?}, {:?}, {})",
                i.name, i.backend, i.device_type, i.driver
            )
        })
        .collect()
}

/// The GPU-against-CPU comparison of the curves `control_points` (`m`
/// curves of `n` points in `dim` coordinates, cubic, clamped uniform knots),
/// `samples` samples each.
pub fn validate(
    control_points: &[f64],
    m: usize,
    n: usize,
    dim: usize,
    samples: usize,
) -> Outcome<sphspline::ValidationReport> {
    let mut batch = CurveBatch::new();
    for i in 0..m {
        batch.push_curve(
            &rows(&control_points[i * n * dim..(i + 1) * n * dim], dim),
            3,
            None,
            samples,
        )?;
    }
    Ok(with_gpu(|g| {
        let g = g.map_err(|e| e.clone())?;
        sphspline::engine::validate_curves(g, &batch, &GpuParams::default(), &CpuParams::default())
    })?)
}

/// The points of one item as rows (slices into the caller's array); no rows
/// for `dim = 0`, which the callers reject first (see [`check_dim`]).
fn rows(flat: &[f64], dim: usize) -> Vec<&[f64]> {
    if dim == 0 {
        return Vec::new();
    }
    flat.chunks_exact(dim).collect()
}

/// Points need at least 2 coordinates (`S^d`, `d >= 1`).
fn check_dim(dim: usize) -> Outcome<()> {
    if dim < 2 {
        return Err(Error::DimensionTooSmall { found: dim }.into());
    }
    Ok(())
}

/// Evaluates `$body` with `$p` bound to the rows of `$flat` as a slice of
/// points: on `S^2` and `S^3` the array reinterpreted as fixed-size rows
/// (no allocation per item), else a list of row slices.
macro_rules! with_rows {
    ($flat:expr, $dim:expr, |$p:ident| $body:expr) => {
        match $dim {
            3 => {
                let $p: &[[f64; 3]] = bytemuck::cast_slice($flat);
                $body
            }
            4 => {
                let $p: &[[f64; 4]] = bytemuck::cast_slice($flat);
                $body
            }
            d => {
                let v = rows($flat, d);
                let $p = &v[..];
                $body
            }
        }
    };
}

/// Spherical weighted averages of `m` sets of `n` points.
pub struct Averages {
    /// `m * dim` coordinates.
    pub points: Vec<f64>,
    /// Iterations of each average.
    pub iterations: Vec<u32>,
    /// `|sum_i w_i log_q(p_i)|` at each average (radians), when asked for.
    pub residuals: Option<Vec<f64>>,
    /// `"cpu"` or `"gpu"`.
    pub backend: &'static str,
}

/// `|sum_i w_i log_q(p_i)|` for unit points and weights summing to 1.
fn residual<'a>(points: impl Iterator<Item = &'a [f64]>, weights: &[f64], q: &[f64]) -> f64 {
    let mut g = vec![0.0; q.len()];
    let mut l = vec![0.0; q.len()];
    for (p, &w) in points.zip(weights) {
        if w != 0.0 {
            log_map(q, p, &mut l);
            g.iter_mut().zip(&l).for_each(|(gk, lk)| *gk += w * lk);
        }
    }
    norm(&g)
}

/// The averages of `m` sets of `n` points of `dim` coordinates (row-major),
/// with optional weights (`m * n`). `batch` says whether errors name the set.
#[allow(clippy::too_many_arguments)]
pub fn averages(
    points: &[f64],
    weights: Option<&[f64]>,
    m: usize,
    n: usize,
    dim: usize,
    knobs: &Knobs,
    want_residuals: bool,
    batch: bool,
) -> Outcome<Averages> {
    knobs.check()?;
    check_dim(dim)?;
    let ones = vec![1.0; n];
    let set_weights = |i: usize| weights.map_or(&ones[..], |w| &w[i * n..(i + 1) * n]);
    let set_points = |i: usize| &points[i * n * dim..(i + 1) * n * dim];
    let fail = |i: usize, e: Error| Failure::item("average", i, batch, e);
    if n == 0 {
        return Err(fail(0, Error::Empty));
    }
    if dim != 3 && dim != 4 {
        // The batch engines hold S^2 and S^3; other spheres go point set by
        // point set through the library's general average, in parallel.
        let params = knobs.average();
        let results: Vec<_> = (0..m)
            .into_par_iter()
            .map(|i| weighted_average(&rows(set_points(i), dim), set_weights(i), &params))
            .collect();
        let mut out = Averages {
            points: Vec::with_capacity(m * dim),
            iterations: Vec::with_capacity(m),
            residuals: want_residuals.then(|| Vec::with_capacity(m)),
            backend: "cpu",
        };
        for (i, r) in results.into_iter().enumerate() {
            let a = r.map_err(|e| fail(i, e))?;
            out.points.extend_from_slice(&a.point);
            out.iterations
                .push(u32::try_from(a.iterations).unwrap_or(u32::MAX));
            if let Some(r) = out.residuals.as_mut() {
                r.push(a.residual);
            }
        }
        return Ok(out);
    }
    let mut b = AverageBatch::new();
    for i in 0..m {
        let w = set_weights(i);
        with_rows!(set_points(i), dim, |p| b.push(p, w)).map_err(|e| fail(i, strip_location(e)))?;
    }
    let (res, backend) = match route(knobs, m)? {
        Route::Cpu => (cpu::evaluate_averages(&b, &knobs.cpu()), "cpu"),
        Route::Gpu => (
            run_gpu(knobs.algorithm, |g| g.evaluate_averages(&b, &knobs.gpu()))?,
            "gpu",
        ),
    };
    // The first set that failed, with the library's exact reason.
    if let Some(i) = res.status.iter().position(|s| *s != Status::Converged) {
        let e = match res.status[i] {
            Status::IllPosed => {
                weighted_average(&rows(set_points(i), dim), set_weights(i), &knobs.average())
                    .err()
                    .unwrap_or(Error::IllPosed { margin: 0.0 })
            }
            _ => Error::NoConvergence {
                iterations: res.iterations[i] as usize,
                residual: batch_residual(&b, &res, i),
            },
        };
        return Err(fail(i, e));
    }
    let mut flat = Vec::with_capacity(m * dim);
    for p in &res.points {
        flat.extend_from_slice(&p[..dim]);
    }
    let residuals = want_residuals.then(|| {
        (0..m)
            .into_par_iter()
            .map(|i| batch_residual(&b, &res, i))
            .collect()
    });
    Ok(Averages {
        points: flat,
        iterations: res.iterations,
        residuals,
        backend,
    })
}

fn batch_residual(b: &AverageBatch, res: &BatchOutput, i: usize) -> f64 {
    let d = &b.sets[i];
    let dim = d.dim as usize;
    let r = d.point_offset as usize..(d.point_offset + d.point_count) as usize;
    residual(
        b.points[r.clone()].iter().map(|p| &p[..dim]),
        &b.weights[r],
        &res.points[i][..dim],
    )
}

/// Drops the batch's own `average i` / `curve i` location (the caller adds
/// its own, with the caller's index).
fn strip_location(e: Error) -> Error {
    match e {
        Error::At { source, .. } => *source,
        e => e,
    }
}

/// Which samples of each curve are wanted.
pub enum Samples<'a> {
    /// A count per curve, evenly spaced over its domain, both ends included.
    Even(usize),
    /// `k` explicit parameters per curve, `m * k` in all (row `i` for curve `i`).
    At(&'a [f64], usize),
}

impl Samples<'_> {
    fn per_curve(&self) -> usize {
        match self {
            Samples::Even(k) => *k,
            Samples::At(_, k) => *k,
        }
    }
}

/// One curve to evaluate: its control points (flat), degree and knots.
pub struct CurveRef<'a> {
    /// `n * dim` coordinates.
    pub points: &'a [f64],
    /// Coordinates per point.
    pub dim: usize,
    /// Degree.
    pub degree: usize,
    /// The full knot vector, or `None` for clamped uniform knots on `[0, 1]`.
    pub knots: Option<&'a [f64]>,
}

/// Samples of a batch of curves: `m * k * dim` coordinates.
pub struct Sampled {
    /// The points, curve after curve.
    pub points: Vec<f64>,
    /// `"cpu"` or `"gpu"`.
    pub backend: &'static str,
}

/// Evaluates `k` samples of each curve (all of one dimension).
/// `batch` says whether errors name the curve.
pub fn evaluate(
    curves: &[CurveRef<'_>],
    samples: &Samples<'_>,
    knobs: &Knobs,
    batch: bool,
) -> Outcome<Sampled> {
    knobs.check()?;
    let m = curves.len();
    let k = samples.per_curve();
    let fail = |i: usize, e: Error| Failure::item("curve", i, batch, e);
    let dim = curves.first().map_or(3, |c| c.dim);
    check_dim(dim)?;
    if dim != 3 && dim != 4 {
        // Other spheres: curve by curve through the library's curve type.
        let params = knobs.average();
        let results: Vec<_> = (0..m)
            .into_par_iter()
            .map(|i| {
                let c = spline(&curves[i])?;
                let ts = match samples {
                    Samples::Even(k) => c.even_params(*k),
                    Samples::At(t, k) => t[i * k..(i + 1) * k].to_vec(),
                };
                c.eval_many(&ts, &params)
            })
            .collect();
        let mut flat = Vec::with_capacity(m * k * dim);
        for (i, r) in results.into_iter().enumerate() {
            for p in r.map_err(|e| fail(i, e))? {
                flat.extend_from_slice(&p);
            }
        }
        return Ok(Sampled {
            points: flat,
            backend: "cpu",
        });
    }
    let mut b = CurveBatch::new();
    let even = match samples {
        Samples::Even(k) => *k,
        Samples::At(..) => 0,
    };
    for (i, c) in curves.iter().enumerate() {
        let knots = || c.knots.map(<[f64]>::to_vec);
        with_rows!(c.points, c.dim, |p| b.push_curve(
            p,
            c.degree,
            knots(),
            even
        ))
        .map_err(|e| fail(i, strip_location(e)))?;
    }
    if let Samples::At(t, k) = samples {
        for i in 0..m {
            for (j, &tj) in t[i * k..(i + 1) * k].iter().enumerate() {
                b.push_sample(i as u32, tj)
                    .map_err(|e| fail(i, strip_location(e).at(format!("sample {j}"))))?;
            }
        }
    }
    let (res, backend) = match route(knobs, b.len())? {
        Route::Cpu => (cpu::evaluate_curves(&b, &knobs.cpu()), "cpu"),
        Route::Gpu => (
            run_gpu(knobs.algorithm, |g| g.evaluate_curves(&b, &knobs.gpu()))?,
            "gpu",
        ),
    };
    if let Some(s) = res.status.iter().position(|s| *s != Status::Converged) {
        let (i, j) = (s / k.max(1), s % k.max(1));
        let (_, t) = b.sample(s);
        let e = match res.status[s] {
            // The curve's own check names the span and the margin.
            Status::IllPosed => spline(&curves[i])
                .err()
                .unwrap_or(Error::IllPosed { margin: 0.0 })
                .at(format!("sample {j} (t = {t})")),
            // The CPU in f64 says whether the sample converges there; if it
            // does, the failure is the GPU's.
            _ => match spline(&curves[i]).and_then(|c| c.eval_with(t, None, &knobs.average())) {
                Err(e) => e,
                Ok(_) => Error::Gpu(format!(
                    "sample {j} (t = {t}): no convergence after {} iterations in f32 \
                     (the CPU converges: use backend=\"cpu\")",
                    res.iterations[s]
                )),
            },
        };
        return Err(fail(i, e));
    }
    let mut flat = Vec::with_capacity(res.len() * dim);
    for p in &res.points {
        flat.extend_from_slice(&p[..dim]);
    }
    Ok(Sampled {
        points: flat,
        backend,
    })
}

/// The library's curve for a description.
pub fn spline(c: &CurveRef<'_>) -> sphspline::Result<SphereBSpline> {
    if c.dim < 2 {
        return Err(Error::DimensionTooSmall { found: c.dim });
    }
    SphereBSpline::new(
        &rows(c.points, c.dim),
        c.degree,
        c.knots.map(<[f64]>::to_vec),
    )
}

/// How interpolation parameters are chosen.
pub enum Params<'a> {
    /// A rule.
    Rule(Parametrization),
    /// `m * n` keyframe times, row `i` for curve `i`.
    Times(&'a [f64]),
}

/// Interpolating curves through `m` rows of `n` points, in parallel.
pub fn interpolate_many(
    points: &[f64],
    m: usize,
    n: usize,
    dim: usize,
    params: &Params<'_>,
    degree: usize,
    batch: bool,
) -> Outcome<Vec<Interpolant>> {
    check_dim(dim)?;
    let results: Vec<_> = (0..m)
        .into_par_iter()
        .map(|i| {
            let pts = rows(&points[i * n * dim..(i + 1) * n * dim], dim);
            match params {
                Params::Rule(rule) => interpolate(
                    &pts,
                    &InterpolationParams {
                        degree,
                        parametrization: *rule,
                        ..InterpolationParams::default()
                    },
                ),
                Params::Times(t) => interpolate_at(
                    &pts,
                    &t[i * n..(i + 1) * n],
                    &InterpolationParams {
                        degree,
                        ..InterpolationParams::default()
                    },
                ),
            }
        })
        .collect();
    results
        .into_iter()
        .enumerate()
        .map(|(i, r)| r.map_err(|e| Failure::item("curve", i, batch, e)))
        .collect()
}

/// The median wall time (seconds) of the CPU engine alone on the averages of
/// `m` sets of `n` points, the batch built once beforehand: the yardstick
/// the Python call is measured against (benchmarks only).
pub fn bench_engine_averages(
    points: &[f64],
    m: usize,
    n: usize,
    dim: usize,
    repeats: usize,
) -> Outcome<(f64, f64)> {
    let ones = vec![1.0; n];
    let build = || -> Outcome<AverageBatch> {
        let mut b = AverageBatch::new();
        for i in 0..m {
            with_rows!(&points[i * n * dim..(i + 1) * n * dim], dim, |p| b
                .push(p, &ones))?;
        }
        Ok(b)
    };
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let mut build_times = Vec::new();
    let mut eval_times = Vec::new();
    for _ in 0..repeats.max(1) {
        let t0 = std::time::Instant::now();
        let b = build()?;
        let t1 = std::time::Instant::now();
        let out = cpu::evaluate_averages(&b, &CpuParams::default());
        let t2 = std::time::Instant::now();
        std::hint::black_box(out);
        build_times.push((t1 - t0).as_secs_f64());
        eval_times.push((t2 - t1).as_secs_f64());
    }
    Ok((median(build_times), median(eval_times)))
}
