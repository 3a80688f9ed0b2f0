//! `average`: one spherical weighted average or a batch, from JSON or NPY.
//!
//! The library routes the sets ([`sphspline::Engine::evaluate_average_list`]:
//! those on `S^2` and `S^3` through one batch, the others on the CPU); this
//! module reads the sets flat, maps the library's errors onto the command's
//! messages and writes the results.

use std::borrow::Cow;

use sphspline::{Average, AverageRequest, Error, Location};

use super::backend::Runner;
use super::error::{CliError, CliResult, Files};
use super::json::{fmt_f64, xyz_to_latlon, ArrayDoc, Doc, Out, Value};
use super::npy;
use super::output::{self, AtomicFile, Format, Target, TextOut};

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

/// A JSON input of `average` after its first passes ([`read_json`]): one
/// set (a document that is not a batch, parsed whole), or a batch whose
/// sets are read again a chunk at a time ([`JsonSets::stream`]), so that
/// neither the text nor a tree of the batch is ever held (issue 24 item 5).
pub struct JsonSets {
    input: super::json::Input,
    latlon: bool,
    /// The document of one set, parsed whole; `None` for a batch.
    pub single: Option<Doc>,
    /// Sets in the batch.
    pub count: usize,
    /// Coordinates of the first set, and the first set with others (its
    /// index and coordinates), for CSV's and NPY's one width.
    pub dims: (Option<usize>, Option<(usize, usize)>),
    /// Sets of more than [`sphspline::MAX_GPU_SET_POINTS`] points.
    pub large: usize,
}

/// Reads `average`'s JSON input (a path, or standard input) through: the
/// checks and messages of [`Doc::parse`] and [`parse_json`] (the first
/// error in the same order: the text, the JSON, a key twice, the document's
/// fields, then the first set that is not one), keeping nothing of a batch
/// but its count and dimensions.
pub fn read_json(path: Option<&std::path::Path>, latlon: bool) -> CliResult<JsonSets> {
    let input = super::json::Input::open(path)?;
    let doc = input.doc();
    let mut first_err: Option<CliError> = None;
    let (mut count, mut large) = (0usize, 0usize);
    let mut dims: (Option<usize>, Option<(usize, usize)>) = (None, None);
    let streamed = super::json::stream_field(input.pass()?, "batch", true, &mut |v| {
        let i = count;
        count += 1;
        if first_err.is_some() {
            return Ok(());
        }
        match parse_set(&doc, &v, &format!("average {i}"), latlon) {
            Ok(s) => {
                match dims {
                    (None, _) => dims.0 = Some(s.dim),
                    (Some(d), None) if d != s.dim => dims.1 = Some((i, s.dim)),
                    _ => {}
                }
                let n = s.points.len() / s.dim.max(1);
                large += usize::from(n > sphspline::MAX_GPU_SET_POINTS as usize);
            }
            Err(e) => first_err = Some(e),
        }
        Ok(())
    })
    .map_err(|e| input.parse_error(e))?;
    if let Some(v) = &streamed.not_object {
        doc.object(v, "")?;
    }
    let top = super::json::Map::from_fields(streamed.fields);
    let single = if top.contains_key("batch") {
        doc.check_fields(&top, "", &["batch"], &[])?;
        if !streamed.streamed {
            doc.objects(top.get("batch").expect("a batch"), "\"batch\"", "average")?;
        }
        if let Some(e) = first_err {
            return Err(e);
        }
        None
    } else {
        // One set: the document, as parse_json reads it.
        let one = doc.with_root(Value::Object(top));
        parse_json(&one, latlon)?;
        Some(one)
    };
    Ok(JsonSets {
        input,
        latlon,
        single,
        count,
        dims,
        large,
    })
}

impl JsonSets {
    /// The input's name in messages.
    pub fn input_name(&self) -> &str {
        &self.input.name
    }

    /// Reads the batch's sets again, handing them to `send` a chunk at a
    /// time (at most 16,384 sets and about 2^20 points; `SPHSPLINE_CHUNK_SETS`
    /// sets the sets per chunk): the index of its first set and its sets
    /// (one empty chunk for no sets). An `Err` from `send` stops the
    /// reading.
    pub fn stream(
        &self,
        send: &mut dyn FnMut(usize, Vec<Set<'static>>) -> Result<(), ()>,
    ) -> CliResult {
        let doc = self.input.doc();
        let size = chunk_sets(1, JSON_CHUNK_SETS);
        let (mut chunk, mut points, mut i, mut first) = (Vec::new(), 0usize, 0usize, 0usize);
        let mut stopped = false;
        let mut failed: Option<CliError> = None;
        let r = super::json::stream_field(self.input.pass()?, "batch", false, &mut |v| {
            let s = parse_set(&doc, &v, &format!("average {i}"), self.latlon).map_err(|e| {
                let m = e.message.clone();
                failed = Some(e);
                m
            })?;
            points += s.points.len() / s.dim.max(1);
            chunk.push(Set {
                points: Cow::Owned(s.points.into_owned()),
                dim: s.dim,
                weights: s.weights.map(|w| Cow::Owned(w.into_owned())),
                ragged: s.ragged,
            });
            i += 1;
            if chunk.len() >= size || points >= CHUNK_POINTS {
                points = 0;
                if send(first, std::mem::take(&mut chunk)).is_err() {
                    stopped = true;
                    return Err("stopped".into());
                }
                first = i;
            }
            Ok(())
        });
        if stopped {
            return Ok(());
        }
        if let Some(e) = failed {
            return Err(e);
        }
        r.map_err(|e| self.input.parse_error(e))?;
        if !chunk.is_empty() || first == 0 {
            let _ = send(first, chunk);
        }
        Ok(())
    }
}

/// The `[lat, lon]` pairs of an NPY input (`n` points a set, the first of
/// them in set `first`, read from the file `name`) as unit vectors, or why
/// one is not a place, located as the JSON input locates it:
/// `name: average k, point p: ...`.
fn latlon_rows_to_xyz(data: &[f64], n: usize, first: usize, name: &str) -> CliResult<Vec<f64>> {
    let n = n.max(1);
    let mut xyz = Vec::with_capacity(data.len() / 2 * 3);
    for (k, x) in data.chunks_exact(2).enumerate() {
        let p = super::json::checked_latlon(x[0], x[1]).map_err(|e| {
            CliError::input(format!(
                "{name}: average {}, point {}: {e}",
                first + k / n,
                k % n
            ))
        })?;
        xyz.extend(p);
    }
    Ok(xyz)
}

/// Sets per chunk of an NPY input: at most 65,536 sets (each average holds
/// about 200 bytes until written) and 2^20 points (sets of `n` points:
/// `2^20 / n` sets, at least one). Each chunk is read, averaged and written
/// before the next is read, so that memory stays bounded however many sets
/// the input holds (issue 24 item 5). `SPHSPLINE_CHUNK_SETS` sets the sets
/// per chunk, for tests of the chunk boundaries.
const CHUNK_SETS: usize = 1 << 16;

/// Points per chunk of an NPY input (see [`CHUNK_SETS`]).
const CHUNK_POINTS: usize = 1 << 20;

/// Sets per chunk of a JSON batch: fewer than for NPY, as a chunk is held
/// three times over (read on one thread, in the channel, averaged on the
/// other) and each set read from JSON is a few vectors.
const JSON_CHUNK_SETS: usize = 1 << 14;

/// Sets per chunk of sets of `n` points, at most `most`.
fn chunk_sets(n: usize, most: usize) -> usize {
    std::env::var("SPHSPLINE_CHUNK_SETS")
        .ok()
        .and_then(|v| v.parse().ok())
        .filter(|&k| k > 0)
        .unwrap_or((CHUNK_POINTS / n.max(1)).clamp(1, most))
}

/// `--points P.npy [--weights W.npy]` (`[m, n, d]` and `[m, n]`), read a
/// chunk of sets at a time ([`NpyChunks::next_chunk`]), each chunk through
/// the library's list ([`compute`]), so that the first failure in input
/// order is the one reported, or each failed set is marked alone
/// (`--keep-going`).
pub struct NpyChunks<'r> {
    points: npy::Rows<'r>,
    weights: Option<npy::Rows<'r>>,
    pname: String,
    wname: Option<String>,
    m: usize,
    n: usize,
    /// Coordinates a point, after `--latlon`.
    dim: usize,
    latlon: bool,
    size: usize,
    done: usize,
    started: bool,
}

/// The averages of one chunk of sets.
pub struct Chunk {
    /// Each average in order, or why the set has none (`--keep-going`).
    pub items: Vec<Item>,
    /// The backend that ran the chunk (`"cpu"` when no set went through a
    /// batch).
    pub backend: &'static str,
}

impl<'r> NpyChunks<'r> {
    /// Opens the points (and weights) and checks their headers, and with
    /// `latlon` every `[lat, lon]` pair (a pass over the file, a chunk at a
    /// time), so that bad input is exit 2 before any work, wherever it is.
    pub fn open(
        p: &std::path::Path,
        w: Option<&std::path::Path>,
        latlon: bool,
    ) -> CliResult<NpyChunks<'static>> {
        let weights = match w {
            Some(w) => Some((npy::open_rows(w)?, w.display().to_string())),
            None => None,
        };
        let pname = p.display().to_string();
        NpyChunks::from_rows(&pname, &mut || npy::open_rows(p), weights, latlon)
    }

    /// As [`NpyChunks::open`], the points from `open` (called once more for
    /// the pass over `[lat, lon]` pairs) named `pname`, and the weights with
    /// their file's name.
    pub fn from_rows(
        pname: &str,
        open: &mut dyn FnMut() -> CliResult<npy::Rows<'r>>,
        weights: Option<(npy::Rows<'r>, String)>,
        latlon: bool,
    ) -> CliResult<NpyChunks<'r>> {
        let points = open()?;
        let [m, n, d] = points.shape[..] else {
            return Err(CliError::input(format!(
                "{pname}: expected an array of shape [m, n, d+1] (m sets of n points), got shape {:?}",
                points.shape
            )));
        };
        if latlon && d != 2 {
            return Err(CliError::input(format!(
                "{pname}: with --latlon the last axis holds [latitude, longitude], so it must have length 2, got {d}"
            )));
        }
        let size = chunk_sets(n, CHUNK_SETS);
        if latlon {
            let mut scan = open()?;
            let mut first = 0;
            while first < m {
                let data = scan.next_rows(size)?;
                latlon_rows_to_xyz(&data, n, first, pname)?;
                first += size;
            }
        }
        super::curves::point_shape(&points.shape, pname, latlon)?;
        let dim = if latlon { 3 } else { d };
        let flat = (dim == 3 || dim == 4) && n > 0;
        let (weights, wname) = match weights {
            Some((wr, wname)) => {
                if !flat {
                    super::curves::check_rows(&wr.shape, &wname, m, Some(n), "weights")?;
                } else if wr.shape != [m, n] {
                    return Err(CliError::input(format!(
                        "{wname}: expected weights of shape [{m}, {n}], got shape {:?}",
                        wr.shape
                    )));
                }
                (Some(wr), Some(wname))
            }
            None => (None, None),
        };
        Ok(NpyChunks {
            points,
            weights,
            pname: pname.to_string(),
            wname,
            m,
            n,
            dim,
            latlon,
            size,
            done: 0,
            started: false,
        })
    }

    /// Sets in all.
    pub fn len(&self) -> usize {
        self.m
    }

    /// Whether there are no sets.
    pub fn is_empty(&self) -> bool {
        self.m == 0
    }

    /// Points a set.
    pub fn points_per_set(&self) -> usize {
        self.n
    }

    /// Coordinates of each output row: 2 with `--latlon`, else those of
    /// the points (3 for no sets, as for JSON).
    pub fn width(&self) -> usize {
        match (self.latlon, self.m) {
            (true, _) => 2,
            (false, 0) => 3,
            (false, _) => self.dim,
        }
    }

    /// The next chunk of sets as read: the index of its first set, its
    /// sets, their points (unit vectors with `--latlon`) and weights, or
    /// `None` after the last (an input of no sets is one empty chunk).
    #[allow(clippy::type_complexity)]
    pub fn next_data(&mut self) -> CliResult<Option<(usize, usize, Vec<f64>, Option<Vec<f64>>)>> {
        if self.started && self.done >= self.m {
            return Ok(None);
        }
        self.started = true;
        let first = self.done;
        let k = self.size.min(self.m - first);
        let raw = self.points.next_rows(k)?;
        let data = if self.latlon {
            latlon_rows_to_xyz(&raw, self.n, first, &self.pname)?
        } else {
            raw
        };
        let weights = match &mut self.weights {
            Some(r) => Some(r.next_rows(k)?),
            None => None,
        };
        self.done += k;
        Ok(Some((first, k, data, weights)))
    }

    /// The averages of the next chunk of sets, or `None` after the last
    /// (an input of no sets is one empty chunk). Without `keep_going` the
    /// first failure is the error.
    pub fn next_chunk(&mut self, runner: &Runner, keep_going: bool) -> CliResult<Option<Chunk>> {
        let Some((first, k, data, weights)) = self.next_data()? else {
            return Ok(None);
        };
        let files = Files {
            weights: self.wname.as_deref(),
            ..Files::one(&self.pname)
        };
        let (n, dim) = (self.n, self.dim);
        let sets: Vec<Set> = (0..k)
            .map(|i| Set {
                points: Cow::Borrowed(&data[i * n * dim..(i + 1) * n * dim]),
                dim,
                weights: weights
                    .as_ref()
                    .map(|w| Cow::Borrowed(&w[i * n..(i + 1) * n])),
                ragged: None,
            })
            .collect();
        let (backend, items) = compute(&sets, runner, files, false, keep_going, first)?;
        Ok(Some(Chunk { items, backend }))
    }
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
/// failure of the whole run (the GPU, say) is the error. `first` is the
/// index in the input of `sets[0]` (a chunk's first set), for messages.
pub fn compute(
    sets: &[Set],
    runner: &Runner,
    files: Files,
    single: bool,
    keep_going: bool,
    first: usize,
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
                    |k| first + k,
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
        out[i] = Some(r.map_err(|e| failure(&e, |k| first + good[k], files.of(&e), single)));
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

/// How a run's averages are written: whether the input was a batch, the
/// algorithm's name, `[lat, lon]` output, and the status file beside an
/// output (`--keep-going`, CSV and NPY).
pub struct Layout<'a> {
    /// A batch (`{"averages": [...]}`), or one average.
    pub batch: bool,
    /// The algorithm, as each JSON average names it.
    pub algorithm: &'a str,
    /// `[lat, lon]` output.
    pub latlon: bool,
    /// The status file to write beside the output.
    pub status: Option<&'a std::path::Path>,
}

/// An average's point as written: `[lat, lon]` with `latlon` (points on
/// `S^2`), else its coordinates.
fn shown(p: &[f64], latlon: bool) -> Vec<f64> {
    if latlon && p.len() == 3 {
        xyz_to_latlon(p).to_vec()
    } else {
        p.to_vec()
    }
}

/// One average's JSON fields: the result, or an `"error"` object.
fn json_fields(a: &Item, layout: &Layout) -> Vec<(&'static str, Out)> {
    let algorithm = Out::Str(layout.algorithm.to_string());
    match a {
        Ok(a) => vec![
            ("average", Out::nums(&shown(&a.point, layout.latlon))),
            ("iterations", Out::Int(a.iterations as u64)),
            ("residual", Out::Num(a.residual)),
            ("algorithm", algorithm),
        ],
        Err(e) => vec![("error", output::error_object(e)), ("algorithm", algorithm)],
    }
}

/// The CSV header for rows of `d` coordinates.
fn csv_header(d: usize, latlon: bool) -> String {
    let names: Vec<String> = match (d, latlon) {
        (2, true) => vec!["lat".into(), "lon".into()],
        (3, _) => ["x", "y", "z"].map(String::from).to_vec(),
        (4, _) => ["x", "y", "z", "w"].map(String::from).to_vec(),
        _ => (0..d).map(|k| format!("x{k}")).collect(),
    };
    format!("average,{},iterations,residual\n", names.join(","))
}

/// Writes the averages of a run to `target` as their chunks come from
/// `next` (each chunk's failures reported on standard error first, in
/// order), `total` averages of `width` coordinates a row in all (for NPY's
/// header; CSV's columns), never holding more than a chunk. `noted` is
/// called once, with the backend of the first chunk, before anything is
/// reported (for the notes on standard error). Failed items (with
/// `--keep-going`): in JSON an `"error"` object takes the place of their
/// result, in CSV they have no rows, in NPY their rows are zeros. Returns
/// how many failed.
pub fn write_chunks(
    next: &mut dyn FnMut() -> CliResult<Option<Chunk>>,
    total: usize,
    width: usize,
    target: &Target,
    layout: &Layout,
    noted: &mut dyn FnMut(&'static str),
) -> CliResult<usize> {
    let mut codes: Vec<i32> = Vec::new();
    let mut backend: Option<&'static str> = None;
    let mut failed = 0usize;
    // The next chunk, its failures reported and their status codes kept.
    let mut pull = |codes: &mut Vec<i32>| -> CliResult<Option<Vec<Item>>> {
        let Some(chunk) = next()? else {
            return Ok(None);
        };
        if backend.is_none() {
            noted(chunk.backend);
        }
        if backend != Some("gpu") {
            backend = Some(chunk.backend);
        }
        let errors: Vec<Option<&CliError>> = chunk.items.iter().map(|a| a.as_ref().err()).collect();
        let (c, f) = report(&errors);
        codes.extend(c);
        failed += f;
        Ok(Some(chunk.items))
    };
    let latlon = layout.latlon;
    match target.format {
        Format::Json => {
            let mut out = target.open()?;
            let name = out.name();
            let werr = |e: std::io::Error| CliError::write(&name, &e);
            let mut doc = ArrayDoc::new(out.writer(), "averages");
            while let Some(items) = pull(&mut codes)? {
                for a in &items {
                    doc.push(Out::Obj(json_fields(a, layout))).map_err(werr)?;
                }
            }
            let backend = backend.unwrap_or("cpu");
            doc.finish(vec![("backend", Out::Str(backend.to_string()))])
                .map_err(werr)?;
            out.finish()?;
        }
        Format::Csv => {
            let mut out = target.open()?;
            let name = out.name();
            let werr = |e: std::io::Error| CliError::write(&name, &e);
            let mut o = csv_header(width, latlon);
            let mut i = 0usize;
            while let Some(items) = pull(&mut codes)? {
                for a in &items {
                    if let Ok(a) = a {
                        o.push_str(&i.to_string());
                        for x in shown(&a.point, latlon) {
                            o.push(',');
                            o.push_str(&fmt_f64(x));
                        }
                        o.push_str(&format!(",{},{}\n", a.iterations, fmt_f64(a.residual)));
                    }
                    i += 1;
                }
                out.writer().write_all(o.as_bytes()).map_err(werr)?;
                o.clear();
            }
            out.writer().write_all(o.as_bytes()).map_err(werr)?;
            match out {
                TextOut::File(f, _) => {
                    let status = status_file(layout.status, &codes)?;
                    commit(f, status)?;
                }
                stdout => stdout.finish()?,
            }
        }
        Format::Npy => {
            let path = target.path.as_ref().expect("NPY output has a path");
            let werr = |e: std::io::Error| CliError::write(&path.display().to_string(), &e);
            let mut f = AtomicFile::create(path)?;
            let mut npy_out = npy::writer(f.writer(), &[total, width]).map_err(werr)?;
            let zeros = vec![0.0; width];
            while let Some(items) = pull(&mut codes)? {
                for a in &items {
                    match a {
                        Ok(a) => npy_out.extend(shown(&a.point, latlon)),
                        Err(_) => npy_out.extend(zeros.iter().copied()),
                    }
                    .map_err(werr)?;
                }
            }
            npy_out.finish().map_err(werr)?;
            let status = status_file(layout.status, &codes)?;
            commit(f, status)?;
        }
    }
    Ok(failed)
}

/// Writes the averages to `target` (see [`write_chunks`]), all of them at
/// hand: `dims[i]` is the number of coordinates of set `i` (CSV and NPY
/// need one for all), `backend` the one that ran them. One average (not a
/// batch) is written as one JSON object.
pub fn write(
    avgs: Vec<Item>,
    dims: &[usize],
    backend: &'static str,
    target: &Target,
    layout: &Layout,
) -> CliResult {
    let dims_check = || -> CliResult<usize> {
        let d = dims.first().copied().unwrap_or(3);
        match dims.iter().position(|&x| x != d) {
            Some(i) => Err(CliError::input(format!(
                "CSV and NPY output need every average in one dimension: average 0 has {d} \
                 coordinates, average {i} has {} (use JSON)",
                dims[i]
            ))),
            None => Ok(if layout.latlon { 2 } else { d }),
        }
    };
    if target.format == Format::Json && !layout.batch {
        let mut f = json_fields(&avgs[0], layout);
        f.push(("backend", Out::Str(backend.to_string())));
        let errors: Vec<Option<&CliError>> = avgs.iter().map(|a| a.as_ref().err()).collect();
        report(&errors);
        return target.write_text(&Out::Obj(f).to_text());
    }
    let width = match target.format {
        Format::Json => 0,
        _ => dims_check()?,
    };
    let total = avgs.len();
    let mut chunk = Some(Chunk {
        items: avgs,
        backend,
    });
    write_chunks(
        &mut || Ok(chunk.take()),
        total,
        width,
        target,
        layout,
        &mut |_| {},
    )?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A bad `[lat, lon]` pair of an NPY input is located as the JSON
    /// input locates it, `average k, point p`, counting from the chunk's
    /// first set.
    #[test]
    fn npy_latlon_locates_a_bad_latitude_by_average_and_point() {
        let data = [0.0, 0.0, 0.0, 10.0, 0.0, 20.0, -90.5, 0.0];
        let e = latlon_rows_to_xyz(&data, 2, 0, "P.npy").err().unwrap();
        assert_eq!(e.kind, crate::cli::error::Kind::Input);
        assert_eq!(
            e.message,
            "P.npy: average 1, point 1: latitude -90.5 lies outside [-90, 90] degrees"
        );
        let e = latlon_rows_to_xyz(&data, 2, 7, "P.npy").err().unwrap();
        assert!(
            e.message.starts_with("P.npy: average 8, point 1: "),
            "{}",
            e.message
        );
    }
}
