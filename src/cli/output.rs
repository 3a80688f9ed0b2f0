//! Where results go: files written atomically (a temporary file in the same
//! folder, renamed into place when complete, so an output appears whole or
//! not at all), standard output (a broken pipe is not an error), the output
//! format, and the progress bar.

use std::io::{self, BufWriter, IsTerminal, Write};
use std::path::{Path, PathBuf};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::sync::Mutex;

use super::error::{CliError, CliResult, Kind, STDOUT};
use super::json::Out;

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
    /// Opens the file or standard output for text written as a stream.
    pub fn open(&self) -> CliResult<TextOut> {
        Ok(match &self.path {
            Some(p) => TextOut::File(AtomicFile::create(p)?, p.display().to_string()),
            None => {
                check_stdout()?;
                TextOut::Stdout(BufWriter::with_capacity(1 << 16, io::stdout().lock()))
            }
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

/// An open text output: a file being written, or standard output.
pub enum TextOut {
    /// A file (see [`AtomicFile`]).
    File(AtomicFile, String),
    /// Standard output, buffered.
    Stdout(BufWriter<io::StdoutLock<'static>>),
}

impl TextOut {
    /// The name used in messages.
    pub fn name(&self) -> String {
        match self {
            TextOut::File(_, n) => n.clone(),
            TextOut::Stdout(_) => STDOUT.into(),
        }
    }

    /// The writer.
    pub fn writer(&mut self) -> &mut dyn Write {
        match self {
            TextOut::File(f, _) => f.writer(),
            TextOut::Stdout(w) => w,
        }
    }

    /// Flushes, and renames a file into place.
    pub fn finish(self) -> CliResult {
        match self {
            TextOut::File(f, _) => f.commit(),
            TextOut::Stdout(mut w) => w.flush().map_err(|e| CliError::write(STDOUT, &e)),
        }
    }
}

/// Writes `bytes` to standard output; a closed pipe ends the program
/// quietly, a closed standard output is an error (see [`check_stdout`]).
pub fn write_stdout(bytes: &[u8]) -> CliResult {
    check_stdout()?;
    let mut out = io::stdout().lock();
    out.write_all(bytes)
        .and_then(|_| out.flush())
        .map_err(|e| CliError::write(STDOUT, &e))
}

/// Refuses a closed standard output (`>&-`), a runtime error (exit 1).
///
/// The Rust runtime reopens a closed standard descriptor on `/dev/null`
/// before `main` (read-write, as no shell redirection opens it), so a
/// closed standard output would swallow the results and exit 0. That
/// descriptor is recognised by what the runtime leaves: `/dev/null`,
/// opened read-write (`/proc/self/fdinfo/1`, Linux). `>/dev/null` opens it
/// write-only and is accepted.
pub fn check_stdout() -> CliResult {
    if stdout_was_closed() {
        return Err(CliError::runtime(
            "standard output is closed: the results would be lost (give --output FILE, or \
             send standard output to >/dev/null to discard them)",
        ));
    }
    Ok(())
}

#[cfg(target_os = "linux")]
fn stdout_was_closed() -> bool {
    use std::os::unix::fs::MetadataExt;
    let rdev = |p: &str| std::fs::metadata(p).ok().map(|m| (m.is_file(), m.rdev()));
    let (Some((false, null)), Some((false, out))) = (rdev("/dev/null"), rdev("/proc/self/fd/1"))
    else {
        return false;
    };
    if null != out {
        return false;
    }
    // `flags:\t0100002`: octal, the access mode in the low two bits.
    let Ok(info) = std::fs::read_to_string("/proc/self/fdinfo/1") else {
        return false;
    };
    info.lines()
        .find_map(|l| l.strip_prefix("flags:"))
        .and_then(|f| u32::from_str_radix(f.trim(), 8).ok())
        .is_some_and(|f| f & 0o3 == 0o2)
}

#[cfg(not(target_os = "linux"))]
fn stdout_was_closed() -> bool {
    false
}

/// How an output path is written, decided before anything is computed.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Dest {
    /// A regular file, existing or new: written to a temporary file beside
    /// `target` (a symlink's target, when the path is one) and renamed over
    /// it when complete.
    Replace { target: PathBuf },
    /// A FIFO or a character device (`/dev/stdout`, `/dev/null`): written
    /// in place; it is never replaced.
    InPlace,
}

/// Links followed at most when resolving an output path.
const MAX_LINKS: usize = 40;

/// Where `path` leads, and a name for it that two spellings of one file
/// share (for the same-path check).
fn plan(path: &Path) -> CliResult<(Dest, PathBuf)> {
    let shown = path.display().to_string();
    let mut p = path.to_path_buf();
    for _ in 0..MAX_LINKS {
        match std::fs::metadata(&p) {
            Ok(m) => {
                let ft = m.file_type();
                let canon = std::fs::canonicalize(&p).unwrap_or_else(|_| p.clone());
                if ft.is_file() {
                    // Renaming over a file needs only the folder's write
                    // permission; a file its user may not write is not
                    // replaced either. Opening it to write (never
                    // truncated) asks the system, ACLs included.
                    if let Err(e) = std::fs::OpenOptions::new().write(true).open(&canon) {
                        if e.kind() == io::ErrorKind::PermissionDenied {
                            return Err(CliError::runtime(format!(
                                "{shown}: cannot replace the output file: it is not writable \
                                 ({e})"
                            )));
                        }
                    }
                    return Ok((
                        Dest::Replace {
                            target: canon.clone(),
                        },
                        canon,
                    ));
                }
                if ft.is_dir() {
                    return Err(CliError::input(format!(
                        "{shown}: is a directory, not a file: give a file name for the output"
                    )));
                }
                #[cfg(unix)]
                {
                    use std::os::unix::fs::FileTypeExt;
                    if ft.is_fifo() || ft.is_char_device() {
                        return Ok((Dest::InPlace, canon));
                    }
                }
                return Err(CliError::input(format!(
                    "{shown}: is neither a regular file, a FIFO nor a character device \
                     (a block device or a socket, say): refused as an output"
                )));
            }
            Err(e) if e.kind() == io::ErrorKind::NotFound => {
                // A dangling symlink: the file is created at its target.
                if let Ok(link) = std::fs::read_link(&p) {
                    p = match p.parent() {
                        Some(d) if link.is_relative() => d.join(link),
                        _ => link,
                    };
                    continue;
                }
                let name = p
                    .file_name()
                    .ok_or_else(|| CliError::input(format!("{shown}: not a file name")))?;
                let dir = match p.parent() {
                    Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
                    _ => PathBuf::from("."),
                };
                let dir = std::fs::canonicalize(&dir).map_err(|e| {
                    CliError::runtime(format!(
                        "{shown}: cannot create the output file: the folder {}: {e}",
                        dir.display()
                    ))
                })?;
                let target = dir.join(name);
                return Ok((
                    Dest::Replace {
                        target: target.clone(),
                    },
                    target,
                ));
            }
            Err(e) => {
                return Err(CliError::runtime(format!(
                    "{shown}: cannot create the output file: {e}"
                )))
            }
        }
    }
    Err(CliError::input(format!(
        "{shown}: more than {MAX_LINKS} symbolic links to follow"
    )))
}

/// What makes two paths one file: the device and inode of a file that
/// exists (so hard links and every spelling agree), else the canonical
/// path it would be created at.
#[derive(Debug, Clone, PartialEq, Eq)]
enum FileId {
    Inode(u64, u64),
    Path(PathBuf),
}

#[cfg(unix)]
fn inode(m: &std::fs::Metadata) -> Option<FileId> {
    use std::os::unix::fs::MetadataExt;
    Some(FileId::Inode(m.dev(), m.ino()))
}

#[cfg(not(unix))]
fn inode(_: &std::fs::Metadata) -> Option<FileId> {
    None
}

/// The identity of an input: a regular file that exists (by inode), one
/// that does not (by the canonical path it would have), standard input
/// (`None` or `-`) when it is redirected from a regular file. FIFOs and
/// devices are not compared with the outputs: reading one never clobbers
/// a file, and standard input and output may be one terminal.
fn input_id(path: Option<&Path>) -> Option<FileId> {
    let meta = match path.filter(|p| p.as_os_str() != "-") {
        Some(p) => match std::fs::metadata(p) {
            Ok(m) => m,
            Err(e) if e.kind() == io::ErrorKind::NotFound => {
                return plan(p).ok().map(|(_, c)| FileId::Path(c));
            }
            Err(_) => return None,
        },
        None => stdin_metadata()?,
    };
    meta.is_file().then(|| inode(&meta)).flatten()
}

/// Checks every output path of a run before anything is computed: each
/// must be a regular file (or a new one in an existing folder) the user
/// may write, a FIFO or a character device; no file may be named twice
/// among the outputs, and none may be one of the `inputs` (`None` or `-`:
/// standard input). Two spellings of one file, a symlink and its target,
/// and two hard links of one file all count as the same file.
pub fn check_files(outputs: &[&Path], inputs: &[Option<&Path>]) -> CliResult {
    let mut seen: Vec<(FileId, &Path)> = Vec::new();
    for &p in outputs {
        let (_, canon) = plan(p)?;
        let id = std::fs::metadata(p)
            .ok()
            .and_then(|m| inode(&m))
            .unwrap_or(FileId::Path(canon));
        if let Some((_, first)) = seen.iter().find(|(q, _)| *q == id) {
            return Err(CliError::input(format!(
                "{} and {} are the same file: give each output its own path",
                first.display(),
                p.display()
            )));
        }
        seen.push((id, p));
    }
    for &input in inputs {
        let Some(id) = input_id(input) else { continue };
        if let Some((_, out)) = seen.iter().find(|(q, _)| *q == id) {
            let shown = match input {
                Some(p) if p.as_os_str() != "-" => p.display().to_string(),
                _ => "standard input".into(),
            };
            return Err(CliError::input(format!(
                "{} (an output) and {shown} (an input) are the same file: the input would be \
                 replaced; give the output another path",
                out.display()
            )));
        }
    }
    Ok(())
}

/// Temporary files not yet renamed into place, removed by the signal
/// handler (tempfile removes them on drop, which a signal skips).
static PENDING: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

fn pending() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    PENDING.lock().unwrap_or_else(|e| e.into_inner())
}

/// The signals whose default action ends the process and that a user or
/// the system sends to stop a run: hang-up, interrupt, quit, terminate,
/// the two user signals, the alarm. `SIGPIPE` is not among them: the Rust
/// runtime ignores it, so a closed pipe is a write error (`EPIPE`), and
/// `SIGXFSZ` is ignored by [`ignore_file_size_signal`].
#[cfg(unix)]
pub const CLEANUP_SIGNALS: [i32; 7] = {
    use signal_hook::consts::*;
    [SIGHUP, SIGINT, SIGQUIT, SIGTERM, SIGUSR1, SIGUSR2, SIGALRM]
};

/// Makes a write past the file-size limit (`ulimit -f`) a write error
/// (`EFBIG`, reported, exit 1, temporary files removed) rather than the
/// `SIGXFSZ` that would end the process at once. Called first thing.
pub fn ignore_file_size_signal() {
    #[cfg(unix)]
    {
        let flag = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        // A handler that only sets a flag: the write then fails with EFBIG.
        let _ = signal_hook::flag::register(signal_hook::consts::SIGXFSZ, flag);
    }
}

/// Installs (once) the handler that removes [`PENDING`] files on any of
/// [`CLEANUP_SIGNALS`], puts back the old files of a commit in progress,
/// and exits with 128 + the signal's number, as a shell reports it.
fn install_signal_cleanup() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        #[cfg(unix)]
        {
            if let Ok(mut signals) = signal_hook::iterator::Signals::new(CLEANUP_SIGNALS) {
                std::thread::spawn(move || {
                    if let Some(sig) = signals.forever().next() {
                        // Held to the exit: a commit in progress stops here.
                        let mut commit = committing();
                        undo_all(&mut commit, None);
                        for p in pending().drain(..) {
                            let _ = std::fs::remove_file(p);
                        }
                        std::process::exit(128 + sig);
                    }
                });
            }
        }
    });
}

/// A file being written: a regular file goes to a temporary file in the
/// destination's folder, renamed over the destination by
/// [`AtomicFile::commit`] and deleted if dropped before (or on one of
/// [`CLEANUP_SIGNALS`]); a FIFO or a character device is written in place.
pub struct AtomicFile {
    path: PathBuf,
    file: BufWriter<std::fs::File>,
    /// The temporary file and the file it will replace; `None` in place.
    tmp: Option<(tempfile::TempPath, PathBuf)>,
}

impl AtomicFile {
    /// Starts writing `path` (see [`check_files`] for what it may be). A
    /// file that replaces another gets the old file's permission bits; a new
    /// one, `0666` less the umask.
    pub fn create(path: &Path) -> CliResult<AtomicFile> {
        let (dest, _) = plan(path)?;
        let cannot = |e: io::Error| {
            CliError::runtime(format!(
                "{}: cannot create the output file: {e}",
                path.display()
            ))
        };
        let target = match dest {
            Dest::InPlace => {
                let f = std::fs::OpenOptions::new()
                    .write(true)
                    .open(path)
                    .map_err(cannot)?;
                return Ok(AtomicFile {
                    path: path.to_path_buf(),
                    file: BufWriter::with_capacity(1 << 20, f),
                    tmp: None,
                });
            }
            Dest::Replace { target } => target,
        };
        install_signal_cleanup();
        let dir = target
            .parent()
            .map_or_else(|| PathBuf::from("."), Path::to_path_buf);
        let name = target
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let prefix = format!(".{name}.");
        let mut b = tempfile::Builder::new();
        b.prefix(&prefix).suffix(".tmp");
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            // As for a file created the usual way: 0666 less the umask; a
            // file replacing another starts private and gets the old mode
            // below, never readable by more users in between.
            let mode = if target.exists() { 0o600 } else { 0o666 };
            b.permissions(std::fs::Permissions::from_mode(mode));
        }
        // Registered before the file exists, so that a signal between the
        // two removes it too (removing a missing file is harmless).
        let tmp = {
            let mut list = pending();
            let t = b.tempfile_in(&dir).map_err(cannot)?;
            list.push(t.path().to_path_buf());
            t
        };
        let (file, tmp_path) = tmp.into_parts();
        #[cfg(unix)]
        if let Ok(old) = std::fs::metadata(&target) {
            use std::os::unix::fs::PermissionsExt;
            // Set explicitly: a mode given at creation is cut by the umask.
            let mode = old.permissions().mode() & 0o777;
            file.set_permissions(std::fs::Permissions::from_mode(mode))
                .map_err(cannot)?;
        }
        Ok(AtomicFile {
            path: path.to_path_buf(),
            file: BufWriter::with_capacity(1 << 20, file),
            tmp: Some((tmp_path, target)),
        })
    }

    /// The buffered writer.
    pub fn writer(&mut self) -> &mut BufWriter<std::fs::File> {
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
    pub fn commit(mut self) -> CliResult {
        let name = self.path.display().to_string();
        self.file.flush().map_err(|e| CliError::write(&name, &e))?;
        let Some((tmp, target)) = self.tmp.take() else {
            return Ok(());
        };
        let tmp_name = tmp.to_path_buf();
        // No fsync: the rename makes the file appear whole or not at all to
        // every reader; durability across a power cut is not promised.
        let r = tmp.persist(&target);
        forget_pending(&tmp_name);
        r.map_err(|e| CliError::write(&name, &e.error))?;
        Ok(())
    }
}

fn forget_pending(p: &Path) {
    pending().retain(|q| q != p);
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if let Some((tmp, _)) = self.tmp.take() {
            let p = tmp.to_path_buf();
            drop(tmp);
            forget_pending(&p);
        }
    }
}

/// One file of a [`commit_all`] in progress: its destination, the old
/// file kept under `backup` (a hard link, or a copy where the file system
/// has no hard links) until every rename is done, and whether the new file
/// has been renamed into place.
struct Undo {
    /// Which [`commit_all`] call it belongs to.
    commit: u64,
    target: PathBuf,
    backup: Option<PathBuf>,
    placed: bool,
}

/// The files of the [`commit_all`] in progress, undone by the signal
/// handler on any of [`CLEANUP_SIGNALS`] (so that an interrupted commit leaves the
/// old files, not a mixture). Held while a rename and its bookkeeping are
/// done, so the handler sees them consistent.
static COMMITTING: Mutex<Vec<Undo>> = Mutex::new(Vec::new());

fn committing() -> std::sync::MutexGuard<'static, Vec<Undo>> {
    COMMITTING.lock().unwrap_or_else(|e| e.into_inner())
}

/// Puts every old file of commit `commit` (of every commit: `None`) back
/// and removes the new files that had none.
fn undo_all(list: &mut Vec<Undo>, commit: Option<u64>) {
    let (mine, others): (Vec<Undo>, Vec<Undo>) = std::mem::take(list)
        .into_iter()
        .partition(|u| commit.is_none_or(|c| u.commit == c));
    *list = others;
    for u in mine.into_iter().rev() {
        match (&u.backup, u.placed) {
            (Some(b), _) => {
                // Not yet placed: `b` is a hard link to the target itself
                // (the rename does nothing) or a copy of it.
                let _ = std::fs::rename(b, &u.target);
                let _ = std::fs::remove_file(b);
            }
            (None, true) => {
                let _ = std::fs::remove_file(&u.target);
            }
            (None, false) => {}
        }
    }
}

/// Keeps the file at `target`, if there is one, under a new name beside it
/// (a hard link: nothing is copied; a copy where links fail). `None`
/// where there is no old file.
fn keep_old(target: &Path) -> CliResult<Option<PathBuf>> {
    match std::fs::symlink_metadata(target) {
        Ok(m) if m.is_file() => {}
        _ => return Ok(None),
    }
    let cannot = |e: io::Error| {
        CliError::runtime(format!(
            "{}: cannot keep the old file while the new one is put in place: {e}",
            target.display()
        ))
    };
    let dir = target
        .parent()
        .map_or_else(|| PathBuf::from("."), Path::to_path_buf);
    let name = target
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    // A fresh unique name, then the link made under it.
    let backup = tempfile::Builder::new()
        .prefix(&format!(".{name}."))
        .suffix(".old")
        .tempfile_in(&dir)
        .map_err(cannot)?
        .into_temp_path()
        .keep()
        .map_err(|e| cannot(e.error))?;
    let _ = std::fs::remove_file(&backup);
    if std::fs::hard_link(target, &backup).is_err() {
        if let Err(e) = std::fs::copy(target, &backup) {
            let _ = std::fs::remove_file(&backup);
            return Err(cannot(e));
        }
    }
    Ok(Some(backup))
}

/// Commits several files together: all of them appear, or (if one fails)
/// none does and every file that was there before is as it was. The old
/// files are kept under a second name until every rename has succeeded,
/// then dropped; a failed rename (or a signal) puts them back and
/// removes the new files that replaced nothing. FIFOs and devices, written
/// in place, cannot be taken back.
pub fn commit_all(mut files: Vec<AtomicFile>) -> CliResult {
    // Everything written out first: a failed write then renames nothing.
    for f in &mut files {
        f.flush()?;
    }
    install_signal_cleanup();
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let id = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let fail = |e: CliError| {
        undo_all(&mut committing(), Some(id));
        Err(e)
    };
    for f in &files {
        if let Some((_, target)) = &f.tmp {
            let backup = match keep_old(target) {
                Ok(b) => b,
                Err(e) => return fail(e),
            };
            committing().push(Undo {
                commit: id,
                target: target.clone(),
                backup,
                placed: false,
            });
        }
    }
    for mut f in files {
        let name = f.path.display().to_string();
        let Some((tmp, target)) = f.tmp.take() else {
            continue;
        };
        let tmp_name = tmp.to_path_buf();
        let mut list = committing();
        let r = tmp.persist(&target);
        forget_pending(&tmp_name);
        match r {
            Ok(()) => {
                if let Some(u) = list
                    .iter_mut()
                    .find(|u| u.commit == id && u.target == target && !u.placed)
                {
                    u.placed = true;
                }
            }
            Err(e) => {
                drop(e.path); // removes the temporary file
                undo_all(&mut list, Some(id));
                return Err(CliError::write(&name, &e.error));
            }
        }
    }
    let mut list = committing();
    let (mine, others): (Vec<Undo>, Vec<Undo>) = std::mem::take(&mut *list)
        .into_iter()
        .partition(|u| u.commit == id);
    *list = others;
    drop(list);
    for u in mine {
        if let Some(b) = u.backup {
            let _ = std::fs::remove_file(b);
        }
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

// ---- `--keep-going` (issue 11): the pieces every batch command shares. ----

/// Status code of an item that succeeded, in a `--keep-going` status file
/// (`STEM.status.npy`, int32, one code per item).
pub const STATUS_OK: i32 = 0;
/// Status code of an item that failed at run time (no convergence).
pub const STATUS_RUNTIME: i32 = 1;
/// Status code of an item whose input has no answer (no average defined,
/// an infeasible interpolation, a bad curve).
pub const STATUS_INPUT: i32 = 2;

/// The status code of an item: [`STATUS_OK`] without an error, else
/// [`STATUS_INPUT`] or [`STATUS_RUNTIME`] by the error's kind.
pub fn status_code(e: Option<&CliError>) -> i32 {
    match e.map(|e| e.kind) {
        None => STATUS_OK,
        Some(Kind::Input) => STATUS_INPUT,
        Some(Kind::Runtime | Kind::BrokenPipe) => STATUS_RUNTIME,
    }
}

/// The `"error"` value of a failed item in JSON output:
/// `{"kind": "input" | "runtime", "message": "..."}`, the message the
/// command prints for it on standard error.
pub fn error_object(e: &CliError) -> Out {
    let kind = match e.kind {
        Kind::Input => "input",
        Kind::Runtime | Kind::BrokenPipe => "runtime",
    };
    Out::Obj(vec![
        ("kind", Out::Str(kind.into())),
        ("message", Out::Str(e.message.clone())),
    ])
}

/// [`error_object`] of a library error, classified and prefixed with
/// `context` as [`CliError::from_lib`] does.
#[allow(dead_code)] // for eval and interpolate (helper curves)
pub fn lib_error_object(context: &str, e: &sphspline::Error) -> Out {
    error_object(&CliError::from_lib(context, e))
}

/// Reports a failed item of a `--keep-going` run on standard error, one
/// line, as the command would report it without the flag.
pub fn report_failure(e: &CliError) {
    eprintln!("error: {}", e.message);
}

/// The status file to write beside `target` in a `--keep-going` run: for
/// CSV and NPY files; `None` without the flag, for JSON (which marks
/// failures itself) and on standard output (stderr carries the failures).
pub fn status_output(target: &Target, keep_going: bool) -> Option<PathBuf> {
    match (&target.path, target.format) {
        (Some(p), Format::Csv | Format::Npy) if keep_going => Some(super::npy::status_path(p)),
        _ => None,
    }
}

/// The status file of a `--keep-going` run, written but not yet renamed
/// into place: give it to [`commit_all`] with the other outputs.
pub fn status_file(path: &Path, codes: &[i32]) -> CliResult<AtomicFile> {
    let mut f = AtomicFile::create(path)?;
    super::npy::write_status(f.writer(), codes)
        .map_err(|e| CliError::write(&path.display().to_string(), &e))?;
    Ok(f)
}

/// How a `--keep-going` run ends once everything that succeeded is
/// written: `Ok` when no item failed, else a runtime error (exit 1)
/// counting the failures, which were reported one by one before.
pub fn keep_going_outcome(failed: usize, total: usize, items: &str) -> CliResult {
    if failed == 0 {
        return Ok(());
    }
    let rest = if failed < total {
        "; the others were written"
    } else {
        ""
    };
    Err(CliError::runtime(format!(
        "{failed} of {total} {items} failed (listed above){rest}"
    )))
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
        // Standard input redirected from a file: read into a buffer of its
        // size, not one that doubles as it fills (a peak of up to twice the
        // input while the last doubling copies).
        if let Some(len) = stdin_file_len() {
            s.try_reserve_exact(len).map_err(|_| {
                CliError::input(format!("<stdin>: {len} bytes do not fit in memory"))
            })?;
        }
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

/// The size of standard input when it is a regular file.
fn stdin_file_len() -> Option<usize> {
    let m = stdin_metadata()?;
    m.is_file().then(|| usize::try_from(m.len()).ok()).flatten()
}

/// What standard input is (a regular file, a pipe, a terminal).
#[cfg(unix)]
fn stdin_metadata() -> Option<std::fs::Metadata> {
    use std::os::fd::AsFd;
    let f = std::fs::File::from(io::stdin().as_fd().try_clone_to_owned().ok()?);
    f.metadata().ok()
}

#[cfg(not(unix))]
fn stdin_metadata() -> Option<std::fs::Metadata> {
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn status_codes_follow_the_error_kind() {
        assert_eq!(status_code(None), 0);
        assert_eq!(status_code(Some(&CliError::runtime("r"))), 1);
        assert_eq!(status_code(Some(&CliError::input("i"))), 2);
        assert_eq!((STATUS_OK, STATUS_RUNTIME, STATUS_INPUT), (0, 1, 2));
    }

    #[test]
    fn error_objects_carry_kind_and_message() {
        let e = CliError::input("in.json: average 3: not in an open hemisphere");
        assert_eq!(
            error_object(&e).to_text().trim_end(),
            r#"{"kind": "input", "message": "in.json: average 3: not in an open hemisphere"}"#
        );
        let lib = sphspline::Error::NoConvergence {
            iterations: 7,
            residual: 1e-3,
        }
        .at(sphspline::Location::Average { index: 2 });
        let v: serde_json::Value =
            serde_json::from_str(&lib_error_object("P.npy", &lib).to_text()).expect("valid JSON");
        assert_eq!(v["kind"], "runtime");
        let m = v["message"].as_str().unwrap();
        assert!(m.starts_with("P.npy: average 2"), "{m}");
        assert_eq!(m, CliError::from_lib("P.npy", &lib).message);
        let bad = sphspline::Error::NonFinitePoint { index: 1 };
        let v: serde_json::Value =
            serde_json::from_str(&lib_error_object("", &bad).to_text()).unwrap();
        assert_eq!(v["kind"], "input");
    }

    #[test]
    fn status_files_only_beside_csv_and_npy_files_with_the_flag() {
        let t = |p: Option<&str>, format| Target {
            path: p.map(PathBuf::from),
            format,
        };
        let npy = t(Some("d/S.npy"), Format::Npy);
        assert_eq!(
            status_output(&npy, true),
            Some(PathBuf::from("d/S.status.npy"))
        );
        assert_eq!(status_output(&npy, false), None);
        assert_eq!(
            status_output(&t(Some("S.csv"), Format::Csv), true),
            Some(PathBuf::from("S.status.npy"))
        );
        assert_eq!(status_output(&t(Some("S.json"), Format::Json), true), None);
        assert_eq!(status_output(&t(None, Format::Csv), true), None);
        assert_eq!(status_output(&t(None, Format::Json), true), None);
    }

    #[test]
    fn status_file_is_committed_with_the_others() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("S.npy");
        let status = super::super::npy::status_path(&out);
        let mut a = AtomicFile::create(&out).unwrap();
        a.writer().write_all(b"x").unwrap();
        let s = status_file(&status, &[0, 1, 2]).unwrap();
        assert!(!status.exists(), "nothing appears before the commit");
        commit_all(vec![a, s]).unwrap();
        let arr = super::super::npy::read(&status).unwrap();
        assert_eq!(arr.shape, vec![3]);
        assert_eq!(arr.data, vec![0.0, 1.0, 2.0]);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2);
    }

    /// The names in `dir`, sorted.
    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    fn written(path: &Path, text: &str) -> AtomicFile {
        let mut f = AtomicFile::create(path).unwrap();
        f.writer().write_all(text.as_bytes()).unwrap();
        f
    }

    #[test]
    fn a_failed_rename_leaves_every_old_file_as_it_was() {
        // The second (or first) rename fails: its destination became a
        // directory after the outputs were checked and opened.
        for failing_first in [false, true] {
            let dir = tempfile::tempdir().unwrap();
            let d = dir.path();
            let (old, new, bad) = (d.join("old.json"), d.join("new.npy"), d.join("bad.csv"));
            std::fs::write(&old, "the old file").unwrap();
            let mut files = vec![
                written(&old, "replacement"),
                written(&new, "a new file"),
                written(&bad, "never placed"),
            ];
            if failing_first {
                files.rotate_right(1);
            }
            std::fs::create_dir(&bad).unwrap();
            std::fs::write(bad.join("inside"), "kept").unwrap();
            let e = commit_all(files).unwrap_err();
            assert_eq!(e.kind, Kind::Runtime);
            assert!(e.message.contains("bad.csv"), "{}", e.message);
            assert_eq!(std::fs::read_to_string(&old).unwrap(), "the old file");
            assert!(!new.exists(), "a file that replaced nothing is removed");
            assert_eq!(std::fs::read_to_string(bad.join("inside")).unwrap(), "kept");
            // No temporary file, no kept copy left behind.
            assert_eq!(names(d), ["bad.csv", "old.json"], "first {failing_first}");
        }
    }

    #[test]
    fn a_commit_replaces_old_files_and_keeps_no_copy() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        let (a, b) = (d.join("a.npy"), d.join("a.params.npy"));
        std::fs::write(&a, "old a").unwrap();
        #[cfg(unix)]
        {
            // Through a symlink the target is replaced, the link kept.
            std::os::unix::fs::symlink(&a, d.join("link.npy")).unwrap();
        }
        let files = vec![written(&a, "new a"), written(&b, "new b")];
        commit_all(files).unwrap();
        assert_eq!(std::fs::read_to_string(&a).unwrap(), "new a");
        assert_eq!(std::fs::read_to_string(&b).unwrap(), "new b");
        let mut want = vec!["a.npy", "a.params.npy"];
        if cfg!(unix) {
            want.push("link.npy");
            assert_eq!(
                std::fs::read_to_string(d.join("link.npy")).unwrap(),
                "new a"
            );
        }
        assert_eq!(names(d), want);
    }

    #[test]
    fn keep_going_outcome_counts_failures() {
        assert_eq!(keep_going_outcome(0, 5, "averages"), Ok(()));
        let e = keep_going_outcome(2, 5, "averages").unwrap_err();
        assert_eq!(e.kind, Kind::Runtime);
        assert_eq!(
            e.message,
            "2 of 5 averages failed (listed above); the others were written"
        );
        let e = keep_going_outcome(1, 1, "average").unwrap_err();
        assert_eq!(e.message, "1 of 1 average failed (listed above)");
    }
}
