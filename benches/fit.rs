#![allow(missing_docs)] // criterion_group! generates undocumented functions
//! Issue #12's speed targets: a curve with 50 control points fitted to 10^4
//! noisy points on S^2, at a fixed smoothing weight (target: under 50 ms on
//! one core) and with the weight chosen by GCV (target: under 1 s). The data
//! are samples of a smooth curve on the sphere (a path of 8 control points
//! within 60 degrees of a random centre) at evenly spaced times, each moved
//! by Gaussian noise of 0.02 rad per tangent direction, all from fixed seeds.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use rand::Rng;
use rand_distr::StandardNormal;
use sphspline::{fit, ControlPoints, FitParams, Smoothing, SphereBSpline};
use std::time::{Duration, Instant};

mod support;

/// `count` noisy samples of a smooth curve: (times, points).
fn noisy_data(seed: u64, count: usize, sigma: f64) -> (Vec<f64>, Vec<Vec<f64>>) {
    let mut rng = support::rng(seed);
    let path = support::path_around(&mut rng, 3, 8, 60f64.to_radians());
    let truth = SphereBSpline::new(&path, 3, None).unwrap();
    let t: Vec<f64> = (0..count).map(|i| i as f64 / (count - 1) as f64).collect();
    let y = truth
        .eval_many(&t, &Default::default())
        .unwrap()
        .into_iter()
        .map(|s| {
            let mut v: Vec<f64> = (0..3)
                .map(|_| sigma * rng.sample::<f64, _>(StandardNormal))
                .collect();
            let k: f64 = v.iter().zip(&s).map(|(a, b)| a * b).sum();
            v.iter_mut().zip(&s).for_each(|(x, sk)| *x -= k * sk);
            let a = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            s.iter()
                .zip(&v)
                .map(|(sk, vk)| a.cos() * sk + a.sin() / a * vk)
                .collect()
        })
        .collect();
    (t, y)
}

/// CPU time this thread has run, from Linux's `/proc/thread-self/schedstat`
/// (nanoseconds on a CPU): on a machine shared with other jobs this, unlike
/// wall time, leaves out the time spent waiting for a core.
fn thread_cpu_time() -> Option<Duration> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    Some(Duration::from_nanos(
        s.split_whitespace().next()?.parse().ok()?,
    ))
}

/// Criterion's loop, timed by [`thread_cpu_time`] (wall time where that is
/// not available).
fn cpu_timed<R>(b: &mut criterion::Bencher, mut f: impl FnMut() -> R) {
    b.iter_custom(|iters| {
        let (c0, w0) = (thread_cpu_time(), Instant::now());
        for _ in 0..iters {
            black_box(f());
        }
        match (c0, thread_cpu_time()) {
            (Some(a), Some(b)) => b - a,
            _ => w0.elapsed(),
        }
    })
}

fn fit_bench(c: &mut Criterion) {
    let (t, y) = noisy_data(12, 10_000, 0.02);
    let mut g = c.benchmark_group("fit");
    g.sample_size(20);
    let fixed = FitParams {
        control_points: ControlPoints::Count(50),
        smoothing: Smoothing::Fixed(1e-6),
        ..FitParams::default()
    };
    let report = fit(&y, Some(&t), None, &fixed).unwrap().report;
    eprintln!("fixed lambda: {report:?}");
    g.bench_function("s2_10000pts_50ctrl_fixed_lambda", |b| {
        b.iter(|| fit(black_box(&y), Some(&t), None, &fixed).unwrap())
    });
    g.bench_function("s2_10000pts_50ctrl_fixed_lambda_cpu_time", |b| {
        cpu_timed(b, || fit(black_box(&y), Some(&t), None, &fixed).unwrap())
    });
    let auto = FitParams {
        smoothing: Smoothing::Gcv,
        ..fixed.clone()
    };
    let report = fit(&y, Some(&t), None, &auto).unwrap().report;
    eprintln!("GCV: {report:?}");
    g.sample_size(10);
    g.bench_function("s2_10000pts_50ctrl_gcv", |b| {
        b.iter(|| fit(black_box(&y), Some(&t), None, &auto).unwrap())
    });
    g.bench_function("s2_10000pts_50ctrl_gcv_cpu_time", |b| {
        cpu_timed(b, || fit(black_box(&y), Some(&t), None, &auto).unwrap())
    });
    g.finish();
}

criterion_group!(benches, fit_bench);
criterion_main!(benches);
