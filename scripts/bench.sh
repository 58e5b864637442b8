#!/usr/bin/env bash
# Builds (Release) and runs the Google Benchmark suite; prints the figures the README reports.
# Usage: bash scripts/bench.sh [extra benchmark flags, e.g. --benchmark_filter=Dare]
# Set NATIVE=1 to add -march=native. JSON results go to build/bench/results/.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$here/scripts/setup.sh"
build="${BUILD_DIR:-$here/build/bench}"
flags=""
[ "${NATIVE:-0}" = "1" ] && flags="-march=native"
cmake -S "$here" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release -DSLUNGLOAD_BUILD_BENCH=ON \
  -DSLUNGLOAD_BUILD_TESTS=OFF -DSLUNGLOAD_BUILD_APPS=OFF "-DCMAKE_CXX_FLAGS=$flags" >/dev/null
cmake --build "$build" -j "$(nproc)"
mkdir -p "$build/results"
for b in bench_core bench_plant bench_closed_loop bench_ilqr; do
  exe="$build/bench/$b"
  [ -x "$exe" ] || continue
  echo "== $b"
  taskset -c 0 "$exe" --benchmark_out="$build/results/$b.json" --benchmark_out_format=json "$@"
done
