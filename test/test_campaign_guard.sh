#!/usr/bin/env bash
# The MPC's rope-tension guard (MpcOptions::tension_guard, `[constraints] guard_tension`,
# control/tension_guard.hpp) on a recorded case: run 54 of the seed-2 figure-eight campaign
# (every perturbation) with the 8 ms compute latency, the case that showed the guard at work on
# its tuning seeds (1 and 2; it is off by default: on the held-out seed 5 it did not help,
# docs/constraints.md). Without the guard (the default) its rope goes slack at 1.67 s; with it
# at 0.2 N (configs/latency_8ms_guard.toml) the flight's first 3 s complete taut with the
# lowest tension above a quarter of the guard's floor, and the guard has acted. Both
# directions are checked, so a guard that stopped working, or a case that stopped needing it,
# fails this test. Both flights run the observer told no rotor lag (the default until
# 2026-12-21, when the guard was measured): with the 20 ms it assumes since, run 54 stays taut
# without the guard (test_campaign_rotor_lag.sh).
# Usage: test_campaign_guard.sh <campaign binary> <work dir>
set -euo pipefail
test_name=test_campaign_guard bin="$1" work="$2"
. "$(dirname "${BASH_SOURCE[0]}")/support/replay.sh"
seed=7005202896982378657
printf '[mpc]\nlatency = 0.008\ndisturbance_rotor_time_constant = 0.0\n[constraints]\nguard_tension = 0.2\n' > on.toml
printf '[mpc]\nlatency = 0.008\ndisturbance_rotor_time_constant = 0.0\n' > off.toml
on=$(replay "$seed" on on.toml)
off=$(replay "$seed" off off.toml)
echo "with the guard:    $on"
echo "without the guard: $off"
case "$on" in *"rope slack"*|*"singular"*|"") fail "with the guard: $on" ;; esac
case "$off" in *"rope slack"*) ;; *) fail "without the guard the rope did not go slack: $off" ;; esac
python3 - <<'PY' || fail "the guard's counts or tensions are wrong"
import json
on = json.load(open("on/replay.json"))["flights"]["mpc"]
off = json.load(open("off/replay.json"))["flights"]["mpc"]
print("lowest tension with / without the guard: %.3f / %.4f N; guarded calls %d / %d"
      % (on["min_tension_n"], off["min_tension_n"], on["tension_guard_calls"],
         off["tension_guard_calls"]))
assert on["status"] == "completed" and on["t_end_s"] >= 3.0 - 1e-9, on
assert on["min_tension_n"] >= 0.05, on["min_tension_n"]
assert on["tension_guard_calls"] > 0, on
assert off["tension_guard_calls"] == 0, off
PY
echo "guard ok"
