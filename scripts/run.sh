#!/usr/bin/env bash
# Builds spiral_sim, runs the paper's spiral experiment (LQR, iLQR and MPC on the CVODE plant) and
# draws the figures. Extra arguments go to spiral_sim, e.g. --controller lqr --duration 10
# or --reference figure8.
# Usage: bash scripts/run.sh [--update-docs] [spiral_sim options]
#   results go to results/ (or --out DIR); the tracked docs/figures/ are left alone unless
#   --update-docs is given (then the default experiment's figures and comparison.json are
#   copied there for the README and docs/results.md).
# Setup: scripts/setup.sh --run --plots, only what this needs (the compiler, CMake, Ninja, Eigen,
#   SUNDIALS, Ipopt, CLI11, nlohmann-json, toml++; the plots' venv in .venv/): the configure
#   below has the tests and benchmarks off, so no GoogleTest, ARM toolchain, QEMU or clang.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
update_docs=0
args=()
for a in "$@"; do
  if [ "$a" = "--update-docs" ]; then update_docs=1; else args+=("$a"); fi
done
bash "$here/scripts/setup.sh" --run --plots
build="${BUILD_DIR:-$here/build/release}"
cmake -S "$here" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release -DSLUNGLOAD_BUILD_TESTS=OFF >/dev/null
cmake --build "$build" -j "$(nproc)" --target spiral_sim
out="$here/results"
has_out=0
has_controller=0
for ((i = 0; i < ${#args[@]}; i++)); do
  case "${args[$i]}" in
    --out) out="${args[$((i + 1))]}"; has_out=1 ;;
    --controller) has_controller=1 ;;
  esac
done
[ $has_controller -eq 1 ] || args=(--controller all "${args[@]}")
[ $has_out -eq 1 ] || args+=(--out "$out")
"$build/apps/spiral_sim" "${args[@]}"
"$here/.venv/bin/python" "$here/scripts/plot_results.py" "$out"
if [ $update_docs -eq 1 ]; then
  mkdir -p "$here/docs/figures"
  cp "$out"/figures/*.png "$here/docs/figures/"
  [ -f "$out/comparison.json" ] && cp "$out/comparison.json" "$here/docs/figures/comparison.json"
  echo "run.sh: copied the figures and comparison.json to docs/figures/" >&2
fi
