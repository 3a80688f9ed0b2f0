#![allow(missing_docs)] // criterion_group! generates undocumented functions
//! Batch throughput: 10^6 samples of cubic curves with 12 control points
//! (1000 curves x 1000 evenly spaced samples) on S^3 and S^2, on the CPU
//! engine (f64, all cores) and on the GPU engine (f32, whatever adapter wgpu
//! finds: lavapipe on a machine without a GPU), in f32 and, where the adapter
//! has SHADER_F64, in f64 (f32 then the f64 polish). For the GPU, upload,
//! compute and read-back are also timed separately and printed.

use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};
use sphspline::batch::CurveBatch;
use sphspline::cpu;
use sphspline::gpu::{GpuEngine, GpuParams};
use sphspline::Iteration;

mod support;

/// 1000 cubic curves of 12 control points along paths within 60 degrees
/// of random centres, 1000 samples each.
fn cubic_batch(dim: usize, curves: usize, samples: usize) -> CurveBatch {
    support::curve_batch(2024 + dim as u64, dim, curves, 12, 3, samples).expect("valid curves")
}

fn throughput(c: &mut Criterion) {
    let gpu = GpuEngine::new().ok();
    let mut g = c.benchmark_group("batch");
    g.sample_size(10);
    for dim in [4usize, 3] {
        let batch = cubic_batch(dim, 1000, 1000);
        g.throughput(Throughput::Elements(batch.len() as u64));
        let params = Iteration::default();
        g.bench_function(format!("cpu-f64/S{}", dim - 1), |b| {
            b.iter(|| black_box(cpu::evaluate_curves(black_box(&batch), &params)))
        });
        if let Some(gpu) = &gpu {
            let gp = GpuParams::default();
            let name = gpu.adapter_info().name.clone();
            g.bench_function(format!("gpu-f32/S{}", dim - 1), |b| {
                b.iter(|| black_box(gpu.evaluate_curves(black_box(&batch), &gp).unwrap()))
            });
            if gpu.supports_f64() {
                let gp64 = GpuParams {
                    precision: sphspline::Precision::F64,
                    ..GpuParams::default()
                };
                g.bench_function(format!("gpu-f64/S{}", dim - 1), |b| {
                    b.iter(|| black_box(gpu.evaluate_curves(black_box(&batch), &gp64).unwrap()))
                });
            }
            let mut total = [std::time::Duration::ZERO; 3];
            let runs = 5;
            for _ in 0..runs {
                let t = gpu
                    .evaluate_curves_streaming(&batch, &gp, &mut |_, _| Ok(()))
                    .unwrap();
                total[0] += t.upload;
                total[1] += t.compute;
                total[2] += t.readback;
            }
            println!(
                "gpu-f32/S{} on {name}: mean of {runs} runs: upload {:?}, compute {:?}, readback {:?}",
                dim - 1,
                total[0] / runs,
                total[1] / runs,
                total[2] / runs
            );
        } else {
            println!("no GPU adapter: GPU rows skipped");
        }
    }
    g.finish();
}

criterion_group!(benches, throughput);
criterion_main!(benches);
