#!/usr/bin/env bash
# The retried warm start (MpcOptions::retry_warm_start) on a recorded case: run 112 of the
# seed-1 figure-eight campaign (every perturbation, the rope-tension floor), one of the five
# seed-1 replays the retry was chosen on. Without the retry its replans go non-finite (48 of
# them in 3 s) and the plant stops singular at 0.76 s; with it (the default) the flight
# completes inside the success bound. Both directions are checked, so a retry that stopped
# working, or a case that stopped needing it, fails this test.
# (Until the backward pass's block-order products this test flew run 108, seed
# 3903004537503226708. Their different round-off moved that marginal case: with the retry it
# now passes its singular point, 1.06 s without, but its rope goes slack at 2.39 s, a failure
# of the tension margin that issue 20 tracks, not of the retry. docs/constraints.md lists the
# five replays with both builds.)
# Both flights run one iteration a replan (`[mpc] constraint_extra_iterations = 0`, the MPC
# the retry was chosen on): with the default extra iteration on a violated plan, run 112's
# replans no longer go non-finite, with or without the retry (test_campaign_taut.sh covers
# that MPC). Both also run the observer told no rotor lag and the tension guard off (the
# defaults until 2026-12-21): with the 20 ms lag the observer assumes since, run 112 flies
# without the retry too (test_campaign_rotor_lag.sh and test_campaign_guard.sh cover that MPC).
# Usage: test_campaign_retry.sh <campaign binary> <work dir>
set -euo pipefail
test_name=test_campaign_retry bin="$1" work="$2"
. "$(dirname "${BASH_SOURCE[0]}")/support/replay.sh"
seed=3927115505607289685
printf '[mpc]\nconstraint_extra_iterations = 0\ndisturbance_rotor_time_constant = 0.0\n[constraints]\nguard_tension = 0.0\n' > on.toml
printf '[mpc]\nconstraint_extra_iterations = 0\ndisturbance_rotor_time_constant = 0.0\nretry_warm_start = false\n[constraints]\nguard_tension = 0.0\n' > off.toml
on=$(replay "$seed" on on.toml)
off=$(replay "$seed" off off.toml)
echo "with the retry:    $on"
echo "without the retry: $off"
case "$on" in *"mpc ok"*) ;; *) fail "with the retry the flight failed: $on" ;; esac
case "$off" in *"singular configuration"*) ;; *) fail "without the retry it did not fail singular: $off" ;; esac
python3 - <<'PY' || fail "the retry counts are wrong"
import json
on = json.load(open("on/replay.json"))["flights"]["mpc"]
off = json.load(open("off/replay.json"))["flights"]["mpc"]
print("failed replans with / without the retry:", on["failed_replans"], off["failed_replans"])
assert off["failed_replans"] > 0, off
assert on["failed_replans"] < off["failed_replans"], (on, off)
PY
echo "retry ok"
