#!/usr/bin/env bash
# Idempotent setup of every system dependency of slungload on Debian 12.
# Usage: bash scripts/setup.sh            (system packages)
#        bash scripts/setup.sh --plots    (also the Python venv for plotting, in .venv/)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
pkgs=(
  build-essential cmake ninja-build pkg-config git
  libeigen3-dev
  libsundials-dev
  coinor-libipopt-dev
  libgtest-dev libbenchmark-dev
  libcli11-dev nlohmann-json3-dev libtomlplusplus-dev
  colcon python3-colcon-cmake python3-colcon-ros python3-colcon-recursive-crawl
  python3-colcon-package-information python3-colcon-test-result python3-colcon-output
  python3-venv
  gcc-arm-none-eabi libstdc++-arm-none-eabi-newlib libnewlib-arm-none-eabi qemu-system-arm
  clang-14 libfuzzer-14-dev libclang-rt-14-dev   # scripts/sanitize.sh, scripts/fuzz.sh
  libomp-14-dev   # OpenMP for clang: SUNDIALS's CMake package requires OpenMP_CXX
)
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
  echo "setup: system packages present" >&2
fi
if [ "${1:-}" = "--plots" ]; then
  venv="$here/.venv"
  if [ ! -x "$venv/bin/python" ] || ! "$venv/bin/python" -c "import matplotlib, numpy" 2>/dev/null; then
    echo "setup: creating plotting venv in $venv" >&2
    /usr/bin/python3 -m venv "$venv"
    "$venv/bin/pip" install -q --disable-pip-version-check numpy matplotlib
  fi
fi
