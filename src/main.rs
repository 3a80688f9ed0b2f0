//! `sphspline`: spherical weighted averages and B-spline curves on the
//! sphere from the command line. Run `sphspline --help`, or start with
//! `sphspline demo`.
//!
//! Exit codes: 0 success (also when the reader of standard output goes
//! away early: a broken pipe); 1 runtime failure (GPU or I/O error, a
//! closed standard output, no convergence, validation above tolerance, no
//! GPU for `validate`); 2 invalid input or usage (nothing is written to the
//! output).

use std::process::ExitCode;

use clap::Parser;

use sphspline::cli;
use sphspline::cli::error::{CliResult, Kind};

fn main() -> ExitCode {
    cli::output::ignore_file_size_signal();
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            if e.kind != Kind::BrokenPipe {
                eprintln!("error: {e}");
            }
            e.exit_code()
        }
    }
}

fn run() -> CliResult {
    // clap prints help and version itself and exits 0; usage errors exit 2.
    let args = cli::args::Cli::parse();
    cli::commands::run(args)
}
