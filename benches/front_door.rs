#![allow(missing_docs)] // criterion_group! generates undocumented functions
//! Issue 8's overhead target: 200,000 sets of 4 points on S^3 (within 60
//! degrees of a random centre, random weights), averaged on the CPU engine.
//!
//! - `front_door/from_arrays`: building the batch from the flat arrays
//!   alone (the engine's internal path);
//! - `front_door/engine`: `Engine::evaluate_averages` on the built batch;
//! - `front_door/from_arrays+engine`: building the batch from the flat
//!   arrays, then the same;
//! - `front_door/list`: the public front door, `AverageRequest::from_arrays`
//!   and `Engine::evaluate_average_list` (a `Result` per set), the path the
//!   Python package takes.
//!
//! The inputs are also written to `target/front_door/P.npy` and `W.npy`, so
//! that `sphspline average --points target/front_door/P.npy --weights
//! target/front_door/W.npy --output A.npy --backend cpu` times the command
//! on the very same batch (see BENCHMARKS.md for the commands).

use std::time::Duration;

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use npyz::WriterBuilder;
use sphspline::batch::AverageBatch;
use sphspline::{AverageRequest, Backend, Engine, Iteration};

mod support;

const SETS: usize = 200_000;
const POINTS: usize = 4;
const DIM: usize = 4;

fn inputs() -> (Vec<f64>, Vec<f64>) {
    let mut rng = support::rng(8);
    let mut p = Vec::with_capacity(SETS * POINTS * DIM);
    let mut w = Vec::with_capacity(SETS * POINTS);
    for _ in 0..SETS {
        let c = support::unit(&mut rng, DIM);
        p.extend(
            support::points_around(&mut rng, &c, POINTS, 60f64.to_radians())
                .into_iter()
                .flatten(),
        );
        w.extend(support::weights(&mut rng, POINTS));
    }
    (p, w)
}

fn write_npy(path: &std::path::Path, shape: &[u64], data: &[f64]) {
    let f = std::io::BufWriter::new(std::fs::File::create(path).expect("create NPY"));
    let mut w = npyz::WriteOptions::<f64>::new()
        .dtype(npyz::DType::Plain("<f8".parse().expect("<f8")))
        .shape(shape)
        .writer(f)
        .begin_nd()
        .expect("NPY header");
    w.extend(data.iter().copied()).expect("NPY data");
    w.finish().expect("NPY finish");
}

fn front_door(c: &mut Criterion) {
    let (p, w) = inputs();
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("target/front_door");
    std::fs::create_dir_all(&dir).expect("target/front_door");
    write_npy(
        &dir.join("P.npy"),
        &[SETS as u64, POINTS as u64, DIM as u64],
        &p,
    );
    write_npy(&dir.join("W.npy"), &[SETS as u64, POINTS as u64], &w);

    let engine = Engine::new(Backend::Cpu).expect("CPU engine");
    let batch = AverageBatch::from_arrays(&p, Some(&w), SETS, POINTS, DIM).expect("batch");
    let mut g = c.benchmark_group("front_door");
    g.sample_size(10).measurement_time(Duration::from_secs(8));
    g.bench_function("from_arrays", |b| {
        b.iter(|| {
            black_box(AverageBatch::from_arrays(&p, Some(&w), SETS, POINTS, DIM).expect("batch"))
        })
    });
    g.bench_function("engine", |b| {
        b.iter(|| {
            black_box(
                engine
                    .evaluate_averages(&batch, &Iteration::default())
                    .expect("averages"),
            )
        })
    });
    g.bench_function("from_arrays+engine", |b| {
        b.iter(|| {
            let batch = AverageBatch::from_arrays(&p, Some(&w), SETS, POINTS, DIM).expect("batch");
            black_box(
                engine
                    .evaluate_averages(&batch, &Iteration::default())
                    .expect("averages"),
            )
        })
    });
    g.bench_function("list", |b| {
        b.iter(|| {
            let sets =
                AverageRequest::from_arrays(&p, Some(&w), SETS, POINTS, DIM).expect("requests");
            black_box(
                engine
                    .evaluate_average_list(&sets, &Iteration::default())
                    .expect("averages"),
            )
        })
    });
    g.finish();
}

criterion_group!(benches, front_door);
criterion_main!(benches);
