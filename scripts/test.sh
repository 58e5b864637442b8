#!/usr/bin/env bash
# Builds slungload with every component and warnings as errors, and runs the whole test suite.
# Usage: bash scripts/test.sh        (build dir: build/ci, override with BUILD_DIR=...)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$here/scripts/setup.sh"
build="${BUILD_DIR:-$here/build/ci}"
jobs="${JOBS:-$(nproc)}"
cmake -S "$here" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release -DSLUNGLOAD_WERROR=ON \
  -DSLUNGLOAD_WITH_SUNDIALS=ON -DSLUNGLOAD_WITH_IPOPT=ON -DSLUNGLOAD_BUILD_APPS=ON \
  -DSLUNGLOAD_BUILD_TESTS=ON
cmake --build "$build" -j "$jobs"
ctest --test-dir "$build" --output-on-failure -j "$jobs"
