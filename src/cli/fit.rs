//! `sphspline fit`: curves fitted to noisy data. Reads the data (JSON or
//! NPY) into the library's [`FitParams`], calls [`sphspline::fit`], and hands
//! the fitted curves to the writers of `eval` (samples, so that the output
//! can be resampled), with the data, their residuals and the fit's report.

use rayon::prelude::*;

use sphspline::{fit, ControlPoints, FitParams, Smoothing, DEFAULT_CONTROL_POINTS};

use super::args::parse_smoothing;
use super::curves::{
    check_samples, degree_of, flag_of, parse_parametrization, parse_samples, top_and_curves,
    CurveChunks, Failed, FitInfo, Job, Samples, Settings, DEFAULT_SAMPLES,
};
use super::error::{CliError, CliResult, Files};
use super::json::{join, latlon_to_xyz, Doc, Value};
use super::limits;
use super::npy::{self, Array};

/// The flags of `fit` beyond those of every curve command, resolved.
#[derive(Debug, Clone)]
pub struct FitSettings {
    /// `--control-points`.
    pub control_points: Option<usize>,
    /// `--smoothing`.
    pub smoothing: Option<Smoothing>,
    /// `--tolerance` and `--max-iterations`, as the fit's step tolerance and cap.
    pub params: FitParams,
}

/// One fit as read.
struct Spec {
    points: Vec<Vec<f64>>,
    given: Option<Vec<Vec<f64>>>,
    times: Option<Vec<f64>>,
    weights: Option<Vec<f64>>,
    params: FitParams,
    samples: Samples,
    extrapolate: bool,
}

/// Reads `fit` input (see the command's help for the format).
pub fn parse_json(doc: &Doc, s: &Settings, f: &FitSettings) -> CliResult<Fitted> {
    let (top, curves) = top_and_curves(doc)?;
    let mut specs = Vec::with_capacity(curves.len());
    for (i, c) in curves.iter().enumerate() {
        let at = format!("curve {i}");
        let m = doc.object(c, &at)?;
        doc.check_fields(
            m,
            &at,
            &[
                "points",
                "times",
                "weights",
                "control_points",
                "knots",
                "degree",
                "smoothing",
                "parametrization",
                "closed",
                "extrapolate",
                "samples",
                "sample_params",
            ],
            &[],
        )?;
        let pts = m
            .get("points")
            .ok_or_else(|| doc.err(&at, "missing field \"points\" (the data to fit)"))?;
        let points = doc.points(pts, &at, "point", s.latlon)?;
        let given = if s.latlon {
            Some(doc.points(pts, &at, "point", false)?)
        } else {
            None
        };
        if let Some(v) = m.get("closed") {
            match v {
                Value::Bool(false) => {}
                Value::Bool(true) => {
                    return Err(doc.err(
                        &at,
                        "\"closed\": true is not supported yet: closed fitted curves come with \
                         the closed curves of issue #11",
                    ))
                }
                _ => return Err(doc.err(&join(&at, "\"closed\""), "expected true or false")),
            }
        }
        if m.contains_key("times") && m.contains_key("parametrization") {
            return Err(doc.err(
                &at,
                "give either \"times\" or \"parametrization\", not both",
            ));
        }
        if m.contains_key("knots") && m.contains_key("control_points") {
            return Err(doc.err(
                &at,
                "give either \"control_points\" (a count) or \"knots\", not both",
            ));
        }
        let mut params = f.params.clone();
        if let Some(v) = m.get("parametrization") {
            params.parametrization = parse_parametrization(doc, v, &at)?;
        }
        if let Some(k) = degree_of(doc, m, &at)?.or(s.degree) {
            params.degree = k;
        }
        // Knots in the input win; else --control-points overrides the
        // input's count, as --samples does.
        params.control_points = match (m.get("knots"), f.control_points, m.get("control_points")) {
            (Some(v), _, _) => ControlPoints::Knots(doc.numbers(v, &join(&at, "\"knots\""))?),
            (None, Some(n), _) => ControlPoints::Count(n),
            (None, None, Some(v)) => {
                let here = join(&at, "\"control_points\"");
                match doc.count(v, &here)? {
                    0 => {
                        return Err(doc.err(
                            &here,
                            "0 control points: a curve needs at least one (and degree + 1 for \
                             its degree)",
                        ))
                    }
                    n => ControlPoints::Count(limits::control_points(
                        &format!("{}: {here}", doc.name),
                        n,
                    )?),
                }
            }
            (None, None, None) => ControlPoints::Count(DEFAULT_CONTROL_POINTS),
        };
        params.smoothing = match (f.smoothing, m.get("smoothing")) {
            (Some(sm), _) => sm,
            (None, None) => Smoothing::Gcv,
            (None, Some(v)) if doc.text(v).is_some() => {
                parse_smoothing(doc.text(v).unwrap_or_default())
                    .map_err(|e| doc.err(&join(&at, "\"smoothing\""), e))?
            }
            (None, Some(v)) => match doc.number(v, &join(&at, "\"smoothing\""))? {
                l if l >= 0.0 && l.is_finite() => Smoothing::Fixed(l),
                l => {
                    return Err(doc.err(
                        &join(&at, "\"smoothing\""),
                        format!("expected \"auto\" or a finite number >= 0, got {l}"),
                    ))
                }
            },
        };
        let times = m
            .get("times")
            .map(|v| doc.numbers(v, &join(&at, "\"times\"")))
            .transpose()?;
        let weights = m
            .get("weights")
            .map(|v| doc.numbers(v, &join(&at, "\"weights\"")))
            .transpose()?;
        specs.push(Spec {
            points,
            given,
            times,
            weights,
            params,
            samples: parse_samples(doc, m, top, &at, s.samples)?,
            extrapolate: flag_of(doc, m, &at, "extrapolate", s.extrapolate)?,
        });
    }
    build(Files::one(&doc.name), specs, s.keep_going)
}

/// The points of one curve.
type PointSet = Vec<Vec<f64>>;

/// The point sets of an NPY array: shape `[n, d+1]` (one curve) or
/// `[m, n, d+1]`; with `latlon` the last axis is `[lat, lon]`. Returns the
/// points and the rows as given.
fn npy_sets(a: &Array, name: &str, latlon: bool) -> CliResult<(Vec<PointSet>, Vec<PointSet>)> {
    let (m, n, d) = match a.shape[..] {
        [n, d] => (1, n, d),
        [m, n, d] => (m, n, d),
        _ => {
            return Err(CliError::input(format!(
                "{name}: expected data of shape [n, d+1] (one curve) or [m, n, d+1] (m curves), \
                 got shape {:?}",
                a.shape
            )))
        }
    };
    if latlon && d != 2 {
        return Err(CliError::input(format!(
            "{name}: with --latlon the last axis holds [latitude, longitude], so it must have \
             length 2, got {d}"
        )));
    }
    let mut sets = Vec::with_capacity(m);
    let mut given = Vec::with_capacity(m);
    for s in 0..m {
        let rows: Vec<Vec<f64>> = (0..n)
            .map(|p| a.data[(s * n + p) * d..(s * n + p + 1) * d].to_vec())
            .collect();
        sets.push(if latlon {
            rows.iter()
                .map(|x| latlon_to_xyz(x[0], x[1]).to_vec())
                .collect()
        } else {
            rows.clone()
        });
        given.push(rows);
    }
    Ok((sets, given))
}

/// Per-point values (times or weights) of an NPY array: shape `[n]` for one
/// curve, or `[m, n]`, matching the data.
fn npy_values(path: &std::path::Path, m: usize, n: usize, what: &str) -> CliResult<Vec<Vec<f64>>> {
    let a = npy::read(path)?;
    let name = path.display().to_string();
    let ok = match a.shape[..] {
        [k] => m == 1 && k == n,
        [mm, k] => mm == m && k == n,
        _ => false,
    };
    if !ok {
        return Err(CliError::input(format!(
            "{name}: expected {what} of shape {} to match the data, got shape {:?}",
            if m == 1 {
                format!("[{n}] or [1, {n}]")
            } else {
                format!("[{m}, {n}]")
            },
            a.shape
        )));
    }
    Ok(a.data
        .chunks_exact(n.max(1))
        .take(m)
        .map(|r| r.to_vec())
        .collect())
}

/// `fit --points Y.npy [--times T.npy] [--weights W.npy]`.
pub fn from_npy(
    points: &std::path::Path,
    times_path: Option<&std::path::Path>,
    weights_path: Option<&std::path::Path>,
    s: &Settings,
    f: &FitSettings,
) -> CliResult<Fitted> {
    let name = points.display().to_string();
    let (sets, given) = npy_sets(&npy::read(points)?, &name, s.latlon)?;
    let (m, n) = (sets.len(), sets.first().map_or(0, |p| p.len()));
    let times = times_path
        .map(|t| npy_values(t, m, n, "times"))
        .transpose()?;
    let weights = weights_path
        .map(|w| npy_values(w, m, n, "weights"))
        .transpose()?;
    let mut params = f.params.clone();
    params.control_points =
        ControlPoints::Count(f.control_points.unwrap_or(DEFAULT_CONTROL_POINTS));
    params.smoothing = f.smoothing.unwrap_or(Smoothing::Gcv);
    if let Some(k) = s.degree {
        params.degree = k;
    }
    let specs = sets
        .into_iter()
        .zip(given)
        .enumerate()
        .map(|(i, (points, g))| Spec {
            points,
            given: s.latlon.then_some(g),
            times: times.as_ref().map(|t| t[i].clone()),
            weights: weights.as_ref().map(|w| w[i].clone()),
            params: params.clone(),
            samples: Samples::Even(s.samples.unwrap_or(DEFAULT_SAMPLES)),
            extrapolate: s.extrapolate,
        })
        .collect();
    let tname = times_path.map(|p| p.display().to_string());
    let wname = weights_path.map(|p| p.display().to_string());
    let files = Files {
        main: &name,
        knots_or_times: tname.as_deref(),
        weights: wname.as_deref(),
    };
    build(files, specs, s.keep_going)
}

/// The fitted curves, in input order, and (with `--keep-going`) the
/// curves whose fit failed.
pub struct Fitted {
    /// The curves fitted.
    pub jobs: Vec<Job>,
    /// The curves that failed.
    pub failed: Vec<Failed>,
}

impl Fitted {
    /// The input index of each fitted curve, in the order of `jobs`.
    pub fn indices(&self) -> Vec<usize> {
        let mut failed = self.failed.iter().map(|f| f.index).peekable();
        (0..self.jobs.len() + self.failed.len())
            .filter(|&i| {
                let bad = failed.peek() == Some(&i);
                if bad {
                    failed.next();
                }
                !bad
            })
            .collect()
    }

    /// The curves to sample and write.
    pub fn into_chunks(self) -> CurveChunks {
        CurveChunks::with_failed(self.jobs, self.failed)
    }
}

/// Fits every curve, in parallel; without `keep_going` the error reported
/// is that of the first bad curve in input order, with it every failure is
/// kept (the others fitted).
fn build(files: Files, specs: Vec<Spec>, keep_going: bool) -> CliResult<Fitted> {
    let results: Vec<(usize, CliResult<Job>)> = specs
        .into_par_iter()
        .enumerate()
        .map(|(i, spec)| (spec.samples.len(), build_one(files, i, spec)))
        .collect();
    let mut fitted = Fitted {
        jobs: Vec::with_capacity(results.len()),
        failed: Vec::new(),
    };
    for (index, (samples, r)) in results.into_iter().enumerate() {
        match r {
            Ok(j) => fitted.jobs.push(j),
            Err(error) if keep_going => fitted.failed.push(Failed {
                index,
                error,
                samples,
            }),
            Err(e) => return Err(e),
        }
    }
    Ok(fitted)
}

/// Fits curve `i`.
fn build_one(files: Files, i: usize, spec: Spec) -> CliResult<Job> {
    let r = fit(
        &spec.points,
        spec.times.as_deref(),
        spec.weights.as_deref(),
        &spec.params,
    )
    .map_err(|e| files.error(&e.at(format!("curve {i}"))))?;
    let job = Job {
        curve: r.curve.with_extrapolation(spec.extrapolate),
        samples: spec.samples,
        interp: None,
        fit: Some(FitInfo {
            times: r.times,
            points: spec
                .points
                .iter()
                .map(|p| {
                    let l = p.iter().map(|x| x * x).sum::<f64>().sqrt();
                    p.iter().map(|x| x / l).collect()
                })
                .collect(),
            given: spec.given,
            weights: spec.weights.unwrap_or_else(|| vec![1.0; spec.points.len()]),
            residuals: r.residuals,
            auto: spec.params.smoothing == Smoothing::Gcv,
            report: r.report,
        }),
    };
    check_samples(files.main, i, job)
}
