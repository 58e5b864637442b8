#!/usr/bin/env bash
# The campaign's model oracle (`--oracle`, CampaignOptions::oracle, perturbation.hpp
# told_params): a diagnostic that tells the MPC's model a run's drawn parameters. Run 143 of
# the seed-7 figure-eight campaign (every perturbation, 8 ms compute latency, the default
# MPC) has a payload 29 % lighter and rotors 7.6 % stronger than the model, the corner where
# every MPC failure at 8 ms lies (docs/constraints.md, "The guard at 0.3 N"); it stops
# singular at 10.78 s. Told the payload mass and the thrust coefficient it flies its 11 s; not
# told (--oracle none, the default) it fails as recorded. Both directions are checked, so an
# oracle that stopped reaching the MPC's model, or a case that stopped needing it, fails this
# test; so does a manifest that does not record what was told. (Seed 7 is a tuning seed.)
# Those two fly the MPC of that day, without the parameter estimate ([mpc]
# estimate_parameters = false). The third flight is the default MPC, which estimates the
# payload mass and the thrust itself (disturbance_observer.hpp): not told, it must fly the
# 11 s as the oracle does.
# Usage: test_campaign_oracle.sh <campaign binary> <work dir>
set -euo pipefail
test_name=test_campaign_oracle bin="$1" work="$2"
. "$(dirname "${BASH_SOURCE[0]}")/support/replay.sh"
printf '[mpc]\nlatency = 0.008\nestimate_parameters = false\n' > latency.toml
printf '[mpc]\nlatency = 0.008\n' > estimating.toml
fly() {
  "$bin" replay --run-seed 9832140160121280055 --controllers mpc --config "${3:-latency.toml}" \
    --duration 11 --oracle "$1" --quiet --out "$2" 2>&1 | grep 'campaign replay: mpc' || true
}
told=$(fly payload_mass,k_thrust told)
untold=$(fly none untold)
estimated=$(fly none estimated estimating.toml)
echo "told the payload mass and k_thrust: $told"
echo "not told:                           $untold"
echo "not told, estimated (the default):  $estimated"
case "$told" in *"mpc ok"*) ;; *) fail "told: $told" ;; esac
case "$untold" in *"singular configuration"*) ;; *) fail "not told did not fail singular: $untold" ;; esac
case "$estimated" in *"mpc ok"*) ;; *) fail "the estimate did not do what the oracle does: $estimated" ;; esac
python3 - told/replay.json untold/replay.json <<'PY' || fail "the manifests' oracle is wrong"
import json, sys
t = json.load(open(sys.argv[1]))
u = json.load(open(sys.argv[2]))
assert t["campaign"]["oracle"] == ["payload_mass", "k_thrust"], t["campaign"]["oracle"]
assert u["campaign"]["oracle"] == [], u["campaign"]["oracle"]
f = t["flights"]["mpc"]
assert f["status"] == "completed" and f["t_end_s"] >= 11.0 - 1e-9, f
print("   told: rms %.3f m, lowest tension %.3f N" % (f["rms_error_m"], f["min_tension_n"]))
PY
echo "oracle ok"
