#!/usr/bin/env bash
# The disturbance observer told a 20 ms rotor lag (MpcOptions::disturbance_rotor_time_constant,
# the default since 2026-12-21) on two recorded failures of the MPC with an 8 ms compute
# latency and the observer told no lag (the default before): run 54 of the seed-2 figure-eight
# campaign (every perturbation; plant rotor lag 27.0 ms), whose rope went slack at 1.67 s, and
# run 56 of seed 5 (34.7 ms), which stopped singular at 1.35 s after failed replans. Told the
# 20 ms both fly their first 3 s taut, with the lowest tension above a quarter of the 0.4 N
# floor and no failed replan; told no lag (configs/latency_8ms_lag0.toml) both fail again as
# recorded. Both flights keep the feedback's tension guard off (on by default since the same
# day; test_campaign_guard.sh), so that the lag alone is judged. Both directions are checked,
# so an observer that stopped using the lag, or cases that stopped needing it, fail this test.
# (Seed 2 is a tuning seed of the lag; the held-out seeds are in README "Taut ropes".)
# Usage: test_campaign_rotor_lag.sh <campaign binary> <work dir>
set -euo pipefail
test_name=test_campaign_rotor_lag bin="$1" work="$2"
. "$(dirname "${BASH_SOURCE[0]}")/support/replay.sh"
# both without the guard and the parameter estimate (later than the lag; the MPC of that day)
printf '[mpc]\nlatency = 0.008\nestimate_parameters = false\n[constraints]\nguard_tension = 0.0\n' > lag20.toml
printf '[mpc]\nlatency = 0.008\ndisturbance_rotor_time_constant = 0.0\nestimate_parameters = false\n[constraints]\nguard_tension = 0.0\n' > lag0.toml
for case in "54:7005202896982378657:rope slack" "56:1083181702100734893:singular configuration"; do
  IFS=: read -r run seed failure <<<"$case"
  on=$(replay "$seed" "run${run}_lag20" lag20.toml)
  off=$(replay "$seed" "run${run}_lag0" lag0.toml)
  echo "run $run, told 20 ms: $on"
  echo "run $run, told 0:     $off"
  case "$on" in *"rope slack"*|*"singular"*|"") fail "run $run told 20 ms: $on" ;; esac
  case "$off" in *"$failure"*) ;; *) fail "run $run told no lag did not fail ($failure): $off" ;; esac
  python3 - "run${run}_lag20/replay.json" <<'PY' || fail "run $run: the flight told 20 ms is wrong"
import json, sys
f = json.load(open(sys.argv[1]))["flights"]["mpc"]
print("   told 20 ms: lowest tension %.3f N, failed replans %d" % (f["min_tension_n"], f["failed_replans"]))
assert f["status"] == "completed" and f["t_end_s"] >= 3.0 - 1e-9, f
assert f["min_tension_n"] >= 0.1, f["min_tension_n"]
assert f["failed_replans"] == 0, f["failed_replans"]
PY
done
echo "rotor lag ok"
