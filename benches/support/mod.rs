//! Seeded inputs shared by the benchmarks: the library's own generators
//! (`sphspline::random`), so that `sphspline bench` measures the same inputs.
#![allow(unused_imports)]

pub use sphspline::random::{curve_batch, path_around, points_around, rng, unit, weights};
