#![doc = include_str!("../README.md")]

// The library's surface is the re-exports below; the modules are private
// (one concept each, see ARCHITECTURE.md). The `test-support` feature, which
// the crate's own tests and benches enable, opens the engines' internals to
// them; it is not a stable API.

// Lets `sphspline::` paths resolve inside the crate, for the files shared
// with the binary (`src/cli/random.rs`).
extern crate self as sphspline;

macro_rules! internal {
    ($($(#[$m:meta])* $name:ident),* $(,)?) => {$(
        $(#[$m])*
        #[cfg(feature = "test-support")]
        #[doc(hidden)]
        pub mod $name;
        $(#[$m])*
        #[cfg(not(feature = "test-support"))]
        #[allow(dead_code)]
        mod $name;
    )*};
}

internal!(
    average,
    batch,
    bspline,
    chunking,
    cpu,
    curve,
    engine,
    error,
    gpu,
    hemisphere,
    interpolate,
    rotation
);

mod arrays;
mod average_list;
pub(crate) mod dim;
mod fit;
mod location;
mod many;
mod picture;
mod route;
mod settings;
pub mod sphere;

/// Seeded random inputs for the crate's tests and benches (the same
/// generators `sphspline bench` uses).
#[cfg(feature = "test-support")]
#[doc(hidden)]
#[path = "cli/random.rs"]
pub mod random;

/// The command line's modules (formats, parsers, writers), compiled into
/// the library only for the fuzz targets in `tests/fuzz/`. Not an API.
#[cfg(feature = "fuzzing")]
#[doc(hidden)]
// `cli/random.rs` is also `random` above (test-support); the CLI items
// made public here are the binary's, whose lints are checked there.
#[allow(
    missing_docs,
    dead_code,
    clippy::duplicate_mod,
    clippy::len_without_is_empty
)]
#[path = "cli/mod.rs"]
pub mod cli;

pub use arrays::Samples;
pub use average::{
    average, weighted_average, Algorithm, Average, AverageParams, DEFAULT_MAX_ITERATIONS,
    DEFAULT_TOLERANCE,
};
pub use average_list::{AverageList, AverageRequest};
pub use batch::{
    AverageBatch, AverageDesc, BatchOutput, CurveBatch, CurveDesc, SamplePair, Status,
};
pub use bspline::KnotVector;
pub use curve::{CurveDerivatives, SphereBSpline};
pub use engine::{evaluate_averages, evaluate_curves, Engine, ValidationReport};
pub use error::{Error, Result};
pub use fit::{
    fit, roughness, ControlPoints, Fit, FitParams, FitReport, Smoothing, DEFAULT_CONTROL_POINTS,
    DEFAULT_OBJECTIVE_TOLERANCE, DEFAULT_STEP_TOLERANCE, GCV_DECADES, GCV_LOG_TOLERANCE,
    GCV_STEP_TOLERANCE, LIMIT_DECADES,
};
pub use gpu::{compute_instance, DEFAULT_GPU_TOLERANCE, MAX_GPU_DEGREE, MAX_GPU_SET_POINTS};
pub use hemisphere::{find_hemisphere, Hemisphere};
pub use interpolate::{
    interpolate, interpolate_at, Construction, Interpolant, InterpolationParams, Parametrization,
    Refine, Solver, ANTIPODAL_ANGLE, DEFAULT_INTERPOLATION_TOLERANCE, REFINE_STEP,
};
pub use location::Location;
pub use many::{interpolate_each, interpolate_many, InterpolationSpec, ParamSpec};
pub use picture::{
    body_axes, graticule, limb_runs, orientation_trace, viewer_html, OrientationTrace, View,
    ViewerCurve, VIEWER_MAX_CURVES, VIEWER_POINTS_PER_CURVE, VIEWER_POINTS_TOTAL,
};
pub use rotation::{align_signs, point_to_quat, quat_to_point, Frame, RotationSpline};
pub use route::{CurveRequest, CurveSample, SampledCurve, SplineOutput, SplineRun};
pub use settings::{
    Backend, Precision, Settings, UsedBackend, ADAPTER_ENV, AUTO_GPU_MIN_WORK, BACKEND_ENV,
};
/// The `wgpu` this crate is built on, for [`Engine::from_device`].
pub use wgpu;
