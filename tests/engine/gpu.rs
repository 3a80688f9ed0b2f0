//! The GPU engine against the CPU engine, on whatever adapter wgpu finds
//! (lavapipe on CI). Without an adapter each test says it skips, on standard
//! error past the harness's capture, and passes, unless `CI` is set to
//! anything non-empty: then it fails (`sphspline::gpu::engine_for_tests`).
//!
//! Samples the GPU leaves to the CPU (`BatchOutput::cpu_decided`) are never
//! compared (that would compare the CPU with itself); each test asserts how
//! many there are: none on well-conditioned batches, a stated share on wide
//! ones.
//!
//! Figures measured on lavapipe (llvmpipe, LLVM 15, 2 cores), debug build:
//! see the comments at each assertion.

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use sphspline::batch::{AverageBatch, BatchOutput, CurveBatch, Status};
use sphspline::chunking::ChunkLimits;
use sphspline::cpu;
use sphspline::gpu::{engine_for_tests, GpuEngine, GpuParams};
use sphspline::Iteration;
use sphspline::{Algorithm, Policy};

/// Angle between two points, `2 atan2(|a - b|, |a + b|)`: accurate over all
/// of `[0, pi]` (independent of the crate's own helpers).
fn angle(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    let (mut d, mut s) = (0.0, 0.0);
    for k in 0..4 {
        d += (a[k] - b[k]).powi(2);
        s += (a[k] + b[k]).powi(2);
    }
    2.0 * d.sqrt().atan2(s.sqrt())
}

fn unit(rng: &mut StdRng, dim: usize) -> Vec<f64> {
    loop {
        let v: Vec<f64> = (0..dim).map(|_| rng.sample(StandardNormal)).collect();
        let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        if n > 1e-3 {
            return v.iter().map(|x| x / n).collect();
        }
    }
}

/// `count` random points within `radius` rad of a random centre on `S^(dim-1)`
/// (so at most `2 radius` apart).
fn cap(rng: &mut StdRng, dim: usize, count: usize, radius: f64) -> Vec<Vec<f64>> {
    let c = unit(rng, dim);
    (0..count)
        .map(|_| {
            let d = unit(rng, dim);
            let dc: f64 = d.iter().zip(&c).map(|(a, b)| a * b).sum();
            let mut t: Vec<f64> = d.iter().zip(&c).map(|(a, b)| a - dc * b).collect();
            let n = t.iter().map(|x| x * x).sum::<f64>().sqrt();
            t.iter_mut().for_each(|x| *x /= n);
            let a = radius * rng.random::<f64>().sqrt();
            c.iter()
                .zip(&t)
                .map(|(ci, ti)| a.cos() * ci + a.sin() * ti)
                .collect()
        })
        .collect()
}

/// A random knot vector for `n` control points of degree `k`: clamped or
/// unclamped, uniform or random, on a random interval (offset up to 10,
/// length 0.1 to 10), sometimes with a repeated interior knot.
fn knots(rng: &mut StdRng, n: usize, k: usize) -> Vec<f64> {
    let len = n + k + 1;
    let offset = rng.random_range(-10.0..10.0);
    let scale = rng.random_range(0.1..10.0);
    let uniform = rng.random_bool(0.4);
    let mut u: Vec<f64> = if rng.random_bool(0.5) {
        // Clamped: k + 1 equal knots at each end.
        let interior = n - k - 1;
        let mut inner: Vec<f64> = (1..=interior)
            .map(|j| {
                if uniform {
                    j as f64 / (interior + 1) as f64
                } else {
                    rng.random_range(0.0..1.0)
                }
            })
            .collect();
        inner.sort_by(f64::total_cmp);
        if interior >= 2 && k >= 2 && rng.random_bool(0.2) {
            inner[1] = inner[0]; // a double interior knot
        }
        let mut u = vec![0.0; k + 1];
        u.extend(inner);
        u.extend(vec![1.0; k + 1]);
        u
    } else {
        let mut u: Vec<f64> = (0..len)
            .map(|j| {
                if uniform {
                    j as f64 / (len - 1) as f64
                } else {
                    rng.random_range(0.0..1.0)
                }
            })
            .collect();
        u.sort_by(f64::total_cmp);
        u
    };
    u.iter_mut().for_each(|x| *x = offset + scale * *x);
    u
}

/// A random batch: `curves` curves on S^2 and S^3 with 2..=16 control points
/// within 45 degrees of a centre (spread up to 90 degrees), degrees 1..=5,
/// random knots, `samples` evenly spaced samples per curve on average, then
/// `pairs` explicit samples at `f32`-representable parameters (parameters
/// that `f32` cannot hold: `gpu_explicit_parameters_reach_the_gpu_at_full_precision`).
fn random_batch(seed: u64, curves: usize, samples: usize, pairs: usize) -> CurveBatch {
    random_batch_spread(seed, curves, samples, pairs, std::f64::consts::FRAC_PI_4)
}

/// [`random_batch`] with control points within `radius` of a centre.
fn random_batch_spread(
    seed: u64,
    curves: usize,
    samples: usize,
    pairs: usize,
    radius: f64,
) -> CurveBatch {
    let shape = Shape {
        max_degree: 5,
        knots: (0.0, 1.0),
        f32_pairs: true,
    };
    shaped_batch(seed, curves, samples, pairs, radius, shape)
}

/// How [`shaped_batch`] draws its curves.
#[derive(Clone, Copy)]
struct Shape {
    /// Degrees 1 to this (and fewer than the control points).
    max_degree: usize,
    /// Knots `offset + scale * u` for the random `u` of [`knots`].
    knots: (f64, f64),
    /// Explicit parameters rounded to `f32` (then kept only inside the
    /// domain), else random `f64` ones.
    f32_pairs: bool,
}

/// `curves` random curves on S^2 and S^3 with 2..=16 control points within
/// `radius` of a centre, random knots, `samples` evenly spaced samples per
/// curve on average, then `pairs` explicit samples, as `shape` says.
fn shaped_batch(
    seed: u64,
    curves: usize,
    samples: usize,
    pairs: usize,
    radius: f64,
    shape: Shape,
) -> CurveBatch {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut b = CurveBatch::new();
    let (offset, scale) = shape.knots;
    while b.curves.len() < curves {
        let dim = if rng.random_bool(0.5) { 3 } else { 4 };
        let n = rng.random_range(2..=16);
        let k = rng.random_range(1..=shape.max_degree.min(n - 1));
        let pts = cap(&mut rng, dim, n, radius);
        let count = rng.random_range(0..=2 * samples);
        let u: Vec<f64> = knots(&mut rng, n, k)
            .iter()
            .map(|x| offset + scale * x)
            .collect();
        // Random knots may (rarely) repeat too often or leave an empty
        // domain, and knots far from 0 may collapse (1e15 + 0.3 is a
        // multiple of 0.125): such curves are simply redrawn.
        let _ = b.push_curve(&pts, k, Some(u), count);
    }
    for _ in 0..pairs {
        let c = rng.random_range(0..curves as u32);
        let (lo, hi) = b.domain(&b.curves[c as usize]);
        let t = rng.random_range(lo..=hi);
        let t = if shape.f32_pairs {
            (t as f32) as f64
        } else {
            t
        };
        if t >= lo && t <= hi {
            b.push_sample(c, t).unwrap();
        }
    }
    b
}

struct Comparison {
    max_error: f64,
    worst: usize,
    mean_iterations: f64,
    /// Samples the GPU left to the CPU, not compared.
    cpu_decided: usize,
    /// Samples whose points were compared (converged in both, computed by
    /// the GPU itself): what `max_error` is over.
    compared: usize,
}

/// Compares GPU and CPU outputs with the engine's own comparison
/// (`engine::compare`, the one `validate` reports), and asserts what every
/// GPU test needs on top: same length and statuses, zero points where
/// ill-posed. Returns the largest angular error over converged samples.
/// Samples in `gpu.cpu_decided` are compared for status only.
fn compare(gpu: &BatchOutput, cpu: &BatchOutput) -> Comparison {
    assert_eq!(gpu.len(), cpu.len());
    assert!(
        gpu.cpu_decided.windows(2).all(|w| w[0] < w[1])
            && gpu.cpu_decided.last().is_none_or(|&i| i < gpu.len()),
        "cpu_decided is not an increasing list of sample indices"
    );
    assert!(cpu.cpu_decided.is_empty(), "a CPU run handed samples over");
    let c = sphspline::engine::compare(gpu, cpu);
    if let Some(i) = c.first_mismatch {
        panic!(
            "{} status mismatches; sample {i}: GPU {:?} {:?} vs CPU {:?} {:?}",
            c.status_mismatches, gpu.status[i], gpu.points[i], cpu.status[i], cpu.points[i]
        );
    }
    for i in 0..gpu.len() {
        if gpu.status[i] == Status::IllPosed {
            assert_eq!(gpu.points[i], [0.0; 4], "sample {i}");
        }
    }
    // The count the engine reports, recounted here from the outputs.
    let by_cpu: std::collections::HashSet<usize> = gpu.cpu_decided.iter().copied().collect();
    let compared = (0..gpu.len())
        .filter(|&i| gpu.status[i] == Status::Converged && !by_cpu.contains(&i))
        .count();
    assert_eq!(c.compared, compared, "samples compared");
    let iters: u64 = gpu.iterations.iter().map(|&n| n as u64).sum();
    Comparison {
        max_error: c.max_error,
        worst: c.worst.unwrap_or(0),
        mean_iterations: iters as f64 / gpu.len().max(1) as f64,
        cpu_decided: c.cpu_decided,
        compared,
    }
}

#[test]
fn gpu_curves_match_cpu_on_random_batches() {
    let Some(mut gpu) = engine_for_tests() else {
        return;
    };
    gpu.set_poison_output(true);
    let batch = random_batch(1, 2000, 50, 5000);
    assert!(batch.len() >= 100_000, "{} samples", batch.len());
    let start = std::time::Instant::now();
    let cpu = cpu::evaluate_curves(&batch, &Iteration::default());
    let cpu_time = start.elapsed();
    for algorithm in [Algorithm::A1, Algorithm::A2] {
        let start = std::time::Instant::now();
        let out = gpu
            .evaluate_curves(
                &batch,
                &GpuParams {
                    algorithm,
                    ..GpuParams::default()
                },
            )
            .unwrap();
        let gpu_time = start.elapsed();
        let c = compare(&out, &cpu);
        // Points within 45 degrees of a centre: the cheap hemisphere test
        // settles every sample on the GPU.
        assert_eq!(c.cpu_decided, 0, "{algorithm:?}");
        println!(
            "{algorithm:?}: {} samples, max error {:.3e} rad at sample {} ({:?}), {:.2} iterations per sample, \
             GPU {gpu_time:?}, CPU {cpu_time:?}",
            batch.len(),
            c.max_error,
            c.worst,
            batch.sample(c.worst),
            c.mean_iterations
        );
        // Measured on lavapipe (103556 samples): A1 1.86e-7 rad, A2 1.85e-7 rad
        // (2.55 and 1.13 iterations per sample). Target: 1e-6 rad.
        assert!(
            c.max_error <= 1e-6,
            "{algorithm:?}: max error {:e} at sample {}",
            c.max_error,
            c.worst
        );
        assert!(out.status.iter().all(|&s| s == Status::Converged));
    }
}

/// A batch whose curves all have one degree runs a pipeline with that degree
/// compiled in (degrees 1 to 7; above, the any-degree pipeline): each must
/// match the CPU, with A1 and A2, on random clamped and unclamped knots, with
/// few evenly spaced samples per curve (so that blocks of the kernel's block
/// table straddle curves and spans, and some curves have none) and explicit
/// pairs.
#[test]
fn gpu_fixed_degree_pipelines_match_cpu() {
    let Some(mut gpu) = engine_for_tests() else {
        return;
    };
    gpu.set_poison_output(true);
    let mut rng = StdRng::seed_from_u64(41);
    for k in 1..=8usize {
        let mut b = CurveBatch::new();
        while b.curves.len() < 80 {
            let dim = if rng.random_bool(0.5) { 3 } else { 4 };
            let n = rng.random_range(k + 1..=k + 10);
            let pts = cap(&mut rng, dim, n, std::f64::consts::FRAC_PI_4);
            let count = rng.random_range(0..=150);
            let u = knots(&mut rng, n, k);
            let _ = b.push_curve(&pts, k, Some(u), count);
        }
        for _ in 0..500 {
            let c = rng.random_range(0..b.curves.len() as u32);
            let (lo, hi) = b.domain(&b.curves[c as usize]);
            let t = (rng.random_range(lo..=hi) as f32) as f64;
            if t >= lo && t <= hi {
                b.push_sample(c, t).unwrap();
            }
        }
        let cpu = cpu::evaluate_curves(&b, &Iteration::default());
        for algorithm in [Algorithm::A1, Algorithm::A2] {
            let out = gpu
                .evaluate_curves(
                    &b,
                    &GpuParams {
                        algorithm,
                        ..GpuParams::default()
                    },
                )
                .unwrap();
            let c = compare(&out, &cpu);
            assert_eq!(c.cpu_decided, 0, "degree {k}, {algorithm:?}");
            assert!(
                c.max_error <= 1e-6,
                "degree {k}, {algorithm:?}: max error {:e} at sample {} ({:?})",
                c.max_error,
                c.worst,
                b.sample(c.worst)
            );
        }
    }
}

#[test]
fn gpu_curves_match_cpu_with_wide_spreads() {
    let Some(gpu) = engine_for_tests() else {
        return;
    };
    // Control points up to 160 degrees apart: worse conditioning, and many
    // samples fail the cheap hemisphere test and are decided on the CPU.
    let batch = random_batch_spread(9, 800, 25, 0, 80f64.to_radians());
    let cpu = cpu::evaluate_curves(&batch, &Iteration::default());
    for algorithm in [Algorithm::A1, Algorithm::A2] {
        let out = gpu
            .evaluate_curves(
                &batch,
                &GpuParams {
                    algorithm,
                    ..GpuParams::default()
                },
            )
            .unwrap();
        let c = compare(&out, &cpu);
        println!(
            "wide {algorithm:?}: {} samples, max error {:.3e} rad, {:.2} iterations per sample, \
             {} decided on the CPU",
            batch.len(),
            c.max_error,
            c.mean_iterations,
            c.cpu_decided
        );
        // Measured: 4542 of 19950 samples (23%) fail the cheap test and go
        // to the CPU. Bound: at most 30%, so that at least 70% of the batch
        // is the GPU's own answer compared here.
        assert!(
            c.cpu_decided * 10 <= batch.len() * 3,
            "{algorithm:?}: {} of {} samples decided on the CPU",
            c.cpu_decided,
            batch.len()
        );
        // Measured on lavapipe (19950 samples): A1 5.9e-7 rad (its error is
        // about tolerance / lambda_min(H)), A2 2.3e-7 rad. Target: 1e-6 rad.
        assert!(
            c.max_error <= 1e-6,
            "{algorithm:?}: max error {:e} at sample {}",
            c.max_error,
            c.worst
        );
    }
}

#[test]
fn gpu_edge_curves_match_cpu() {
    let Some(mut gpu) = engine_for_tests() else {
        return;
    };
    gpu.set_poison_output(true);
    let mut rng = StdRng::seed_from_u64(10);
    let pts = cap(&mut rng, 3, 7, 0.6);
    let quats = cap(&mut rng, 4, 7, 0.6);
    let mut b = CurveBatch::new();
    // Degree 0: piecewise constant, samples exactly on the knots 0.25, 0.5, 0.75.
    b.push_curve(&pts[..4], 0, None, 9).unwrap();
    // A knot of multiplicity k + 1 inside: the curve jumps at t = 0.5, where
    // a sample sits exactly.
    let jump = vec![0.0, 0.0, 0.0, 0.5, 0.5, 0.5, 1.0, 1.0, 1.0];
    b.push_curve(&quats[..6], 2, Some(jump), 11).unwrap();
    // One sample (at the start of the domain) and a single span.
    b.push_curve(&pts[..3], 2, None, 1).unwrap();
    b.push_curve(&quats[..2], 1, None, 2).unwrap();
    // No evenly spaced samples, only pairs; knots far from zero.
    let far: Vec<f64> = (0..11).map(|j| 1000.0 + 0.125 * j as f64).collect();
    b.push_curve(&pts, 3, Some(far), 0).unwrap();
    for t in [0.5, 0.25, 0.0, 1.0] {
        b.push_sample(1, t).unwrap();
        b.push_sample(0, t).unwrap();
    }
    for j in 3..=7 {
        b.push_sample(4, 1000.0 + 0.125 * j as f64).unwrap();
        if j < 7 {
            b.push_sample(4, 1000.0 + 0.125 * j as f64 + 0.0078125)
                .unwrap();
        }
    }
    let out = gpu.evaluate_curves(&b, &GpuParams::default()).unwrap();
    let cpu = cpu::evaluate_curves(&b, &Iteration::default());
    let c = compare(&out, &cpu);
    assert_eq!(c.cpu_decided, 0);
    assert!(
        c.max_error <= 1e-6,
        "max error {:e} at sample {} ({:?})",
        c.max_error,
        c.worst,
        b.sample(c.worst)
    );
    // Degree 0 samples are control points, the jump is taken on the right side.
    assert!(angle(&out.points[2], &cpu.points[2]) < 1e-7);
}

#[test]
fn gpu_chunked_output_is_bit_identical() {
    // Curves in at least three chunks, each dispatched in at least two rows
    // (2-D dispatch), with A1 and A2: bit for bit the single-chunk output.
    let Some(mut gpu) = engine_for_tests() else {
        return;
    };
    let batch = random_batch(2, 600, 20, 1000);
    let params = GpuParams::default();
    let limits = gpu.chunk_limits();
    for algorithm in [Algorithm::A1, Algorithm::A2] {
        gpu.set_chunk_limits(limits);
        gpu.set_poison_output(false);
        let one = gpu
            .evaluate_curves(
                &batch,
                &GpuParams {
                    algorithm,
                    ..params
                },
            )
            .unwrap();
        let per_chunk = batch.len() / 3 + 1;
        let groups = per_chunk.div_ceil(sphspline::gpu::WORKGROUP_SIZE as usize);
        gpu.set_chunk_limits(ChunkLimits {
            max_chunk_samples: per_chunk as u64,
            max_workgroups_per_dimension: (groups / 2) as u32,
            ..limits
        });
        gpu.set_poison_output(true);
        let mut seen = Vec::new();
        let mut chunked = BatchOutput::default();
        let timings = gpu
            .evaluate_curves_streaming(
                &batch,
                &GpuParams {
                    algorithm,
                    ..params
                },
                &mut |first, part| {
                    seen.push((first, part.len()));
                    chunked.points.extend_from_slice(&part.points);
                    chunked.status.extend_from_slice(&part.status);
                    chunked.iterations.extend_from_slice(&part.iterations);
                    chunked.cpu_decided.extend_from_slice(&part.cpu_decided);
                    Ok(())
                },
            )
            .unwrap();
        assert!(
            timings.chunks >= 3 && seen.len() == timings.chunks,
            "{algorithm:?}: {timings:?}"
        );
        let mut next = 0;
        for &(first, len) in &seen {
            assert_eq!(first, next);
            next += len;
        }
        assert_eq!(next, batch.len());
        assert_eq!(
            chunked, one,
            "{algorithm:?}: chunked output differs from the single-chunk output"
        );
        // And the single-chunk output is the GPU's own, close to the CPU's.
        let c = compare(&one, &cpu::evaluate_curves(&batch, &Iteration::default()));
        assert_eq!(c.cpu_decided, 0, "{algorithm:?}");
        assert!(c.max_error <= 1e-6, "{algorithm:?}: {:e}", c.max_error);
    }
}

/// 5,000 random average sets on S^2 and S^3 within 45 degrees of a centre,
/// 1 to 20 points each, some zero weights.
fn random_average_batch(seed: u64, sets: usize) -> AverageBatch {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut batch = AverageBatch::new();
    for _ in 0..sets {
        let dim = if rng.random_bool(0.5) { 3 } else { 4 };
        let n = rng.random_range(1..=20);
        let pts = cap(&mut rng, dim, n, std::f64::consts::FRAC_PI_4);
        let mut w: Vec<f64> = (0..n).map(|_| rng.random_range(0.0..1.0)).collect();
        if n > 2 {
            w[0] = 0.0;
        }
        batch.push(&pts, &w).unwrap();
    }
    batch
}

#[test]
fn gpu_chunked_averages_are_bit_identical() {
    // Averages in at least three chunks, each in at least two rows of
    // workgroups (2-D dispatch), with A1 and A2: bit for bit the
    // single-chunk output, which matches the CPU.
    let Some(mut gpu) = engine_for_tests() else {
        return;
    };
    let batch = random_average_batch(15, 5000);
    let params = GpuParams::default();
    let limits = gpu.chunk_limits();
    let per_chunk = batch.len() / 3 + 1;
    let groups = per_chunk.div_ceil(sphspline::gpu::WORKGROUP_SIZE as usize);
    let small = ChunkLimits {
        max_chunk_samples: per_chunk as u64,
        max_workgroups_per_dimension: (groups / 2) as u32,
        ..limits
    };
    // The plan the engine follows (the same function): 3 chunks or more,
    // each wider than one row of workgroups.
    let plan = sphspline::chunking::plan_chunks(batch.len(), &small).unwrap();
    assert!(plan.len() >= 3, "{plan:?}");
    assert!(
        plan.iter()
            .all(|c| (c.row_width(sphspline::gpu::WORKGROUP_SIZE) as usize) < c.count),
        "{plan:?}"
    );
    let cpu = cpu::evaluate_averages(&batch, &Iteration::default());
    for algorithm in [Algorithm::A1, Algorithm::A2] {
        gpu.set_chunk_limits(limits);
        gpu.set_poison_output(false);
        let one = gpu
            .evaluate_averages(
                &batch,
                &GpuParams {
                    algorithm,
                    ..params
                },
            )
            .unwrap();
        gpu.set_chunk_limits(small);
        gpu.set_poison_output(true);
        let chunked = gpu
            .evaluate_averages(
                &batch,
                &GpuParams {
                    algorithm,
                    ..params
                },
            )
            .unwrap();
        assert_eq!(
            chunked, one,
            "{algorithm:?}: chunked averages differ from the single-chunk ones"
        );
        let c = compare(&one, &cpu);
        assert_eq!(c.cpu_decided, 0, "{algorithm:?}");
        assert!(c.max_error <= 1e-6, "{algorithm:?}: {:e}", c.max_error);
    }
}

#[test]
fn gpu_explicit_parameters_reach_the_gpu_at_full_precision() {
    // Curves on domains near t = 1000, where an f32 parameter is off by up
    // to 3e-5, sampled at f64 parameters that f32 cannot hold (random ones,
    // and ones 1e-9 either side of knots, which f32 would put on the same
    // side): the GPU must match the CPU to its usual 1e-6 rad. The same
    // parameters rounded to f32 move the CPU's own samples by far more, so
    // a GPU that rounded t would fail.
    let Some(gpu) = engine_for_tests() else {
        return;
    };
    let mut rng = StdRng::seed_from_u64(16);
    let mut batch = CurveBatch::new();
    while batch.curves.len() < 200 {
        let dim = if rng.random_bool(0.5) { 3 } else { 4 };
        let n = rng.random_range(4..=12);
        let k = rng.random_range(1..=3.min(n - 1));
        let pts = cap(&mut rng, dim, n, std::f64::consts::FRAC_PI_4);
        let mut u = knots(&mut rng, n, k);
        let lo = u[k];
        let hi = u[n];
        // Onto [1000, 1002], keeping the shape.
        u.iter_mut()
            .for_each(|x| *x = 1000.0 + 2.0 * (*x - lo) / (hi - lo));
        let _ = batch.push_curve(&pts, k, Some(u), 0);
    }
    let mut rounded = batch.clone();
    rounded.pairs.clear();
    for c in 0..batch.curves.len() as u32 {
        let (lo, hi) = batch.domain(&batch.curves[c as usize]);
        let mut ts: Vec<f64> = (0..50).map(|_| rng.random_range(lo..hi)).collect();
        let kn = batch.curve_knots(&batch.curves[c as usize]).to_vec();
        for u in kn {
            for t in [u - 1e-9, u + 1e-9] {
                if t > lo && t < hi {
                    ts.push(t);
                }
            }
        }
        for t in ts {
            if (t as f32) as f64 == t {
                continue;
            }
            batch.push_sample(c, t).unwrap();
            let tr = ((t as f32) as f64).clamp(lo, hi);
            rounded.push_sample(c, tr).unwrap();
        }
    }
    assert!(batch.len() > 10_000, "{} samples", batch.len());
    let out = gpu.evaluate_curves(&batch, &GpuParams::default()).unwrap();
    let cpu = cpu::evaluate_curves(&batch, &Iteration::default());
    let c = compare(&out, &cpu);
    let shifted = compare(&cpu::evaluate_curves(&rounded, &Iteration::default()), &cpu);
    println!(
        "explicit t near 1000: {} samples, GPU max error {:.3e} rad, {} decided on the CPU; \
         f32-rounded t would move samples by up to {:.3e} rad",
        batch.len(),
        c.max_error,
        c.cpu_decided,
        shifted.max_error
    );
    assert!(
        shifted.max_error > 1e-5,
        "test construction: rounding t to f32 moves samples by only {:e}",
        shifted.max_error
    );
    assert_eq!(c.cpu_decided, 0);
    assert!(
        c.max_error <= 1e-6,
        "max error {:e} at sample {} ({:?})",
        c.max_error,
        c.worst,
        batch.sample(c.worst)
    );
}

#[test]
fn gpu_reports_ill_posed_and_not_converged() {
    let Some(mut gpu) = engine_for_tests() else {
        return;
    };
    gpu.set_poison_output(true);
    let mut b = CurveBatch::new();
    // An antipodal pair in one span: every interior sample is ill-posed
    // (at t = 0.5 the two weights are equal and the mean is zero).
    b.push_curve(&[[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]], 1, None, 11)
        .unwrap();
    // A cubic whose middle control points are antipodal.
    b.push_curve(
        &[
            [0.0, 1.0, 0.0, 0.0],
            [1.0, 0.0, 0.0, 0.0],
            [-1.0, 0.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
        ],
        3,
        None,
        9,
    )
    .unwrap();
    // Well posed, but the cheap test fails (points up to 170 degrees apart):
    // decided on the CPU, converged.
    let wide: Vec<[f64; 3]> = [0.0f64, 85.0, 170.0]
        .iter()
        .map(|d| {
            let a = d.to_radians();
            [a.cos(), a.sin(), 0.0]
        })
        .collect();
    b.push_curve(&wide, 2, None, 5).unwrap();
    b.push_sample(0, 0.5).unwrap();
    let out = gpu.evaluate_curves(&b, &GpuParams::default()).unwrap();
    let cpu = cpu::evaluate_curves(&b, &Iteration::default());
    let c = compare(&out, &cpu);
    assert!(c.max_error <= 1e-6, "{:e}", c.max_error);
    let st = &out.status;
    // The GPU never decides a sample ill posed itself: it hands every one
    // to the CPU, and those of the wide curve (20..25) that fail its cheap
    // test; nothing else.
    for (i, &status) in st.iter().enumerate() {
        let by_cpu = out.cpu_decided.contains(&i);
        if status == Status::IllPosed {
            assert!(by_cpu, "ill-posed sample {i} not decided on the CPU");
        } else if by_cpu {
            assert!((20..25).contains(&i), "sample {i} decided on the CPU");
        }
    }
    assert!(c.cpu_decided > 17, "{}", c.cpu_decided);
    assert_eq!(st[0], Status::Converged);
    assert!(st[1..10].iter().all(|&s| s == Status::IllPosed), "{st:?}");
    assert_eq!(st[10], Status::Converged);
    assert!(st[12..19].iter().all(|&s| s == Status::IllPosed), "{st:?}");
    assert!(st[20..25].iter().all(|&s| s == Status::Converged), "{st:?}");
    assert_eq!(st[25], Status::IllPosed);

    // One iteration cannot converge on spread points.
    let batch = random_batch(3, 50, 10, 0);
    let p = GpuParams {
        max_iterations: 1,
        ..GpuParams::default()
    };
    // A1: one step from the same start as a cold CPU A1 step (the CPU engine
    // warm-starts from converged neighbours, evaluate_sample does not).
    let out = gpu
        .evaluate_curves(
            &batch,
            &GpuParams {
                algorithm: Algorithm::A1,
                ..p
            },
        )
        .unwrap();
    let one_step = Iteration {
        algorithm: Algorithm::A1,
        max_iterations: 1,
        ..Iteration::default()
    };
    let mut not_converged = 0;
    for (i, (point, status, _)) in (0..batch.len())
        .map(|i| cpu::evaluate_sample(&batch, i, None, &one_step))
        .enumerate()
    {
        if out.status[i] == Status::NotConverged {
            not_converged += 1;
            assert_eq!(out.iterations[i], 1);
            assert_eq!(status, Status::NotConverged, "sample {i}");
            // One A1 step from the same start: the same point to f32 accuracy.
            assert!(angle(&out.points[i], &point) < 1e-6, "sample {i}");
        } else {
            // Samples that start at the answer (a single point of non-zero
            // weight) converge at once, and a few whose start is within the
            // f32 tolerance after one step (the CPU's f64 tolerance is tighter).
            assert_eq!(
                out.status[i],
                Status::Converged,
                "sample {i}: {:?}",
                batch.sample(i)
            );
            assert!(out.iterations[i] <= 1);
            if out.iterations[i] == 0 {
                assert_eq!(status, Status::Converged, "sample {i}");
            }
        }
    }
    assert!(
        not_converged > batch.len() / 2,
        "{not_converged} of {}",
        batch.len()
    );
    // A2: one Newton step (plus the A1 retry where it overshoots) already
    // reaches 1e-7 from the Euclidean mean on most samples (measured: 422 of
    // 486); the others stop at the cap.
    let out = gpu
        .evaluate_curves(
            &batch,
            &GpuParams {
                algorithm: Algorithm::A2,
                ..p
            },
        )
        .unwrap();
    for i in 0..batch.len() {
        match out.status[i] {
            Status::NotConverged => assert!((1..=2).contains(&out.iterations[i])),
            s => assert_eq!(s, Status::Converged),
        }
    }
    let not_converged = out
        .status
        .iter()
        .filter(|&&s| s == Status::NotConverged)
        .count();
    assert!(
        not_converged > batch.len() / 20,
        "{not_converged} of {}",
        batch.len()
    );
}

#[test]
fn gpu_explicit_pairs_match_cpu() {
    let Some(gpu) = engine_for_tests() else {
        return;
    };
    // Curves without evenly spaced samples, sampled only through pairs.
    let mut batch = random_batch(4, 300, 0, 20_000);
    assert_eq!(batch.even_len(), 0);
    // Curve ends, exactly.
    for c in 0..10 {
        let (lo, hi) = batch.domain(&batch.curves[c]);
        for t in [lo, hi] {
            if (t as f32) as f64 == t {
                batch.push_sample(c as u32, t).unwrap();
            }
        }
    }
    let out = gpu.evaluate_curves(&batch, &GpuParams::default()).unwrap();
    let cpu = cpu::evaluate_curves(&batch, &Iteration::default());
    let c = compare(&out, &cpu);
    assert_eq!(c.cpu_decided, 0);
    println!(
        "pairs: {} samples, max error {:.3e}",
        batch.len(),
        c.max_error
    );
    // Measured on lavapipe: 1.90e-7 rad. Target: 1e-6 rad.
    assert!(
        c.max_error <= 1e-6,
        "max error {:e} at sample {}",
        c.max_error,
        c.worst
    );
}

#[test]
fn gpu_averages_match_cpu() {
    let Some(mut gpu) = engine_for_tests() else {
        return;
    };
    gpu.set_poison_output(true);
    let mut rng = StdRng::seed_from_u64(5);
    let mut batch = AverageBatch::new();
    for _ in 0..5000 {
        let dim = if rng.random_bool(0.5) { 3 } else { 4 };
        let n = rng.random_range(1..=20);
        let pts = cap(&mut rng, dim, n, std::f64::consts::FRAC_PI_4);
        let mut w: Vec<f64> = (0..n).map(|_| rng.random_range(0.0..1.0)).collect();
        if n > 2 {
            w[0] = 0.0;
        }
        batch.push(&pts, &w).unwrap();
    }
    // Ill-posed: an antipodal pair; well posed but beyond the cheap test.
    batch
        .push(&[[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]], &[1.0, 2.0])
        .unwrap();
    batch
        .push(
            &[[1.0, 0.0, 0.0], [-0.98, 0.2, 0.0], [0.0, 1.0, 0.0]],
            &[1.0, 1.0, 0.1],
        )
        .unwrap();
    // A zero weight on an antipodal point does not count.
    batch
        .push(
            &[
                [0.0, 1.0, 0.0, 0.0],
                [0.0, -1.0, 0.0, 0.0],
                [0.6, 0.8, 0.0, 0.0],
            ],
            &[1.0, 0.0, 1.0],
        )
        .unwrap();
    for algorithm in [Algorithm::A1, Algorithm::A2] {
        let out = gpu
            .evaluate_averages(
                &batch,
                &GpuParams {
                    algorithm,
                    ..GpuParams::default()
                },
            )
            .unwrap();
        let cpu = cpu::evaluate_averages(&batch, &Iteration::default());
        let c = compare(&out, &cpu);
        // Only the ill-posed pair, which the kernel leaves undecided, goes
        // to the CPU; every other set is the GPU's own answer.
        let n = batch.len();
        assert_eq!(out.cpu_decided, vec![n - 3], "{algorithm:?}");
        println!(
            "averages {algorithm:?}: max error {:.3e}, {:.2} iterations",
            c.max_error, c.mean_iterations
        );
        // Measured on lavapipe: A1 1.63e-7 rad, A2 1.62e-7 rad (3.63 and 1.25
        // iterations per set). Target: 1e-6 rad.
        assert!(
            c.max_error <= 1e-6,
            "max error {:e} at set {}",
            c.max_error,
            c.worst
        );
        let n = batch.len();
        assert_eq!(
            &out.status[n - 3..],
            &[Status::IllPosed, Status::Converged, Status::Converged]
        );
    }
}

#[test]
fn gpu_rejects_what_it_cannot_do() {
    let Some(mut gpu) = engine_for_tests() else {
        return;
    };
    let pts: Vec<[f64; 3]> = (0..20).map(|i| [1.0, i as f64 * 0.01, 0.0]).collect();
    let mut b = CurveBatch::new();
    b.push_curve(&pts, 16, None, 3).unwrap();
    let e = gpu.evaluate_curves(&b, &GpuParams::default()).unwrap_err();
    assert!(matches!(e, sphspline::Error::InvalidParameter(_)), "{e}");
    // Degree 15 is the most the kernel takes.
    let mut b = CurveBatch::new();
    b.push_curve(&pts, 15, None, 7).unwrap();
    let out = gpu.evaluate_curves(&b, &GpuParams::default()).unwrap();
    let c = compare(&out, &cpu::evaluate_curves(&b, &Iteration::default()));
    assert!(c.max_error <= 1e-6, "{:e}", c.max_error);
    // An input array larger than one binding allows.
    gpu.set_chunk_limits(ChunkLimits {
        max_input_bytes: 1000,
        ..gpu.chunk_limits()
    });
    let e = gpu.evaluate_curves(&b, &GpuParams::default()).unwrap_err();
    assert!(
        matches!(&e, sphspline::Error::BatchTooLarge(m) if m.contains("knots") || m.contains("control points")),
        "{e}"
    );
    let bad = GpuParams {
        max_iterations: 0,
        ..GpuParams::default()
    };
    assert!(matches!(
        gpu.evaluate_curves(&b, &bad),
        Err(sphspline::Error::InvalidParameter(_))
    ));
    // Empty batches need no device work.
    assert!(gpu
        .evaluate_curves(&CurveBatch::new(), &GpuParams::default())
        .unwrap()
        .is_empty());
    assert!(gpu
        .evaluate_averages(&AverageBatch::new(), &GpuParams::default())
        .unwrap()
        .is_empty());
}

#[test]
fn gpu_engine_describes_its_adapter() {
    let Some(gpu) = engine_for_tests() else {
        return;
    };
    let info = gpu.adapter_info();
    assert!(!info.name.is_empty());
    assert!(gpu.limits().max_compute_workgroups_per_dimension >= 1);
    let _ = gpu.features();
    let names: Vec<String> = sphspline::gpu::enumerate_adapters()
        .into_iter()
        .map(|a| a.get_info().name)
        .collect();
    assert!(names.contains(&info.name), "{names:?} lacks {}", info.name);
    let _: &GpuEngine = &gpu;
}

/// Runs `atan2_poly`, `sincos_poly` and `cos_sinc` of `shaders/math.wgsl` on
/// the device for every `(x, y)` input: returns
/// `(atan2(y, x), sin x, cos x, sin|x| / |x|)` per input.
fn run_math(gpu: &GpuEngine, inputs: &[[f32; 2]]) -> Vec<[f32; 4]> {
    let source = format!(
        "{}\n{}",
        sphspline::gpu::MATH_SHADER,
        r#"
@group(0) @binding(0) var<storage, read> inputs: array<vec2<f32>>;
@group(0) @binding(1) var<storage, read_write> outputs: array<vec4<f32>>;
@compute @workgroup_size(64)
fn math_main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if i >= arrayLength(&inputs) { return; }
    let v = inputs[i];
    let sc = sincos_poly(v.x);
    outputs[i] = vec4<f32>(atan2_poly(v.y, v.x), sc.x, sc.y, cos_sinc(abs(v.x)).y);
}
"#
    );
    let out = run_wgsl(gpu, source, bytemuck::cast_slice(inputs), inputs.len(), 16);
    bytemuck::pod_collect_to_vec(&out)
}

/// Runs `source`'s `math_main` over `count` inputs (binding 0) and returns
/// binding 1, `out_stride` bytes per input.
fn run_wgsl(
    gpu: &GpuEngine,
    source: String,
    inputs: &[u8],
    count: usize,
    out_stride: usize,
) -> Vec<u8> {
    use wgpu::util::DeviceExt;
    let (device, queue) = (gpu.device(), gpu.queue());
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("math test"),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    });
    let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some("math test"),
        layout: None,
        module: &module,
        entry_point: Some("math_main"),
        compilation_options: Default::default(),
        cache: None,
    });
    let input = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("math inputs"),
        contents: inputs,
        usage: wgpu::BufferUsages::STORAGE,
    });
    let size = (count * out_stride) as u64;
    let output = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("math outputs"),
        size,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    });
    let staging = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("math staging"),
        size,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("math test"),
        layout: &pipeline.get_bind_group_layout(0),
        entries: &[
            wgpu::BindGroupEntry {
                binding: 0,
                resource: input.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: output.as_entire_binding(),
            },
        ],
    });
    let mut encoder = device.create_command_encoder(&Default::default());
    {
        let mut pass = encoder.begin_compute_pass(&Default::default());
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &bind_group, &[]);
        pass.dispatch_workgroups(count.div_ceil(64) as u32, 1, 1);
    }
    encoder.copy_buffer_to_buffer(&output, 0, &staging, 0, size);
    queue.submit([encoder.finish()]);
    staging
        .slice(..)
        .map_async(wgpu::MapMode::Read, |r| r.unwrap());
    device
        .poll(wgpu::PollType::Wait {
            submission_index: None,
            timeout: Some(std::time::Duration::from_secs(60)),
        })
        .unwrap();
    let out = staging.slice(..).get_mapped_range().unwrap().to_vec();
    staging.unmap();
    out
}

/// Distance in units in the last place between two f64 of the same sign
/// (or zero).
fn ulps(a: f64, b: f64) -> u64 {
    if a == b {
        return 0;
    }
    if a.signum() != b.signum() {
        return u64::MAX;
    }
    (a.abs().to_bits() as i64 - b.abs().to_bits() as i64).unsigned_abs()
}

/// The crate's own f64 `atan2`, `sin`, `cos` and `sin(x)/x` in WGSL
/// (shaders/math64.wgsl) against Rust's (correctly rounded or within an ulp
/// on glibc) to within 2 ulp, over the ranges the f64 polish uses: `atan2`
/// of (|r|, p.q) for every angle in [0, pi] (and both signs of y), with
/// |r| down to 1e-12 (clusters); sin, cos, sinc on [-pi/4, pi/4], densely
/// near 0 where the polish steps lie (at most 1e-3).
#[test]
fn gpu_f64_math_functions_are_accurate() {
    let Some(gpu) = engine_for_tests() else {
        return;
    };
    if !gpu.supports_f64() {
        assert!(
            std::env::var("CI").map_or(true, |v| v.is_empty()),
            "CI is set but the adapter has no SHADER_F64 (lavapipe has)"
        );
        eprintln!("skipping: the adapter has no SHADER_F64");
        return;
    }
    let source = format!(
        "{}\n{}",
        sphspline::gpu::MATH64_SHADER,
        r#"
@group(0) @binding(0) var<storage, read> inputs: array<vec2<f64>>;
@group(0) @binding(1) var<storage, read_write> outputs: array<vec4<f64>>;
@compute @workgroup_size(64)
fn math_main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if i >= arrayLength(&inputs) { return; }
    let v = inputs[i];
    outputs[i] = vec4<f64>(atan2_64(v.y, v.x), sin_kernel64(v.x), cos_kernel64(v.x), sinc_kernel64(v.x));
}
"#
    );
    let mut rng = StdRng::seed_from_u64(64);
    let mut atan_in: Vec<[f64; 2]> = Vec::new();
    for _ in 0..20_000 {
        let theta: f64 = rng.random_range(0.0..std::f64::consts::PI);
        let r: f64 = rng.random_range(0.5..2.0);
        let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
        atan_in.push([r * theta.cos(), sign * r * theta.sin()]);
        let tiny = 10f64.powf(rng.random_range(-12.0..-3.0));
        atan_in.push([rng.random_range(0.5..1.0), tiny]);
    }
    for (x, y) in [
        (1.0, 0.0),
        (0.0, 1.0),
        (-1.0, 0.0),
        (1.0, 1.0),
        (-1.0, 1.0),
        (0.0, 0.0),
    ] {
        atan_in.push([x, y]);
    }
    let quarter = std::f64::consts::FRAC_PI_4;
    let mut trig_in: Vec<f64> = (0..20_000)
        .map(|_| rng.random_range(-quarter..quarter))
        .collect();
    trig_in.extend((0..20_000).map(|_| {
        let x = 10f64.powf(rng.random_range(-12.0..-3.0));
        if rng.random_bool(0.5) {
            x
        } else {
            -x
        }
    }));
    trig_in.extend([0.0, quarter, -quarter, 1e-3]);
    // atan2(y, x) of each (x, y) (the trig columns are ignored here).
    let out: Vec<[f64; 4]> = bytemuck::pod_collect_to_vec(&run_wgsl(
        &gpu,
        source.clone(),
        bytemuck::cast_slice(&atan_in),
        atan_in.len(),
        32,
    ));
    let mut worst = 0;
    for (i, &[x, y]) in atan_in.iter().enumerate() {
        let (got, want) = (out[i][0], y.atan2(x));
        let u = ulps(got, want);
        assert!(
            u <= 2,
            "atan2({y:e}, {x:e}) = {got:e}, Rust {want:e}: {u} ulp"
        );
        worst = worst.max(u);
    }
    println!("atan2: at most {worst} ulp over {} inputs", atan_in.len());
    let trig_inputs: Vec<[f64; 2]> = trig_in.iter().map(|&x| [x, 1.0]).collect();
    let out: Vec<[f64; 4]> = bytemuck::pod_collect_to_vec(&run_wgsl(
        &gpu,
        source,
        bytemuck::cast_slice(&trig_inputs),
        trig_inputs.len(),
        32,
    ));
    let (mut ws, mut wc, mut wq) = (0, 0, 0);
    for (i, &x) in trig_in.iter().enumerate() {
        let [_, s, c, q] = out[i];
        let (us, uc) = (ulps(s, x.sin()), ulps(c, x.cos()));
        let sinc = if x == 0.0 { 1.0 } else { x.sin() / x };
        // Rust's sin(x)/x is itself rounded twice: allow its half ulp.
        let uq = ulps(q, sinc);
        assert!(us <= 2, "sin({x:e}) = {s:e}, Rust {:e}: {us} ulp", x.sin());
        assert!(uc <= 2, "cos({x:e}) = {c:e}, Rust {:e}: {uc} ulp", x.cos());
        assert!(uq <= 2, "sinc({x:e}) = {q:e}, Rust {sinc:e}: {uq} ulp");
        (ws, wc, wq) = (ws.max(us), wc.max(uc), wq.max(uq));
    }
    println!(
        "sin {ws}, cos {wc}, sin(x)/x {wq} ulp at most over {} inputs",
        trig_in.len()
    );
}

#[test]
fn gpu_math_functions_are_accurate() {
    let Some(gpu) = engine_for_tests() else {
        return;
    };
    let mut rng = StdRng::seed_from_u64(6);
    let n = 1 << 18;
    let mut inputs: Vec<[f32; 2]> = (0..n)
        .map(|i| {
            // x over [-pi, pi] (the exponential map needs [0, pi]), y of any
            // sign and size: atan2 in every quadrant and octant.
            let x = -std::f64::consts::PI + 2.0 * std::f64::consts::PI * i as f64 / (n - 1) as f64;
            let y = rng.random_range(-2.0..2.0) * 10f64.powi(rng.random_range(-6..=1));
            [x as f32, y as f32]
        })
        .collect();
    // Small angles: sin(x)/x near 0, atan2(s, c) for nearby points.
    inputs.extend((0..4096).map(|i| [(i as f64 * 1e-7) as f32, (i as f64 * 1e-9) as f32]));
    let out = run_math(&gpu, &inputs);
    let (mut atan_abs, mut atan_rel, mut sincos_abs, mut sinc_rel) =
        (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for (v, o) in inputs.iter().zip(&out) {
        let (x, y) = (v[0] as f64, v[1] as f64);
        let a = y.atan2(x);
        atan_abs = atan_abs.max((o[0] as f64 - a).abs());
        if a != 0.0 {
            atan_rel = atan_rel.max(((o[0] as f64 - a) / a).abs());
        }
        sincos_abs = sincos_abs
            .max((o[1] as f64 - x.sin()).abs())
            .max((o[2] as f64 - x.cos()).abs());
        // sin(x)/x relative to itself where it is not small; near pi, where
        // it tends to 0, what the exponential map needs is |x| sin(x)/x =
        // sin|x| to the absolute accuracy of sin.
        let ax = x.abs();
        let sinc = if ax == 0.0 { 1.0 } else { ax.sin() / ax };
        if ax <= std::f64::consts::FRAC_PI_2 {
            sinc_rel = sinc_rel.max(((o[3] as f64 - sinc) / sinc).abs());
        }
        sincos_abs = sincos_abs.max((o[3] as f64 * ax - ax.sin()).abs());
    }
    let ulp = f32::EPSILON as f64 / 2.0; // 2^-24, half an ulp at 1
    println!(
        "atan2: {atan_abs:.2e} abs, {:.2} x 2^-24 rel; sin/cos (and |x| sin(x)/x): {sincos_abs:.2e} abs; \
         sin(x)/x on [0, pi/2]: {:.2} x 2^-24 rel",
        atan_rel / ulp,
        sinc_rel / ulp
    );
    // Measured on lavapipe: atan2 2.6e-7 abs (one ulp of pi, near pi) and
    // 2.5 x 2^-24 relative; sin, cos and |x| sin(x)/x 1.3e-7 abs; sin(x)/x
    // 2.9 x 2^-24 relative on [0, pi/2].
    assert!(
        atan_abs <= 3e-7 && atan_rel <= 6.0 * ulp,
        "atan2: {atan_abs:e} abs, {atan_rel:e} rel"
    );
    assert!(sincos_abs <= 2e-7, "sin/cos: {sincos_abs:e}");
    assert!(sinc_rel <= 6.0 * ulp, "sin(x)/x: {sinc_rel:e}");
}

/// Throughput on the benchmark case of the issue: 10^6 samples of cubic
/// curves with 12 control points on S^3 (1000 curves x 1000 samples).
/// Run with `cargo test --release --test engine -- --ignored --nocapture gpu::`.
///
/// See `gpu_throughput_probe_issue_batches` for the figures on the issue's
/// batches (`sphspline::random::curve_batch`).
#[test]
#[ignore = "benchmark; run in --release"]
fn gpu_throughput_cubic_s3() {
    let Some(gpu) = engine_for_tests() else {
        return;
    };
    let mut rng = StdRng::seed_from_u64(7);
    let mut batch = CurveBatch::new();
    for _ in 0..1000 {
        let pts = cap(&mut rng, 4, 12, std::f64::consts::FRAC_PI_4);
        batch.push_curve(&pts, 3, None, 1000).unwrap();
    }
    let start = std::time::Instant::now();
    let cpu = cpu::evaluate_curves(&batch, &Iteration::default());
    let cpu_time = start.elapsed();
    println!("adapter: {}", gpu.adapter_info().name);
    println!(
        "CPU engine (f64, A2): {cpu_time:?}, {:.3e} samples/s",
        batch.len() as f64 / cpu_time.as_secs_f64()
    );
    for algorithm in [Algorithm::A1, Algorithm::A2] {
        let _ = gpu
            .evaluate_curves(
                &batch,
                &GpuParams {
                    algorithm,
                    ..GpuParams::default()
                },
            )
            .unwrap(); // warm-up
        let mut out = BatchOutput::default();
        let start = std::time::Instant::now();
        let t = gpu
            .evaluate_curves_streaming(
                &batch,
                &GpuParams {
                    algorithm,
                    ..GpuParams::default()
                },
                &mut |_, part| {
                    out.points.extend_from_slice(&part.points);
                    out.status.extend_from_slice(&part.status);
                    out.iterations.extend_from_slice(&part.iterations);
                    Ok(())
                },
            )
            .unwrap();
        let wall = start.elapsed();
        let c = compare(&out, &cpu);
        println!(
            "GPU {algorithm:?}: {wall:?} total ({:.3e} samples/s; upload {:?}, compute {:?} = {:.3e} samples/s, \
             readback {:?}, {} chunks), {:.2} iterations per sample, max error {:.2e} rad",
            batch.len() as f64 / wall.as_secs_f64(),
            t.upload,
            t.compute,
            batch.len() as f64 / t.compute.as_secs_f64(),
            t.readback,
            t.chunks,
            c.mean_iterations,
            c.max_error
        );
        assert!(c.max_error <= 1e-6);
    }
}

#[test]
fn gpu_failures_are_errors_not_panics() {
    let Some(gpu) = engine_for_tests() else {
        return;
    };
    // An adapter that does not exist.
    let e = GpuEngine::with_adapter_name("no such adapter, surely").unwrap_err();
    assert!(
        matches!(&e, sphspline::Error::NoAdapter(m) if m.contains(&gpu.adapter_info().name)),
        "{e}"
    );
    let batch = random_batch(8, 200, 500, 0);
    // A wait that cannot finish in time.
    let Some(mut impatient) = engine_for_tests() else {
        return;
    };
    impatient.set_timeout(std::time::Duration::from_nanos(1));
    let e = impatient
        .evaluate_curves(&batch, &GpuParams::default())
        .unwrap_err();
    assert!(
        matches!(&e, sphspline::Error::Gpu(m) if m.contains("did not finish")),
        "{e}"
    );
    // A lost device.
    let Some(lost) = engine_for_tests() else {
        return;
    };
    lost.device().destroy();
    let e = lost
        .evaluate_curves(&batch, &GpuParams::default())
        .unwrap_err();
    assert!(matches!(e, sphspline::Error::Gpu(_)), "{e}");
    let e = lost.evaluate_averages(&AverageBatch::new(), &GpuParams::default());
    assert!(e.is_ok(), "an empty batch needs no device");
}

/// Throughput on the issue's batches: `sphspline::random::curve_batch(seed,
/// dim, 1000, 12, 3, 1000)` on S^3 and S^2, CPU engine and GPU engine (A2
/// and A1) in one run, best of `SPHSPLINE_PROBE_RUNS` (default 3) runs each,
/// with the upload / compute / read-back split of the best GPU run.
/// Run with `cargo test --release --test engine -- --ignored --nocapture probe`.
///
/// Measured on lavapipe (llvmpipe, LLVM 15, Mesa 22.3, this 2-core machine
/// shared with other jobs), A2, end to end: S^3 1.0e7 to 1.08e7 samples/s
/// (3.8x to 3.9x the CPU engine in the same run), S^2 1.55e7 to 1.6e7
/// (4.3x to 4.6x); compute alone 55 to 85 ms per 10^6 samples, upload
/// under 1 ms, read-back 8 to 30 ms. Before the kernel rework: 3.3e6 to
/// 4.5e6 samples/s (1.2x to 1.4x).
#[test]
#[ignore = "benchmark; run in --release"]
fn gpu_throughput_probe_issue_batches() {
    let Some(gpu) = engine_for_tests() else {
        return;
    };
    let runs: usize = std::env::var("SPHSPLINE_PROBE_RUNS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3);
    println!("adapter: {}", gpu.adapter_info().name);
    for dim in [4usize, 3] {
        let batch =
            sphspline::random::curve_batch(2024 + dim as u64, dim, 1000, 12, 3, 1000).unwrap();
        let n = batch.len() as f64;
        let mut cpu_best = f64::INFINITY;
        let mut cpu = BatchOutput::default();
        for _ in 0..runs {
            let start = std::time::Instant::now();
            cpu = cpu::evaluate_curves(&batch, &Iteration::default());
            cpu_best = cpu_best.min(start.elapsed().as_secs_f64());
        }
        println!("S{} CPU (f64, A2): {:.3e} samples/s", dim - 1, n / cpu_best);
        for algorithm in [Algorithm::A2, Algorithm::A1] {
            let _ = gpu
                .evaluate_curves(
                    &batch,
                    &GpuParams {
                        algorithm,
                        ..GpuParams::default()
                    },
                )
                .unwrap(); // warm-up
                           // End to end: the best of `runs` calls of `evaluate_curves`; the
                           // split: the streaming run (sink doing nothing) of least compute.
            let mut wall = f64::INFINITY;
            let mut out = BatchOutput::default();
            let mut t = sphspline::gpu::GpuTimings::default();
            for _ in 0..runs {
                let start = std::time::Instant::now();
                out = gpu
                    .evaluate_curves(
                        &batch,
                        &GpuParams {
                            algorithm,
                            ..GpuParams::default()
                        },
                    )
                    .unwrap();
                wall = wall.min(start.elapsed().as_secs_f64());
                let ti = gpu
                    .evaluate_curves_streaming(
                        &batch,
                        &GpuParams {
                            algorithm,
                            ..GpuParams::default()
                        },
                        &mut |_, _| Ok(()),
                    )
                    .unwrap();
                if t.chunks == 0 || ti.compute < t.compute {
                    t = ti;
                }
            }
            let c = compare(&out, &cpu);
            println!(
                "S{} GPU {algorithm:?}: {:.3e} samples/s ({:.2}x CPU); upload {:?}, compute {:?} \
                 ({:.3e} samples/s), readback {:?}; {:.2} iterations/sample, max error {:.2e} rad",
                dim - 1,
                n / wall,
                cpu_best / wall,
                t.upload,
                t.compute,
                n / t.compute.as_secs_f64(),
                t.readback,
                c.mean_iterations,
                c.max_error
            );
            assert!(c.max_error <= 1e-6);
        }
    }
}

/// Issue 14 item 6: knots beyond the f32 range (1e39 gave samples 0.14 rad
/// off with exit 0). `Backend::Gpu` refuses them naming the curve and the
/// knot; `Backend::Auto` hands the batch to the CPU and says why; the CPU's
/// answer is the curve's, as the same curve with knots shifted to 0 shows
/// (a B-spline depends on knot differences only).
#[test]
fn gpu_refuses_or_hands_over_what_f32_cannot_represent() {
    if engine_for_tests().is_none() {
        return;
    }
    use sphspline::{Backend, Engine, UsedBackend};
    let pts: Vec<[f64; 3]> = (0..5)
        .map(|i| [1.0, i as f64 * 0.4, (i as f64 * 0.7).sin()])
        .collect();
    let knots = |base: f64, unit: f64| -> Vec<f64> {
        [0.0, 0.0, 0.0, 1.0, 2.0, 3.0, 3.0, 3.0]
            .iter()
            .map(|x| base + x * unit)
            .collect()
    };
    let batch = |k: &[f64]| {
        let mut b = CurveBatch::new();
        b.push_curve(&pts, 2, Some(k.to_vec()), 17).unwrap();
        b
    };
    let huge = batch(&knots(1e39, 1e39));
    let gpu = Engine::new(Backend::Gpu).unwrap();
    let e = gpu
        .evaluate_curves(&huge, &Iteration::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("curve 0, knot 3") && e.contains("f32 range"),
        "{e}"
    );
    let auto = Engine::new(Policy {
        auto_gpu_min_work: 0,
        ..Policy::default()
    })
    .unwrap();
    let out = auto.evaluate_curves(&huge, &Iteration::default()).unwrap();
    out.check().unwrap();
    assert_eq!(out.backend(), UsedBackend::Cpu);
    let why = out.handoff().expect("a reason");
    assert!(why.contains("f32 range"), "{why}");
    // The same curve with ordinary knots, on the GPU.
    let plain = auto
        .evaluate_curves(&batch(&knots(0.0, 1.0)), &Iteration::default())
        .unwrap();
    assert_eq!(plain.backend(), UsedBackend::Gpu);
    let c = compare(&plain, &out);
    assert!(c.max_error < 1e-6, "{:e}", c.max_error);
}

/// The `f64` polish's stated bound (radians from the CPU engine's answer,
/// README). Measured 2026-12-25 on lavapipe: at most 5.4e-16 over the sweep
/// of `gpu_sweep_over_magnitudes_spreads_sizes_and_degrees` (about 2.4e5
/// samples, control points up to 160 degrees apart, knots offset to 1e15)
/// and 3.8e-16 on the batches of `gpu_f64_precision_matches_cpu`. Both
/// engines stop once `|g| <= tolerance` (`1e-15` by default) with a Newton
/// step below a quarter of it, so their answers lie within about
/// `tolerance / lambda_min(H)` of each other.
const POLISH_BOUND: f64 = 1e-15;

/// `out` (Precision::F64) was polished on the GPU: no sample decided on the
/// CPU, every converged sample compared, and the polish ran: more
/// iterations than the `f32` stage alone (`f32_out`, the same batch) and
/// points that are not `f32` values (a polish that wrote nothing would leave
/// the `f32` points).
fn assert_polished(out: &BatchOutput, f32_out: &BatchOutput, c: &Comparison, what: &str) {
    assert_eq!(c.cpu_decided, 0, "{what}: samples decided on the CPU");
    let converged = out
        .status
        .iter()
        .filter(|&&s| s == Status::Converged)
        .count();
    assert!(
        converged > 0 && c.compared == converged,
        "{what}: {} of {converged} compared",
        c.compared
    );
    let total = |o: &BatchOutput| o.iterations.iter().map(|&n| n as u64).sum::<u64>();
    assert!(
        total(out) > total(f32_out),
        "{what}: {} iterations with the polish, {} without",
        total(out),
        total(f32_out)
    );
    let wide = out
        .points
        .iter()
        .filter(|p| p.iter().any(|&x| (x as f32) as f64 != x))
        .count();
    assert!(
        wide * 10 >= converged * 9,
        "{what}: only {wide} of {converged} points carry more than f32"
    );
}

/// Precision::F64 (issue 13): the f32 answer polished in f64 on the GPU is
/// within [`POLISH_BOUND`] of the CPU engine's f64 answer, with the same
/// statuses, on the validation batches: curves and averages with points
/// spread up to 90 degrees, and clusters down to 1e-8 rad, on S^2 and S^3,
/// A1 and A2 in the f32 stage; every sample polished on the GPU itself.
#[test]
fn gpu_f64_precision_matches_cpu() {
    let Some(mut gpu) = engine_for_tests() else {
        return;
    };
    let p64 = GpuParams {
        precision: sphspline::Precision::F64,
        ..GpuParams::default()
    };
    if !gpu.supports_f64() {
        assert!(
            std::env::var("CI").map_or(true, |v| v.is_empty()),
            "CI is set but the adapter has no SHADER_F64 (lavapipe has)"
        );
        let e = gpu
            .evaluate_curves(&random_batch(1, 2, 3, 0), &p64)
            .unwrap_err();
        assert!(e.to_string().contains("SHADER_F64"), "{e}");
        return;
    }
    gpu.set_poison_output(true);
    let mut worst = 0.0f64;
    for (seed, radius) in [
        (11, std::f64::consts::FRAC_PI_4),
        (12, 1e-2),
        (13, 1e-5),
        (14, 1e-8),
    ] {
        let batch = random_batch_spread(seed, 400, 25, 2000, radius);
        let cpu = cpu::evaluate_curves(&batch, &Iteration::default());
        for algorithm in [Algorithm::A1, Algorithm::A2] {
            let out = gpu
                .evaluate_curves(&batch, &GpuParams { algorithm, ..p64 })
                .unwrap();
            let f32_out = gpu
                .evaluate_curves(
                    &batch,
                    &GpuParams {
                        algorithm,
                        ..GpuParams::default()
                    },
                )
                .unwrap();
            let c = compare(&out, &cpu);
            assert_polished(
                &out,
                &f32_out,
                &c,
                &format!("curves {radius:e} {algorithm:?}"),
            );
            println!(
                "f64 curves, radius {radius:e}, {algorithm:?}: {} samples, max error {:.3e} rad \
                 at {:?}, {:.2} iterations per sample",
                batch.len(),
                c.max_error,
                batch.sample(c.worst),
                c.mean_iterations
            );
            assert!(
                c.max_error <= POLISH_BOUND,
                "radius {radius:e} {algorithm:?}: max error {:e} at sample {} {:?}",
                c.max_error,
                c.worst,
                batch.sample(c.worst)
            );
            worst = worst.max(c.max_error);
        }
        let mut rng = StdRng::seed_from_u64(seed + 100);
        let mut ab = AverageBatch::new();
        for _ in 0..3000 {
            let dim = if rng.random_bool(0.5) { 3 } else { 4 };
            let n = rng.random_range(2..=12);
            let pts = cap(&mut rng, dim, n, radius);
            let w: Vec<f64> = (0..n).map(|_| rng.random_range(0.01..1.0)).collect();
            ab.push(&pts, &w).unwrap();
        }
        let cpu = cpu::evaluate_averages(&ab, &Iteration::default());
        let out = gpu
            .evaluate_averages(
                &ab,
                &GpuParams {
                    algorithm: Algorithm::A2,
                    ..p64
                },
            )
            .unwrap();
        let f32_out = gpu
            .evaluate_averages(
                &ab,
                &GpuParams {
                    algorithm: Algorithm::A2,
                    ..GpuParams::default()
                },
            )
            .unwrap();
        let c = compare(&out, &cpu);
        assert_polished(&out, &f32_out, &c, &format!("averages {radius:e}"));
        println!(
            "f64 averages, radius {radius:e}: max error {:.3e} rad, {:.2} iterations",
            c.max_error, c.mean_iterations
        );
        assert!(
            c.max_error <= POLISH_BOUND,
            "averages radius {radius:e}: {:e}",
            c.max_error
        );
        worst = worst.max(c.max_error);
    }
    println!("f64: worst {worst:.3e} rad from the CPU");
}

/// Issue 23 items 1 and 5: a sweep over the knots' magnitude (offsets to
/// 1e15, scales 1e-6 to 1e6), spreads (1e-6 rad to 80 degrees), degrees 1
/// to 7, evenly spaced and explicit samples, GPU (f32, and f64 where the
/// adapter has SHADER_F64) against the CPU: every sample within the stated
/// bound (1e-6 rad, [`POLISH_BOUND`]) or, for knot vectors `f32` cannot
/// resolve (curves 1e12 times longer than a span), refused with the reason.
/// On the old code the offsets of 1e12 were 3.1e-4 rad off and 1e15 0.277
/// rad (evenly spaced samples evaluated at the exact grid points, not at the
/// `f64` parameters the CPU evaluates and the output reports), and explicit
/// parameters at such offsets were refused. Prints the worst case of each
/// cell (BENCHMARKS.md quotes them).
#[test]
fn gpu_sweep_over_magnitudes_spreads_sizes_and_degrees() {
    let Some(mut gpu) = engine_for_tests() else {
        return;
    };
    gpu.set_poison_output(true);
    let f64_too = gpu.supports_f64();
    let p64 = GpuParams {
        precision: sphspline::Precision::F64,
        ..GpuParams::default()
    };
    let (mut worst32, mut worst64) = (0.0f64, 0.0f64);
    let mut seed = 300;
    for (offset, scale) in [
        (0.0, 1.0),
        (1e6, 1.0),
        (1e9, 1.0),
        (1.7e12, 1.0),
        (-1.7e12, 10.0),
        (1e15, 1.0),
        (0.0, 1e-6),
        (1e3, 1e6),
    ] {
        for radius in [1e-6, 1e-2, std::f64::consts::FRAC_PI_4, 1.4] {
            seed += 1;
            let shape = Shape {
                max_degree: 7,
                knots: (offset, scale),
                f32_pairs: false,
            };
            let batch = shaped_batch(seed, 150, 40, 1500, radius, shape);
            let cpu = cpu::evaluate_curves(&batch, &Iteration::default());
            let out = gpu
                .evaluate_curves(
                    &batch,
                    &GpuParams {
                        algorithm: Algorithm::A2,
                        ..GpuParams::default()
                    },
                )
                .unwrap();
            let c = compare(&out, &cpu);
            println!(
                "offset {offset:e} scale {scale:e} radius {radius:e}: {} samples, {} compared, \
                 {} decided on the CPU, f32 max {:.3e} rad",
                batch.len(),
                c.compared,
                c.cpu_decided,
                c.max_error
            );
            assert!(
                c.max_error <= 1e-6,
                "offset {offset:e} radius {radius:e}: {:e} at sample {} {:?}",
                c.max_error,
                c.worst,
                batch.sample(c.worst)
            );
            // Points within 45 degrees of a centre pass the cheap test;
            // wider ones leave the samples near its margin to the CPU.
            if radius <= std::f64::consts::FRAC_PI_4 {
                assert_eq!(c.cpu_decided, 0, "offset {offset:e} radius {radius:e}");
            }
            worst32 = worst32.max(c.max_error);
            if f64_too {
                let out = gpu
                    .evaluate_curves(
                        &batch,
                        &GpuParams {
                            algorithm: Algorithm::A2,
                            ..p64
                        },
                    )
                    .unwrap();
                let c = compare(&out, &cpu);
                println!(
                    "  f64 max {:.3e} rad, {} decided on the CPU",
                    c.max_error, c.cpu_decided
                );
                if radius <= std::f64::consts::FRAC_PI_4 {
                    assert_eq!(c.cpu_decided, 0, "offset {offset:e} radius {radius:e}");
                }
                assert!(
                    c.max_error <= POLISH_BOUND,
                    "f64 offset {offset:e} radius {radius:e}: {:e} at sample {} {:?}",
                    c.max_error,
                    c.worst,
                    batch.sample(c.worst)
                );
                worst64 = worst64.max(c.max_error);
            }
        }
    }
    println!("sweep: worst f32 {worst32:.3e} rad, worst f64 {worst64:.3e} rad");
    // What f32 cannot resolve is refused, not answered: a span of 1e-6 on a
    // curve 1e6 long.
    let pts = [[1.0, 0.0, 0.0], [0.8, 0.6, 0.0], [0.0, 1.0, 0.0]];
    let mut b = CurveBatch::new();
    b.push_curve(&pts, 1, Some(vec![0.0, 0.0, 1e-6, 1e6, 1e6]), 10)
        .unwrap();
    let e = gpu.evaluate_curves(&b, &GpuParams::default()).unwrap_err();
    assert!(e.to_string().contains("not resolved in f32"), "{e}");
}

/// Issue 23 item 2: single sets of 1e3 to 1e6 points, clustered, spread,
/// sorted in two halves, and with the origin in their hull. Sets of up to
/// `MAX_GPU_SET_POINTS` are the GPU's own answer within 1e-6 rad of the CPU;
/// larger ones are averaged on the CPU and counted as such; a hull around
/// the origin is ill-posed however large the set. On the old code a set of
/// 1e5 points was 0.095 rad off and the issue saw the 1e6-point hull get an answer (the
/// f32 sums, and llvmpipe stopping the kernel's loops after 65,535
/// iterations).
#[test]
fn gpu_large_sets_are_exact_or_decided_on_the_cpu() {
    let Some(gpu) = engine_for_tests() else {
        return;
    };
    let max = sphspline::gpu::MAX_GPU_SET_POINTS as usize;
    let mut rng = StdRng::seed_from_u64(23);
    for n in [1000, max, max + 1, 10_000, 100_000, 1_000_000] {
        let mut batch = AverageBatch::new();
        let mut kinds = Vec::new();
        for radius in [1e-4, 0.1, 1.3] {
            batch
                .push(&cap(&mut rng, 3, n, radius), &vec![1.0; n])
                .unwrap();
            kinds.push(format!("spread {radius}"));
        }
        // Two clusters 0.73 rad apart, one after the other: f32 partial
        // sums run far from the total.
        let (a, b) = (
            cap(&mut rng, 4, 1, 1e-9).remove(0),
            cap(&mut rng, 4, 1, 1e-9).remove(0),
        );
        let mut halves = vec![a.clone(); n / 2];
        halves.extend(vec![b; n - n / 2]);
        if angle(&four(&halves[0]), &four(&halves[n - 1])) < 3.0 {
            batch.push(&halves, &vec![1.0; n]).unwrap();
            kinds.push("two halves".into());
        }
        // The origin in the hull: a cluster and one point opposite it.
        let mut hull = cap(&mut rng, 3, n - 1, 0.3);
        hull.push(hull[0].iter().map(|x| -x).collect());
        batch.push(&hull, &vec![1.0; n]).unwrap();
        kinds.push("hull".into());
        let out = gpu
            .evaluate_averages(&batch, &GpuParams::default())
            .unwrap();
        let cpu = cpu::evaluate_averages(&batch, &Iteration::default());
        let c = compare(&out, &cpu);
        let sets = batch.len();
        assert_eq!(out.status[sets - 1], Status::IllPosed, "{n} points: hull");
        if n > max {
            assert_eq!(out.cpu_decided, (0..sets).collect::<Vec<_>>(), "{n} points");
        } else {
            // Only the hull (the cheap test fails) goes to the CPU.
            assert_eq!(out.cpu_decided, vec![sets - 1], "{n} points");
            assert_eq!(c.compared, sets - 1, "{n} points");
        }
        println!(
            "{n} points: {kinds:?}: {} compared, {} decided on the CPU, max error {:.3e} rad",
            c.compared, c.cpu_decided, c.max_error
        );
        assert!(
            c.max_error <= 1e-6,
            "{n} points: {:e} at set {}",
            c.max_error,
            c.worst
        );
    }
}

fn four(p: &[f64]) -> [f64; 4] {
    let mut q = [0.0; 4];
    q[..p.len()].copy_from_slice(p);
    q
}

/// Issue 23 item 2: a loop the driver cuts short is no answer. A1 on sets of
/// 1000 points 86 degrees either side of their centre needs about a hundred
/// iterations, each walking the set twice: more loop iterations than llvmpipe runs in
/// one invocation (65,535). The kernels notice the cut (`loops_cut`) and
/// leave those sets to the CPU; other drivers run them to the end. Either
/// way every set agrees with the CPU (on the old code llvmpipe returned the
/// iterate where its loops stopped).
#[test]
fn gpu_cut_loops_go_to_the_cpu() {
    let Some(gpu) = engine_for_tests() else {
        return;
    };
    let params = GpuParams {
        max_iterations: 10_000,
        ..GpuParams::default()
    };
    // Points 86 degrees either side of a centre along one direction, spread
    // a little across it: across, the Hessian's eigenvalue is about
    // theta cot theta = 0.1, so A1 gains a factor 0.9 per iteration.
    let mut rng = StdRng::seed_from_u64(231);
    let mut batch = AverageBatch::new();
    for _ in 0..8 {
        let pts: Vec<[f64; 3]> = (0..1000)
            .map(|i| {
                let side = if i % 2 == 0 { 1.55f64 } else { -1.55 };
                let v = rng.random_range(0.0..0.1);
                let p = [side.sin(), v, side.cos()];
                let n = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
                p.map(|x| x / n)
            })
            .collect();
        batch.push(&pts, &vec![1.0; 1000]).unwrap();
    }
    let out = gpu
        .evaluate_averages(
            &batch,
            &GpuParams {
                algorithm: Algorithm::A1,
                ..params
            },
        )
        .unwrap();
    let cpu = cpu::evaluate_averages(
        &batch,
        &Iteration {
            algorithm: Algorithm::A1,
            max_iterations: 10_000,
            ..Iteration::default()
        },
    );
    let c = compare(&out, &cpu);
    let llvmpipe = gpu.adapter_info().name.contains("llvmpipe");
    println!(
        "A1 on 1000-point sets: {} decided on the CPU (llvmpipe: {llvmpipe}), max error {:.3e} \
         rad, {:.1} iterations",
        c.cpu_decided, c.max_error, c.mean_iterations
    );
    if llvmpipe {
        assert_eq!(c.cpu_decided, batch.len(), "llvmpipe cuts these loops");
    }
    assert!(c.max_error <= 1e-6, "{:e} at set {}", c.max_error, c.worst);
}
