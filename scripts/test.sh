#!/usr/bin/env bash
# Builds slungload with every component and warnings as errors, and runs the whole test suite.
# Usage: bash scripts/test.sh        (build dir: build/ci, override with BUILD_DIR=...)
# Compiler: clang 14 (TEST_CC/TEST_CXX override it). It builds this tree in about half of
# gcc 12's time (docs/build.md); gcc 12 keeps -Werror over the adapters and the packaging
# tests in CI's colcon stage, and arm-none-eabi-gcc compiles the core in the firmware (-Wall
# -Wextra, the embedded_firmware test).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$here/scripts/setup.sh"
build="${BUILD_DIR:-$here/build/ci}"
jobs="${JOBS:-$(nproc)}"
export CC="${TEST_CC:-clang-14}" CXX="${TEST_CXX:-clang++-14}"
cmake -S "$here" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release -DSLUNGLOAD_WERROR=ON \
  -DSLUNGLOAD_WITH_SUNDIALS=ON -DSLUNGLOAD_WITH_IPOPT=ON -DSLUNGLOAD_BUILD_APPS=ON \
  -DSLUNGLOAD_BUILD_TESTS=ON
t0=$(date +%s)
cmake --build "$build" -j "$jobs"
t1=$(date +%s)
ctest --test-dir "$build" --output-on-failure -j "$jobs"
t2=$(date +%s)
echo "test.sh: build $((t1 - t0)) s, ctest $((t2 - t1)) s" >&2
