#!/usr/bin/env bash
# The MPC holds its ropes taut on the recorded slack cases (issue 20): the five runs of the
# seed-1 figure-eight campaign (every perturbation) whose ropes went slack in the first
# 1.5 s without the tension floor (runs 20, 34, 70, 163, 166), replayed for their first 3 s
# with the default MPC (the floor and the extra iteration on a violated plan,
# MpcOptions::constraint_extra_iterations). Each must fly the 3 s without a rope going slack
# and with its lowest tension above a quarter of the 0.4 N floor (since 2026-12-21 the
# default MPC also has the observer told a 20 ms rotor lag and the tension guard: run 166,
# whose rotors lag by 0.3 ms, keeps 0.146 N with both and dipped to 0.083 N with the lag
# alone). Run 166, which lost a rope at 0.05 s with one iteration a replan (the floor alone,
# the guard off), is flown that way too and must still go slack: a case that stopped needing the extra iteration, or an extra iteration that
# stopped working, fails this test. (Seed 1 is the tuning seed of the floor and of the extra
# iteration; the held-out seeds are in README "Taut ropes".)
# Usage: test_campaign_taut.sh <campaign binary> <work dir>
set -euo pipefail
test_name=test_campaign_taut bin="$1" work="$2"
. "$(dirname "${BASH_SOURCE[0]}")/support/replay.sh"
printf '[mpc]\nconstraint_extra_iterations = 0\n[constraints]\nguard_tension = 0.0\n' > one_iteration.toml
for pair in 20:11380572344919828150 34:6582383423895083829 70:13089284692082208480 \
            163:7815244902153512870 166:4893441998913962148; do
  run=${pair%%:*} seed=${pair#*:}
  verdict=$(replay "$seed" "run$run")
  echo "run $run: $verdict"
  case "$verdict" in *"rope slack"*|*"singular"*|"") fail "run $run: $verdict" ;; esac
  python3 - "run$run/replay.json" "$run" <<'PY' || fail "run $run: the tension or the flight is wrong"
import json, sys
f = json.load(open(sys.argv[1]))["flights"]["mpc"]
print("   lowest tension %.3f N, plan's %.3f N, replans with an extra iteration %d of %d"
      % (f["min_tension_n"], f["plan_min_tension_n"], f["constraint_extra_replans"], f["replans"]))
assert f["status"] == "completed", f["status"]
assert f["t_end_s"] >= 3.0 - 1e-9, f["t_end_s"]
assert f["min_tension_n"] >= 0.1, f["min_tension_n"]
PY
done
off=$(replay 4893441998913962148 run166_one one_iteration.toml)
echo "run 166, one iteration a replan: $off"
case "$off" in *"rope slack"*) ;; *) fail "run 166 without the extra iteration did not go slack: $off" ;; esac
echo "taut ok"
