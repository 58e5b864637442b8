#!/usr/bin/env bash
# The MPC's rope-tension guard (MpcOptions::tension_guard, `[constraints] guard_tension`,
# control/tension_guard.hpp) on a recorded case: run 54 of the seed-2 figure-eight campaign
# (every perturbation) with the 8 ms compute latency, the case that showed the guard at work on
# its tuning seeds (1 and 2; it is off by default: on the held-out seed 5 it did not help,
# docs/constraints.md). Without the guard (the default) its rope goes slack at 1.67 s; with it
# at 0.2 N (configs/latency_8ms_guard.toml) the flight's first 3 s complete taut with the
# lowest tension above a quarter of the guard's floor, and the guard has acted. Both
# directions are checked, so a guard that stopped working, or a case that stopped needing it,
# fails this test.
# Usage: test_campaign_guard.sh <campaign binary> <work dir>
set -euo pipefail
bin="$1" work="$2"
rm -rf "$work" && mkdir -p "$work" && cd "$work"
seed=7005202896982378657
fail() { echo "test_campaign_guard: $*" >&2; exit 1; }
printf '[mpc]\nlatency = 0.008\n[constraints]\nguard_tension = 0.2\n' > on.toml
printf '[mpc]\nlatency = 0.008\n' > off.toml
run() {  # config, out dir: prints the replay's verdict line
  "$bin" replay --run-seed "$seed" --controllers mpc --config "$1" --duration 3 --quiet \
    --out "$2" 2>&1 | grep 'campaign replay: mpc' || true
}
on=$(run on.toml on)
off=$(run off.toml off)
echo "with the guard:    $on"
echo "without the guard: $off"
# (3 s of a 15-s run: the success bound on the rms is the 15 s flight's, so only the ropes and
# the configuration are judged here, as test_campaign_taut.sh does)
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
