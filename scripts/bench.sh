#!/usr/bin/env bash
# Builds (Release) and runs every Google Benchmark suite, each pinned to one core, and writes
# their JSON under build/bench/results/ (NATIVE=1: a -march=native build in build/bench-native,
# JSON under build/bench/results/native/). Then prints the table of docs/benchmarks.md from the JSON
# (scripts/bench_table.py; `--update-readme` as the first argument rewrites that table).
# Usage: bash scripts/bench.sh [--update-readme] [extra benchmark flags, e.g. --benchmark_filter=Dare]
# A --benchmark_filter run writes build/bench/results/filtered/ and prints the rows it has.
# BUILD_DIR=<existing Release tree> reuses that tree (its options kept) instead of build/bench.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
update=0
if [ "${1:-}" = "--update-readme" ]; then
  update=1
  shift
fi
# a --benchmark_filter run writes its own folder (results/filtered, emptied first), so that it
# never overwrites the full results the table is made from, and prints the rows it has
filtered=0
for arg in "$@"; do
  case "$arg" in --benchmark_filter*) filtered=1 ;; esac
done
if [ "$filtered" = "1" ] && [ "$update" = "1" ]; then
  echo "bench.sh: --update-readme needs every row: run it without --benchmark_filter" >&2
  exit 2
fi
bash "$here/scripts/setup.sh"
native="${NATIVE:-0}"
results="$here/build/bench/results"
if [ "$native" = "1" ]; then
  build="${BUILD_DIR:-$here/build/bench-native}"
  opt=ON
  results="$results/native"
else
  build="${BUILD_DIR:-$here/build/bench}"
  opt=OFF
fi
suites="bench_core bench_plant bench_closed_loop bench_ilqr bench_mpc"
if [ -f "$build/CMakeCache.txt" ] && [ -n "${BUILD_DIR:-}" ]; then
  # an existing tree given by BUILD_DIR (e.g. build/dev, Release): keep its options, add the benchmarks
  grep -q "CMAKE_BUILD_TYPE:STRING=Release" "$build/CMakeCache.txt" ||
    { echo "bench.sh: $build is not a Release build" >&2; exit 1; }
  cmake -S "$here" -B "$build" -DSLUNGLOAD_BUILD_BENCH=ON >/dev/null
else
  cmake -S "$here" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release -DSLUNGLOAD_BUILD_BENCH=ON \
    -DSLUNGLOAD_BUILD_TESTS=OFF -DSLUNGLOAD_BUILD_APPS=OFF -DSLUNGLOAD_NATIVE=$opt >/dev/null
fi
# only the benchmark targets (and what they link), not the rest of a shared tree
cmake --build "$build" -j "$(nproc)" --target $suites
table_results="$here/build/bench/results"
if [ "$filtered" = "1" ]; then
  results="$here/build/bench/results/filtered"
  [ "$native" = "1" ] && results="$results/native"
  table_results="$here/build/bench/results/filtered"
  rm -rf "$results"
fi
mkdir -p "$results"
for b in $suites; do
  exe="$build/bench/$b"
  if [ ! -x "$exe" ]; then
    echo "bench.sh: $exe was not built" >&2
    exit 1
  fi
  echo "== $b" >&2
  # write to a temporary file first: an interrupted suite leaves the previous JSON intact
  taskset -c 0 "$exe" --benchmark_out="$results/$b.json.tmp" --benchmark_out_format=json "$@"
  mv "$results/$b.json.tmp" "$results/$b.json"
done
if [ "$update" = "1" ]; then
  python3 "$here/scripts/bench_table.py" --results "$table_results" --update "$here/docs/benchmarks.md"
elif [ "$filtered" = "1" ]; then
  python3 "$here/scripts/bench_table.py" --results "$table_results" --partial
else
  python3 "$here/scripts/bench_table.py" --results "$table_results"
fi
