//! Short versions of the benchmarks in `benches/`, for `sphspline bench`:
//! what a user's own machine does, on every backend it has.
//!
//! Each workload runs a few times on seeded inputs ([`super::random`]) and
//! reports the median. These are quick measurements for orientation; the
//! figures in `BENCHMARKS.md` come from the criterion benchmarks.

use std::time::{Duration, Instant};

use serde::Serialize;

use sphspline::batch::AverageBatch;
use sphspline::{
    interpolate, weighted_average, Algorithm, Backend, Engine, InterpolationParams, Iteration,
    Parametrization, Result,
};

use super::random;

/// One measured workload on one backend.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BenchRow {
    /// What was run, e.g. `"curve samples, cubic, 12 control points, S^3"`.
    pub workload: String,
    /// `"cpu"` or `"gpu"`.
    pub backend: String,
    /// The adapter (GPU name and driver) or the CPU thread count.
    pub adapter: String,
    /// Items (samples, averages or curves) per run.
    pub items: usize,
    /// Items per second, from the median run.
    pub samples_per_second: f64,
    /// Microseconds per item, from the median run.
    pub microseconds_per_item: f64,
    /// Median wall time of one run, seconds.
    pub median_seconds: f64,
    /// Runs measured.
    pub runs: usize,
}

/// How long the benchmark runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BenchSize {
    /// Batches of `10^4` samples and fewer repetitions: about a second in a
    /// release build (a smoke test, not a measurement to quote).
    Tiny,
    /// Batches of `10^5` samples: about five seconds on two cores.
    Quick,
    /// Batches of `10^6` samples, as in `benches/batch.rs`: about half a
    /// minute on two cores.
    Full,
}

impl BenchSize {
    /// Lower-case name (`"tiny"`, `"quick"`, `"full"`).
    pub fn name(self) -> &'static str {
        match self {
            BenchSize::Tiny => "tiny",
            BenchSize::Quick => "quick",
            BenchSize::Full => "full",
        }
    }

    fn plan(self) -> Plan {
        match self {
            BenchSize::Tiny => Plan {
                runs: 3,
                average_reps: 1,
                interpolations: 20,
                curves: 10,
                averages: 10_000,
            },
            BenchSize::Quick => Plan {
                runs: 5,
                average_reps: 20,
                interpolations: 200,
                curves: 100,
                averages: 100_000,
            },
            BenchSize::Full => Plan {
                runs: 5,
                average_reps: 20,
                interpolations: 200,
                curves: 1000,
                averages: 1_000_000,
            },
        }
    }
}

/// How much each workload does at one [`BenchSize`].
struct Plan {
    /// Timed runs per workload (after one warm-up run).
    runs: usize,
    /// Passes over the 1000 single-average inputs per run.
    average_reps: usize,
    /// Curves interpolated per run.
    interpolations: usize,
    /// Curves of 1000 samples in each batch of curve samples.
    curves: usize,
    /// Averages in the batch of independent averages.
    averages: usize,
}

fn median(mut v: Vec<Duration>) -> Duration {
    v.sort();
    v[v.len() / 2]
}

fn row(
    workload: &str,
    backend: &str,
    adapter: &str,
    items: usize,
    times: Vec<Duration>,
) -> BenchRow {
    let runs = times.len();
    let m = median(times).as_secs_f64().max(1e-12);
    BenchRow {
        workload: workload.to_string(),
        backend: backend.to_string(),
        adapter: adapter.to_string(),
        items,
        samples_per_second: items as f64 / m,
        microseconds_per_item: m * 1e6 / items as f64,
        median_seconds: m,
        runs,
    }
}

fn time_runs(runs: usize, mut f: impl FnMut() -> Result<()>) -> Result<Vec<Duration>> {
    f()?; // warm-up: caches, pipelines, page faults
    let mut out = Vec::with_capacity(runs);
    for _ in 0..runs {
        let t0 = Instant::now();
        f()?;
        out.push(t0.elapsed());
    }
    Ok(out)
}

/// Runs every workload on the CPU and, if `gpu` is given, on the GPU;
/// `progress(row)` is called as each row is done.
pub fn run(
    size: BenchSize,
    gpu: Option<&Engine>,
    progress: &mut dyn FnMut(&BenchRow),
) -> Result<Vec<BenchRow>> {
    let plan = size.plan();
    let runs = plan.runs;
    let cpu_name = format!("CPU, {} threads", rayon::current_num_threads());
    let cpu_one = "CPU, 1 thread";
    let cpu = Engine::new(Backend::Cpu)?;
    let mut rows = Vec::new();
    let mut push = |r: BenchRow, rows: &mut Vec<BenchRow>| {
        progress(&r);
        rows.push(r);
    };

    // Seed Table 1: single averages, one thread.
    for (dim, n, alg) in [
        (3, 4, Algorithm::A2),
        (4, 4, Algorithm::A2),
        (4, 12, Algorithm::A2),
        (3, 4, Algorithm::A1),
        (4, 12, Algorithm::A1),
    ] {
        let mut rng = random::rng(7 + (dim * 100 + n) as u64);
        let inputs: Vec<(Vec<Vec<f64>>, Vec<f64>)> = (0..1000)
            .map(|_| {
                let c = random::unit(&mut rng, dim);
                (
                    random::points_around(&mut rng, &c, n, 60f64.to_radians()),
                    random::weights(&mut rng, n),
                )
            })
            .collect();
        let params = Iteration::with_algorithm(alg);
        let reps = plan.average_reps;
        let times = time_runs(runs, || {
            for _ in 0..reps {
                for (p, w) in &inputs {
                    std::hint::black_box(weighted_average(p, w, &params)?);
                }
            }
            Ok(())
        })?;
        let name = format!("one average, {n} points, S^{} ({})", dim - 1, alg.name());
        push(
            row(&name, "cpu", cpu_one, reps * inputs.len(), times),
            &mut rows,
        );
    }

    // Seed Table 2: interpolation, one thread. Our default (chordal
    // parameters, points within 60 degrees), then the authors' workload
    // (Buss's SolveTriDiagSphere): uniform parameters, so that the inner
    // points sit at the knots with weights 1/6, 2/3, 1/6, points within 55
    // degrees; our ends are clamped (the curve starts and ends at the end
    // points), theirs natural.
    for (dim, n, samples, uniform) in [
        (4usize, 12usize, 0usize, false),
        (4, 12, 256, false),
        (4, 12, 0, true),
        (3, 12, 0, true),
    ] {
        let mut rng = random::rng(11 + (dim * 100 + n) as u64);
        let angle: f64 = if uniform { 55.0 } else { 60.0 };
        let inputs: Vec<Vec<Vec<f64>>> = (0..plan.interpolations)
            .map(|_| random::path_around(&mut rng, dim, n, angle.to_radians()))
            .collect();
        let params = InterpolationParams {
            parametrization: if uniform {
                Parametrization::Uniform
            } else {
                Parametrization::Chordal
            },
            ..InterpolationParams::default()
        };
        let times = time_runs(runs, || {
            for p in &inputs {
                let it = interpolate(p, None, &params)?;
                if samples > 0 {
                    std::hint::black_box(it.curve.sample(samples, &params.average)?);
                }
            }
            Ok(())
        })?;
        let name = match (samples, uniform) {
            (0, false) => format!("interpolate {n} points, S^{}: control points", dim - 1),
            (0, true) => format!(
                "interpolate {n} points, S^{}, uniform (authors' workload): control points",
                dim - 1
            ),
            _ => format!(
                "interpolate {n} points, S^{}: with {samples} curve points",
                dim - 1
            ),
        };
        push(row(&name, "cpu", cpu_one, inputs.len(), times), &mut rows);
    }

    // Batch throughput, all cores and the GPU.
    let (curves, per) = (plan.curves, 1000);
    for dim in [4usize, 3] {
        let batch = random::curve_batch(2024 + dim as u64, dim, curves, 12, 3, per)?;
        let name = format!("curve samples, cubic, 12 control points, S^{}", dim - 1);
        let times = time_runs(runs, || {
            std::hint::black_box(cpu.evaluate_curves(&batch, &Iteration::default())?);
            Ok(())
        })?;
        push(row(&name, "cpu", &cpu_name, batch.len(), times), &mut rows);
        if let Some(g) = gpu {
            let times = time_runs(runs, || {
                std::hint::black_box(g.evaluate_curves(&batch, &Iteration::default())?);
                Ok(())
            })?;
            push(
                row(&name, "gpu", &adapter_name(g), batch.len(), times),
                &mut rows,
            );
        }
    }
    let count = plan.averages;
    let mut rng = random::rng(99);
    let mut batch = AverageBatch::new();
    for _ in 0..count {
        let c = random::unit(&mut rng, 4);
        let p = random::points_around(&mut rng, &c, 4, 60f64.to_radians());
        batch.push(&p, &random::weights(&mut rng, 4))?;
    }
    let name = "independent averages, 4 points, S^3";
    let times = time_runs(runs, || {
        std::hint::black_box(cpu.evaluate_averages(&batch, &Iteration::default())?);
        Ok(())
    })?;
    push(row(name, "cpu", &cpu_name, batch.len(), times), &mut rows);
    if let Some(g) = gpu {
        let times = time_runs(runs, || {
            std::hint::black_box(g.evaluate_averages(&batch, &Iteration::default())?);
            Ok(())
        })?;
        push(
            row(name, "gpu", &adapter_name(g), batch.len(), times),
            &mut rows,
        );
    }
    Ok(rows)
}

fn adapter_name(g: &Engine) -> String {
    g.adapter()
}
