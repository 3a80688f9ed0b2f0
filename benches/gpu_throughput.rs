#![allow(missing_docs)]
//! The prepared GPU throughput run (issue 13 item 5), for whatever adapter
//! wgpu finds: cubic curves of 12 control points on S^2 and S^3, `f32` and
//! `f64` precision, `--samples N` evenly spaced samples in all (default
//! 10^7), timed end to end (upload, compute, read-back) and, where the
//! adapter has `TIMESTAMP_QUERY`, compute alone by the device's clock; then
//! the GPU-against-CPU angular error on the first `--check N` samples
//! (default 10^5) of the same batch. Prints one Markdown table for
//! BENCHMARKS.md. Run by `benches/gpu_throughput.sh`.
//!
//! `cargo bench --bench gpu_throughput -- --samples 10000000 --check 100000`

use std::time::Instant;

use sphspline::batch::CurveBatch;
use sphspline::cpu;
use sphspline::gpu::{GpuEngine, GpuParams};
use sphspline::Iteration;
use sphspline::Precision;

fn arg(name: &str, default: usize) -> usize {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .map(|v| {
            v.parse()
                .unwrap_or_else(|_| panic!("{name} {v}: not a count"))
        })
        .unwrap_or(default)
}

fn main() {
    let samples = arg("--samples", 10_000_000);
    let check = arg("--check", 100_000).min(samples);
    let runs = arg("--runs", 3).max(1);
    let gpu = match GpuEngine::new() {
        Ok(g) => g,
        Err(e) => {
            eprintln!("no GPU engine: {e}");
            std::process::exit(1);
        }
    };
    let info = gpu.adapter_info();
    println!(
        "adapter: {} ({:?}, {:?}, driver {} {})",
        info.name, info.backend, info.device_type, info.driver, info.driver_info
    );
    println!(
        "SHADER_F64: {}, TIMESTAMP_QUERY: {}",
        gpu.supports_f64(),
        gpu.features()
            .contains(sphspline::wgpu::Features::TIMESTAMP_QUERY)
    );
    println!("samples per run: {samples}; median of {runs} runs; error over the first {check}");
    println!();
    println!("| sphere | precision | end to end | samples/s | compute (device clock) | samples/s (compute) | max error vs CPU | mean error |");
    println!("| --- | --- | --- | --- | --- | --- | --- | --- |");
    let per_curve = 1000;
    for dim in [3usize, 4] {
        let curves = samples.div_ceil(per_curve);
        let batch: CurveBatch =
            sphspline::random::curve_batch(2024 + dim as u64, dim, curves, 12, 3, per_curve)
                .expect("valid curves");
        let small: CurveBatch = sphspline::random::curve_batch(
            2024 + dim as u64,
            dim,
            check.div_ceil(per_curve),
            12,
            3,
            per_curve,
        )
        .expect("valid curves");
        let cpu_out = cpu::evaluate_curves(&small, &Iteration::default());
        for precision in [Precision::F32, Precision::F64] {
            if precision == Precision::F64 && !gpu.supports_f64() {
                println!("| S^{} | f64 | (no SHADER_F64) | | | | | |", dim - 1);
                continue;
            }
            let params = GpuParams {
                precision,
                ..GpuParams::default()
            };
            let mut wall = Vec::new();
            let mut device = Vec::new();
            for _ in 0..runs {
                let start = Instant::now();
                let t = gpu
                    .evaluate_curves_streaming(&batch, &params, &mut |_, _| Ok(()))
                    .expect("GPU run");
                wall.push(start.elapsed().as_secs_f64());
                device.push(t.device_compute.map(|d| d.as_secs_f64()));
            }
            wall.sort_by(f64::total_cmp);
            let w = wall[runs / 2];
            let mut dev: Vec<f64> = device.iter().flatten().copied().collect();
            dev.sort_by(f64::total_cmp);
            let d = dev.get(dev.len() / 2).copied();
            let out = gpu.evaluate_curves(&small, &params).expect("GPU run");
            let c = sphspline::engine::compare(&out, &cpu_out);
            let n = batch.len() as f64;
            println!(
                "| S^{} | {} | {:.3} s | {:.3e} | {} | {} | {:.2e} rad | {:.2e} rad |",
                dim - 1,
                precision,
                w,
                n / w,
                d.map_or("n/a".into(), |d| format!("{d:.3} s")),
                d.map_or("n/a".into(), |d| format!("{:.3e}", n / d)),
                c.max_error,
                c.mean_error
            );
            assert_eq!(c.status_mismatches, 0, "status mismatches against the CPU");
        }
    }
}
