#![allow(missing_docs)]
//! A plain driver for instruction counts (not a criterion benchmark): runs
//! one workload a fixed number of times on seeded inputs, so that
//! `valgrind --tool=callgrind target/release/deps/profile-* WORKLOAD N`
//! gives instructions per call (total over N, minus the N = 0 run).
//!
//! Workloads: `avg-s2-4`, `avg-s3-4`, `avg-s3-12` (A2, points within 60
//! degrees), `interp-s3-12`, `interp-s2-12` (default solver, chordal),
//! `interp-uniform-s3-12`, `interp-uniform-s2-12` (uniform parameters,
//! points within 55 degrees: the authors' workload), `misses-s3-12`,
//! `misses-uniform-s3-12` (the largest miss after 1 to 4 iterations, N
//! inputs, printed), `samples-s3`,
//! `samples-s2` (N cubic curves of 12 control points, 1000 samples each,
//! CPU engine).

use sphspline::cpu;
use sphspline::{interpolate, weighted_average, InterpolationParams, Iteration, Parametrization};
use std::hint::black_box;

mod support;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    // cargo bench passes `--bench`; ignore flags.
    let args: Vec<&String> = args
        .iter()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    let (Some(work), Some(n)) = (args.first(), args.get(1)) else {
        eprintln!("usage: profile WORKLOAD N");
        return;
    };
    let n: usize = n.parse().expect("N");
    if args.get(2).is_some_and(|a| a.as_str() == "time") {
        // Process CPU time (user + system, all threads) per call, from
        // /proc/self/stat in clock ticks of 10 ms: on a machine shared with
        // other jobs far steadier than wall time. 7 rounds of N calls (make
        // a round take about half a second); the median round is printed.
        let cpu = || -> f64 {
            let s = std::fs::read_to_string("/proc/self/stat").expect("/proc/self/stat");
            let f: Vec<&str> = s.rsplit(')').next().unwrap().split_whitespace().collect();
            (f[11].parse::<f64>().unwrap() + f[12].parse::<f64>().unwrap()) / 100.0
        };
        let mut rounds: Vec<f64> = (0..7)
            .map(|_| {
                let t0 = cpu();
                workload(work, n);
                cpu() - t0
            })
            .collect();
        rounds.sort_by(f64::total_cmp);
        let per = |x: f64| x / n as f64 * 1e6;
        println!(
            "{work}: median CPU time {:.3} us per call (rounds of {n}: min {:.3}, max {:.3})",
            per(rounds[3]),
            per(rounds[0]),
            per(rounds[6])
        );
        return;
    }
    workload(work, n);
}

fn workload(work: &str, n: usize) {
    let avg = |dim: usize, m: usize| {
        let mut rng = support::rng(7 + (dim * 100 + m) as u64);
        let inputs: Vec<(Vec<Vec<f64>>, Vec<f64>)> = (0..64)
            .map(|_| {
                let c = support::unit(&mut rng, dim);
                (
                    support::points_around(&mut rng, &c, m, 60f64.to_radians()),
                    support::weights(&mut rng, m),
                )
            })
            .collect();
        let params = Iteration::default();
        let mut its = 0;
        for k in 0..n {
            let (p, w) = &inputs[k % inputs.len()];
            its += black_box(weighted_average(p, w, &params).unwrap()).iterations;
        }
        eprintln!("mean iterations {}", its as f64 / n.max(1) as f64);
    };
    let interp = |dim: usize, m: usize, uniform: bool| {
        let mut rng = support::rng(11 + (dim * 100 + m) as u64);
        let angle = if uniform { 55.0 } else { 60.0 };
        let inputs: Vec<Vec<Vec<f64>>> = (0..32)
            .map(|_| support::path_around(&mut rng, dim, m, f64::to_radians(angle)))
            .collect();
        let params = InterpolationParams {
            parametrization: if uniform {
                Parametrization::Uniform
            } else {
                Parametrization::Chordal
            },
            ..Default::default()
        };
        let mut its = 0;
        for k in 0..n {
            its += black_box(interpolate(&inputs[k % inputs.len()], None, &params).unwrap())
                .iterations;
        }
        eprintln!("mean iterations {}", its as f64 / n.max(1) as f64);
    };
    // The largest miss after 1, 2, 3 solver iterations (from the
    // NoConvergence error at that cap), for the first N inputs.
    let misses = |dim: usize, m: usize, uniform: bool| {
        let mut rng = support::rng(11 + (dim * 100 + m) as u64);
        let angle = if uniform { 55.0 } else { 60.0 };
        for _ in 0..n {
            let p = support::path_around(&mut rng, dim, m, f64::to_radians(angle));
            let row: Vec<String> = (1..=4)
                .map(|cap| {
                    let params = InterpolationParams {
                        parametrization: if uniform {
                            Parametrization::Uniform
                        } else {
                            Parametrization::Chordal
                        },
                        max_iterations: cap,
                        ..Default::default()
                    };
                    match interpolate(&p, None, &params) {
                        Ok(it) => format!("done {:.1e}", it.residual),
                        Err(sphspline::Error::NoConvergence { residual, .. }) => {
                            format!("{residual:.1e}")
                        }
                        Err(e) => format!("error {e}"),
                    }
                })
                .collect();
            eprintln!("misses after 1..4 iterations: {}", row.join(", "));
        }
    };
    let samples = |dim: usize| {
        let batch = support::curve_batch(2024 + dim as u64, dim, n.max(1), 12, 3, 1000).unwrap();
        if n > 0 {
            let out = black_box(cpu::evaluate_curves(&batch, &Iteration::default()));
            let its: u64 = out.iterations.iter().map(|&i| i as u64).sum();
            eprintln!("mean iterations {}", its as f64 / batch.len() as f64);
        }
    };
    match work {
        "avg-s2-4" => avg(3, 4),
        "avg-s3-4" => avg(4, 4),
        "avg-s3-12" => avg(4, 12),
        "interp-s3-12" => interp(4, 12, false),
        "interp-s2-12" => interp(3, 12, false),
        "interp-uniform-s3-12" => interp(4, 12, true),
        "interp-uniform-s2-12" => interp(3, 12, true),
        "misses-uniform-s3-12" => misses(4, 12, true),
        "misses-s3-12" => misses(4, 12, false),
        "samples-s3" => samples(4),
        "samples-s2" => samples(3),
        other => eprintln!("unknown workload {other}"),
    }
}
