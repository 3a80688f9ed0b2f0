//! Curves for `eval` and `interpolate`: reading them (JSON or NPY), building
//! and checking them (in parallel), sampling them on the engine, and writing
//! the samples (JSON, CSV or NPY, the last streamed).
//!
//! The library routes the curves ([`sphspline::Engine::evaluate_splines`]):
//! those on `S^2` and `S^3` go through one batch on the engine (the GPU
//! when there is one), the others (other dimensions and, on the GPU, a
//! degree above its limit) through the per-curve CPU path; this module
//! only words the failures and writes.

use std::ops::Range;

use rayon::prelude::*;

use sphspline::batch::CurveBatch;
use sphspline::{
    interpolate_each, Construction, CurveDerivatives, CurveRequest, Error, FitReport,
    InterpolationParams, InterpolationSpec, Iteration, Location, Parametrization, Result,
    Samples as LibSamples, SphereBSpline, UsedBackend,
};

use super::backend::Runner;
use super::error::{CliError, CliResult, Files};
use super::json::{join, xyz_to_latlon, Doc, Input, Map, Out, Value};
use super::limits;
use super::npy;
use super::output::{self, AtomicFile, Format, Target};
use super::plot::{
    Figure, OrientationCurve, OrientationPlot, Panel, PlotCurve, RateFrame, DEFAULT_PLOT_SAMPLES,
};

/// Samples when neither the input nor `--samples` says.
pub const DEFAULT_SAMPLES: usize = 64;

/// Curves drawn at most by `--plot`.
const MAX_PLOTTED: usize = 24;

/// Data points drawn at most by `--plot` (evenly thinned beyond).
const MAX_PLOTTED_DATA: usize = 2000;

/// The samples of one curve: `(t, point)` in order.
pub type CurveSamples = Vec<(f64, Vec<f64>)>;

/// Which samples of a curve are wanted.
#[derive(Debug, Clone, PartialEq)]
pub enum Samples {
    /// This many, evenly spaced over the knot domain, both ends included.
    Even(usize),
    /// At these parameters.
    At(Vec<f64>),
}

impl Samples {
    /// Number of samples.
    pub fn len(&self) -> usize {
        match self {
            Samples::Even(n) => *n,
            Samples::At(ts) => ts.len(),
        }
    }
}

/// How an interpolating curve was found.
#[derive(Debug, Clone, PartialEq)]
pub struct Interp {
    /// The parameter of each point.
    pub params: Vec<f64>,
    /// The points passed through (unit vectors).
    pub points: Vec<Vec<f64>>,
    /// With `--latlon`, the points as given (`[lat, lon]`), echoed as they are.
    pub given: Option<Vec<Vec<f64>>>,
    /// Solver iterations.
    pub iterations: usize,
    /// Largest miss, radians.
    pub residual: f64,
    /// The construction that built it.
    pub construction: Construction,
}

/// One checked curve and the samples wanted of it.
#[derive(Debug, Clone)]
pub struct Job {
    /// The curve.
    pub curve: SphereBSpline,
    /// Its samples.
    pub samples: Samples,
    /// For interpolated curves, how they were found.
    pub interp: Option<Interp>,
    /// For fitted curves, the data and how well the curve fits it.
    pub fit: Option<FitInfo>,
}

/// The flags that shape curves, resolved.
#[derive(Debug, Clone)]
pub struct Settings {
    /// `--samples`.
    pub samples: Option<usize>,
    /// `--degree`.
    pub degree: Option<usize>,
    /// `--latlon`.
    pub latlon: bool,
    /// `--parametrization` (interpolate).
    pub parametrization: Parametrization,
    /// Interpolation knobs (tolerance, iteration cap, average parameters).
    pub interpolation: InterpolationParams,
    /// Parameters of averages computed on the CPU outside the batch.
    pub average: Iteration,
    /// `--closed`: curves that do not say are closed.
    pub closed: bool,
    /// `--extrapolate`: curves that do not say extrapolate.
    pub extrapolate: bool,
    /// `--derivatives`.
    pub derivs: Derivs,
    /// `--keep-going`: a curve that fails is reported and marked, the
    /// others are written.
    pub keep_going: bool,
}

/// A curve that failed in a `--keep-going` run: which, why (as the command
/// reports it), and how many samples it asked for (its rows of zeros in NPY
/// output).
#[derive(Debug, Clone)]
pub struct Failed {
    /// Its index in the input.
    pub index: usize,
    /// Why.
    pub error: CliError,
    /// The samples it asked for.
    pub samples: usize,
}

/// Which derivatives are written with each sample (`--derivatives`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Derivs {
    /// `s'(t)`.
    pub velocity: bool,
    /// `s''(t)`.
    pub acceleration: bool,
}

impl Derivs {
    fn any(self) -> bool {
        self.velocity || self.acceleration
    }
}

/// Control points as read: flat (`dim` coordinates each, the usual case:
/// one block a curve, not one a point), or one row a point when the points
/// have different lengths (which the library then refuses, naming the
/// point).
enum Points {
    Flat { data: Vec<f64>, dim: usize },
    Rows(Vec<Vec<f64>>),
}

impl Points {
    /// The points as the library takes them.
    fn rows(&self) -> Vec<&[f64]> {
        match self {
            Points::Flat { data, dim } => data.chunks_exact((*dim).max(1)).collect(),
            Points::Rows(rows) => rows.iter().map(Vec::as_slice).collect(),
        }
    }

    fn len(&self) -> usize {
        match self {
            Points::Flat { data, dim } => data.len() / (*dim).max(1),
            Points::Rows(rows) => rows.len(),
        }
    }
}

/// The data of a fitted curve and how well the curve fits them.
#[derive(Debug, Clone)]
pub struct FitInfo {
    /// The time of each data point.
    pub times: Vec<f64>,
    /// The data points (unit vectors).
    pub points: Vec<Vec<f64>>,
    /// With `--latlon`, the points as given (`[lat, lon]`).
    pub given: Option<Vec<Vec<f64>>>,
    /// The weights (all 1 when none were given).
    pub weights: Vec<f64>,
    /// Angular residual of each point, radians.
    pub residuals: Vec<f64>,
    /// Whether `lambda` was chosen by GCV.
    pub auto: bool,
    /// The library's report.
    pub report: FitReport,
}

impl FitInfo {
    /// The output fields: `"data"` (time, point, weight, residual of each
    /// data point) and `"fit"` (the report).
    pub fn json_fields(&self, latlon: bool) -> Vec<(&'static str, Out)> {
        let data = (0..self.times.len())
            .map(|k| {
                let point = match &self.given {
                    Some(g) if latlon => Out::nums(&g[k]),
                    _ => out_point(&self.points[k], latlon),
                };
                Out::Obj(vec![
                    ("t", Out::Num(self.times[k])),
                    ("point", point),
                    ("weight", Out::Num(self.weights[k])),
                    ("residual", Out::Num(self.residuals[k])),
                ])
            })
            .collect();
        let r = &self.report;
        let report = Out::Obj(vec![
            (
                "smoothing",
                Out::Str(if self.auto { "auto" } else { "fixed" }.into()),
            ),
            ("lambda", Out::Num(r.lambda)),
            ("iterations", Out::Int(r.iterations as u64)),
            ("total_iterations", Out::Int(r.total_iterations as u64)),
            ("lambdas_tried", Out::Int(r.lambdas_tried as u64)),
            ("rms_residual", Out::Num(r.rms_residual)),
            ("max_residual", Out::Num(r.max_residual)),
            ("rss", Out::Num(r.rss)),
            ("roughness", Out::Num(r.roughness)),
            ("objective", Out::Num(r.objective)),
            ("effective_dof", Out::Num(r.effective_dof)),
            ("gcv", Out::Num(r.gcv)),
        ]);
        vec![("data", Out::Arr(data)), ("fit", report)]
    }

    /// The data points to draw (at most [`MAX_PLOTTED_DATA`], evenly thinned).
    pub fn plotted_points(&self) -> Vec<[f64; 3]> {
        self.plotted_data()
            .0
            .iter()
            .map(|p| [p[0], p[1], p[2]])
            .collect()
    }

    /// The data points to draw and their times (at most
    /// [`MAX_PLOTTED_DATA`], evenly thinned), in any dimension.
    pub fn plotted_data(&self) -> (Vec<Vec<f64>>, Vec<f64>) {
        let step = self.points.len().div_ceil(MAX_PLOTTED_DATA).max(1);
        (
            self.points.iter().step_by(step).cloned().collect(),
            self.times.iter().step_by(step).copied().collect(),
        )
    }

    /// One line for standard error.
    pub fn summary(&self, i: usize) -> String {
        let r = &self.report;
        format!(
            "curve {i}: lambda {:.3e}{}, rms residual {:.3e} rad, max {:.3e} rad, \
             effective dof {:.2}, {} iterations",
            r.lambda,
            if self.auto { " (GCV)" } else { "" },
            r.rms_residual,
            r.max_residual,
            r.effective_dof,
            r.total_iterations
        )
    }
}

/// A curve of `eval` as read, before it is built.
struct Spec {
    points: Points,
    degree: Option<usize>,
    explicit_degree: bool,
    knots: Option<Vec<f64>>,
    samples: Samples,
    closed: bool,
    extrapolate: bool,
}

/// A curve of `interpolate` as read, before it is solved.
struct InterpSpec {
    points: Vec<Vec<f64>>,
    given: Option<Vec<Vec<f64>>>,
    degree: usize,
    parametrization: Parametrization,
    times: Option<Vec<f64>>,
    samples: Samples,
    closed: bool,
    extrapolate: bool,
}

/// A curve's boolean field `name` (`"closed"`, `"extrapolate"`), else
/// `default` (its flag).
pub fn flag_of(doc: &Doc, m: &Map, at: &str, name: &str, default: bool) -> CliResult<bool> {
    match m.get(name) {
        None => Ok(default),
        Some(Value::Bool(b)) => Ok(*b),
        Some(v) => Err(doc.err(at, format!("\"{name}\" must be true or false, found {v}"))),
    }
}

/// Fields of an output curve, accepted and ignored on input so that the
/// output of `eval`/`interpolate` can be fed back to `eval`.
const OUTPUT_CURVE_FIELDS: &[&str] = &[
    "interpolated",
    "iterations",
    "residual",
    "construction",
    "data",
    "fit",
];

pub fn parse_parametrization(doc: &Doc, v: &Value, at: &str) -> CliResult<Parametrization> {
    match v.as_str() {
        Some("uniform") => Ok(Parametrization::Uniform),
        Some("chordal") | Some("chord") | Some("chord_length") => Ok(Parametrization::Chordal),
        Some("centripetal") => Ok(Parametrization::Centripetal),
        _ => Err(doc.err(
            at,
            format!(
                "\"parametrization\" must be \"uniform\", \"chordal\" or \"centripetal\", found {v}"
            ),
        )),
    }
}

/// The samples a curve asks for (see the module docs of `args` and the
/// help of `eval`): per-curve `sample_params`, per-curve `samples` (a count,
/// which `--samples` overrides), top-level `sample_params`, then
/// `--samples`, top-level `samples`, or [`DEFAULT_SAMPLES`].
pub fn parse_samples(
    doc: &Doc,
    curve: &Map,
    top: &Map,
    at: &str,
    cli: Option<usize>,
) -> CliResult<Samples> {
    let params_of = |m: &Map, at: &str| -> CliResult<Option<Vec<f64>>> {
        match m.get("sample_params") {
            None => Ok(None),
            Some(v) => Ok(Some(doc.numbers(v, &join(at, "\"sample_params\""))?)),
        }
    };
    // A per-curve "samples" array is the output of an earlier run: ignored.
    let count_of = |m: &Map, at: &str| -> CliResult<Option<usize>> {
        match m.get("samples") {
            None => Ok(None),
            Some(v) if v.is_array() => Ok(None),
            Some(v) => {
                let here = join(at, "\"samples\"");
                let n = doc.count(v, &here)?;
                Ok(Some(limits::samples(&format!("{}: {here}", doc.name), n)?))
            }
        }
    };
    for (m, here) in [(curve, at), (top, "")] {
        if m.contains_key("sample_params") && count_of(m, here)?.is_some() {
            return Err(doc.err(
                here,
                "give either \"samples\" or \"sample_params\", not both",
            ));
        }
    }
    if let Some(ts) = params_of(curve, at)? {
        return Ok(Samples::At(ts));
    }
    if let Some(n) = count_of(curve, at)? {
        return Ok(Samples::Even(cli.unwrap_or(n)));
    }
    if let Some(ts) = params_of(top, "")? {
        return Ok(Samples::At(ts));
    }
    Ok(Samples::Even(
        cli.or(count_of(top, "")?).unwrap_or(DEFAULT_SAMPLES),
    ))
}

pub fn top_and_curves(doc: &Doc) -> CliResult<(&Map, &[Value])> {
    let top = doc.object(&doc.root, "")?;
    let curves = check_top(doc, top)?;
    Ok((top, doc.objects(curves, "\"curves\"", "curve")?))
}

/// The checks of a curve input's top-level object, and its `"curves"`.
fn check_top<'a>(doc: &Doc, top: &'a Map) -> CliResult<&'a Value> {
    doc.check_fields(
        top,
        "",
        &["curves", "samples", "sample_params"],
        &["backend"],
    )?;
    top.get("curves")
        .ok_or_else(|| doc.err("", "missing field \"curves\" (see --help for the format)"))
}

pub fn degree_of(doc: &Doc, m: &Map, at: &str) -> CliResult<Option<usize>> {
    m.get("degree")
        .map(|v| {
            let here = join(at, "\"degree\"");
            let k = doc.count(v, &here)?;
            limits::degree(&format!("{}: {here}", doc.name), k)
        })
        .transpose()
}

/// Reads `eval` input: every curve, or with `--keep-going` the curves that
/// build and the ones that fail. An input of more curves than a chunk holds
/// is read in chunks ([`CurveChunks::for_each`]): every curve is parsed
/// (and its errors reported) before the first is built, and each chunk is
/// built, sampled and written before the next, so that the curves of a
/// large input are never all in memory besides the parsed document.
pub fn parse_eval_all(input: Input, s: &Settings) -> CliResult<CurveChunks> {
    CurveChunks::from_json(ChunkKind::Eval, input, s)
}

/// Reads `interpolate` input as [`parse_eval_all`] does.
pub fn parse_interpolate_all(input: Input, s: &Settings) -> CliResult<CurveChunks> {
    CurveChunks::from_json(ChunkKind::Interpolate, input, s)
}

/// The number of curves of a curve input.
fn curve_count(doc: &Doc) -> CliResult<usize> {
    Ok(top_and_curves(doc)?.1.len())
}

/// Reads `eval` input (all curves or the first error).
pub fn parse_eval(doc: &Doc, s: &Settings) -> CliResult<Vec<Job>> {
    let specs = eval_specs(doc, s, 0..curve_count(doc)?)?;
    let s = Settings {
        keep_going: false,
        ..s.clone()
    };
    Ok(build(&doc.name, None, 0, specs, &s)?.0)
}

/// Reads `interpolate` input (all curves or the first error).
pub fn parse_interpolate(doc: &Doc, s: &Settings) -> CliResult<Vec<Job>> {
    let specs = interpolate_specs(doc, s, 0..curve_count(doc)?)?;
    let s = Settings {
        keep_going: false,
        ..s.clone()
    };
    Ok(build_interpolated(&doc.name, 0, specs, &s)?.0)
}

/// The curves `range` of an `eval` input, as read.
fn eval_specs(doc: &Doc, s: &Settings, range: Range<usize>) -> CliResult<Vec<Spec>> {
    let (top, curves) = top_and_curves(doc)?;
    eval_specs_of(doc, top, &curves[range.clone()], range.start, s)
}

/// The curves `curves` of an `eval` input (whose top-level object is
/// `top`), the first of them curve `first`, as read.
fn eval_specs_of(
    doc: &Doc,
    top: &Map,
    curves: &[Value],
    first: usize,
    s: &Settings,
) -> CliResult<Vec<Spec>> {
    let mut specs = Vec::with_capacity(curves.len());
    for (i, c) in curves.iter().enumerate() {
        let i = first + i;
        let at = format!("curve {i}");
        let m = doc.object(c, &at)?;
        doc.check_fields(
            m,
            &at,
            &[
                "control_points",
                "degree",
                "knots",
                "samples",
                "sample_params",
                "closed",
                "extrapolate",
            ],
            OUTPUT_CURVE_FIELDS,
        )?;
        let cps = m.get("control_points").ok_or_else(|| {
            doc.err(&at, "missing field \"control_points\" (eval takes control points; interpolate takes \"points\")")
        })?;
        let rows = doc.point_rows(cps, &at, "control point", s.latlon)?;
        let points = match rows.ragged {
            None => Points::Flat {
                data: rows.data.into_owned(),
                dim: rows.width,
            },
            Some(_) => Points::Rows(doc.points(cps, &at, "control point", s.latlon)?),
        };
        let knots = m
            .get("knots")
            .map(|v| doc.numbers(v, &join(&at, "\"knots\"")))
            .transpose()?;
        let degree = degree_of(doc, m, &at)?;
        specs.push(Spec {
            points,
            explicit_degree: degree.is_some() || s.degree.is_some(),
            degree: degree.or(s.degree),
            knots,
            samples: parse_samples(doc, m, top, &at, s.samples)?,
            closed: flag_of(doc, m, &at, "closed", s.closed)?,
            extrapolate: flag_of(doc, m, &at, "extrapolate", s.extrapolate)?,
        });
    }
    Ok(specs)
}

/// The curves `range` of an `interpolate` input, as read.
fn interpolate_specs(doc: &Doc, s: &Settings, range: Range<usize>) -> CliResult<Vec<InterpSpec>> {
    let (top, curves) = top_and_curves(doc)?;
    interpolate_specs_of(doc, top, &curves[range.clone()], range.start, s)
}

/// The curves `curves` of an `interpolate` input, as [`eval_specs_of`].
fn interpolate_specs_of(
    doc: &Doc,
    top: &Map,
    curves: &[Value],
    first: usize,
    s: &Settings,
) -> CliResult<Vec<InterpSpec>> {
    let mut specs = Vec::with_capacity(curves.len());
    for (i, c) in curves.iter().enumerate() {
        let i = first + i;
        let at = format!("curve {i}");
        let m = doc.object(c, &at)?;
        doc.check_fields(
            m,
            &at,
            &[
                "points",
                "parametrization",
                "params",
                "degree",
                "samples",
                "sample_params",
                "closed",
                "extrapolate",
            ],
            &[],
        )?;
        let pts = m.get("points").ok_or_else(|| {
            doc.err(
                &at,
                "missing field \"points\" (the points the curve passes through)",
            )
        })?;
        let points = doc.points(pts, &at, "point", s.latlon)?;
        let given = if s.latlon {
            Some(doc.points(pts, &at, "point", false)?)
        } else {
            None
        };
        if m.contains_key("params") && m.contains_key("parametrization") {
            return Err(doc.err(
                &at,
                "give either \"params\" or \"parametrization\", not both",
            ));
        }
        let parametrization = match m.get("parametrization") {
            Some(v) => parse_parametrization(doc, v, &at)?,
            None => s.parametrization,
        };
        let times = m
            .get("params")
            .map(|v| doc.numbers(v, &join(&at, "\"params\"")))
            .transpose()?;
        specs.push(InterpSpec {
            points,
            given,
            degree: degree_of(doc, m, &at)?.or(s.degree).unwrap_or(3),
            parametrization,
            times,
            samples: parse_samples(doc, m, top, &at, s.samples)?,
            closed: flag_of(doc, m, &at, "closed", s.closed)?,
            extrapolate: flag_of(doc, m, &at, "extrapolate", s.extrapolate)?,
        });
    }
    Ok(specs)
}

/// The `[m, n, d]` of an NPY array of point sets, checked (with `latlon`,
/// `d` must be 2).
pub fn point_shape(shape: &[usize], name: &str, latlon: bool) -> CliResult<(usize, usize, usize)> {
    let [m, n, d] = shape[..] else {
        return Err(CliError::input(format!(
            "{name}: expected an array of shape [m, n, d+1] (m sets of n points), got shape {shape:?}"
        )));
    };
    // A set of no points, or points of no coordinates, hold no data for
    // any m: refused here, before m empty sets are made (or read in chunks).
    if m > 0 && n == 0 {
        return Err(CliError::input(format!(
            "{name}: shape {shape:?} has sets of no points (set 0 is empty)"
        )));
    }
    if m > 0 && d == 0 {
        return Err(CliError::input(format!(
            "{name}: shape {shape:?} has points of no coordinates"
        )));
    }
    if latlon && d != 2 {
        return Err(CliError::input(format!(
            "{name}: with --latlon the last axis holds [latitude, longitude], so it must have length 2, got {d}"
        )));
    }
    Ok((m, n, d))
}

/// Point `p` of set `s` as a unit-sphere input: as is, or converted from
/// `[lat, lon]`.
fn npy_point(x: &[f64], name: &str, latlon: bool, s: usize, p: usize) -> CliResult<Vec<f64>> {
    if latlon {
        Ok(super::json::checked_latlon(x[0], x[1])
            .map_err(|e| CliError::input(format!("{name}: set {s}, point {p}: {e}")))?
            .to_vec())
    } else {
        Ok(x.to_vec())
    }
}

/// Splits `data` (`m` sets of `n` points of `d` values, the first of them
/// set `first`) into lists of points.
fn split_sets(
    data: &[f64],
    m: usize,
    n: usize,
    d: usize,
    name: &str,
    latlon: bool,
    first: usize,
) -> CliResult<Vec<Vec<Vec<f64>>>> {
    let mut out = Vec::with_capacity(m);
    for s in 0..m {
        let mut set = Vec::with_capacity(n);
        for p in 0..n {
            let x = &data[(s * n + p) * d..(s * n + p + 1) * d];
            set.push(npy_point(x, name, latlon, first + s, p)?);
        }
        out.push(set);
    }
    Ok(out)
}

/// Checks that an NPY array of `shape` is 2-D with `m` rows and (when
/// given) `cols` columns.
pub fn check_rows(
    shape: &[usize],
    name: &str,
    m: usize,
    cols: Option<usize>,
    what: &str,
) -> CliResult {
    let ok = shape.len() == 2 && shape[0] == m && cols.is_none_or(|c| shape[1] == c);
    if !ok {
        let want = match cols {
            Some(c) => format!("[{m}, {c}]"),
            None => format!("[{m}, _]"),
        };
        return Err(CliError::input(format!(
            "{name}: expected {what} of shape {want}, got shape {shape:?}"
        )));
    }
    Ok(())
}

/// `m` rows of `c` values each.
fn split_rows(data: &[f64], c: usize, m: usize) -> Vec<Vec<f64>> {
    if c == 0 {
        return vec![Vec::new(); m];
    }
    data.chunks_exact(c).take(m).map(|r| r.to_vec()).collect()
}

/// Curves per chunk of an NPY input: each chunk is read, built, sampled
/// and written before the next is read, so that memory stays bounded
/// however many curves the input holds (issue 14). The environment variable
/// `SPHSPLINE_CHUNK_CURVES` sets it, for tests of the chunk boundaries.
const CHUNK_CURVES: usize = 1 << 16;

/// Samples per chunk of an NPY input with `--keep-going`, which holds a
/// chunk's samples until its curves are known good.
const KEEP_GOING_SAMPLES: usize = 1 << 20;

fn chunk_curves() -> usize {
    std::env::var("SPHSPLINE_CHUNK_CURVES")
        .ok()
        .and_then(|v| v.parse().ok())
        .filter(|&k| k > 0)
        .unwrap_or(CHUNK_CURVES)
}

/// The curves of a run: all in memory (a JSON input, or an NPY input that
/// fits in one chunk), or an NPY input read chunk by chunk
/// ([`CurveChunks::for_each`]).
pub struct CurveChunks {
    /// The first chunk: every curve when there is one chunk.
    pub first: Vec<Job>,
    /// The curves of the first chunk that failed (`--keep-going`).
    first_failed: Vec<Failed>,
    /// Curves in all.
    count: usize,
    /// The rest of an input read in chunks.
    rest: Option<Chunker>,
}

impl CurveChunks {
    /// Curves all in memory, with those that failed (`--keep-going`).
    pub fn with_failed(jobs: Vec<Job>, failed: Vec<Failed>) -> Self {
        CurveChunks {
            count: jobs.len() + failed.len(),
            first: jobs,
            first_failed: failed,
            rest: None,
        }
    }

    /// Whether every curve is in [`CurveChunks::first`].
    pub fn is_whole(&self) -> bool {
        self.rest.is_none()
    }

    /// Curves in all.
    pub fn count(&self) -> usize {
        self.count
    }

    /// Curves after the first chunk (not read yet).
    pub fn unread(&self) -> usize {
        self.count - self.first.len() - self.first_failed.len()
    }

    /// Samples in all, or an input error above [`limits::MAX_SAMPLES`].
    pub fn total_samples(&self) -> CliResult<usize> {
        match &self.rest {
            // Failed curves keep their rows in NPY output.
            None => limits::total_samples(
                self.first
                    .iter()
                    .map(|j| j.samples.len())
                    .chain(self.first_failed.iter().map(|f| f.samples)),
            ),
            Some(chunker) => chunker.total_samples(),
        }
    }

    /// The samples of the curves not known to fail: what decides where the
    /// run's work goes (`Runner::new`), so that curves that fail under
    /// `--keep-going` do not move the good ones to another engine. Chunks
    /// after the first are not built yet: all their curves count.
    pub fn work_samples(&self) -> CliResult<usize> {
        let failed: usize = self.first_failed.iter().map(|f| f.samples).sum();
        Ok(self.total_samples()?.saturating_sub(failed))
    }

    /// Calls `f(first_curve, jobs, failed)` on every chunk in order, reading
    /// and building each after the previous one is done; `failed` (empty
    /// without `--keep-going`) are the chunk's curves that failed, and
    /// `jobs` the others, in input order.
    fn for_each(&mut self, f: &mut ChunkFn) -> CliResult {
        f(0, &self.first, &self.first_failed)?;
        if let Some(chunker) = &mut self.rest {
            // Written: its memory goes back before the next chunk is read.
            self.first = Vec::new();
            self.first_failed = Vec::new();
            while let Some((start, jobs, failed)) = chunker.next()? {
                f(start, &jobs, &failed)?;
            }
        }
        Ok(())
    }

    fn from_chunker(mut chunker: Chunker) -> CliResult<Self> {
        let count = chunker.count();
        let (first, first_failed) = match chunker.next()? {
            Some((_, jobs, failed)) => (jobs, failed),
            None => Default::default(),
        };
        let rest = (chunker.start < count).then_some(chunker);
        Ok(CurveChunks {
            first,
            first_failed,
            count,
            rest,
        })
    }

    /// The curves of a JSON input, read in passes as `average` reads its
    /// batches ([`super::json::stream_field`]), so that neither the text
    /// nor a tree of all the curves is held (issue 24 item 2): the first
    /// checks the whole document and keeps its top-level fields (which may
    /// follow `"curves"`), the second reads every curve (every input error
    /// found before any curve is built, in the order and with the messages
    /// of the parsed document's readers) keeping only its samples, and
    /// then a reader on another thread hands the curves on a chunk at a
    /// time, each built, sampled and written before the next.
    fn from_json(kind: ChunkKind, input: Input, s: &Settings) -> CliResult<Self> {
        let base = input.doc();
        let mut count = 0usize;
        let streamed = super::json::stream_field(input.pass()?, "curves", true, &mut |_| {
            count += 1;
            Ok(())
        })
        .map_err(|e| input.parse_error(e))?;
        if let Some(v) = &streamed.not_object {
            base.object(v, "")?;
        }
        let doc = base.with_root(Value::Object(Map::from_fields(streamed.fields)));
        let top = doc.object(&doc.root, "")?;
        let curves = check_top(&doc, top)?;
        if !streamed.streamed {
            // Not an array: the error of the parsed document's reader.
            doc.objects(curves, "\"curves\"", "curve")?;
        }
        let mut counts = Vec::with_capacity(count);
        let mut failed: Option<CliError> = None;
        let mut i = 0usize;
        let r = super::json::stream_field(input.pass()?, "curves", false, &mut |v| {
            let one = std::slice::from_ref(&v);
            let samples = match kind {
                ChunkKind::Eval => eval_specs_of(&doc, top, one, i, s)
                    .map(|sp| sp.iter().map(|x| x.samples.len()).sum::<usize>()),
                ChunkKind::Interpolate => interpolate_specs_of(&doc, top, one, i, s)
                    .map(|sp| sp.iter().map(|x| x.samples.len()).sum::<usize>()),
            };
            i += 1;
            match samples {
                Ok(n) => {
                    counts.push(n);
                    Ok(())
                }
                Err(e) => {
                    let m = e.message.clone();
                    failed = Some(e);
                    Err(m)
                }
            }
        });
        if let Some(e) = failed {
            return Err(e);
        }
        r.map_err(|e| input.parse_error(e))?;
        let size = chunk_curves();
        let mut ends = Vec::new();
        let mut total = Ok(0);
        if count > size {
            total = limits::total_samples(counts.iter().copied());
            // With --keep-going a chunk's samples are held until its
            // curves are known good: chunks of about 2^20 samples.
            let (mut curves, mut samples) = (0, 0usize);
            for (i, &c) in counts.iter().enumerate() {
                let full = curves == size || (s.keep_going && samples + c > KEEP_GOING_SAMPLES);
                if full && curves > 0 {
                    ends.push(i);
                    (curves, samples) = (0, 0);
                }
                curves += 1;
                samples = samples.saturating_add(c);
            }
        }
        ends.push(count);
        drop(counts);
        let name = doc.name.clone();
        let chunks = read_curve_chunks(input, ends.clone());
        CurveChunks::from_chunker(Chunker {
            kind,
            source: Source::Json {
                doc,
                ends,
                total,
                chunks,
            },
            name,
            s: s.clone(),
            size,
            start: 0,
        })
    }
}

/// Reads the curves of `input` once more on another thread, handing them
/// on a chunk at a time (the chunk ending before curve `ends[k]`; one
/// empty chunk for no curves), at most one chunk ahead of the one being
/// built; it stops when the receiver is dropped.
fn read_curve_chunks(
    input: Input,
    ends: Vec<usize>,
) -> std::sync::mpsc::Receiver<CliResult<Vec<Value>>> {
    let (tx, rx) = std::sync::mpsc::sync_channel(1);
    std::thread::spawn(move || {
        let text = match input.pass() {
            Ok(t) => t,
            Err(e) => {
                let _ = tx.send(Err(e));
                return;
            }
        };
        let (mut chunk, mut k, mut start) = (Vec::new(), 0usize, 0usize);
        let mut stopped = false;
        let r = super::json::stream_field(text, "curves", false, &mut |v| {
            chunk.push(v);
            if start + chunk.len() == ends[k] {
                start = ends[k];
                k += 1;
                if tx.send(Ok(std::mem::take(&mut chunk))).is_err() {
                    stopped = true;
                    return Err("stopped".into());
                }
            }
            Ok(())
        });
        match r {
            Err(_) if stopped => {}
            Err(e) => {
                let _ = tx.send(Err(input.parse_error(e)));
            }
            Ok(_) if k == 0 => {
                let _ = tx.send(Ok(chunk));
            }
            Ok(_) => {}
        }
    });
    rx
}

/// A chunk: its first curve's index, its curves, and those of them that
/// failed (`--keep-going`).
type Chunk = (usize, Vec<Job>, Vec<Failed>);

/// What [`CurveChunks::for_each`] calls on every chunk.
type ChunkFn<'a> = dyn FnMut(usize, &[Job], &[Failed]) -> CliResult + 'a;

/// What a chunk of an NPY input becomes.
#[derive(Clone, Copy)]
enum ChunkKind {
    /// `eval`: control points, and knots in `aux`.
    Eval,
    /// `interpolate`: points, and parameters in `aux`.
    Interpolate,
}

/// Where a [`Chunker`]'s curves come from.
enum Source {
    /// An NPY input of `[m, n, d]` point sets, and its knots or parameters
    /// file (one row per set), read a chunk of curves at a time.
    Npy {
        main: npy::Rows<'static>,
        aux: Option<(npy::Rows<'static>, String)>,
        n: usize,
        d: usize,
    },
    /// A JSON input, its curves already checked: its top-level object (the
    /// document's root, `"curves"` left out), the end of each chunk, the
    /// samples in all, and the chunks' curves as they are read again
    /// ([`read_curve_chunks`]).
    Json {
        doc: Doc,
        ends: Vec<usize>,
        total: CliResult<usize>,
        chunks: std::sync::mpsc::Receiver<CliResult<Vec<Value>>>,
    },
}

/// Reads the curves of an input a chunk at a time, and builds them.
struct Chunker {
    kind: ChunkKind,
    source: Source,
    name: String,
    s: Settings,
    size: usize,
    /// The first curve of the next chunk.
    start: usize,
}

impl Chunker {
    /// Curves in all.
    fn count(&self) -> usize {
        match &self.source {
            Source::Npy { main, .. } => main.count(),
            Source::Json { ends, .. } => ends.last().copied().unwrap_or(0),
        }
    }

    /// Samples in all, or an input error above [`limits::MAX_SAMPLES`].
    fn total_samples(&self) -> CliResult<usize> {
        match &self.source {
            Source::Npy { main, .. } => limits::total_samples(std::iter::repeat_n(
                self.s.samples.unwrap_or(DEFAULT_SAMPLES),
                main.count(),
            )),
            Source::Json { total, .. } => total.clone(),
        }
    }

    /// The next chunk, as its first curve's index, its curves and those of
    /// them that failed (`--keep-going`); `None` after the last (an input of
    /// no curves has one, empty).
    fn next(&mut self) -> CliResult<Option<Chunk>> {
        let m = self.count();
        if self.start >= m && (m > 0 || self.start > 0) {
            return Ok(None);
        }
        let start = self.start;
        let s = &self.s;
        let (k, built) = match &mut self.source {
            Source::Json {
                doc, ends, chunks, ..
            } => {
                let end = ends.iter().copied().find(|&e| e > start).unwrap_or(m);
                let curves = chunks.recv().map_err(|_| {
                    CliError::runtime(format!("{}: the reader of the input stopped", doc.name))
                })??;
                debug_assert_eq!(curves.len(), end - start);
                let top = doc.object(&doc.root, "")?;
                let built = match self.kind {
                    ChunkKind::Eval => {
                        let specs = eval_specs_of(doc, top, &curves, start, s)?;
                        build(&doc.name, None, start, specs, s)?
                    }
                    ChunkKind::Interpolate => {
                        let specs = interpolate_specs_of(doc, top, &curves, start, s)?;
                        build_interpolated(&doc.name, start, specs, s)?
                    }
                };
                (end - start, built)
            }
            Source::Npy { main, aux, n, d } => {
                // With --keep-going a chunk's samples are held until its
                // curves are known good: chunks of about 2^20 samples.
                let size = if s.keep_going {
                    let per = s.samples.unwrap_or(DEFAULT_SAMPLES).max(1);
                    self.size.min((KEEP_GOING_SAMPLES / per).max(1))
                } else {
                    self.size
                };
                let k = size.min(m - start);
                let data = main.next_rows(k)?;
                let (aux, aux_name) = match aux {
                    Some((r, an)) => (
                        Some(split_rows(&r.next_rows(k)?, r.row_len(), k)),
                        Some(an.as_str()),
                    ),
                    None => (None, None),
                };
                let at = NpyChunk {
                    name: &self.name,
                    aux_name,
                    start,
                    k,
                    n: *n,
                    d: *d,
                    s,
                };
                let built = match self.kind {
                    ChunkKind::Eval => at.eval(&data, aux)?,
                    ChunkKind::Interpolate => at.interpolate(data, aux)?,
                };
                (k, built)
            }
        };
        // An empty input still makes one (empty) chunk.
        self.start = start + k.max(1);
        let (jobs, failed) = built;
        Ok(Some((start, jobs, failed)))
    }
}

/// A chunk of an NPY input: `k` sets of `n` points of `d` values from the
/// file `name`, the first of them set `start`, with the knots or
/// parameters from the file `aux_name`.
struct NpyChunk<'a> {
    name: &'a str,
    aux_name: Option<&'a str>,
    start: usize,
    k: usize,
    n: usize,
    d: usize,
    s: &'a Settings,
}

impl NpyChunk<'_> {
    fn eval(
        &self,
        data: &[f64],
        knots: Option<Vec<Vec<f64>>>,
    ) -> CliResult<(Vec<Job>, Vec<Failed>)> {
        let s = self.s;
        let (n, d) = (self.n, self.d);
        // One flat block of coordinates a curve (with --latlon the pairs
        // converted to unit vectors).
        let mut sets = Vec::with_capacity(self.k);
        for (c, set) in data.chunks_exact(n * d).take(self.k).enumerate() {
            let flat = if s.latlon {
                let mut xyz = Vec::with_capacity(n * 3);
                for (p, x) in set.chunks_exact(2).enumerate() {
                    xyz.extend(npy_point(x, self.name, true, self.start + c, p)?);
                }
                xyz
            } else {
                set.to_vec()
            };
            sets.push(flat);
        }
        let dim = if s.latlon { 3 } else { d };
        let mut knots = knots.map(|k| k.into_iter());
        let specs = sets
            .into_iter()
            .map(|data| Spec {
                points: Points::Flat { data, dim },
                degree: s.degree,
                explicit_degree: s.degree.is_some(),
                knots: knots.as_mut().and_then(|k| k.next()),
                samples: Samples::Even(s.samples.unwrap_or(DEFAULT_SAMPLES)),
                closed: s.closed,
                extrapolate: s.extrapolate,
            })
            .collect();
        build(self.name, self.aux_name, self.start, specs, s)
    }

    /// Interpolates the curves of a chunk with the library's
    /// [`interpolate_each`] (one flat array, in parallel, a `Result` per
    /// curve); the error reported is that of the first bad curve.
    fn interpolate(
        &self,
        data: Vec<f64>,
        times: Option<Vec<Vec<f64>>>,
    ) -> CliResult<(Vec<Job>, Vec<Failed>)> {
        let (s, start, k) = (self.s, self.start, self.k);
        let (n, d) = (self.n, self.d);
        // With --latlon the pairs become unit vectors, and are echoed as given.
        let (flat, dim, given) = if s.latlon {
            let mut flat = Vec::with_capacity(k * n * 3);
            for (j, x) in data.chunks_exact(2).enumerate() {
                flat.extend(npy_point(x, self.name, true, start + j / n, j % n)?);
            }
            (
                flat,
                3,
                Some(split_sets(&data, k, n, d, self.name, false, start)?),
            )
        } else {
            (data, d, None)
        };
        let params = InterpolationParams {
            degree: s.degree.unwrap_or(3),
            parametrization: s.parametrization,
            closed: s.closed,
            ..s.interpolation.clone()
        };
        let flat_times: Option<Vec<f64>> = times.map(|t| t.concat());
        let specs =
            InterpolationSpec::from_arrays(&flat, k, n, dim, flat_times.as_deref(), &params)
                .map_err(|e| located(self.name, self.aux_name, start, e))?;
        let results = interpolate_each(&specs);
        let mut given = given.map(|g| g.into_iter());
        let mut jobs = Vec::with_capacity(results.len());
        let mut failed = Vec::new();
        let per = s.samples.unwrap_or(DEFAULT_SAMPLES);
        for (i, r) in results.into_iter().enumerate() {
            let given = given.as_mut().and_then(|g| g.next());
            let r = match r {
                Ok(r) => r,
                Err(e) => {
                    let error = located(self.name, self.aux_name, start + i, unlocate(e));
                    if !s.keep_going {
                        return Err(error);
                    }
                    failed.push(Failed {
                        index: start + i,
                        error,
                        samples: per,
                    });
                    continue;
                }
            };
            jobs.push(Job {
                curve: r.curve.with_extrapolation(s.extrapolate),
                samples: Samples::Even(per),
                interp: Some(Interp {
                    params: r.params,
                    points: r.points,
                    given,
                    iterations: r.iterations,
                    residual: r.residual,
                    construction: r.construction,
                }),
                fit: None,
            });
        }
        Ok((jobs, failed))
    }
}

/// `e` without its outermost curve location (the library's index within a
/// chunk), to be located again at the curve's index in the input.
fn unlocate(e: Error) -> Error {
    match e {
        Error::At {
            location: Location::Curve { .. },
            source,
        } => *source,
        e => e,
    }
}

/// `eval --control-points C.npy [--knots K.npy]`, read chunk by chunk.
pub fn eval_from_npy(
    cp_path: &std::path::Path,
    knots_path: Option<&std::path::Path>,
    s: &Settings,
) -> CliResult<CurveChunks> {
    chunked(ChunkKind::Eval, cp_path, knots_path, s)
}

/// `interpolate --points P.npy [--params T.npy]`, read chunk by chunk.
pub fn interpolate_from_npy(
    p_path: &std::path::Path,
    params_path: Option<&std::path::Path>,
    s: &Settings,
) -> CliResult<CurveChunks> {
    chunked(ChunkKind::Interpolate, p_path, params_path, s)
}

fn chunked(
    kind: ChunkKind,
    path: &std::path::Path,
    aux_path: Option<&std::path::Path>,
    s: &Settings,
) -> CliResult<CurveChunks> {
    let name = path.display().to_string();
    let main = npy::open_rows(path)?;
    let (m, n, d) = point_shape(&main.shape, &name, s.latlon)?;
    let aux = match aux_path {
        Some(p) => {
            let r = npy::open_rows(p)?;
            let aname = p.display().to_string();
            match kind {
                ChunkKind::Eval => check_rows(&r.shape, &aname, m, None, "knots")?,
                ChunkKind::Interpolate => check_rows(
                    &r.shape,
                    &aname,
                    m,
                    Some(n + usize::from(s.closed)),
                    "parameters",
                )?,
            }
            Some((r, aname))
        }
        None => None,
    };
    CurveChunks::from_chunker(Chunker {
        kind,
        source: Source::Npy { main, aux, n, d },
        name,
        s: s.clone(),
        size: chunk_curves(),
        start: 0,
    })
}

/// A library error about curve `i` as the command line reports it: in the
/// file of the knots or parameters (`aux`) when about them, else in `name`.
fn located(name: &str, aux: Option<&str>, i: usize, e: Error) -> CliError {
    let files = Files {
        knots_or_times: aux,
        ..Files::one(name)
    };
    files.error(&e.at(format!("curve {i}")))
}

/// Builds and checks every curve of `eval`, in parallel; the error reported
/// is that of the first bad curve. The curves are numbered from `first`.
///
/// `aux` names the file of the knots when they came from one, for the
/// errors about them.
fn build(
    name: &str,
    aux: Option<&str>,
    first: usize,
    specs: Vec<Spec>,
    s: &Settings,
) -> CliResult<(Vec<Job>, Vec<Failed>)> {
    let results: Vec<(usize, CliResult<Job>)> = specs
        .into_par_iter()
        .enumerate()
        .map(|(i, spec)| (spec.samples.len(), build_one(name, aux, first + i, spec)))
        .collect();
    let mut jobs = Vec::with_capacity(results.len());
    let mut failed = Vec::new();
    for (i, (samples, r)) in results.into_iter().enumerate() {
        match r {
            Ok(j) => jobs.push(j),
            Err(error) if s.keep_going => failed.push(Failed {
                index: first + i,
                error,
                samples,
            }),
            Err(e) => return Err(e),
        }
    }
    Ok((jobs, failed))
}

fn build_one(name: &str, aux: Option<&str>, i: usize, spec: Spec) -> CliResult<Job> {
    let job = build_curve(name, aux, i, spec)?;
    check_samples(name, i, job)
}

fn build_curve(name: &str, aux: Option<&str>, i: usize, spec: Spec) -> CliResult<Job> {
    // Errors about the knots or the parameters name their own file.
    let file = |e: &Error| match (aux, e.root()) {
        (Some(a), Error::InvalidKnots(_) | Error::InvalidParams { .. }) => a,
        _ => name,
    };
    let lib = |e: Error| CliError::from_lib(file(&e), &e.at(format!("curve {i}")));
    let Spec {
        points,
        degree,
        explicit_degree,
        knots,
        samples,
        closed,
        extrapolate,
    } = spec;
    let n = points.len();
    if closed {
        // A period's knots (n + 1 of them) say nothing of the degree.
        let degree = degree.unwrap_or(3);
        let degree = if explicit_degree {
            degree
        } else {
            degree.min(n)
        };
        return Ok(Job {
            curve: SphereBSpline::closed(&points.rows(), degree, knots).map_err(lib)?,
            // A closed curve has no end to continue (`with_extrapolation`).
            samples,
            interp: None,
            fit: None,
        });
    }
    let mut implied = None;
    let degree = match (degree, &knots) {
        (Some(k), _) if explicit_degree => k,
        // Knots without a degree: the degree their number implies.
        (_, Some(kn)) if kn.len() > n => {
            implied = Some(kn.len());
            kn.len() - n - 1
        }
        (_, Some(kn)) => {
            return Err(CliError::input(format!(
                "{name}: curve {i}: {} knots for {n} control points: a curve of degree k needs n + k + 1 knots",
                kn.len()
            )))
        }
        // The default degree, lowered for short curves.
        (d, None) => d.unwrap_or(3).min(n.saturating_sub(1)),
    };
    let curve = SphereBSpline::new(&points.rows(), degree, knots).map_err(|e| match implied {
        Some(k) => CliError::from_lib(
            file(&e),
            &e.at(format!(
                "curve {i} (degree {degree}, implied by {k} knots for {n} control points)"
            )),
        ),
        None => lib(e),
    })?;
    Ok(Job {
        curve: curve.with_extrapolation(extrapolate),
        samples,
        interp: None,
        fit: None,
    })
}

/// One JSON curve's points as one row-major array and their dimension; no
/// points is [`Error::Empty`], points of unequal lengths the library's
/// [`Error::DimensionMismatch`] at the first that differs from the first.
fn flat_rows(rows: &[Vec<f64>]) -> Result<(Vec<f64>, usize)> {
    let dim = rows.first().ok_or(Error::Empty)?.len();
    if let Some((index, r)) = rows.iter().enumerate().find(|(_, r)| r.len() != dim) {
        return Err(Error::DimensionMismatch {
            index,
            expected: dim,
            found: r.len(),
        });
    }
    Ok((rows.concat(), dim))
}

/// Solves every interpolation of a JSON input with the library's
/// [`interpolate_each`] (in parallel, a `Result` per curve) and checks the
/// samples each curve asks for; the error reported is that of the first
/// bad curve, or with `--keep-going` every bad curve is kept apart.
fn build_interpolated(
    name: &str,
    first: usize,
    specs: Vec<InterpSpec>,
    s: &Settings,
) -> CliResult<(Vec<Job>, Vec<Failed>)> {
    // The library takes each curve's points as one row-major array; points
    // of unequal lengths are refused here with the library's own error.
    let flat: Vec<Result<(Vec<f64>, usize)>> =
        specs.iter().map(|sp| flat_rows(&sp.points)).collect();
    let each: Vec<InterpolationSpec> = specs
        .iter()
        .zip(&flat)
        .filter_map(|(sp, f)| {
            let (points, dim) = f.as_ref().ok()?;
            Some(InterpolationSpec {
                points,
                dim: *dim,
                times: sp.times.as_deref(),
                params: InterpolationParams {
                    degree: sp.degree,
                    parametrization: sp.parametrization,
                    closed: sp.closed,
                    ..s.interpolation.clone()
                },
            })
        })
        .collect();
    let mut solved = interpolate_each(&each).into_iter();
    drop(each);
    let results: Vec<Result<_>> = flat
        .into_iter()
        .map(|f| match f {
            Ok(_) => solved.next().expect("one result a spec"),
            Err(e) => Err(e),
        })
        .collect();
    let mut jobs = Vec::with_capacity(results.len());
    let mut failed = Vec::new();
    for (i, (sp, r)) in specs.into_iter().zip(results).enumerate() {
        let i = first + i;
        let samples = sp.samples.len();
        let job = r
            .map_err(|e| located(name, None, i, unlocate(e)))
            .and_then(|r| {
                check_samples(
                    name,
                    i,
                    Job {
                        curve: r.curve.with_extrapolation(sp.extrapolate),
                        samples: sp.samples,
                        interp: Some(Interp {
                            params: r.params,
                            points: r.points,
                            given: sp.given,
                            iterations: r.iterations,
                            residual: r.residual,
                            construction: r.construction,
                        }),
                        fit: None,
                    },
                )
            });
        match job {
            Ok(j) => jobs.push(j),
            Err(error) if s.keep_going => failed.push(Failed {
                index: i,
                error,
                samples,
            }),
            Err(e) => return Err(e),
        }
    }
    Ok((jobs, failed))
}

/// Checks explicit sample parameters against the curve's domain.
pub fn check_samples(name: &str, i: usize, job: Job) -> CliResult<Job> {
    if let Samples::At(ts) = &job.samples {
        let (lo, hi) = job.curve.domain();
        for (j, &t) in ts.iter().enumerate() {
            if !t.is_finite() {
                return Err(CliError::input(format!(
                    "{name}: curve {i}, sample {j}: t is not a finite number"
                )));
            }
            // Within the rounding slack of an end it is that end; an
            // extrapolating curve takes any finite t.
            if !job.curve.extrapolates() && job.curve.knots().span(t).is_err() {
                return Err(CliError::input(format!(
                    "{name}: curve {i}, sample {j}: t = {t} lies outside the curve's domain [{lo}, {hi}]"
                )));
            }
        }
    }
    Ok(job)
}

/// Total samples of `jobs` (no more than [`limits::MAX_SAMPLES`]).
pub fn total_samples(jobs: &[Job]) -> usize {
    jobs.iter().map(|j| j.samples.len()).sum()
}

/// Total samples of `jobs`, or an input error when they are more than
/// [`limits::MAX_SAMPLES`].
pub fn check_total_samples(jobs: &[Job]) -> CliResult<usize> {
    limits::total_samples(jobs.iter().map(|j| j.samples.len()))
}

/// The library's list of `jobs`: each curve with the samples wanted of it.
fn requests(jobs: &[Job]) -> Vec<CurveRequest<'_>> {
    jobs.iter()
        .map(|j| CurveRequest {
            curve: &j.curve,
            samples: match &j.samples {
                Samples::Even(n) => LibSamples::Even(*n),
                Samples::At(ts) => LibSamples::At(ts),
            },
        })
        .collect()
}

/// The batch of `jobs` (all on `S^2` or `S^3`), its samples in job order,
/// as the library builds it ([`CurveBatch::from_requests`]): what
/// `validate` compares.
pub fn make_batch(jobs: &[Job]) -> CliResult<CurveBatch> {
    CurveBatch::from_requests(&requests(jobs)).map_err(|e| CliError::from_lib("", &e))
}

/// A failed sample of the batch (the library's error, located at its curve
/// and sample) as the command line reports it, curve `c` numbered
/// `number(c)`.
fn sample_failure(e: &Error, number: &dyn Fn(usize) -> usize) -> CliError {
    let (curve, sample, t) = match e.locations()[..] {
        [Location::Curve { index: c }, Location::Sample {
            index: k,
            t: Some(t),
        }] => (number(*c), k, t),
        _ => return CliError::from_lib("", e),
    };
    match e.root() {
        Error::NoConvergence { iterations, .. } => CliError::runtime(format!(
            "curve {curve}, sample {sample} (t = {t}): no convergence after {iterations} iterations \
             (raise --max-iterations or --tolerance)"
        )),
        _ => CliError::input(format!(
            "curve {curve}, sample {sample} (t = {t}): the control points blended there do not \
             lie in an open hemisphere, so the spherical average is not defined"
        )),
    }
}

/// A failed sample as the command line reports it, curve `c` numbered
/// `number(c)`: one of the batch as [`sample_failure`] words it, one of the
/// per-curve CPU path (`batched` false) as the library does.
fn failure_of(e: &Error, batched: bool, number: &dyn Fn(usize) -> usize) -> CliError {
    if batched {
        return sample_failure(e, number);
    }
    let c = match e.locations().first() {
        Some(Location::Curve { index }) => *index,
        _ => 0,
    };
    CliError::from_lib(
        "",
        &unlocate(e.clone()).at(Location::Curve { index: number(c) }),
    )
}

/// Samples the progress bar is told of at once (each report takes a lock).
const BAR_STEP: u64 = 4096;

/// Counts samples for the progress bar, [`BAR_STEP`] at a time.
struct Ticks<'a> {
    bar: &'a indicatif::ProgressBar,
    pending: u64,
}

impl Ticks<'_> {
    fn tick(&mut self) {
        self.pending += 1;
        if self.pending == BAR_STEP {
            self.bar.inc(BAR_STEP);
            self.pending = 0;
        }
    }
}

impl Drop for Ticks<'_> {
    fn drop(&mut self) {
        self.bar.inc(self.pending);
    }
}

/// Where [`evaluate_stream`] hands each sample: its job, parameter, point,
/// and the engine that runs the batch.
type SampleSink<'a> = dyn FnMut(usize, f64, &[f64], UsedBackend) -> CliResult + 'a;

/// Samples every job, calling `sink(job, t, point, backend)` in job order,
/// sample order (`job` indexes `jobs`; errors number the curves from
/// `base`). The library routes the curves (the batch on the engine, the
/// rest on the CPU); `backend` is the engine that runs the batch, known at
/// the first sample. Returns its name (`"cpu"` when no curve went through
/// the batch).
pub fn evaluate_stream(
    jobs: &[Job],
    base: usize,
    runner: &Runner,
    bar: &indicatif::ProgressBar,
    sink: &mut SampleSink,
) -> CliResult<&'static str> {
    let reqs = requests(jobs);
    // The sink's own error (or the command's wording of a failed sample),
    // kept apart from the library's.
    let mut failure: Option<CliError> = None;
    let mut ticks = Ticks { bar, pending: 0 };
    let r = runner.evaluate_splines_streaming(&reqs, &mut |s| {
        let res = match s.point {
            Ok(p) => sink(s.curve, s.t, p, s.backend),
            Err(e) => Err(failure_of(e, s.batched, &|c| base + c)),
        };
        if let Err(e) = res {
            failure = Some(e);
            return Err(Error::InvalidParameter("stopped".into()));
        }
        ticks.tick();
        Ok(())
    });
    drop(ticks);
    if let Some(e) = failure {
        return Err(e);
    }
    let run = r.map_err(|e| CliError::from_lib("", &e))?;
    Ok(run.backend.name())
}

/// The samples of every job, in memory.
pub fn evaluate_all(jobs: &[Job], runner: &Runner) -> CliResult<(&'static str, Vec<CurveSamples>)> {
    let mut results: Vec<CurveSamples> = jobs
        .iter()
        .map(|j| Vec::with_capacity(j.samples.len()))
        .collect();
    let bar = output::progress(total_samples(jobs), runner.name());
    let backend = evaluate_stream(jobs, 0, runner, &bar, &mut |c, t, p, _| {
        results[c].push((t, p.to_vec()));
        Ok(())
    })?;
    bar.finish_and_clear();
    Ok((backend, results))
}

/// A point as written: `[lat, lon]` with `latlon`, else as is.
pub fn out_point(p: &[f64], latlon: bool) -> Out {
    if latlon && p.len() == 3 {
        Out::nums(&xyz_to_latlon(p))
    } else {
        Out::nums(p)
    }
}

/// The CSV header: `curve,t`, the coordinates, then the velocity (`v_`) and
/// acceleration (`a_`) columns asked for.
fn csv_header(dim: usize, latlon: bool, derivs: Derivs) -> String {
    let names = coord_names(dim, latlon);
    let mut header = format!("curve,t,{}", names.join(","));
    for (on, prefix) in [(derivs.velocity, "v_"), (derivs.acceleration, "a_")] {
        if on {
            for n in &names {
                header.push(',');
                header.push_str(prefix);
                header.push_str(n);
            }
        }
    }
    header
}

/// Column names of the coordinates.
fn coord_names(dim: usize, latlon: bool) -> Vec<String> {
    match (dim, latlon) {
        (3, true) => vec!["lat".into(), "lon".into()],
        (3, false) => ["x", "y", "z"].map(String::from).to_vec(),
        (4, false) => ["x", "y", "z", "w"].map(String::from).to_vec(),
        _ => (0..dim).map(|k| format!("x{k}")).collect(),
    }
}

/// The one dimension of all jobs (the first ones of an NPY input, whose
/// curves all have its last axis), for CSV and NPY output.
fn common_dim(jobs: &[Job], format: &str) -> CliResult<usize> {
    let dim = jobs.first().map_or(3, |j| j.curve.dim());
    if let Some((i, j)) = jobs.iter().enumerate().find(|(_, j)| j.curve.dim() != dim) {
        return Err(CliError::input(format!(
            "{format} output needs every curve in one dimension: curve 0 has {dim} coordinates, \
             curve {i} has {} (use JSON)",
            j.curve.dim()
        )));
    }
    Ok(dim)
}

/// Checks that the curves of a later chunk (from curve `base` on) have the
/// dimension `dim` of the first, for CSV and NPY output: a JSON input read
/// in chunks can change dimension after the first chunk was written (the
/// output is then discarded).
fn chunk_dim(jobs: &[Job], base: usize, dim: usize, format: &str) -> CliResult {
    match jobs.iter().position(|j| j.curve.dim() != dim) {
        Some(i) if base > 0 => Err(CliError::input(format!(
            "{format} output needs every curve in one dimension: curve 0 has {dim} coordinates, \
             curve {} has {} (use JSON)",
            base + i,
            jobs[i].curve.dim()
        ))),
        _ => Ok(()),
    }
}

/// `--latlon` is for points on `S^2` and cannot carry derivatives (vectors
/// in `R^(d+1)`); checked on the first chunk before anything is written.
fn check_output_options(chunks: &CurveChunks, latlon: bool, derivs: Derivs) -> CliResult {
    if latlon && derivs.any() {
        return Err(CliError::input(
            "--derivatives 1 or 2 writes vectors in R^(d+1): use it without --latlon",
        ));
    }
    if latlon {
        if let Some((i, j)) = chunks
            .first
            .iter()
            .enumerate()
            .find(|(_, j)| j.curve.dim() != 3)
        {
            return Err(CliError::input(format!(
                "--latlon is for points on S^2, but curve {i} has {} coordinates",
                j.curve.dim()
            )));
        }
    }
    Ok(())
}

/// Samples the curves of `chunks`, chunk by chunk, and writes them to
/// `target`.
pub fn write_jobs(
    chunks: &mut CurveChunks,
    runner: &Runner,
    target: &Target,
    latlon: bool,
    derivs: Derivs,
) -> CliResult {
    check_output_options(chunks, latlon, derivs)?;
    let total = chunks.total_samples()?;
    let bar = output::progress(total, runner.name());
    let r = match target.format {
        Format::Json if chunks.is_whole() && total <= STREAM_MIN => {
            let jobs = &chunks.first;
            let (backend, samples) = evaluate_all(jobs, runner)?;
            let d = derivatives_of(jobs, &samples, derivs)?;
            target.write_text(
                &to_json(jobs, backend, &samples, latlon, d.as_deref(), derivs).to_text(),
            )
        }
        Format::Json => stream_json(chunks, runner, target, latlon, derivs, &bar),
        Format::Csv => {
            let dim = common_dim(&chunks.first, "CSV")?;
            let mut out = target.open()?;
            let name = out.name();
            let werr = |e: std::io::Error| CliError::write(&name, &e);
            writeln!(out.writer(), "{}", csv_header(dim, latlon, derivs)).map_err(werr)?;
            chunks.for_each(&mut |base, jobs, _| {
                chunk_dim(jobs, base, dim, "CSV")?;
                evaluate_stream(jobs, base, runner, &bar, &mut |c, t, p, _| {
                    let w = out.writer();
                    write!(w, "{},{}", base + c, super::json::fmt_f64(t)).map_err(werr)?;
                    let ll;
                    let xs: &[f64] = if latlon {
                        ll = xyz_to_latlon(p);
                        &ll
                    } else {
                        p
                    };
                    for &x in xs {
                        write!(w, ",{}", super::json::fmt_f64(x)).map_err(werr)?;
                    }
                    if derivs.any() {
                        let d = sample_derivatives(jobs, base, c, t)?;
                        for x in derivative_columns(&d, derivs) {
                            write!(w, ",{}", super::json::fmt_f64(x)).map_err(werr)?;
                        }
                    }
                    w.write_all(b"\n").map_err(werr)
                })
                .map(|_| ())
            })?;
            out.finish()
        }
        Format::Npy => {
            let dim = common_dim(&chunks.first, "NPY")?;
            let path = target.path.as_ref().expect("NPY output has a path");
            write_npy(chunks, runner, path, dim, latlon, derivs, &bar)
        }
    };
    bar.finish_and_clear();
    r
}

/// Streams the samples to `path` (`[total, d+1]`, or `[total, 2]` with
/// `latlon`) and their parameters and curve indices to the companion file
/// (`[total, 2]`).
fn write_npy(
    chunks: &mut CurveChunks,
    runner: &Runner,
    path: &std::path::Path,
    dim: usize,
    latlon: bool,
    derivs: Derivs,
    bar: &indicatif::ProgressBar,
) -> CliResult {
    let total = chunks.total_samples()?;
    let per = 1 + usize::from(derivs.velocity) + usize::from(derivs.acceleration);
    let cols = if latlon { 2 } else { dim * per };
    let side = npy::companion_path(path);
    let mut points_file = AtomicFile::create(path)?;
    let mut params_file = AtomicFile::create(&side)?;
    let (pname, sname) = (path.display().to_string(), side.display().to_string());
    {
        let mut pw = npy::writer(points_file.writer(), &[total, cols])
            .map_err(|e| CliError::write(&pname, &e))?;
        let mut sw = npy::writer(params_file.writer(), &[total, 2])
            .map_err(|e| CliError::write(&sname, &e))?;
        chunks.for_each(&mut |base, jobs, _| {
            chunk_dim(jobs, base, dim, "NPY")?;
            evaluate_stream(jobs, base, runner, bar, &mut |c, t, p, _| {
                let r = if latlon {
                    pw.extend(xyz_to_latlon(p))
                } else {
                    pw.extend(p.iter().copied())
                };
                r.map_err(|e| CliError::write(&pname, &e))?;
                if derivs.any() {
                    let d = sample_derivatives(jobs, base, c, t)?;
                    pw.extend(derivative_columns(&d, derivs))
                        .map_err(|e| CliError::write(&pname, &e))?;
                }
                sw.extend([t, (base + c) as f64])
                    .map_err(|e| CliError::write(&sname, &e))
            })
            .map(|_| ())
        })?;
        pw.finish().map_err(|e| CliError::write(&pname, &e))?;
        sw.finish().map_err(|e| CliError::write(&sname, &e))?;
    }
    output::commit_all(vec![points_file, params_file])
}

// ---- `--keep-going` (issue 11): every curve its own result. ----

/// The samples of every job, each curve its own result (`--keep-going`): a
/// failed sample fails its curve, and the others go on. `number(c)` is job
/// `c`'s index in the input. Returns the backend's name too.
fn evaluate_each(
    jobs: &[Job],
    number: &dyn Fn(usize) -> usize,
    runner: &Runner,
    bar: &indicatif::ProgressBar,
) -> CliResult<(&'static str, Vec<CliResult<CurveSamples>>)> {
    let mut results: Vec<CliResult<CurveSamples>> = jobs
        .iter()
        .map(|j| Ok(Vec::with_capacity(j.samples.len())))
        .collect();
    let reqs = requests(jobs);
    let mut ticks = Ticks { bar, pending: 0 };
    let run = runner
        .evaluate_splines_streaming(&reqs, &mut |s| {
            let slot = &mut results[s.curve];
            match s.point {
                Ok(p) => {
                    if let Ok(rows) = slot {
                        rows.push((s.t, p.to_vec()));
                    }
                }
                Err(e) => {
                    if slot.is_ok() {
                        *slot = Err(failure_of(e, s.batched, number));
                    }
                }
            }
            ticks.tick();
            Ok(())
        })
        .map_err(|e| CliError::from_lib("", &e))?;
    Ok((run.backend.name(), results))
}

/// One curve of a `--keep-going` chunk, in input order.
enum Item<'a> {
    /// Built and sampled: its samples and their derivatives, or why it failed.
    Done(
        &'a Job,
        CliResult<(CurveSamples, Option<Vec<CurveDerivatives>>)>,
    ),
    /// Failed before it could be sampled.
    Failed(&'a Failed),
}

/// The curves of a chunk (`jobs` and `failed`, from curve `base`) in input
/// order, sampled.
fn sample_chunk<'a>(
    base: usize,
    jobs: &'a [Job],
    failed: &'a [Failed],
    runner: &Runner,
    derivs: Derivs,
    bar: &indicatif::ProgressBar,
) -> CliResult<(&'static str, Vec<(usize, Item<'a>)>)> {
    // The input index of each job: the chunk's indices without the failed.
    let mut numbers = Vec::with_capacity(jobs.len());
    let mut f = failed.iter().map(|f| f.index).peekable();
    let mut i = base;
    while numbers.len() < jobs.len() {
        if f.next_if_eq(&i).is_none() {
            numbers.push(i);
        }
        i += 1;
    }
    let (backend, results) = evaluate_each(jobs, &|c| numbers[c], runner, bar)?;
    let mut items: Vec<(usize, Item)> = Vec::with_capacity(jobs.len() + failed.len());
    items.extend(failed.iter().map(|f| (f.index, Item::Failed(f))));
    for (c, (j, r)) in jobs.iter().zip(results).enumerate() {
        let r = r.and_then(|rows| {
            if !derivs.any() {
                return Ok((rows, None));
            }
            let ds = rows
                .iter()
                .map(|(t, _)| sample_derivatives(std::slice::from_ref(j), numbers[c], 0, *t))
                .collect::<CliResult<Vec<_>>>()?;
            Ok((rows, Some(ds)))
        });
        items.push((numbers[c], Item::Done(j, r)));
    }
    items.sort_by_key(|(i, _)| *i);
    Ok((backend, items))
}

/// The outcome of one curve for the output and the status file.
fn item_error<'a>(item: &'a Item) -> Option<&'a CliError> {
    match item {
        Item::Done(_, Ok(_)) => None,
        Item::Done(_, Err(e)) => Some(e),
        Item::Failed(f) => Some(&f.error),
    }
}

/// The JSON object of a failed curve: its fields when it was built, with
/// `"error"` in place of `"samples"`; only `"error"` when it was not.
fn failed_out(j: Option<&Job>, e: &CliError, latlon: bool) -> Out {
    let mut fields = j.map(|j| curve_head(j, latlon)).unwrap_or_default();
    fields.push(("error", output::error_object(e)));
    if let Some(j) = j {
        fields.extend(curve_tail(j, latlon));
    }
    Out::Obj(fields)
}

/// Samples and writes the curves of `chunks` with `--keep-going`: every
/// curve that succeeds is written as without the flag, each failure is
/// reported on standard error and marked (see [`output::status_output`]).
/// Returns how many curves failed.
pub fn write_keep_going(
    chunks: &mut CurveChunks,
    runner: &Runner,
    target: &Target,
    latlon: bool,
    derivs: Derivs,
) -> CliResult<usize> {
    check_output_options(chunks, latlon, derivs)?;
    let total = chunks.total_samples()?;
    let count = chunks.count();
    let bar = output::progress(total, runner.name());
    let mut codes: Vec<i32> = Vec::with_capacity(count);
    let mut note = |item: &Item| {
        let e = item_error(item);
        if let Some(e) = e {
            output::report_failure(e);
        }
        codes.push(output::status_code(e));
    };
    let status = output::status_output(target, true);
    let r = match target.format {
        Format::Json => {
            let mut out = target.open()?;
            let name = out.name();
            let werr = |e: std::io::Error| CliError::write(&name, &e);
            let mut started = false;
            chunks.for_each(&mut |base, jobs, failed| {
                let (backend, items) = sample_chunk(base, jobs, failed, runner, derivs, &bar)?;
                if !started {
                    json_header(backend, out.writer()).map_err(werr)?;
                    started = true;
                }
                for (i, item) in &items {
                    note(item);
                    let text = match item {
                        Item::Done(j, Ok((rows, ds))) => {
                            curve_out(j, rows, latlon, ds.as_deref(), derivs)
                        }
                        Item::Done(j, Err(e)) => failed_out(Some(j), e, latlon),
                        Item::Failed(f) => failed_out(None, &f.error, latlon),
                    }
                    .pretty_at(4, 4);
                    let sep = if i + 1 < count { ",\n" } else { "\n" };
                    write!(out.writer(), "    {text}{sep}").map_err(werr)?;
                }
                Ok(())
            })?;
            if !started {
                json_header("cpu", out.writer()).map_err(werr)?;
            }
            out.writer().write_all(b"  ]\n}\n").map_err(werr)?;
            out.finish()
        }
        Format::Csv => {
            let dim = common_dim(&chunks.first, "CSV")?;
            let mut out = target.open()?;
            let name = out.name();
            let werr = |e: std::io::Error| CliError::write(&name, &e);
            writeln!(out.writer(), "{}", csv_header(dim, latlon, derivs)).map_err(werr)?;
            chunks.for_each(&mut |base, jobs, failed| {
                chunk_dim(jobs, base, dim, "CSV")?;
                let (_, items) = sample_chunk(base, jobs, failed, runner, derivs, &bar)?;
                for (i, item) in &items {
                    note(item);
                    let Item::Done(_, Ok((rows, ds))) = item else {
                        continue;
                    };
                    for (s, (t, p)) in rows.iter().enumerate() {
                        let w = out.writer();
                        write!(w, "{i},{}", super::json::fmt_f64(*t)).map_err(werr)?;
                        let ll;
                        let xs: &[f64] = if latlon {
                            ll = xyz_to_latlon(p);
                            &ll
                        } else {
                            p
                        };
                        for &x in xs {
                            write!(w, ",{}", super::json::fmt_f64(x)).map_err(werr)?;
                        }
                        if let Some(ds) = ds {
                            for x in derivative_columns(&ds[s], derivs) {
                                write!(w, ",{}", super::json::fmt_f64(x)).map_err(werr)?;
                            }
                        }
                        w.write_all(b"\n").map_err(werr)?;
                    }
                }
                Ok(())
            })?;
            match (out, &status) {
                (output::TextOut::File(f, _), Some(sp)) => {
                    output::commit_all(vec![f, output::status_file(sp, &codes)?])
                }
                (out, _) => out.finish(),
            }
        }
        Format::Npy => {
            let dim = common_dim(&chunks.first, "NPY")?;
            let path = target.path.as_ref().expect("NPY output has a path");
            let per = 1 + usize::from(derivs.velocity) + usize::from(derivs.acceleration);
            let cols = if latlon { 2 } else { dim * per };
            let side = npy::companion_path(path);
            let mut points_file = AtomicFile::create(path)?;
            let mut params_file = AtomicFile::create(&side)?;
            let (pname, sname) = (path.display().to_string(), side.display().to_string());
            {
                let mut pw = npy::writer(points_file.writer(), &[total, cols])
                    .map_err(|e| CliError::write(&pname, &e))?;
                let mut sw = npy::writer(params_file.writer(), &[total, 2])
                    .map_err(|e| CliError::write(&sname, &e))?;
                chunks.for_each(&mut |base, jobs, failed| {
                    chunk_dim(jobs, base, dim, "NPY")?;
                    let (_, items) = sample_chunk(base, jobs, failed, runner, derivs, &bar)?;
                    for (i, item) in &items {
                        note(item);
                        let pe = |e: std::io::Error| CliError::write(&pname, &e);
                        let se = |e: std::io::Error| CliError::write(&sname, &e);
                        match item {
                            Item::Done(_, Ok((rows, ds))) => {
                                for (s, (t, p)) in rows.iter().enumerate() {
                                    if latlon {
                                        pw.extend(xyz_to_latlon(p)).map_err(pe)?;
                                    } else {
                                        pw.extend(p.iter().copied()).map_err(pe)?;
                                    }
                                    if let Some(ds) = ds {
                                        pw.extend(derivative_columns(&ds[s], derivs))
                                            .map_err(pe)?;
                                    }
                                    sw.extend([*t, *i as f64]).map_err(se)?;
                                }
                            }
                            // A failed curve keeps its rows, all zeros.
                            _ => {
                                let rows = match item {
                                    Item::Done(j, _) => j.samples.len(),
                                    Item::Failed(f) => f.samples,
                                };
                                pw.extend(std::iter::repeat_n(0.0, rows * cols))
                                    .map_err(pe)?;
                                sw.extend(std::iter::repeat_n(0.0, rows * 2)).map_err(se)?;
                            }
                        }
                    }
                    Ok(())
                })?;
                pw.finish().map_err(|e| CliError::write(&pname, &e))?;
                sw.finish().map_err(|e| CliError::write(&sname, &e))?;
            }
            let mut files = vec![points_file, params_file];
            if let Some(sp) = &status {
                files.push(output::status_file(sp, &codes)?);
            }
            output::commit_all(files)
        }
    };
    bar.finish_and_clear();
    r?;
    Ok(codes.iter().filter(|&&c| c != output::STATUS_OK).count())
}

/// The derivatives of every sample (computed on the CPU in `f64`, in
/// parallel), when any are wanted.
fn derivatives_of(
    jobs: &[Job],
    samples: &[CurveSamples],
    derivs: Derivs,
) -> CliResult<Option<Vec<Vec<CurveDerivatives>>>> {
    if !derivs.any() {
        return Ok(None);
    }
    let all: CliResult<Vec<Vec<CurveDerivatives>>> = jobs
        .par_iter()
        .zip(samples)
        .enumerate()
        .map(|(c, (j, rows))| {
            rows.iter()
                .enumerate()
                .map(|(k, (t, _))| {
                    j.curve.derivatives(*t).map_err(|e| {
                        CliError::from_lib(
                            "",
                            &e.at(Location::Sample {
                                index: k,
                                t: Some(*t),
                            })
                            .at(Location::Curve { index: c }),
                        )
                    })
                })
                .collect()
        })
        .collect();
    all.map(Some)
}

/// The velocity and/or acceleration coordinates, in that order.
fn derivative_columns(d: &CurveDerivatives, derivs: Derivs) -> Vec<f64> {
    let mut out = Vec::new();
    if derivs.velocity {
        out.extend_from_slice(&d.velocity);
    }
    if derivs.acceleration {
        out.extend_from_slice(&d.acceleration);
    }
    out
}

/// The derivatives of sample `t` of curve `c` of `jobs` (CPU, `f64`), the
/// curves numbered from `base`.
fn sample_derivatives(jobs: &[Job], base: usize, c: usize, t: f64) -> CliResult<CurveDerivatives> {
    jobs[c]
        .curve
        .derivatives(t)
        .map_err(|e| CliError::from_lib("", &e.at(Location::Curve { index: base + c })))
}

/// The fields of an output curve before its samples. A closed curve is
/// written as it is read: its n distinct control points and the n + 1
/// knots of one period.
fn curve_head(j: &Job, latlon: bool) -> Vec<(&'static str, Out)> {
    let k = j.curve.degree();
    let (knots, cps): (&[f64], Vec<Out>) = if j.curve.is_closed() {
        let n = j.curve.len() - k;
        (
            &j.curve.knots().knots()[k..=n + k],
            j.curve
                .control_points()
                .take(n)
                .map(|p| out_point(p, latlon))
                .collect(),
        )
    } else {
        (
            j.curve.knots().knots(),
            j.curve
                .control_points()
                .map(|p| out_point(p, latlon))
                .collect(),
        )
    };
    let mut fields = vec![("degree", Out::Int(k as u64))];
    if j.curve.is_closed() {
        fields.push(("closed", Out::Bool(true)));
    }
    if j.curve.extrapolates() {
        fields.push(("extrapolate", Out::Bool(true)));
    }
    fields.push(("knots", Out::nums(knots)));
    fields.push(("control_points", Out::Arr(cps)));
    fields
}

/// One output sample, with its derivatives when wanted.
fn sample_out(
    t: f64,
    p: &[f64],
    latlon: bool,
    d: Option<&CurveDerivatives>,
    derivs: Derivs,
) -> Out {
    let mut o = vec![("t", Out::Num(t)), ("point", out_point(p, latlon))];
    if let Some(d) = d {
        if derivs.velocity {
            o.push(("velocity", Out::nums(&d.velocity)));
        }
        if derivs.acceleration {
            o.push(("acceleration", Out::nums(&d.acceleration)));
        }
    }
    Out::Obj(o)
}

/// The fields of an output curve after its samples (interpolated and
/// fitted curves).
fn curve_tail(j: &Job, latlon: bool) -> Vec<(&'static str, Out)> {
    let mut fields = Vec::new();
    if let Some(ip) = &j.interp {
        fields.push((
            "interpolated",
            Out::Arr(
                ip.params
                    .iter()
                    .enumerate()
                    .map(|(k, t)| {
                        let point = match &ip.given {
                            Some(g) if latlon => Out::nums(&g[k]),
                            _ => out_point(&ip.points[k], latlon),
                        };
                        Out::Obj(vec![("t", Out::Num(*t)), ("point", point)])
                    })
                    .collect(),
            ),
        ));
        fields.push(("iterations", Out::Int(ip.iterations as u64)));
        fields.push(("residual", Out::Num(ip.residual)));
        fields.push(("construction", Out::Str(ip.construction.name().to_string())));
    }
    if let Some(f) = &j.fit {
        fields.extend(f.json_fields(latlon));
    }
    fields
}

/// One output curve with its samples (and their derivatives, `ds`).
fn curve_out(
    j: &Job,
    rows: &[(f64, Vec<f64>)],
    latlon: bool,
    ds: Option<&[CurveDerivatives]>,
    derivs: Derivs,
) -> Out {
    let mut fields = curve_head(j, latlon);
    fields.push((
        "samples",
        Out::Arr(
            rows.iter()
                .enumerate()
                .map(|(s, (t, p))| sample_out(*t, p, latlon, ds.map(|d| &d[s]), derivs))
                .collect(),
        ),
    ));
    fields.extend(curve_tail(j, latlon));
    Out::Obj(fields)
}

/// The JSON output of `eval` and `interpolate` (`derivatives`, when given,
/// the derivatives of each sample).
pub fn to_json(
    jobs: &[Job],
    backend: &str,
    samples: &[CurveSamples],
    latlon: bool,
    derivatives: Option<&[Vec<CurveDerivatives>]>,
    derivs: Derivs,
) -> Out {
    let curves = jobs
        .iter()
        .zip(samples)
        .enumerate()
        .map(|(c, (j, rows))| curve_out(j, rows, latlon, derivatives.map(|d| &d[c][..]), derivs))
        .collect();
    Out::Obj(vec![
        ("backend", Out::Str(backend.to_string())),
        ("curves", Out::Arr(curves)),
    ])
}

/// Runs up to this many samples in all are written from memory; longer
/// ones are streamed (the same text, laid out piece by piece).
const STREAM_MIN: usize = 4096;

/// A curve with up to this many samples is laid out whole, as
/// [`to_json`] would; a longer one sample by sample.
const CURVE_IN_MEMORY: usize = 1024;

/// Writes the JSON of [`to_json`] as the samples arrive, holding at most
/// [`CURVE_IN_MEMORY`] samples: curves are elements of an array at
/// indent 4, samples of a long curve elements at indent 8, exactly where
/// [`Out::to_text`] puts them. The curves come chunk by chunk: `jobs` are
/// the chunk's, the first of them curve `base`.
struct JsonStream {
    latlon: bool,
    /// Curves in all.
    count: usize,
    open: Option<usize>,
    next: usize,
    k: usize,
    buf: CurveSamples,
    derivs: Derivs,
    dbuf: Vec<CurveDerivatives>,
}

impl JsonStream {
    fn new(count: usize, latlon: bool, derivs: Derivs) -> Self {
        JsonStream {
            latlon,
            count,
            open: None,
            next: 0,
            k: 0,
            buf: Vec::new(),
            derivs,
            dbuf: Vec::new(),
        }
    }

    fn begin(&mut self, j: &Job, w: &mut dyn std::io::Write) -> std::io::Result<()> {
        self.k = 0;
        self.buf.clear();
        self.dbuf.clear();
        if j.samples.len() <= CURVE_IN_MEMORY {
            return Ok(());
        }
        w.write_all(b"    {\n")?;
        for (k, v) in curve_head(j, self.latlon) {
            writeln!(w, "      \"{k}\": {},", v.pretty_at(6, 6 + k.len() + 4))?;
        }
        w.write_all(b"      \"samples\": [\n")
    }

    #[allow(clippy::too_many_arguments)]
    fn sample(
        &mut self,
        jobs: &[Job],
        base: usize,
        c: usize,
        t: f64,
        p: &[f64],
        d: Option<CurveDerivatives>,
        w: &mut dyn std::io::Write,
    ) -> std::io::Result<()> {
        while self.open != Some(base + c) {
            if let Some(o) = self.open.take() {
                self.end(&jobs[o - base], o, w)?;
            }
            let q = self.next;
            self.begin(&jobs[q - base], w)?;
            self.open = Some(q);
            self.next = q + 1;
        }
        let n = jobs[c].samples.len();
        if n <= CURVE_IN_MEMORY {
            self.buf.push((t, p.to_vec()));
            self.dbuf.extend(d);
        } else {
            let sep = if self.k + 1 < n { ",\n" } else { "\n" };
            write!(
                w,
                "        {}{sep}",
                sample_out(t, p, self.latlon, d.as_ref(), self.derivs).pretty_at(8, 8)
            )?;
        }
        self.k += 1;
        Ok(())
    }

    /// Ends curve `c` (the job `j`).
    fn end(&mut self, j: &Job, c: usize, w: &mut dyn std::io::Write) -> std::io::Result<()> {
        if j.samples.len() <= CURVE_IN_MEMORY {
            let ds = self.derivs.any().then_some(&self.dbuf[..]);
            let text = curve_out(j, &self.buf, self.latlon, ds, self.derivs).pretty_at(4, 4);
            write!(w, "    {text}")?;
        } else {
            w.write_all(b"      ]")?;
            for (k, v) in curve_tail(j, self.latlon) {
                write!(w, ",\n      \"{k}\": {}", v.pretty_at(6, 6 + k.len() + 4))?;
            }
            w.write_all(b"\n    }")?;
        }
        w.write_all(if c + 1 < self.count { b",\n" } else { b"\n" })
    }

    /// Ends the chunk `jobs` (from curve `base`): the open curve and any
    /// after it without samples.
    fn end_chunk(
        &mut self,
        jobs: &[Job],
        base: usize,
        w: &mut dyn std::io::Write,
    ) -> std::io::Result<()> {
        if let Some(o) = self.open.take() {
            self.end(&jobs[o - base], o, w)?;
        }
        while self.next < base + jobs.len() {
            let q = self.next;
            self.begin(&jobs[q - base], w)?;
            self.end(&jobs[q - base], q, w)?;
            self.next = q + 1;
        }
        Ok(())
    }

    fn finish(&mut self, w: &mut dyn std::io::Write) -> std::io::Result<()> {
        w.write_all(b"  ]\n}\n")
    }
}

/// The JSON text before the first curve.
fn json_header(backend: &str, w: &mut dyn std::io::Write) -> std::io::Result<()> {
    write!(
        w,
        "{{\n  \"backend\": {},\n  \"curves\": [\n",
        Out::Str(backend.into()).pretty_at(2, 13)
    )
}

/// Streams the JSON of a long run to `target`, chunk by chunk.
fn stream_json(
    chunks: &mut CurveChunks,
    runner: &Runner,
    target: &Target,
    latlon: bool,
    derivs: Derivs,
    bar: &indicatif::ProgressBar,
) -> CliResult {
    let mut out = target.open()?;
    let name = out.name();
    let werr = |e: std::io::Error| CliError::write(&name, &e);
    // The header waits for the first sample: by then the engine that runs
    // the batch is known (`--backend auto` may hand it to the CPU).
    let mut started = false;
    let mut s = JsonStream::new(chunks.count(), latlon, derivs);
    let mut backend = "cpu";
    chunks.for_each(&mut |base, jobs, _| {
        backend = evaluate_stream(jobs, base, runner, bar, &mut |c, t, p, used| {
            if !started {
                json_header(used.name(), out.writer()).map_err(werr)?;
                started = true;
            }
            let d = if derivs.any() {
                Some(sample_derivatives(jobs, base, c, t)?)
            } else {
                None
            };
            s.sample(jobs, base, c, t, p, d, out.writer()).map_err(werr)
        })?;
        if !started {
            json_header(backend, out.writer()).map_err(werr)?;
            started = true;
        }
        s.end_chunk(jobs, base, out.writer()).map_err(werr)
    })?;
    if !started {
        json_header(backend, out.writer()).map_err(werr)?;
    }
    s.finish(out.writer()).map_err(werr)?;
    out.finish()
}

/// Draws the curves of `jobs` into a temporary file for `path`, to be
/// committed once the main output is written; returns it (`None` when there
/// is nothing to draw) and a line for the user (what was drawn, and what
/// was not). `more` curves follow `jobs` (the rest of an NPY input read
/// chunk by chunk, all in the dimension of the first).
///
/// A path ending in `.html` (or `.htm`) gets the interactive viewer
/// ([`sphspline::picture::viewer_html`]) of the curves on `S^2` and `S^3`; any other
/// an SVG: the curves on `S^2` as the talk's figures, or, when there are
/// none, the orientation paths on `S^3` (body axes, and the rates of the
/// first path in the body frame, the acceleration with `--derivatives 2`).
pub fn plot_jobs(
    jobs: &[Job],
    more: usize,
    path: &std::path::Path,
    title: &str,
    derivs: Derivs,
) -> CliResult<(Option<AtomicFile>, String)> {
    let count_in = |dim: usize| {
        let here = jobs.iter().filter(|j| j.curve.dim() == dim).count();
        here + if jobs.first().is_some_and(|j| j.curve.dim() == dim) {
            more
        } else {
            0
        }
    };
    let (on_s2, on_s3) = (count_in(3), count_in(4));
    let total = jobs.len() + more;
    let plural = |n: usize| if n == 1 { "" } else { "s" };
    let is_are = |n: usize| if n == 1 { "is" } else { "are" };
    let html = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("html") || e.eq_ignore_ascii_case("htm"));
    let mut notes = Vec::new();
    let higher = total - on_s2 - on_s3;
    if higher > 0 {
        notes.push(format!(
            "curves on S^d for d > 3 are not drawn: {higher} curve{} {} not",
            plural(higher),
            is_are(higher)
        ));
    }
    let (svg, drawn, what) = if html {
        let drawable: Vec<&Job> = jobs
            .iter()
            .filter(|j| matches!(j.curve.dim(), 3 | 4))
            .take(sphspline::picture::VIEWER_MAX_CURVES)
            .collect();
        if drawable.is_empty() {
            return Ok((None, nothing_drawn(path, "no curve on S^2 or S^3", &notes)));
        }
        // Beyond the cap, and beyond the first chunk of an NPY input.
        if on_s2 + on_s3 > drawable.len() {
            notes.push(format!(
                "the first {} of {} curves on S^2 and S^3 are drawn",
                drawable.len(),
                on_s2 + on_s3
            ));
        }
        let curves: Vec<sphspline::picture::ViewerCurve> = drawable
            .iter()
            .map(|j| {
                let (keys, key_params) = plotted_keys(j);
                sphspline::picture::ViewerCurve {
                    curve: &j.curve,
                    keys,
                    key_params,
                    samples: j.samples.len(),
                    label: None,
                }
            })
            .collect();
        let page = sphspline::picture::viewer_html(&curves, title)
            .map_err(|e| CliError::from_lib("plot", &e))?;
        (page, drawable.len(), "on S^2 and S^3, interactive")
    } else if on_s2 > 0 {
        if on_s3 > 0 {
            notes.push(format!(
                "only curves on S^2 are drawn: {on_s3} orientation path{} on S^3 {} not (drawn \
                 when no curve on S^2 is given: plot them apart)",
                plural(on_s3),
                is_are(on_s3)
            ));
        }
        let on: Vec<&Job> = jobs.iter().filter(|j| j.curve.dim() == 3).collect();
        if on_s2 > MAX_PLOTTED {
            notes.push(format!(
                "the first {MAX_PLOTTED} of {on_s2} curves on S^2 are drawn"
            ));
        }
        let mut panel = Panel::new(title);
        for j in on.iter().take(MAX_PLOTTED) {
            let mut c = PlotCurve::from_spline(&j.curve, DEFAULT_PLOT_SAMPLES)
                .map_err(|e| CliError::from_lib("plot", &e))?;
            if let Some(ip) = &j.interp {
                c.interpolated = ip.points.iter().map(|p| [p[0], p[1], p[2]]).collect();
            }
            if let Some(f) = &j.fit {
                c.interpolated = f.plotted_points();
            }
            panel.curves.push(c);
        }
        panel.auto_view();
        (
            Figure::single(panel).to_svg(),
            on.len().min(MAX_PLOTTED),
            "on S^2",
        )
    } else if on_s3 > 0 {
        let on: Vec<&Job> = jobs.iter().filter(|j| j.curve.dim() == 4).collect();
        if on_s3 > MAX_ORIENTATIONS {
            notes.push(format!(
                "the first {MAX_ORIENTATIONS} of {on_s3} orientation paths are drawn"
            ));
        }
        if on.len() > 1 {
            notes.push("the rates shown are curve 0's".to_string());
        }
        let mut plot = OrientationPlot {
            curves: Vec::new(),
            title: title.to_string(),
        };
        for j in on.iter().take(MAX_ORIENTATIONS) {
            let (keys, key_times) = plotted_keys(j);
            let c = OrientationCurve::new(
                &j.curve,
                DEFAULT_PLOT_SAMPLES,
                RateFrame::Body,
                derivs.acceleration,
                &keys,
                &key_times,
            )
            .map_err(|e| CliError::from_lib("plot", &e))?;
            plot.curves.push(c);
        }
        (
            plot.to_svg(),
            on.len().min(MAX_ORIENTATIONS),
            "on S^3, as orientation paths",
        )
    } else {
        return Ok((None, nothing_drawn(path, "no curve on S^2 or S^3", &notes)));
    };
    let mut file = AtomicFile::create(path)?;
    std::io::Write::write_all(file.writer(), svg.as_bytes())
        .map_err(|e| CliError::write(&path.display().to_string(), &e))?;
    // Written out now, so that a failure shows before the result is committed.
    file.flush()?;
    let mut line = format!(
        "wrote picture {} ({drawn} curve{} {what})",
        path.display(),
        plural(drawn)
    );
    if !notes.is_empty() {
        line.push_str(&format!("; {}", notes.join("; ")));
    }
    Ok((Some(file), line))
}

/// Orientation paths drawn at most in an SVG (three lines each).
const MAX_ORIENTATIONS: usize = 8;

/// The line for a `--plot` that draws nothing.
fn nothing_drawn(path: &std::path::Path, why: &str, notes: &[String]) -> String {
    let mut line = format!("no picture written to {}: {why}", path.display());
    if !notes.is_empty() {
        line.push_str(&format!(" ({})", notes.join("; ")));
    }
    line
}

/// The points a picture marks on a curve, with their parameters: the
/// interpolated points, or a fit's data points (thinned), or none.
fn plotted_keys(j: &Job) -> (Vec<Vec<f64>>, Vec<f64>) {
    if let Some(ip) = &j.interp {
        return (ip.points.clone(), ip.params.clone());
    }
    j.fit.as_ref().map(|f| f.plotted_data()).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings() -> Settings {
        Settings {
            samples: None,
            degree: None,
            latlon: false,
            parametrization: Parametrization::Chordal,
            interpolation: InterpolationParams::default(),
            average: Iteration::default(),
            closed: false,
            extrapolate: false,
            derivs: Derivs::default(),
            keep_going: false,
        }
    }

    /// The streamed JSON is the text `to_json` lays out, for curves short
    /// enough to be laid out whole, long ones laid out sample by sample,
    /// curves without samples, and interpolated curves (fields after the
    /// samples), whether the curves come whole or in chunks.
    #[test]
    fn json_stream_matches_the_document() {
        let runner = Runner::new(
            &sphspline::Backend::Cpu.into(),
            &sphspline::Iteration::default(),
            1,
        )
        .unwrap();
        let eval = r#"{"curves": [
            {"control_points": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "samples": 3000},
            {"control_points": [[1, 0, 0], [0, 1, 0]], "samples": 0},
            {"control_points": [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]], "samples": 7},
            {"control_points": [[1, 0, 0], [0, 1, 1], [0, 0, 1]], "samples": 1025}]}"#;
        let interp = r#"{"curves": [
            {"points": [[1, 0, 0], [0.6, 0.8, 0], [0, 0.8, 0.6]], "samples": 2000},
            {"points": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "samples": 4}]}"#;
        for (text, interpolating) in [(eval, false), (interp, true)] {
            let doc = Doc::parse("t.json", text.to_string()).unwrap();
            let jobs = if interpolating {
                parse_interpolate(&doc, &settings()).unwrap()
            } else {
                parse_eval(&doc, &settings()).unwrap()
            };
            let (backend, samples) = evaluate_all(&jobs, &runner).unwrap();
            let derivs = Derivs {
                velocity: true,
                acceleration: false,
            };
            let ds = derivatives_of(&jobs, &samples, derivs).unwrap();
            let whole = to_json(&jobs, backend, &samples, false, ds.as_deref(), derivs).to_text();
            assert!(whole.len() > 100_000, "long enough to stream");
            // Whole, and in chunks of 1 and 3 curves.
            for size in [jobs.len(), 1, 3] {
                let mut out: Vec<u8> = Vec::new();
                json_header(backend, &mut out).unwrap();
                let mut s = JsonStream::new(jobs.len(), false, derivs);
                let bar = indicatif::ProgressBar::hidden();
                for (ci, chunk) in jobs.chunks(size).enumerate() {
                    let base = ci * size;
                    evaluate_stream(chunk, base, &runner, &bar, &mut |c, t, p, _| {
                        let d = sample_derivatives(chunk, base, c, t).ok();
                        s.sample(chunk, base, c, t, p, d, &mut out).unwrap();
                        Ok(())
                    })
                    .unwrap();
                    s.end_chunk(chunk, base, &mut out).unwrap();
                }
                s.finish(&mut out).unwrap();
                let streamed = String::from_utf8(out).unwrap();
                if streamed != whole {
                    let at = streamed
                        .bytes()
                        .zip(whole.bytes())
                        .position(|(a, b)| a != b)
                        .unwrap_or(0);
                    panic!(
                        "streamed JSON (chunks of {size}) differs at byte {at}: {:?} vs {:?}",
                        &streamed[at.saturating_sub(80)..(at + 80).min(streamed.len())],
                        &whole[at.saturating_sub(80)..(at + 80).min(whole.len())]
                    );
                }
            }
        }
    }
}
