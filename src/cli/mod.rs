//! The `sphspline` command line, module by module:
//!
//! - [`args`]: the flags (clap), with the help texts that show each input
//!   format;
//! - [`config`]: the flags of a command resolved once into one `Config`
//!   (settings for the library, checked outputs, refused flags);
//! - [`commands`]: each subcommand, from its `Config` to output;
//! - [`averages`] and [`curves`]: reading, building, evaluating and writing
//!   averages and curves;
//! - [`fit`]: curves fitted to noisy data (`sphspline fit`);
//! - [`demo`]: the built-in example;
//! - [`bench`] and [`benchmark`]: short benchmarks on every available
//!   backend, on seeded inputs from [`random`];
//! - [`plot`]: SVG pictures of curves on `S^2` and orientation paths on `S^3`;
//! - [`backend`]: the engine (GPU or CPU) as the commands use it;
//! - [`json`], [`npy`], [`output`]: the formats, atomic files, progress;
//! - [`error`]: messages and exit codes.

pub mod args;
pub mod averages;
pub mod backend;
pub mod bench;
pub mod benchmark;
pub mod commands;
pub mod config;
pub mod curves;
pub mod demo;
pub mod error;
pub mod fit;
// The fuzz targets' bodies: used by the fuzz crate and
// tests/cli/fuzz_corpus.rs, not by the command.
pub mod fuzz;
pub mod json;
pub mod limits;
pub mod npy;
pub mod output;
pub mod plot;
pub mod random;
