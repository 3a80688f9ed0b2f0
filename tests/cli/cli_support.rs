//! Shared helpers of the command-line tests: the binary run with a clean
//! environment (and the check that it never panics or aborts), and an NPY
//! reader and writer of their own (little-endian `f8` and `i4`, C order,
//! version 1 to 3 headers), so that the command's files are checked by code
//! that does not share its implementation.
//!
//! Each test file includes this module with `mod cli_support;`.

#![allow(dead_code)]

use std::io::Write;
use std::path::Path;
use std::process::{Command, Stdio};

/// The binary under test.
pub const BIN: &str = env!("CARGO_BIN_EXE_sphspline");

/// Exit code, standard output and standard error of one run.
pub struct Run {
    pub code: i32,
    /// Standard output as text (invalid UTF-8 replaced).
    pub stdout: String,
    /// Standard output as written (NPY on standard output).
    pub raw: Vec<u8>,
    pub stderr: String,
}

impl Run {
    /// Standard output parsed as JSON, panicking with both streams if it
    /// is not JSON.
    pub fn json(&self) -> serde_json::Value {
        serde_json::from_str(&self.stdout).unwrap_or_else(|e| {
            panic!(
                "stdout is not JSON ({e}):\n{}\nstderr: {}",
                self.stdout, self.stderr
            )
        })
    }

    /// The run, after checking that it exited 0.
    pub fn ok(self) -> Self {
        assert_eq!(
            self.code, 0,
            "exit code {}; stderr:\n{}",
            self.code, self.stderr
        );
        self
    }
}

/// A run of the binary being set up: without `SPHSPLINE_ADAPTER` and
/// `SPHSPLINE_CHUNK_CURVES` from the test's own environment.
pub struct Cli {
    cmd: Command,
}

impl Cli {
    /// On the CPU backend (`SPHSPLINE_BACKEND=cpu`): `f64` results whatever
    /// the machine.
    pub fn cpu() -> Cli {
        Cli { cmd: command(true) }
    }

    /// With the backend the flags (or the binary's default) choose.
    pub fn default_backend() -> Cli {
        Cli {
            cmd: command(false),
        }
    }

    /// In `dir` (relative paths in the arguments are read and written there).
    pub fn dir(mut self, dir: &Path) -> Cli {
        self.cmd.current_dir(dir);
        self
    }

    /// With one more environment variable.
    pub fn env(mut self, key: &str, value: &str) -> Cli {
        self.cmd.env(key, value);
        self
    }

    /// With chunks of `curves` curves when given (`SPHSPLINE_CHUNK_CURVES`,
    /// the test knob of the chunked readers), else the default.
    pub fn chunk_curves(self, curves: Option<usize>) -> Cli {
        match curves {
            Some(k) => self.env("SPHSPLINE_CHUNK_CURVES", &k.to_string()),
            None => self,
        }
    }

    /// Runs with `args` and `stdin`, as [`run_command`].
    pub fn run(self, args: &[&str], stdin: &str) -> Run {
        run_command(self.cmd, args, stdin)
    }

    /// Runs with `args` under `/usr/bin/time -v` (this run's environment
    /// and directory), standard input from the file `stdin` when given,
    /// standard output discarded; panics unless it exits 0. Returns the
    /// peak resident set size in kB, as `time` reports it.
    pub fn peak_rss_kb(self, args: &[&str], stdin: Option<&Path>) -> u64 {
        let mut c = Command::new("/usr/bin/time");
        c.arg("-v").arg(self.cmd.get_program()).args(args);
        for (key, value) in self.cmd.get_envs() {
            match value {
                Some(v) => c.env(key, v),
                None => c.env_remove(key),
            };
        }
        if let Some(dir) = self.cmd.get_current_dir() {
            c.current_dir(dir);
        }
        let input = match stdin {
            Some(p) => Stdio::from(std::fs::File::open(p).expect("the input file")),
            None => Stdio::null(),
        };
        let out = c
            .stdin(input)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .output()
            .expect("run /usr/bin/time");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{args:?}: {err}");
        err.lines()
            .find_map(|l| {
                l.trim()
                    .strip_prefix("Maximum resident set size (kbytes): ")
            })
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("time -v reports no peak: {err}"))
    }
}

/// Prints a peak RSS of `kb` kB for `what` and checks it against the
/// memory budget of a run over an input of `input` bytes: the input's
/// size plus 512 MiB.
pub fn check_peak_rss(what: &str, input: u64, kb: u64) {
    let budget = input / 1024 + 512 * 1024;
    println!(
        "{what}: peak RSS {} MiB for a {} MB input (budget {} MiB)",
        kb / 1024,
        input / 1_000_000,
        budget / 1024
    );
    assert!(kb < budget, "{what}: peak RSS {kb} kB, budget {budget} kB");
}

/// The value of the test knob `name` (`SPHSPLINE_...`: the full sizes of
/// the memory tests), else `default` (the size CI runs in seconds).
pub fn knob(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// Checks how peak memory grows with the input, from two runs on inputs
/// of `small.0` and `large.0` bytes peaking at `small.1` and `large.1` kB:
/// the README's bound, the input's size plus 512 MiB for inputs of any
/// size, holds only if each byte more of input costs at most a byte more
/// of memory, and the run on the larger input within its budget. A 10%
/// margin (and 8 MiB) absorbs the allocator's rounding.
pub fn check_growth(what: &str, small: (u64, u64), large: (u64, u64)) {
    check_peak_rss(what, large.0, large.1);
    let extra_input = large.0.saturating_sub(small.0);
    let extra_kb = large.1.saturating_sub(small.1);
    println!(
        "{what}: {} MB more input, {} MiB more peak",
        extra_input / 1_000_000,
        extra_kb / 1024
    );
    assert!(
        extra_kb * 1024 <= extra_input + extra_input / 10 + (8 << 20),
        "{what}: {extra_input} bytes more input cost {extra_kb} kB more memory: more than a byte \
         a byte, so the budget of input + 512 MiB fails for large enough inputs"
    );
}

/// The binary without `SPHSPLINE_BACKEND`, `SPHSPLINE_ADAPTER`,
/// `SPHSPLINE_CHUNK_CURVES` and `SPHSPLINE_CHUNK_SETS` from the test's own
/// environment; with
/// `SPHSPLINE_BACKEND=cpu` when `cpu`.
pub fn command(cpu: bool) -> Command {
    let mut c = Command::new(BIN);
    c.env_remove("SPHSPLINE_BACKEND")
        .env_remove("SPHSPLINE_ADAPTER")
        .env_remove("SPHSPLINE_CHUNK_CURVES")
        .env_remove("SPHSPLINE_CHUNK_SETS");
    if cpu {
        c.env("SPHSPLINE_BACKEND", "cpu");
    }
    c
}

/// Runs `c` with `args`, `stdin` fed from another thread (a run refused at
/// the flags exits before reading, and a broken pipe is then not the
/// test's failure). Panics if the process was killed by a signal or exited
/// 101 or 134 (a panic or an abort): never acceptable, whatever the input.
pub fn run_command(mut c: Command, args: &[&str], stdin: &str) -> Run {
    let mut child = c
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn sphspline");
    let mut input = child.stdin.take().expect("stdin");
    let text = stdin.to_string();
    let writer = std::thread::spawn(move || {
        let _ = input.write_all(text.as_bytes());
    });
    let out = child.wait_with_output().expect("wait for sphspline");
    writer.join().expect("stdin writer");
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let code = out
        .status
        .code()
        .unwrap_or_else(|| panic!("{args:?}: killed by a signal; stderr:\n{stderr}"));
    assert!(
        code != 101 && code != 134,
        "{args:?}: exit {code} (a panic or an abort); stderr:\n{stderr}"
    );
    Run {
        code,
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        raw: out.stdout,
        stderr,
    }
}

/// A temporary directory, removed when dropped.
pub fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().expect("a temporary directory")
}

/// The path as `&str` (the tests' paths are UTF-8).
pub fn s(p: &Path) -> &str {
    p.to_str().expect("a UTF-8 path")
}

/// The magic, version and header of a version 1.0 NPY file of dtype
/// `descr` (`<f8`, `<f4`, ...) and C order whose header claims `shape`,
/// given as the header's text (`(2, 3)`, or any text a test wants the
/// reader to refuse); padded so that the data start 64-byte aligned.
pub fn npy_header(descr: &str, shape: &str) -> Vec<u8> {
    let mut h = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
    while (10 + h.len() + 1) % 64 != 0 {
        h.push(' ');
    }
    h.push('\n');
    let mut b = b"\x93NUMPY\x01\x00".to_vec();
    b.extend((h.len() as u16).to_le_bytes());
    b.extend(h.as_bytes());
    b
}

/// [`npy_header`] of a little-endian `f8` array of `shape` (any claimed
/// shape: the data need not follow).
pub fn npy_head(shape: &[u64]) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(u64::to_string).collect();
    let shape = match dims.len() {
        1 => format!("({},)", dims[0]),
        _ => format!("({})", dims.join(", ")),
    };
    npy_header("<f8", &shape)
}

/// Writes a little-endian `f8` C-order NPY (version 1.0) file of `shape`
/// holding `data`.
pub fn npy_write(path: &Path, shape: &[usize], data: &[f64]) {
    assert_eq!(
        shape.iter().product::<usize>(),
        data.len(),
        "shape and data"
    );
    let shape: Vec<u64> = shape.iter().map(|&d| d as u64).collect();
    // Streamed: the memory tests write inputs of hundreds of MB.
    let file = std::fs::File::create(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut f = std::io::BufWriter::new(file);
    f.write_all(&npy_head(&shape)).unwrap();
    for x in data {
        f.write_all(&x.to_le_bytes()).unwrap();
    }
    f.flush().unwrap();
}

/// The header text and the data bytes of an NPY file (version 1 to 3),
/// checking the magic, C order and that the data start 16-byte aligned.
pub fn npy_parts(bytes: &[u8], what: &str) -> (String, Vec<u8>) {
    assert!(bytes.starts_with(b"\x93NUMPY"), "{what}: not NPY");
    let (len, start) = match bytes[6] {
        1 => (usize::from(u16::from_le_bytes([bytes[8], bytes[9]])), 10),
        2 | 3 => (
            u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
            12,
        ),
        v => panic!("{what}: NPY version {v}"),
    };
    assert_eq!(
        (start + len) % 16,
        0,
        "{what}: data must start 16-byte aligned"
    );
    let header = String::from_utf8(bytes[start..start + len].to_vec()).expect("an ASCII header");
    assert!(
        header.contains("'fortran_order': False"),
        "{what}: order: {header}"
    );
    (header, bytes[start + len..].to_vec())
}

/// The shape in an NPY header: `(6, 3)`, `(6, 3, )` and `(6,)` all read.
pub fn npy_shape(header: &str) -> Vec<usize> {
    let start = header.find("'shape': (").expect("a shape") + "'shape': (".len();
    let end = start + header[start..].find(')').expect("a closed shape");
    header[start..end]
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().expect("a dimension"))
        .collect()
}

/// Shape and values of NPY bytes holding `<f8` or `<i4` (the status
/// files), the values as `f64`.
pub fn npy_decode(bytes: &[u8], what: &str) -> (Vec<usize>, Vec<f64>) {
    let (header, body) = npy_parts(bytes, what);
    let shape = npy_shape(&header);
    let data: Vec<f64> = if header.contains("'descr': '<f8'") {
        body.chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
            .collect()
    } else if header.contains("'descr': '<i4'") {
        body.chunks_exact(4)
            .map(|c| f64::from(i32::from_le_bytes(c.try_into().unwrap())))
            .collect()
    } else {
        panic!("{what}: dtype: {header}")
    };
    assert_eq!(
        data.len(),
        shape.iter().product::<usize>(),
        "{what}: data length for {shape:?}"
    );
    (shape, data)
}

/// Shape and values of an NPY file (`<f8`, or `<i4` as `f64`).
pub fn npy_read(path: &Path) -> (Vec<usize>, Vec<f64>) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    npy_decode(&bytes, &path.display().to_string())
}

/// The codes of a `--keep-going` status file, checking that it is `<i4`
/// of shape `[m]`.
pub fn status_codes(path: &Path) -> Vec<i32> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let (header, body) = npy_parts(&bytes, &path.display().to_string());
    assert!(header.contains("'descr': '<i4'"), "{header}");
    let codes: Vec<i32> = body
        .chunks_exact(4)
        .map(|c| i32::from_le_bytes(c.try_into().unwrap()))
        .collect();
    assert_eq!(npy_shape(&header), [codes.len()], "{header}");
    codes
}

/// The names of the files in `dir`, sorted (to check that no temporary
/// file is left behind).
pub fn files(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}
