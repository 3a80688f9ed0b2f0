#![allow(missing_docs)] // criterion_group! generates undocumented functions
//! Seed Table 1: one weighted average of 4 and of 12 points on S^2 and S^3,
//! to about 16 digits, with A1 and A2 (points within 60 degrees of a random
//! centre, random positive weights). Also the general run-time-dimension
//! path beside the S^2/S^3 fast paths.

use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion};
use sphspline::average::weighted_average_general;
use sphspline::{weighted_average, Algorithm, Iteration};

mod support;

fn table1(c: &mut Criterion) {
    let mut g = c.benchmark_group("average");
    for &dim in &[3usize, 4] {
        for &n in &[4usize, 12] {
            let mut rng = support::rng(7 + (dim * 100 + n) as u64);
            // A pool of inputs, cycled, so that the branch predictor does
            // not learn one input.
            let inputs: Vec<(Vec<Vec<f64>>, Vec<f64>)> = (0..64)
                .map(|_| {
                    let c = support::unit(&mut rng, dim);
                    (
                        support::points_around(&mut rng, &c, n, 60f64.to_radians()),
                        support::weights(&mut rng, n),
                    )
                })
                .collect();
            for alg in [Algorithm::A1, Algorithm::A2] {
                let params = Iteration::with_algorithm(alg);
                let id = format!("{}/S{}/{}pts", alg.name(), dim - 1, n);
                let mut k = 0;
                g.bench_function(BenchmarkId::from_parameter(&id), |b| {
                    b.iter(|| {
                        k = (k + 1) % inputs.len();
                        let (p, w) = &inputs[k];
                        black_box(weighted_average(black_box(p), black_box(w), &params).unwrap())
                    })
                });
            }
            let params = Iteration::default();
            let mut k = 0;
            g.bench_function(
                BenchmarkId::from_parameter(format!("a2-general/S{}/{}pts", dim - 1, n)),
                |b| {
                    b.iter(|| {
                        k = (k + 1) % inputs.len();
                        let (p, w) = &inputs[k];
                        black_box(
                            weighted_average_general(black_box(p), black_box(w), &params).unwrap(),
                        )
                    })
                },
            );
        }
    }
    g.finish();
}

criterion_group!(benches, table1);
criterion_main!(benches);
