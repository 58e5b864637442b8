#!/bin/sh
# ctest driver for apps/spiral_sim (registered in test/closed_loop.cmake).
#   sh test_spiral_sim.sh SPIRAL_SIM SOURCE_DIR WORKDIR
# Checks, on short runs: every reference of the README runs with LQR and iLQR and writes its
# files with the documented columns; bad options, config values and reference files exit 2
# naming the problem with no output folder left behind; a failure while running exits 1 with
# no output; a second run into an existing folder replaces the files; two identical runs write
# identical CSV files.
set -u
exe=$1
src=$2
dir=$3
rm -rf "$dir"
mkdir -p "$dir" || exit 1
failures=0
fail() {
  echo "FAIL: $*" >&2
  failures=$((failures + 1))
}
# expect_exit CODE PATTERN OUTDIR -- args...: exit code, stderr matching PATTERN, no OUTDIR
expect_exit() {
  code=$1; pattern=$2; out=$3; shift 4
  "$exe" "$@" > "$dir/stdout.txt" 2> "$dir/stderr.txt"
  rc=$?
  [ "$rc" -eq "$code" ] || fail "$*: exit $rc, expected $code ($(tail -n 2 "$dir/stderr.txt"))"
  grep -q -- "$pattern" "$dir/stderr.txt" || fail "$*: stderr does not mention '$pattern': $(cat "$dir/stderr.txt")"
  [ -e "$out" ] && fail "$*: output folder $out exists after a failed run"
  ls -a "$dir" | grep -q staging && fail "$*: a staging folder was left behind"
  return 0
}

# --- every reference, LQR, iLQR and MPC (--controller all), 0.3 s ------------------------
for ref in spiral hover figure8 "$src/configs/paths/example_path.csv"; do
  name=$(basename "$ref" .csv)
  out="$dir/run_$name"
  "$exe" --controller all --reference "$ref" --duration 0.3 --out "$out" \
    > "$dir/stdout_$name.txt" 2> "$dir/stderr_$name.txt"
  rc=$?
  [ "$rc" -eq 0 ] || { fail "reference $name: exit $rc: $(tail -n 3 "$dir/stderr_$name.txt")"; continue; }
  for f in lqr.csv ilqr.csv mpc.csv lqr_summary.json ilqr_summary.json mpc_summary.json \
           comparison.json; do
    [ -s "$out/$f" ] || fail "reference $name: $f missing"
  done
  for key in replan_time_us_median replan_time_us_p99 replan_time_us_max iterations_per_replan \
             fallbacks horizon_knots knot_dt_s; do
    grep -q "\"$key\"" "$out/mpc_summary.json" || fail "reference $name: mpc_summary.json lacks $key"
  done
  grep -q '"mpc"' "$out/comparison.json" || fail "reference $name: comparison.json lacks the MPC"
  # 301 rows + header, 41 columns, the header names the documented columns
  awk -F, -v name="$name" '
    NR == 1 { if (NF != 41 || $1 != "t [s]" || $5 != "xP [m]" || $41 != "status") {
                print "FAIL: " name ": header " $0 > "/dev/stderr"; bad = 1 } }
    END { if (NR != 302) { print "FAIL: " name ": " NR " lines, expected 302" > "/dev/stderr"; bad = 1 }
          exit bad }' "$out/lqr.csv" || failures=$((failures + 1))
  grep -q "\"reference\": \"$( [ "$name" = example_path ] && echo path || echo "$name")\"" "$out/lqr_summary.json" ||
    fail "reference $name: summary does not name the reference"
done

# --- determinism and overwrite: a second identical run gives identical CSV files ----------
"$exe" --controller lqr --duration 0.3 --out "$dir/run_spiral" > /dev/null 2>&1 ||
  fail "second run into an existing folder failed"
"$exe" --controller lqr --duration 0.3 --out "$dir/again" > /dev/null 2>&1 || fail "third run failed"
cmp -s "$dir/again/lqr.csv" "$dir/run_spiral/lqr.csv" || fail "two identical runs wrote different lqr.csv"

# --- usage errors: exit 2, message naming the option, nothing written ----------------------
expect_exit 2 "controller" "$dir/bad1" -- --controller pid --out "$dir/bad1"
expect_exit 2 "duration" "$dir/bad2" -- --duration -1 --out "$dir/bad2"
expect_exit 2 "initial-offset" "$dir/bad3" -- --initial-offset zP=abc --out "$dir/bad3"
expect_exit 2 "unknown coordinate" "$dir/bad4" -- --initial-offset zQ=1 --out "$dir/bad4"
expect_exit 2 "nonexistent.csv" "$dir/bad5" -- --reference "$dir/nonexistent.csv" --out "$dir/bad5"
# a reference file with a non-monotone time on line 4
printf 't,x,y,z\n0,0,0,1\n0.5,0.1,0,1\n0.4,0.2,0,1\n' > "$dir/backwards.csv"
expect_exit 2 "line 4" "$dir/bad6" -- --reference "$dir/backwards.csv" --out "$dir/bad6"
# a reference file with a non-finite value on line 3
printf 't,x,y,z\n0,0,0,1\n0.5,nan,0,1\n' > "$dir/nan.csv"
expect_exit 2 "line 3" "$dir/bad7" -- --reference "$dir/nan.csv" --out "$dir/bad7"
# a reference that does not start at the trim's payload position
printf 't,x,y,z\n0,1,0,1\n1,1,0,1\n' > "$dir/offset.csv"
expect_exit 2 "trim.payload_position" "$dir/bad8" -- --reference "$dir/offset.csv" --out "$dir/bad8"
# a config with an unknown key
printf '[weights]\nyaww = 1.0\n' > "$dir/bad.toml"
expect_exit 2 "weights.yaww" "$dir/bad9" -- --config "$dir/bad.toml" --out "$dir/bad9"

# --- a failure while running: exit 1, the reason, no output ----------------------------------
# quadrotor 1 spinning in pitch at 60 rad/s: it yanks its rope slack within a few periods
expect_exit 1 "plant failed" "$dir/fail1" -- --controller lqr --duration 1 --initial-offset theta1_dot=60 --out "$dir/fail1"

if [ "$failures" -ne 0 ]; then
  echo "$failures failure(s)" >&2
  exit 1
fi
echo "spiral_sim CLI: all checks passed"
