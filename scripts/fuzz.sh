#!/usr/bin/env bash
# Builds the libFuzzer targets of test/fuzz (clang 14, -fsanitize=fuzzer,address,undefined; in
# the sanitizer build dir of scripts/sanitize.sh, build/asan, so CI compiles the project once
# for both) and runs each for a bounded time on a fresh copy of its committed seed corpus.
#   bash scripts/fuzz.sh                 every target, FUZZ_SECONDS each (default 30)
#   bash scripts/fuzz.sh config          one target (config, spiral_sim_cli, model_eval_csv,
#                                        reference_csv)
# Env: FUZZ_SECONDS (per target), JOBS (targets at once, default nproc), FUZZ_TIMEOUT (seconds
# per input before a hang is reported, default 10), BUILD_DIR. Fails on any crash, uncaught exception, sanitizer report, leak,
# timeout or out-of-memory; the input that did it is left in BUILD_DIR/fuzz/artifacts/<target>/
# (add it to test/fuzz/regressions/<target>/ with the fix: ctest replays that folder). The
# corpus the run grows stays in BUILD_DIR/fuzz/corpus/<target>/; the committed corpus is never
# written.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${BUILD_DIR:-$here/build/asan}"
export BUILD_DIR="$build"
seconds="${FUZZ_SECONDS:-30}"
timeout="${FUZZ_TIMEOUT:-10}"
all=(config spiral_sim_cli model_eval_csv reference_csv)
if [ $# -gt 0 ]; then targets=("$@"); else targets=("${all[@]}"); fi
exes=()
for t in "${targets[@]}"; do exes+=("fuzz_$t"); done
bash "$here/scripts/sanitize.sh" --build-only "${exes[@]}"

export ASAN_OPTIONS="detect_leaks=1:halt_on_error=1"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
export LSAN_OPTIONS="suppressions=$here/scripts/lsan.supp:print_suppressions=0"
jobs="${JOBS:-$(nproc)}"
# One target: fresh corpus, run, verdict in $build/fuzz/$t.status (0 ok). JOBS targets run at
# once (each libFuzzer process is single-threaded): on the 2-core CI machine the four 30-s
# targets take about 60 s instead of 120.
fuzz_one() {
  local t=$1 corpus="$build/fuzz/corpus/$1" artifacts="$build/fuzz/artifacts/$1"
  rm -rf "$corpus" "$artifacts"
  mkdir -p "$corpus" "$artifacts"
  cp "$here/test/fuzz/corpus/$t"/* "$corpus/"
  [ -d "$here/test/fuzz/regressions/$t" ] && cp "$here/test/fuzz/regressions/$t"/* "$corpus/" 2>/dev/null || true
  echo "fuzz: $t for $seconds s (corpus $(ls "$corpus" | wc -l) inputs)" >&2
  if "$build/test/fuzz_$t" -max_total_time="$seconds" -timeout="$timeout" -rss_limit_mb=2048 \
       -max_len=8192 -print_final_stats=1 -artifact_prefix="$artifacts/" "$corpus" \
       > "$build/fuzz/$t.log" 2>&1; then
    echo "fuzz: $t ok: $(grep -E '^stat::number_of_executed_units' "$build/fuzz/$t.log" | awk '{print $2}') runs, corpus $(ls "$corpus" | wc -l)" >&2
    echo 0 > "$build/fuzz/$t.status"
  else
    echo "fuzz: $t FAILED (log $build/fuzz/$t.log, input in $artifacts/):" >&2
    grep -E "ERROR|SUMMARY|runtime error|terminate|Test unit written" "$build/fuzz/$t.log" | head -20 >&2
    echo 1 > "$build/fuzz/$t.status"
  fi
}
mkdir -p "$build/fuzz"
running=0
for t in "${targets[@]}"; do
  rm -f "$build/fuzz/$t.status"
  fuzz_one "$t" &
  running=$((running + 1))
  if [ "$running" -ge "$jobs" ]; then wait -n || true; running=$((running - 1)); fi
done
wait
status=0
for t in "${targets[@]}"; do
  [ "$(cat "$build/fuzz/$t.status" 2>/dev/null)" = 0 ] || { echo "fuzz: $t did not pass" >&2; status=1; }
done
exit $status
