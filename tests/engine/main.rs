//! The engines (one test binary, as `tests/numerics/` and `tests/cli/`
//! are): the CPU batch engine, the GPU engine against it (on lavapipe in
//! CI), the WGSL kernels checked with naga, their `f32` CPU port, the
//! routing of lists between the batch and the per-item path, and the
//! batches built from flat arrays. These reach the engines' internals
//! (hidden modules of the library, not an API).

#[path = "../curve_support/mod.rs"]
mod curve_support;
mod port;
#[path = "../support/mod.rs"]
mod support;

mod arrays_parallel;
mod average_list;
mod cpu_engine;
mod front_door;
mod gpu;
mod gpu_port;
mod kernels;
mod route;
mod shaders;
