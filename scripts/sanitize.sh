#!/usr/bin/env bash
# AddressSanitizer + UndefinedBehaviorSanitizer build of the whole project (core, sim, trim, io,
# apps, every test; not the benchmarks) with clang 14, and the whole ctest suite run in it.
#   bash scripts/sanitize.sh                 configure, build, run ctest
#   bash scripts/sanitize.sh --build-only [TARGET...]   configure and build (everything, or
#                                            the targets named: scripts/fuzz.sh uses this)
# Build dir build/asan (BUILD_DIR=...), jobs JOBS (default: nproc).
#
# Flags: -fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer,
# at -O1 with line tables (-gline-tables-only) and -DNDEBUG (the Release code paths, at a
# cheaper optimisation level: the build is about 2x faster than -O3 and the stack traces are
# exact). The same build has SLUNGLOAD_FUZZ=ON: the libFuzzer targets of test/fuzz are built
# here too (one clang build for both; scripts/fuzz.sh runs them). Exported CC/CXX/CXXFLAGS/
# LDFLAGS reach the consumer_package test, which configures a downstream project against the
# installed (sanitized) libraries and so must link the sanitizer runtimes as well.
#
# Reduced (SLUNGLOAD_SANITIZER_SUBSET, test/CMakeLists.txt says which and why): the pure
# fixed-size numeric suites (test_model_oracles, test_model_jacobian, test_dare,
# test_linearization, test_embedded, test_reference_shape) and the header checks are not built
# here: they allocate nothing, read no file and start no thread, and the model, DARE and solver
# code they check runs under the sanitizers in the closed-loop suites. scripts/test.sh runs them.
# Scaled: campaign_soak_short flies 9 s here instead of 60 (SLUNGLOAD_SOAK_SHORT_ARGS: 0.5 s
# hover, the 3-s ramp, two 2.5-s figure-eight windows and every check; 16 s took 180 s under
# the sanitizers), campaign_cli 3 runs of 0.5 s instead of 5 of 1.5 s
# (SLUNGLOAD_CAMPAIGN_TEST_SECONDS, SLUNGLOAD_CAMPAIGN_TEST_RUNS: the same shard, merge,
# replay and bad-input checks; 5 runs of 1.5 s took about 5 min, 5 of 0.5 s 140 s),
# reference_envelope, which no test runs, not built (apps/CMakeLists.txt), and
# Mpc.NoAllocationOver100000ControlSteps 20,000 steps (205 s for 100,000), and
# spiral_sim_determinism 1-s flights instead of 2 s (SLUNGLOAD_DETERMINISM_SECONDS; 2 s took
# 150 s). Four long gtest flights (90-115 s each under the sanitizers, a third of the stage's
# test time) and one long replay are not run here (the -E list `long` below): each repeats,
# for longer, code that
# shorter cases run here: OffsetFree.EstimationRemovesTheSteadyHoverOffsetUnderConstantWind
# (the estimator: OffsetFree.ANonFiniteMeasurementDoesNotPoisonTheEstimate and the campaign's
# offset-free flights), Mpc.TheQuasiStaticReferenceTracksTheFigureEightCloserThanTheTrimReference
# (the MPC on the figure-eight: spiral_sim_determinism, campaign_soak_short) and
# IlqrWarmStart.ConvergesFromTheLqrRolloutAfterALargeOffset (the slung-load iLQR from an
# offset: test_ilqr_spiral's other cases, test_ilqr_constraints) and
# KnotGrid.TheGradedMpcTracksAsTheUniformOneOfTheSameLookAhead (three 4 s MPC flights, 94 s:
# the graded MPC's code runs here in KnotGrid.TheGradedMpcFliesAndReplansEveryPeriod), and
# one long replay, campaign_replay_oracle (two 11-s flights; its told_params runs here in
# Perturbation.TheOracleTellsExactlyTheParametersItNames and its campaign plumbing in every
# other replay). scripts/test.sh runs them.
# The Cortex-M7 tests (embedded_firmware, embedded_target_vs_host: arm-none-eabi-gcc and QEMU,
# no host code of this build involved) are not registered here (test_embedded is in the
# subset left out); the -E below keeps them out should they ever be. They run in test.sh.
#
# Leak reports inside the prebuilt system libraries (Ipopt/MUMPS, SUNDIALS) would be
# suppressed with entries in scripts/lsan.supp, one comment per entry; none of our code is
# ever suppressed. Any sanitizer report fails the test that produced it.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${BUILD_DIR:-$here/build/asan}"
jobs="${JOBS:-$(nproc)}"
build_only=0
targets=()
if [ "${1:-}" = "--build-only" ]; then
  build_only=1
  shift
  for t in "$@"; do targets+=(--target "$t"); done
fi
bash "$here/scripts/setup.sh"

san="-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer"
export CC=clang-14 CXX=clang++-14
export CXXFLAGS="$san" CFLAGS="$san" LDFLAGS="-fsanitize=address,undefined"
export ASAN_OPTIONS="detect_leaks=1:halt_on_error=1:strict_string_checks=1:detect_stack_use_after_return=1:check_initialization_order=1"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
export LSAN_OPTIONS="suppressions=$here/scripts/lsan.supp:print_suppressions=0"

t0=$(date +%s)
cmake -S "$here" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_CXX_FLAGS="$san" -DCMAKE_CXX_FLAGS_RELEASE="-O1 -gline-tables-only -DNDEBUG" \
  -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=address,undefined" \
  -DSLUNGLOAD_WITH_SUNDIALS=ON -DSLUNGLOAD_WITH_IPOPT=ON -DSLUNGLOAD_BUILD_APPS=ON \
  -DSLUNGLOAD_BUILD_TESTS=ON -DSLUNGLOAD_BUILD_BENCH=OFF -DSLUNGLOAD_FUZZ=ON \
  "-DSLUNGLOAD_SOAK_SHORT_ARGS=--duration;9;--hover;0.5;--window;2.5" \
  -DSLUNGLOAD_CAMPAIGN_TEST_SECONDS=0.5 -DSLUNGLOAD_CAMPAIGN_TEST_RUNS=3 \
  -DSLUNGLOAD_DETERMINISM_SECONDS=1 \
  -DSLUNGLOAD_SANITIZER_SUBSET=ON > /dev/null
cmake --build "$build" -j "$jobs" ${targets[@]+"${targets[@]}"}
t1=$(date +%s)
echo "sanitize: build $((t1 - t0)) s" >&2
[ "$build_only" -eq 1 ] && exit 0
long='OffsetFree\.EstimationRemovesTheSteadyHoverOffsetUnderConstantWind'
long+='|Mpc\.TheQuasiStaticReferenceTracksTheFigureEightCloserThanTheTrimReference'
long+='|IlqrWarmStart\.ConvergesFromTheLqrRolloutAfterALargeOffset'
long+='|KnotGrid\.TheGradedMpcTracksAsTheUniformOneOfTheSameLookAhead'
long+='|campaign_replay_oracle'
ctest --test-dir "$build" --output-on-failure -j "$jobs" \
  -E "^(embedded_firmware|embedded_target_vs_host|$long)\$"
t2=$(date +%s)
echo "sanitize: ctest $((t2 - t1)) s (build $((t1 - t0)) s)" >&2
