#!/usr/bin/env bash
# Builds the campaign app and runs the robustness campaigns of the README: the figure-eight
# (200 runs) and the spiral (40 runs), every perturbation on, LQR, offline iLQR and MPC; draws
# the figures (results/campaign_<reference>/figures/) and prints the tables.
# Usage: bash scripts/campaign.sh [--update-doc] [--runs N] [--seed S] [--jobs J]
#                                 [--only figure8|spiral]
#   --update-doc     rewrite the campaign tables of docs/robustness.md from the summaries
#                    (--update-readme: the same, the old name); the table of seed 1 is the
#                    <reference> section, of any other seed <reference>_seed<S>
#   --seed S         the campaign seed (default 1, the seed the MPC's weight and observer
#                    were tuned on; 2 is the held-out seed the README reports beside it)
#   extra options go to every campaign call (e.g. --jobs 2)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
update=0
only=""
fig8_runs=200
spiral_runs=40
seed=1
args=()
while [ $# -gt 0 ]; do
  case "$1" in
    --update-doc|--update-readme) update=1 ;;
    --seed) seed="$2"; shift ;;
    --only) only="$2"; shift ;;
    --runs) fig8_runs="$2"; spiral_runs="$2"; shift ;;
    *) args+=("$1") ;;
  esac
  shift
done
bash "$here/scripts/setup.sh" --run --plots
build="${BUILD_DIR:-$here/build/release}"
cmake -S "$here" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release -DSLUNGLOAD_BUILD_TESTS=OFF >/dev/null
cmake --build "$build" -j "$(nproc)" --target campaign
run() {  # reference runs
  local ref="$1" n="$2" section="$1"
  [ "$seed" = 1 ] || section="${1}_seed${seed}"
  local out="$here/results/campaign_$section"
  echo "campaign.sh: $ref, $n runs, seed $seed -> $out" >&2
  "$build/apps/campaign" --reference "$ref" --runs "$n" --seed "$seed" --out "$out" ${args[@]+"${args[@]}"}
  "$here/.venv/bin/python" "$here/scripts/plot_campaign.py" "$out" --table \
    $([ $update -eq 1 ] && echo "--update-doc $here/docs/robustness.md --section $section")
}
[ -n "$only" ] && [ "$only" != figure8 ] || run figure8 "$fig8_runs"
[ -n "$only" ] && [ "$only" != spiral ] || run spiral "$spiral_runs"
