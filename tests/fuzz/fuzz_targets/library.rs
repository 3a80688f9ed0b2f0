//! The library's entry points with arbitrary shapes and values: one
//! weighted average, one curve (built, evaluated, sampled), one
//! interpolation, flat batches from arrays on the CPU engine, and one fit
//! (`sphspline::cli::fuzz::library_fit`, which `cargo test` replays on the
//! `fit-*` seeds of `corpus/library/`).
//! Errors are fine; a panic, an abort, or a NaN in a successful result is
//! a finding.
#![no_main]

use arbitrary::Arbitrary;
use libfuzzer_sys::fuzz_target;
use sphspline::{interpolate, weighted_average, Backend, Engine, InterpolationParams, Iteration, Parametrization, Samples, SphereBSpline};
use sphspline::batch::{AverageBatch, CurveBatch};

#[derive(Debug, Arbitrary)]
enum Case {
    Average {
        dim: u8,
        points: Vec<f64>,
        weights: Vec<f64>,
    },
    Curve {
        dim: u8,
        points: Vec<f64>,
        degree: u8,
        knots: Option<Vec<f64>>,
        ts: Vec<f64>,
        count: u8,
    },
    Interpolate {
        dim: u8,
        points: Vec<f64>,
        degree: u8,
        parametrization: u8,
        times: Option<Vec<f64>>,
    },
    Batch {
        m: u8,
        n: u8,
        dim: u8,
        degree: u8,
        values: Vec<f64>,
        knots: Option<Vec<f64>>,
        count: u8,
    },
    /// The last variant, its bytes decoded by `library_fit` itself: a
    /// seed is `ff ff ff ff` (this variant) and the fit's bytes.
    Fit { data: Vec<u8> },
}

fn rows(values: &[f64], dim: u8) -> Vec<Vec<f64>> {
    let d = usize::from(dim % 6) + 1;
    values.chunks_exact(d).take(12).map(<[f64]>::to_vec).collect()
}

fn finite(p: &[f64]) {
    assert!(p.iter().all(|x| x.is_finite()), "non-finite result {p:?}");
}

fuzz_target!(|case: Case| {
    let avg = Iteration::default();
    let cpu = Engine::new(Backend::Cpu).expect("the CPU engine");
    match case {
        Case::Average {
            dim,
            points,
            weights,
        } => {
            let pts = rows(&points, dim);
            if let Ok(a) = weighted_average(&pts, &weights, &avg) {
                finite(&a.point);
            }
        }
        Case::Curve {
            dim,
            points,
            degree,
            knots,
            ts,
            count,
        } => {
            let pts = rows(&points, dim);
            let knots = knots.map(|mut k| {
                k.truncate(40);
                k
            });
            let Ok(c) = SphereBSpline::new(&pts, usize::from(degree % 8), knots) else {
                return;
            };
            for &t in ts.iter().take(8) {
                if let Ok(p) = c.eval(t) {
                    finite(&p);
                }
            }
            let even = c.even_params(usize::from(count % 16));
            if let Ok(ps) = c.eval_many(&even, &avg) {
                ps.iter().for_each(|p| finite(p));
            }
        }
        Case::Interpolate {
            dim,
            points,
            degree,
            parametrization,
            times,
        } => {
            let pts = rows(&points, dim);
            let params = InterpolationParams {
                degree: usize::from(degree % 6),
                parametrization: match parametrization % 3 {
                    0 => Parametrization::Uniform,
                    1 => Parametrization::Chordal,
                    _ => Parametrization::Centripetal,
                },
                max_iterations: 20,
                ..InterpolationParams::default()
            };
            let r = interpolate(&pts, times.as_deref(), &params);
            if let Ok(r) = r {
                r.curve.control_points().for_each(finite);
            }
        }
        Case::Batch {
            m,
            n,
            dim,
            degree,
            values,
            knots,
            count,
        } => {
            let (m, n, dim) = (usize::from(m % 5), usize::from(n % 7), usize::from(dim % 6));
            if let Ok(b) = AverageBatch::from_arrays(&values, None, m, n, dim) {
                if let Ok(out) = cpu.evaluate_averages(&b, &avg) {
                    let _ = out.check();
                }
            }
            let samples = Samples::Even(usize::from(count % 9));
            if let Ok(b) = CurveBatch::from_arrays(
                &values,
                m,
                n,
                dim,
                usize::from(degree),
                knots.as_deref(),
                samples,
            ) {
                if let Ok(out) = cpu.evaluate_curves(&b, &avg) {
                    if out.check().is_ok() {
                        finite(&out.coords());
                    }
                }
            }
        }
        Case::Fit { data } => {
            sphspline::cli::fuzz::library_fit(&data);
        }
    }
});
