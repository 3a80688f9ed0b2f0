//! # sphspline
//!
//! Spherical weighted averages and the spline curves on the sphere built on
//! them, after S. R. Buss and J. P. Fillmore, "Spherical averages and
//! applications to spherical splines and interpolation", ACM Transactions on
//! Graphics 20(2), 2001.
//!
//! - [`weighted_average`]: the point of `S^d` minimising the weighted sum of
//!   squared geodesic distances, by Newton's method (A2) or the tangent-plane
//!   fixed point (A1).

pub mod average;
pub mod batch;
pub mod bspline;
pub mod cpu;
pub mod curve;
pub(crate) mod dim;
pub mod error;
pub mod hemisphere;
pub mod interpolate;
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
