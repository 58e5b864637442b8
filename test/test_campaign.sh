#!/usr/bin/env bash
# campaign end to end (ctest campaign_cli): determinism across --jobs, shards merged == one
# process byte for byte, replay by run seed, the summary recomputed from the rows, and bad
# input (exit 2 naming the option, nothing written).
# Usage: test_campaign.sh CAMPAIGN_BINARY WORK_DIR [FLIGHT_SECONDS [RUNS]]
# FLIGHT_SECONDS (default 1.5) is each flight's length and RUNS (default 5, at least 3: the
# replay takes run 2, the shards one run each at least) the campaign's runs; the sanitizer
# build flies 3 runs of 0.5 s (SLUNGLOAD_CAMPAIGN_TEST_SECONDS, SLUNGLOAD_CAMPAIGN_TEST_RUNS,
# test/robustness.cmake): every check is the same.
set -euo pipefail
bin="$1"
work="$2"
dur="${3:-1.5}"
runs="${4:-5}"
[ "$runs" -ge 3 ] || { echo "test_campaign.sh: RUNS must be at least 3" >&2; exit 2; }
rm -rf "$work"
mkdir -p "$work"
cd "$work"
common=(--reference figure8 --duration "$dur" --runs "$runs" --seed 7 --quiet)
fail() { echo "FAIL: $*" >&2; exit 1; }

# 1. determinism: one thread and two threads write identical folders
"$bin" "${common[@]}" --jobs 1 --out one >/dev/null
"$bin" "${common[@]}" --jobs 2 --out two >/dev/null
diff -r one two || fail "--jobs 1 and --jobs 2 differ"
for f in runs.csv runs.json campaign.json campaign_summary.json; do
  [ -s "one/$f" ] || fail "missing one/$f"
done
[ "$(wc -l < one/runs.csv)" -eq $((3 * runs + 1)) ] ||
  fail "runs.csv: expected a header and $((3 * runs)) rows"

# 2. shards 1..3 merged (given out of order) == the unsharded campaign, byte for byte
for k in 1 2 3; do "$bin" "${common[@]}" --jobs 1 --shard "$k/3" --out "s$k" >/dev/null; done
[ ! -e s1/campaign_summary.json ] || fail "a shard wrote a summary"
"$bin" merge s3 s1 s2 --out merged 2>/dev/null
for f in runs.csv runs.json campaign.json campaign_summary.json; do
  cmp "one/$f" "merged/$f" || fail "merged $f differs from the unsharded one"
done

# 3. merge refuses incomplete, duplicated or foreign shards, naming the problem
if "$bin" merge s1 s2 --out bad1 2>err.txt; then fail "merge of 2 of 3 shards succeeded"; fi
grep -q "shards missing: 3" err.txt || fail "merge: no 'shards missing' message: $(cat err.txt)"
if "$bin" merge s1 s1 s2 s3 --out bad2 2>err.txt; then fail "merge with a repeated shard succeeded"; fi
grep -q "given twice" err.txt || fail "merge: no 'given twice' message: $(cat err.txt)"
"$bin" --reference figure8 --duration "$dur" --runs "$runs" --seed 8 --quiet --jobs 1 --shard 3/3 \
  --controllers lqr,ilqr,mpc --out other3 >/dev/null
if "$bin" merge s1 s2 other3 --out bad3 2>err.txt; then fail "merge across seeds succeeded"; fi
grep -q "different campaign" err.txt || fail "merge: no 'different campaign' message: $(cat err.txt)"
for d in bad1 bad2 bad3; do [ ! -e "$d" ] || fail "a failed merge wrote $d"; done

# 4. the summary from the rows (python, independent of the C++ summary code)
python3 - one "$runs" <<'EOF'
import csv, json, sys
d = sys.argv[1]
nruns = int(sys.argv[2])
rows = list(csv.DictReader(open(f"{d}/runs.csv")))
summary = json.load(open(f"{d}/campaign_summary.json"))
for ctrl, s in summary["controllers"].items():
    mine = [r for r in rows if r["controller"] == ctrl]
    ok = sum(int(r["success"]) for r in mine)
    assert s["runs"] == len(mine) == nruns, (ctrl, s["runs"], len(mine))
    assert s["successes"] == ok, (ctrl, s["successes"], ok)
    reasons = {}
    for r in mine:
        if r["success"] == "0":
            reasons[r["reason"]] = reasons.get(r["reason"], 0) + 1
    assert s["failure_reasons"] == reasons, (ctrl, s["failure_reasons"], reasons)
    done = sorted(float(r["rms_error_m"]) for r in mine if r["status"] == "completed")
    if done:
        import math
        p50 = done[math.ceil(0.5 * len(done)) - 1]
        assert abs(s["rms_error_m"]["p50"] - p50) <= 1e-8 * max(1.0, p50), (ctrl, s["rms_error_m"], p50)
    # the lowest rope tension of any flight and of a successful one, from the rows
    ts = [float(r["min_tension_n"]) for r in mine]
    assert abs(s["min_tension_n"] - min(ts)) <= 1e-8, (ctrl, s["min_tension_n"], min(ts))
    ts_ok = [float(r["min_tension_n"]) for r in mine if r["success"] == "1"]
    if ts_ok:
        assert abs(s["min_tension_success_n"] - min(ts_ok)) <= 1e-8, (ctrl, s["min_tension_success_n"])
    else:
        assert s["min_tension_success_n"] is None, (ctrl, s["min_tension_success_n"])
    # every success is completed, below the bound, with no failed step
    for r in mine:
        if r["success"] == "1":
            assert r["status"] == "completed" and float(r["rms_error_m"]) < summary["campaign"]["rms_bound_m"]
            assert r["failed_steps"] == "0"
# draws: the factors lie in their stated ranges
rg = summary["campaign"]["ranges"]
for r in rows:
    assert abs(float(r["payload_mass_factor"]) - 1) <= rg["payload_mass_rel"]
    assert int(r["delay_steps"]) <= rg["delay_max_steps"]
    assert float(r["offset_position_m"]) <= rg["offset_position_max_m"]
print("summary checks passed")
EOF

# 5. replay by run seed reproduces the run's record
seed2=$(python3 -c "import json;r=[x for x in json.load(open('one/runs.json')) if x['run']==2 and x['controller']=='mpc'][0];print(r['run_seed'])")
"$bin" replay --run-seed "$seed2" --controllers mpc --reference figure8 --duration "$dur" --quiet --out replay 2>/dev/null
python3 - "$seed2" <<'EOF'
import json, sys
rec = [x for x in json.load(open("one/runs.json")) if x["run"] == 2 and x["controller"] == "mpc"][0]
rep = json.load(open("replay/replay.json"))["flights"]["mpc"]
for k in ("rms_error_m", "max_error_m", "t_end_s", "status", "success", "reason"):
    assert rep[k] == rec[k], (k, rep[k], rec[k])
assert str(rep["run_seed"]) == sys.argv[1]
print("replay matches")
EOF
[ -s replay/mpc.csv ] || fail "replay wrote no trajectory"

# 6. bad input: exit 2, the option named, nothing written
expect_usage() {
  local what="$1"; shift
  set +e
  "$bin" "$@" --out bad_out >/dev/null 2>err.txt
  local rc=$?
  set -e
  [ "$rc" -eq 2 ] || fail "$*: exit $rc, expected 2"
  grep -q -- "$what" err.txt || fail "$*: message does not name $what: $(cat err.txt)"
  [ ! -e bad_out ] || fail "$*: wrote output"
}
expect_usage "--shard" --shard 0/3 --runs 2
expect_usage "--shard" --shard 2of3 --runs 2
expect_usage "--controllers" --controllers lqr,pid --runs 2
expect_usage "--controllers" --controllers mpc,mpc --runs 2
expect_usage "--perturb" --perturb wind,hail --runs 2
expect_usage "--runs" --runs 0
expect_usage "--oracle" --oracle payload_mass,mass --controllers mpc --runs 2
expect_usage "--oracle" --oracle k_thrust --runs 2
expect_usage "reference" --reference no_such_file.csv --runs 2
echo "campaign_cli: all checks passed"
