#!/usr/bin/env bash
# The MPC's horizon and knot-spacing study behind the default (docs/mpc.md, "Choosing the
# horizon and the knot spacing"): flies the 40 s spiral with spiral_sim --controller mpc for each
# (horizon, knot_dt, iterations) and prints a Markdown table from the mpc_summary.json files
# (printed only: the table in docs/mpc.md has no markers and is pasted from this output).
# Usage: bash scripts/mpc_study.sh [build-dir (default build/dev)] [out-dir (default results/mpc_study)]
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${1:-$here/build/dev}"
out="${2:-$here/results/mpc_study}"
exe="$build/apps/spiral_sim"
[ -x "$exe" ] || { echo "mpc_study.sh: $exe not found (build the apps first)" >&2; exit 1; }
mkdir -p "$out"
cases="100:0.005:1 200:0.005:1 100:0.01:1 100:0.01:2 120:0.01:1 150:0.01:1 200:0.01:1 100:0.015:1 100:0.02:1"
for c in $cases; do
  IFS=: read -r H dt it <<< "$c"
  name="h${H}_dt${dt}_it${it}"
  printf '[mpc]\nhorizon = %s\nknot_dt = %s\niterations = %s\n' "$H" "$dt" "$it" > "$out/$name.toml"
  echo "mpc_study: $name" >&2
  rm -rf "$out/$name"
  "$exe" --controller mpc --config "$out/$name.toml" --out "$out/$name" > "$out/$name.log" 2>&1
done
python3 - "$out" $cases <<'PY'
import json, sys
out, cases = sys.argv[1], sys.argv[2:]
print("| knots × spacing (ahead) | iterations | rms [m] | final-10-s rms [m] | max [m] | fallbacks | replan median [ms] |")
print("|---|---|---|---|---|---|---|")
for c in cases:
    H, dt, it = c.split(":")
    j = json.load(open(f"{out}/h{H}_dt{dt}_it{it}/mpc_summary.json"))
    ahead = int(H) * float(dt)
    print(f"| {H} × {float(dt)*1e3:g} ms ({ahead:g} s) | {it} | {j['rms_error_m']:.5f} | "
          f"{j['final10s_rms_error_m']:.5f} | {j['max_error_m']:.4f} | {j['fallbacks']} | "
          f"{j['replan_time_us_median']/1e3:.2f} |")
PY
