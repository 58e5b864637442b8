#!/usr/bin/env bash
# Builds spiral_sim, runs the paper's spiral experiment (LQR and iLQR on the CVODE plant) and
# draws the figures. Extra arguments go to spiral_sim, e.g. --controller lqr --duration 10.
# Usage: bash scripts/run.sh [spiral_sim options]      (results in results/ unless --out)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$here/scripts/setup.sh" --plots
build="${BUILD_DIR:-$here/build/release}"
cmake -S "$here" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release -DSLUNGLOAD_BUILD_TESTS=OFF >/dev/null
cmake --build "$build" -j "$(nproc)" --target spiral_sim
out="$here/results"
args=("$@")
for ((i = 0; i < ${#args[@]}; i++)); do
  [ "${args[$i]}" = "--out" ] && out="${args[$((i + 1))]}"
done
has_controller=0
for a in "$@"; do [ "$a" = "--controller" ] && has_controller=1; done
[ $has_controller -eq 1 ] || args=(--controller both "${args[@]}")
has_out=0
for a in "$@"; do [ "$a" = "--out" ] && has_out=1; done
[ $has_out -eq 1 ] || args+=(--out "$out")
"$build/apps/spiral_sim" "${args[@]}"
"$here/.venv/bin/python" "$here/scripts/plot_results.py" "$out"
# The README shows the figures of the default experiment from docs/figures/.
if [ "$out" = "$here/results" ] && [ $# -eq 0 ]; then
  mkdir -p "$here/docs/figures"
  cp "$out"/figures/*.png "$here/docs/figures/"
  cp "$out/comparison.json" "$here/docs/figures/comparison.json"
fi
