#!/usr/bin/env bash
# Builds (Release) and runs the Google Benchmark suite; prints the figures the README reports.
# Usage: bash scripts/bench.sh [extra benchmark flags, e.g. --benchmark_filter=Dare]
# NATIVE=1 builds with -march=native (the CMake option SLUNGLOAD_NATIVE, in build/bench-native).
# JSON results go to <build>/results/.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$here/scripts/setup.sh"
native="${NATIVE:-0}"
if [ "$native" = "1" ]; then
  build="${BUILD_DIR:-$here/build/bench-native}"
  opt=ON
else
  build="${BUILD_DIR:-$here/build/bench}"
  opt=OFF
fi
cmake -S "$here" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release -DSLUNGLOAD_BUILD_BENCH=ON \
  -DSLUNGLOAD_BUILD_TESTS=OFF -DSLUNGLOAD_BUILD_APPS=OFF -DSLUNGLOAD_NATIVE=$opt >/dev/null
cmake --build "$build" -j "$(nproc)"
mkdir -p "$build/results"
for b in bench_core bench_plant bench_closed_loop bench_ilqr; do
  exe="$build/bench/$b"
  [ -x "$exe" ] || continue
  echo "== $b"
  taskset -c 0 "$exe" --benchmark_out="$build/results/$b.json" --benchmark_out_format=json "$@"
done
