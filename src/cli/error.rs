//! The command line's error type and its exit codes.
//!
//! | exit code | meaning |
//! | --- | --- |
//! | 0 | success (also when the reader of standard output goes away early: a broken pipe) |
//! | 1 | runtime failure: GPU or I/O error (a closed standard output included), no convergence, validation above tolerance, no GPU for `validate` |
//! | 2 | invalid input or usage (including interpolation points no curve of the degree can pass through: "no interpolating curve ... exists"): nothing was written to the output |

use std::fmt;
use std::process::ExitCode;

use sphspline::Error;

/// Why a command stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// Bad input data or command-line usage (exit 2).
    Input,
    /// The computation or the output failed (exit 1).
    Runtime,
    /// Standard output was closed by the reader: stop quietly (exit 0).
    BrokenPipe,
}

/// An error with its exit code and a message that names the file, the
/// item (curve, point, average) and the reason.
#[derive(Debug, Clone, PartialEq)]
pub struct CliError {
    /// Which exit code it gives.
    pub kind: Kind,
    /// The message, without the leading `error: `.
    pub message: String,
}

/// Shorthand for results of the command line.
pub type CliResult<T = ()> = Result<T, CliError>;

impl CliError {
    /// An input or usage error (exit 2).
    pub fn input(message: impl Into<String>) -> Self {
        CliError {
            kind: Kind::Input,
            message: message.into(),
        }
    }

    /// A runtime failure (exit 1).
    pub fn runtime(message: impl Into<String>) -> Self {
        CliError {
            kind: Kind::Runtime,
            message: message.into(),
        }
    }

    /// A library error, classified: GPU, I/O and convergence failures are
    /// runtime failures, everything else is bad input. `context` (a file
    /// name, say) is put in front of the message when not empty.
    pub fn from_lib(context: &str, e: &Error) -> Self {
        let kind = match e.root() {
            Error::NoConvergence { .. }
            | Error::NoAdapter(_)
            | Error::Gpu(_)
            | Error::BatchTooLarge(_)
            | Error::Io { .. } => Kind::Runtime,
            _ => Kind::Input,
        };
        let mut message = prefix(context, &describe(e));
        if matches!(e.root(), Error::BatchTooLarge(_)) {
            // Only `--backend gpu` gets here: `auto` hands the batch to the CPU.
            message.push_str(" (or give --backend auto or cpu to compute it on the CPU)");
        }
        CliError { kind, message }
    }

    /// An I/O error while writing `what`: [`STDOUT`] or an output file's
    /// name. A broken pipe on standard output is not an error (`head`
    /// has read what it wanted); on a named output (`-o` a FIFO whose
    /// reader went away) it is: the output asked for was not written whole
    /// (issue 24 item 7).
    pub fn write(what: &str, e: &std::io::Error) -> Self {
        if e.kind() == std::io::ErrorKind::BrokenPipe {
            if what == STDOUT {
                return CliError {
                    kind: Kind::BrokenPipe,
                    message: String::new(),
                };
            }
            return CliError::runtime(format!(
                "{what}: the reader closed it before the output was written whole ({e})"
            ));
        }
        CliError::runtime(format!("{what}: {e}"))
    }

    /// The process exit code.
    pub fn exit_code(&self) -> ExitCode {
        match self.kind {
            Kind::Input => ExitCode::from(2),
            Kind::Runtime => ExitCode::from(1),
            Kind::BrokenPipe => ExitCode::SUCCESS,
        }
    }
}

/// Standard output's name in messages, and for [`CliError::write`].
pub const STDOUT: &str = "standard output";

impl fmt::Display for CliError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

/// The input files of a command, so that a library error names the one it
/// is about: the knots or the times (parameters) when it is about them,
/// the weights likewise, else the main input (the points).
#[derive(Debug, Clone, Copy)]
pub struct Files<'a> {
    /// The points (or control points), or the JSON input.
    pub main: &'a str,
    /// `K.npy` (eval) or `T.npy` (interpolate, fit), when given apart.
    pub knots_or_times: Option<&'a str>,
    /// `W.npy` (average, fit), when given apart.
    pub weights: Option<&'a str>,
}

impl<'a> Files<'a> {
    /// One input holding everything (a JSON file, say).
    pub fn one(main: &'a str) -> Self {
        Files {
            main,
            knots_or_times: None,
            weights: None,
        }
    }

    /// The file `e` is about.
    pub fn of(&self, e: &Error) -> &'a str {
        match e.root() {
            Error::InvalidKnots(_)
            | Error::InvalidParams { .. }
            | Error::DecreasingTime { .. }
            | Error::TimesMismatch { .. } => self.knots_or_times.unwrap_or(self.main),
            Error::NonFiniteWeight { .. }
            | Error::NegativeWeight { .. }
            | Error::ZeroTotalWeight
            | Error::LengthMismatch { .. } => self.weights.unwrap_or(self.main),
            _ => self.main,
        }
    }

    /// [`CliError::from_lib`] in the file `e` is about.
    pub fn error(&self, e: &Error) -> CliError {
        CliError::from_lib(self.of(e), e)
    }
}

fn prefix(context: &str, message: &str) -> String {
    if context.is_empty() {
        message.to_string()
    } else {
        format!("{context}: {message}")
    }
}

/// A library error as one line, its locations joined by commas:
/// `curve 3, point 7: not a finite number`.
pub fn describe(e: &Error) -> String {
    let mut locations = Vec::new();
    let mut cur = e;
    while let Error::At { location, source } = cur {
        locations.push(location.to_string());
        cur = source;
    }
    let message = cur.to_string();
    if locations.is_empty() {
        return message;
    }
    // "curve 3, point 7: ..." when the message starts with an index of its
    // own; "curve 3, span 4: ..." otherwise.
    let indexed = ["point ", "points ", "weight ", "knot ", "parameter "]
        .iter()
        .any(|w| {
            message
                .strip_prefix(w)
                .is_some_and(|r| r.starts_with(|c: char| c.is_ascii_digit()))
        });
    let sep = if indexed { ", " } else { ": " };
    format!("{}{sep}{message}", locations.join(", "))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn describe_joins_locations_with_commas() {
        let e = Error::NonFinitePoint { index: 7 }.at("curve 3");
        assert_eq!(describe(&e), "curve 3, point 7: not a finite number");
        let e = CliError::from_lib("in.json", &e);
        assert_eq!(e.message, "in.json: curve 3, point 7: not a finite number");
        assert_eq!(e.kind, Kind::Input);
    }
}
