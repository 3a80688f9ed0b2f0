//! NumPy `.npy` files in and out, through `npyz`.
//!
//! Read: any float (`f4`, `f8`) or integer dtype, either byte order, C or
//! Fortran order, converted to `f64` in C order. Written: `<f8` (f64,
//! little-endian), C order, readable by `numpy.load` without options.

use std::io::{self, BufReader, Read as _, Write};
use std::path::Path;

use npyz::{DType, NpyFile, Order, TypeChar, WriterBuilder};

use super::error::{CliError, CliResult};

/// An n-dimensional `f64` array in C order.
#[derive(Debug, Clone, PartialEq)]
pub struct Array {
    /// The shape.
    pub shape: Vec<usize>,
    /// The values, last index fastest.
    pub data: Vec<f64>,
}

/// Most values an NPY input may hold (2^31, 16 GiB of `f64`): larger
/// inputs are refused before anything is allocated.
pub const MAX_NPY_VALUES: u64 = 1 << 31;

/// Reads the array in `path`. Errors are input errors naming the file.
pub fn read(path: &Path) -> CliResult<Array> {
    let name = path.display().to_string();
    let file = std::fs::File::open(path)
        .map_err(|e| CliError::input(format!("{name}: cannot open: {e}")))?;
    let len = file
        .metadata()
        .map_err(|e| CliError::input(format!("{name}: cannot open: {e}")))?
        .len();
    read_from(&name, BufReader::new(file), len)
}

/// Reads an NPY array of `len` bytes from `r`, `name` naming it in
/// messages. The shape the header claims is checked (its product with
/// checked arithmetic, against [`MAX_NPY_VALUES`] and against `len`) before
/// anything is allocated.
pub fn read_from<R: io::Read>(name: &str, r: R, len: u64) -> CliResult<Array> {
    let mut rows = rows_from(name, r, len)?;
    let m = rows.count();
    let data = rows.next_rows(m)?;
    Ok(Array {
        shape: rows.shape,
        data,
    })
}

/// An NPY array read along its first axis, a few rows at a time, so that a
/// large input is never held whole: [`Rows::next_rows`] converts the next
/// rows to `f64` in C order. (A Fortran-order array, whose rows are not
/// contiguous in the file, is read whole and reordered first.)
pub struct Rows<'r> {
    /// The shape.
    pub shape: Vec<usize>,
    /// Values per row: the product of the shape after its first axis.
    row_len: usize,
    /// Rows handed out so far.
    done: usize,
    name: String,
    source: Source<'r>,
}

/// Appends the next `k` values of the file, converted to `f64`.
type Pull<'r> = Box<dyn FnMut(usize, &mut Vec<f64>) -> io::Result<()> + 'r>;

enum Source<'r> {
    Stream(Pull<'r>),
    Whole(Vec<f64>),
}

impl Rows<'_> {
    /// Rows in all (the first axis; 1 for a 0-dimensional array).
    pub fn count(&self) -> usize {
        self.shape.first().copied().unwrap_or(1)
    }

    /// Values per row.
    pub fn row_len(&self) -> usize {
        self.row_len
    }

    /// The next `k` rows (fewer at the end), `k * row_len` values in C order.
    pub fn next_rows(&mut self, k: usize) -> CliResult<Vec<f64>> {
        let k = k.min(self.count() - self.done);
        let values = k * self.row_len;
        let first = self.done * self.row_len;
        self.done += k;
        match &mut self.source {
            Source::Stream(pull) => {
                let mut out = Vec::with_capacity(values);
                pull(values, &mut out).map_err(|e| {
                    CliError::input(format!("{}: cannot read the data: {e}", self.name))
                })?;
                Ok(out)
            }
            Source::Whole(data) => Ok(data[first..first + values].to_vec()),
        }
    }
}

/// The values of `npy` as a pull of `f64`s, converted by `conv`.
fn pull<'r, T, R>(npy: NpyFile<R>, conv: fn(T) -> f64) -> io::Result<Pull<'r>>
where
    T: npyz::Deserialize + 'r,
    R: io::Read + 'r,
{
    let mut data = npy
        .data::<T>()
        .map_err(|e| io::Error::new(io::ErrorKind::InvalidData, e.to_string()))?;
    Ok(Box::new(move |k, out: &mut Vec<f64>| {
        for _ in 0..k {
            match data.next() {
                Some(v) => out.push(conv(v?)),
                None => {
                    return Err(io::Error::new(
                        io::ErrorKind::UnexpectedEof,
                        "the file ends before the data does",
                    ))
                }
            }
        }
        Ok(())
    }))
}

/// Opens an NPY array of `len` bytes from `r` for reading row by row, after
/// the checks of [`read_from`] (nothing is allocated for the data here).
pub fn rows_from<'r, R: io::Read + 'r>(name: &str, mut r: R, len: u64) -> CliResult<Rows<'r>> {
    let bad = |m: String| CliError::input(format!("{name}: {m}"));
    let head = check_header(&mut r, len).map_err(bad)?;
    let npy = NpyFile::new(io::Read::chain(io::Cursor::new(head), r))
        .map_err(|e| bad(format!("not a readable NPY file: {e}")))?;
    let order = npy.order();
    let DType::Plain(ts) = npy.dtype() else {
        return Err(bad(
            "structured NPY arrays are not supported: expected plain floats".into(),
        ));
    };
    let claimed = npy.shape().to_vec();
    // Axes of length 0 are counted as 1 here, so that `(2^40, 2^40, 0)`,
    // which holds nothing but would make 2^80 empty rows, is refused too.
    let values = claimed
        .iter()
        .try_fold(1u64, |acc, &s| acc.checked_mul(s.max(1)))
        .ok_or_else(|| {
            bad(format!(
                "the header claims shape {claimed:?}, whose number of values overflows 64 bits"
            ))
        })?;
    if values > MAX_NPY_VALUES {
        return Err(bad(format!(
            "the header claims shape {claimed:?}, {values} values: more than the limit of \
             {MAX_NPY_VALUES} values per input (split the array)"
        )));
    }
    let item = ts.size_field();
    let stored: u64 = claimed.iter().product();
    let bytes = stored.saturating_mul(item);
    if bytes > len {
        return Err(bad(format!(
            "the header claims shape {claimed:?} ({stored} values of {item} bytes, {bytes} bytes), \
             but the file holds only {len} bytes: truncated or corrupt"
        )));
    }
    let shape: Vec<usize> = claimed.iter().map(|&s| s as usize).collect();
    let read_err = |e: io::Error| bad(format!("cannot read the data: {e}"));
    let mut source: Pull<'r> = match (ts.type_char(), ts.size_field()) {
        (TypeChar::Float, 8) => pull::<f64, _>(npy, |x| x),
        (TypeChar::Float, 4) => pull::<f32, _>(npy, f64::from),
        (TypeChar::Int, 8) => pull::<i64, _>(npy, |x| x as f64),
        (TypeChar::Int, 4) => pull::<i32, _>(npy, f64::from),
        (TypeChar::Int, 2) => pull::<i16, _>(npy, f64::from),
        (TypeChar::Int, 1) => pull::<i8, _>(npy, f64::from),
        (TypeChar::Uint, 8) => pull::<u64, _>(npy, |x| x as f64),
        (TypeChar::Uint, 4) => pull::<u32, _>(npy, f64::from),
        (TypeChar::Uint, 2) => pull::<u16, _>(npy, f64::from),
        (TypeChar::Uint, 1) => pull::<u8, _>(npy, f64::from),
        _ => {
            return Err(bad(format!(
                "dtype {ts} is not supported: expected floats (f8 or f4) or integers"
            )))
        }
    }
    .map_err(read_err)?;
    let row_len = shape.iter().skip(1).product();
    let source = match order {
        Order::C => Source::Stream(source),
        Order::Fortran => {
            let mut data = Vec::with_capacity(stored as usize);
            source(stored as usize, &mut data).map_err(read_err)?;
            Source::Whole(fortran_to_c(&data, &shape))
        }
    };
    Ok(Rows {
        shape,
        row_len,
        done: 0,
        name: name.to_string(),
        source,
    })
}

/// Opens the array in `path` for reading row by row ([`rows_from`]).
pub fn open_rows(path: &Path) -> CliResult<Rows<'static>> {
    let name = path.display().to_string();
    let file = std::fs::File::open(path)
        .map_err(|e| CliError::input(format!("{name}: cannot open: {e}")))?;
    let len = file
        .metadata()
        .map_err(|e| CliError::input(format!("{name}: cannot open: {e}")))?
        .len();
    rows_from(&name, BufReader::new(file), len)
}

/// Longest NPY header accepted (real ones are under 200 bytes).
const MAX_HEADER: u64 = 1 << 16;

/// Deepest bracket nesting accepted in an NPY header: a plain array's
/// header is `{'descr': '<f8', 'fortran_order': False, 'shape': (2, 3), }`,
/// two deep. npyz's header parser takes time exponential in the nesting
/// (fuzzing found a 128-byte header that took half a minute).
const MAX_HEADER_NESTING: usize = 4;

/// Reads the magic, the version and the header of an NPY file from `r`
/// and checks the header's length and nesting before npyz parses it.
/// Returns the bytes read, to be read again by npyz. A file that is not
/// NPY at all is left to npyz to describe.
fn check_header<R: io::Read>(r: &mut R, len: u64) -> Result<Vec<u8>, String> {
    let mut head = Vec::new();
    (&mut *r)
        .take(10)
        .read_to_end(&mut head)
        .map_err(|e| format!("cannot read: {e}"))?;
    if head.len() < 10 || !head.starts_with(b"\x93NUMPY") {
        return Ok(head);
    }
    let (size, start) = match head[6] {
        1 => (u64::from(u16::from_le_bytes([head[8], head[9]])), 10),
        2 | 3 => {
            let mut more = [0u8; 2];
            r.read_exact(&mut more)
                .map_err(|_| "truncated NPY header".to_string())?;
            head.extend(more);
            (
                u64::from(u32::from_le_bytes([head[8], head[9], head[10], head[11]])),
                12,
            )
        }
        _ => return Ok(head),
    };
    if size > MAX_HEADER || start as u64 + size > len {
        return Err(format!(
            "the NPY header claims {size} bytes, more than the limit of {MAX_HEADER} bytes \
             or the file's size ({len} bytes)"
        ));
    }
    (&mut *r)
        .take(size)
        .read_to_end(&mut head)
        .map_err(|e| format!("cannot read: {e}"))?;
    let mut depth = 0usize;
    for &b in &head[start..] {
        match b {
            b'{' | b'[' | b'(' => {
                depth += 1;
                if depth > MAX_HEADER_NESTING {
                    return Err(format!(
                        "the NPY header nests brackets more than {MAX_HEADER_NESTING} deep: not a \
                         header numpy writes for a plain array"
                    ));
                }
            }
            b'}' | b']' | b')' => depth = depth.saturating_sub(1),
            _ => {}
        }
    }
    Ok(head)
}

/// Reorders Fortran-order data (first index fastest) into C order.
fn fortran_to_c(data: &[f64], shape: &[usize]) -> Vec<f64> {
    let n = data.len();
    let mut out = vec![0.0; n];
    let mut idx = vec![0usize; shape.len()];
    for slot in out.iter_mut() {
        // idx runs in C order; its Fortran offset is sum idx_k * prod_{j<k} shape_j.
        let mut off = 0;
        let mut stride = 1;
        for (k, &i) in idx.iter().enumerate() {
            off += i * stride;
            stride *= shape[k];
        }
        *slot = data[off];
        for k in (0..shape.len()).rev() {
            idx[k] += 1;
            if idx[k] < shape[k] {
                break;
            }
            idx[k] = 0;
        }
    }
    out
}

/// A streaming writer of an `f64` array of `shape`: push exactly
/// `prod(shape)` values in C order, then [`npyz::NpyWriter::finish`].
pub fn writer<W: Write>(w: W, shape: &[usize]) -> io::Result<npyz::NpyWriter<f64, W>> {
    let dtype = DType::Plain("<f8".parse().expect("<f8 is a valid type string"));
    let shape: Vec<u64> = shape.iter().map(|&s| s as u64).collect();
    npyz::WriteOptions::new()
        .dtype(dtype)
        .shape(&shape)
        .writer(w)
        .begin_nd()
}

/// Writes a whole `f64` array of `shape`.
pub fn write_all<W: Write>(w: W, shape: &[usize], data: &[f64]) -> io::Result<()> {
    let mut npy = writer(w, shape)?;
    npy.extend(data.iter().copied())?;
    npy.finish()
}

/// Writes the per-item status file of a `--keep-going` run: `codes` (see
/// [`super::output::STATUS_OK`] and its neighbours) as a one-dimensional
/// `<i4` array (int32, little-endian), shape `[codes.len()]`.
pub fn write_status<W: Write>(w: W, codes: &[i32]) -> io::Result<()> {
    let dtype = DType::Plain("<i4".parse().expect("<i4 is a valid type string"));
    let mut npy = npyz::WriteOptions::<i32>::new()
        .dtype(dtype)
        .shape(&[codes.len() as u64])
        .writer(w)
        .begin_nd()?;
    npy.extend(codes.iter().copied())?;
    npy.finish()
}

/// The name of `path` without a `.npy` or `.csv` extension (any case).
fn output_stem(path: &Path) -> String {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let lower = name.to_ascii_lowercase();
    for ext in [".npy", ".csv"] {
        if lower.ends_with(ext) && name.len() > ext.len() {
            return name[..name.len() - ext.len()].to_string();
        }
    }
    name
}

/// The status file of a `--keep-going` run written to `path` (NPY or CSV):
/// `S.npy` and `S.csv` give `S.status.npy`, beside them.
pub fn status_path(path: &Path) -> std::path::PathBuf {
    path.with_file_name(format!("{}.status.npy", output_stem(path)))
}

/// The companion file of an NPY sample output: `S.npy` gives
/// `S.params.npy` (t and curve index of each sample row).
pub fn companion_path(path: &Path) -> std::path::PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let stem = name
        .strip_suffix(".npy")
        .or_else(|| name.strip_suffix(".NPY"))
        .unwrap_or(&name);
    path.with_file_name(format!("{stem}.params.npy"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fortran_order_is_transposed() {
        // 2 x 3 array [[0, 1, 2], [3, 4, 5]] stored column-major.
        let f = [0.0, 3.0, 1.0, 4.0, 2.0, 5.0];
        assert_eq!(
            fortran_to_c(&f, &[2, 3]),
            vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
        );
    }

    #[test]
    fn write_then_read_round_trips() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.npy");
        let data: Vec<f64> = (0..12).map(|i| i as f64 * 0.1).collect();
        write_all(std::fs::File::create(&p).unwrap(), &[2, 3, 2], &data).unwrap();
        let a = read(&p).unwrap();
        assert_eq!(a.shape, vec![2, 3, 2]);
        assert_eq!(a.data, data);
    }

    #[test]
    fn status_files_are_int32_vectors_numpy_reads() {
        let mut bytes = Vec::new();
        write_status(&mut bytes, &[0, 2, 1, 0]).unwrap();
        // The header numpy reads as int32, little-endian, C order, (4,).
        assert!(bytes.starts_with(b"\x93NUMPY\x01\x00"));
        let head = String::from_utf8_lossy(&bytes[10..]).into_owned();
        assert!(
            head.starts_with("{'descr': '<i4', 'fortran_order': False, 'shape': (4, ), }"),
            "{head}"
        );
        // Header padded to a multiple of 64 bytes, then 4 bytes per item.
        assert_eq!((bytes.len() - 16) % 64, 0);
        let data = &bytes[bytes.len() - 16..];
        assert_eq!(data, [0, 0, 0, 0, 2, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0]);
        let a = read_from("s.npy", io::Cursor::new(&bytes), bytes.len() as u64).unwrap();
        assert_eq!(a.shape, vec![4]);
        assert_eq!(a.data, vec![0.0, 2.0, 1.0, 0.0]);
        let mut empty = Vec::new();
        write_status(&mut empty, &[]).unwrap();
        let a = read_from("e.npy", io::Cursor::new(&empty), empty.len() as u64).unwrap();
        assert_eq!(a.shape, vec![0]);
    }

    #[test]
    fn status_names() {
        for (out, status) in [
            ("out/S.npy", "out/S.status.npy"),
            ("out/S.csv", "out/S.status.npy"),
            ("S.NPY", "S.status.npy"),
            ("S.CSV", "S.status.npy"),
            ("a.b.csv", "a.b.status.npy"),
            ("S", "S.status.npy"),
            (".npy", ".npy.status.npy"),
        ] {
            assert_eq!(status_path(Path::new(out)), Path::new(status), "{out}");
        }
        // Never the output itself, nor its NPY companion.
        for out in ["S.npy", "S.csv", "S.status.npy"] {
            let p = Path::new(out);
            assert_ne!(status_path(p), p);
            assert_ne!(status_path(p), companion_path(p));
        }
    }

    #[test]
    fn companion_names() {
        assert_eq!(
            companion_path(Path::new("out/S.npy")),
            Path::new("out/S.params.npy")
        );
        assert_eq!(companion_path(Path::new("S")), Path::new("S.params.npy"));
    }
}
