//! `sphspline demo`: the seed talk's examples and a large random batch, on
//! the best backend, with a summary and a picture.
//!
//! The small examples: 4 points and 10 points on `S^2`, each interpolated
//! with uniform and with chord-length parameters (the talk's Figures 2 and
//! 3). The large batch: random cubic curves on `S^2` and `S^3` whose control
//! points follow a random walk of short steps, so that every span's four
//! control points lie well inside a hemisphere.

use std::time::Instant;

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

use sphspline::batch::{CurveBatch, Status};
use sphspline::sphere::{angle_between, exp_map, normalize};
use sphspline::{interpolate, Interpolant, InterpolationParams, Parametrization};

use super::args::DemoArgs;
use super::backend::Runner;
use super::error::{CliError, CliResult};
use super::json::latlon_to_xyz;
use super::output;
use super::plot::{Figure, Panel, PlotCurve, View, DEFAULT_PLOT_SAMPLES};

/// The 4 points of the first example, [lat, lon] in degrees: one short
/// gap and two long ones, so that uniform and chord-length knots differ.
pub const FOUR: [[f64; 2]; 4] = [[0.0, -55.0], [10.0, -45.0], [35.0, 5.0], [5.0, 55.0]];

/// The 10 points of the second example, [lat, lon] in degrees: a path
/// around the sphere with uneven gaps, part of it on the far side.
pub const TEN: [[f64; 2]; 10] = [
    [10.0, -60.0],
    [40.0, -35.0],
    [30.0, -5.0],
    [-10.0, 10.0],
    [-35.0, 40.0],
    [-15.0, 70.0],
    [25.0, 85.0],
    [45.0, 120.0],
    [20.0, 160.0],
    [-10.0, 200.0],
];

/// Samples per small curve.
const SMALL_SAMPLES: usize = 256;
/// Samples per random curve.
const RANDOM_SAMPLES: usize = 256;
/// Random samples with `--quick`.
const QUICK_SIZE: usize = 20_000;

/// The four small curves: (title, interpolant), in the order of the
/// figure's panels.
pub fn small_curves() -> CliResult<Vec<(String, Interpolant)>> {
    let mut out = Vec::new();
    for (pts, fig) in [(&FOUR[..], 2), (&TEN[..], 3)] {
        let xyz: Vec<[f64; 3]> = pts.iter().map(|p| latlon_to_xyz(p[0], p[1])).collect();
        for (par, sub, what) in [
            (Parametrization::Uniform, "a", "equally spaced knots"),
            (Parametrization::Chordal, "b", "chord-length knots"),
        ] {
            let params = InterpolationParams {
                parametrization: par,
                ..InterpolationParams::default()
            };
            let r = interpolate(&xyz, None, &params).map_err(|e| CliError::from_lib("demo", &e))?;
            out.push((format!("Fig. {fig}{sub}: {} points, {what}", pts.len()), r));
        }
    }
    Ok(out)
}

/// A random unit tangent step of length `len` from `p`.
fn step(rng: &mut StdRng, p: &[f64], len: f64, out: &mut [f64]) {
    let mut v: Vec<f64> = (0..p.len()).map(|_| rng.sample(StandardNormal)).collect();
    let c: f64 = v.iter().zip(p).map(|(a, b)| a * b).sum();
    v.iter_mut().zip(p).for_each(|(a, b)| *a -= c * b);
    normalize(&mut v);
    v.iter_mut().for_each(|a| *a *= len);
    exp_map(p, &v, out);
}

/// Random cubic curves with about `samples` samples in all, half on `S^2`
/// and half on `S^3`, pushed onto `batch`. Returns the curve counts.
pub fn push_random(batch: &mut CurveBatch, samples: usize, seed: u64) -> CliResult<(usize, usize)> {
    let mut rng = StdRng::seed_from_u64(seed);
    let curves = samples.div_ceil(RANDOM_SAMPLES).max(2);
    let mut counts = (0, 0);
    for c in 0..curves {
        let dim = if c % 2 == 0 { 3 } else { 4 };
        let n = rng.random_range(6..=14);
        let mut p: Vec<f64> = (0..dim).map(|_| rng.sample(StandardNormal)).collect();
        normalize(&mut p);
        let mut pts = vec![p.clone()];
        for _ in 1..n {
            // Steps of at most 0.5 rad: four consecutive control points stay
            // within 1.5 rad of the first, inside an open hemisphere.
            let len = rng.random_range(0.1..0.5);
            let mut q = vec![0.0; dim];
            step(&mut rng, pts.last().expect("non-empty"), len, &mut q);
            pts.push(q);
        }
        let each = RANDOM_SAMPLES.min(samples.div_ceil(curves)).max(2);
        batch
            .push_curve(&pts, 3, None, each)
            .map_err(|e| CliError::from_lib("demo", &e))?;
        if dim == 3 {
            counts.0 += 1;
        } else {
            counts.1 += 1;
        }
    }
    Ok(counts)
}

/// The batch `validate` runs without input: the small curves and 50,000
/// random samples.
pub fn validation_batch() -> CliResult<CurveBatch> {
    let mut batch = CurveBatch::new();
    for (_, r) in small_curves()? {
        let cps: Vec<&[f64]> = r.curve.control_points().collect();
        batch
            .push_curve(
                &cps,
                r.curve.degree(),
                Some(r.curve.knots().knots().to_vec()),
                64,
            )
            .map_err(|e| CliError::from_lib("demo", &e))?;
    }
    push_random(&mut batch, 50_000, 2001)?;
    Ok(batch)
}

/// `n` with commas between groups of three digits: `1,234,567`.
pub fn thousands(n: usize) -> String {
    let s = n.to_string();
    let mut o = String::new();
    for (i, c) in s.chars().enumerate() {
        if i > 0 && (s.len() - i).is_multiple_of(3) {
            o.push(',');
        }
        o.push(c);
    }
    o
}

/// Runs the demo.
pub fn run(a: &DemoArgs) -> CliResult {
    // Checked before anything is built: a size beyond the limit is exit 2.
    let size = if a.quick {
        QUICK_SIZE
    } else {
        super::limits::demo_samples(a.size)?
    };
    output::check_stdout()?;
    let mut out = String::new();
    let mut line = |k: &str, v: String| out.push_str(&format!("{k:<12} {v}\n"));

    // The demo shows the GPU whenever there is one, whatever the batch size.
    let runner = Runner::new(
        &super::config::backend(a.backend).into(),
        &sphspline::Iteration::default(),
        usize::MAX,
    )?;
    let backend_line = match (runner.is_gpu(), runner.fallback_reason()) {
        (true, _) => "gpu".to_string(),
        (false, Some(r)) => format!(
            "cpu (falling back to the CPU: {}; `sphspline info` says more)",
            r.split(';').next().unwrap_or(&r).trim()
        ),
        (false, None) => match Runner::env_override() {
            Some(v) => format!("cpu (chosen by SPHSPLINE_BACKEND={v})"),
            None => "cpu (chosen by --backend cpu)".to_string(),
        },
    };

    // The talk's examples: control points solved on the CPU in f64.
    let small = small_curves()?;
    let mut batch = CurveBatch::new();
    for (_, r) in &small {
        let cps: Vec<&[f64]> = r.curve.control_points().collect();
        batch
            .push_curve(
                &cps,
                r.curve.degree(),
                Some(r.curve.knots().knots().to_vec()),
                SMALL_SAMPLES,
            )
            .map_err(|e| CliError::from_lib("demo", &e))?;
    }
    let (n2, n3) = push_random(&mut batch, size, 2001)?;
    // Then each interpolated point, at its parameter: the curve must pass
    // through it.
    let mut targets = Vec::new();
    for (c, (_, r)) in small.iter().enumerate() {
        for (t, p) in r.params.iter().zip(&r.points) {
            batch
                .push_sample(c as u32, *t)
                .map_err(|e| CliError::from_lib("demo", &e))?;
            targets.push(p.clone());
        }
    }

    let bar = output::progress(batch.len(), runner.name());
    let start = Instant::now();
    let even = batch.even_len();
    let mut max_miss = 0.0f64;
    let (mut bad, mut iterations) = (0usize, 0u64);
    runner
        .evaluate_curves_streaming(&batch, 1 << 16, &mut |first, o| {
            for k in 0..o.len() {
                if o.status[k] != Status::Converged {
                    bad += 1;
                }
                iterations += u64::from(o.iterations[k]);
                let i = first + k;
                if i >= even {
                    let (c, _) = batch.sample(i);
                    let dim = batch.curves[c as usize].dim as usize;
                    max_miss = max_miss.max(angle_between(&o.points[k][..dim], &targets[i - even]));
                }
            }
            bar.inc(o.len() as u64);
            Ok(())
        })
        .map_err(|e| CliError::from_lib("demo", &e))?;
    let secs = start.elapsed().as_secs_f64();
    bar.finish_and_clear();

    line("backend", backend_line);
    line("adapter", runner.adapter());
    line(
        "batch",
        format!(
            "4 interpolating curves on S^2 (the talk's Figures 2 and 3) and {} random cubic curves \
             ({n2} on S^2, {n3} on S^3)",
            n2 + n3
        ),
    );
    line(
        "samples",
        format!(
            "{} in {:.3} s: {} samples/s ({}, {:.1} iterations per sample)",
            thousands(batch.len()),
            secs,
            thousands((batch.len() as f64 / secs.max(1e-9)) as usize),
            runner.algorithm().name().to_uppercase(),
            iterations as f64 / batch.len().max(1) as f64
        ),
    );
    if bad > 0 {
        line("warning", format!("{bad} samples did not converge"));
    }
    let solver_res = small.iter().map(|(_, r)| r.residual).fold(0.0f64, f64::max);
    let solver_its: Vec<String> = small
        .iter()
        .map(|(_, r)| r.iterations.to_string())
        .collect();
    line(
        "accuracy",
        format!(
            "max angular error at the {} interpolated points: {:.2e} rad ({} engine)",
            targets.len(),
            max_miss,
            runner.name()
        ),
    );
    line(
        "",
        format!(
            "(control points solved on the CPU in f64: residual {:.2e} rad, {} iterations)",
            solver_res,
            solver_its.join("/")
        ),
    );
    let mut failed = None;
    if runner.is_gpu() {
        let report = runner
            .validate_curves(&batch)
            .expect("a GPU")
            .map_err(|e| CliError::from_lib("demo", &e))?;
        let ok = report.max_error <= 1e-6 && report.status_mismatches == 0 && report.compared > 0;
        line(
            "validation",
            format!(
                "GPU against CPU over {} samples ({} compared, {} decided on the CPU): \
                 max angular error {:.2e} rad, mean {:.2e} rad, {} status mismatches: {}",
                thousands(report.samples),
                thousands(report.compared),
                thousands(report.cpu_decided),
                report.max_error,
                report.mean_error,
                report.status_mismatches,
                if ok {
                    "PASS (<= 1e-6 rad)"
                } else {
                    "FAIL (> 1e-6 rad)"
                }
            ),
        );
        if !ok {
            failed = Some(report.max_error);
        }
    } else {
        line(
            "validation",
            "skipped: no GPU to compare with the CPU".into(),
        );
    }

    if !a.no_plot {
        let mut panels = Vec::new();
        for (k, (title, r)) in small.iter().enumerate() {
            let mut c = PlotCurve::from_interpolant(r, DEFAULT_PLOT_SAMPLES)
                .map_err(|e| CliError::from_lib("demo", &e))?;
            c.colour = Some(if k % 2 == 0 { "#1f5fa8" } else { "#c0392b" }.into());
            let mut p = Panel::new(title.clone());
            p.curves.push(c);
            p.view = if k < 2 {
                View::from_lat_lon(35.0, 0.0)
            } else {
                View::from_lat_lon(20.0, 30.0)
            };
            panels.push(p);
        }
        let mut fig = Figure::new(panels, 2);
        fig.title =
            "Interpolating B-spline curves on the sphere (Buss & Fillmore, Figs. 2 and 3)".into();
        output::write_file(&a.plot, &fig.to_svg())?;
        line(
            "picture",
            format!(
                "{} (the four small curves; far side dotted)",
                a.plot.display()
            ),
        );
    }
    output::write_stdout(out.as_bytes())?;
    match failed {
        Some(e) => Err(CliError::runtime(format!(
            "demo: the GPU differs from the CPU by {e:.2e} rad, more than 1e-6 rad"
        ))),
        None => Ok(()),
    }
}
