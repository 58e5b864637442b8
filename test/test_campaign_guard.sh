#!/usr/bin/env bash
# The MPC's rope-tension guard (MpcOptions::tension_guard, `[constraints] guard_tension`,
# control/tension_guard.hpp; on by default since 2026-12-21, 0.2 N at first, 0.3 N since,
# over the stated uncertainty's box since 2026-12-25) on three recorded cases of the
# figure-eight campaign (every perturbation) with the 8 ms compute latency:
#  * run 54 of seed 2 with the observer told no rotor lag and no parameter estimate (the MPC
#    the guard was first measured on, configs/latency_8ms_lag0.toml) and today's guard:
#    without the guard its rope goes slack at 1.67 s. (The guard of that day, 0.2 N at the
#    nominal model, no longer saves it: since the guard's tensions are the closed form, the
#    flight parts from the old one at 1.41 s on differences of rounding and goes slack at
#    1.80 s. It was a marginal flight.)
#  * run 66 of seed 7 with the default MPC (configs/latency_8ms_taut.toml): without the guard
#    its rope goes slack at 0.069 s, a start 0.34 m off whose plans cannot meet the floor
#    within the latency.
# With the guard each flight's first 3 s complete taut, with the lowest tension above 0.05 N,
# and the guard has acted. Both directions are checked, so a
# guard that stopped working, or a case that stopped needing it, fails this test.
#  * run 327 of seed 10 (a payload 26 % lighter and rotors 9.5 % weaker than the model, 0.5 m
#    off at the start): the guard at the nominal model (configs/latency_8ms_point_guard.toml)
#    holds the model's 0.3 N but the plant's rope gets 0.142 N in the first 8 ms, before any
#    plan; the default guard, over the box, keeps that flight above 15 % of the hover tension
#    (0.209 N), the target of issue 20.
# Usage: test_campaign_guard.sh <campaign binary> <work dir>
set -euo pipefail
test_name=test_campaign_guard bin="$1" work="$2"
. "$(dirname "${BASH_SOURCE[0]}")/support/replay.sh"
printf '[mpc]\nlatency = 0.008\ndisturbance_rotor_time_constant = 0.0\nestimate_parameters = false\n' > lag0_on.toml
printf '[mpc]\nlatency = 0.008\ndisturbance_rotor_time_constant = 0.0\nestimate_parameters = false\n[constraints]\nguard_tension = 0.0\n' > lag0_off.toml
printf '[mpc]\nlatency = 0.008\n' > default_on.toml
printf '[mpc]\nlatency = 0.008\n[constraints]\nguard_tension = 0.0\n' > default_off.toml
for case in "54:7005202896982378657:lag0" "66:265041479109949894:default"; do
  IFS=: read -r run seed mpc <<<"$case"
  on=$(replay "$seed" "run${run}_on" "${mpc}_on.toml")
  off=$(replay "$seed" "run${run}_off" "${mpc}_off.toml")
  echo "run $run ($mpc), with the guard:    $on"
  echo "run $run ($mpc), without the guard: $off"
  case "$on" in *"rope slack"*|*"singular"*|"") fail "run $run with the guard: $on" ;; esac
  case "$off" in *"rope slack"*) ;; *) fail "run $run without the guard did not go slack: $off" ;; esac
  python3 - "run${run}_on/replay.json" "run${run}_off/replay.json" <<'PY' || fail "run $run: the guard's counts or tensions are wrong"
import json, sys
on = json.load(open(sys.argv[1]))["flights"]["mpc"]
off = json.load(open(sys.argv[2]))["flights"]["mpc"]
print("   lowest tension with / without the guard: %.3f / %.4f N; guarded calls %d / %d"
      % (on["min_tension_n"], off["min_tension_n"], on["tension_guard_calls"],
         off["tension_guard_calls"]))
assert on["status"] == "completed" and on["t_end_s"] >= 3.0 - 1e-9, on
assert on["min_tension_n"] >= 0.05, on["min_tension_n"]
assert on["tension_guard_calls"] > 0, on
assert off["tension_guard_calls"] == 0, off
PY
done
# run 327 of seed 10: the box against the point, both directions
printf '[mpc]\nlatency = 0.008\n[constraints]\nguard_robust = false\n' > point.toml
box=$(replay 3752831936900948146 run327_box default_on.toml)
point=$(replay 3752831936900948146 run327_point point.toml)
echo "run 327, the guard over the box: $box"
echo "run 327, the guard at the point: $point"
python3 - run327_box/replay.json run327_point/replay.json <<'PY' || fail "run 327: the box did not lift the start above 15 % of hover, or the point did"
import json, sys
box = json.load(open(sys.argv[1]))["flights"]["mpc"]
point = json.load(open(sys.argv[2]))["flights"]["mpc"]
print("   lowest tension over the box / at the point: %.3f / %.3f N" % (box["min_tension_n"], point["min_tension_n"]))
hover15 = 0.15 * 1.39
assert box["status"] == "completed" and box["min_tension_n"] >= hover15, box
assert point["min_tension_n"] < hover15, point
PY
echo "guard ok"
