//! Every call into the `sphspline` library, in one place.
//!
//! The Python module only converts arrays and exceptions; what is computed,
//! and on which engine, is decided by the library's front door: flat arrays
//! in ([`AverageBatch::from_arrays`], [`CurveBatch::from_arrays`],
//! [`interpolate_many`]), an [`Engine`] built from [`Settings`], a
//! [`BatchOutput`] out whose [`BatchOutput::check`] gives the located error.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use rayon::prelude::*;

use sphspline::{
    interpolate_many, weighted_average, Algorithm, AverageBatch, AverageParams, Backend,
    BatchOutput, CurveBatch, Engine, Error, Interpolant, InterpolationParams, Location, ParamSpec,
    Parametrization, Precision, Samples, Settings, SphereBSpline, AUTO_GPU_MIN_WORK,
    DEFAULT_GPU_TOLERANCE,
};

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
    /// `error` as the library located it. For a call on one item the
    /// library's `average 0` / `curve 0` is dropped; for a batch it is the
    /// index Python reports.
    fn located(error: Error, batch: bool) -> Failure {
        let index = error.locations().first().and_then(|l| match l {
            Location::Average { index } | Location::Curve { index } => Some(*index),
            _ => None,
        });
        match (batch, error) {
            (
                false,
                Error::At {
                    location: Location::Average { .. } | Location::Curve { .. },
                    source,
                },
            ) => Failure {
                error: *source,
                index: None,
            },
            (false, error) => Failure { error, index: None },
            (true, error) => Failure { error, index },
        }
    }

    fn item(what: fn(usize) -> Location, index: usize, batch: bool, error: Error) -> Failure {
        Failure::located(error.at(what(index)), batch)
    }

    /// The message Python shows: the located error.
    pub fn message(&self) -> String {
        self.error.to_string()
    }
}

fn average_at(index: usize) -> Location {
    Location::Average { index }
}

fn curve_at(index: usize) -> Location {
    Location::Curve { index }
}

/// Result of this layer.
pub type Outcome<T> = std::result::Result<T, Failure>;

/// The knobs of one call.
#[derive(Debug, Clone)]
pub struct Knobs {
    /// `cpu`, `gpu` or `auto` (`SPHSPLINE_BACKEND` overrides it).
    pub backend: Backend,
    /// A1 or A2.
    pub algorithm: Algorithm,
    /// Residual tolerance of each average (radians).
    pub tolerance: f64,
    /// Iteration cap of each average.
    pub max_iterations: usize,
    /// The GPU's arithmetic (`f32`, or `f32` polished in `f64`).
    pub precision: Precision,
}

impl Knobs {
    fn settings(&self, backend: Backend) -> Settings {
        Settings {
            backend,
            algorithm: self.algorithm,
            tolerance: self.tolerance,
            max_iterations: self.max_iterations,
            // Routing is decided in `engine` below, by the same rule.
            auto_gpu_min_work: 0,
            precision: self.precision,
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
        self.settings(Backend::Cpu).check().map_err(|e| {
            Failure::from(match e {
                Error::InvalidParameter(m) => Error::InvalidParameter(
                    m.replace("tolerance", "tol")
                        .replace("max_iterations", "max_iter"),
                ),
                e => e,
            })
        })
    }
}

/// The engines that hold a GPU device, by what the GPU kernels are given
/// (algorithm, `f32` tolerance, iteration cap): in practice one, so one
/// device per process, opened on the first batch that wants the GPU, never
/// at import.
type GpuKey = (Algorithm, u32, usize, Precision);
static GPU_ENGINES: Mutex<Option<HashMap<GpuKey, Arc<Engine>>>> = Mutex::new(None);
static GPU_OPENED: AtomicBool = AtomicBool::new(false);

/// Whether this process has opened a GPU device.
pub fn gpu_created() -> bool {
    GPU_OPENED.load(Ordering::Relaxed)
}

/// The engine for a batch of `work` items: the CPU engine with exactly the
/// call's settings, or the process's GPU engine for them (`None` reason when
/// `auto` finds no adapter and falls back).
fn engine(knobs: &Knobs, work: usize) -> Outcome<Arc<Engine>> {
    let backend = knobs.backend.with_env_override()?;
    let cpu =
        || -> Outcome<Arc<Engine>> { Ok(Arc::new(Engine::new(knobs.settings(Backend::Cpu))?)) };
    if backend == Backend::Cpu || (backend == Backend::Auto && work < AUTO_GPU_MIN_WORK) {
        return cpu();
    }
    let key = (
        knobs.algorithm,
        (knobs.tolerance as f32)
            .max(DEFAULT_GPU_TOLERANCE)
            .to_bits(),
        knobs.max_iterations,
        knobs.precision,
    );
    let gpu = {
        let mut slot = GPU_ENGINES.lock().unwrap_or_else(|e| e.into_inner());
        let map = slot.get_or_insert_with(HashMap::new);
        match map.get(&key) {
            Some(e) => e.clone(),
            None => {
                let e = Arc::new(Engine::new(knobs.settings(Backend::Auto))?);
                map.insert(key, e.clone());
                e
            }
        }
    };
    // Opens the device the first time (lazily, inside the engine).
    if gpu.gpu_adapter_info().is_some() {
        GPU_OPENED.store(true, Ordering::Relaxed);
        return Ok(gpu);
    }
    match backend {
        Backend::Gpu => {
            Err(Error::NoAdapter(gpu.fallback_reason().unwrap_or("no adapter").to_string()).into())
        }
        _ => cpu(),
    }
}

/// One line per GPU adapter wgpu can see (no device is opened).
pub fn adapters() -> Vec<String> {
    // The library's compute-only instance: no window-system extensions, so
    // Mesa's device-select layer does not look for a Wayland display (and
    // print `XDG_RUNTIME_DIR is invalid` on standard error).
    let instance = sphspline::compute_instance();
    pollster::block_on(instance.enumerate_adapters(sphspline::wgpu::Backends::all()))
        .iter()
        .map(|a| {
            let i = a.get_info();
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
    precision: Precision,
) -> Outcome<sphspline::ValidationReport> {
    let batch =
        CurveBatch::from_arrays(control_points, m, n, dim, 3, None, Samples::Even(samples))?;
    let knobs = Knobs {
        backend: Backend::Gpu,
        algorithm: Algorithm::A2,
        tolerance: sphspline::DEFAULT_TOLERANCE,
        max_iterations: sphspline::DEFAULT_MAX_ITERATIONS,
        precision,
    };
    Ok(engine(&knobs, usize::MAX)?.validate_curves(&batch)?)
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

/// Spherical weighted averages of `m` sets of `n` points.
pub struct Averages {
    /// `m * dim` coordinates.
    pub points: Vec<f64>,
    /// Iterations of each average.
    pub iterations: Vec<u32>,
    /// `|sum_i w_i log_q(p_i)|` at each average (radians).
    pub residuals: Vec<f64>,
    /// `"cpu"` or `"gpu"`.
    pub backend: &'static str,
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
    batch: bool,
) -> Outcome<Averages> {
    knobs.check()?;
    check_dim(dim)?;
    if dim == 3 || dim == 4 {
        let b = AverageBatch::from_arrays(points, weights, m, n, dim)
            .map_err(|e| Failure::located(e, batch))?;
        let out: BatchOutput = engine(knobs, m)?.evaluate_averages(&b)?;
        out.check().map_err(|e| Failure::located(e, batch))?;
        return Ok(Averages {
            points: out.coords(),
            iterations: out.iterations().to_vec(),
            residuals: out.residuals().map_or_else(Vec::new, <[f64]>::to_vec),
            backend: out.backend().name(),
        });
    }
    // The batch engines hold S^2 and S^3; other spheres go set by set
    // through the library's general average, in parallel.
    if n == 0 {
        return Err(Failure::item(average_at, 0, batch, Error::Empty));
    }
    let ones = vec![1.0; n];
    let params = knobs.average();
    let results: Vec<_> = (0..m)
        .into_par_iter()
        .map(|i| {
            let w = weights.map_or(&ones[..], |w| &w[i * n..(i + 1) * n]);
            weighted_average(
                &rows(&points[i * n * dim..(i + 1) * n * dim], dim),
                w,
                &params,
            )
        })
        .collect();
    let mut out = Averages {
        points: Vec::with_capacity(m * dim),
        iterations: Vec::with_capacity(m),
        residuals: Vec::with_capacity(m),
        backend: "cpu",
    };
    for (i, r) in results.into_iter().enumerate() {
        let a = r.map_err(|e| Failure::item(average_at, i, batch, e))?;
        out.points.extend_from_slice(&a.point);
        out.iterations
            .push(u32::try_from(a.iterations).unwrap_or(u32::MAX));
        out.residuals.push(a.residual);
    }
    Ok(out)
}

/// Which samples of each curve are wanted.
pub enum Want<'a> {
    /// A count per curve, evenly spaced over its domain, both ends included.
    Even(usize),
    /// `k` explicit parameters per curve, `m * k` in all (row `i` for curve `i`).
    At(&'a [f64], usize),
}

impl Want<'_> {
    /// Samples per curve.
    pub fn per_curve(&self) -> usize {
        match self {
            Want::Even(k) | Want::At(_, k) => *k,
        }
    }

    fn samples(&self) -> Samples<'_> {
        match self {
            Want::Even(k) => Samples::Even(*k),
            Want::At(t, _) => Samples::At(t),
        }
    }
}

/// Samples of a batch of curves: `m * k * dim` coordinates.
pub struct Sampled {
    /// The points, curve after curve.
    pub points: Vec<f64>,
    /// `"cpu"` or `"gpu"`.
    pub backend: &'static str,
}

fn run_curves(b: &CurveBatch, knobs: &Knobs, batch: bool) -> Outcome<Sampled> {
    let out = engine(knobs, b.len())?.evaluate_curves(b)?;
    out.check().map_err(|e| Failure::located(e, batch))?;
    Ok(Sampled {
        points: out.coords(),
        backend: out.backend().name(),
    })
}

/// `m` curves of `n` control points in `dim` coordinates, one degree, knots
/// `m * (n + degree + 1)` (or clamped uniform).
#[allow(clippy::too_many_arguments)]
pub fn evaluate_arrays(
    control_points: &[f64],
    m: usize,
    n: usize,
    dim: usize,
    degree: usize,
    knots: Option<&[f64]>,
    want: &Want<'_>,
    knobs: &Knobs,
    batch: bool,
) -> Outcome<Sampled> {
    knobs.check()?;
    check_dim(dim)?;
    if dim == 3 || dim == 4 {
        let b = CurveBatch::from_arrays(control_points, m, n, dim, degree, knots, want.samples())
            .map_err(|e| Failure::located(e, batch))?;
        return run_curves(&b, knobs, batch);
    }
    let per = n + degree + 1;
    let curves = (0..m)
        .map(|i| {
            SphereBSpline::new(
                &rows(&control_points[i * n * dim..(i + 1) * n * dim], dim),
                degree,
                knots.map(|k| k[i * per..(i + 1) * per].to_vec()),
            )
            .map_err(|e| Failure::item(curve_at, i, batch, e))
        })
        .collect::<Outcome<Vec<_>>>()?;
    let refs: Vec<&SphereBSpline> = curves.iter().collect();
    evaluate_splines(&refs, want, knobs, batch)
}

/// Samples of library curves (any lengths, degrees and knots; one dimension).
pub fn evaluate_splines(
    curves: &[&SphereBSpline],
    want: &Want<'_>,
    knobs: &Knobs,
    batch: bool,
) -> Outcome<Sampled> {
    knobs.check()?;
    let dim = curves.first().map_or(3, |c| c.dim());
    let k = want.per_curve();
    if dim == 3 || dim == 4 {
        let mut b = CurveBatch::new();
        let even = match want {
            Want::Even(k) => *k,
            Want::At(..) => 0,
        };
        for (i, c) in curves.iter().enumerate() {
            b.push_spline(c, even)
                .map_err(|e| Failure::item(curve_at, i, batch, e))?;
        }
        if let Want::At(t, k) = want {
            for i in 0..curves.len() {
                for &tj in &t[i * k..(i + 1) * k] {
                    b.push_sample(i as u32, tj)
                        .map_err(|e| Failure::item(curve_at, i, batch, e))?;
                }
            }
        }
        return run_curves(&b, knobs, batch);
    }
    // Other spheres: curve by curve through the library's curve type.
    let params = knobs.average();
    let results: Vec<_> = curves
        .par_iter()
        .enumerate()
        .map(|(i, c)| {
            let ts = match want {
                Want::Even(k) => c.even_params(*k),
                Want::At(t, k) => t[i * k..(i + 1) * k].to_vec(),
            };
            c.eval_many(&ts, &params)
        })
        .collect();
    let mut flat = Vec::with_capacity(curves.len() * k * dim);
    for (i, r) in results.into_iter().enumerate() {
        for p in r.map_err(|e| Failure::item(curve_at, i, batch, e))? {
            flat.extend_from_slice(&p);
        }
    }
    Ok(Sampled {
        points: flat,
        backend: "cpu",
    })
}

/// The library's curve for control points (flat), degree and knots.
pub fn spline(
    points: &[f64],
    dim: usize,
    degree: usize,
    knots: Option<&[f64]>,
) -> sphspline::Result<SphereBSpline> {
    if dim < 2 {
        return Err(Error::DimensionTooSmall { found: dim });
    }
    SphereBSpline::new(&rows(points, dim), degree, knots.map(<[f64]>::to_vec))
}

/// The library's curve rebuilt exactly from unit control points (flat),
/// degree and knots (no normalisation: pickled curves come back bit for bit).
pub fn spline_exact(
    points: &[f64],
    dim: usize,
    degree: usize,
    knots: &[f64],
) -> sphspline::Result<SphereBSpline> {
    if dim < 2 {
        return Err(Error::DimensionTooSmall { found: dim });
    }
    let rows = rows(points, dim);
    let kv = sphspline::KnotVector::new(knots.to_vec(), degree, rows.len())?;
    SphereBSpline::from_unit_points(&rows, kv)
}

/// How interpolation parameters are chosen.
pub enum Params<'a> {
    /// A rule.
    Rule(Parametrization),
    /// `m * n` keyframe times, row `i` for curve `i`.
    Times(&'a [f64]),
}

/// Interpolating curves through `m` rows of `n` points, in parallel, with
/// `opts` (degree, refine) for every curve.
pub fn interpolate(
    points: &[f64],
    m: usize,
    n: usize,
    dim: usize,
    params: &Params<'_>,
    opts: &InterpolationParams,
    batch: bool,
) -> Outcome<Vec<Interpolant>> {
    let spec = match params {
        Params::Rule(r) => ParamSpec::Rule(*r),
        Params::Times(t) => ParamSpec::Times(t),
    };
    interpolate_many(points, m, n, dim, spec, opts)
        .into_iter()
        .map(|r| r.map_err(|e| Failure::located(e, batch)))
        .collect()
}

/// The median wall times (seconds) of building the batch from the arrays
/// and of the CPU engine alone on it, for the averages of `m` sets of `n`
/// points with equal weights: the yardstick the Python call is measured
/// against (benchmarks only).
pub fn bench_engine_averages(
    points: &[f64],
    m: usize,
    n: usize,
    dim: usize,
    repeats: usize,
) -> Outcome<(f64, f64)> {
    let engine = Engine::new(Settings::with_backend(Backend::Cpu))?;
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (mut build, mut eval) = (Vec::new(), Vec::new());
    for _ in 0..repeats.max(1) {
        let t0 = std::time::Instant::now();
        let b = AverageBatch::from_arrays(points, None, m, n, dim)?;
        let t1 = std::time::Instant::now();
        let out = engine.evaluate_averages(&b)?;
        let t2 = std::time::Instant::now();
        std::hint::black_box(out);
        build.push((t1 - t0).as_secs_f64());
        eval.push((t2 - t1).as_secs_f64());
    }
    Ok((median(build), median(eval)))
}
