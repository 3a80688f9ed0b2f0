#![allow(missing_docs)] // criterion_group! generates undocumented functions
//! Seed Table 2: interpolating spline curves through 4 and 12 points on S^2
//! and S^3 (in order along paths within 60 degrees of a random centre:
//! `sphspline::random::path_around`): the control-point solve alone, then with 64 and 256 evenly spaced
//! curve points. Also the talk's fixed-point solver and the collocation
//! solver beside the default Newton solver, which is how the default was chosen.

use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion};
use glam::{DQuat, DVec3};
use sphspline::{
    interpolate, InterpolationParams, Iteration, Parametrization, Refine, RotationSpline, Solver,
};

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
                        refine: Refine::Never,
                        ..Default::default()
                    };
                    interpolate(p, None, &params).is_ok()
                })
            })
            .take(32)
            .collect();
            for solver in [Solver::Newton, Solver::Collocation, Solver::FixedPoint] {
                let params = InterpolationParams {
                    solver,
                    refine: Refine::Never,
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
                    let avg = Iteration::default();
                    g.bench_function(BenchmarkId::from_parameter(id), |b| {
                        b.iter(|| {
                            k = (k + 1) % inputs.len();
                            let it = interpolate(black_box(&inputs[k]), None, &params).unwrap();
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
            refine: Refine::Never,
            ..Default::default()
        };
        let mut k = 0;
        let id = format!("newton/S{}/{n}pts", dim - 1);
        g.bench_function(BenchmarkId::from_parameter(id), |b| {
            b.iter(|| {
                k = (k + 1) % inputs.len();
                black_box(interpolate(black_box(&inputs[k]), None, &params).unwrap())
            })
        });
    }
    g.finish();
}

/// Issue 21: rotation splines through 10 keys at times 0..9, each key a
/// rotation by `step` degrees about a random axis from the one before.
/// `classic` and `refined` (`refine` never and always) on the same 32
/// paths of 90-degree steps, where the classic spline exists; `auto` on
/// 32 paths of 150-degree steps (the classic spline exists for about 40%
/// of them: the others pay for the failed classic attempt, then refine).
fn refined(c: &mut Criterion) {
    let mut g = c.benchmark_group("interpolate-rotations");
    let mut rng = support::rng(2100);
    let times: Vec<f64> = (0..10).map(f64::from).collect();
    let mut path = |step: f64| -> Vec<DQuat> {
        let p = support::path_around(&mut rng, 4, 11, 1.0);
        let mut q = DQuat::from_xyzw(p[0][0], p[0][1], p[0][2], p[0][3]).normalize();
        (0..10)
            .map(|i| {
                if i > 0 {
                    let a = DVec3::new(p[i][0], p[i][1], p[i][2]).normalize();
                    q = (DQuat::from_axis_angle(a, step.to_radians()) * q).normalize();
                }
                q
            })
            .collect()
    };
    let opts = |refine| InterpolationParams {
        refine,
        ..Default::default()
    };
    let feasible: Vec<Vec<DQuat>> = std::iter::repeat_with(|| path(90.0))
        .filter(|k| RotationSpline::interpolate(k, Some(&times), &opts(Refine::Never)).is_ok())
        .take(32)
        .collect();
    let wide: Vec<Vec<DQuat>> = (0..32).map(|_| path(150.0)).collect();
    for (id, inputs, refine) in [
        ("classic/90deg", &feasible, Refine::Never),
        ("refined/90deg", &feasible, Refine::Always),
        ("auto/150deg", &wide, Refine::Auto),
    ] {
        let params = opts(refine);
        let mut k = 0;
        g.bench_function(BenchmarkId::from_parameter(id), |b| {
            b.iter(|| {
                k = (k + 1) % inputs.len();
                black_box(
                    RotationSpline::interpolate(black_box(&inputs[k]), Some(&times), &params)
                        .unwrap(),
                )
            })
        });
    }
    g.finish();
}

criterion_group!(benches, table2, authors, refined);
criterion_main!(benches);
