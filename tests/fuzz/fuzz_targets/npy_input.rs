//! The NPY reader: any bytes are read as an NPY file and split into point
//! sets and rows as the commands do (the body is
//! `sphspline::cli::fuzz::npy_input`, which `cargo test` also replays on
//! the corpus). Errors are fine; a panic, an abort or an allocation beyond
//! the input's size is a finding.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| sphspline::cli::fuzz::npy_input(data));
