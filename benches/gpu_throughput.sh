#!/bin/sh
# The prepared GPU check of issue 13 item 5: throughput (f32 and f64, S^2 and
# S^3) and the GPU-against-CPU error on whatever adapter wgpu finds
# (SPHSPLINE_ADAPTER=name picks one). Prints a Markdown table for
# BENCHMARKS.md. Usage:
#   benches/gpu_throughput.sh [SAMPLES [CHECK [RUNS]]]   (defaults 10^7, 10^5, 3)
# On a real GPU the defaults take seconds; on lavapipe (two cores) 10^7
# samples take minutes per row, so pass a smaller SAMPLES there.
set -eu
cd "$(dirname "$0")/.."
SAMPLES=${1:-10000000}
CHECK=${2:-100000}
RUNS=${3:-3}
date -u +"date: %Y-%m-%d %H:%M UTC"
echo "machine: $(uname -srm), $(nproc) cores"
cargo bench --quiet --bench gpu_throughput -- --samples "$SAMPLES" --check "$CHECK" --runs "$RUNS"
