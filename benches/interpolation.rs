#![allow(missing_docs)] // criterion_group! generates undocumented functions
//! Seed Table 2: interpolating spline curves through 4 and 12 points on S^2
//! and S^3 (in order along paths within 60 degrees of a random centre:
//! `sphspline::random::path_around`): the control-point solve alone, then with 64 and 256 evenly spaced
//! curve points. Also the talk's fixed-point solver and the collocation
//! solver beside the default Newton solver, which is how the default was chosen.

use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion};
use sphspline::{interpolate, AverageParams, InterpolationParams, Parametrization, Solver};

mod support;

fn table2(c: &mut Criterion) {
    let mut g = c.benchmark_group("interpolate");
    for &dim in &[3usize, 4] {
        for &n in &[4usize, 12] {
            let mut rng = support::rng(11 + (dim * 100 + n) as u64);
            // Inputs every solver converges on, so that all three are timed
            // on the same problems (the collocation step occasionally
            // stalls, which the report counts separately).
            let all = [Solver::Newton, Solver::Collocation, Solver::FixedPoint];
            let inputs: Vec<Vec<Vec<f64>>> = std::iter::repeat_with(|| {
                support::path_around(&mut rng, dim, n, 60f64.to_radians())
            })
            .filter(|p| {
                all.iter().all(|&solver| {
                    let params = InterpolationParams {
                        solver,
                        ..Default::default()
                    };
                    interpolate(p, &params).is_ok()
                })
            })
            .take(32)
            .collect();
            for solver in [Solver::Newton, Solver::Collocation, Solver::FixedPoint] {
                let params = InterpolationParams {
                    solver,
                    ..Default::default()
                };
                let name = match solver {
                    Solver::Newton => "newton",
                    Solver::Collocation => "collocation",
                    Solver::FixedPoint => "fixed-point",
                };
                for &samples in &[0usize, 64, 256] {
                    if solver != Solver::Newton && samples > 0 {
                        continue;
                    }
                    let id = format!("{name}/S{}/{n}pts/{samples}samples", dim - 1);
                    let mut k = 0;
                    let avg = AverageParams::default();
                    g.bench_function(BenchmarkId::from_parameter(id), |b| {
                        b.iter(|| {
                            k = (k + 1) % inputs.len();
                            let it = interpolate(black_box(&inputs[k]), &params).unwrap();
                            if samples > 0 {
                                black_box(it.curve.sample(samples, &avg).unwrap());
                            }
                            black_box(it)
                        })
                    });
                }
            }
        }
    }
    g.finish();
}

/// The authors' interpolation workload (Buss's `SolveTriDiagSphere`, as
/// the performance issue describes it): 12 points in order along a path
/// within 55 degrees of a centre, uniform parameters, so that the inner
/// points sit at the knots (weights 1/6, 2/3, 1/6). Our ends are clamped
/// (the curve starts and ends at the end points); theirs are natural.
fn authors(c: &mut Criterion) {
    let mut g = c.benchmark_group("interpolate-uniform");
    for &dim in &[3usize, 4] {
        let n = 12;
        let mut rng = support::rng(11 + (dim * 100 + n) as u64);
        let inputs: Vec<Vec<Vec<f64>>> = (0..32)
            .map(|_| support::path_around(&mut rng, dim, n, 55f64.to_radians()))
            .collect();
        let params = InterpolationParams {
            parametrization: Parametrization::Uniform,
            ..Default::default()
        };
        let mut k = 0;
        let id = format!("newton/S{}/{n}pts", dim - 1);
        g.bench_function(BenchmarkId::from_parameter(id), |b| {
            b.iter(|| {
                k = (k + 1) % inputs.len();
                black_box(interpolate(black_box(&inputs[k]), &params).unwrap())
            })
        });
    }
    g.finish();
}

criterion_group!(benches, table2, authors);
criterion_main!(benches);
