#![doc = include_str!("lib.md")]

// The library's surface is the re-exports below. The engines' internals are
// hidden public modules (`#[doc(hidden)] pub mod`), for the crate's own
// integration tests and benches: not an API. They are not behind a feature, because cargo
// features are per package: a feature the tests turned on would also be
// compiled into the library and the binary that `cargo test` builds (and
// copies to target/release/sphspline). They are declared one by one, not
// by a macro, so that `cargo fmt` reaches their files.

// Lets `sphspline::` paths resolve inside the crate, for the command line's
// modules (`src/cli/`).
extern crate self as sphspline;

#[doc(hidden)]
pub mod average;
#[doc(hidden)]
pub mod batch;
#[doc(hidden)]
pub mod bspline;
#[doc(hidden)]
pub mod chunking;
#[doc(hidden)]
pub mod cpu;
#[doc(hidden)]
pub mod curve;
#[doc(hidden)]
pub mod engine;
#[doc(hidden)]
pub mod error;
#[doc(hidden)]
pub mod fit;
#[doc(hidden)]
pub mod gpu;
#[doc(hidden)]
pub mod hemisphere;
#[doc(hidden)]
pub mod interpolate;
#[doc(hidden)]
pub mod iteration;
pub mod picture;
#[doc(hidden)]
pub mod rotation;

mod arrays;
mod average_list;
pub(crate) mod dim;
mod limits;
mod linalg;
mod location;
mod many;
mod policy;
mod route;
pub mod sphere;

// The command line (`sphspline`'s modules: flags, formats, readers,
// writers), compiled once here for the binary (`src/main.rs`), its unit
// tests, the tests in `tests/cli/` and the fuzz targets in `tests/fuzz/`.
// Not an API. Its doc comments are also clap's help texts (`[n]` is a
// placeholder there, not a link), and they may name its private items.
#[cfg(feature = "cli")]
#[doc(hidden)]
#[allow(
    missing_docs,
    clippy::len_without_is_empty,
    rustdoc::broken_intra_doc_links,
    rustdoc::private_intra_doc_links
)]
pub mod cli;

/// Seeded random inputs for the crate's tests and benches (the same
/// generators `sphspline bench` uses).
#[cfg(feature = "cli")]
#[doc(hidden)]
pub use cli::random;

// Single objects, in f64: the mathematics.
pub use average::{weighted_average, Average};
pub use bspline::KnotVector;
pub use curve::{CurveDerivatives, SphereBSpline, MAX_EXTRAPOLATION_STEPS};
pub use fit::{fit, ControlPoints, Fit, FitParams, FitReport, Smoothing, DEFAULT_CONTROL_POINTS};
pub use interpolate::{
    interpolate, Construction, Interpolant, InterpolationParams, Parametrization, Refine, Solver,
    DEFAULT_INTERPOLATION_TOLERANCE,
};
pub use iteration::{Algorithm, Iteration, Precision, DEFAULT_MAX_ITERATIONS, DEFAULT_TOLERANCE};
pub use limits::{check_room, check_samples, MAX_SAMPLES};
pub use rotation::{align_signs, point_to_quat, quat_to_point, Frame, RotationSpline};

// Many at once: the engine, its requests and outputs.
pub use arrays::Samples;
pub use average_list::{AverageList, AverageRequest};
pub use engine::{Engine, Ran, ValidationReport};
pub use gpu::{enumerate_adapters, MAX_GPU_DEGREE, MAX_GPU_SET_POINTS};
pub use many::{interpolate_each, InterpolationSpec};
pub use policy::{Backend, Policy, UsedBackend, ADAPTER_ENV, BACKEND_ENV};
pub use route::{CurveRequest, CurveSample, SampledCurve, SplineOutput};

// Errors, and where they are.
pub use error::{Error, Result};
pub use location::Location;

// Pictures: the geometry of drawing curves on the sphere, and the viewer.

/// The `wgpu` this crate is built on, for [`Engine::from_device`].
pub use wgpu;

/// The Rust examples of the front pages, compiled and run as doctests by
/// `cargo test` (the crate's own docs are `src/lib.md`).
#[cfg(doctest)]
mod front_pages {
    #[doc = include_str!("../README.md")]
    struct Readme;
    #[doc = include_str!("../docs/library.md")]
    struct LibraryGuide;
}
