#!/usr/bin/env bash
# Idempotent setup of the system dependencies of slungload on Debian 12, in groups.
# Usage: bash scripts/setup.sh                  every group (scripts/test.sh, bench.sh, .ci/run)
#        bash scripts/setup.sh --run            only what scripts/run.sh needs: the group "run"
#        bash scripts/setup.sh --only G1,G2     only the groups named (e.g. --only run,embedded)
#        bash scripts/setup.sh --plots          also the Python venv for plotting, in .venv/
#                                               (combines with the above: run.sh passes --run --plots)
# Groups:
#   run       compiler, CMake, Ninja, pkg-config, Eigen, SUNDIALS, Ipopt, CLI11, nlohmann-json,
#             toml++, python3-venv: a configure with the apps on and the tests and benchmarks off
#             (the top-level CMakeLists.txt then finds Eigen3, SUNDIALS, ipopt via pkg-config,
#             CLI11, nlohmann_json, tomlplusplus and Threads; no GTest, no benchmark), and the
#             plots' venv
#   test      git, GoogleTest, Google Benchmark (SLUNGLOAD_BUILD_TESTS / SLUNGLOAD_BUILD_BENCH)
#   colcon    colcon and its plugins (.ci/run's package build and test)
#   embedded  the ARM toolchain and QEMU (scripts/embedded.sh, ctest embedded_firmware)
#   sanitize  clang 14, libFuzzer, the clang runtimes and OpenMP for clang (scripts/sanitize.sh,
#             scripts/fuzz.sh)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
all_groups="run test colcon embedded sanitize"

group_packages() {
  case "$1" in
    run) echo build-essential cmake ninja-build pkg-config \
      libeigen3-dev libsundials-dev coinor-libipopt-dev \
      libcli11-dev nlohmann-json3-dev libtomlplusplus-dev \
      python3-venv ;;
    test) echo git libgtest-dev libbenchmark-dev ;;
    colcon) echo colcon python3-colcon-cmake python3-colcon-ros python3-colcon-recursive-crawl \
      python3-colcon-package-information python3-colcon-test-result python3-colcon-output ;;
    embedded) echo gcc-arm-none-eabi libstdc++-arm-none-eabi-newlib libnewlib-arm-none-eabi \
      qemu-system-arm ;;
    # libomp: OpenMP for clang (SUNDIALS's CMake package requires OpenMP_CXX; gcc brings its own)
    sanitize) echo clang-14 libfuzzer-14-dev libclang-rt-14-dev libomp-14-dev ;;
    *) return 1 ;;
  esac
}

usage() { awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "${BASH_SOURCE[0]}" >&2; }

groups="$all_groups"
plots=0
while [ $# -gt 0 ]; do
  case "$1" in
    --run) groups="run" ;;
    --only)
      [ $# -ge 2 ] || { echo "setup: --only needs a list of groups ($all_groups)" >&2; exit 2; }
      groups="${2//,/ }"
      shift ;;
    --plots) plots=1 ;;
    -h|--help) usage; exit 0 ;;
    *) echo "setup: unknown option $1" >&2; usage; exit 2 ;;
  esac
  shift
done

pkgs=()
for g in $groups; do
  if ! list="$(group_packages "$g")"; then
    echo "setup: unknown group $g (groups: $all_groups)" >&2
    exit 2
  fi
  read -r -a more <<< "$list"
  pkgs+=("${more[@]}")
done

missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing ${missing[*]}" >&2
  SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
else
  echo "setup: system packages present (groups: $groups)" >&2
fi
if [ $plots -eq 1 ]; then
  venv="$here/.venv"
  if [ ! -x "$venv/bin/python" ] || ! "$venv/bin/python" -c "import matplotlib, numpy" 2>/dev/null; then
    echo "setup: creating plotting venv in $venv" >&2
    /usr/bin/python3 -m venv "$venv"
    "$venv/bin/pip" install -q --disable-pip-version-check numpy matplotlib
  fi
fi
