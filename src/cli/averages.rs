//! `average`: one spherical weighted average or a batch, from JSON or NPY.
//!
//! The library routes the sets ([`sphspline::Engine::evaluate_average_list`]:
//! those on `S^2` and `S^3` through one batch, the others on the CPU); this
//! module reads the sets flat, maps the library's errors onto the command's
//! messages and writes the results.

use std::borrow::Cow;

use sphspline::{Average, AverageBatch, AverageRequest, BatchOutput, Error, Location};

use super::backend::Runner;
use super::error::{CliError, CliResult, Files};
use super::json::{fmt_f64, xyz_to_latlon, Doc, Out, Value};
use super::npy;
use super::output::{self, AtomicFile, Format, Target};

/// One point set as read: its points flat (borrowed from the parsed input
/// where it is flat already), and its weights.
#[derive(Debug, Clone)]
pub struct Set<'a> {
    /// The points, `dim` coordinates each, one after another.
    pub points: Cow<'a, [f64]>,
    /// Coordinates per point (those of the first point).
    pub dim: usize,
    /// The weights (`None`: equal).
    pub weights: Option<Cow<'a, [f64]>>,
    /// The first point whose number of coordinates differs from the first
    /// point's (index, coordinates): the set has no average.
    pub ragged: Option<(usize, usize)>,
}

impl Set<'_> {
    /// The set as the library takes it, or why it is not a point set.
    pub fn request(&self) -> Result<AverageRequest<'_>, Error> {
        match self.ragged {
            Some((index, found)) => Err(Error::DimensionMismatch {
                index,
                expected: self.dim,
                found,
            }),
            None => Ok(AverageRequest {
                points: &self.points,
                dim: self.dim,
                weights: self.weights.as_deref(),
            }),
        }
    }
}

fn parse_set<'a>(doc: &Doc, v: &'a Value, at: &str, latlon: bool) -> CliResult<Set<'a>> {
    let m = doc.object(v, at)?;
    doc.check_fields(m, at, &["points", "weights"], &[])?;
    let pts = m
        .get("points")
        .ok_or_else(|| doc.err(at, "missing field \"points\" (see --help for the format)"))?;
    let rows = doc.point_rows(pts, at, "point", latlon)?;
    let weights = match m.get("weights") {
        Some(Value::Floats(w)) => Some(Cow::Borrowed(&w[..])),
        Some(w) => Some(Cow::Owned(
            doc.numbers(w, &super::json::join(at, "\"weights\""))?,
        )),
        None => None,
    };
    Ok(Set {
        points: rows.data,
        dim: rows.width,
        weights,
        ragged: rows.ragged,
    })
}

/// Reads `average` JSON input: one set, or `{"batch": [...]}`. Returns
/// whether it was a batch, and the sets.
pub fn parse_json(doc: &Doc, latlon: bool) -> CliResult<(bool, Vec<Set<'_>>)> {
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

/// The points (and weights) of `--points P.npy [--weights W.npy]` as read,
/// `[m, n, d]` and `[m, n]`, for [`from_npy`] to split into sets.
pub struct NpySets {
    points: Vec<f64>,
    weights: Option<Vec<f64>>,
    m: usize,
    n: usize,
    d: usize,
}

/// Reads `--points P.npy [--weights W.npy]` (see [`NpySets::new`]).
pub fn read_npy(
    p: &std::path::Path,
    w: Option<&std::path::Path>,
    latlon: bool,
) -> CliResult<NpySets> {
    let weights = match w {
        Some(w) => Some((npy::read(w)?, w.display().to_string())),
        None => None,
    };
    NpySets::new(npy::read(p)?, &p.display().to_string(), weights, latlon)
}

/// The `[lat, lon]` pairs of an NPY input (`n` points a set, read from the
/// file `name`) as unit vectors, or why one is not a place, located as the
/// JSON input locates it: `name: average k, point p: ...`.
fn latlon_rows_to_xyz(data: &[f64], n: usize, name: &str) -> CliResult<Vec<f64>> {
    let n = n.max(1);
    let mut xyz = Vec::with_capacity(data.len() / 2 * 3);
    for (k, x) in data.chunks_exact(2).enumerate() {
        let p = super::json::checked_latlon(x[0], x[1]).map_err(|e| {
            CliError::input(format!("{name}: average {}, point {}: {e}", k / n, k % n))
        })?;
        xyz.extend(p);
    }
    Ok(xyz)
}

impl NpySets {
    /// The point sets of `points` (`[m, n, d]`, read from the file `name`),
    /// with `latlon` `[lat, lon]` pairs converted to unit vectors, and their
    /// weights (`[m, n]`, from the file named beside them).
    pub fn new(
        points: npy::Array,
        name: &str,
        weights: Option<(npy::Array, String)>,
        latlon: bool,
    ) -> CliResult<NpySets> {
        let (m, n, d) = super::curves::point_shape(&points.shape, name, latlon)?;
        let data = if latlon {
            latlon_rows_to_xyz(&points.data, n, name)?
        } else {
            points.data
        };
        let weights = match weights {
            Some((wa, wname)) => {
                super::curves::check_rows(&wa.shape, &wname, m, Some(n), "weights")?;
                Some(wa.data)
            }
            None => None,
        };
        Ok(NpySets {
            points: data,
            weights,
            m,
            n,
            d: if latlon { 3 } else { d },
        })
    }
}

/// The sets of an NPY input, borrowed from it.
pub fn from_npy(a: &NpySets) -> Vec<Set<'_>> {
    (0..a.m)
        .map(|i| Set {
            points: Cow::Borrowed(&a.points[i * a.n * a.d..(i + 1) * a.n * a.d]),
            dim: a.d,
            weights: a
                .weights
                .as_ref()
                .map(|w| Cow::Borrowed(&w[i * a.n..(i + 1) * a.n])),
            ragged: None,
        })
        .collect()
}

/// A library error about average `k` as the command line reports it:
/// `index(k)` maps the library's index `k` to the input's index; `single`
/// drops the `average 0` location.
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
pub type Item = CliResult<Average>;

/// Computes every average with the library's routing. `single` drops the
/// `average 0` location from messages. Returns the backend name (`"cpu"`
/// when no set went through the batch) and each average in order. Without
/// `keep_going` the first failure (in input order) is the error and every
/// item is `Ok`: the sets after the first refused one (not a point set, or
/// one the batch refuses) are not evaluated
/// ([`Runner::evaluate_average_list_until_error`]); with it each set that
/// has no average (or does not converge) is its own `Err`, and only a
/// failure of the whole run (the GPU, say) is the error.
pub fn compute(
    sets: &[Set],
    runner: &Runner,
    files: Files,
    single: bool,
    keep_going: bool,
) -> CliResult<(&'static str, Vec<Item>)> {
    let name = files.main;
    // Sets that are not point sets (points of different lengths) are
    // their own errors; the others go to the library.
    let mut good: Vec<usize> = Vec::with_capacity(sets.len());
    let mut requests = Vec::with_capacity(sets.len());
    let mut out: Vec<Option<Item>> = vec![None; sets.len()];
    for (i, s) in sets.iter().enumerate() {
        match s.request() {
            Ok(r) => {
                good.push(i);
                requests.push(r);
            }
            Err(e) => {
                out[i] = Some(Err(failure(
                    &e.at(Location::Average { index: i }),
                    |k| k,
                    name,
                    single,
                )));
                if !keep_going {
                    break;
                }
            }
        }
    }
    let list = if keep_going {
        runner.evaluate_average_list(&requests)
    } else {
        runner.evaluate_average_list_until_error(&requests)
    }
    .map_err(|e| CliError::from_lib(name, &e))?;
    for (r, &i) in list.averages.into_iter().zip(&good) {
        out[i] = Some(r.map_err(|e| failure(&e, |k| good[k], files.of(&e), single)));
    }
    if !keep_going {
        // The sets not evaluated (`None`) all come after the first failure.
        if let Some(Err(e)) = out.iter().flatten().find(|a| a.is_err()) {
            return Err(e.clone());
        }
    }
    let items: Vec<Item> = out
        .into_iter()
        .map(|a| a.expect("every set computed"))
        .collect();
    let backend = if list.batched.iter().any(|&b| b) {
        runner.name()
    } else {
        "cpu"
    };
    Ok((backend, items))
}

/// `--points P.npy [--weights W.npy]` read straight into one flat batch
/// (the path for large inputs): `None` when the points are not on `S^2` or
/// `S^3`, which [`from_npy`] and [`compute`] handle.
pub struct FlatInput {
    /// The batch, built from the flat arrays.
    pub batch: AverageBatch,
}

/// Reads `--points P.npy [--weights W.npy]` into a batch when the points
/// have 3 or 4 coordinates (after `--latlon`); `Ok(None)` otherwise. A set
/// the batch refuses (a zero point, negative weights) gives `Ok(None)` too,
/// so that [`from_npy`] and [`compute`] mark that set alone (`--keep-going`)
/// or report the first failure in input order, which may be an earlier set
/// that has no average (without it).
pub fn flat_from_npy(
    p: &std::path::Path,
    w: Option<&std::path::Path>,
    latlon: bool,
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
        (latlon_rows_to_xyz(&a.data, n, &pname)?, 3)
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
        Err(e) if matches!(e.locations().first(), Some(Location::Average { .. })) => Ok(None),
        Err(e) => {
            let wname = w.map(|w| w.display().to_string());
            let files = Files {
                weights: wname.as_deref(),
                ..Files::one(&pname)
            };
            Err(files.error(&e))
        }
    }
}

/// Computes the averages of a flat batch; returns the backend name, the
/// output and the error of each average (`None` where it converged).
/// Without `keep_going` the first failure is the error.
pub fn compute_flat(
    input: &FlatInput,
    runner: &Runner,
    name: &str,
    keep_going: bool,
) -> CliResult<(&'static str, BatchOutput, Vec<Option<CliError>>)> {
    let res = runner
        .evaluate_averages(&input.batch)
        .map_err(|e| CliError::from_lib(name, &e))?;
    if !keep_going {
        res.check().map_err(|e| failure(&e, |k| k, name, false))?;
    }
    let errors = (0..res.len())
        .map(|k| {
            runner
                .average_error(&input.batch, &res, k)
                .map(|e| failure(&e, |k| k, name, false))
        })
        .collect();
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
            None => Ok(Average {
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
        Format::Json if batch => {
            report(&errors);
            // Streamed an average at a time: a tree of millions of
            // averages would hold several times the input.
            let mut out = target.open()?;
            let name = out.name();
            Out::write_array_doc(
                out.writer(),
                "averages",
                avgs.len(),
                &mut |i| Out::Obj(one(&avgs[i])),
                vec![("backend", Out::Str(backend.to_string()))],
            )
            .map_err(|e| CliError::write(&name, &e))?;
            out.finish()
        }
        Format::Json => {
            let mut f = one(&avgs[0]);
            f.push(("backend", Out::Str(backend.to_string())));
            report(&errors);
            target.write_text(&Out::Obj(f).to_text())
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The general NPY path (`NpySets::new`, for inputs the flat batch does
    /// not take) locates a bad `[lat, lon]` pair as the flat path and the
    /// JSON input do: `average k, point p`.
    #[test]
    fn npy_sets_locate_a_bad_latitude_by_average_and_point() {
        let points = npy::Array {
            shape: vec![2, 2, 2],
            data: vec![0.0, 0.0, 0.0, 10.0, 0.0, 20.0, -90.5, 0.0],
        };
        let e = NpySets::new(points, "P.npy", None, true).err().unwrap();
        assert_eq!(e.kind, crate::cli::error::Kind::Input);
        assert_eq!(
            e.message,
            "P.npy: average 1, point 1: latitude -90.5 lies outside [-90, 90] degrees"
        );
    }
}
