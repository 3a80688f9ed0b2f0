//! The JSON inputs of `average`, `eval` and `interpolate`: any bytes are
//! parsed and read as each command reads them (the body is
//! `sphspline::cli::fuzz::json_input`, which `cargo test` also replays on
//! the corpus). Errors are fine; a panic, an abort or a hang is a finding.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    sphspline::cli::fuzz::json_input(data);
});
