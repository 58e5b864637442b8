#!/usr/bin/env bash
# The firmware horizon study (docs/embedded.md, "Choosing the horizon"): compiles the firmware's
# program on the host (test/embedded/horizon_study.cpp, float, the firmware's own 5 s flights)
# once per horizon and prints the Markdown table of its spiral and figure-eight errors. The
# work per replan is linear in the knots, uniform or graded (docs/embedded.md): 25 knots fit
# the 6e6-instruction budget with a third to spare, 37 at most.
# Usage: bash scripts/firmware_grid_study.sh [out-dir (default results/firmware_grid_study)]
#        FW_CASES="H:knot_ms:fine_knots:coarse_ms ..." (fine_knots 0: uniform); JOBS=N compiles
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
out="${1:-$here/results/firmware_grid_study}"
mkdir -p "$out"
cases="${FW_CASES:-25:40:0:40 30:40:0:40 37:40:0:40 25:40:10:60 25:40:5:60 25:30:10:60 25:20:10:60 25:40:10:80 25:40:15:80 25:30:12:80 25:20:10:80 25:40:10:100 25:40:5:80 25:30:5:60}"
cxx="${CXX:-g++}"
jobs="${JOBS:-$(nproc)}"
eigen="$(pkg-config --cflags eigen3 2> /dev/null || echo -I/usr/include/eigen3)"
build_one() {
  IFS=: read -r H K F C <<< "$1"
  # shellcheck disable=SC2086
  "$cxx" -std=c++17 -O2 -DNDEBUG -DSLUNGLOAD_FW_HORIZON="$H" -DSLUNGLOAD_FW_KNOT_MS="$K" \
    -DSLUNGLOAD_FW_FINE_KNOTS="$F" -DSLUNGLOAD_FW_COARSE_MS="$C" -I"$here/include" \
    -I"$here/test/embedded" $eigen "$here/test/embedded/horizon_study.cpp" \
    -o "$out/study_${H}_${K}_${F}_${C}"
}
export -f build_one
export cxx here out eigen
echo "firmware_grid_study: compiling $(echo $cases | wc -w) programs, $jobs at a time" >&2
printf '%s\n' $cases | xargs -P "$jobs" -I{} bash -c 'build_one {}'
: > "$out/results.txt"
for c in $cases; do
  IFS=: read -r H K F C <<< "$c"
  "$out/study_${H}_${K}_${F}_${C}" >> "$out/results.txt"
done
python3 - "$out/results.txt" <<'PY'
import sys
rows = {}
for line in open(sys.argv[1]):
    p = line.split()
    key = tuple(int(v) for v in p[1:5])
    rows.setdefault(key, {})[p[0]] = dict(rms=float(p[6]), max=float(p[8]), T=float(p[10]),
                                          failed=int(p[12]), diverged=int(p[14]))
print("| knots: grid | ahead [s] | figure-eight 5 s rms / max [m] | spiral 5 s rms [m] | min tension [N] | failed replans |")
print("|---|---|---|---|---|---|")
for (H, K, F, C), r in rows.items():
    graded = 0 < F < H and C != K
    grid = f"{F} × {K} + {H-F} × {C} ms" if graded else f"{H} × {K} ms"
    ahead = (F * K + (H - F) * C if graded else H * K) / 1e3
    f, s = r["figure8"], r["spiral"]
    print(f"| {H}: {grid} | {ahead:g} | {f['rms']:.4f} / {f['max']:.4f} | {s['rms']:.4f} | "
          f"{min(f['T'], s['T']):.2f} | {f['failed'] + s['failed']} |")
PY
