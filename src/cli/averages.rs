//! `average`: one spherical weighted average or a batch, from JSON or NPY.
//!
//! Sets on `S^2` and `S^3` go through one [`AverageBatch`] on the engine;
//! sets in other dimensions are computed on the CPU with
//! [`weighted_average`]. The residual `|sum_i w_i log_q(p_i)|` is computed
//! in `f64` at the returned point whichever engine found it.

use rayon::prelude::*;

use sphspline::{
    weighted_average, AverageBatch, AverageParams, BatchOutput, Error, Location, Status,
};

use super::backend::Runner;
use super::curves::npy_point_sets;
use super::error::{CliError, CliResult};
use super::json::{fmt_f64, xyz_to_latlon, Doc, Out, Value};
use super::npy;
use super::output::{self, AtomicFile, Format, Target};

/// One point set as read.
#[derive(Debug, Clone)]
pub struct Set {
    /// The points (any non-zero length).
    pub points: Vec<Vec<f64>>,
    /// The weights (equal if none were given).
    pub weights: Vec<f64>,
}

/// One computed average.
#[derive(Debug, Clone)]
pub struct Avg {
    /// The average, a unit vector.
    pub point: Vec<f64>,
    /// Iterations taken.
    pub iterations: usize,
    /// `|sum_i w_i log_q(p_i)|` at the average, radians.
    pub residual: f64,
}

fn parse_set(doc: &Doc, v: &Value, at: &str, latlon: bool) -> CliResult<Set> {
    let m = doc.object(v, at)?;
    doc.check_fields(m, at, &["points", "weights"], &[])?;
    let pts = m
        .get("points")
        .ok_or_else(|| doc.err(at, "missing field \"points\" (see --help for the format)"))?;
    let points = doc.points(pts, at, "point", latlon)?;
    let weights = match m.get("weights") {
        Some(w) => doc.numbers(w, &super::json::join(at, "\"weights\""))?,
        None => vec![1.0; points.len()],
    };
    Ok(Set { points, weights })
}

/// Reads `average` JSON input: one set, or `{"batch": [...]}`. Returns
/// whether it was a batch, and the sets.
pub fn parse_json(doc: &Doc, latlon: bool) -> CliResult<(bool, Vec<Set>)> {
    let top = doc.object(&doc.root, "")?;
    if let Some(b) = top.get("batch") {
        doc.check_fields(top, "", &["batch"], &[])?;
        let items = doc.objects(b, "\"batch\"", "average")?;
        let sets = items
            .iter()
            .enumerate()
            .map(|(i, v)| parse_set(doc, v, &format!("average {i}"), latlon))
            .collect::<CliResult<Vec<_>>>()?;
        return Ok((true, sets));
    }
    Ok((false, vec![parse_set(doc, &doc.root, "", latlon)?]))
}

/// Reads `--points P.npy [--weights W.npy]`.
pub fn from_npy(
    p: &std::path::Path,
    w: Option<&std::path::Path>,
    latlon: bool,
) -> CliResult<Vec<Set>> {
    let pname = p.display().to_string();
    let sets = npy_point_sets(&npy::read(p)?, &pname, latlon)?;
    let n = sets.first().map_or(0, |s| s.len());
    let weights = match w {
        Some(w) => Some(super::curves::npy_rows(
            &npy::read(w)?,
            &w.display().to_string(),
            sets.len(),
            Some(n),
            "weights",
        )?),
        None => None,
    };
    Ok(sets
        .into_iter()
        .enumerate()
        .map(|(i, points)| Set {
            weights: weights
                .as_ref()
                .map_or_else(|| vec![1.0; points.len()], |w| w[i].clone()),
            points,
        })
        .collect())
}

/// The library's first failure of a batch as the command line reports it:
/// `index(k)` maps batch index `k` to the input's index; `single` drops the
/// `average 0` location.
fn failure(e: &Error, index: impl Fn(usize) -> usize, name: &str, single: bool) -> CliError {
    let k = match e.locations().first() {
        Some(Location::Average { index }) => *index,
        _ => return CliError::from_lib(name, e),
    };
    let i = index(k);
    match e.root() {
        Error::NoConvergence { iterations, .. } => {
            let at = if single {
                String::new()
            } else {
                format!("average {i}: ")
            };
            CliError::runtime(format!(
                "{name}: {at}no convergence after {iterations} iterations (raise --max-iterations or --tolerance)"
            ))
        }
        root if single => CliError::from_lib(name, root),
        root => CliError::from_lib(name, &root.clone().at(Location::Average { index: i })),
    }
}

/// One average's outcome: the average, or why it has none (with
/// `--keep-going`; without it the first failure stops the run).
pub type Item = CliResult<Avg>;

/// Item `k` of a batch's output that did not converge or has no average,
/// as a located error (`average k`), as the engine's first failure reads:
/// [`Error::NoConvergence`], or for an ill-posed set the CPU's own reason
/// (with its distance to the hemisphere).
fn batch_item_error(
    batch: &AverageBatch,
    out: &BatchOutput,
    k: usize,
    params: &AverageParams,
) -> Error {
    let e = match out.status()[k] {
        Status::NotConverged => Error::NoConvergence {
            iterations: out.iterations()[k] as usize,
            residual: out.residuals().map_or(f64::NAN, |r| r[k]),
        },
        _ => {
            let d = &batch.sets[k];
            let range = d.point_offset as usize..(d.point_offset + d.point_count) as usize;
            let dim = d.dim as usize;
            let pts: Vec<&[f64]> = batch.points[range.clone()]
                .iter()
                .map(|p| &p[..dim])
                .collect();
            weighted_average(&pts, &batch.weights[range], params)
                .err()
                .map(|e| e.root().clone())
                .unwrap_or(Error::IllPosed { margin: 0.0 })
        }
    };
    e.at(Location::Average { index: k })
}

/// The error of each item of `out` (`None` where it converged), mapped to
/// the input's indices by `index` as [`failure`] does.
fn item_errors(
    batch: &AverageBatch,
    out: &BatchOutput,
    params: &AverageParams,
    index: impl Fn(usize) -> usize,
    name: &str,
    single: bool,
) -> Vec<Option<CliError>> {
    (0..out.len())
        .map(|k| {
            (out.status()[k] != Status::Converged).then(|| {
                failure(
                    &batch_item_error(batch, out, k, params),
                    &index,
                    name,
                    single,
                )
            })
        })
        .collect()
}

/// Computes every average. `single` drops the `average 0` location from
/// messages. Returns the backend name (`"cpu"` when no set went through the
/// batch) and each average in order. Without `keep_going` the first
/// failure is the error and every item is `Ok`; with it each set that has
/// no average (or does not converge) is its own `Err`, and only a failure
/// of the whole run (the GPU, say) is the error.
pub fn compute(
    sets: &[Set],
    runner: &Runner,
    params: &AverageParams,
    name: &str,
    single: bool,
    keep_going: bool,
) -> CliResult<(&'static str, Vec<Item>)> {
    let lib = |i: usize, e: Error| {
        let e = if single {
            e
        } else {
            e.at(Location::Average { index: i })
        };
        CliError::from_lib(name, &e)
    };
    let unwrap_single = |e: Error| match e {
        Error::At { location, source }
            if single && location == (Location::Average { index: 0 }) =>
        {
            *source
        }
        e => e,
    };
    let mut out: Vec<Option<Item>> = vec![None; sets.len()];
    let mut in_batch: Vec<usize> = Vec::new();
    let mut batch = AverageBatch::new();
    for i in 0..sets.len() {
        let s = &sets[i];
        if !matches!(s.points.first().map(|p| p.len()), Some(3 | 4)) {
            continue;
        }
        if let Err(e) = batch.push(&s.points, &s.weights) {
            // Index the batch by the input's index, so messages name it.
            let e = match e {
                Error::At { source, .. } => *source,
                e => e,
            };
            if !keep_going {
                return Err(lib(i, e));
            }
            out[i] = Some(Err(lib(i, e)));
            continue;
        }
        in_batch.push(i);
    }
    if !in_batch.is_empty() {
        let res = runner
            .evaluate_averages(&batch)
            .map_err(|e| CliError::from_lib(name, &unwrap_single(e)))?;
        if !keep_going {
            res.check()
                .map_err(|e| failure(&e, |k| in_batch[k], name, single))?;
        }
        let errors = item_errors(&batch, &res, params, |k| in_batch[k], name, single);
        let residuals = res.residuals().unwrap_or_default();
        for ((k, &i), e) in in_batch.iter().enumerate().zip(errors) {
            out[i] = Some(match e {
                Some(e) => Err(e),
                None => Ok(Avg {
                    point: res.point(k).to_vec(),
                    iterations: res.iterations()[k] as usize,
                    residual: residuals[k],
                }),
            });
        }
    }
    let rest: Vec<(usize, Result<Avg, Error>)> = (0..sets.len())
        .into_par_iter()
        .filter(|i| out[*i].is_none())
        .map(|i| {
            let s = &sets[i];
            let r = weighted_average(&s.points, &s.weights, params).map(|a| Avg {
                point: a.point,
                iterations: a.iterations,
                residual: a.residual,
            });
            (i, r)
        })
        .collect();
    for (i, r) in rest {
        let r = r.map_err(|e| lib(i, e));
        if !keep_going {
            r.clone()?;
        }
        out[i] = Some(r);
    }
    let backend = if in_batch.is_empty() {
        "cpu"
    } else {
        runner.name()
    };
    Ok((
        backend,
        out.into_iter()
            .map(|a| a.expect("every set computed"))
            .collect(),
    ))
}

/// `--points P.npy [--weights W.npy]` read straight into one flat batch
/// (the path for large inputs): `None` when the points are not on `S^2` or
/// `S^3`, which [`from_npy`] and [`compute`] handle.
pub struct FlatInput {
    /// The batch, built from the flat arrays.
    pub batch: AverageBatch,
}

/// Reads `--points P.npy [--weights W.npy]` into a batch when the points
/// have 3 or 4 coordinates (after `--latlon`); `Ok(None)` otherwise. With
/// `keep_going` a set the batch refuses (a zero point, negative weights)
/// gives `Ok(None)` too, so that [`from_npy`] and [`compute`] mark that set
/// alone.
pub fn flat_from_npy(
    p: &std::path::Path,
    w: Option<&std::path::Path>,
    latlon: bool,
    keep_going: bool,
) -> CliResult<Option<FlatInput>> {
    let pname = p.display().to_string();
    let a = npy::read(p)?;
    let [m, n, d] = a.shape[..] else {
        return Err(CliError::input(format!(
            "{pname}: expected an array of shape [m, n, d+1] (m sets of n points), got shape {:?}",
            a.shape
        )));
    };
    if latlon && d != 2 {
        return Err(CliError::input(format!(
            "{pname}: with --latlon the last axis holds [latitude, longitude], so it must have length 2, got {d}"
        )));
    }
    let (points, dim) = if latlon {
        let mut xyz: Vec<f64> = Vec::with_capacity(a.data.len() / 2 * 3);
        for (k, x) in a.data.chunks_exact(2).enumerate() {
            let p = super::json::checked_latlon(x[0], x[1]).map_err(|e| {
                CliError::input(format!(
                    "{pname}: average {}, point {}: {e}",
                    k / n.max(1),
                    k % n.max(1)
                ))
            })?;
            xyz.extend(p);
        }
        (xyz, 3)
    } else {
        (a.data, d)
    };
    if !(dim == 3 || dim == 4) || n == 0 {
        return Ok(None);
    }
    let weights = match w {
        Some(w) => {
            let wname = w.display().to_string();
            let wa = npy::read(w)?;
            if wa.shape != [m, n] {
                return Err(CliError::input(format!(
                    "{wname}: expected weights of shape [{m}, {n}], got shape {:?}",
                    wa.shape
                )));
            }
            Some(wa.data)
        }
        None => None,
    };
    match AverageBatch::from_arrays(&points, weights.as_deref(), m, n, dim) {
        Ok(batch) => Ok(Some(FlatInput { batch })),
        Err(e) if keep_going && matches!(e.locations().first(), Some(Location::Average { .. })) => {
            Ok(None)
        }
        Err(e) => Err(CliError::from_lib(&pname, &e)),
    }
}

/// Computes the averages of a flat batch; returns the backend name, the
/// output and the error of each average (`None` where it converged).
/// Without `keep_going` the first failure is the error.
pub fn compute_flat(
    input: &FlatInput,
    runner: &Runner,
    params: &AverageParams,
    name: &str,
    keep_going: bool,
) -> CliResult<(&'static str, BatchOutput, Vec<Option<CliError>>)> {
    let res = runner
        .evaluate_averages(&input.batch)
        .map_err(|e| CliError::from_lib(name, &e))?;
    if !keep_going {
        res.check().map_err(|e| failure(&e, |k| k, name, false))?;
    }
    let errors = item_errors(&input.batch, &res, params, |k| k, name, false);
    Ok((res.backend().name(), res, errors))
}

/// The averages of a flat output, for the JSON and CSV writers: `errors`
/// in place of the failed ones.
pub fn avgs_of(out: &BatchOutput, errors: Vec<Option<CliError>>) -> Vec<Item> {
    let residuals = out.residuals().unwrap_or_default();
    errors
        .into_iter()
        .enumerate()
        .map(|(k, e)| match e {
            Some(e) => Err(e),
            None => Ok(Avg {
                point: out.point(k).to_vec(),
                iterations: out.iterations()[k] as usize,
                residual: residuals.get(k).copied().unwrap_or(0.0),
            }),
        })
        .collect()
}

/// Reports each failed item on standard error, in order, and returns the
/// status code of every item (for the status file) and how many failed.
pub fn report(errors: &[Option<&CliError>]) -> (Vec<i32>, usize) {
    let mut failed = 0;
    let codes = errors
        .iter()
        .map(|e| {
            if let Some(e) = e {
                output::report_failure(e);
                failed += 1;
            }
            output::status_code(*e)
        })
        .collect();
    (codes, failed)
}

/// The status file of a `--keep-going` run, when it has one (see
/// [`output::status_output`]), ready to be committed with the result.
fn status_file(status: Option<&std::path::Path>, codes: &[i32]) -> CliResult<Option<AtomicFile>> {
    status.map(|p| output::status_file(p, codes)).transpose()
}

/// Commits `f` and the status file together.
fn commit(f: AtomicFile, status: Option<AtomicFile>) -> CliResult {
    output::commit_all(std::iter::once(f).chain(status).collect())
}

/// Writes a flat output as NPY (`[m, dim]`, or `[m, 2]` with `latlon`)
/// without a vector per average; the rows of failed items (`errors`) are
/// all zeros. `status`: the status file to write beside it.
pub fn write_flat_npy(
    out: &BatchOutput,
    errors: &[Option<CliError>],
    target: &Target,
    latlon: bool,
    status: Option<&std::path::Path>,
) -> CliResult {
    let path = target.path.as_ref().expect("NPY output has a path");
    let dim = if out.is_empty() { 3 } else { out.dim(0) };
    let failed = |k: usize| errors.get(k).is_some_and(|e| e.is_some());
    let (codes, _) = report(&errors.iter().map(|e| e.as_ref()).collect::<Vec<_>>());
    let mut f = AtomicFile::create(path)?;
    let werr = |e: std::io::Error| CliError::write(&path.display().to_string(), &e);
    let zeros = [0.0; 4];
    if latlon && dim == 3 {
        let data: Vec<f64> = (0..out.len())
            .flat_map(|k| {
                if failed(k) {
                    [0.0, 0.0]
                } else {
                    xyz_to_latlon(out.point(k))
                }
            })
            .collect();
        npy::write_all(f.writer(), &[out.len(), 2], &data).map_err(werr)?;
    } else {
        let mut npy_out = npy::writer(f.writer(), &[out.len(), dim]).map_err(werr)?;
        for k in 0..out.len() {
            let row = if failed(k) {
                &zeros[..dim]
            } else {
                out.point(k)
            };
            npy_out.extend(row.iter().copied()).map_err(werr)?;
        }
        npy_out.finish().map_err(werr)?;
    }
    let status = status_file(status, &codes)?;
    commit(f, status)
}

/// Writes the averages to `target`: `dims[i]` is the number of
/// coordinates of set `i` (for the rows of a failed item), `status` the
/// status file to write beside it. Failed items (with `--keep-going`) are
/// reported on standard error: in JSON an `"error"` object takes the place
/// of their result, in CSV they have no rows, in NPY their rows are zeros.
#[allow(clippy::too_many_arguments)]
pub fn write(
    avgs: &[Item],
    dims: &[usize],
    batch: bool,
    backend: &str,
    algorithm: &str,
    target: &Target,
    latlon: bool,
    status: Option<&std::path::Path>,
) -> CliResult {
    let point = |p: &[f64]| -> Vec<f64> {
        if latlon && p.len() == 3 {
            xyz_to_latlon(p).to_vec()
        } else {
            p.to_vec()
        }
    };
    let one = |a: &Item| match a {
        Ok(a) => vec![
            ("average", Out::nums(&point(&a.point))),
            ("iterations", Out::Int(a.iterations as u64)),
            ("residual", Out::Num(a.residual)),
            ("algorithm", Out::Str(algorithm.to_string())),
        ],
        Err(e) => vec![
            ("error", output::error_object(e)),
            ("algorithm", Out::Str(algorithm.to_string())),
        ],
    };
    let dims_check = || -> CliResult<usize> {
        let d = dims.first().copied().unwrap_or(3);
        match dims.iter().position(|&x| x != d) {
            Some(i) => Err(CliError::input(format!(
                "CSV and NPY output need every average in one dimension: average 0 has {d} \
                 coordinates, average {i} has {} (use JSON)",
                dims[i]
            ))),
            None => Ok(if latlon { 2 } else { d }),
        }
    };
    let errors: Vec<Option<&CliError>> = avgs.iter().map(|a| a.as_ref().err()).collect();
    match target.format {
        Format::Json => {
            let doc = if batch {
                Out::Obj(vec![
                    (
                        "averages",
                        Out::Arr(avgs.iter().map(|a| Out::Obj(one(a))).collect()),
                    ),
                    ("backend", Out::Str(backend.to_string())),
                ])
            } else {
                let mut f = one(&avgs[0]);
                f.push(("backend", Out::Str(backend.to_string())));
                Out::Obj(f)
            };
            report(&errors);
            target.write_text(&doc.to_text())
        }
        Format::Csv => {
            let d = dims_check()?;
            let names: Vec<String> = match (d, latlon) {
                (2, true) => vec!["lat".into(), "lon".into()],
                (3, _) => ["x", "y", "z"].map(String::from).to_vec(),
                (4, _) => ["x", "y", "z", "w"].map(String::from).to_vec(),
                _ => (0..d).map(|k| format!("x{k}")).collect(),
            };
            let mut o = format!("average,{},iterations,residual\n", names.join(","));
            for (i, a) in avgs.iter().enumerate() {
                let Ok(a) = a else { continue };
                o.push_str(&i.to_string());
                for x in point(&a.point) {
                    o.push(',');
                    o.push_str(&fmt_f64(x));
                }
                o.push_str(&format!(",{},{}\n", a.iterations, fmt_f64(a.residual)));
            }
            let (codes, _) = report(&errors);
            let Some(path) = &target.path else {
                return output::write_stdout(o.as_bytes());
            };
            let mut f = AtomicFile::create(path)?;
            std::io::Write::write_all(f.writer(), o.as_bytes())
                .map_err(|e| CliError::write(&path.display().to_string(), &e))?;
            let status = status_file(status, &codes)?;
            commit(f, status)
        }
        Format::Npy => {
            let d = dims_check()?;
            let path = target.path.as_ref().expect("NPY output has a path");
            let data: Vec<f64> = avgs
                .iter()
                .flat_map(|a| match a {
                    Ok(a) => point(&a.point),
                    Err(_) => vec![0.0; d],
                })
                .collect();
            let (codes, _) = report(&errors);
            let mut f = AtomicFile::create(path)?;
            npy::write_all(f.writer(), &[avgs.len(), d], &data)
                .map_err(|e| CliError::write(&path.display().to_string(), &e))?;
            let status = status_file(status, &codes)?;
            commit(f, status)
        }
    }
}
