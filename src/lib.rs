//! Spline curves on the sphere after Buss & Fillmore (README.md has the overview).

pub mod average;
pub mod batch;
pub mod bspline;
pub mod cpu;
pub mod curve;
pub(crate) mod dim;
pub mod error;
pub mod hemisphere;
pub mod interpolate;
pub mod random;
pub mod rotation;
pub mod sphere;

pub use average::{average, weighted_average, Algorithm, Average, AverageParams};
pub use batch::{AverageBatch, BatchOutput, CurveBatch, Status};
pub use bspline::KnotVector;
pub use curve::SphereBSpline;
pub use error::{Error, Result};
pub use interpolate::{
    interpolate, interpolate_at, Interpolant, InterpolationParams, Parametrization, Solver,
};
pub use rotation::RotationSpline;
