#!/usr/bin/env bash
# Builds the campaign app and runs the robustness campaigns of the README: the figure-eight
# (200 runs) and the spiral (40 runs), every perturbation on, LQR, offline iLQR and MPC; draws
# the figures (results/campaign_<reference>/figures/) and prints the tables.
# Usage: bash scripts/campaign.sh [--update-readme] [--runs N] [--jobs J] [--only figure8|spiral]
#   --update-readme  rewrite the README's campaign tables from the summaries
#   extra options go to every campaign call (e.g. --jobs 2)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
update=0
only=""
fig8_runs=200
spiral_runs=40
args=()
while [ $# -gt 0 ]; do
  case "$1" in
    --update-readme) update=1 ;;
    --only) only="$2"; shift ;;
    --runs) fig8_runs="$2"; spiral_runs="$2"; shift ;;
    *) args+=("$1") ;;
  esac
  shift
done
bash "$here/scripts/setup.sh" --plots
build="${BUILD_DIR:-$here/build/release}"
cmake -S "$here" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release -DSLUNGLOAD_BUILD_TESTS=OFF >/dev/null
cmake --build "$build" -j "$(nproc)" --target campaign
run() {  # reference runs
  local ref="$1" n="$2" out="$here/results/campaign_$1"
  echo "campaign.sh: $ref, $n runs -> $out" >&2
  "$build/apps/campaign" --reference "$ref" --runs "$n" --seed 1 --out "$out" "${args[@]}"
  "$here/.venv/bin/python" "$here/scripts/plot_campaign.py" "$out" --table \
    $([ $update -eq 1 ] && echo "--update-readme $here/README.md --section $ref")
}
[ -n "$only" ] && [ "$only" != figure8 ] || run figure8 "$fig8_runs"
[ -n "$only" ] && [ "$only" != spiral ] || run spiral "$spiral_runs"
