#![doc = include_str!("../README.md")]

pub mod average;
pub mod batch;
pub mod benchmark;
pub mod bspline;
pub mod chunking;
pub mod cpu;
pub mod curve;
pub(crate) mod dim;
pub mod engine;
pub mod error;
pub mod fit;
pub mod gpu;
pub mod hemisphere;
pub mod interpolate;
pub mod plot;
pub mod random;
pub mod rotation;
pub mod sphere;

pub use average::{average, weighted_average, Algorithm, Average, AverageParams};
pub use batch::{AverageBatch, BatchOutput, CurveBatch, Status};
pub use bspline::KnotVector;
pub use curve::SphereBSpline;
pub use engine::{evaluate_averages, evaluate_curves, Backend, Engine, ValidationReport};
pub use error::{Error, Result};
pub use fit::{fit, ControlPoints, Fit, FitParams, FitReport, Smoothing};
pub use interpolate::{
    interpolate, interpolate_at, Interpolant, InterpolationParams, Parametrization, Solver,
};
pub use rotation::RotationSpline;
