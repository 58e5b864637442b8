#!/usr/bin/env bash
# ThreadSanitizer build and run of the threaded MPC's suite (test/test_mpc_threads.cpp: the
# triple buffer under a writer and a reader thread, the replanner thread beside a paced
# feedback, a starved replanner, the paced closed-loop runner). Core only: no SUNDIALS, Ipopt
# or apps are configured, and only that suite (with the build's instances) is built.
#   bash scripts/tsan.sh        (build dir build/tsan, override with BUILD_DIR=...)
# clang 14, -fsanitize=thread at -O1 with line tables; TSAN_OPTIONS halt_on_error=1 and a
# non-zero exit code on any report, so a data race fails the run.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${BUILD_DIR:-$here/build/tsan}"
jobs="${JOBS:-$(nproc)}"
bash "$here/scripts/setup.sh"
export CC=clang-14 CXX=clang++-14
export TSAN_OPTIONS="halt_on_error=1:exitcode=66:second_deadlock_stack=1"
t0=$(date +%s)
cmake -S "$here" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_CXX_FLAGS="-fsanitize=thread" -DCMAKE_CXX_FLAGS_RELEASE="-O1 -gline-tables-only -DNDEBUG" \
  -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=thread" \
  -DSLUNGLOAD_WITH_SUNDIALS=OFF -DSLUNGLOAD_WITH_IPOPT=OFF -DSLUNGLOAD_BUILD_APPS=OFF \
  -DSLUNGLOAD_BUILD_TESTS=ON -DSLUNGLOAD_BUILD_BENCH=OFF -DSLUNGLOAD_TEST_PCH=OFF -DSLUNGLOAD_WERROR=ON
cmake --build "$build" -j "$jobs" --target test_mpc_threads
t1=$(date +%s)
"$build/test/test_mpc_threads"
t2=$(date +%s)
echo "tsan.sh: build $((t1 - t0)) s, run $((t2 - t1)) s" >&2
