//! The `sphspline` binary from outside (one test binary, as
//! `tests/numerics/` and `tests/engine/` are): every subcommand, its JSON
//! and NPY contracts, chunked inputs, `--keep-going`, hostile inputs, atomic
//! writes, memory bounds, the pictures, and the command's readers under
//! property tests and the committed fuzz corpus (through the library's
//! hidden `cli` module, which the `cli` feature compiles).

mod cli_support;

mod atomic_writes;
mod commands;
mod curves;
mod fit;
mod fuzz_corpus;
mod handoff_note;
mod hardening;
mod hardening_leftovers;
mod json_chunks;
mod json_memory;
mod keep_going;
mod keep_going_curves;
mod npy_chunks;
mod pictures;
mod properties_hardening;
