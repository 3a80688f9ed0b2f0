//! Every call into the `sphspline` library, in one place.
//!
//! The Python module only converts arrays and exceptions; what is computed,
//! and on which engine, is decided by the library's front door: flat arrays
//! in ([`AverageRequest::from_arrays`], [`SphereBSpline::from_arrays`],
//! [`InterpolationSpec::from_arrays`]), an [`Engine`] for the call's
//! [`Backend`] and the call's [`Iteration`], the library's list output
//! (a `Result` per item) out.

use std::sync::atomic::{AtomicBool, Ordering};

use sphspline::{
    interpolate_each, AverageRequest, Backend, CurveRequest, Engine, Error, Interpolant,
    InterpolationParams, InterpolationSpec, Iteration, Location, Precision, Samples, SphereBSpline,
    UsedBackend,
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
    /// `cpu`, `gpu` or `auto` (`SPHSPLINE_BACKEND` overrides it).
    pub backend: Backend,
    /// Each average's iteration: algorithm, tolerance, cap, the GPU's
    /// arithmetic.
    pub iteration: Iteration,
}

impl Knobs {
    /// Checks the iteration, naming the knobs as Python spells them.
    fn check(&self) -> Outcome<()> {
        self.iteration.check().map_err(|e| {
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

/// Set once a call has run on the GPU (the library opens one device per
/// process, on the first call that wants it, never at import).
static GPU_OPENED: AtomicBool = AtomicBool::new(false);

/// Whether this process has opened a GPU device.
pub fn gpu_created() -> bool {
    GPU_OPENED.load(Ordering::Relaxed)
}

/// Notes that `used` ran a call.
fn ran(used: UsedBackend) -> &'static str {
    if used == UsedBackend::Gpu {
        GPU_OPENED.store(true, Ordering::Relaxed);
    }
    used.name()
}

/// The engine for the call's backend: the library decides what runs where.
fn engine(knobs: &Knobs) -> Outcome<Engine> {
    let engine = Engine::new(knobs.backend)?;
    if engine.policy().backend == Backend::Gpu {
        GPU_OPENED.store(true, Ordering::Relaxed);
    }
    Ok(engine)
}

/// One line per GPU adapter wgpu can see (no device is opened).
pub fn adapters() -> Vec<String> {
    // The library's compute-only instance: no window-system extensions, so
    // Mesa's device-select layer does not look for a Wayland display (and
    // print `XDG_RUNTIME_DIR is invalid` on standard error).
    sphspline::enumerate_adapters()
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
    let curves = SphereBSpline::from_arrays(control_points, m, n, dim, 3, None)?;
    let requests = requests(&curves.iter().collect::<Vec<_>>(), &Want::Even(samples));
    let knobs = Knobs {
        backend: Backend::Gpu,
        iteration: Iteration {
            precision,
            ..Iteration::default()
        },
    };
    Ok(engine(&knobs)?.validate_splines(&requests, &knobs.iteration)?)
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
    let sets = AverageRequest::from_arrays(points, weights, m, n, dim)
        .map_err(|e| Failure::located(e, batch))?;
    let list = engine(knobs)?.evaluate_average_list_until_error(&sets, &knobs.iteration)?;
    let mut out = Averages {
        points: Vec::with_capacity(m * dim),
        iterations: Vec::with_capacity(m),
        residuals: Vec::with_capacity(m),
        backend: ran(list.backend),
    };
    for r in list.averages {
        let a = r.map_err(|e| Failure::located(e, batch))?;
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
}

/// Samples of a batch of curves: `m * k * dim` coordinates.
pub struct Sampled {
    /// The points, curve after curve.
    pub points: Vec<f64>,
    /// `"cpu"` or `"gpu"`.
    pub backend: &'static str,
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
    let curves = SphereBSpline::from_arrays(control_points, m, n, dim, degree, knots)
        .map_err(|e| Failure::located(e, batch))?;
    evaluate_splines(&curves.iter().collect::<Vec<_>>(), want, knobs, batch)
}

/// The library's requests for `curves`, each with its row of `want`.
fn requests<'a>(curves: &[&'a SphereBSpline], want: &Want<'a>) -> Vec<CurveRequest<'a>> {
    curves
        .iter()
        .enumerate()
        .map(|(i, c)| CurveRequest {
            curve: c,
            samples: match want {
                Want::Even(k) => Samples::Even(*k),
                Want::At(t, k) => Samples::At(&t[i * k..(i + 1) * k]),
            },
        })
        .collect()
}

/// Samples of library curves (any lengths, degrees and knots; one dimension),
/// routed by the library's list of curves; the first failure in order.
pub fn evaluate_splines(
    curves: &[&SphereBSpline],
    want: &Want<'_>,
    knobs: &Knobs,
    batch: bool,
) -> Outcome<Sampled> {
    knobs.check()?;
    let dim = curves.first().map_or(3, |c| c.dim());
    let k = want.per_curve();
    let out = engine(knobs)?.evaluate_splines(&requests(curves, want), &knobs.iteration)?;
    let mut flat = Vec::with_capacity(curves.len() * k * dim);
    for r in out.curves {
        flat.extend_from_slice(&r.map_err(|e| Failure::located(e, batch))?.points);
    }
    Ok(Sampled {
        points: flat,
        backend: ran(out.backend),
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

/// Interpolating curves through `m` rows of `n` points, in parallel, with
/// `opts` (degree, refine, parametrization) for every curve, at `m * n`
/// keyframe `times` (row `i` for curve `i`) when given.
pub fn interpolate(
    points: &[f64],
    m: usize,
    n: usize,
    dim: usize,
    times: Option<&[f64]>,
    opts: &InterpolationParams,
    batch: bool,
) -> Outcome<Vec<Interpolant>> {
    let specs = InterpolationSpec::from_arrays(points, m, n, dim, times, opts)?;
    interpolate_each(&specs)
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
    let engine = Engine::new(Backend::Cpu)?;
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (mut build, mut eval) = (Vec::new(), Vec::new());
    for _ in 0..repeats.max(1) {
        let t0 = std::time::Instant::now();
        let sets = AverageRequest::from_arrays(points, None, m, n, dim)?;
        let t1 = std::time::Instant::now();
        let out = engine.evaluate_average_list(&sets, &Iteration::default())?;
        let t2 = std::time::Instant::now();
        std::hint::black_box(out);
        build.push((t1 - t0).as_secs_f64());
        eval.push((t2 - t1).as_secs_f64());
    }
    Ok((median(build), median(eval)))
}
