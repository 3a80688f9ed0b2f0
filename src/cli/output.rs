//! Where results go: files written atomically (a temporary file in the same
//! folder, renamed into place when complete, so an output appears whole or
//! not at all), standard output (a broken pipe is not an error), the output
//! format, and the progress bar.

use std::io::{self, BufWriter, IsTerminal, Write};
use std::path::{Path, PathBuf};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use tempfile::NamedTempFile;

use super::args::{FormatArg, OutputArgs};
use super::error::{CliError, CliResult};

/// The resolved output format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// JSON.
    Json,
    /// CSV.
    Csv,
    /// NPY (needs a file).
    Npy,
}

/// Where the result goes and in which format.
#[derive(Debug, Clone)]
pub struct Target {
    /// The file, or `None` for standard output.
    pub path: Option<PathBuf>,
    /// The format.
    pub format: Format,
}

impl Target {
    /// Resolves `--output` and `--format`: an explicit format wins, else the
    /// extension of the output file (`.json`, `.csv`, `.npy`), else JSON.
    pub fn resolve(args: &OutputArgs) -> CliResult<Target> {
        let from_ext = |p: &Path| -> CliResult<Format> {
            let ext = p
                .extension()
                .map(|e| e.to_string_lossy().to_ascii_lowercase());
            match ext.as_deref() {
                Some("json") => Ok(Format::Json),
                Some("csv") => Ok(Format::Csv),
                Some("npy") => Ok(Format::Npy),
                _ => Err(CliError::input(format!(
                    "cannot tell the output format from the name {}: use a .json, .csv or .npy \
                     extension, or give --format",
                    p.display()
                ))),
            }
        };
        let format = match (args.format, &args.output) {
            (Some(FormatArg::Json), _) => Format::Json,
            (Some(FormatArg::Csv), _) => Format::Csv,
            (Some(FormatArg::Npy), _) => Format::Npy,
            (None, Some(p)) => from_ext(p)?,
            (None, None) => Format::Json,
        };
        if format == Format::Npy && args.output.is_none() {
            return Err(CliError::input(
                "NPY output is binary and needs a file: give --output FILE.npy",
            ));
        }
        Ok(Target {
            path: args.output.clone(),
            format,
        })
    }

    /// Writes text output (JSON or CSV) to the file or standard output.
    pub fn write_text(&self, text: &str) -> CliResult {
        match &self.path {
            Some(p) => {
                let mut f = AtomicFile::create(p)?;
                f.writer()
                    .write_all(text.as_bytes())
                    .map_err(|e| CliError::write(&p.display().to_string(), &e))?;
                f.commit()
            }
            None => write_stdout(text.as_bytes()),
        }
    }
}

/// Writes `bytes` to standard output; a closed pipe ends the program quietly.
pub fn write_stdout(bytes: &[u8]) -> CliResult {
    let mut out = io::stdout().lock();
    out.write_all(bytes)
        .and_then(|_| out.flush())
        .map_err(|e| CliError::write("standard output", &e))
}

/// A file being written: a temporary file in the destination's folder,
/// renamed over the destination by [`AtomicFile::commit`] and deleted if
/// dropped before.
pub struct AtomicFile {
    path: PathBuf,
    file: BufWriter<NamedTempFile>,
}

impl AtomicFile {
    /// Starts writing `path`.
    pub fn create(path: &Path) -> CliResult<AtomicFile> {
        let dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .ok_or_else(|| CliError::input(format!("{}: not a file name", path.display())))?;
        let prefix = format!(".{name}.");
        let mut b = tempfile::Builder::new();
        b.prefix(&prefix).suffix(".tmp");
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            // As for a file created the usual way: 0666 less the umask.
            b.permissions(std::fs::Permissions::from_mode(0o666));
        }
        let tmp = b.tempfile_in(&dir).map_err(|e| {
            CliError::runtime(format!(
                "{}: cannot create the output file: {e}",
                path.display()
            ))
        })?;
        Ok(AtomicFile {
            path: path.to_path_buf(),
            file: BufWriter::with_capacity(1 << 20, tmp),
        })
    }

    /// The destination path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The buffered writer.
    pub fn writer(&mut self) -> &mut BufWriter<NamedTempFile> {
        &mut self.file
    }

    /// Writes out what is buffered, so that the data sits in the temporary
    /// file and only the rename is left: a full disk or a file-size limit
    /// shows here, before any output of the run is renamed into place.
    pub fn flush(&mut self) -> CliResult {
        self.file
            .flush()
            .map_err(|e| CliError::write(&self.path.display().to_string(), &e))
    }

    /// Flushes and renames the file into place.
    pub fn commit(self) -> CliResult {
        let name = self.path.display().to_string();
        let tmp = self
            .file
            .into_inner()
            .map_err(|e| CliError::write(&name, e.error()))?;
        // No fsync: the rename makes the file appear whole or not at all to
        // every reader; durability across a power cut is not promised.
        tmp.persist(&self.path)
            .map_err(|e| CliError::write(&name, &e.error))?;
        Ok(())
    }
}

/// Commits several files together: all of them, or (if one fails) as few
/// as possible — files already renamed are removed again.
pub fn commit_all(mut files: Vec<AtomicFile>) -> CliResult {
    // Everything written out first: a failed write then renames nothing.
    for f in &mut files {
        f.flush()?;
    }
    let mut done: Vec<PathBuf> = Vec::new();
    for f in files {
        let p = f.path().to_path_buf();
        if let Err(e) = f.commit() {
            for d in &done {
                let _ = std::fs::remove_file(d);
            }
            return Err(e);
        }
        done.push(p);
    }
    Ok(())
}

/// Writes `text` to `path` atomically.
pub fn write_file(path: &Path, text: &str) -> CliResult {
    let mut f = AtomicFile::create(path)?;
    f.writer()
        .write_all(text.as_bytes())
        .map_err(|e| CliError::write(&path.display().to_string(), &e))?;
    f.commit()
}

/// Runs below this many samples finish too fast for a progress bar.
pub const PROGRESS_MIN: usize = 200_000;

/// A progress bar over `total` samples on standard error when it is a
/// terminal and the run is long; hidden otherwise.
pub fn progress(total: usize, what: &str) -> ProgressBar {
    if total < PROGRESS_MIN || !io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::with_draw_target(Some(total as u64), ProgressDrawTarget::stderr());
    bar.set_style(
        ProgressStyle::with_template(
            "{msg} [{bar:40}] {human_pos}/{human_len} samples ({per_sec:0}, {eta} left)",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    bar.set_message(what.to_string());
    bar
}

/// Opens an input file or standard input (`-`, or no path when standard
/// input is not a terminal) and reads it as UTF-8 text. Returns the name
/// used in messages and the text.
pub fn read_input(path: Option<&Path>) -> CliResult<(String, String)> {
    let stdin = match path {
        None => {
            if io::stdin().is_terminal() {
                return Err(CliError::input(
                    "no input: give a file, or - for standard input (see --help for the format)",
                ));
            }
            true
        }
        Some(p) => p.as_os_str() == "-",
    };
    if stdin {
        let mut s = String::new();
        io::Read::read_to_string(&mut io::stdin().lock(), &mut s)
            .map_err(|e| CliError::input(format!("<stdin>: cannot read: {e}")))?;
        return Ok(("<stdin>".into(), s));
    }
    let p = path.expect("a path");
    let name = p.display().to_string();
    let bytes =
        std::fs::read(p).map_err(|e| CliError::input(format!("{name}: cannot read: {e}")))?;
    let text = String::from_utf8(bytes)
        .map_err(|e| CliError::input(format!("{name}: not UTF-8 text: {e}")))?;
    Ok((name, text))
}
