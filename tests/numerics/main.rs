//! The library's mathematics against independent computations (one test
//! binary, as `tests/engine/` and `tests/cli/` are): weighted averages,
//! curves and their derivatives, closed curves, interpolation, fitting and
//! orientation splines. Each module was a test binary of its own; they share
//! the helpers below with `tests/engine/`. (`tests/basis_memory.rs` stays a
//! binary of its own: its counting global allocator sees the whole process.)

#[path = "../curve_support/mod.rs"]
mod curve_support;
#[path = "../support/mod.rs"]
mod support;

mod average;
mod closed;
mod curve;
mod derivatives;
mod extrapolation;
mod fit;
mod interpolate;
mod interpolate_each;
mod interpolate_infeasible;
mod rotation;
mod velocity;
