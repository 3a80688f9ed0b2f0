//! The three-way test (issue 13): one test body runs the same batch on the
//! GPU, on the kernel-shaped f32 CPU port of its kernels (tests/engine/port.rs) and on
//! the f64 CPU engine (the oracle). The GPU and the port agree to a few f32
//! ulps; the oracle bounds both. A GPU that drifts from its WGSL (a driver
//! bug) fails the first check; a kernel that drifts from the maths fails the
//! second with the port, telling the two apart.
//!
//! Needs an adapter: skips with a printed reason locally, fails under
//! `CI=true` without one.

use crate::port;

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use sphspline::batch::{AverageBatch, BatchOutput, CurveBatch, Status};
use sphspline::cpu;
use sphspline::gpu::{engine_for_tests, even_blocks, prepare_curves, GpuParams};
use sphspline::Algorithm;
use sphspline::Iteration;

use port::{PortParams, Solved};

/// GPU against port: at most this far apart (radians). A few f32 ulps of a
/// unit vector (2^-24 = 6e-8 per coordinate); a driver may contract
/// `a * b + c` into an fma, and a different rounding can end the iteration
/// one step earlier or later, where the answers differ by the f32 floor.
const GPU_PORT_TOLERANCE: f64 = 4.0 * 1.2e-7;
/// Either against the f64 oracle: the f32 engine's documented bound.
const ORACLE_TOLERANCE: f64 = 1e-6;

fn unit(rng: &mut StdRng, dim: usize) -> Vec<f64> {
    loop {
        let v: Vec<f64> = (0..dim).map(|_| rng.sample(StandardNormal)).collect();
        let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        if n > 1e-3 {
            return v.iter().map(|x| x / n).collect();
        }
    }
}

/// `count` points near a random centre, within about `radius` rad.
fn cluster(rng: &mut StdRng, dim: usize, count: usize, radius: f64) -> Vec<Vec<f64>> {
    let c = unit(rng, dim);
    (0..count)
        .map(|_| {
            let d = unit(rng, dim);
            let p: Vec<f64> = c
                .iter()
                .zip(&d)
                .map(|(a, b)| a + radius * rng.random::<f64>() * b)
                .collect();
            let n = p.iter().map(|x| x * x).sum::<f64>().sqrt();
            p.iter().map(|x| x / n).collect()
        })
        .collect()
}

fn angle(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    let (mut d, mut s) = (0.0, 0.0);
    for k in 0..4 {
        d += (a[k] - b[k]).powi(2);
        s += (a[k] + b[k]).powi(2);
    }
    2.0 * d.sqrt().atan2(s.sqrt())
}

/// The three-way comparison of one batch's outputs. The port leaves
/// UNDECIDED what the GPU hands to the CPU, so those samples are compared
/// with the oracle only (the GPU output holds the CPU's answer there).
#[allow(clippy::needless_range_loop)]
fn three_way(what: &str, gpu: &BatchOutput, port: &[Solved], oracle: &BatchOutput) {
    assert_eq!(gpu.len(), port.len());
    let (mut gp, mut go, mut po, mut undecided) = (0.0f64, 0.0f64, 0.0f64, 0);
    for i in 0..gpu.len() {
        let p = &port[i];
        if p.status == sphspline::gpu::STATUS_UNDECIDED {
            undecided += 1;
            assert_eq!(gpu.status[i], oracle.status[i], "{what} sample {i}");
            continue;
        }
        let ps = Status::from_code(p.status).expect("a status code");
        assert_eq!(gpu.status[i], ps, "{what} sample {i}: GPU vs port");
        if ps != Status::Converged {
            continue;
        }
        let pq = p.q.map(f64::from);
        let e_gp = angle(&gpu.points[i], &pq);
        assert!(
            e_gp <= GPU_PORT_TOLERANCE,
            "{what} sample {i}: GPU {:?} vs port {pq:?}: {e_gp:e} rad",
            gpu.points[i]
        );
        if oracle.status[i] == Status::Converged {
            let (e_go, e_po) = (
                angle(&gpu.points[i], &oracle.points[i]),
                angle(&pq, &oracle.points[i]),
            );
            assert!(
                e_go <= ORACLE_TOLERANCE,
                "{what} sample {i}: GPU vs oracle {e_go:e}"
            );
            assert!(
                e_po <= ORACLE_TOLERANCE,
                "{what} sample {i}: port vs oracle {e_po:e}"
            );
            (go, po) = (go.max(e_go), po.max(e_po));
        }
        gp = gp.max(e_gp);
    }
    println!(
        "{what}: {} samples ({undecided} undecided); GPU-port {gp:.2e} rad, GPU-oracle {go:.2e}, \
         port-oracle {po:.2e}",
        gpu.len()
    );
}

fn port_params(p: &GpuParams) -> PortParams {
    PortParams {
        newton: p.algorithm == Algorithm::A2,
        tolerance: p.tolerance,
        max_iterations: p.max_iterations,
    }
}

/// Curves of mixed degrees (1..=5: the any-degree pipeline, which the port
/// follows) with random knots near 0 and far from it (the parameter
/// tables), on S^2 and S^3, evenly spaced samples and explicit pairs; A1
/// and A2.
#[test]
fn gpu_port_and_oracle_agree_on_curves() {
    let Some(gpu) = engine_for_tests() else {
        return;
    };
    let mut rng = StdRng::seed_from_u64(2024);
    let mut b = CurveBatch::new();
    while b.curves.len() < 300 {
        let dim = if rng.random_bool(0.5) { 3 } else { 4 };
        let n = rng.random_range(2..=12);
        let k = rng.random_range(1..=5.min(n - 1));
        let radius = [1.2, 0.3, 1e-3][rng.random_range(0..3)];
        let pts = cluster(&mut rng, dim, n, radius);
        // Far from 0 (keyframe times in Unix milliseconds, say), the
        // evenly spaced parameters go up as a table (issue 23).
        let offset = [0.0, 0.0, 1e9, 1.7e12][rng.random_range(0..4)];
        let mut u: Vec<f64> = (0..n + k + 1)
            .map(|_| offset + rng.random_range(0.0..4.0))
            .collect();
        u.sort_by(f64::total_cmp);
        let _ = b.push_curve(&pts, k, Some(u), rng.random_range(0..40));
    }
    for _ in 0..2000 {
        let c = rng.random_range(0..b.curves.len() as u32);
        let (lo, hi) = b.domain(&b.curves[c as usize]);
        let t = rng.random_range(lo..=hi);
        if t >= lo && t <= hi {
            b.push_sample(c, t).unwrap();
        }
    }
    let prepared = prepare_curves(&b).unwrap();
    assert!(
        prepared.curves.iter().filter(|c| c.even_table != 0).count() > 50,
        "test construction: too few curves with a parameter table"
    );
    let blocks = even_blocks(&prepared.curves, &prepared.knots, b.even_len());
    let oracle = cpu::evaluate_curves(&b, &Iteration::default());
    for algorithm in [Algorithm::A1, Algorithm::A2] {
        let params = GpuParams {
            algorithm,
            ..GpuParams::default()
        };
        let out = gpu.evaluate_curves(&b, &params).unwrap();
        let port = port::curve_kernel(&b, &prepared, &blocks, &port_params(&params));
        three_way(&format!("curves {algorithm:?}"), &out, &port, &oracle);
    }
}

/// Point sets of 1 to 16 points, spreads from 1e-3 to 120 degrees, zero
/// weights among them; A1 and A2.
#[test]
fn gpu_port_and_oracle_agree_on_averages() {
    let Some(gpu) = engine_for_tests() else {
        return;
    };
    let mut rng = StdRng::seed_from_u64(2025);
    let mut b = AverageBatch::new();
    for _ in 0..4000 {
        let dim = if rng.random_bool(0.5) { 3 } else { 4 };
        let n = rng.random_range(1..=16);
        let radius = [1.5, 0.5, 1e-3][rng.random_range(0..3)];
        let pts = cluster(&mut rng, dim, n, radius);
        let mut w: Vec<f64> = (0..n).map(|_| rng.random_range(0.0..1.0)).collect();
        if n > 2 && rng.random_bool(0.2) {
            w[1] = 0.0;
        }
        b.push(&pts, &w).unwrap();
    }
    let oracle = cpu::evaluate_averages(&b, &Iteration::default());
    for algorithm in [Algorithm::A1, Algorithm::A2] {
        let params = GpuParams {
            algorithm,
            ..GpuParams::default()
        };
        let out = gpu.evaluate_averages(&b, &params).unwrap();
        let port = port::average_kernel(&b, &port_params(&params));
        three_way(&format!("averages {algorithm:?}"), &out, &port, &oracle);
    }
}

/// The port's copies of the WGSL constants are the WGSL's values (parsed
/// by naga from the curve kernel, which includes math.wgsl and
/// sphere.wgsl). Runs without a GPU.
#[test]
fn port_constants_are_the_shaders() {
    let module = naga::front::wgsl::parse_str(sphspline::gpu::CURVE_SHADER).expect("parses");
    for (name, value) in port::MATH_CONSTANTS {
        let (_, c) = module
            .constants
            .iter()
            .find(|(_, c)| c.name.as_deref() == Some(name))
            .unwrap_or_else(|| panic!("no WGSL constant {name}"));
        match module.global_expressions[c.init] {
            naga::Expression::Literal(naga::Literal::F32(w)) => {
                assert_eq!(
                    w.to_bits(),
                    value.to_bits(),
                    "{name}: WGSL {w:e}, port {value:e}"
                )
            }
            ref e => panic!("{name}: {e:?}"),
        }
    }
}
