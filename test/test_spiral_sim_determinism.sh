#!/bin/sh
# ctest driver (test/determinism.cmake): spiral_sim is deterministic. Runs
#   spiral_sim --controller all --duration 2 --no-timing                      (spiral)
#   spiral_sim --controller all --duration 2 --no-timing --reference figure8
# twice each into separate folders and requires `diff -r` to find no difference (every CSV,
# every summary, comparison.json), and that --no-timing left no wall-clock key in the files.
#   sh test_spiral_sim_determinism.sh SPIRAL_SIM WORKDIR [SECONDS]   (SECONDS: default 2)
set -u
exe=$1
dir=$2
seconds=${3:-2}
rm -rf "$dir"
mkdir -p "$dir" || exit 1
failures=0
fail() {
  echo "FAIL: $*" >&2
  failures=$((failures + 1))
}
for ref in spiral figure8; do
  for k in 1 2; do
    out="$dir/${ref}_$k"
    if ! "$exe" --controller all --duration "$seconds" --reference "$ref" --no-timing --out "$out" \
         > "$dir/${ref}_$k.stdout" 2> "$dir/${ref}_$k.stderr"; then
      fail "$ref run $k: exit $?: $(tail -n 3 "$dir/${ref}_$k.stderr")"
    fi
  done
  for f in lqr.csv ilqr.csv mpc.csv lqr_summary.json ilqr_summary.json mpc_summary.json \
           comparison.json; do
    [ -s "$dir/${ref}_1/$f" ] || fail "$ref: $f missing"
  done
  diff -r "$dir/${ref}_1" "$dir/${ref}_2" > "$dir/${ref}.diff" ||
    fail "$ref: the two runs differ: $(head -c 2000 "$dir/${ref}.diff")"
  for key in wall_time_s solve_time_s step_time_us_median step_time_us_p99 step_time_us_max \
             replan_time_us_median replan_time_us_p99 replan_time_us_max deadline_misses \
             peak_memory_mb time_s feedback_time_us_median feedback_time_us_p99 \
             feedback_time_us_max real_time_overruns; do
    grep -l "\"$key\"" "$dir/${ref}_1"/*.json > /dev/null 2>&1 &&
      fail "$ref: --no-timing left \"$key\" in $(grep -l "\"$key\"" "$dir/${ref}_1"/*.json | tr '\n' ' ')"
  done
done
# without --no-timing the timing keys are there (the option is what removes them)
"$exe" --controller mpc --duration 0.1 --out "$dir/timed" > /dev/null 2>&1 || fail "timed run failed"
grep -q '"replan_time_us_median"' "$dir/timed/mpc_summary.json" 2>/dev/null ||
  fail "without --no-timing mpc_summary.json lacks replan_time_us_median"
if [ "$failures" -ne 0 ]; then
  echo "$failures failure(s)" >&2
  exit 1
fi
echo "spiral_sim determinism: spiral and figure8, --controller all, ${seconds} s: identical files"
